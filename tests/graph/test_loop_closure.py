"""Loop-closure pieces: the correlative search finds far-off alignments; verification rejects."""

from __future__ import annotations

import numpy as np

from slam2d import geometry
from slam2d.graph.loop_closure import correlative_search, register_maps, verify
from slam2d.matching.local_maps import LocalMap

from .shapes import room as make_room


def test_correlative_search_then_icp_recovers_a_far_offset() -> None:
    rng = np.random.default_rng(0)
    target = make_room(rng)
    true = np.array([0.9, -0.7, np.deg2rad(14.0)])  # far outside ICP's basin
    source = geometry.transform_points(geometry.inverse(true), make_room(rng))
    match = correlative_search(source, target, np.zeros(3), 1.5, np.deg2rad(20.0))
    assert match.score > 0.8
    assert np.hypot(*(match.pose[:2] - true[:2])) < 0.2
    assert abs(match.pose[2] - true[2]) < np.deg2rad(2.0)
    src_map = LocalMap.from_points(1, source, 0.05, 10.0)
    tgt_map = LocalMap.from_points(0, target, 0.05, 10.0)
    res = register_maps(src_map, tgt_map, match.pose, 0.3, 30)
    assert np.hypot(*(res.pose[:2] - true[:2])) < 0.01
    assert abs(res.pose[2] - true[2]) < np.deg2rad(0.2)
    assert verify(res, np.zeros(3), 0.5, 0.05, 1.5, np.deg2rad(20.0)).ok
    # The same result is inconsistent with a graph that says the offset is below 0.3 m.
    assert verify(res, np.zeros(3), 0.5, 0.05, 0.3, np.deg2rad(20.0)).reason == "inconsistent"


def test_a_corridor_is_ambiguous_along_its_axis() -> None:
    rng = np.random.default_rng(1)
    corridor = np.vstack(
        [np.column_stack([np.linspace(-6, 6, 600), np.full(600, y)]) for y in (-1.0, 1.0)]
    ) + rng.normal(0.0, 0.005, (1200, 2))
    match = correlative_search(corridor, corridor, np.zeros(3), 1.5, np.deg2rad(10.0))
    assert match.ambiguity > 0.95
    room = make_room(rng)
    assert correlative_search(room, room, np.zeros(3), 1.5, np.deg2rad(10.0)).ambiguity < 0.9


def test_unrelated_clouds_are_rejected() -> None:
    rng = np.random.default_rng(2)
    room = LocalMap.from_points(0, make_room(rng), 0.05, 10.0)
    pts = rng.uniform(-4, 4, (500, 2))
    noise = LocalMap.from_points(1, pts, 0.05, 10.0)
    res = register_maps(noise, room, np.zeros(3), 0.3, 30)
    assert not verify(res, np.zeros(3), 0.5, 0.05, 1.5, np.deg2rad(20.0)).ok


def _exhaustive(
    source: np.ndarray,
    target: np.ndarray,
    start: np.ndarray,
    search_xy: float,
    search_yaw: float,
    res: float,
) -> tuple[np.ndarray, float, float]:
    """correlative_search's answer from the whole correlation volume (the reference)."""
    from slam2d.graph.loop_closure import score_field
    from slam2d.matching.correlation import score_volume

    step = np.deg2rad(1.0)
    src = source[np.round(np.linspace(0, source.shape[0] - 1, 150)).astype(np.int64)]
    field, ox, oy = score_field(target, res, search_xy + 1.0)
    half = int(np.ceil(search_xy / res))
    n_yaw = int(np.floor(search_yaw / step))
    yaws = np.arange(-n_yaw, n_yaw + 1, dtype=np.float64) * step
    vol = score_volume(field, ox, oy, res, np.ascontiguousarray(src), start, yaws, half) / 150
    a, jy, jx = np.unravel_index(int(np.argmax(vol)), vol.shape)
    shift = (np.arange(2 * half + 1) - half) * res
    far_xy = np.hypot(shift[:, None] - shift[jy], shift[None, :] - shift[jx]) > 0.5
    far_yaw = np.abs(yaws - yaws[a]) > np.deg2rad(5.0)
    distinct = far_yaw[:, None, None] | far_xy[None, :, :]
    pose = np.array([start[0] + shift[jx], start[1] + shift[jy], geometry.wrap_angle(start[2] + yaws[a])])
    return pose, float(vol[a, jy, jx]), float(vol[distinct].max())


def test_branch_and_bound_gives_exactly_the_exhaustive_optimum() -> None:
    """Pose, score and ambiguity equal those of the whole volume, to the bit, on rooms,
    corridors (many equal optima) and unrelated clouds, with windows not a multiple of the block."""
    rng = np.random.default_rng(3)
    corridor = np.vstack([np.column_stack([np.linspace(-6, 6, 600), np.full(600, y)]) for y in (-1.0, 1.0)])
    for trial in range(12):
        kind = trial % 3
        target = make_room(rng) if kind == 0 else corridor if kind == 1 else rng.uniform(-4, 4, (600, 2))
        true = np.array([rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-0.3, 0.3)])
        source = geometry.transform_points(geometry.inverse(true), target + rng.normal(0, 0.01, target.shape))
        initial = np.array([rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), rng.uniform(-0.1, 0.1)])
        search_xy = [1.5, 1.1, 2.9, 0.5][trial % 4]
        search_yaw = np.deg2rad([20.0, 7.0, 12.0][trial % 3])
        res = [0.1, 0.2][trial % 2]
        match = correlative_search(source, target, initial, search_xy, search_yaw, resolution=res)
        pose, best, second = _exhaustive(source, target, initial, search_xy, search_yaw, res)
        np.testing.assert_array_equal(match.pose, pose)
        assert match.score == best
        assert match.ambiguity == (second / best if best > 0 else 1.0)


def test_cross_check_asks_the_maps_before_and_after_on_their_own() -> None:
    """graph.loop_cross_check: the closure's pose must hold against the run before the old map
    and the run after it, each registered alone; a pose they both pull away from is refused."""
    from slam2d.config import build_config
    from slam2d.graph.slam import GraphSlam
    from slam2d.matching.icp import IcpResult

    rng = np.random.default_rng(5)
    est = GraphSlam(
        build_config(None, ["estimator=graph", "graph.loop_cross_check=true", "graph.loop_window=2"])
    )
    # five old maps of the same room seen from poses 0.25 m apart (each in its own frame)
    for k in range(5):
        pose = np.array([0.25 * k - 0.5, 0.0, 0.0])
        pts = geometry.transform_points(geometry.inverse(pose), make_room(rng))
        est.store.add(LocalMap.from_points(k, pts, 0.05, 10.0), pose)
    true = np.array([0.4, -0.3, np.deg2rad(5.0)])  # the new map, in the frame of old map 2
    source = LocalMap.from_points(
        9, geometry.transform_points(geometry.inverse(true), make_room(rng)), 0.05, 10.0
    )

    def result(pose: np.ndarray) -> IcpResult:
        return IcpResult(pose, np.eye(3) * 1e-4, 0.9, 0.01, 5, True, np.zeros(0, dtype=np.int64))

    assert est._cross_check(source, 2, result(true))
    wrong = geometry.compose(true, np.array([0.2, 0.0, np.deg2rad(2.0)]))
    assert not est._cross_check(source, 2, result(wrong))
    # a closure with nothing of the old run in view cannot be confirmed
    far = LocalMap.from_points(9, rng.uniform(20.0, 30.0, (400, 2)), 0.05, 40.0)
    assert not est._cross_check(far, 2, result(true))
