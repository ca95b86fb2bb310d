"""Localizing in a saved graph: ``slam2d localize`` when ``--map`` is a run folder whose
``state.npz`` holds a graph estimator (slam_toolbox's localization mode).

1. The global start: the Monte Carlo filter of :mod:`~slam2d.localization.session` until it has
   converged on ``localize.converge_updates`` updates in a row at one place, at scan ``k0``;
   or ``--initial-pose`` at scan 0, once the first scans fit the map there
   (:func:`initial_pose_fits`; a kidnapped start, a pose far off, falls back to the filter).
2. Then the saved graph's open session is closed, its nodes optionally frozen (a strong prior on
   each, :meth:`PoseGraph.add_prior`), a new session started at the pose of scan ``k0``, and the
   frames ``k0..`` are fed to the graph estimator: its per-scan tracked pose (causal, what the
   robot has online) is the localization from ``k0`` on, the filter's before. The graph's
   tracking is the mapper's: odometry-fault monitor, wide ICP, correlative and every-heading
   searches, local registration on the old local maps, loop closures into them. The graph in
   memory grows temporary local maps of this session; the map's files are never written.
3. A watchdog: a sustained poor fit of the scans to the old map image starts a global search
   (the filter); a converged hypothesis that fits much better, consistently and far from the
   tracked pose ends the session and starts a new one there (:class:`_GraphWatchdog`;
   ``localize.graph_watchdog``, off by default: it relocalized wrongly on MIT CSAIL).

This module knows the graph only by the calls it makes (:class:`SessionGraph`), so that the
localization layer does not import the graph estimators.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from slam2d.config import SlamConfig
from slam2d.geometry import between, compose
from slam2d.localization.likelihood_field import LikelihoodField
from slam2d.localization.mcl import MonteCarloLocalizer
from slam2d.localization.session import LocalizationResult, _Session, run_localizer
from slam2d.localization.tracker import ScanTracker, old_map_points
from slam2d.sensors.preprocess import robot_hits, subsample
from slam2d.types import Frame

FloatArray = NDArray[np.float64]

__all__ = ["SessionGraph", "freeze_graph", "initial_pose_fits", "localize_in_graph"]


class SessionGraph(Protocol):
    """What :func:`localize_in_graph` needs of a graph estimator (``GraphSlam``)."""

    graph: Any  # its PoseGraph (``poses``, ``n_nodes``, ``add_prior``)

    def end_session(self) -> None: ...

    def start_session(self, pose: ArrayLike, sigma: tuple[float, float] = ...) -> None: ...

    def update(self, frame: Frame) -> Any: ...


def freeze_graph(graph: SessionGraph, sigma_xy: float, sigma_yaw: float) -> int:
    """A prior at its current estimate on every node of ``graph``'s pose graph (std ``sigma_xy``
    m, ``sigma_yaw`` rad), so that a new session cannot bend the saved map; returns the count."""
    pg = graph.graph
    poses = np.array(pg.poses, dtype=np.float64)
    sigma = np.array([sigma_xy, sigma_xy, sigma_yaw])
    for k in range(pg.n_nodes):
        pg.add_prior(k, poses[k], sigma)
    return int(pg.n_nodes)


def initial_pose_fits(
    frames: Sequence[Frame], tracker: ScanTracker, cfg: SlamConfig, pose: ArrayLike
) -> tuple[bool, float]:
    """Whether the first ``localize.initial_check_scans`` scans with returns, tracked from
    ``pose`` (3,), fit the old map: their mean fit (within twice ``fit_distance``) at least
    ``localize.initial_min_fit``. Returns the verdict and the mean fit."""
    lc = cfg.localize
    tracker.reset(pose)
    fits: list[float] = []
    for f in frames:
        if len(fits) >= lc.initial_check_scans:
            break
        hits = robot_hits(f.scan, cfg.laser)
        if hits.shape[0] == 0:
            continue
        st = tracker.step(hits, np.asarray(f.odom, dtype=np.float64))
        fits.append(tracker.old_fit(subsample(hits, lc.max_beams), st.pose, 2.0 * lc.fit_distance))
    tracker.reset(None)
    mean = float(np.mean(fits)) if fits else 0.0
    return mean >= lc.initial_min_fit, mean


class _GraphLocalizer:
    """The per-scan state of :func:`localize_in_graph`: the filter (``_Session``) until it has
    converged, then the graph's session with its watchdog."""

    def __init__(
        self, graph: SessionGraph, fld: LikelihoodField, cfg: SlamConfig, start: FloatArray | None
    ) -> None:
        self.graph = graph
        self.cfg = cfg
        self.lc = cfg.localize
        self.filter = _Session(fld, cfg, None) if start is None else None
        self.fit_tracker = ScanTracker(old_map_points(fld), fld, self.lc)
        self.pending = start  # where the graph's session starts at the next scan
        self.active = False
        self.frozen = 0
        self.updates = self.resamples = 0
        self.streak = 0  # consecutive converged filter updates agreeing on one place
        self.last_fit = float("nan")
        self.sessions: list[int] = []
        self.watch = _GraphWatchdog(self)

    def open_session(self, pose: FloatArray, index: int) -> None:
        """End the graph's current session and start one at ``pose`` with the next frame."""
        self.graph.end_session()
        if self.lc.freeze_map and not self.frozen:
            self.frozen = freeze_graph(
                self.graph, self.lc.freeze_sigma_xy, float(np.deg2rad(self.lc.freeze_sigma_yaw_deg))
            )
        sigma = (self.lc.session_sigma_xy, float(np.deg2rad(self.lc.session_sigma_yaw_deg)))
        self.graph.start_session(pose, sigma)
        self.sessions.append(index)
        self.active = True

    def step(self, frame: Frame, index: int) -> tuple[FloatArray, bool]:
        """The pose of ``frame`` and whether its scan was matched."""
        if not self.active and self.pending is None:
            pose = self._filter(frame)
            if self.pending is None:
                return pose, False
        if self.pending is not None:
            self.open_session(self.pending, index)
            self.pending = None
        est = self.graph.update(frame)
        pose = np.asarray(est.pose, dtype=np.float64).copy()
        hits = robot_hits(frame.scan, self.cfg.laser)
        pts = subsample(hits, self.lc.max_beams)
        self.last_fit = self.fit_tracker.old_fit(pts, pose, 2.0 * self.lc.fit_distance)
        if self.lc.graph_watchdog and hits.shape[0]:
            self.watch.update(hits, pts, np.asarray(frame.odom, dtype=np.float64), pose, index)
        return pose, bool(est.matched)

    def _filter(self, frame: Frame) -> FloatArray:
        """One scan of the global start: the filter's update when due; once it has converged on
        ``converge_updates`` updates in a row to one place (within ``cluster_radius``, carried by
        the odometry), the pose, refined by one ICP against the map image, is where the graph's
        session starts (``pending``). Returns the filter's pose of the scan."""
        f = self.filter
        assert f is not None and f.mcl is not None
        hits = robot_hits(frame.scan, self.cfg.laser)
        odom = np.asarray(frame.odom, dtype=np.float64)
        if not (f._due(odom) and hits.shape[0] > 0):
            return f._filter_pose(odom)
        carried = None
        if f.est is not None and f.update_odom is not None:
            carried = compose(f.est.pose, between(f.update_odom, odom))
        est = f.filter_step(f.mcl, hits, odom)
        f.est, f.update_odom = est, odom
        f.updates += 1
        if not f.mcl.converged(est):
            self.streak = 0
        elif (
            carried is not None
            and self.streak
            and float(np.hypot(*(est.pose[:2] - carried[:2]))) <= self.lc.cluster_radius
        ):
            self.streak += 1
        else:
            self.streak = 1
        if self.streak < self.lc.converge_updates:
            return est.pose.copy()
        tr = self.fit_tracker
        tr.reset(est.pose, odom)
        st = tr.step(hits, odom)
        tr.reset(None)
        self.pending = (st.pose if st.matched else est.pose).copy()
        self.updates, self.resamples = f.updates, f.resamples
        self.filter = None
        return self.pending.copy()

    @property
    def n_updates(self) -> int:
        """Filter updates (the running filter's, or the global start's once handed over)."""
        return self.updates if self.filter is None else self.filter.updates

    @property
    def n_resamples(self) -> int:
        return self.resamples if self.filter is None else self.filter.resamples

    @property
    def particles(self) -> int:
        running: MonteCarloLocalizer | None = None
        if self.filter is not None:
            running = self.filter.mcl
        elif self.watch.search is not None:
            running = self.watch.search
        return 0 if running is None else len(running)


class _GraphWatchdog:
    """The graph path's watchdog: a moving average of the tracked scans' fit to the old map
    image below ``lost_fit`` for ``lost_updates`` scans starts a global search (a filter); its
    converged hypothesis fitting at least ``relocalize_min_fit`` and ``relocalize_margin``
    better than the tracked pose, ``relocalize_min_distance`` away, for ``relocalize_updates``
    filter updates in a row ends the graph's session and starts a new one there."""

    def __init__(self, owner: _GraphLocalizer) -> None:
        self.o = owner
        self.avg: float | None = None
        self.lost = 0
        self.search: MonteCarloLocalizer | None = None
        self.helper: _Session | None = None
        self.age = 0
        self.better = 0
        self.searches = 0
        self.relocalized: list[int] = []

    def update(
        self, hits: FloatArray, pts: FloatArray, odom: FloatArray, pose: FloatArray, index: int
    ) -> None:
        lc = self.o.lc
        fit = self.o.last_fit
        self.avg = fit if self.avg is None else self.avg + lc.fit_rate * (fit - self.avg)
        self.lost = self.lost + 1 if self.avg < lc.lost_fit else 0
        if self.lost < lc.lost_updates:
            self.search = self.helper = None
            return
        if self.helper is None or self.search is None or self.age >= lc.search_restart:
            self.helper = _Session(self.o.fit_tracker.field, self.o.cfg, None)
            self.search, self.age, self.better = self.helper.mcl, 0, 0
            self.searches += 1
        h = self.helper
        assert self.search is not None
        if not h._due(odom):
            return
        est = h.filter_step(self.search, hits, odom)
        h.update_odom = odom
        self.age += 1
        if not self.search.converged(est):
            self.better = 0
            return
        tr = self.o.fit_tracker
        cand = tr.old_fit(pts, est.pose, 2.0 * lc.fit_distance)
        far = float(np.hypot(*(est.pose[:2] - pose[:2]))) >= lc.relocalize_min_distance
        good = cand >= lc.relocalize_min_fit and cand >= self.o.last_fit + lc.relocalize_margin and far
        self.better = self.better + 1 if good else 0
        if self.better >= lc.relocalize_updates:
            self.o.pending = est.pose.copy()  # the next frame starts a new session there
            self.relocalized.append(index)
            self.search = self.helper = None
            self.lost, self.avg, self.better = 0, None, 0


def localize_in_graph(
    frames: Sequence[Frame],
    graph: SessionGraph,
    fld: LikelihoodField,
    cfg: SlamConfig,
    initial_pose: ArrayLike | None = None,
    on_progress: Callable[[int], None] | None = None,
) -> tuple[LocalizationResult, dict[str, Any]]:
    """Localize ``frames`` in the saved ``graph`` (its map image is ``fld``): the global start by
    the filter, or ``initial_pose`` when the first scans fit the map there; then the graph's
    tracking in a new session. Returns the result and the graph path's details for report.json
    (``tracking``, the initial pose check, the frozen nodes, the sessions started)."""
    lc = cfg.localize
    details: dict[str, Any] = {"tracking": "graph", "freeze_map": lc.freeze_map}
    start: FloatArray | None = None
    if initial_pose is not None:
        ok, fit = initial_pose_fits(frames, ScanTracker(old_map_points(fld), fld, lc), cfg, initial_pose)
        details["initial_pose_fit"] = fit
        details["initial_pose_accepted"] = ok
        if ok:
            start = np.asarray(initial_pose, dtype=np.float64).reshape(3).copy()
    g = _GraphLocalizer(graph, fld, cfg, start)
    res = run_localizer(frames, g, on_progress)
    details["frozen_nodes"] = g.frozen
    details["sessions_started_at_scans"] = list(g.sessions)
    return res, details
