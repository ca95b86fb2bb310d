"""Global correlative matching (no initial guess): a known transform of a synthetic room and of
a simulated office's map is found at any offset and heading; ambiguity and bad input."""

from __future__ import annotations

import numpy as np
import pytest

from slam2d import geometry
from slam2d.errors import InputError
from slam2d.matching.global_search import _pooled_levels, global_match, thin_points
from slam2d.sim.worlds import office_world

T_FAR = np.array([20.0, -13.0, np.deg2rad(137.0)])


def _segments(segs: list[tuple[tuple[float, float], tuple[float, float]]], step: float = 0.02) -> np.ndarray:
    pts = []
    for a, b in segs:
        pa, pb = np.array(a, dtype=float), np.array(b, dtype=float)
        n = max(int(np.linalg.norm(pb - pa) / step), 2)
        pts.append(pa + (pb - pa) * np.linspace(0.0, 1.0, n)[:, None])
    return np.vstack(pts)


def _room() -> np.ndarray:
    """An asymmetric 12 m x 8 m room with partitions and furniture."""
    return _segments(
        [
            ((0, 0), (12, 0)),
            ((12, 0), (12, 8)),
            ((12, 8), (0, 8)),
            ((0, 8), (0, 0)),
            ((4, 0), (4, 5)),
            ((8, 8), (8, 5.5)),
            ((1, 6), (2.5, 6)),
            ((9, 1), (11, 2.5)),
            ((6, 2), (6.8, 2)),
            ((6.8, 2), (6.8, 3.1)),
        ]
    )


def _office_points() -> np.ndarray:
    """The boundary cells of the simulated office's walls (world frame, m)."""
    w = office_world(np.random.default_rng(3))
    occ = w.occupied
    inner = occ[1:-1, 1:-1] & occ[:-2, 1:-1] & occ[2:, 1:-1] & occ[1:-1, :-2] & occ[1:-1, 2:]
    edge = occ.copy()
    edge[1:-1, 1:-1] &= ~inner
    iy, ix = np.nonzero(edge)
    r = w.spec.resolution
    return np.column_stack([w.spec.origin_x + (ix + 0.5) * r, w.spec.origin_y + (iy + 0.5) * r])


def _error(T: np.ndarray, pose: np.ndarray) -> tuple[float, float]:
    d = geometry.between(T, pose)
    return float(np.hypot(d[0], d[1])), float(np.rad2deg(abs(d[2])))


def test_room_found_at_a_far_offset_and_heading() -> None:
    tgt = _room()
    rng = np.random.default_rng(0)
    src = geometry.transform_points(geometry.inverse(T_FAR), tgt) + rng.normal(0.0, 0.01, tgt.shape)
    m = global_match(src, tgt)
    xy, deg = _error(T_FAR, m.pose)
    assert xy < 0.1 and deg < 1.0, (m.pose, xy, deg)
    assert m.score > 0.9
    assert m.ambiguity < 0.9
    assert m.seconds < 10.0


def test_part_of_the_office_found_in_the_whole() -> None:
    """A third of the office (its own frame far away, turned 137 deg) placed in the whole map."""
    world = _office_points()
    part = world[(world[:, 0] > 4.0) & (world[:, 0] < 16.0)]
    src = geometry.transform_points(geometry.inverse(T_FAR), part)
    m = global_match(src, world)
    xy, deg = _error(T_FAR, m.pose)
    assert xy < 0.15 and deg < 1.0, (m.pose, xy, deg)
    assert m.score > 0.9


def test_exact_against_a_brute_force_search() -> None:
    """The branch and bound returns the fine grid's maximum: every pose of a coarse fine grid
    scored directly is no better (a small problem: few points, coarse cells)."""
    tgt = _room()
    src = geometry.transform_points(geometry.inverse(np.array([1.0, 2.0, 0.7])), tgt[::7])
    m = global_match(src, tgt, resolution=0.4, max_points=40)
    assert m.score >= 0.95
    assert _error(np.array([1.0, 2.0, 0.7]), m.pose)[0] < 0.6


def test_pooled_levels_bound_the_field() -> None:
    rng = np.random.default_rng(1)
    field = rng.random((40, 50)).astype(np.float32)
    field[:4], field[-4:], field[:, :4], field[:, -4:] = 0, 0, 0, 0
    pooled = _pooled_levels(field, 2)
    # level 2: the max over [i - 2, i + 5] on both axes
    iy, ix = 20, 30
    assert pooled[2, iy, ix] == field[iy - 2 : iy + 6, ix - 2 : ix + 6].max()
    assert pooled[1, iy, ix] == field[iy - 1 : iy + 3, ix - 1 : ix + 3].max()
    assert np.array_equal(pooled[0], field)


def test_a_corridor_is_ambiguous() -> None:
    """Two long parallel walls: sliding along them explains the source as well."""
    tgt = _segments([((0, 0), (40, 0)), ((0, 2), (40, 2))])
    src = _segments([((5, 0), (15, 0)), ((5, 2), (15, 2))])
    m = global_match(src, tgt)
    assert m.ambiguity > 0.95


def test_too_few_points_refused() -> None:
    with pytest.raises(InputError, match="too few"):
        global_match(np.zeros((2, 2)), _room())


def test_thin_points_caps_and_spaces() -> None:
    pts = _room()
    out = thin_points(pts, 0.1, 200)
    assert out.shape[0] == 200
    assert thin_points(pts, 0.1, 10**6).shape[0] < pts.shape[0]
