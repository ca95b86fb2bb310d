"""Log-odds occupancy grid that grows as the robot explores.

The grid starts small around the first scan and is enlarged (in blocks of ``chunk_cells``) to
cover every new beam, so memory follows the explored area, not a fixed 3000 x 3000 array.
Log-odds are float32 and clamped to ``[l_min, l_max]``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from slam2d import geometry
from slam2d.config import GridConfig
from slam2d.kernels import SCORE_TILE_SHIFT
from slam2d.maps.grid import GridSpec
from slam2d.maps.likelihood import kernel_weights, refresh_tiles, tiles_shape
from slam2d.maps.raycast import integrate_beams

FloatArray = NDArray[np.float64]


class OccupancyGrid:
    """A growing log-odds grid. ``logodds`` is ``(height, width)`` float32 indexed ``[iy, ix]``."""

    def __init__(
        self,
        cfg: GridConfig,
        spec: GridSpec | None = None,
        logodds: NDArray[np.float32] | None = None,
        center: tuple[float, float] = (0.0, 0.0),
    ):
        self.cfg = cfg
        if spec is None:
            n = cfg.chunk_cells
            r = cfg.resolution
            ox = np.floor(center[0] / r) * r - n * r / 2.0
            oy = np.floor(center[1] / r) * r - n * r / 2.0
            spec = GridSpec(r, float(ox), float(oy), n, n)
        self.spec = spec
        self.logodds = np.zeros(spec.shape, dtype=np.float32) if logodds is None else logodds
        if self.logodds.shape != spec.shape:
            raise ValueError(f"log-odds shape {self.logodds.shape} does not match grid {spec.shape}")
        self._weights = kernel_weights(cfg.score_radius_cells, cfg.score_sigma_cells)
        self._score = np.zeros(spec.shape, dtype=np.float32)
        self._dirty = np.ones(tiles_shape(spec.shape), dtype=bool)

    def copy(self) -> OccupancyGrid:
        return OccupancyGrid(self.cfg, self.spec, self.logodds.copy())

    @property
    def score(self) -> NDArray[np.float32]:
        """``(H, W)`` smoothed occupied evidence in [0, 1] (see :mod:`slam2d.maps.likelihood`), up to date."""
        if self._dirty.any():
            refresh_tiles(self.logodds, self._score, self._dirty, self._weights, self.cfg.l_max)
        return self._score

    def ensure_covers(self, points: FloatArray, margin: float = 0.0) -> bool:
        """Grow the grid so every ``(N, 2)`` world point (m) lies inside; returns True if it grew."""
        if points.size == 0:
            return False
        xmin, ymin = points.min(axis=0) - margin
        xmax, ymax = points.max(axis=0) + margin
        corners = np.array([[xmin, ymin], [xmax, ymax]])
        if bool(np.all(self.spec.contains(self.spec.world_to_cell(corners)))):
            return False
        new = self.spec.covering(
            float(xmin), float(xmax), float(ymin), float(ymax), self.cfg.chunk_cells, self.cfg.max_cells
        )
        grown = np.zeros(new.shape, dtype=np.float32)
        dx, dy = self.spec.offset_in(new)
        grown[dy : dy + self.spec.height, dx : dx + self.spec.width] = self.logodds
        self.spec = new
        self.logodds = grown
        self._score = np.zeros(new.shape, dtype=np.float32)
        self._dirty = np.ones(tiles_shape(new.shape), dtype=bool)
        return True

    def integrate(self, origin: FloatArray, endpoints: FloatArray, hits: NDArray[np.bool_]) -> None:
        """Ray-cast beams from the sensor position ``origin`` (2,) to ``endpoints`` ``(M, 2)`` (world, m).

        ``hits[k]`` False marks a no-return beam: free space along it, no occupied end.
        """
        allpts = np.vstack([endpoints, origin[None, :]])
        self.ensure_covers(allpts, margin=self.spec.resolution)
        o = self.spec.world_to_cell(origin[None, :])[0]
        ends = self.spec.world_to_cell(endpoints)
        c = self.cfg
        integrate_beams(
            self.logodds,
            int(o[0]),
            int(o[1]),
            ends,
            np.ascontiguousarray(hits),
            c.l_free,
            c.l_occ,
            c.l_min,
            c.l_max,
            self._dirty,
            SCORE_TILE_SHIFT,
        )

    def integrate_scan(
        self, pose: FloatArray, T_robot_laser: FloatArray, pts_laser: FloatArray, hits: NDArray[np.bool_]
    ) -> None:
        """Integrate beam end points ``(M, 2)`` given in the laser frame from robot pose ``pose`` (3,)."""
        T_world_laser = geometry.compose(pose, T_robot_laser)
        ends = geometry.transform_points(T_world_laser, pts_laser)
        self.integrate(T_world_laser[:2], ends, hits)

    def probability(self) -> FloatArray:
        """``(H, W)`` occupancy probability, 0.5 where unknown."""
        return 1.0 / (1.0 + np.exp(-self.logodds.astype(np.float64)))

    def three_state(self, threshold: float = 0.0) -> NDArray[np.int8]:
        """``(H, W)`` int8: -1 unknown (log-odds exactly 0), 0 free, 1 occupied (log-odds > threshold)."""
        out = np.full(self.spec.shape, -1, dtype=np.int8)
        out[self.logodds < -threshold] = 0
        out[self.logodds > threshold] = 1
        return out

    def probability_with_unknown(self) -> FloatArray:
        """Occupancy probability with NaN where the cell was never observed (for image writers)."""
        p = self.probability()
        p[self.logodds == 0] = np.nan
        return p
