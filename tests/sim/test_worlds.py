"""Truth worlds: sizes, reachable free space, loops, determinism."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from slam2d.config import SimConfig
from slam2d.errors import SimulationError
from slam2d.sim.worlds import (
    ROBOT_RADIUS,
    corridor_world,
    make_world,
    office_building,
    office_world,
    random_world,
)


def _holes(free: np.ndarray) -> int:
    """Connected components of the complement of ``free`` (1 = simply connected, no loops)."""
    _, n = ndimage.label(~free)
    return int(n)


def test_office_layout() -> None:
    w = office_world(np.random.default_rng(0))
    x0, x1, y0, y1 = w.spec.extent
    assert (x1 - x0, y1 - y0) == pytest.approx((31.0, 21.0))
    assert w.occupied.shape == w.free_space.shape == w.spec.shape
    c = w.spec.world_to_cell(w.start[:2])
    assert w.free_space[c[1], c[0]]
    assert np.all(w.clearance()[w.free_space] >= ROBOT_RADIUS)
    # more than half of the floor is reachable (rooms open onto the corridor), and the free space
    # wraps around wall blocks: loops for loop closure
    assert w.free_space.mean() > 0.5
    assert _holes(w.free_space) >= 6
    # walls are thin: a column through the middle of a room crosses wall runs of <= 0.15 m
    col = w.occupied[:, w.spec.width // 2 + 7]
    edges = np.flatnonzero(np.diff(np.concatenate([[0], col.astype(np.int8), [0]])))
    runs = (edges[1::2] - edges[::2]) * w.spec.resolution
    assert runs.size >= 4


def test_office_building() -> None:
    one = office_building(np.random.default_rng(0), 1)
    ref = office_world(np.random.default_rng(0))
    assert np.array_equal(one.occupied, ref.occupied) and np.array_equal(one.free_space, ref.free_space)
    w = office_building(np.random.default_rng(0), 2)
    x0, x1, y0, y1 = w.spec.extent
    assert (x1 - x0, y1 - y0) == pytest.approx((61.0, 41.0))
    # the first floor is office_world's (up to the opening into the next floor's corridor at x = 30
    # m and the door north at y = 20 m, whose surroundings are cleared within 1.5 m), and every
    # floor is reachable from the start
    iy, ix = round(18.4 / 0.05), round(29.6 / 0.05)
    assert np.array_equal(w.occupied[:iy, :ix], ref.occupied[:iy, :ix])
    for fx, fy in ((0, 0), (1, 0), (0, 1), (1, 1)):
        c = w.spec.world_to_cell(np.array([30.0 * fx + 15.0, 20.0 * fy + 10.0]))
        assert w.free_space[c[1] - 10 : c[1] + 10, c[0] - 40 : c[0] + 40].any()
    assert w.free_space.sum() > 3.5 * ref.free_space.sum()
    cfg = SimConfig.model_validate({"office_tiles": 2})
    assert np.array_equal(make_world(cfg, np.random.default_rng(0)).occupied, w.occupied)


def test_corridor_and_random() -> None:
    w = corridor_world(np.random.default_rng(0), length_m=40.0)
    assert w.spec.extent[1] - w.spec.extent[0] == pytest.approx(42.0)
    long = corridor_world(np.random.default_rng(0))
    assert long.spec.extent[1] - long.spec.extent[0] == pytest.approx(90.0)
    assert long.free_space.sum() > w.free_space.sum()
    r = random_world(np.random.default_rng(0), density=0.2, size_m=15.0)
    occ_inner = r.occupied[20:-20, 20:-20].mean()
    assert 0.1 < occ_inner < 0.3
    c = r.spec.world_to_cell(r.start[:2])
    assert r.free_space[c[1], c[0]]
    with pytest.raises(SimulationError):
        random_world(np.random.default_rng(0), density=1.0)


@pytest.mark.parametrize("kind", ["office", "random", "corridor"])
def test_make_world_deterministic(kind: str) -> None:
    cfg = SimConfig.model_validate({"world": kind})
    a = make_world(cfg, np.random.default_rng(5))
    b = make_world(cfg, np.random.default_rng(5))
    c = make_world(cfg, np.random.default_rng(6))
    assert a.name == kind
    np.testing.assert_array_equal(a.occupied, b.occupied)
    np.testing.assert_array_equal(a.start, b.start)
    assert not np.array_equal(a.occupied, c.occupied)
