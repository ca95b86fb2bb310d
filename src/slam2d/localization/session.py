"""Localizing a log's frames in a fixed map: the loop of ``slam2d localize``.

Per scan: the filter is updated (:class:`~slam2d.localization.mcl.MonteCarloLocalizer`) once the
odometry moved ``update_min_d`` or turned ``update_min_a_deg`` since its last update (always at
the first scan); between updates the reported pose is the last estimate carried by odometry.
Once the filter has converged, the scan is matched against the map
(:class:`~slam2d.localization.refine.MapMatcher`), starting from the previous matched pose carried
by odometry, or from the filter's pose when that start strays beyond the gates.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from slam2d import signals
from slam2d.config import SlamConfig
from slam2d.geometry import between, compose, wrap_angle
from slam2d.localization.cluster import ClusterEstimate
from slam2d.localization.likelihood_field import LikelihoodField
from slam2d.localization.mcl import MonteCarloLocalizer
from slam2d.localization.refine import MapMatcher
from slam2d.sensors.preprocess import robot_hits, subsample
from slam2d.types import Frame, Trajectory

FloatArray = NDArray[np.float64]

__all__ = ["LocalizationResult", "localize_frames"]

REFINE_POINTS = 200
"""At most this many evenly spread end points of a scan are matched by the refinement."""


@dataclass
class LocalizationResult:
    """What a localization produced for the frames it processed.

    Attributes:
        trajectory: one robot pose (map frame) per processed scan, at the scan's stamp.
        particles: ``(K,)`` particle count after each processed scan.
        converged: ``(K,)`` whether the filter counted as converged at each scan.
        refined: ``(K,)`` whether the scan's pose came from an accepted map match.
        spread: ``(K, 3)`` std of x, y (m) and circular std of yaw (rad) of the best cluster.
        fit_ratio: ``(K,)`` the recovery's ``w_fast / w_slow`` after each scan.
        converged_at_scan: index (into the processed frames) of the first converged scan.
        updates, resamples, injected: filter updates, resamplings, random particles drawn.
        wall_s: seconds of the loop; interrupted / signum: stopped by a signal.
    """

    trajectory: Trajectory
    particles: NDArray[np.int64]
    converged: NDArray[np.bool_]
    refined: NDArray[np.bool_]
    spread: FloatArray
    fit_ratio: FloatArray
    converged_at_scan: int | None
    updates: int
    resamples: int
    injected: int
    wall_s: float
    interrupted: bool = False
    signum: int | None = None
    stats: dict[str, float] = field(default_factory=dict)

    @property
    def processed(self) -> int:
        return len(self.trajectory)

    @property
    def scans_per_s(self) -> float:
        return self.processed / self.wall_s if self.wall_s > 0 else float("nan")

    def summary(self) -> dict[str, object]:
        """The localization part of report.json: convergence, particle counts (summary and one
        per scan), updates, resamplings, random particles, refined scans, timing."""
        n = self.particles
        return {
            "converged_at_scan": self.converged_at_scan,
            "converged_fraction": float(self.converged.mean()) if self.processed else 0.0,
            "refined_fraction": float(self.refined.mean()) if self.processed else 0.0,
            "filter_updates": self.updates,
            "resamplings": self.resamples,
            "random_particles_injected": self.injected,
            "particles_start": int(n[0]) if n.size else 0,
            "particles_min": int(n.min()) if n.size else 0,
            "particles_max": int(n.max()) if n.size else 0,
            "particles_final": int(n[-1]) if n.size else 0,
            "particles_per_scan": n.tolist(),
            "wall_time_s": self.wall_s,
            "scans_per_s": self.scans_per_s,
        }


class _Tracker:
    """The per-scan state of :func:`localize_frames`."""

    def __init__(self, fld: LikelihoodField, cfg: SlamConfig, initial_pose: ArrayLike | None) -> None:
        self.cfg = cfg
        self.lc = cfg.localize
        self.mcl = MonteCarloLocalizer(fld, self.lc, np.random.default_rng(cfg.seed))
        self.matcher = MapMatcher(fld, self.lc) if self.lc.refine else None
        if initial_pose is None:
            self.mcl.start_global()
        else:
            self.mcl.start_at(initial_pose)
        self.update_odom: FloatArray | None = None
        self.est: ClusterEstimate | None = None
        self.localized = False
        self.track: FloatArray | None = None
        self.prev_odom: FloatArray | None = None
        self.updates = 0

    def _due(self, odom: FloatArray) -> bool:
        if self.update_odom is None:
            return True
        d = between(self.update_odom, odom)
        moved = float(np.hypot(d[0], d[1])) >= self.lc.update_min_d
        return moved or abs(float(d[2])) >= np.deg2rad(self.lc.update_min_a_deg)

    def step(self, frame: Frame) -> tuple[FloatArray, bool]:
        """The pose of ``frame`` and whether it came from an accepted map match."""
        hits = robot_hits(frame.scan, self.cfg.laser)
        odom = np.asarray(frame.odom, dtype=np.float64)
        if self._due(odom) and hits.shape[0] > 0:
            if self.update_odom is not None:
                self.mcl.predict(self.update_odom, odom)
            power = self.lc.likelihood_power if self.localized else self.lc.global_power
            self.mcl.correct(subsample(hits, self.lc.max_beams), power)
            self.update_odom = odom
            self.est = self.mcl.estimate()
            self.updates += 1
            self._set_localized(self.est)
        assert self.est is not None or self.update_odom is None
        pose = self._filter_pose(odom)
        refined = False
        if self.matcher is not None and self.localized:
            pose, refined = self._refine(pose, odom, hits)
        else:
            self.track = None
        self.prev_odom = odom
        return pose, refined

    def _set_localized(self, est: ClusterEstimate) -> None:
        """Converged now, or localized before and still within twice the bounds (hysteresis); never
        while the recovery injects random particles (the scan does not fit: a kidnapped robot or
        a place the map lacks), so that the tempered likelihood decides between the hypotheses."""
        lc = self.lc
        if self.mcl.last_inject > 0.0:
            self.localized = False
        elif self.mcl.converged(est):
            self.localized = True
        elif self.localized:
            loose = est.mass >= 0.5 * lc.converged_mass and max(est.std_x, est.std_y) < 2 * lc.converged_xy
            self.localized = bool(loose and est.std_yaw < 2 * np.deg2rad(lc.converged_yaw_deg))

    def _filter_pose(self, odom: FloatArray) -> FloatArray:
        if self.est is None or self.update_odom is None:
            return np.zeros(3)
        return compose(self.est.pose, between(self.update_odom, odom))

    def _refine(self, pose: FloatArray, odom: FloatArray, hits: FloatArray) -> tuple[FloatArray, bool]:
        lc = self.lc
        start = pose
        if self.track is not None and self.prev_odom is not None:
            carried = compose(self.track, between(self.prev_odom, odom))
            d = between(pose, carried)
            if np.hypot(d[0], d[1]) <= lc.refine_gate_xy and abs(d[2]) <= np.deg2rad(lc.refine_gate_yaw_deg):
                start = carried
        assert self.matcher is not None
        matched, support = self.matcher.refine(start, subsample(hits, REFINE_POINTS))
        ok = support >= lc.refine_min_support
        out = matched if ok else start
        self.track = out
        return out, bool(ok)


def localize_frames(
    frames: Sequence[Frame],
    fld: LikelihoodField,
    cfg: SlamConfig,
    initial_pose: ArrayLike | None = None,
    on_progress: Callable[[int], None] | None = None,
) -> LocalizationResult:
    """Localize ``frames`` in the map of ``fld`` with ``cfg.localize`` (seeded by ``cfg.seed``):
    globally from a uniform start, or around ``initial_pose`` ``(3,)`` (map frame, m, m, rad).
    A stop signal ends the loop after the current frame (``interrupted``)."""
    t = _Tracker(fld, cfg, initial_pose)
    poses, counts, conv, refd, spread, stamps, ratio = [], [], [], [], [], [], []
    converged_at: int | None = None
    t0 = time.perf_counter()
    interrupted = False
    with signals.deferred() as stop:
        try:
            for i, frame in enumerate(frames):
                if stop:
                    break
                pose, refined = t.step(frame)
                is_conv = t.est is not None and t.mcl.converged(t.est)
                if is_conv and converged_at is None:
                    converged_at = i
                poses.append(pose)
                stamps.append(frame.stamp)
                counts.append(len(t.mcl))
                conv.append(is_conv)
                refd.append(refined)
                ratio.append(t.mcl.fit_ratio())
                e = t.est
                spread.append((e.std_x, e.std_y, e.std_yaw) if e is not None else (np.nan,) * 3)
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
        refined=np.asarray(refd, dtype=bool),
        spread=np.asarray(spread, dtype=np.float64).reshape(-1, 3),
        fit_ratio=np.asarray(ratio, dtype=np.float64),
        converged_at_scan=converged_at,
        updates=t.updates,
        resamples=t.mcl.resamples,
        injected=t.mcl.injected,
        wall_s=time.perf_counter() - t0,
        interrupted=interrupted,
        signum=stop.signum,
    )
