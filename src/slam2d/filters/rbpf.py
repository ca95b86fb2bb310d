"""GMapping-class Rao-Blackwellized particle filter (seed 003; Grisetti, Stachniss, Burgard 2007).

Each particle carries a trajectory and its own occupancy map (copy-on-write tiles,
:mod:`slam2d.maps.tiled`). Per frame:

1. every particle is moved by the odometry increment through the sample motion model
   (``motion.model``: Thrun's alpha1-alpha4 or GMapping's srr/srt/str/stt);
2. a scan is *processed* only after the robot moved ``linear_update`` metres or turned
   ``angular_update`` radians since the last processed one (selective updates). Then, per
   particle, the scan is matched against the particle's own map by hill climbing, the
   likelihood times the motion prior is evaluated at 27 poses around the match, the particle is
   drawn from the Gaussian fitted to them (the improved proposal) and its weight multiplied by
   their sum; where the match fails (too few beams matched) the motion sample is kept and
   weighted by its likelihood;
3. adaptive resampling when ``N_eff < neff_threshold * N``; maps are shared, not copied;
4. the scan is written into every particle's map at its pose.

With ``maps.map_type: tsdf`` the particles' maps are TSDFs (:mod:`slam2d.maps.tiled_tsdf`, the same
copy-on-write tiles), scans are scored and matched against them
(:mod:`slam2d.matching.tsdf_likelihood`: the end point's distance read from the interpolated
``|TSDF|``), the final relocalisation searches the TSDF's evidence field ``1 - |TSDF|`` and the
output map is the best particle's TSDF (its three-state reading as ``map.*``). The filter reaches
its maps only through a backend of :mod:`slam2d.filters.rbpf_maps`, one per map kind.

The final trajectory comes from the best particle's ancestry (not the best particle of each
step); scans between processed ones get the ancestor's pose composed with the odometry since.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from slam2d import geometry
from slam2d.config import SlamConfig
from slam2d.estimator import MIN_MATCH_POINTS, Estimate, SlamResult, no_scans_error, skipped_scan
from slam2d.filters.particles import n_eff, normalize_log_weights, resample
from slam2d.filters.rbpf_maps import MapBackend, make_backend
from slam2d.maps.grid import GridSpec
from slam2d.maps.tiled import TiledMaps
from slam2d.matching.likelihood import proposal_kernel
from slam2d.motion.odometry import decompose, motion_stds, sample_motion_model_odometry
from slam2d.sensors.preprocess import prepare_scan, subsample
from slam2d.types import Frame, LaserScan, Trajectory

FloatArray = NDArray[np.float64]


@dataclass
class _Step:
    """One processed scan: each particle's estimate ``(N, 3)`` (its proposal mean) and its index in
    the previous step."""

    poses: FloatArray
    parents: NDArray[np.int64]


class RaoBlackwellizedPF:
    """RBPF SLAM with per-particle maps, scan-matched improved proposal and selective updates."""

    def __init__(self, cfg: SlamConfig) -> None:
        self.cfg = cfg
        self.rc = cfg.rbpf
        self.rng = np.random.default_rng(cfg.seed)
        n = self.rc.n_particles
        self.poses = np.zeros((n, 3))
        self.logw = np.zeros(n)
        self.backend: MapBackend | None = None
        self._prev_odom: FloatArray | None = None
        self._last_odom: FloatArray | None = None  # odometry at the last processed scan
        self._var = np.zeros(3)  # motion variance (x, y, theta) accumulated since then
        self._steps: list[_Step] = []
        self._pending = np.arange(n)
        self._frame_step: list[int] = []
        self._frame_delta: list[FloatArray] = []
        self._stamps: list[float] = []
        self._frame_pts: list[FloatArray] = []
        self._kernel = proposal_kernel()
        self.n_processed = 0
        self.n_resamples = 0
        self.n_fallback = 0
        self.n_skipped = 0
        self.peak_map_bytes = 0

    # -- pieces ---------------------------------------------------------------------------
    def _move(self, odom: FloatArray) -> None:
        assert self._prev_odom is not None
        m = self.cfg.motion
        if m.model == "gmapping":
            from slam2d.motion.odometry import sample_motion_model_gmapping

            self.poses = sample_motion_model_gmapping(
                self.rng, self.poses, self._prev_odom, odom, m.srr, m.srt, m.str_, m.stt
            )
            d = geometry.between(self._prev_odom, odom)
            tr = float(np.hypot(d[0], d[1]))
            s_t = m.srr * tr + m.str_ * abs(float(d[2]))
            s_r = m.stt * abs(float(d[2])) + m.srt * tr
        else:
            self.poses = sample_motion_model_odometry(
                self.rng, self.poses, self._prev_odom, odom, m.alphas, (m.min_std_xy, m.min_std_theta)
            )
            r1, tr, r2 = decompose(self._prev_odom, odom)
            s_r1, s_t, s_r2 = motion_stds(r1, tr, r2, m.alphas)
            s_r = float(np.hypot(s_r1, s_r2))
        self._var += np.array([s_t**2, s_t**2, s_r**2])

    def _points(self, frame: Frame) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
        """Robot-frame matching points ``(M, 2)`` and all beams ``(B, 2)`` + hit mask (laser frame)."""
        scan = frame.scan
        if self.rc.deskew and scan.time_offsets is not None and self._prev_odom is not None:
            scan = self._deskew(frame)
        prepared = prepare_scan(scan, self.cfg.laser)
        pts_all, hit_mask = prepared.all_points()
        hits_robot = geometry.transform_points(scan.T_robot_laser, prepared.hits)
        return subsample(hits_robot, self.rc.max_beams), pts_all, hit_mask

    def _deskew(self, frame: Frame) -> LaserScan:
        from slam2d.sensors.deskew import deskew_scan

        assert self._prev_odom is not None and frame.scan.time_offsets is not None
        return deskew_scan(frame.scan, self._prev_odom, frame.odom, self._dt, None)

    @property
    def maps(self) -> TiledMaps | None:
        """The particles' tiles (``None`` before the first scan)."""
        return None if self.backend is None else self.backend.maps

    def _integrate(self, pts_all: FloatArray, hit_mask: NDArray[np.bool_], T_rl: FloatArray) -> None:
        assert self.backend is not None
        self.backend.integrate(self.poses, range(self.poses.shape[0]), T_rl, pts_all, hit_mask)
        self.peak_map_bytes = max(self.peak_map_bytes, self.backend.maps.memory_bytes())

    def _process(self, pts: FloatArray) -> None:
        assert self.backend is not None
        rc = self.rc
        std = np.sqrt(self._var + np.array([rc.min_std_xy, rc.min_std_xy, rc.min_std_theta]) ** 2)
        predicted = self.poses.copy()
        _, mean, cov, log_eta, frac = self.backend.propose(pts, predicted, std, self._kernel)
        ok = frac >= rc.min_match_fraction
        # The proposal means are the per-step estimates reported on the output trajectory; the
        # particles themselves move to samples drawn around them.
        self._means = np.where(ok[:, None], mean, predicted)
        floor = np.diag([rc.min_std_xy, rc.min_std_xy, rc.min_std_theta]) ** 2 * rc.proposal_floor
        for k in np.flatnonzero(ok):
            c = cov[k] + floor
            try:
                L = np.linalg.cholesky(c)
            except np.linalg.LinAlgError:
                L = np.sqrt(np.diag(np.diag(c)))
            self.poses[k] = mean[k] + L @ self.rng.standard_normal(3)
        self.poses[:, 2] = geometry.wrap_angle(self.poses[:, 2])
        wg = rc.weight_gain
        self.logw[ok] += wg * log_eta[ok]
        for k in np.flatnonzero(~ok):
            self.n_fallback += 1
            ll = self.backend.log_likelihood(int(k), pts, self.poses[k])
            self.logw[k] += wg * rc.gain * ll
        self.logw -= self.logw.max()

    # -- the estimator face -------------------------------------------------------------
    def update(self, frame: Frame) -> Estimate:
        odom = np.asarray(frame.odom, dtype=np.float64)
        n = self.rc.n_particles
        if self._prev_odom is None:
            first_pts, pts_all, hit_mask = self._points(frame)
            if pts_all.shape[0] == 0:  # no map can start from this scan: wait for one with beams
                self.n_skipped += 1
                return skipped_scan(frame)
            self.poses[:] = odom
            center = (float(odom[0]), float(odom[1]))
            self.backend = make_backend(self.cfg, n, center)
            # Write the first scan once (particle 0, at the odometry) and share its tiles among all.
            self.backend.integrate(self.poses, range(1), frame.scan.T_robot_laser, pts_all, hit_mask)
            self.backend.maps.resample(np.zeros(n, dtype=np.int64))
            self._steps.append(_Step(self.poses.copy(), np.zeros(n, dtype=np.int64)))
            self._last_odom = odom.copy()
            self._prev_odom = odom.copy()
            self._prev_stamp = frame.stamp
            self._record(frame, odom, first_pts)
            return Estimate(frame.stamp, odom.copy(), float(n), True)

        self._dt = max(frame.stamp - self._prev_stamp, 1e-3)
        self._move(odom)
        assert self._last_odom is not None
        d = geometry.between(self._last_odom, odom)
        moved = float(np.hypot(d[0], d[1]))
        turned = abs(float(d[2]))
        processed = False
        pts: FloatArray | None = None
        w = normalize_log_weights(self.logw)
        if moved >= self.rc.linear_update or turned >= self.rc.angular_update:
            pts, pts_all, hit_mask = self._points(frame)
            if pts.shape[0] >= MIN_MATCH_POINTS:
                self._process(pts)
                processed = True
                self.n_processed += 1
                w = normalize_log_weights(self.logw)
                self._steps.append(_Step(self._means.copy(), self._pending.copy()))
                self._pending = np.arange(n)
                if n_eff(w) < self.rc.neff_threshold * n:
                    idx = resample(self.rc.resampler, w, self.rng)
                    self.poses = self.poses[idx]
                    self.logw = np.zeros(n)
                    assert self.backend is not None
                    self.backend.maps.resample(idx)
                    self._pending = idx
                    self.n_resamples += 1
                    w = normalize_log_weights(self.logw)
                self._integrate(pts_all, hit_mask, frame.scan.T_robot_laser)
                self._last_odom = odom.copy()
                self._var[:] = 0.0
        self._record(frame, odom, pts)  # before _prev_odom moves on: deskewing needs the old one
        self._prev_odom = odom.copy()
        self._prev_stamp = frame.stamp
        best = int(np.argmax(w))
        return Estimate(frame.stamp, self.poses[best].copy(), n_eff(w), processed)

    def _record(self, frame: Frame, odom: FloatArray, pts: FloatArray | None) -> None:
        """Remember the frame for the output trajectory; ``pts`` are its matching points if the
        frame was already prepared (they are kept for the final relocalisation)."""
        assert self._last_odom is not None
        if self.rc.relocalize:
            self._frame_pts.append(pts if pts is not None else self._points(frame)[0])
        self._stamps.append(frame.stamp)
        self._frame_step.append(len(self._steps) - 1)
        self._frame_delta.append(geometry.between(self._last_odom, odom))

    def _relocalize_on(self, score: NDArray[np.float32], spec: GridSpec, poses: FloatArray) -> FloatArray:
        """Polish every scan's pose against the final map's score field ``score`` ``(H, W)`` on
        ``spec`` (the best particle's), within a small window around its ancestry pose and with a
        prior that keeps it there where the scan says little; the map itself is not changed."""
        from slam2d.matching.relocalize import relocalize_poses

        return relocalize_poses(score, spec, self._frame_pts, poses, self.cfg.relocalize)

    def snapshot(self) -> SlamResult:
        """The result so far (for checkpoints): the same as :meth:`result`."""
        return self.result()

    def result(self) -> SlamResult:
        """Trajectory of the best particle's ancestry, and that particle's map."""
        if self.backend is None:
            raise no_scans_error(self.n_skipped)
        w = normalize_log_weights(self.logw)
        best = int(np.argmax(w))
        # Walk the ancestry back through the processed steps.
        idx = int(self._pending[best])
        step_poses = np.empty((len(self._steps), 3))
        for s in range(len(self._steps) - 1, -1, -1):
            step_poses[s] = self._steps[s].poses[idx]
            idx = int(self._steps[s].parents[idx])
        steps = np.array(self._frame_step, dtype=np.int64)
        deltas = np.array(self._frame_delta, dtype=np.float64).reshape(-1, 3)
        poses = geometry.compose(step_poses[steps], deltas)
        rendered = self.backend.render(best)
        grid, tsdf = rendered
        if self.rc.relocalize:
            poses = self._relocalize_on(*self.backend.score_field(rendered), poses)
        stats = {
            "scans": len(self._stamps),
            "processed": self.n_processed,
            "resamples": self.n_resamples,
            "fallbacks": self.n_fallback,
            "skipped_scans": self.n_skipped,
            "particles": self.rc.n_particles,
            "peak_map_bytes": self.peak_map_bytes,
        }
        return SlamResult(Trajectory(np.array(self._stamps), poses), grid, stats, tsdf)
