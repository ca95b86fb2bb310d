"""The RBPF's per-particle maps, one small class per map kind (``maps.map_type``).

:class:`~slam2d.filters.rbpf.RaoBlackwellizedPF` talks to its maps only through these: a
backend owns the particles' copy-on-write tiles, writes scans into them, scores scans against
them (the one scan matcher of :mod:`slam2d.matching.likelihood`, given the backend's cell model)
and renders a particle's map for the output.

* :class:`LogOddsBackend`: log-odds tiles (:mod:`slam2d.maps.tiled`), the end-point model.
* :class:`TsdfBackend`: TSDF tiles (:mod:`slam2d.maps.tiled_tsdf`), scored on ``|TSDF|``; the
  output map is the particle's TSDF (its three-state reading as the occupancy grid) and the
  final relocalisation searches the TSDF's evidence field ``1 - |TSDF|``.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from slam2d import geometry
from slam2d.config import SlamConfig
from slam2d.maps.grid import GridSpec
from slam2d.maps.occupancy import OccupancyGrid
from slam2d.maps.tiled import TiledMaps
from slam2d.maps.tiled_tsdf import TiledTsdf, incidence_cosines
from slam2d.maps.tsdf import TsdfGrid
from slam2d.matching.likelihood import LogOddsCells, propose, scan_likelihood
from slam2d.matching.tsdf_likelihood import TsdfCells

FloatArray = NDArray[np.float64]
Proposal = tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]
Rendered = tuple[OccupancyGrid, TsdfGrid | None]


class MapBackend(Protocol):
    """What the RBPF needs of its particles' maps."""

    @property
    def maps(self) -> TiledMaps:
        """The particles' tiles (resampling, memory, lattice)."""
        ...

    def integrate(
        self,
        poses: FloatArray,
        particles: range,
        T_rl: FloatArray,
        pts_laser: FloatArray,
        hit_mask: NDArray[np.bool_],
    ) -> None:
        """Write one scan (laser-frame end points ``(B, 2)``, ``hit_mask`` False = no return)
        into the maps of ``particles``, each at its robot pose ``poses[k]``."""
        ...

    def propose(
        self, pts: FloatArray, predicted: FloatArray, std: FloatArray, kernel: FloatArray
    ) -> Proposal:
        """:func:`slam2d.matching.likelihood.propose` for every particle on its own map."""
        ...

    def log_likelihood(self, k: int, pts: FloatArray, pose: FloatArray) -> float:
        """Log-likelihood of the robot-frame points ``pts`` at ``pose`` on particle ``k``'s map."""
        ...

    def render(self, k: int) -> Rendered:
        """Particle ``k``'s map for the output: ``(occupancy grid, its TSDF or None)``."""
        ...

    def score_field(self, rendered: Rendered) -> tuple[NDArray[np.float32], GridSpec]:
        """The score field ``(H, W)`` of a rendered map that the final relocalisation searches,
        and its lattice."""
        ...


class _TiledBackend:
    """The part the map kinds share: the proposal and the likelihood over :meth:`cells`."""

    def __init__(self, cfg: SlamConfig) -> None:
        self.cfg = cfg
        self.rc = cfg.rbpf

    def cells(self) -> LogOddsCells | TsdfCells:
        """The cell model over the current pools (rebuilt per call: pools grow)."""
        raise NotImplementedError

    @property
    def maps(self) -> TiledMaps:
        raise NotImplementedError

    def propose(
        self, pts: FloatArray, predicted: FloatArray, std: FloatArray, kernel: FloatArray
    ) -> Proposal:
        rc = self.rc
        return propose(
            self.cells(),
            self.maps.tables,
            pts,
            predicted,
            std,
            rc.sigma,
            rc.linear_step,
            rc.angular_step,
            rc.refinements,
            rc.gain,
            kernel,
        )

    def log_likelihood(self, k: int, pts: FloatArray, pose: FloatArray) -> float:
        _, ll, _ = scan_likelihood(
            self.cells(), self.maps.tables[k], pts, pose[0], pose[1], pose[2], self.rc.sigma
        )
        return float(ll)


class LogOddsBackend(_TiledBackend):
    """Log-odds copy-on-write tiles scored by the end-point model."""

    def __init__(self, cfg: SlamConfig, n: int, center: tuple[float, float]) -> None:
        super().__init__(cfg)
        self._maps = TiledMaps(cfg.grid, n, center=center)

    @property
    def maps(self) -> TiledMaps:
        return self._maps

    def cells(self) -> LogOddsCells:
        mp = self._maps
        return LogOddsCells(mp.pool, mp.origin_x, mp.origin_y, mp.cfg.resolution, self.rc.occ_threshold)

    def integrate(
        self,
        poses: FloatArray,
        particles: range,
        T_rl: FloatArray,
        pts_laser: FloatArray,
        hit_mask: NDArray[np.bool_],
    ) -> None:
        for k in particles:
            T_wl = geometry.compose(poses[k], T_rl)
            self._maps.integrate(k, T_wl[:2], geometry.transform_points(T_wl, pts_laser), hit_mask)

    def render(self, k: int) -> Rendered:
        return OccupancyGrid(self.cfg.grid, self._maps.spec, self._maps.logodds(k)), None

    def score_field(self, rendered: Rendered) -> tuple[NDArray[np.float32], GridSpec]:
        grid = rendered[0]
        return grid.score, grid.spec


class TsdfBackend(_TiledBackend):
    """TSDF copy-on-write tiles scored on the interpolated ``|TSDF|``."""

    def __init__(self, cfg: SlamConfig, n: int, center: tuple[float, float]) -> None:
        super().__init__(cfg)
        fs = self.rc.tsdf_free_space
        self._maps = TiledTsdf(cfg.grid, cfg.maps, n, center=center, free_space=fs)

    @property
    def maps(self) -> TiledTsdf:
        return self._maps

    def cells(self) -> TsdfCells:
        mp = self._maps
        mc = self.cfg.maps
        return TsdfCells(
            mp.values,
            mp.weights,
            mp.origin_x,
            mp.origin_y,
            mp.cfg.resolution,
            mc.tsdf_truncation,
            mc.tsdf_min_weight,
        )

    def integrate(
        self,
        poses: FloatArray,
        particles: range,
        T_rl: FloatArray,
        pts_laser: FloatArray,
        hit_mask: NDArray[np.bool_],
    ) -> None:
        # incidence cosines of the returns for the TSDF's normal projection (or None)
        cosines = incidence_cosines(pts_laser, hit_mask) if self.rc.tsdf_project_normals else None
        for k in particles:
            T_wl = geometry.compose(poses[k], T_rl)
            ends = geometry.transform_points(T_wl, pts_laser)
            self._maps.integrate(k, T_wl[:2], ends, hit_mask, cosines)

    def render(self, k: int) -> Rendered:
        tsdf = self._maps.tsdf(k)
        return tsdf.as_occupancy(self.cfg.grid), tsdf

    def score_field(self, rendered: Rendered) -> tuple[NDArray[np.float32], GridSpec]:
        tsdf = rendered[1]
        assert tsdf is not None
        return tsdf.evidence(), tsdf.spec


def make_backend(cfg: SlamConfig, n: int, center: tuple[float, float]) -> LogOddsBackend | TsdfBackend:
    """The backend for ``cfg.maps.map_type`` (``"tsdf"``: TSDF tiles; otherwise log-odds)."""
    if cfg.maps.map_type == "tsdf":
        return TsdfBackend(cfg, n, center)
    return LogOddsBackend(cfg, n, center)
