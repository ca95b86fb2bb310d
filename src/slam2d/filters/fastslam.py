"""Multiscan landmark SLAM for sparse range sensors (Beevers & Huang, "SLAM with sparse
sensing").

A 5-beam IR ring gives too few points per scan to extract features, so every particle groups
``m`` consecutive scans into a *multiscan* using its own trajectory, extracts line segments from
it (:mod:`slam2d.matching.features`), associates them with its line landmarks by Mahalanobis
gating and updates them with one EKF each (FastSLAM 1.0, :mod:`slam2d.maps.landmarks`).

Per frame: every particle follows the odometry from its last keyframe (the previous multiscan's
last pose). The first multiscan is ``first_multiscan`` scans long (the heading anchor: a short
first multiscan ties the map's heading to the known start pose), the later ones ``multiscan``.
Per multiscan:

0. draw each particle's new keyframe from the odometry between the keyframes and its covariance
   (the ``motion.*`` alpha model propagated over the multiscan's steps); the poses in between get
   the interpolated correction, so a particle's multiscan keeps the odometry's shape;
1. extract lines in the particle's frame of the multiscan's last pose (robot-frame ``(r, alpha)``
   with TLS covariance), per particle;
2. associate each line with the landmark of smallest Mahalanobis distance² below ``gate``
   (several lines of one multiscan may update one landmark: two beams tracing one wall),
   EKF-update it, else start a new landmark; the particle's log-weight gains the innovation
   log-likelihoods (and a gate-edge likelihood per new landmark);
3. with ``rectilinear``, infer and enforce parallel/orthogonal constraints
   (:mod:`slam2d.filters.constraints`);
4. ``proposal=block``: redraw the last ``lag`` multiscans' poses from their joint posterior and
   correct the weights (:mod:`slam2d.filters.fixed_lag`);
5. resample when ``N_eff < neff_threshold * N``;
6. ``proposal=roughening``: Metropolis-Hastings moves of the last ``lag`` multiscans' poses
   (with ``reestimate``: under the map before this multiscan, whose landmark updates are then
   redone from the moved poses).

The output trajectory is the final best particle's whole path; the occupancy map is rendered from
it. Poses are robot base poses in the map frame, which is the odometry frame at the first scan.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from slam2d import geometry
from slam2d.config import MultiscanConfig, SlamConfig
from slam2d.errors import EstimatorError
from slam2d.estimator import NO_USABLE_SCAN, Estimate, ScanLog, SlamResult
from slam2d.filters.constraints import rectilinear_step
from slam2d.filters.fixed_lag import (
    LagMultiscan,
    LagWindow,
    LineModel,
    block_normaliser,
    block_proposal,
    bridge_noise,
    moved_poses,
    roughen,
    write_moved,
)
from slam2d.filters.particles import n_eff, normalize_log_weights, resample
from slam2d.maps.landmarks import LandmarkMaps, ekf_update, gate_distance, init_landmark
from slam2d.matching.features import LineFit, fit_lines, segment_sequences
from slam2d.motion.covariance import RelativePoseAccumulator
from slam2d.sensors.preprocess import prepare_scan
from slam2d.types import Frame

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


# long kernel: one pass over every particle x line pair (gate, update, new landmark) in one loop nest
@njit(cache=True)
def _associate_update(
    mean: FloatArray,
    cov: FloatArray,
    count: IntArray,
    n_obs: IntArray,
    constrained: BoolArray,
    rect_state: FloatArray,
    ref: FloatArray,
    part: IntArray,
    z: FloatArray,
    R: FloatArray,
    pose_cov: FloatArray,
    gate: float,
    rectilinear: bool,
    rect_gate: float,
    rect_max_std: float,
    one_sided: bool,
) -> tuple[FloatArray, FloatArray, IntArray, BoolArray, IntArray]:
    """Associate, update and create landmarks for every line; lines are grouped by particle.

    Returns per particle the log-likelihood of the lines matched with earlier landmarks ``(N,)``
    and the new-landmark terms ``(N,)``; per line the landmark index ``(L,)`` and whether it was
    matched with an earlier landmark ``(L,)``; per particle the number of new landmarks ``(N,)``.
    """
    n_part = count.shape[0]
    n_lines = part.shape[0]
    inc = np.zeros(n_part)
    inc_new = np.zeros(n_part)
    scored = np.zeros(n_lines, dtype=np.bool_)
    assoc = np.full(n_lines, -1, dtype=np.int64)
    n_new = np.zeros(n_part, dtype=np.int64)
    i = 0
    while i < n_lines:
        p = part[i]
        j_end = i
        while j_end < n_lines and part[j_end] == p:
            j_end += 1
        n0 = count[p]
        for li in range(i, j_end):
            # landmarks from earlier multiscans score the particle; lines of this multiscan that
            # see one wall twice (two beams) are merged into the landmark the first one started,
            # without scoring (their agreement says little about this particle's pose)
            best_old = -1
            best_new = -1
            d2_old = gate
            d2_new = gate
            for k in range(count[p]):
                d2 = gate_distance(mean[p, k], cov[p, k], z[li], R[li], ref[p], pose_cov[p], one_sided)
                if k < n0 and d2 < d2_old:
                    d2_old = d2
                    best_old = k
                elif k >= n0 and d2 < d2_new:
                    d2_new = d2
                    best_new = k
            best = best_old if best_old >= 0 else best_new
            if best >= 0:
                _, ll = ekf_update(mean[p, best], cov[p, best], z[li], R[li], ref[p], True)
                if best < n0:
                    inc[p] += ll
                    scored[li] = True
                n_obs[p, best] += 1
                k = best
            else:
                k = count[p]
                init_landmark(z[li], R[li], ref[p], mean[p, k], cov[p, k])
                n_obs[p, k] = 1
                constrained[p, k] = False
                count[p] += 1
                n_new[p] += 1
                # a new landmark scores like a match at the edge of the gate (innovation cov 2R)
                det = 4.0 * (R[li, 0, 0] * R[li, 1, 1] - R[li, 0, 1] ** 2)
                inc_new[p] += -0.5 * gate - math.log(2.0 * math.pi) - 0.5 * math.log(max(det, 1e-300))
            assoc[li] = k
            if rectilinear:
                lr = rectilinear_step(
                    mean[p], cov[p], constrained[p], count[p], k, rect_state[p], rect_gate, rect_max_std
                )
                if k >= n0:
                    inc_new[p] += lr
        i = j_end
    return inc, inc_new, assoc, scored, n_new


def _weighted_belief(poses: FloatArray, w: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Weighted mean ``(3,)`` (circular in theta) and covariance ``(3, 3)`` of particle poses."""
    th = float(np.arctan2(np.sum(w * np.sin(poses[:, 2])), np.sum(w * np.cos(poses[:, 2]))))
    mean = np.array([float(np.sum(w * poses[:, 0])), float(np.sum(w * poses[:, 1])), th])
    d = poses - mean
    d[:, 2] = geometry.wrap_angle(d[:, 2])
    cov = np.einsum("n,ni,nj->ij", w, d, d)
    return mean, cov


class MultiscanSlam:
    """The multiscan particle filter with per-particle line landmarks (``estimator: multiscan``)."""

    def __init__(self, cfg: SlamConfig) -> None:
        self.cfg = cfg
        c: MultiscanConfig = cfg.multiscan
        self.c = c
        self.rng = np.random.default_rng(cfg.seed if c.seed is None else c.seed)
        n = c.n_particles
        self.poses = np.zeros((n, 3))
        self.logw = np.zeros(n)
        self._traj = np.zeros((n, 256, 3))
        self._n = 0
        self._odom: list[FloatArray] = []
        self.maps = LandmarkMaps.empty(n)
        self.rect_state = np.zeros((n, 3))  # beta, beta_var, has_beta
        self.model = LineModel(
            c.sigma_floor, c.max_points_info, math.radians(c.alpha_floor_deg), c.shape_noise
        )
        self.lag = LagWindow(max(c.lag, 1))
        m = cfg.motion
        self.acc = RelativePoseAccumulator(m.alphas, (m.min_std_xy, m.min_std_theta))
        # the current multiscan: robot-frame beam end points per scan
        self._win_pts: list[FloatArray] = []
        self._win_valid: list[BoolArray] = []
        self._win_start = 0
        self._win_turn = 0.0  # absolute odometry rotation (rad) within the current multiscan
        self._anchor = 0
        # map rendering inputs, per frame (laser frame)
        self._scans = ScanLog()
        # statistics
        self.belief_stamps: list[float] = []
        self.belief_means: list[FloatArray] = []
        self.belief_covs: list[FloatArray] = []
        self.n_multiscans = 0
        self.n_lines = 0
        self.n_new = 0
        self.n_resamples = 0
        self.accept: list[float] = []

    # -- bookkeeping ------------------------------------------------------------------------
    def _append_poses(self) -> None:
        if self._n >= self._traj.shape[1]:
            grown = np.zeros((self._traj.shape[0], 2 * self._traj.shape[1], 3))
            grown[:, : self._n] = self._traj[:, : self._n]
            self._traj = grown
        self._traj[:, self._n] = self.poses
        self._n += 1

    def _resample(self, w: FloatArray) -> IntArray:
        idx = resample(self.c.resampler, w, self.rng)
        self._traj = self._traj[idx]
        self.poses = self.poses[idx]
        self.maps = self.maps.take(idx)
        self.rect_state = self.rect_state[idx]
        self.lag.take(idx)
        self.logw = np.zeros(self.c.n_particles)
        self.n_resamples += 1
        return np.asarray(idx, dtype=np.int64)

    # -- the multiscan update ---------------------------------------------------------------
    def _keyframe_points(self, start: int, stop: int) -> tuple[FloatArray, BoolArray, IntArray, FloatArray]:
        """The multiscan's robot-frame points in sequence order (beam-major, time within a beam),
        their mask, their trajectory index, and their positions in each particle's keyframe frame
        ``(N, P, 2)`` with their scans' poses in that frame ``(N, P, 3)`` stacked last."""
        pts_r = np.stack(self._win_pts)  # (m, B, 2) robot frame
        valid_r = np.stack(self._win_valid)  # (m, B)
        m, b = valid_r.shape
        points = np.ascontiguousarray(pts_r.transpose(1, 0, 2).reshape(b * m, 2))
        valid = valid_r.T.reshape(b * m)
        step = np.tile(np.arange(start, stop), b)
        return points, valid, step, self._in_keyframe(points, step, stop)

    def _in_keyframe(self, points: FloatArray, step: IntArray, stop: int) -> FloatArray:
        """``(N, P, 5)``: each point (x, y) and its scan pose (x, y, theta) in the keyframe frame."""
        ref = self._traj[:, stop - 1]
        rel = geometry.between(ref[:, None, :], self._traj[:, step])  # (N, P, 3)
        cs, sn = np.cos(rel[..., 2]), np.sin(rel[..., 2])
        px, py = points[:, 0], points[:, 1]
        pts = np.stack([rel[..., 0] + cs * px - sn * py, rel[..., 1] + sn * px + cs * py], axis=-1)
        return np.concatenate([pts, rel], axis=-1)

    def _lines(self, kf: FloatArray, seg: IntArray, n_seg: int, step: IntArray, stop: int) -> LineFit:
        """Lines of the segments ``seg`` with their covariances (fit + multiscan shape noise)."""
        c = self.c
        fit = fit_lines(kf[..., :2], seg, n_seg, c.sigma_floor, c.max_points_info, self.model.alpha_floor)
        if self.model.bridge:
            frac = (step - self._anchor) / max(stop - 1 - self._anchor, 1)
            fit = bridge_noise(fit, seg, n_seg, frac, kf[..., 2:4], self.acc.cov, float(self.acc.pose[2]))
        return fit

    def _extract(
        self, start: int, stop: int
    ) -> tuple[FloatArray, BoolArray, IntArray, FloatArray, IntArray, int]:
        """Segments of the multiscan in each particle's keyframe frame (poor fits dropped)."""
        c = self.c
        points, valid, step, kf = self._keyframe_points(start, stop)
        b = self._win_pts[0].shape[0]
        m = stop - start
        seq_start = np.arange(b + 1, dtype=np.int64) * m
        seg = segment_sequences(
            kf[..., :2], valid, seq_start, c.split_dist, c.max_gap, c.min_points, c.min_length
        )
        n_seg = max(int(seg.max()) + 1 if seg.size else 0, 1)
        fit = fit_lines(kf[..., :2], seg, n_seg, c.sigma_floor, c.max_points_info)
        bad = fit.rms > c.max_rms
        if np.any(bad):
            kill = np.zeros((c.n_particles, n_seg), dtype=bool)
            kill[fit.particle[bad], fit.segment[bad]] = True
            seg = np.where((seg >= 0) & kill[np.arange(seg.shape[0])[:, None], np.maximum(seg, 0)], -1, seg)
        seg = np.where(valid[None, :], seg, -1)
        return points, valid, step, kf, seg, n_seg

    def _associate(
        self, fit: LineFit, stop: int, pose_cov: FloatArray
    ) -> tuple[FloatArray, FloatArray, IntArray, BoolArray, IntArray]:
        """Associate/update/create landmarks; ``pose_cov (N, 3, 3)`` widens the association gate."""
        c = self.c
        need = int(self.maps.count.max()) + (
            int(np.bincount(fit.particle, minlength=1).max()) if len(fit) else 0
        )
        self.maps.reserve(need)
        mp = self.maps
        return _associate_update(
            mp.mean,
            mp.cov,
            mp.count,
            mp.n_obs,
            mp.constrained,
            self.rect_state,
            np.ascontiguousarray(self._traj[:, stop - 1]),
            fit.particle,
            np.ascontiguousarray(fit.params),
            np.ascontiguousarray(fit.covs),
            np.ascontiguousarray(pose_cov),
            c.gate,
            c.rectilinear,
            c.rect_gate,
            math.radians(c.rect_max_std_deg),
            c.one_sided,
        )

    def _sample_multiscan(self, start: int, stop: int) -> FloatArray:
        """Draw every particle's keyframe from the odometry between anchor and keyframe and its
        propagated covariance; the poses in between follow (interpolated correction).

        Returns the Cholesky factor ``(3, 3)`` of that covariance."""
        delta, cov = self.acc.pose, self.acc.cov
        chol: FloatArray = np.asarray(np.linalg.cholesky(cov + 1e-12 * np.eye(3)), dtype=np.float64)
        n = self.c.n_particles
        drawn = delta + self.rng.standard_normal((n, 3)) @ chol.T
        drawn[:, 2] = geometry.wrap_angle(drawn[:, 2])
        empty = np.zeros((0, 2))
        item = LagMultiscan(
            self._anchor,
            start,
            stop,
            empty,
            np.zeros(0, np.int64),
            np.zeros((n, 0), np.int64),
            np.zeros((n, 0), np.int64),
            delta,
            chol,
        )
        win = LagWindow(1)
        win.push(item)
        write_moved(self._traj, win, moved_poses(self._traj, win, drawn[:, None, :]), np.ones(n, dtype=bool))
        return np.asarray(chol)

    def _keyframe_prior_cov(self) -> FloatArray:
        """``(N, 3, 3)`` covariance of the multiscan's odometry, rotated into the world frame of
        each particle's anchor pose."""
        th = self._traj[:, self._anchor, 2]
        rot = np.zeros((th.shape[0], 3, 3))
        rot[:, 0, 0] = rot[:, 1, 1] = np.cos(th)
        rot[:, 0, 1] = -np.sin(th)
        rot[:, 1, 0] = np.sin(th)
        rot[:, 2, 2] = 1.0
        return np.asarray(np.einsum("nij,jk,nlk->nil", rot, self.acc.cov, rot))

    def _multiscan_update(self, stamp: float) -> None:
        c = self.c
        start, stop = self._win_start, self._n
        chol = self._sample_multiscan(start, stop)
        points, _valid, step, kf, seg, n_seg = self._extract(start, stop)
        fit = self._lines(kf, seg, n_seg, step, stop)
        block = c.proposal == "block" and len(fit) > 0
        rough = c.proposal == "roughening" and len(fit) > 0
        if block or (rough and c.reestimate):
            prior_maps = self.maps.take(np.arange(c.n_particles))
            prior_rect = self.rect_state.copy()
        # associate under the keyframe's prior uncertainty (the odometry over the multiscan, in the
        # world frame of each particle's anchor), so a particle whose draw is off still finds
        # its landmarks (and is then weighted down or, with block/roughening, moved)
        pose_cov = self._keyframe_prior_cov() if c.pose_gate else np.zeros((c.n_particles, 3, 3))
        inc, inc_new, assoc_lines, scored, n_new = self._associate(fit, stop, pose_cov)
        assoc = np.full((c.n_particles, n_seg), -1, dtype=np.int64)
        assoc[fit.particle[scored], fit.segment[scored]] = assoc_lines[scored]
        item = LagMultiscan(self._anchor, start, stop, points, step, seg, assoc, self.acc.pose.copy(), chol)
        self.lag.push(item)
        if block:
            # redraw the lag block from its posterior under the map before this multiscan, then
            # update the landmarks from the redrawn poses (FastSLAM 2.0 order)
            self.maps, self.rect_state = prior_maps, prior_rect
            older = LagWindow(max(len(self.lag) - 1, 1))
            for it in list(self.lag.items)[:-1]:
                older.push(it)
            log_z_prev = block_normaliser(self._traj, older, self.maps, self.model) if len(older) else 0.0
            log_z = block_proposal(self.rng, self._traj, self.lag, self.maps, self.model)
            kf = self._in_keyframe(points, step, stop)
            fit = self._lines(kf, seg, n_seg, step, stop)
            _, inc_new, assoc_lines, scored, n_new = self._associate(fit, stop, np.zeros_like(pose_cov))
            self.logw += c.weight_power * (log_z - log_z_prev + inc_new)
        else:
            self.logw += c.weight_power * (inc + inc_new)
        self.n_multiscans += 1
        self.n_lines += len(fit)
        self.n_new += int(n_new.sum())
        self.logw -= self.logw.max()
        w = normalize_log_weights(self.logw)
        if n_eff(w) < c.neff_threshold * c.n_particles:
            idx = self._resample(w)
            if rough and c.reestimate:
                prior_maps, prior_rect = prior_maps.take(idx), prior_rect[idx]
        if rough and c.reestimate:
            # move the poses under the map before this multiscan (its lines are the measurement
            # the target scores), then re-estimate the landmarks from the moved poses
            rate = roughen(
                self.rng, self._traj, self.lag, prior_maps, self.model, c.moves, c.roughening_scale
            )
            self.accept.append(rate)
            self.maps, self.rect_state = prior_maps, prior_rect
            last = self.lag.items[-1]  # this multiscan, reindexed by any resampling
            kf = self._in_keyframe(points, step, stop)
            fit = self._lines(kf, last.seg, n_seg, step, stop)
            _, _, assoc_lines, scored, _ = self._associate(fit, stop, np.zeros_like(pose_cov))
            last.assoc[:] = -1
            last.assoc[fit.particle[scored], fit.segment[scored]] = assoc_lines[scored]
        elif rough:
            rate = roughen(self.rng, self._traj, self.lag, self.maps, self.model, c.moves, c.roughening_scale)
            self.accept.append(rate)
        self.poses = self._traj[:, self._n - 1].copy()
        w = normalize_log_weights(self.logw)
        mean, cov = _weighted_belief(self.poses, w)
        self.belief_stamps.append(stamp)
        self.belief_means.append(mean)
        self.belief_covs.append(cov)
        # the next multiscan starts here
        self._new_window()

    def _new_window(self) -> None:
        """Start the next multiscan after the newest pose (its anchor)."""
        self._anchor = self._n - 1
        self._win_start = self._n
        self._win_pts.clear()
        self._win_valid.clear()
        self._win_turn = 0.0
        self.acc.reset()

    # -- the estimator face -----------------------------------------------------------------
    def update(self, frame: Frame) -> Estimate:
        """Process one frame; returns the best particle's pose after it."""
        scan = frame.scan
        prepared = prepare_scan(scan, self.cfg.laser)
        pts_all, hit_mask = prepared.all_points()
        self._scans.beams.append((pts_all, hit_mask, np.asarray(scan.T_robot_laser, dtype=np.float64).copy()))
        odom = np.asarray(frame.odom, dtype=np.float64).copy()
        if not np.all(np.isfinite(odom)):
            raise EstimatorError(f"frame {frame.index} at t={frame.stamp:.6f} has a non-finite odometry pose")
        if self._win_pts and scan.ranges.shape[0] != self._win_pts[0].shape[0]:
            # the beam count changed: drop the unfinished multiscan, start a new one here
            self._new_window()
        if self._n == 0:
            self.poses[:] = odom
        else:
            # inside a multiscan every particle follows the odometry from its anchor; the noise is
            # drawn once per multiscan (see _sample_multiscan), so the multiscan is not bent by it
            prev = self._odom[-1]
            rel = geometry.between(self._odom[self._anchor], odom)
            self.poses = geometry.compose(self._traj[:, self._anchor], rel)
            self.acc.add(prev, odom)
            self._win_turn += abs(float(geometry.wrap_angle(odom[2] - prev[2])))
        self._odom.append(odom)
        self._scans.stamps.append(frame.stamp)
        self._append_poses()
        # robot-frame end points of every beam (invalid ones masked, kept for indexing)
        r = scan.ranges
        cap = (
            scan.range_max
            if self.cfg.laser.max_range is None
            else min(self.cfg.laser.max_range, scan.range_max)
        )
        lo = max(scan.range_min, self.cfg.laser.min_range)
        with np.errstate(invalid="ignore"):
            ok = np.isfinite(r) & (r >= lo) & (r < cap)
        rr = np.where(ok, r, 0.0)
        pl = np.stack([rr * np.cos(scan.angles), rr * np.sin(scan.angles)], axis=-1)
        pr = geometry.transform_points(scan.T_robot_laser, pl)
        self._win_pts.append(pr)
        self._win_valid.append(ok)
        size = (
            self.c.first_multiscan if self.n_multiscans == 0 and self.c.first_multiscan else self.c.multiscan
        )
        turned = self.c.max_turn_deg > 0.0 and self._win_turn >= math.radians(self.c.max_turn_deg)
        if len(self._win_pts) >= size or (turned and len(self._win_pts) >= 2):
            self._multiscan_update(frame.stamp)
        w = normalize_log_weights(self.logw)
        best = int(np.argmax(w))
        return Estimate(stamp=frame.stamp, pose=self.poses[best].copy(), n_eff=n_eff(w), matched=False)

    def beliefs(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Per multiscan: stamps ``(K,)``, weighted mean poses ``(K, 3)`` and covariances ``(K, 3, 3)``
        of the particle cloud (after that multiscan's update, resampling and moves)."""
        return (
            np.asarray(self.belief_stamps, dtype=np.float64),
            np.asarray(self.belief_means, dtype=np.float64).reshape(-1, 3),
            np.asarray(self.belief_covs, dtype=np.float64).reshape(-1, 3, 3),
        )

    def best_path(self) -> FloatArray:
        """``(T, 3)`` the whole path of the particle with the largest weight."""
        best = int(np.argmax(self.logw))
        return self._traj[best, : self._n].copy()

    def snapshot(self) -> SlamResult:
        """The result so far (for checkpoints): the same as :meth:`result`."""
        return self.result()

    def result(self) -> SlamResult:
        if not any(bool(hits.any()) for _, hits, _ in self._scans.beams):
            raise EstimatorError(NO_USABLE_SCAN)
        poses = self.best_path()
        grid = self._scans.render(self.cfg.grid, poses, skip_empty=False)
        best = int(np.argmax(self.logw))
        stats = {
            "scans": self._n,
            "particles": self.c.n_particles,
            "multiscans": self.n_multiscans,
            "lines": self.n_lines,
            "new_landmarks": self.n_new,
            "landmarks_best": int(self.maps.count[best]),
            "constrained_best": int(self.maps.constrained[best, : self.maps.count[best]].sum()),
            "resamples": self.n_resamples,
            "proposal": self.c.proposal,
            "rectilinear": self.c.rectilinear,
            "roughening_acceptance": float(np.mean(self.accept)) if self.accept else float("nan"),
        }
        return SlamResult(self._scans.trajectory(poses), grid, stats)
