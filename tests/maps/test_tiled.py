"""Copy-on-write tiled particle maps against the dense occupancy grid, on simulated scans."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.typing import NDArray

from slam2d.config import GridConfig
from slam2d.kernels import COW_TILE as TILE
from slam2d.maps.grid import GridSpec
from slam2d.maps.occupancy import OccupancyGrid
from slam2d.maps.raycast import bresenham_cells
from slam2d.maps.tiled import TiledMaps
from slam2d.sim.lidar import cast_rays
from slam2d.sim.worlds import World, office_world

CFG = GridConfig()
TILE_BYTES = TILE * TILE * 4

Scan = tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]


@pytest.fixture(scope="module")
def world() -> World:
    return office_world(np.random.default_rng(7), resolution=0.05)


def random_pose(world: World, rng: np.random.Generator) -> NDArray[np.float64]:
    """A pose with sub-cell position inside the reachable free space."""
    iy, ix = np.nonzero(world.free_space)
    k = int(rng.integers(len(ix)))
    xy = world.spec.cell_to_world(np.array([ix[k], iy[k]])) + rng.uniform(-0.02, 0.02, 2)
    return np.array([xy[0], xy[1], rng.uniform(-np.pi, np.pi)])


def simulate(world: World, pose: NDArray[np.float64], max_range: float = 8.0, beams: int = 361) -> Scan:
    """``(origin (2,), end points (M, 2), hits (M,))`` in world metres; no-return beams end at max range."""
    angles = np.linspace(-np.pi, np.pi, beams, endpoint=False)
    r = cast_rays(world.occupied, world.spec, pose, angles, max_range)
    hits = np.isfinite(r)
    rr = np.where(hits, r, max_range)
    a = pose[2] + angles
    ends = pose[:2] + rr[:, None] * np.stack([np.cos(a), np.sin(a)], axis=1)
    return pose[:2].copy(), ends, hits


def scan_tiles(tm: TiledMaps, scan: Scan) -> set[tuple[int, int]]:
    """Tiles ``(ty, tx)`` crossed by the scan's Bresenham lines (independent of the map's marker)."""
    origin, ends, _ = scan
    o = tm.world_to_cell(origin[None, :])[0]
    out: set[tuple[int, int]] = set()
    for e in tm.world_to_cell(ends):
        cells = bresenham_cells(int(o[0]), int(o[1]), int(e[0]), int(e[1]))
        out.update(zip((cells[:, 1] // TILE).tolist(), (cells[:, 0] // TILE).tolist(), strict=True))
    return out


def check_refcounts(tm: TiledMaps) -> None:
    expect = np.bincount(tm.tables.ravel(), minlength=tm.pool.shape[0])
    expect[0] = 0
    np.testing.assert_array_equal(tm.refcount, expect)
    assert not np.any(tm.pool[0]), "the shared unknown tile was written"


def test_tiled_matches_dense_grid_exactly(world: World) -> None:
    rng = np.random.default_rng(1)
    tm = TiledMaps(CFG, 1, center=(15.0, 10.0), tiles=16)
    spec0 = tm.spec
    dense = OccupancyGrid(CFG, spec=GridSpec(CFG.resolution, tm.origin_x, tm.origin_y, 16 * TILE, 16 * TILE))
    n_miss = 0
    for _ in range(25):
        origin, ends, hits = simulate(world, random_pose(world, rng))
        n_miss += int((~hits).sum())
        tm.integrate(0, origin, ends, hits)
        dense.integrate(origin, ends, hits)
    assert tm.spec == spec0 and dense.spec == spec0  # neither grew: same lattice, same cells
    assert n_miss > 0  # no-return beams were exercised too
    got = tm.logodds(0)
    assert got.dtype == np.float32 and got.shape == dense.logodds.shape
    np.testing.assert_array_equal(got, dense.logodds)
    # the map holds real evidence of both signs, clamped
    assert (got > 0).sum() > 1000 and (got < 0).sum() > 50000
    assert got.max() <= CFG.l_max and got.min() >= CFG.l_min and np.any(got == np.float32(CFG.l_min))
    check_refcounts(tm)


def test_copy_on_write_resampling(world: World) -> None:
    rng = np.random.default_rng(2)
    tm = TiledMaps(CFG, 3, center=(15.0, 10.0), tiles=16)
    for k in range(3):
        for _ in range(3):
            tm.integrate(k, *simulate(world, random_pose(world, rng)))
    check_refcounts(tm)
    old = [tm.logodds(k) for k in range(3)]
    tm.resample(np.array([0, 0, 1]))
    check_refcounts(tm)
    np.testing.assert_array_equal(tm.tables[0], tm.tables[1])
    shared = tm.tables[0][tm.tables[0] > 0]
    assert shared.size > 0 and np.all(tm.refcount[shared] == 2)
    for k, a in enumerate([0, 0, 1]):
        np.testing.assert_array_equal(tm.logodds(k), old[a])

    tables_before = tm.tables.copy()
    before = [tm.logodds(k) for k in range(3)]
    scan = simulate(world, random_pose(world, rng))
    expect = OccupancyGrid(CFG, spec=tm.spec, logodds=before[1].copy())
    expect.integrate(*scan)
    tm.integrate(1, *scan)
    check_refcounts(tm)
    # only particle 1's map changed, exactly as the dense update says
    np.testing.assert_array_equal(tm.logodds(1), expect.logodds)
    assert not np.array_equal(tm.logodds(1), before[1])
    np.testing.assert_array_equal(tm.logodds(0), before[0])
    np.testing.assert_array_equal(tm.logodds(2), before[2])
    np.testing.assert_array_equal(tm.tables[[0, 2]], tables_before[[0, 2]])
    # particle 1 got private copies of exactly the touched tiles (all were shared or unknown)
    touched = scan_tiles(tm, scan)
    changed = {(int(y), int(x)) for y, x in zip(*np.nonzero(tm.tables[1] != tables_before[1]), strict=True)}
    assert changed == touched and len(touched) >= 4
    new = np.array([tm.tables[1][t] for t in sorted(touched)])
    assert len(set(new.tolist())) == len(touched)
    assert np.all(tm.refcount[new] == 1)
    assert not np.isin(new, tm.tables[[0, 2]]).any()
    was_shared = np.array([tables_before[1][t] for t in sorted(touched)])
    was_shared = was_shared[was_shared > 0]
    assert np.all(tm.refcount[was_shared] == 1)  # now held by particle 0 alone

    # tiles nobody references any more go back to the free list ...
    tm.resample(np.array([1, 1, 1]))
    check_refcounts(tm)
    used = set(np.unique(tm.tables).tolist()) - {0}
    assert set(tm._free) == set(range(1, tm.pool.shape[0])) - used
    assert tm.memory_bytes() == len(used) * TILE_BYTES + tm.tables.nbytes
    assert len(tm._free) >= len(touched)
    # ... and are reused (overwritten by the copy) for the next private tiles, without growing the pool
    cap = tm.pool.shape[0]
    base = tm.logodds(0)
    scan = simulate(world, random_pose(world, rng))
    expect = OccupancyGrid(CFG, spec=tm.spec, logodds=base.copy())
    expect.integrate(*scan)
    n_touched = len(scan_tiles(tm, scan))
    assert n_touched <= len(tm._free)
    free_before = set(tm._free)
    tm.integrate(0, *scan)
    check_refcounts(tm)
    assert tm.pool.shape[0] == cap
    reused = set(np.unique(tm.tables[0][tm.tables[0] != tm.tables[1]]).tolist())
    assert len(reused) == n_touched and reused <= free_before
    np.testing.assert_array_equal(tm.logodds(0), expect.logodds)
    np.testing.assert_array_equal(tm.logodds(1), base)
    np.testing.assert_array_equal(tm.logodds(2), base)


def _cells_by_world(tm: TiledMaps, k: int) -> tuple[NDArray[np.float64], NDArray[np.float32]]:
    dense = tm.logodds(k)
    iy, ix = np.nonzero(dense)
    return tm.spec.cell_to_world(np.stack([ix, iy], axis=1)), dense[iy, ix]


def _lookup(tm: TiledMaps, k: int, xy: NDArray[np.float64]) -> NDArray[np.float32]:
    c = tm.world_to_cell(xy)
    assert np.all(tm.spec.contains(c))
    return tm.logodds(k)[c[:, 1], c[:, 0]]


def test_growth_keeps_cells_in_place(world: World) -> None:
    tm = TiledMaps(CFG, 2, center=(2.0, 10.0), tiles=2)
    spec0 = tm.spec
    tm.integrate(0, *simulate(world, np.array([2.0, 10.0, 0.0]), max_range=2.5))
    tm.integrate(1, *simulate(world, np.array([2.3, 9.6, 1.0]), max_range=2.5))
    assert tm.spec == spec0  # fitted inside the initial 2 x 2 tiles
    before = [_cells_by_world(tm, k) for k in range(2)]
    assert all(v.size > 500 for _, v in before)

    # far east (grows right) and far south (grows down: the origin moves)
    tm.integrate(0, *simulate(world, np.array([25.0, 10.0, 0.0]), max_range=4.0))
    tm.integrate(0, *simulate(world, np.array([3.0, 1.5, 0.5]), max_range=4.0))
    spec1 = tm.spec
    assert tm.tables.shape[0] == 2 and spec1.width > 25.0 / CFG.resolution and spec1.height > spec0.height
    assert spec1.origin_y < spec0.origin_y
    dx, dy = spec0.offset_in(spec1)
    assert dx % TILE == 0 and dy % TILE == 0 and dy > 0
    assert spec1.origin_y == pytest.approx(spec0.origin_y - dy * CFG.resolution, abs=1e-9)
    check_refcounts(tm)
    for k in range(2):
        xy, vals = before[k]
        np.testing.assert_array_equal(_lookup(tm, k, xy), vals)
    # same cell index in the old lattice, shifted by whole tiles
    old1 = np.zeros(spec0.shape, dtype=np.float32)
    c = spec0.world_to_cell(before[1][0])
    old1[c[:, 1], c[:, 0]] = before[1][1]
    np.testing.assert_array_equal(tm.logodds(1)[dy : dy + spec0.height, dx : dx + spec0.width], old1)
    # particle 1 only grew its table: everything outside the old window is unknown
    grown1 = tm.logodds(1).copy()
    grown1[dy : dy + spec0.height, dx : dx + spec0.width] = 0.0
    assert not np.any(grown1)
    # the far scans landed where they were cast
    far = _lookup(tm, 0, np.array([[25.0, 10.0], [3.0, 1.5]]))
    assert np.all(far < 0)


def test_memory_shared_after_resampling(world: World) -> None:
    rng = np.random.default_rng(4)
    tm = TiledMaps(CFG, 1, center=(15.0, 10.0), tiles=16)
    for _ in range(10):
        tm.integrate(0, *simulate(world, random_pose(world, rng)))
    single = tm.memory_bytes()
    n_tiles = int(np.count_nonzero(tm.tables[0]))
    assert single == n_tiles * TILE_BYTES + tm.tables.nbytes and n_tiles >= 20
    ref = tm.logodds(0)
    tm.resample(np.zeros(30, dtype=np.int64))
    check_refcounts(tm)
    many = tm.memory_bytes()
    assert many <= 1.1 * (n_tiles * TILE_BYTES) + tm.tables.nbytes
    assert many <= 1.1 * single + tm.tables.nbytes
    assert many < 2 * single  # vs. 30 x single for private copies
    assert np.all(tm.refcount[tm.tables[0][tm.tables[0] > 0]] == 30)
    for k in (0, 17, 29):
        np.testing.assert_array_equal(tm.logodds(k), ref)
