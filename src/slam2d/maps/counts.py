"""Hit/miss counting map (the GMapping report §4.3.1; the "counting model" of reflection probabilities).

Every beam adds a *miss* to each cell its Bresenham line passes through before the end cell and a
*hit* to the end cell of a real return; a no-return beam (cleared up to a cap) adds misses only,
its end cell included. A cell's occupancy estimate is its hit fraction ``hits / (hits + misses)``
(the maximum-likelihood reflection probability); cells no beam reached are unknown. Counts are
``(H, W)`` int32 arrays indexed ``[iy, ix]`` on a :class:`GridSpec` that grows with the scans.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from slam2d import geometry
from slam2d.maps.grid import GridSpec, grow_to_cover
from slam2d.maps.raycast import line_into, max_line_length

FloatArray = NDArray[np.float64]
CHUNK = 64


@njit(cache=True)
def count_beams(
    hits: NDArray[np.int32],
    misses: NDArray[np.int32],
    x0: int,
    y0: int,
    ends: NDArray[np.int64],
    is_hit: NDArray[np.bool_],
) -> None:
    """Add the beams from cell ``(x0, y0)`` to ``ends`` ``(M, 2)`` cells to the counts in place
    (``is_hit[k]`` False: a no-return beam, misses only). Cells outside the arrays are ignored."""
    h, w = hits.shape
    buf = np.empty((max_line_length(x0, y0, ends), 2), dtype=np.int64)
    for k in range(ends.shape[0]):
        n = line_into(x0, y0, ends[k, 0], ends[k, 1], buf)
        last = n - 1 if is_hit[k] else n
        for j in range(last):
            x = buf[j, 0]
            y = buf[j, 1]
            if 0 <= x < w and 0 <= y < h:
                misses[y, x] += 1
        if is_hit[k]:
            x = ends[k, 0]
            y = ends[k, 1]
            if 0 <= x < w and 0 <= y < h:
                hits[y, x] += 1


class CountingGrid:
    """Per-cell hit and miss counters (``(H, W)`` int32) of all beams integrated so far."""

    def __init__(
        self,
        spec: GridSpec,
        hits: NDArray[np.int32] | None = None,
        misses: NDArray[np.int32] | None = None,
    ) -> None:
        self.spec = spec
        self.hits = np.zeros(spec.shape, np.int32) if hits is None else hits
        self.misses = np.zeros(spec.shape, np.int32) if misses is None else misses
        if self.hits.shape != spec.shape or self.misses.shape != spec.shape:
            raise ValueError("count arrays do not match the grid shape")

    @classmethod
    def empty(cls, resolution: float, center: tuple[float, float] = (0.0, 0.0)) -> CountingGrid:
        """An empty map of ``CHUNK`` x ``CHUNK`` cells around ``center`` (m), grown on demand."""
        ox = math.floor(center[0] / resolution) * resolution - CHUNK * resolution / 2.0
        oy = math.floor(center[1] / resolution) * resolution - CHUNK * resolution / 2.0
        return cls(GridSpec(resolution, float(ox), float(oy), CHUNK, CHUNK))

    def integrate(self, origin: FloatArray, endpoints: FloatArray, hits: NDArray[np.bool_]) -> None:
        """Count the beams from sensor position ``origin`` (2,) to ``endpoints`` ``(M, 2)`` (world, m);
        ``hits[k]`` False marks a no-return beam (misses only)."""
        ends = np.asarray(endpoints, dtype=np.float64).reshape(-1, 2)
        o = np.asarray(origin, dtype=np.float64)[:2]
        if not (np.all(np.isfinite(ends)) and np.all(np.isfinite(o))):
            raise ValueError("hit/miss counting needs finite sensor positions and end points")
        if ends.shape[0] == 0:
            return
        self.spec, layers = grow_to_cover(
            self.spec, [self.hits, self.misses], np.vstack([ends, o[None, :]]), self.spec.resolution, CHUNK
        )
        self.hits, self.misses = layers[0], layers[1]  # type: ignore[assignment]
        oc = self.spec.world_to_cell(o[None, :])[0]
        count_beams(
            self.hits,
            self.misses,
            int(oc[0]),
            int(oc[1]),
            self.spec.world_to_cell(ends),
            np.ascontiguousarray(hits, dtype=np.bool_),
        )

    def integrate_scan(
        self, pose: FloatArray, T_robot_laser: FloatArray, pts_laser: FloatArray, hits: NDArray[np.bool_]
    ) -> None:
        """Count end points ``(M, 2)`` given in the laser frame from robot pose ``pose`` (3,)."""
        T_world_laser = geometry.compose(pose, T_robot_laser)
        self.integrate(T_world_laser[:2], geometry.transform_points(T_world_laser, pts_laser), hits)

    def visits(self) -> NDArray[np.int64]:
        """``(H, W)`` number of beams that reached each cell."""
        return self.hits.astype(np.int64) + self.misses

    def probability_with_unknown(self) -> FloatArray:
        """``(H, W)`` hit fraction ``hits / (hits + misses)``, NaN where no beam reached the cell."""
        v = self.visits()
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(v > 0, self.hits / np.maximum(v, 1), np.nan)

    def three_state(self, threshold: float) -> NDArray[np.int8]:
        """``(H, W)`` int8: -1 never reached, 1 where the hit fraction is at least ``threshold``, else 0."""
        p = self.probability_with_unknown()
        out = np.full(self.spec.shape, -1, dtype=np.int8)
        known = np.isfinite(p)
        out[known] = 0
        out[known & (p >= threshold)] = 1
        return out
