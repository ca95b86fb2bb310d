"""Wall-following trajectories (``sim.trajectory=wall_follow``): the short-range sensor's robot."""

from __future__ import annotations

import numpy as np
import pytest

from slam2d.config import SimConfig
from slam2d.errors import SimulationError
from slam2d.sim.simulate import SAFE_CLEARANCE, follow_wall, simulate, wall_contour
from slam2d.sim.worlds import make_world


def _cfg(**kw: object) -> SimConfig:
    return SimConfig.model_validate({"trajectory": "wall_follow", "steps": 1200, **kw})


def _clearance_along(world_cfg: SimConfig, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    world = make_world(world_cfg, np.random.default_rng(world_cfg.seed))
    spec = world.spec
    ij = spec.world_to_cell(poses[:, :2])
    return world.clearance()[ij[:, 1], ij[:, 0]], world.free_space[ij[:, 1], ij[:, 0]]


@pytest.mark.parametrize("side", ["right", "left"])
def test_keeps_the_wall_at_its_distance_on_its_side(side: str) -> None:
    """After reaching the wall the robot stays within 10 cm of ``wall_distance`` from the nearest
    wall for >= 90 % of the poses, never enters unsafe cells, and the wall is on the chosen side:
    the IR beam at -90 deg (right) or +90 deg (left) returns within 0.8 m in >= 80 % of the scans
    while the opposite one mostly does not."""
    cfg = _cfg(sensor="ir_ring5", wall_side=side, seed=3)
    sim = simulate(cfg)
    poses = sim.truth.poses
    clear, free = _clearance_along(cfg, poses)
    assert free.all()
    assert clear.min() >= SAFE_CLEARANCE - 0.05
    reached = int(np.argmax(np.abs(clear - cfg.wall_distance) < 0.05))
    assert reached < 200
    near = np.abs(clear[reached:] - cfg.wall_distance) <= 0.10
    assert near.mean() >= 0.9
    ranges = np.array([f.scan.ranges for f in sim.frames])[reached:]
    angles = sim.frames[0].scan.angles
    hit = ranges < 0.79
    own = int(np.argmin(np.abs(angles - (-np.pi / 2 if side == "right" else np.pi / 2))))
    other = int(np.argmin(np.abs(angles - (np.pi / 2 if side == "right" else -np.pi / 2))))
    assert hit[:, own].mean() >= 0.8
    assert hit[:, other].mean() <= 0.3
    # it keeps moving: at least 60 % of the cruise speed on average
    length = float(np.hypot(*np.diff(poses[:, :2], axis=0).T).sum())
    assert length >= 0.6 * cfg.speed * cfg.steps / cfg.rate_hz


def test_contour_is_closed_and_at_the_distance() -> None:
    cfg = _cfg()
    world = make_world(cfg, np.random.default_rng(0))
    loop = wall_contour(world, 0.4, "right")
    spec = world.spec
    ij = spec.world_to_cell(loop)
    c = world.clearance()[ij[:, 1], ij[:, 0]]
    assert np.median(np.abs(c - 0.4)) < 0.03
    assert np.hypot(*(loop[0] - loop[-1])) < 0.3
    step = np.hypot(*np.diff(loop, axis=0).T)
    assert step.max() < 0.15


def test_deterministic_and_side_drawn_from_the_seed() -> None:
    a = simulate(_cfg(steps=300, seed=5)).truth.poses
    b = simulate(_cfg(steps=300, seed=5)).truth.poses
    np.testing.assert_array_equal(a, b)
    rng = np.random.default_rng(0)
    sides = {
        tuple(follow_wall(make_world(_cfg(), np.random.default_rng(0)), _cfg(steps=150), rng)[-1].round(6))
        for _ in range(8)
    }
    assert len(sides) == 2  # right and left both drawn


@pytest.mark.parametrize("world", ["random", "corridor"])
def test_other_worlds(world: str) -> None:
    cfg = _cfg(world=world, steps=600, seed=1)
    poses = simulate(cfg).truth.poses
    _, free = _clearance_along(cfg, poses)
    assert free.all()
    assert float(np.hypot(*np.diff(poses[:, :2], axis=0).T).sum()) > 15.0


def test_no_wall_in_reach_is_a_clear_error() -> None:
    cfg = _cfg()
    world = make_world(cfg, np.random.default_rng(0))
    with pytest.raises(SimulationError, match="wall_distance"):
        wall_contour(world, 50.0, "right")
