"""Tests for :mod:`slam2d.matching.icp_reference`, the compiled :mod:`slam2d.matching.icp` and the
seed's registration environment."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from slam2d.geometry import between, inverse, transform_points
from slam2d.matching.icp_reference import (
    DistanceRejection,
    MedianRejection,
    NormalRejection,
    RelativeMotionRejection,
    TrimmedRejection,
    augmented_coordinates,
    icp,
)
from slam2d.sim.registration import check_pair, make_registration_environment


def _segment(p0: tuple[float, float], p1: tuple[float, float], step: float) -> np.ndarray:
    a, b = np.asarray(p0, float), np.asarray(p1, float)
    n = int(np.ceil(np.linalg.norm(b - a) / step)) + 1
    return a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)


def _room(step: float = 0.02) -> tuple[np.ndarray, np.ndarray]:
    """6 m x 4 m rectangular room centred on the origin with clutter; points and wall labels."""
    segs = [
        ((-3, -2), (3, -2)),
        ((3, -2), (3, 2)),
        ((3, 2), (-3, 2)),
        ((-3, 2), (-3, -2)),
        ((1.0, -2), (1.0, -1.2)),  # partition
        ((1.0, -1.2), (1.6, -1.2)),
        ((-2.0, 1.0), (-1.5, 1.0)),  # box
        ((-1.5, 1.0), (-1.5, 1.5)),
        ((-1.5, 1.5), (-2.0, 1.5)),
        ((-2.0, 1.5), (-2.0, 1.0)),
    ]
    pts = [_segment(a, b, step) for a, b in segs]
    ang = np.linspace(0, 2 * np.pi, 60, endpoint=False)  # pillar
    pts.append(np.column_stack([1.8 + 0.2 * np.cos(ang), 0.8 + 0.2 * np.sin(ang)]))
    labels = np.concatenate([np.full(len(p), i) for i, p in enumerate(pts)])
    return np.concatenate(pts), labels


def _pose_error(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    e = between(a, b)
    return float(np.hypot(e[0], e[1])), abs(float(e[2]))


@pytest.mark.parametrize(
    ("method", "truth"),
    [
        ("point_to_line", (0.12, -0.08, np.deg2rad(6.0))),
        # Point-to-point on two clouds sampled on the same 2 cm grid has aliasing fixed points
        # (a wall parallel to the error pulls towards grid multiples): measured 0.3° / 1 cm stalls
        # from errors above half the spacing, so it is checked from a sub-spacing error.
        ("point_to_point", (0.003, -0.002, np.deg2rad(0.05))),
    ],
)
def test_exact_recovery_noiseless_room(method: str, truth: tuple[float, float, float]) -> None:
    target, _ = _room()
    truth_pose = np.asarray(truth)
    source = transform_points(inverse(truth_pose), target)
    res = icp(
        source,
        target,
        np.zeros(3),
        method=method,  # type: ignore[arg-type]
        rejection=DistanceRejection(0.5),
        max_iterations=500,
        tolerance=(1e-10, 1e-10),
    )
    et, er = _pose_error(truth_pose, res.pose)
    assert et < 1e-3 and np.rad2deg(er) < 0.01
    assert res.converged and res.inlier_ratio > 0.99 and res.residual < 1e-3


def test_prebuilt_tree_same_result() -> None:
    target, _ = _room()
    truth = np.array([0.05, 0.03, np.deg2rad(3.0)])
    source = transform_points(inverse(truth), target[::2])
    a = icp(source, target, np.zeros(3))
    b = icp(source, target, np.zeros(3), target_tree=cKDTree(target))
    np.testing.assert_allclose(a.pose, b.pose, atol=1e-12)


def test_covariance_symmetric_psd_and_larger_along_corridor() -> None:
    rng = np.random.default_rng(1)
    walls = np.concatenate([_segment((-5, -1), (5, -1), 0.04), _segment((-5, 1), (5, 1), 0.04)])
    target = walls + rng.normal(0, 0.01, walls.shape)
    truth = np.array([0.0, 0.05, np.deg2rad(1.0)])
    source = transform_points(inverse(truth), walls + rng.normal(0, 0.01, walls.shape))
    res = icp(source, target, np.zeros(3), method="point_to_line", rejection=DistanceRejection(0.3))
    cov = res.covariance
    np.testing.assert_allclose(cov, cov.T)
    assert np.linalg.eigvalsh(cov).min() >= -1e-15
    assert cov[0, 0] > 100.0 * cov[1, 1]
    # Across the corridor the estimate is good.
    assert abs(res.pose[1] - truth[1]) < 0.01


STRATEGIES = {
    "distance": DistanceRejection(0.2),
    "trimmed": TrimmedRejection(0.8),
    "median": MedianRejection(3.0, "median", min_distance=0.05),
    "mad": MedianRejection(3.0, "mad", min_distance=0.05),
    "normal": NormalRejection(np.deg2rad(30.0), max_distance=0.2),
    "relative_motion": RelativeMotionRejection(initial=0.5, floor=0.1),
}


@pytest.mark.parametrize("name", list(STRATEGIES))
def test_rejection_removes_injected_outliers(name: str) -> None:
    rng = np.random.default_rng(2)
    target, _ = _room()
    truth = np.array([0.05, -0.04, np.deg2rad(2.0)])
    walls = target[::2] + rng.normal(0, 0.003, target[::2].shape)
    cand = rng.uniform([-2.8, -1.8], [2.8, 1.8], (3000, 2))
    far = cKDTree(target).query(cand)[0] > 0.3
    n_out = int(0.2 / 0.8 * len(walls))  # 20 % of the source are outliers
    outliers = cand[far][:n_out]
    source_world = np.concatenate([walls, outliers])
    source = transform_points(inverse(truth), source_world)
    res = icp(source, target, np.zeros(3), method="point_to_line", rejection=STRATEGIES[name])
    et, er = _pose_error(truth, res.pose)
    assert et < 0.01 and er < np.deg2rad(0.2)
    rejected_out = np.mean(res.correspondences[len(walls) :] < 0)
    assert rejected_out > 0.9
    assert abs(res.inlier_ratio - 0.8) < 0.05


def test_features_reduce_wrong_correspondences_in_symmetric_scene() -> None:
    """A square room is 90°-symmetric; colouring its walls disambiguates a 60° first guess."""
    step = 0.03
    corners = [(-2, -2), (2, -2), (2, 2), (-2, 2)]
    walls = [_segment(corners[i], corners[(i + 1) % 4], step) for i in range(4)]
    target = np.concatenate(walls)
    labels = np.concatenate([np.full(len(w), i) for i, w in enumerate(walls)])
    palette = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0]], float)
    colours = palette[labels]
    truth = np.array([0.1, 0.0, np.deg2rad(60.0)])
    source = transform_points(inverse(truth), target)
    plain = icp(source, target, np.zeros(3), method="point_to_line", rejection=DistanceRejection(1.0))
    feat = icp(
        source,
        target,
        np.zeros(3),
        method="point_to_line",
        rejection=DistanceRejection(1.0),
        source_features=colours,
        target_features=colours,
        feature_weight=2.0,
        max_iterations=500,
        tolerance=(1e-10, 1e-10),
    )

    def wrong(res_corr: np.ndarray) -> float:
        ok = res_corr >= 0
        return float(np.mean(labels[res_corr[ok]] != labels[ok]))

    w_plain, w_feat = wrong(plain.correspondences), wrong(feat.correspondences)
    print(f"wrong correspondences: plain {w_plain:.3f}, with colour {w_feat:.3f}")
    assert w_feat < 0.05 < w_plain
    et, er = _pose_error(truth, feat.pose)
    assert et < 1e-3 and er < 1e-4
    # A prebuilt augmented tree gives the same answer.
    tree = cKDTree(augmented_coordinates(target, colours, 2.0))
    again = icp(
        source,
        target,
        np.zeros(3),
        method="point_to_line",
        rejection=DistanceRejection(1.0),
        target_tree=tree,
        source_features=colours,
        target_features=colours,
        feature_weight=2.0,
        max_iterations=500,
        tolerance=(1e-10, 1e-10),
    )
    np.testing.assert_allclose(again.pose, feat.pose, atol=1e-12)


def test_environment_is_deterministic_and_consistent() -> None:
    a = make_registration_environment(np.random.default_rng(5), 12)
    b = make_registration_environment(np.random.default_rng(5), 12)
    assert len(a.pairs) == 11
    for pa, pb in zip(a.pairs, b.pairs, strict=True):
        np.testing.assert_array_equal(pa.source.points, pb.source.points)
        assert check_pair(pa) < 1e-9
        e = between(pa.true_pose, pa.initial)
        assert abs(e[2]) <= np.deg2rad(25.0) + 1e-12
        dx = np.diff(a.positions)
        assert np.all((dx >= 0.2) & (dx <= 0.6))
        assert np.all(np.hypot(*pa.target.points.T) <= 5.0 + 0.05)


def test_reduced_seed_environment_best_variant() -> None:
    env = make_registration_environment(np.random.default_rng(0), 41)  # 40 registrations
    ok = []
    for pair in env.pairs:
        res = icp(
            pair.source.points,
            pair.target.points,
            pair.initial,
            method="point_to_line",
            rejection=[NormalRejection(np.deg2rad(60.0)), MedianRejection(4.0, "mad")],
        )
        et, er = _pose_error(pair.true_pose, res.pose)
        ok.append(et < 0.05 and er < np.deg2rad(1.0))
    rate = float(np.mean(ok))
    print(f"reduced environment success: {rate:.3f} of {len(ok)}")
    assert rate >= 0.95


def test_compiled_point_to_line_equals_the_reference_icp() -> None:
    """icp_point_to_line is icp(point_to_line, [normal|distance, MAD]) with its loop compiled."""
    from scipy.spatial import cKDTree

    from slam2d import geometry
    from slam2d.geometry import estimate_normals
    from slam2d.matching.icp import icp_point_to_line
    from slam2d.matching.nearest import PointGrid

    rng = np.random.default_rng(5)
    walls = [
        np.column_stack([np.linspace(-3, 3, 300), np.full(300, 2.0)]),
        np.column_stack([np.full(200, 3.0), np.linspace(-2, 2, 200)]),
        np.column_stack([np.linspace(-3, 1, 200), np.full(200, -2.0)]),
    ]
    tgt = np.vstack(walls) + rng.normal(0.0, 0.005, (700, 2))
    true = np.array([0.12, -0.05, np.deg2rad(4.0)])
    src = geometry.transform_points(geometry.inverse(true), tgt[::2]) + rng.normal(0.0, 0.01, (350, 2))
    tree = cKDTree(tgt)
    tn = estimate_normals(tgt, 8, tree)
    sn = estimate_normals(src, 8)
    for rej, kwargs in (
        ([DistanceRejection(0.3), MedianRejection(k=3.0, rule="mad")], {}),
        (
            [NormalRejection(np.deg2rad(60.0), 0.3), MedianRejection(k=4.0, rule="mad")],
            {"source_normals": sn},
        ),
    ):
        ref = icp(
            src,
            tgt,
            np.zeros(3),
            rejection=rej,
            target_tree=tree,
            target_normals=tn,
            max_iterations=30,
            tolerance=(1e-4, 1e-4),
            **kwargs,
        )
        fast = icp_point_to_line(src, tgt, tn, PointGrid(tgt), np.zeros(3), 0.3, mad_k=rej[1].k, **kwargs)
        np.testing.assert_allclose(fast.pose, ref.pose, atol=1e-10)
        assert fast.iterations == ref.iterations and fast.inlier_ratio == ref.inlier_ratio
        np.testing.assert_allclose(fast.covariance, ref.covariance, rtol=1e-9)
        assert np.hypot(*(fast.pose[:2] - true[:2])) < 0.01


def _corridor(rng: np.random.Generator, bumps: list[float]) -> np.ndarray:
    """Two walls at y = +-1 m along x in [-8, 8] m, 2 cm apart, with 10 cm-wide 3 cm-deep
    recesses at ``bumps`` (x, m) in the upper wall: the only (weak) hold along the axis."""
    x = np.arange(-8.0, 8.0, 0.02)
    upper = np.column_stack([x, np.full_like(x, 1.0)])
    for b in bumps:
        upper[np.abs(x - b) < 0.05, 1] += 0.03
    lower = np.column_stack([x, np.full_like(x, -1.0)])
    return np.vstack([upper, lower]) + rng.normal(0.0, 0.003, (2 * x.shape[0], 2))


def test_motion_prior_holds_a_corridor_axis_and_leaves_constrained_directions_alone() -> None:
    """With the prior limited to weak directions (prior_ratio), a corridor's axis stays at the
    prediction while the ICP still corrects across it; in a room the prior changes nothing."""
    from slam2d import geometry
    from slam2d.geometry import estimate_normals
    from slam2d.matching.icp import icp_point_to_line
    from slam2d.matching.nearest import PointGrid

    rng = np.random.default_rng(9)
    target = _corridor(rng, [0.0])
    true = np.array([0.0, 0.04, np.deg2rad(0.5)])
    # the scan sees the recess 0.25 m further on than the map has it (changed clutter): without
    # the prior ICP slides along the axis to make them meet
    source = geometry.transform_points(geometry.inverse(true), _corridor(rng, [0.25]))
    tn = estimate_normals(target, 8)
    grid = PointGrid(target)
    predicted = np.array([0.0, 0.0, 0.0])
    prior = (predicted, 0.05**2 * np.linalg.inv(np.diag([0.05, 0.05, np.deg2rad(2.0)]) ** 2))
    free = icp_point_to_line(source, target, tn, grid, predicted, 0.3)
    held = icp_point_to_line(source, target, tn, grid, predicted, 0.3, prior=prior, prior_ratio=0.1)
    assert abs(free.pose[0]) > 0.05  # slid towards the recess
    assert abs(held.pose[0]) < 0.02  # held at the prediction
    for res in (free, held):
        assert abs(res.pose[1] - true[1]) < 0.005 and abs(res.pose[2] - true[2]) < np.deg2rad(0.1)
    # a room constrains every direction: the restricted prior is not applied at all
    room = np.vstack([target, np.column_stack([np.full(100, 8.0), np.linspace(-1, 1, 100)])])
    room = np.vstack([room, np.column_stack([np.full(100, -8.0), np.linspace(-1, 1, 100)])])
    src = geometry.transform_points(geometry.inverse(true), room[::2])
    rg, rn = PointGrid(room), estimate_normals(room, 8)
    a = icp_point_to_line(src, room, rn, rg, predicted, 0.3)
    b = icp_point_to_line(src, room, rn, rg, predicted, 0.3, prior=prior, prior_ratio=0.1)
    np.testing.assert_array_equal(a.pose, b.pose)
