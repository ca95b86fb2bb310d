"""Per-particle occupancy maps that share storage: copy-on-write tiles.

All particles' maps live in one pool of ``64 x 64`` tiles with one or more float32 channels
(log-odds: one; the TSDF of :mod:`slam2d.maps.tiled_tsdf`: value and weight). A particle's map is
just a table ``(tiles_y, tiles_x)`` of tile indices into the pool (the same index in every
channel); index 0 is the shared all-unknown (all-zero) tile and is never written. Resampling
copies the small tables, not the grids. Before a particle writes a scan, the tiles the scan
touches are made private to it (copied if shared). Tile reference counts are recomputed from the
tables after every resampling, so tiles no particle uses any more return to the free list.

Geometry (:mod:`slam2d.kernels`): cell ``(ix, iy)`` of the common lattice lies in tile
``(ix >> 6, iy >> 6)`` at ``(iy & 63, ix & 63)``; the lattice's cell (0, 0) has its lower-left corner at world
``(origin_x, origin_y)`` metres. The table grows (all particles alike) when a scan reaches past it.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

from slam2d.config import GridConfig
from slam2d.kernels import COW_TILE, COW_TILE_MASK, COW_TILE_SHIFT, mark_tile, tile_of
from slam2d.maps.grid import GridSpec, check_extent
from slam2d.maps.raycast import line_into, max_line_length

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@njit(cache=True)
def mark_ray_tiles(x0: int, y0: int, ends: NDArray[np.int64], touched: NDArray[np.bool_]) -> None:
    """Flag every tile that the Bresenham lines from (x0, y0) to ``ends`` pass through."""
    buf = np.empty((max_line_length(x0, y0, ends), 2), dtype=np.int64)
    for k in range(ends.shape[0]):
        n = line_into(x0, y0, ends[k, 0], ends[k, 1], buf)
        for j in range(n):
            mark_tile(touched, buf[j, 0], buf[j, 1], COW_TILE_SHIFT)


@njit(cache=True, inline="always")
def _add(
    pool: NDArray[np.float32], table: NDArray[np.int32], x: int, y: int, dl: float, lo: float, hi: float
) -> None:
    t = tile_of(table, x, y)
    if t > 0:
        v = pool[t, y & COW_TILE_MASK, x & COW_TILE_MASK] + dl
        pool[t, y & COW_TILE_MASK, x & COW_TILE_MASK] = min(max(v, lo), hi)


@njit(cache=True)
def _integrate_tiled(
    pool: NDArray[np.float32],
    table: NDArray[np.int32],
    x0: int,
    y0: int,
    ends: NDArray[np.int64],
    hits: NDArray[np.bool_],
    l_free: float,
    l_occ: float,
    l_min: float,
    l_max: float,
) -> None:
    """Ray-cast beams into the tiled map ``table`` (free cells first, then occupied end cells),
    with the same rules as :func:`slam2d.maps.raycast.integrate_beams`."""
    buf = np.empty((max_line_length(x0, y0, ends), 2), dtype=np.int64)
    for k in range(ends.shape[0]):
        n = line_into(x0, y0, ends[k, 0], ends[k, 1], buf)
        if hits[k]:
            n -= 1
        for j in range(n):
            _add(pool, table, buf[j, 0], buf[j, 1], l_free, l_min, l_max)
    for k in range(ends.shape[0]):
        if hits[k]:
            _add(pool, table, ends[k, 0], ends[k, 1], l_occ, l_min, l_max)


class TiledMaps:
    """The maps of ``n`` particles over one pool of copy-on-write tiles.

    ``pools`` holds ``channels`` arrays ``(capacity, 64, 64)`` float32 that share the tile indices;
    ``pool`` is channel 0 (the log-odds of :meth:`integrate`).
    """

    def __init__(
        self,
        cfg: GridConfig,
        n: int,
        center: tuple[float, float] = (0.0, 0.0),
        tiles: int = 4,
        channels: int = 1,
    ):
        self.cfg = cfg
        r = cfg.resolution
        self.origin_x = float(np.floor(center[0] / r) * r - tiles * COW_TILE * r / 2)
        self.origin_y = float(np.floor(center[1] / r) * r - tiles * COW_TILE * r / 2)
        self.tables = np.zeros((n, tiles, tiles), dtype=np.int32)
        self.pools = [np.zeros((64, COW_TILE, COW_TILE), dtype=np.float32) for _ in range(channels)]
        self.refcount = np.zeros(64, dtype=np.int64)
        self._free: list[int] = list(range(63, 0, -1))

    # -- geometry ----------------------------------------------------------------------
    @property
    def pool(self) -> NDArray[np.float32]:
        """Channel 0 of the tile pool, ``(capacity, 64, 64)``."""
        return self.pools[0]

    @property
    def n(self) -> int:
        return int(self.tables.shape[0])

    @property
    def spec(self) -> GridSpec:
        """The common lattice covered by the tables."""
        th, tw = self.tables.shape[1:]
        return GridSpec(self.cfg.resolution, self.origin_x, self.origin_y, tw * COW_TILE, th * COW_TILE)

    def world_to_cell(self, pts: FloatArray) -> IntArray:
        r = self.cfg.resolution
        return np.floor((pts - np.array([self.origin_x, self.origin_y])) / r).astype(np.int64)

    def ensure_covers(self, pts: FloatArray) -> None:
        """Grow every table (by whole tiles, with margin) so the world points ``(N, 2)`` are inside."""
        cells = self.world_to_cell(pts)
        r = self.cfg.resolution
        lo_xy, hi_xy = pts.min(axis=0), pts.max(axis=0)
        check_extent(
            min(float(lo_xy[0]), self.origin_x),
            max(float(hi_xy[0]), self.origin_x + self.tables.shape[2] * (1 << COW_TILE_SHIFT) * r),
            min(float(lo_xy[1]), self.origin_y),
            max(float(hi_xy[1]), self.origin_y + self.tables.shape[1] * (1 << COW_TILE_SHIFT) * r),
            r,
            self.cfg.max_cells,
        )
        th, tw = self.tables.shape[1:]
        lo = cells.min(axis=0) >> COW_TILE_SHIFT
        hi = cells.max(axis=0) >> COW_TILE_SHIFT
        left = max(0, -int(lo[0]))
        down = max(0, -int(lo[1]))
        right = max(0, int(hi[0]) - (tw - 1))
        up = max(0, int(hi[1]) - (th - 1))
        if left == right == down == up == 0:
            return
        pad = 2  # grow a little more than needed, so growth is rare
        left, right, down, up = (v + pad if v else 0 for v in (left, right, down, up))
        self.tables = np.pad(self.tables, ((0, 0), (down, up), (left, right)))
        r = self.cfg.resolution
        self.origin_x -= left * COW_TILE * r
        self.origin_y -= down * COW_TILE * r

    # -- storage -----------------------------------------------------------------------
    def _alloc(self, count: int) -> NDArray[np.int64]:
        while len(self._free) < count:
            cap = self.pool.shape[0]
            self.pools = [np.concatenate([p, np.zeros_like(p)]) for p in self.pools]
            self.refcount = np.concatenate([self.refcount, np.zeros(cap, dtype=np.int64)])
            self._free.extend(range(2 * cap - 1, cap - 1, -1))
        out = np.array([self._free.pop() for _ in range(count)], dtype=np.int64)
        return out

    def make_private(self, k: int, touched: NDArray[np.bool_]) -> None:
        """Give particle ``k`` its own copy of every touched tile that is shared or unknown."""
        table = self.tables[k]
        idx = table[touched]
        need = (idx == 0) | (self.refcount[idx] > 1)
        if not np.any(need):
            return
        old = idx[need]
        new = self._alloc(int(need.sum()))
        for p in self.pools:
            p[new] = p[old]
        np.subtract.at(self.refcount, old[old > 0], 1)
        self.refcount[new] = 1
        idx[need] = new
        table[touched] = idx

    def integrate(self, k: int, origin: FloatArray, endpoints: FloatArray, hits: NDArray[np.bool_]) -> None:
        """Ray-cast one scan into particle ``k``'s map (world metres; ``hits`` False = no return)."""
        self.ensure_covers(np.vstack([endpoints, origin[None, :]]))
        o = self.world_to_cell(origin[None, :])[0]
        ends = self.world_to_cell(endpoints)
        touched = np.zeros(self.tables.shape[1:], dtype=np.bool_)
        mark_ray_tiles(int(o[0]), int(o[1]), ends, touched)
        self.make_private(k, touched)
        c = self.cfg
        _integrate_tiled(
            self.pool,
            self.tables[k],
            int(o[0]),
            int(o[1]),
            ends,
            np.ascontiguousarray(hits),
            c.l_free,
            c.l_occ,
            c.l_min,
            c.l_max,
        )

    def resample(self, ancestors: NDArray[np.int64]) -> None:
        """Particle ``i`` takes over the map of particle ``ancestors[i]`` (tables copied, tiles shared)."""
        self.tables = self.tables[ancestors].copy()
        self.refcount = np.bincount(self.tables.ravel(), minlength=self.pool.shape[0]).astype(np.int64)
        self.refcount[0] = 0
        self._free = [int(i) for i in np.flatnonzero(self.refcount == 0)[::-1] if i != 0]

    def logodds(self, k: int) -> NDArray[np.float32]:
        """Particle ``k``'s map as one dense ``(H, W)`` log-odds array (for output)."""
        return self.dense(k, 0)

    def dense(self, k: int, channel: int) -> NDArray[np.float32]:
        """Channel ``channel`` of particle ``k``'s map as one dense ``(H, W)`` array on :attr:`spec`."""
        table = self.tables[k]
        th, tw = table.shape
        tiles = self.pools[channel][table]  # (th, tw, 64, 64)
        dense = tiles.transpose(0, 2, 1, 3).reshape(th * COW_TILE, tw * COW_TILE)
        return np.ascontiguousarray(dense)

    def memory_bytes(self) -> int:
        """Bytes of tile storage in use (tiles referenced by some particle) plus the tables."""
        used = int(np.count_nonzero(self.refcount))
        return used * COW_TILE * COW_TILE * 4 * len(self.pools) + int(self.tables.nbytes)
