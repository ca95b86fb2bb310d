"""Scan-to-map correlation: window search and Gauss-Newton refinement recover a known pose.

The map is built by integrating a noiseless simulated scan at a known pose. The map lattice is
offset by half a cell from the truth grid's lattice: the simulated ranges end exactly on the
faces of truth cells, and on an aligned lattice every end point would sit on a map-cell boundary
(floor() then picks a side by rounding), which biases the sub-cell optimum by half a cell.
"""

from __future__ import annotations

import numpy as np
import pytest

from slam2d.config import GridConfig
from slam2d.maps.grid import GridSpec
from slam2d.maps.occupancy import OccupancyGrid
from slam2d.matching.correlation import correlation, refine_poses, smooth_correlation, window_search
from slam2d.sim.lidar import cast_rays
from slam2d.sim.worlds import World, office_world, random_world

RES = 0.05
ANGLES = np.linspace(-np.pi, np.pi, 360, endpoint=False)
YAW_OFFSETS = np.deg2rad(np.arange(-6, 7) * 0.5)  # +-3 deg in 0.5 deg steps
# Measured worst cases over the 20 scenes x 10 starts below: window 0.54 cell / 0.33 deg,
# refined 8.4 mm / 0.06 deg. Perturbations are up to 2 cells (10 cm) and 2 deg.
WINDOW_XY_TOL = 0.75 * RES
WINDOW_YAW_TOL = np.deg2rad(0.45)
REFINE_XY_TOL = 0.012
REFINE_YAW_TOL = np.deg2rad(0.12)


def wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def _scene(world: World, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, OccupancyGrid]:
    free = np.argwhere(world.free_space)
    while True:
        iy, ix = free[rng.integers(0, len(free))]
        xy = world.spec.cell_to_world(np.array([ix, iy])) + rng.uniform(-0.02, 0.02, 2)
        true = np.array([xy[0], xy[1], rng.uniform(-np.pi, np.pi)])
        r = cast_rays(world.occupied, world.spec, true, ANGLES, 12.0)
        if np.isfinite(r).sum() > 250:
            break
    hit = np.isfinite(r)
    pts = np.stack([r[hit] * np.cos(ANGLES[hit]), r[hit] * np.sin(ANGLES[hit])], axis=1)
    cfg = GridConfig()
    n = cfg.chunk_cells
    ox = np.floor(true[0] / RES) * RES - n * RES / 2 + 0.5 * RES
    oy = np.floor(true[1] / RES) * RES - n * RES / 2 + 0.5 * RES
    grid = OccupancyGrid(cfg, spec=GridSpec(RES, float(ox), float(oy), n, n))
    for _ in range(8):
        grid.integrate_scan(true, np.zeros(3), pts, np.ones(len(pts), dtype=bool))
    return true, pts, grid


@pytest.fixture(scope="module")
def scenes() -> list[tuple[np.ndarray, np.ndarray, OccupancyGrid]]:
    rng = np.random.default_rng(1)
    office = office_world(np.random.default_rng(0))
    rand = random_world(np.random.default_rng(3), density=0.1)
    return [_scene(office if k % 2 == 0 else rand, rng) for k in range(20)]


def _args(grid: OccupancyGrid, pts: np.ndarray) -> tuple[np.ndarray, float, float, float, np.ndarray]:
    s = grid.spec
    return grid.score, s.origin_x, s.origin_y, s.resolution, pts


def test_window_search_and_refine_recover_true_pose(
    scenes: list[tuple[np.ndarray, np.ndarray, OccupancyGrid]],
) -> None:
    rng = np.random.default_rng(7)
    worst = np.zeros(4)
    for true, pts, grid in scenes:
        args = _args(grid, pts)
        pert = np.column_stack(
            [rng.uniform(-2.0, 2.0, (10, 2)) * RES, np.deg2rad(rng.uniform(-2.0, 2.0, 10))]
        )
        starts = true + pert
        best, best_sc = window_search(*args, starts, YAW_OFFSETS, 3, 0.0, 0.0)
        np.testing.assert_allclose(best_sc, correlation(*args, best), rtol=1e-9)
        e = best - true
        e[:, 2] = wrap(e[:, 2])
        ref, ref_sc = refine_poses(*args, best, 10, 2.0 * RES)
        f = ref - true
        f[:, 2] = wrap(f[:, 2])
        # refinement never lowers the smooth correlation and stays within max_step of its start
        assert np.all(ref_sc >= smooth_correlation(*args, best) - 1e-9)
        np.testing.assert_allclose(ref_sc, smooth_correlation(*args, ref), rtol=1e-9)
        assert np.all(np.hypot(ref[:, 0] - best[:, 0], ref[:, 1] - best[:, 1]) <= 2.0 * RES + 1e-12)
        errs = [np.abs(e[:, :2]).max(), np.abs(e[:, 2]).max(), np.hypot(f[:, 0], f[:, 1]).max()]
        worst = np.maximum(worst, [*errs, np.abs(f[:, 2]).max()])
    assert worst[0] <= WINDOW_XY_TOL, worst
    assert worst[1] <= WINDOW_YAW_TOL, np.rad2deg(worst[1])
    assert worst[2] <= REFINE_XY_TOL, worst
    assert worst[3] <= REFINE_YAW_TOL, np.rad2deg(worst[3])


def test_true_pose_has_highest_correlation(
    scenes: list[tuple[np.ndarray, np.ndarray, OccupancyGrid]],
) -> None:
    rng = np.random.default_rng(8)
    for true, pts, grid in scenes:
        args = _args(grid, pts)
        c_true = correlation(*args, true[None, :])[0]
        # every end point falls in a saturated occupied cell at the true pose
        assert c_true >= 0.95 * len(pts)
        pert = np.column_stack(
            [rng.uniform(-3.0, 3.0, (30, 2)) * RES, np.deg2rad(rng.uniform(-3.0, 3.0, 30))]
        )
        c_pert = correlation(*args, true + pert)
        assert np.all(c_true >= c_pert)
        assert np.all(c_pert[np.abs(pert[:, :2]).max(axis=1) > 1.5 * RES] < c_true - 1.0)
        s_true = smooth_correlation(*args, true[None, :])[0]
        assert np.all(s_true > smooth_correlation(*args, true + pert))


def _corridor() -> tuple[OccupancyGrid, np.ndarray]:
    """40 m long corridor along x, walls at y = +-1 m (cell centres), nothing else in view."""
    cfg = GridConfig()
    n_x, n_y = 800, 64
    spec = GridSpec(RES, -20.0, -1.0 - 0.5 * RES - 20 * RES, n_x, n_y)
    grid = OccupancyGrid(cfg, spec=spec)
    grid.logodds[:] = cfg.l_min
    wall_rows = spec.world_to_cell(np.array([[0.0, -1.0], [0.0, 1.0]]))[:, 1]
    grid.logodds[wall_rows, :] = cfg.l_max
    # beams within 8 m: they hit the walls only, never a corridor end
    a = ANGLES[np.abs(np.sin(ANGLES)) > 1.0 / 8.0]
    r = 1.0 / np.abs(np.sin(a))
    pts = np.stack([r * np.cos(a), r * np.sin(a)], axis=1)
    return grid, pts


def test_corridor_is_unconstrained_along_its_axis_without_penalty() -> None:
    grid, pts = _corridor()
    args = _args(grid, pts)
    shifts = np.arange(-6, 7) * RES
    poses = np.column_stack([shifts, np.zeros_like(shifts), np.zeros_like(shifts)])
    c = correlation(*args, poses)
    assert np.ptp(c) < 1e-9 * c.max()  # flat along the corridor: x is not observable
    across = correlation(*args, np.array([[0.0, RES, 0.0], [0.0, -RES, 0.0]]))
    assert np.all(across < c[0] - 10.0)  # but y is
    start = np.array([[2.0 * RES, 0.0, 0.0]])
    best, sc = window_search(*args, start, YAW_OFFSETS, 3, 0.0, 0.0)
    assert sc[0] == pytest.approx(c.max())
    # every shift along x ties with the returned pose: the zero-penalty result is arbitrary in x
    ties = correlation(*args, best + np.column_stack([np.arange(-3, 4) * RES, np.zeros((7, 2))]))
    np.testing.assert_allclose(ties, sc[0], rtol=1e-12)


@pytest.mark.parametrize("dx_cells", [-2.0, 2.0, 3.0])
def test_corridor_penalty_keeps_start_along_axis(dx_cells: float) -> None:
    grid, pts = _corridor()
    args = _args(grid, pts)
    pen_xy = 0.5 * 10.0 / 0.03**2  # as PFSlam sets it from temperature 10 and prior_xy 3 cm
    pen_yaw = 0.5 * 10.0 / np.deg2rad(1.0) ** 2
    start = np.array([[dx_cells * RES, 2.0 * RES, np.deg2rad(1.0)]])  # also off across and in yaw
    best, _ = window_search(*args, start, YAW_OFFSETS, 3, pen_xy, pen_yaw)
    assert abs(best[0, 0] - start[0, 0]) <= RES + 1e-12
    assert abs(best[0, 1]) <= RES + 1e-12  # across the corridor the scan still wins
    assert abs(best[0, 2]) <= np.deg2rad(0.5) + 1e-12
    ref, _ = refine_poses(*args, best, 10, 2.0 * RES)
    assert abs(ref[0, 0] - start[0, 0]) <= RES + 1e-9
    assert abs(ref[0, 1]) <= 0.01


def test_refinement_with_a_prior(scenes: list[tuple[np.ndarray, np.ndarray, OccupancyGrid]]) -> None:
    """The MAP polish (issue 12): zero penalties give exactly :func:`refine_poses`; with a prior
    the penalised objective never drops, and a dominant prior holds the pose."""
    from slam2d.matching.correlation import _refine

    rng = np.random.default_rng(11)
    for true, pts, grid in scenes[:8]:
        args = _args(grid, pts)
        pert = np.column_stack([rng.uniform(-2.0, 2.0, (6, 2)) * RES, np.deg2rad(rng.uniform(-2.0, 2.0, 6))])
        starts = true + pert
        plain, plain_sc = refine_poses(*args, starts, 10, 2.0 * RES)
        same, same_sc = _refine(*args, starts, 10, 2.0 * RES, starts, 0.0, 0.0)
        np.testing.assert_array_equal(plain, same)
        np.testing.assert_array_equal(plain_sc, same_sc)
        pen_xy, pen_yaw = 0.5 * 10.0 / 0.03**2, 0.5 * 10.0 / np.deg2rad(1.0) ** 2
        ref, ref_sc = _refine(*args, starts, 10, 2.0 * RES, starts, pen_xy, pen_yaw)
        d = ref - starts
        objective = ref_sc - pen_xy * (d[:, 0] ** 2 + d[:, 1] ** 2) - pen_yaw * wrap(d[:, 2]) ** 2
        assert np.all(objective >= smooth_correlation(*args, starts) - 1e-9)
        moved = np.hypot(*(ref[:, :2] - starts[:, :2]).T)
        assert np.all(moved <= 2.0 * RES + 1e-12)
        stiff, _ = _refine(*args, starts, 10, 2.0 * RES, starts, 1e6 * pen_xy, 1e6 * pen_yaw)
        assert np.abs(stiff - starts).max() < 1e-4  # a prior that dominates holds the pose


def test_weak_direction_prior() -> None:
    """Issue 12's polish prior on the weak directions only: in a corridor along x the scan carries
    no x information, so the prior is all along x; the polish still corrects an offset across."""
    from slam2d.matching.correlation import _refine, _weak_prior

    grid, pts = _corridor()
    score, ox, oy, res, _ = _args(grid, pts)
    pen = 0.5 * 10.0 / 0.03**2
    p00, p01, p11 = _weak_prior(score, ox, oy, 1.0 / res, pts, 0.3 * RES, 0.4 * RES, 0.0, pen, 0.1)
    assert p00 == pytest.approx(pen, rel=1e-6)
    assert abs(p01) < 1e-6 * pen and abs(p11) < 1e-6 * pen
    # Nothing below 0 % of the strongest direction: no prior at all.
    assert _weak_prior(score, ox, oy, 1.0 / res, pts, 0.3 * RES, 0.4 * RES, 0.0, pen, 0.0) == (0.0, 0.0, 0.0)
    prior = np.array([[0.0, 0.0, 0.0]])
    start = np.array([[0.0, 0.6 * RES, 0.0]])
    ref, _ = _refine(score, ox, oy, res, pts, start, 10, 2.0 * RES, prior, pen, 0.0, 0.1)
    assert abs(ref[0, 1]) < 0.2 * abs(start[0, 1])  # across: the scan wins
    assert abs(ref[0, 0]) < 1e-9  # along: held (no information, and the prior)
