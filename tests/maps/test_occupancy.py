"""Growing log-odds grid: growth keeps cells, scans of a known box world, views and clamping."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from slam2d.config import GridConfig
from slam2d.maps.grid import GridSpec
from slam2d.maps.occupancy import OccupancyGrid
from slam2d.sim.lidar import cast_rays, mark_visible

RES = 0.05


def box_world() -> tuple[GridSpec, np.ndarray]:
    """An 8 m x 6 m room with 0.1 m walls, a pillar and an L-shaped obstacle (truth, 0.05 m cells)."""
    spec = GridSpec(RES, -1.0, -1.0, 200, 160)
    occ = np.zeros(spec.shape, dtype=bool)

    def box(x0: float, y0: float, x1: float, y1: float) -> None:
        i0, i1 = round((x0 - spec.origin_x) / RES), round((x1 - spec.origin_x) / RES)
        j0, j1 = round((y0 - spec.origin_y) / RES), round((y1 - spec.origin_y) / RES)
        occ[j0:j1, i0:i1] = True

    box(0.0, 0.0, 8.0, 0.1)
    box(0.0, 5.9, 8.0, 6.0)
    box(0.0, 0.0, 0.1, 6.0)
    box(7.9, 0.0, 8.0, 6.0)
    box(3.0, 2.5, 3.4, 2.9)  # pillar
    box(5.5, 1.0, 6.5, 1.3)  # L obstacle
    box(5.5, 1.0, 5.8, 2.2)
    return spec, occ


POSES = np.array([[1.5, 1.5, 0.3], [6.5, 4.5, -2.0], [1.2, 4.8, 1.0], [4.5, 1.0, 2.5], [7.0, 2.5, 3.1]])


def scan_into(
    grid: OccupancyGrid, spec: GridSpec, occ: np.ndarray, pose: np.ndarray, max_range: float
) -> None:
    angles = np.linspace(-np.pi, np.pi, 2400, endpoint=False)
    r = cast_rays(occ, spec, pose, angles, max_range)
    hit = np.isfinite(r)
    rr = np.where(hit, r, max_range)
    pts = np.stack([rr * np.cos(angles), rr * np.sin(angles)], axis=1)
    grid.integrate_scan(pose, np.zeros(3), pts, hit)


def truth_on(grid: OccupancyGrid, spec: GridSpec, mask: np.ndarray) -> np.ndarray:
    """Resample a truth mask onto the occupancy grid's cells (same resolution, aligned lattice)."""
    out = np.zeros(grid.spec.shape, dtype=bool)
    iy, ix = np.nonzero(mask)
    xy = spec.cell_to_world(np.stack([ix, iy], axis=1))
    c = grid.spec.world_to_cell(xy)
    ok = grid.spec.contains(c)
    out[c[ok, 1], c[ok, 0]] = True
    return out


def test_box_world_scans_mark_walls_and_free_space() -> None:
    spec, occ = box_world()
    grid = OccupancyGrid(GridConfig(chunk_cells=32), center=(POSES[0, 0], POSES[0, 1]))
    for p in POSES:
        scan_into(grid, spec, occ, p, 20.0)
    angles = np.linspace(-np.pi, np.pi, 2400, endpoint=False)
    seen = mark_visible(occ, spec, POSES, angles, 20.0)
    surface = truth_on(grid, spec, occ & seen)  # wall cells some beam reaches
    walls = truth_on(grid, spec, occ)
    near_wall = ndimage.binary_dilation(walls, structure=np.ones((3, 3), dtype=bool))
    interior = truth_on(grid, spec, seen & ~occ) & ~near_wall  # seen free cells > 1 cell from walls
    ts = grid.three_state()
    marked = ts == 1
    marked_near = ndimage.binary_dilation(marked, structure=np.ones((3, 3), dtype=bool))
    hit_frac = marked_near[surface].mean()
    wrong_frac = marked[interior].mean()
    free_frac = (ts[interior] == 0).mean()
    assert surface.sum() > 500 and interior.sum() > 10000
    assert hit_frac >= 0.9, hit_frac
    assert wrong_frac <= 0.01, wrong_frac
    assert free_frac >= 0.95, free_frac
    # every occupied mark lies on (or next to) a real wall
    assert near_wall[marked].mean() >= 0.99
    # the grid grew to hold the whole room, in whole chunks
    x0, x1, y0, y1 = grid.spec.extent
    assert x0 <= 0.0 and x1 >= 8.0 and y0 <= 0.0 and y1 >= 6.0
    assert grid.spec.width % 32 == 0 and grid.spec.height % 32 == 0


def test_max_range_beams_create_no_occupied_cells() -> None:
    spec, occ = box_world()
    grid = OccupancyGrid(GridConfig(), center=(4.5, 4.0))
    pose = np.array([4.5, 4.0, 0.2])
    scan_into(grid, spec, occ, pose, 1.0)  # the room is wider than 1 m in every direction from here
    assert grid.logodds.max() <= 0.0
    assert (grid.three_state() == 0).sum() > 500
    # cells near the far end of the beams are free, cells beyond them unknown
    c = grid.spec.world_to_cell(np.array([[4.5 + 0.9, 4.0], [4.5 + 1.3, 4.0]]))
    assert grid.logodds[c[0, 1], c[0, 0]] < 0.0
    assert grid.logodds[c[1, 1], c[1, 0]] == 0.0


def test_no_return_beams_end_cell_free_but_hits_end_cell_occupied() -> None:
    grid = OccupancyGrid(GridConfig(), center=(0.0, 0.0))
    ends = np.array([[0.52, 0.01], [-0.01, 0.77]])
    grid.integrate(np.array([0.01, 0.01]), ends, np.array([True, False]))
    c = grid.spec.world_to_cell(ends)
    assert grid.logodds[c[0, 1], c[0, 0]] == pytest.approx(0.85)
    assert grid.logodds[c[1, 1], c[1, 0]] == pytest.approx(-0.4)


def test_views_consistent_with_logodds() -> None:
    spec, occ = box_world()
    grid = OccupancyGrid(GridConfig(), center=(1.5, 1.5))
    for p in POSES[:3]:
        scan_into(grid, spec, occ, p, 20.0)
    lo = grid.logodds.astype(np.float64)
    p = grid.probability()
    np.testing.assert_allclose(p, 1.0 / (1.0 + np.exp(-lo)), rtol=1e-12)
    ts = grid.three_state()
    assert set(np.unique(ts).tolist()) == {-1, 0, 1}
    np.testing.assert_array_equal(ts == 1, p > 0.5)
    np.testing.assert_array_equal(ts == 0, p < 0.5)
    np.testing.assert_array_equal(ts == -1, lo == 0.0)
    pu = grid.probability_with_unknown()
    np.testing.assert_array_equal(np.isnan(pu), lo == 0.0)
    np.testing.assert_allclose(pu[lo != 0.0], p[lo != 0.0])
    # a threshold moves weak evidence into "unknown"
    ts2 = grid.three_state(threshold=0.5)
    np.testing.assert_array_equal(ts2 == 1, lo > 0.5)
    np.testing.assert_array_equal(ts2 == 0, lo < -0.5)


def test_clamping_after_many_updates() -> None:
    spec, occ = box_world()
    cfg = GridConfig(l_min=-2.0, l_max=3.0)
    grid = OccupancyGrid(cfg, center=(1.5, 1.5))
    for _ in range(30):
        scan_into(grid, spec, occ, POSES[0], 20.0)
    assert grid.logodds.max() == np.float32(3.0)
    assert grid.logodds.min() == np.float32(-2.0)
    assert (grid.logodds == np.float32(3.0)).sum() > 100
    assert (grid.logodds == np.float32(-2.0)).sum() > 1000


@pytest.mark.parametrize("chunk", [8, 16, 64])
def test_growth_keeps_cells_in_place(chunk: int) -> None:
    cfg = GridConfig(resolution=0.1, chunk_cells=chunk)
    grid = OccupancyGrid(cfg, center=(0.33, -0.71))
    rng = np.random.default_rng(chunk)
    # mark a few cells with distinct values and remember their world positions
    flat = rng.choice(grid.spec.width * grid.spec.height, 5, replace=False)
    cells = np.stack([flat % grid.spec.width, flat // grid.spec.width], axis=1)
    vals = np.arange(1, 6, dtype=np.float32) * 0.5
    grid.logodds[cells[:, 1], cells[:, 0]] = vals
    xy = grid.spec.cell_to_world(cells)
    targets = [(-7.3, 0.013), (9.13, 0.2), (0.013, -12.6), (0.4, 5.05), (-20.03, 20.07), (30.01, -30.02)]
    for t in targets:
        old = grid.spec
        pt = np.array([t])
        assert grid.ensure_covers(pt)
        new = grid.spec
        assert new.resolution == old.resolution
        dx, dy = old.offset_in(new)
        assert dx >= 0 and dy >= 0
        assert dx % chunk == 0 and dy % chunk == 0
        assert (new.width - old.width - dx) % chunk == 0 and (new.height - old.height - dy) % chunk == 0
        # lattice kept: the old origin is a whole number of cells from the new one
        assert abs((old.origin_x - new.origin_x) / new.resolution - dx) < 1e-6
        assert new.contains(new.world_to_cell(pt)).all()
        c = new.world_to_cell(xy)
        np.testing.assert_array_equal(grid.logodds[c[:, 1], c[:, 0]], vals)
        assert np.count_nonzero(grid.logodds) == 5
        # a point already inside does not grow the grid
        assert not grid.ensure_covers(pt)
        assert grid.spec == new


def test_growth_covers_point_on_upper_edge() -> None:
    """A point exactly on the upper x / y edge of the grid lies outside it and must be covered."""
    grid = OccupancyGrid(GridConfig(), center=(0.0, 0.0))
    _, x1, _, y1 = grid.spec.extent
    for pt in (np.array([[x1, 0.0]]), np.array([[0.0, y1]])):
        grid.ensure_covers(pt)
        assert grid.spec.contains(grid.spec.world_to_cell(pt)).all(), (pt, grid.spec)


def test_growth_covers_point_that_rounds_onto_the_edge() -> None:
    """-8.5 + 176 * 0.1 rounds above 9.1, yet world_to_cell puts x = 9.1 in column 176 (outside)."""
    cfg = GridConfig(resolution=0.1, chunk_cells=16)
    grid = OccupancyGrid(cfg, spec=GridSpec(0.1, -8.5, -1.6, 176, 32))
    pt = np.array([[9.1, 0.2]])
    grid.ensure_covers(pt)
    assert grid.spec.contains(grid.spec.world_to_cell(pt)).all(), grid.spec
    # and integrating a beam that ends there marks its end cell
    grid.integrate(np.array([8.0, 0.2]), pt, np.array([True]))
    c = grid.spec.world_to_cell(pt)[0]
    assert grid.logodds[c[1], c[0]] > 0.0
