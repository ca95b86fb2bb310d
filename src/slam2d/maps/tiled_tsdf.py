"""Per-particle TSDF maps on copy-on-write tiles (the RBPF's map with ``maps.map_type: tsdf``).

:class:`TiledTsdf` is a :class:`~slam2d.maps.tiled.TiledMaps` with two channels per tile: the
normalised TSDF value in [-1, 1] (> 0 in front of the surface) and its weight (observations,
capped at ``maps.tsdf_max_weight``). A scan is integrated as :func:`slam2d.maps.tsdf.integrate_tsdf`
does it for one dense grid (the same band cells and the same weighted running average, seed 003
§3.3.2), but only the tiles the bands touch are made private to the particle. Geometry and tile
sharing are :mod:`slam2d.maps.tiled`'s.

Optionally (``cos_incidence``, Cartographer's ``project_sdf_distance_to_scan_normal``) the signed
distance along the beam is projected onto the surface normal, ``sdf = (r - d) cos(a)`` with ``a``
the angle between the beam and the normal at the return (:func:`incidence_cosines`), and the band
is lengthened along the beam to ``t / cos(a)`` so that it spans ``+-t`` along the normal: the
TSDF then holds perpendicular distances whatever the viewpoint, and a wall seen at a grazing
angle gets a band as wide as one seen head-on (``cos(a)`` is floored at :data:`MIN_COS`).

Optionally (``free_space``, Cartographer's ``update_free_space``) every cell between the sensor
and the start of a return's band is also updated with the observation ``+1`` (free, truncated),
so that surfaces seen once and crossed later by beams (people, noise) fade away as they do in the
log-odds grid, and the TSDF knows free space.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from slam2d.config import GridConfig, MapsConfig
from slam2d.geometry import estimate_normals
from slam2d.kernels import COW_TILE_MASK, COW_TILE_SHIFT, mark_tile, tile_of
from slam2d.maps.raycast import line_into
from slam2d.maps.tiled import TiledMaps, mark_ray_tiles
from slam2d.maps.tsdf import TsdfGrid, band_sdf, beam_band, fuse

FloatArray = NDArray[np.float64]

MIN_COS = 0.3
"""Floor of the incidence cosine: the band along a grazing beam is at most ``t / 0.3`` long."""
NORMAL_NEIGHBOURS = 7
"""Returns (with itself) over which a return's normal is fitted (PCA, :func:`estimate_normals`)."""


def incidence_cosines(points: FloatArray, hits: NDArray[np.bool_]) -> FloatArray:
    """``(M,)`` cosine of the angle between each beam and the surface normal at its return, for end
    points ``(M, 2)`` in the sensor frame (sensor at the origin); floored at :data:`MIN_COS`, 1 for
    no-return beams and where fewer than 3 returns exist."""
    out = np.ones(points.shape[0])
    sel = np.flatnonzero(hits)
    if sel.shape[0] < 3:
        return out
    p = np.asarray(points, dtype=np.float64)[sel]
    nrm = estimate_normals(p, k=NORMAL_NEIGHBOURS)
    r = np.linalg.norm(p, axis=1)
    ok = r > 0
    c = np.ones(sel.shape[0])
    c[ok] = np.abs(np.einsum("ni,ni->n", nrm[ok], p[ok])) / r[ok]
    out[sel] = np.clip(c, MIN_COS, 1.0)
    return out


@njit(cache=True)
def _mark_band_tiles(
    ox: float,
    oy: float,
    res: float,
    sx: float,
    sy: float,
    ends: FloatArray,
    hits: NDArray[np.bool_],
    cosines: FloatArray,
    trunc: float,
    touched: NDArray[np.bool_],
) -> None:
    """Flag every tile that a return's band ``r - t / cos .. r + t / cos`` passes through."""
    buf = np.empty((int(2.0 * trunc / (MIN_COS * res)) + 4, 2), dtype=np.int64)
    for k in range(ends.shape[0]):
        if not hits[k]:
            continue
        half = trunc / cosines[k]
        n, _, _, _ = beam_band(ox, oy, res, sx, sy, ends[k, 0], ends[k, 1], half, buf)
        for j in range(n):
            mark_tile(touched, buf[j, 0], buf[j, 1], COW_TILE_SHIFT)


@njit(cache=True)
def _integrate_tsdf_tiled(
    values: NDArray[np.float32],
    weights: NDArray[np.float32],
    table: NDArray[np.int32],
    ox: float,
    oy: float,
    res: float,
    sx: float,
    sy: float,
    ends: FloatArray,
    hits: NDArray[np.bool_],
    cosines: FloatArray,
    trunc: float,
    max_weight: float,
) -> int:
    """:func:`slam2d.maps.tsdf.integrate_tsdf` on the tiles ``table`` of the pools ``values`` /
    ``weights`` ``(capacity, 64, 64)``, the distances along beam ``k`` scaled by ``cosines[k]`` (all
    1: exactly the dense kernel's update); cells in tile 0 (shared, unknown) or outside are skipped."""
    buf = np.empty((int(2.0 * trunc / (MIN_COS * res)) + 4, 2), dtype=np.int64)
    count = 0
    for k in range(ends.shape[0]):
        if not hits[k]:
            continue
        ck = cosines[k]
        n, r, ux, uy = beam_band(ox, oy, res, sx, sy, ends[k, 0], ends[k, 1], trunc / ck, buf)
        for j in range(n):
            ix = buf[j, 0]
            iy = buf[j, 1]
            t = tile_of(table, ix, iy)
            if t <= 0:  # outside, or the shared unknown tile
                continue
            sdf = band_sdf(ox, oy, res, sx, sy, ix, iy, r, ux, uy) * ck
            if sdf > trunc or sdf < -trunc:
                continue
            cy = iy & COW_TILE_MASK
            cx = ix & COW_TILE_MASK
            values[t, cy, cx], weights[t, cy, cx] = fuse(
                values[t, cy, cx], weights[t, cy, cx], sdf / trunc, max_weight
            )
            count += 1
    return count


@njit(cache=True)
def _free_space_tiled(
    values: NDArray[np.float32],
    weights: NDArray[np.float32],
    table: NDArray[np.int32],
    ox: float,
    oy: float,
    res: float,
    sx: float,
    sy: float,
    ends: FloatArray,
    hits: NDArray[np.bool_],
    cosines: FloatArray,
    trunc: float,
    max_weight: float,
) -> int:
    """Update every cell from the sensor cell up to (not including) the first cell of each
    return's band with the observation ``+1``; returns the number of cell updates."""
    x0 = int(math.floor((sx - ox) / res))
    y0 = int(math.floor((sy - oy) / res))
    m = ends.shape[0]
    band0 = np.empty((m, 2), dtype=np.int64)
    longest = 1
    for k in range(m):
        ex = ends[k, 0] - sx
        ey = ends[k, 1] - sy
        r = math.sqrt(ex * ex + ey * ey)
        ux = ex / r if r > 0.0 else 0.0
        uy = ey / r if r > 0.0 else 0.0
        s0 = max(r - trunc / cosines[k], 0.0)  # as in beam_band: the band's first cell
        band0[k, 0] = int(math.floor((sx + s0 * ux - ox) / res))
        band0[k, 1] = int(math.floor((sy + s0 * uy - oy) / res))
        longest = max(longest, max(abs(band0[k, 0] - x0), abs(band0[k, 1] - y0)) + 1)
    buf = np.empty((longest, 2), dtype=np.int64)
    count = 0
    for k in range(m):
        if not hits[k]:
            continue
        n = line_into(x0, y0, band0[k, 0], band0[k, 1], buf)
        for j in range(n - 1):
            ix = buf[j, 0]
            iy = buf[j, 1]
            t = tile_of(table, ix, iy)
            if t <= 0:  # outside, or the shared unknown tile
                continue
            cy = iy & COW_TILE_MASK
            cx = ix & COW_TILE_MASK
            values[t, cy, cx], weights[t, cy, cx] = fuse(
                values[t, cy, cx], weights[t, cy, cx], 1.0, max_weight
            )
            count += 1
    return count


class TiledTsdf(TiledMaps):
    """The TSDFs of ``n`` particles: channel 0 the value, channel 1 the weight, per tile."""

    VALUE = 0
    WEIGHT = 1

    def __init__(
        self,
        cfg: GridConfig,
        maps_cfg: MapsConfig,
        n: int,
        center: tuple[float, float] = (0.0, 0.0),
        tiles: int = 4,
        free_space: bool = False,
    ):
        super().__init__(cfg, n, center, tiles, channels=2)
        self.maps_cfg = maps_cfg
        self.truncation = float(maps_cfg.tsdf_truncation)
        self.free_space = free_space

    @property
    def values(self) -> NDArray[np.float32]:
        """Value channel of the pool ``(capacity, 64, 64)``."""
        return self.pools[self.VALUE]

    @property
    def weights(self) -> NDArray[np.float32]:
        """Weight channel of the pool ``(capacity, 64, 64)``."""
        return self.pools[self.WEIGHT]

    def integrate(
        self,
        k: int,
        origin: FloatArray,
        endpoints: FloatArray,
        hits: NDArray[np.bool_],
        cos_incidence: FloatArray | None = None,
    ) -> None:
        """Integrate the returns of one scan into particle ``k``'s TSDF (world metres; ``hits``
        False = no return, ignored); ``cos_incidence`` ``(M,)`` in [:data:`MIN_COS`, 1]
        (:func:`incidence_cosines`) projects the distances onto the surface normals, ``None``
        keeps them along the beams."""
        ends = np.ascontiguousarray(endpoints, dtype=np.float64).reshape(-1, 2)
        h = np.ascontiguousarray(hits, dtype=np.bool_)
        sel = ends[h]
        if sel.shape[0] == 0:
            return
        if cos_incidence is None:
            cosines = np.ones(ends.shape[0])
            t = self.truncation + self.cfg.resolution
        else:
            cosines = np.clip(np.ascontiguousarray(cos_incidence, dtype=np.float64), MIN_COS, 1.0)
            t = self.truncation / MIN_COS + self.cfg.resolution
        self.ensure_covers(np.vstack([sel - t, sel + t, origin[None, :2]]))
        touched = np.zeros(self.tables.shape[1:], dtype=np.bool_)
        r = self.cfg.resolution
        sx, sy = float(origin[0]), float(origin[1])
        _mark_band_tiles(self.origin_x, self.origin_y, r, sx, sy, ends, h, cosines, self.truncation, touched)
        mw = float(self.maps_cfg.tsdf_max_weight)
        if self.free_space:
            o = self.world_to_cell(np.asarray(origin, dtype=np.float64)[None, :2])[0]
            mark_ray_tiles(int(o[0]), int(o[1]), self.world_to_cell(sel), touched)
            self.make_private(k, touched)
            _free_space_tiled(
                self.values,
                self.weights,
                self.tables[k],
                self.origin_x,
                self.origin_y,
                r,
                sx,
                sy,
                ends,
                h,
                cosines,
                self.truncation,
                mw,
            )
        else:
            self.make_private(k, touched)
        _integrate_tsdf_tiled(
            self.values,
            self.weights,
            self.tables[k],
            self.origin_x,
            self.origin_y,
            r,
            sx,
            sy,
            ends,
            h,
            cosines,
            self.truncation,
            mw,
        )

    def tsdf(self, k: int) -> TsdfGrid:
        """Particle ``k``'s TSDF as one dense :class:`TsdfGrid` on :attr:`spec` (for output)."""
        m = self.maps_cfg
        return TsdfGrid(
            self.spec,
            m.tsdf_truncation,
            m.tsdf_max_weight,
            m.tsdf_min_weight,
            self.dense(k, self.VALUE),
            self.dense(k, self.WEIGHT),
        )
