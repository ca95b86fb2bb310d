"""Particle-filter SLAM with map-correlation weights (the particle-filter SLAM reports,
RGB-D and stereo).

Per scan:

1. **Predict**: move every particle by the odometry increment with the alpha1-alpha4 noise
   (:func:`slam2d.motion.odometry.sample_motion_model_odometry`).
2. **Update** (every ``predict_update_ratio``-th scan): project the scan from each particle,
   search a small window in x, y and yaw for the highest map correlation (the RGB-D
   particle-filter report's conclusion asks for the yaw search), polish it to sub-cell accuracy,
   move the particle there and multiply its weight by ``softmax(corr / temperature)``.
3. **Resample** (stratified by default; systematic or multinomial) when
   ``N_eff < neff_threshold * N``.
4. **Map**: integrate the scan into the one shared log-odds grid from the best particle.

Poses are ``(x, y, theta)`` of the robot base in the map frame, which coincides with the odometry
frame at the first scan.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from slam2d.config import SlamConfig
from slam2d.estimator import Estimate, SlamResult, no_scans_error, skipped_scan
from slam2d.filters.particles import n_eff, normalize_log_weights, resample
from slam2d.geometry import transform_points
from slam2d.maps.occupancy import OccupancyGrid
from slam2d.matching.correlation import match_poses, refine_poses, window_search
from slam2d.motion.odometry import decompose, motion_stds, sample_motion_model_odometry
from slam2d.sensors.preprocess import prepare_scan, subsample
from slam2d.types import Frame, Trajectory

FloatArray = NDArray[np.float64]


class ParticleFilterSlam:
    """Map-correlation particle filter with one shared occupancy grid (the best particle's)."""

    def __init__(self, cfg: SlamConfig) -> None:
        self.cfg = cfg
        self.rng = np.random.default_rng(cfg.seed)
        n = cfg.pf.n_particles
        self.poses = np.zeros((n, 3))
        self.logw = np.zeros(n)
        self.grid = OccupancyGrid(cfg.grid)
        self._prev_odom: FloatArray | None = None
        self._stamps: list[float] = []
        self._traj: list[FloatArray] = []
        self._count = 0
        self.n_skipped = 0
        self.n_resamples = 0
        self.n_matched = 0
        self.n_unmatched = 0
        self.n_recovered = 0
        self.n_rejected = 0
        self._ref_score = 0.0
        p = cfg.pf
        if p.search_yaw_deg > 0:
            k = int(np.floor(p.search_yaw_deg / p.search_yaw_step_deg + 1e-9))
            self.yaw_offsets = np.deg2rad(np.arange(-k, k + 1) * p.search_yaw_step_deg)
        else:
            self.yaw_offsets = np.zeros(1)

    # -- filter steps ---------------------------------------------------------------------
    def _predict(self, odom: FloatArray) -> tuple[float, float]:
        """Sample the motion model for every particle; returns the step's (xy m, yaw rad) spread."""
        assert self._prev_odom is not None
        m = self.cfg.motion
        self.poses = sample_motion_model_odometry(
            self.rng, self.poses, self._prev_odom, odom, m.alphas, (m.min_std_xy, m.min_std_theta)
        )
        rot1, trans, rot2 = decompose(self._prev_odom, odom)
        s_r1, s_t, s_r2 = motion_stds(rot1, trans, rot2, m.alphas)
        return float(np.hypot(s_t, m.min_std_xy)), float(np.sqrt(s_r1**2 + s_r2**2 + m.min_std_theta**2))

    def _match(self, pts_robot: FloatArray, step_std: tuple[float, float]) -> FloatArray:
        """Window search + refinement for every particle; returns correlations ``(N,)``.

        ``step_std = (xy m, yaw rad)`` is the motion model's spread for this step; together with
        the configured floors it sets the Gaussian prior on how far the search may move a particle.
        """
        p = self.cfg.pf
        prior_xy = float(np.hypot(p.prior_xy, step_std[0]))
        prior_yaw = float(np.hypot(np.deg2rad(p.prior_yaw_deg), step_std[1]))
        poses, scores = match_poses(
            self.grid.score,
            self.grid.spec,
            pts_robot,
            self.poses,
            self.yaw_offsets,
            p.search_xy_cells,
            prior_xy,
            prior_yaw,
            p.temperature,
            p.refine,
            p.refine_prior,
            p.refine_prior_ratio,
            p.refine_prior_yaw,
        )
        self.poses = poses
        return scores

    def _recover(self, pts_robot: FloatArray, scores: FloatArray) -> FloatArray:
        """Wide coarse-to-fine search around the best particle after a match that scored far below
        the recent ones (odometry far off, e.g. a glitch or a slipping wheel).

        If the wide search finds a better pose, every particle is moved there (weights equal).
        Returns the correlations ``(N,)`` to weight the particles with.
        """
        g = self.grid
        s = g.spec
        p = self.cfg.pf
        args = (g.score, s.origin_x, s.origin_y, s.resolution, pts_robot)
        start = self.poses[int(np.argmax(scores))][None, :]
        half = int(np.ceil(p.recovery_xy / s.resolution))
        k = int(np.ceil(p.recovery_yaw_deg / 1.0))
        coarse = np.deg2rad(np.arange(-k, k + 1) * 1.0)
        pose, _ = window_search(*args, start, coarse, half, 0.0, 0.0)
        fine = np.deg2rad(np.arange(-4, 5) * 0.25)
        pose, sc = window_search(*args, pose, fine, 1, 0.0, 0.0)
        if p.refine:
            pose, sc = refine_poses(*args, pose, 10, 2.0 * s.resolution)
        if sc[0] <= scores.max():
            return scores
        self.n_recovered += 1
        self.poses[:] = pose[0]
        self.logw[:] = 0.0
        return np.full(self.poses.shape[0], sc[0])

    def update(self, frame: Frame) -> Estimate:
        """Process one frame; returns the best particle's pose after it."""
        prepared = prepare_scan(frame.scan, self.cfg.laser)
        T_rl = frame.scan.T_robot_laser
        pts_all, hit_mask = prepared.all_points()
        first = self._prev_odom is None
        if first and prepared.hits.shape[0] + prepared.free.shape[0] == 0:
            self.n_skipped += 1  # no map can start from this scan: wait for one with beams
            return skipped_scan(frame)
        matched = False
        score = float("nan")
        step_std = (0.0, 0.0)
        if first:
            self.poses[:] = frame.odom
            self.grid = OccupancyGrid(self.cfg.grid, center=(float(frame.odom[0]), float(frame.odom[1])))
        else:
            step_std = self._predict(frame.odom)
        self._prev_odom = np.asarray(frame.odom, dtype=np.float64).copy()

        p = self.cfg.pf
        do_update = (not first) and (self._count % p.predict_update_ratio == 0)
        hits_robot = transform_points(T_rl, prepared.hits)
        accepted = first
        if do_update and hits_robot.shape[0] >= p.min_valid_beams:
            pts = subsample(hits_robot, p.max_beams)
            scores = self._match(pts, step_std)
            if self._ref_score > 0 and scores.max() < p.recovery_ratio * self._ref_score:
                scores = self._recover(pts, scores)
            self.logw = self.logw + scores / p.temperature
            self.logw -= self.logw.max()
            matched = True
            self.n_matched += 1
            score = float(scores.max())
            accepted = self._ref_score <= 0 or score >= p.accept_ratio * self._ref_score
            if accepted:
                self._ref_score = score if self._ref_score <= 0 else 0.7 * self._ref_score + 0.3 * score
            else:
                # Let the reference follow slowly, so a lasting change of scene is accepted.
                self._ref_score *= 0.9
                self.n_rejected += 1
        elif do_update:
            self.n_unmatched += 1
        w = normalize_log_weights(self.logw)
        best = int(np.argmax(w))
        pose = self.poses[best].copy()
        ne = n_eff(w)

        if accepted:
            self.grid.integrate_scan(pose, T_rl, pts_all, hit_mask)

        if matched and ne < p.neff_threshold * p.n_particles:
            idx = resample(p.resampler, w, self.rng)
            self.poses = self.poses[idx]
            self.logw = np.zeros(p.n_particles)
            self.n_resamples += 1

        self._stamps.append(frame.stamp)
        self._traj.append(pose)
        self._count += 1
        return Estimate(stamp=frame.stamp, pose=pose, n_eff=ne, matched=matched, score=score)

    def snapshot(self) -> SlamResult:
        """The result so far (for checkpoints): the same as :meth:`result`."""
        return self.result()

    def result(self) -> SlamResult:
        if not self._stamps:
            raise no_scans_error(self.n_skipped)
        stamps = np.array(self._stamps, dtype=np.float64)
        poses = np.array(self._traj, dtype=np.float64).reshape(-1, 3)
        stats = {
            "scans": self._count,
            "matched": self.n_matched,
            "unmatched": self.n_unmatched,
            "resamples": self.n_resamples,
            "recoveries": self.n_recovered,
            "rejected": self.n_rejected,
            "particles": self.cfg.pf.n_particles,
            "skipped_scans": self.n_skipped,
        }
        return SlamResult(Trajectory(stamps, poses), self.grid, stats)
