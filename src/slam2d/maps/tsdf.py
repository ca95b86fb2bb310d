"""2D truncated signed distance field (the GMapping report §3.3.2; Cartographer's TSDF option).

Each cell holds the weighted running average ``TSDF`` of the signed distances ``tsdf_i`` that the
beams passing near it measured, normalised by the truncation ``t`` to ``[-1, 1]``, and its weight
``W`` (one per observation, capped at ``max_weight``):

    sdf_i(x)  = r_i - d_i(x)                      (beam range minus the cell centre's distance along
                                                    the beam: > 0 in front of the surface)
    tsdf_i(x) = max(-1, min(1, sdf_i(x) / t))
    TSDF_i(x) = (W_{i-1}(x) TSDF_{i-1}(x) + w_i tsdf_i(x)) / (W_{i-1}(x) + w_i),   w_i = 1

Only the band ``|sdf| <= t`` around each return is updated (as Cartographer does without its
free-space option); no-return beams carry no surface and are ignored. The surface is the zero
level set: it is extracted between 4-neighbour cells whose values change sign, at the linearly
interpolated zero crossing (sub-cell). Arrays are ``(H, W)`` float32 indexed ``[iy, ix]`` on a
:class:`GridSpec` that grows as scans reach past it.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from slam2d import geometry
from slam2d.config import GridConfig, MapsConfig
from slam2d.maps.grid import GridSpec, grow_to_cover
from slam2d.maps.occupancy import OccupancyGrid
from slam2d.maps.raycast import line_into

FloatArray = NDArray[np.float64]
CHUNK = 64


@njit(cache=True, inline="always")
def beam_band(
    ox: float,
    oy: float,
    res: float,
    sx: float,
    sy: float,
    px: float,
    py: float,
    trunc: float,
    buf: NDArray[np.int64],
) -> tuple[int, float, float, float]:
    """The cells of the band ``r - h .. r + h`` (``h`` = ``trunc``, m along the beam) of the beam
    from ``(sx, sy)`` to the return ``(px, py)`` (world, m) on the lattice with cell (0, 0) at
    ``(ox, oy)``: written into ``buf`` as ``(ix, iy)`` rows. Returns ``(n, r, ux, uy)``: cells
    written, range, beam direction (``n`` = 0 for a zero-length beam). ``buf`` needs
    ``int(2 h / res) + 4`` rows."""
    ex = px - sx
    ey = py - sy
    r = math.sqrt(ex * ex + ey * ey)
    if r <= 0.0:
        return 0, r, 0.0, 0.0
    ux = ex / r
    uy = ey / r
    s0 = max(r - trunc, 0.0)
    s1 = r + trunc
    x0 = int(math.floor((sx + s0 * ux - ox) / res))
    y0 = int(math.floor((sy + s0 * uy - oy) / res))
    x1 = int(math.floor((sx + s1 * ux - ox) / res))
    y1 = int(math.floor((sy + s1 * uy - oy) / res))
    return line_into(x0, y0, x1, y1, buf), r, ux, uy


@njit(cache=True, inline="always")
def fuse(value: float, weight: float, obs: float, max_weight: float) -> tuple[float, float]:
    """The GMapping report §3.3.2's weighted running average: a cell's ``(value, weight)`` after the
    observation ``obs`` (truncated distance / t, weight 1), the weight capped at ``max_weight``."""
    wn = weight + 1.0
    return (weight * value + obs) / wn, (wn if wn < max_weight else max_weight)


@njit(cache=True, inline="always")
def band_sdf(
    ox: float, oy: float, res: float, sx: float, sy: float, ix: int, iy: int, r: float, ux: float, uy: float
) -> float:
    """Signed distance (m) of cell ``(ix, iy)``'s centre along the beam of range ``r``, direction
    ``(ux, uy)`` from ``(sx, sy)``: > 0 in front of the return."""
    cx = ox + (ix + 0.5) * res - sx
    cy = oy + (iy + 0.5) * res - sy
    return r - (cx * ux + cy * uy)


@njit(cache=True)
def integrate_tsdf(
    values: NDArray[np.float32],
    weights: NDArray[np.float32],
    ox: float,
    oy: float,
    res: float,
    sx: float,
    sy: float,
    ends: FloatArray,
    hits: NDArray[np.bool_],
    trunc: float,
    max_weight: float,
) -> int:
    """Integrate the returns from sensor position ``(sx, sy)`` to ``ends`` ``(M, 2)`` (world, m) into
    ``values`` / ``weights`` in place; returns the number of cell updates. Cells outside are skipped."""
    h, w = values.shape
    nbuf = int(2.0 * trunc / res) + 4
    buf = np.empty((nbuf, 2), dtype=np.int64)
    count = 0
    for k in range(ends.shape[0]):
        if not hits[k]:
            continue
        n, r, ux, uy = beam_band(ox, oy, res, sx, sy, ends[k, 0], ends[k, 1], trunc, buf)
        for j in range(n):
            ix = buf[j, 0]
            iy = buf[j, 1]
            if ix < 0 or ix >= w or iy < 0 or iy >= h:
                continue
            sdf = band_sdf(ox, oy, res, sx, sy, ix, iy, r, ux, uy)
            if sdf > trunc or sdf < -trunc:
                continue
            values[iy, ix], weights[iy, ix] = fuse(values[iy, ix], weights[iy, ix], sdf / trunc, max_weight)
            count += 1
    return count


class TsdfGrid:
    """A growing 2D TSDF: ``values`` (normalised signed distance in [-1, 1], > 0 in free space) and
    ``weights`` (observations), both ``(height, width)`` float32 ``[iy, ix]`` on ``spec``."""

    def __init__(
        self,
        spec: GridSpec,
        truncation: float,
        max_weight: float = 1000.0,
        min_weight: float = 1.0,
        values: NDArray[np.float32] | None = None,
        weights: NDArray[np.float32] | None = None,
    ) -> None:
        if not truncation > 0.0:
            raise ValueError(f"truncation must be positive, got {truncation}")
        self.spec = spec
        self.truncation = float(truncation)
        self.max_weight = float(max_weight)
        self.min_weight = float(min_weight)
        self.values = np.zeros(spec.shape, np.float32) if values is None else values
        self.weights = np.zeros(spec.shape, np.float32) if weights is None else weights
        if self.values.shape != spec.shape or self.weights.shape != spec.shape:
            raise ValueError("TSDF arrays do not match the grid shape")

    @classmethod
    def from_config(
        cls, cfg: MapsConfig, resolution: float, center: tuple[float, float] = (0.0, 0.0)
    ) -> TsdfGrid:
        """An empty TSDF of ``CHUNK`` x ``CHUNK`` cells around ``center`` (m), grown on demand."""
        ox = math.floor(center[0] / resolution) * resolution - CHUNK * resolution / 2.0
        oy = math.floor(center[1] / resolution) * resolution - CHUNK * resolution / 2.0
        spec = GridSpec(resolution, float(ox), float(oy), CHUNK, CHUNK)
        return cls(spec, cfg.tsdf_truncation, cfg.tsdf_max_weight, cfg.tsdf_min_weight)

    def integrate(self, origin: FloatArray, endpoints: FloatArray, hits: NDArray[np.bool_]) -> int:
        """Integrate the beams from sensor position ``origin`` (2,) to ``endpoints`` ``(M, 2)`` (world,
        m); ``hits[k]`` False marks a no-return beam (ignored). Returns the number of cell updates."""
        ends = np.ascontiguousarray(endpoints, dtype=np.float64).reshape(-1, 2)
        h = np.ascontiguousarray(hits, dtype=np.bool_)
        if not np.all(np.isfinite(ends)) or not np.all(np.isfinite(origin)):
            raise ValueError("TSDF integration needs finite sensor positions and end points")
        sel = ends[h]
        if sel.shape[0] == 0:
            return 0
        pts = np.vstack([sel, np.asarray(origin, dtype=np.float64)[None, :2]])
        self.spec, layers = grow_to_cover(
            self.spec, [self.values, self.weights], pts, self.truncation + 2 * self.spec.resolution, CHUNK
        )
        self.values, self.weights = layers[0], layers[1]  # type: ignore[assignment]
        s = self.spec
        return int(
            integrate_tsdf(
                self.values,
                self.weights,
                s.origin_x,
                s.origin_y,
                s.resolution,
                float(origin[0]),
                float(origin[1]),
                ends,
                h,
                self.truncation,
                self.max_weight,
            )
        )

    def integrate_scan(
        self, pose: FloatArray, T_robot_laser: FloatArray, pts_laser: FloatArray, hits: NDArray[np.bool_]
    ) -> int:
        """Integrate end points ``(M, 2)`` given in the laser frame from robot pose ``pose`` (3,)."""
        T_world_laser = geometry.compose(pose, T_robot_laser)
        return self.integrate(T_world_laser[:2], geometry.transform_points(T_world_laser, pts_laser), hits)

    def observed(self) -> NDArray[np.bool_]:
        """``(H, W)`` cells with at least ``min_weight`` observations."""
        return self.weights >= self.min_weight

    def surface_points(self) -> FloatArray:
        """``(K, 2)`` world points (m) of the zero crossings between observed 4-neighbours.

        A crossing counts where the values change sign and differ by at most 1.5: the distances
        are measured along the beams, so grazing beams make steps above ``res / t`` between
        neighbours, but a step near 2 is the jump between the truncated sides (+1 / -1) of two
        different surfaces, not a surface.
        """
        v = self.values.astype(np.float64)
        ok = self.observed()
        s = self.spec
        jump = 1.5
        iy, ix = np.mgrid[0 : s.height, 0 : s.width]
        cx = s.origin_x + (ix + 0.5) * s.resolution
        cy = s.origin_y + (iy + 0.5) * s.resolution
        out = []
        for sl_a, sl_b in (
            ((slice(None), slice(None, -1)), (slice(None), slice(1, None))),
            ((slice(None, -1), slice(None)), (slice(1, None), slice(None))),
        ):
            va, vb = v[sl_a], v[sl_b]
            m = ok[sl_a] & ok[sl_b] & ((va > 0.0) != (vb > 0.0)) & (np.abs(va - vb) <= jump)
            a = va[m]
            f = a / (a - vb[m])
            xa, ya = cx[sl_a][m], cy[sl_a][m]
            xb, yb = cx[sl_b][m], cy[sl_b][m]
            out.append(np.stack([xa + f * (xb - xa), ya + f * (yb - ya)], axis=1))
        return np.vstack(out) if out else np.zeros((0, 2))

    def surface_cells(self) -> NDArray[np.bool_]:
        """``(H, W)`` cells that hold a zero-crossing point."""
        mask = np.zeros(self.spec.shape, dtype=bool)
        c = self.spec.world_to_cell(self.surface_points())
        c = c[self.spec.contains(c)]
        mask[c[:, 1], c[:, 0]] = True
        return mask

    def evidence(self) -> NDArray[np.float32]:
        """``(H, W)`` float32 surface evidence ``1 - |TSDF|`` on observed cells, 0 elsewhere: 1 on the
        surface, falling linearly to 0 at the truncation distance (the score field that the
        correlative window search and the Gauss-Newton refinement maximise, Cartographer's TSDF
        matching cost ``|TSDF|`` turned into a score)."""
        ev = np.where(self.observed(), 1.0 - np.minimum(np.abs(self.values), 1.0), 0.0)
        return ev.astype(np.float32)

    def as_occupancy(self, cfg: GridConfig) -> OccupancyGrid:
        """The :meth:`three_state` reading as a log-odds grid (``l_max`` on surface cells, ``l_min``
        on free cells, 0 unknown): the ``map.*`` output of an estimator whose map is this TSDF."""
        state = self.three_state()
        lo = np.where(state == 1, cfg.l_max, np.where(state == 0, cfg.l_min, 0.0)).astype(np.float32)
        return OccupancyGrid(cfg, self.spec, lo)

    def three_state(self) -> NDArray[np.int8]:
        """``(H, W)`` int8 occupancy read from the TSDF: 1 on the surface cells, 0 on the other
        observed cells whose centre lies more than one cell in front of a surface, -1 elsewhere
        (unobserved, behind a surface, or too close to tell)."""
        out = np.full(self.spec.shape, -1, dtype=np.int8)
        out[self.observed() & (self.values * self.truncation > self.spec.resolution)] = 0
        out[self.surface_cells()] = 1
        return out
