"""Localizing a log's frames in a fixed map: the loop of ``slam2d localize``.

Per scan: the filter is updated (:class:`~slam2d.localization.mcl.MonteCarloLocalizer`) once the
odometry moved ``update_min_d`` or turned ``update_min_a_deg`` since its last update (always at
the first scan); between updates the reported pose is the last estimate carried by odometry.
Once the filter has converged, the filter is dropped and the robot is tracked scan by scan
(:class:`~slam2d.localization.tracker.ScanTracker`: ICP against the old map and a rolling local
map of the recent scans); a watchdog (:class:`_Watchdog`) starts a global search only when the
tracking has lost the old map for a sustained stretch, and moves the tracking to the search's
hypothesis only when it explains the scans much better, consistently. With an initial pose the
tracking starts there at once.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from slam2d import signals
from slam2d.config import SlamConfig
from slam2d.geometry import between, compose, wrap_angle
from slam2d.localization.cluster import ClusterEstimate
from slam2d.localization.likelihood_field import LikelihoodField
from slam2d.localization.mcl import MonteCarloLocalizer
from slam2d.localization.tracker import ScanTracker, TrackStep, old_map_points
from slam2d.sensors.preprocess import robot_hits, subsample
from slam2d.types import Frame, Trajectory

FloatArray = NDArray[np.float64]

__all__ = ["LocalizationResult", "localize_frames"]


@dataclass
class LocalizationResult:
    """What a localization produced for the frames it processed.

    Attributes:
        trajectory: one robot pose (map frame) per processed scan, at the scan's stamp.
        particles: ``(K,)`` particles of the running filter after each scan (the global start's
            or the watchdog's search; 0 while the tracking runs alone).
        converged: ``(K,)`` whether the robot was localized (tracked) at each scan.
        matched: ``(K,)`` whether the tracking accepted the scan's match.
        old_fit: ``(K,)`` the old map's fit of each tracked scan (NaN before convergence).
        converged_at_scan: index (into the processed frames) of the first localized scan.
        relocalized_at: scans where the watchdog moved the tracking to a search's hypothesis.
        searches: global searches the watchdog started.
        updates, resamples: filter updates, resamplings.
        wall_s: seconds of the loop; interrupted / signum: stopped by a signal.
    """

    trajectory: Trajectory
    particles: NDArray[np.int64]
    converged: NDArray[np.bool_]
    matched: NDArray[np.bool_]
    old_fit: FloatArray
    converged_at_scan: int | None
    relocalized_at: list[int]
    searches: int
    updates: int
    resamples: int
    wall_s: float
    interrupted: bool = False
    signum: int | None = None

    @property
    def processed(self) -> int:
        return len(self.trajectory)

    @property
    def scans_per_s(self) -> float:
        return self.processed / self.wall_s if self.wall_s > 0 else float("nan")

    def summary(self) -> dict[str, object]:
        """The localization part of report.json: convergence, tracking, watchdog, particle counts
        (summary and one per scan), updates, resamplings, timing."""
        n = self.particles
        fit = self.old_fit[np.isfinite(self.old_fit)]
        return {
            "converged_at_scan": self.converged_at_scan,
            "converged_fraction": float(self.converged.mean()) if self.processed else 0.0,
            "matched_fraction": float(self.matched.mean()) if self.processed else 0.0,
            "old_map_fit_mean": float(fit.mean()) if fit.size else None,
            "relocalized_at_scans": list(self.relocalized_at),
            "watchdog_searches": self.searches,
            "filter_updates": self.updates,
            "resamplings": self.resamples,
            "particles_start": int(n[0]) if n.size else 0,
            "particles_max": int(n.max()) if n.size else 0,
            "particles_final": int(n[-1]) if n.size else 0,
            "particles_per_scan": n.tolist(),
            "wall_time_s": self.wall_s,
            "scans_per_s": self.scans_per_s,
        }


class _Session:
    """The per-scan state of :func:`localize_frames`: the global filter until it converges, then
    the scan tracker with its watchdog."""

    def __init__(self, fld: LikelihoodField, cfg: SlamConfig, initial_pose: ArrayLike | None) -> None:
        self.cfg = cfg
        self.lc = cfg.localize
        self.fld = fld
        self.rng = np.random.default_rng(cfg.seed)
        self.tracker = ScanTracker(old_map_points(fld), fld, self.lc)
        self.mcl: MonteCarloLocalizer | None = None
        self.watch = _Watchdog(self)
        if initial_pose is None:
            self.mcl = self.new_filter()
        else:
            self.tracker.reset(initial_pose)
        self.update_odom: FloatArray | None = None
        self.est: ClusterEstimate | None = None
        self.updates = 0
        self.resamples = 0
        self.last_fit = float("nan")

    @property
    def active(self) -> bool:
        """The scan tracker holds the pose (the filter has converged, or an initial pose)."""
        return self.tracker.active

    @property
    def particles(self) -> int:
        """Particles of the running filter (the global start or a watchdog search), else 0."""
        running = self.mcl if self.mcl is not None else self.watch.search
        return 0 if running is None else len(running)

    @property
    def n_updates(self) -> int:
        return self.updates

    @property
    def n_resamples(self) -> int:
        return self.resamples

    def new_filter(self) -> MonteCarloLocalizer:
        """A filter started uniformly over the map's free cells (the global start, a search)."""
        m = MonteCarloLocalizer(self.fld, self.lc, self.rng)
        m.start_global()
        return m

    def _due(self, odom: FloatArray) -> bool:
        if self.update_odom is None:
            return True
        d = between(self.update_odom, odom)
        moved = float(np.hypot(d[0], d[1])) >= self.lc.update_min_d
        return moved or abs(float(d[2])) >= np.deg2rad(self.lc.update_min_a_deg)

    def filter_step(self, mcl: MonteCarloLocalizer, hits: FloatArray, odom: FloatArray) -> ClusterEstimate:
        """Predict ``mcl`` from the last update's odometry to ``odom`` and correct it with ``hits``
        (tempered until it has converged)."""
        if self.update_odom is not None:
            mcl.predict(self.update_odom, odom)
        est = mcl.estimate()
        power = self.lc.likelihood_power if mcl.converged(est) else self.lc.global_power
        before = mcl.resamples
        mcl.correct(subsample(hits, self.lc.max_beams), power)
        self.resamples += mcl.resamples - before
        return mcl.estimate()

    def step(self, frame: Frame, index: int) -> tuple[FloatArray, bool]:
        """The pose of ``frame`` and whether its scan was matched by the tracking."""
        hits = robot_hits(frame.scan, self.cfg.laser)
        odom = np.asarray(frame.odom, dtype=np.float64)
        due = self._due(odom) and hits.shape[0] > 0
        if not self.tracker.active:
            assert self.mcl is not None
            if due:
                self.est = self.filter_step(self.mcl, hits, odom)
                self.update_odom = odom
                self.updates += 1
                if self.mcl.converged(self.est):
                    self.tracker.reset(self.est.pose, odom)
                    self.mcl = None
            if not self.tracker.active:
                return self._filter_pose(odom), False
        st = self.tracker.step(hits, odom)
        self.last_fit = st.old_fit
        if due:
            self.watch.update(st, hits, odom, index)
            self.update_odom = odom
            self.updates += 1
        return (self.tracker.pose if self.tracker.pose is not None else st.pose), st.matched

    def _filter_pose(self, odom: FloatArray) -> FloatArray:
        if self.est is None or self.update_odom is None:
            return np.zeros(3)
        return compose(self.est.pose, between(self.update_odom, odom))


class _Watchdog:
    """Relocalizes the tracking only when it has lost the old map for a sustained stretch and a
    global search holds a consistent, much better fitting hypothesis elsewhere.

    The moving average of the tracked scans' old-map fit (``fit_rate``) below ``lost_fit`` for
    ``lost_updates`` filter updates starts a search: a filter from a uniform start (the global
    start's, no random injection). While it runs, its converged hypothesis is compared with the
    tracked pose on each update by the fit of the same scan (within twice ``fit_distance``, the
    search's pose being a cloud's mean): at least ``relocalize_min_fit`` and ``relocalize_margin``
    more than the tracked pose's, ``relocalize_min_distance`` away, for ``relocalize_updates``
    updates in a row, and the tracking restarts there. In a place the old map lacks no
    hypothesis fits, so nothing happens; the search ends as soon as the tracked fit recovers and
    restarts after ``search_restart`` updates without a result.
    """

    def __init__(self, session: _Session) -> None:
        self.s = session
        self.avg: float | None = None
        self.lost = 0
        self.search: MonteCarloLocalizer | None = None
        self.age = 0
        self.better = 0
        self.searches = 0
        self.relocalized: list[int] = []

    def update(self, st: TrackStep, hits: FloatArray, odom: FloatArray, index: int) -> None:
        lc = self.s.lc
        self.avg = st.old_fit if self.avg is None else self.avg + lc.fit_rate * (st.old_fit - self.avg)
        self.lost = self.lost + 1 if self.avg < lc.lost_fit else 0
        if self.lost < lc.lost_updates:
            self.search = None
            return
        if self.search is None or self.age >= lc.search_restart:
            self.search, self.age, self.better = self.s.new_filter(), 0, 0
            self.searches += 1
        est = self.s.filter_step(self.search, hits, odom)
        self.age += 1
        if not self.search.converged(est):
            self.better = 0
            return
        pts = subsample(hits, lc.max_beams)
        tr = self.s.tracker
        cand = tr.old_fit(pts, est.pose, 2.0 * lc.fit_distance)
        mine = tr.old_fit(pts, st.pose, 2.0 * lc.fit_distance)
        far = float(np.hypot(*(est.pose[:2] - st.pose[:2]))) >= lc.relocalize_min_distance
        good = cand >= lc.relocalize_min_fit and cand >= mine + lc.relocalize_margin and far
        self.better = self.better + 1 if good else 0
        if self.better >= lc.relocalize_updates:
            tr.reset(est.pose, odom)
            tr.step(hits, odom)
            self.relocalized.append(index)
            self.search, self.lost, self.avg, self.better = None, 0, None, 0


def localize_frames(
    frames: Sequence[Frame],
    fld: LikelihoodField,
    cfg: SlamConfig,
    initial_pose: ArrayLike | None = None,
    on_progress: Callable[[int], None] | None = None,
) -> LocalizationResult:
    """Localize ``frames`` in the map of ``fld`` with ``cfg.localize`` (seeded by ``cfg.seed``):
    globally from a uniform start, or from ``initial_pose`` ``(3,)`` (map frame, m, m, rad).
    A stop signal ends the loop after the current frame (``interrupted``)."""
    t = _Session(fld, cfg, initial_pose)
    return run_localizer(frames, t, on_progress)


class Localizer(Protocol):
    """What :func:`run_localizer` drives: :class:`_Session` (the map-image path) and the graph
    path's localizer."""

    watch: Any  # .relocalized (scan indices), .searches
    last_fit: float

    def step(self, frame: Frame, index: int) -> tuple[FloatArray, bool]: ...

    @property
    def active(self) -> bool: ...

    @property
    def particles(self) -> int: ...

    @property
    def n_updates(self) -> int: ...

    @property
    def n_resamples(self) -> int: ...


def run_localizer(
    frames: Sequence[Frame], loc: Localizer, on_progress: Callable[[int], None] | None
) -> LocalizationResult:
    """Feed ``frames`` to ``loc`` one by one and collect the per-scan record; a stop signal ends
    the loop after the current frame (``interrupted``)."""
    poses, counts, conv, matched, fits, stamps = [], [], [], [], [], []
    converged_at: int | None = None
    t0 = time.perf_counter()
    interrupted = False
    with signals.deferred() as stop:
        try:
            for i, frame in enumerate(frames):
                if stop:
                    break
                pose, ok = loc.step(frame, i)
                active = loc.active
                if active and converged_at is None:
                    converged_at = i
                poses.append(pose)
                stamps.append(frame.stamp)
                counts.append(loc.particles)
                conv.append(active)
                matched.append(ok)
                fits.append(loc.last_fit if active else np.nan)
                if on_progress is not None:
                    on_progress(i + 1)
        except KeyboardInterrupt:
            interrupted = True
        interrupted = interrupted or bool(stop)
    traj = Trajectory(
        np.asarray(stamps, dtype=np.float64), np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    )
    traj.poses[:, 2] = wrap_angle(traj.poses[:, 2])
    return LocalizationResult(
        trajectory=traj,
        particles=np.asarray(counts, dtype=np.int64),
        converged=np.asarray(conv, dtype=bool),
        matched=np.asarray(matched, dtype=bool),
        old_fit=np.asarray(fits, dtype=np.float64),
        converged_at_scan=converged_at,
        relocalized_at=list(loc.watch.relocalized),
        searches=loc.watch.searches,
        updates=loc.n_updates,
        resamples=loc.n_resamples,
        wall_s=time.perf_counter() - t0,
        interrupted=interrupted,
        signum=stop.signum,
    )
