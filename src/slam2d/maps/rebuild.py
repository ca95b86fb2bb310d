"""Rebuild a map from scans with known poses by any method, and the TSDF output of estimators.

Methods (``METHODS``): ``logodds`` (the estimators' inverse-model grid, :mod:`.occupancy`), ``map``
(the MAP grid of the GMapping report Fig. 5, :mod:`.map_estimate`), ``tsdf`` (:mod:`.tsdf`) and ``counts``
(hit/miss counting, :mod:`.counts`). Each yields a :class:`BuiltMap`: a three-state grid (for the
ROS map and for scoring) and a float image (for the PNG).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from slam2d.config import SlamConfig
from slam2d.maps.counts import CountingGrid
from slam2d.maps.grid import GridSpec
from slam2d.maps.map_estimate import map_occupancy_grid
from slam2d.maps.occupancy import OccupancyGrid
from slam2d.maps.tsdf import TsdfGrid
from slam2d.maps.world_scans import WorldScan
from slam2d.types import Frame

FloatArray = NDArray[np.float64]

METHODS = ("map", "logodds", "tsdf", "counts")


@dataclass(frozen=True, eq=False)
class BuiltMap:
    """A rebuilt map.

    Attributes:
        method: one of :data:`METHODS`.
        spec: grid geometry.
        state: ``(H, W)`` int8, -1 unknown, 0 free, 1 occupied.
        image: ``(H, W)`` occupancy in [0, 1], NaN unknown (the PNG; for ``tsdf`` the TSDF itself is
            in ``tsdf``).
        tsdf: the TSDF for method ``tsdf``.
        seconds: wall time of the build; ``stats``: method-specific figures.
    """

    method: str
    spec: GridSpec
    state: NDArray[np.int8]
    image: FloatArray
    tsdf: TsdfGrid | None = None
    seconds: float = 0.0
    stats: dict[str, Any] = field(default_factory=dict)


def build_tsdf(scans: Sequence[WorldScan], cfg: SlamConfig) -> TsdfGrid:
    """The TSDF (cell size ``grid.resolution``) of ``scans``."""
    c = scans[0].origin if scans else np.zeros(2)
    t = TsdfGrid.from_config(cfg.maps, cfg.grid.resolution, (float(c[0]), float(c[1])))
    for s in scans:
        t.integrate(s.origin, s.ends, s.hits)
    return t


def build_map(method: str, scans: Sequence[WorldScan], cfg: SlamConfig) -> BuiltMap:
    """Build the map of ``scans`` (world frame) with ``method`` at ``cfg.grid.resolution``."""
    if method not in METHODS:
        raise ValueError(f"unknown map method {method!r}; choose one of {', '.join(METHODS)}")
    if not scans:
        raise ValueError("no scans to build a map from")
    t0 = time.perf_counter()
    res = cfg.grid.resolution
    c0 = (float(scans[0].origin[0]), float(scans[0].origin[1]))
    if method == "logodds":
        g = OccupancyGrid(cfg.grid, center=c0)
        for s in scans:
            g.integrate(s.origin, s.ends, s.hits)
        prob = g.probability_with_unknown()
        from slam2d.maps.grid import to_three_state

        return BuiltMap(method, g.spec, to_three_state(prob), prob, seconds=time.perf_counter() - t0)
    if method == "counts":
        k = CountingGrid.empty(res, c0)
        for s in scans:
            k.integrate(s.origin, s.ends, s.hits)
        state = k.three_state(cfg.maps.counts_threshold)
        return BuiltMap(method, k.spec, state, k.probability_with_unknown(), seconds=time.perf_counter() - t0)
    if method == "tsdf":
        t = build_tsdf(scans, cfg)
        state = t.three_state()
        img = np.where(state < 0, np.nan, state.astype(np.float64))
        tstats = {"surface_points": int(t.surface_points().shape[0])}
        return BuiltMap(method, t.spec, state, img, t, time.perf_counter() - t0, tstats)
    est = map_occupancy_grid(scans, res, cfg.maps)
    stats: dict[str, Any] = {
        "sweeps": est.sweeps,
        "changes": est.flips,
        "converged": est.converged,
        "log_posterior": est.log_posterior,
        "incidences": est.incidences,
    }
    return BuiltMap(
        method,
        est.spec,
        est.state,
        est.probability_with_unknown(),
        seconds=time.perf_counter() - t0,
        stats=stats,
    )


def frames_on_trajectory(
    frames: Sequence[Frame], stamps: FloatArray, poses: FloatArray, tol: float = 1e-4
) -> tuple[list[Frame], FloatArray]:
    """The frames whose stamp has a trajectory pose within ``tol`` s, and those poses ``(K, 3)``."""
    st = np.asarray(stamps, dtype=np.float64)
    if st.shape[0] == 0 or not frames:
        return [], np.zeros((0, 3))
    fs = np.array([f.stamp for f in frames])
    idx = (
        np.clip(np.searchsorted(st, fs), 1, max(st.shape[0] - 1, 1))
        if st.shape[0] > 1
        else np.zeros(fs.shape[0], dtype=np.int64)
    )
    left = np.clip(idx - 1, 0, st.shape[0] - 1)
    pick = np.where(np.abs(st[left] - fs) <= np.abs(st[idx] - fs), left, idx)
    ok = np.abs(st[pick] - fs) <= tol
    keep = np.flatnonzero(ok)
    return [frames[int(i)] for i in keep], np.asarray(poses, dtype=np.float64)[pick[keep]]
