"""Monte Carlo localization (Probabilistic Robotics, ch. 8.3; AMCL's augmented MCL, Table 8.3).

One step is :meth:`MonteCarloLocalizer.predict` (the odometry motion model, Table 5.6, with the
``localize.alpha*`` noise) and :meth:`MonteCarloLocalizer.correct` (the likelihood field). A
correction multiplies the weights by the scan likelihood and resamples only when the effective
sample size drops below ``neff_ratio * N`` (selective resampling) or when the recovery asks for
random particles. Resampling is low-variance; its size follows KLD-sampling (Fox 2003).

Recovery (AMCL, only with ``localize.amcl_recovery``; off by default, the session's watchdog
re-seeds a global search instead): ``w_slow`` and ``w_fast`` follow the scan fit with rates ``alpha_slow`` and
``alpha_fast``; when ``w_fast < recovery_ratio * w_slow`` (a kidnapped or lost robot) a fraction
``1 - w_fast / (recovery_ratio * w_slow)`` of the resampled particles is drawn uniformly over the
map's free cells. The scan fit is the weighted mean of each particle's per-beam geometric-mean
likelihood, so that it does not depend on the number of beams of a scan.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from slam2d.config import LocalizeConfig
from slam2d.localization.cluster import ClusterEstimate, best_cluster
from slam2d.localization.kld import bin_keys, kld_sample_size
from slam2d.localization.likelihood_field import LikelihoodField, score_poses
from slam2d.localization.resampling import effective_sample_size, low_variance_indices, normalized
from slam2d.motion.odometry import sample_motion_model_odometry

FloatArray = NDArray[np.float64]

__all__ = ["MonteCarloLocalizer"]


class MonteCarloLocalizer:
    """A particle set over robot poses ``(N, 3)`` in the map frame (m, m, rad).

    Attributes:
        poses: ``(N, 3)`` particle poses.
        log_w: ``(N,)`` log-weights, normalised (``logsumexp = 0``).
        resamples: resamplings so far; ``injected``: random particles drawn so far.
        last_inject: the random fraction the last correction drew (0: the fit held).
    """

    def __init__(self, field: LikelihoodField, cfg: LocalizeConfig, rng: np.random.Generator) -> None:
        if field.free_xy.shape[0] == 0:
            raise ValueError("the map has no free cell to place particles in")
        self.field = field
        self.cfg = cfg
        self.rng = rng
        self.poses = np.zeros((0, 3))
        self.log_w = np.zeros(0)
        self.log_slow: float | None = None
        self.log_fast: float | None = None
        self.resamples = 0
        self.injected = 0
        self.last_inject = 0.0
        self._bin_yaw = float(np.deg2rad(cfg.bin_yaw_deg))

    def __len__(self) -> int:
        return int(self.poses.shape[0])

    # --- start --------------------------------------------------------------------------
    def uniform_poses(self, n: int) -> FloatArray:
        """``(n, 3)`` poses uniform over the free cells (uniform within a cell) and in heading."""
        f = self.field
        cell = f.free_xy[self.rng.integers(0, f.free_xy.shape[0], n)]
        jitter = (self.rng.random((n, 2)) - 0.5) * f.spec.resolution
        yaw = self.rng.uniform(-np.pi, np.pi, n)
        return np.column_stack([cell + jitter, yaw])

    def start_global(self) -> None:
        """Global localization: ``max_particles`` poses uniform over the free space."""
        self._set(self.uniform_poses(self.cfg.max_particles))

    def start_at(self, pose: ArrayLike) -> None:
        """Pose tracking: ``max_particles`` poses Gaussian around ``pose`` ``(3,)`` with stds
        ``initial_std_xy`` (m) and ``initial_std_yaw_deg``; KLD shrinks the set at the first
        resampling."""
        p = np.asarray(pose, dtype=np.float64).reshape(3)
        n = self.cfg.max_particles
        std = np.array(
            [self.cfg.initial_std_xy, self.cfg.initial_std_xy, np.deg2rad(self.cfg.initial_std_yaw_deg)]
        )
        d = self.rng.standard_normal((n, 3)) * std
        self._set(p + d)

    def _set(self, poses: FloatArray) -> None:
        self.poses = np.ascontiguousarray(poses)
        self.log_w = np.full(poses.shape[0], -np.log(poses.shape[0]))

    # --- filter -------------------------------------------------------------------------
    def predict(self, odom_prev: ArrayLike, odom_cur: ArrayLike) -> None:
        """Move every particle by a sample of the odometry step ``odom_prev -> odom_cur``."""
        c = self.cfg
        floor = (c.min_std_xy, float(np.deg2rad(c.min_std_yaw_deg)))
        self.poses = sample_motion_model_odometry(self.rng, self.poses, odom_prev, odom_cur, c.alphas, floor)

    def correct(self, points: FloatArray, power: float | None = None) -> bool:
        """Weight the particles by the scan end points ``points`` ``(M, 2)`` (robot frame, m), the
        likelihood raised to ``power`` (default ``likelihood_power``), and resample if needed
        (KLD size, recovery injection); returns whether it resampled."""
        m = points.shape[0]
        if m == 0:
            return False
        ll = score_poses(self.field, points, self.poses)
        fit = _logsumexp(self.log_w + ll / m)
        ll = ll * (self.cfg.likelihood_power if power is None else power)
        self._track_fit(fit)
        self.log_w = self.log_w + ll
        self.log_w -= _logsumexp(self.log_w)
        inject = self.inject_fraction() if self.cfg.amcl_recovery else 0.0
        self.last_inject = inject
        w = np.exp(self.log_w)
        if inject > 0.0 or effective_sample_size(w) < self.cfg.neff_ratio * len(self):
            self.resample(w, inject)
            return True
        return False

    def _track_fit(self, fit: float) -> None:
        c = self.cfg
        if self.log_slow is None or self.log_fast is None:
            self.log_slow = self.log_fast = fit
            return
        self.log_slow = float(
            np.logaddexp(np.log1p(-c.alpha_slow) + self.log_slow, np.log(c.alpha_slow) + fit)
        )
        self.log_fast = float(
            np.logaddexp(np.log1p(-c.alpha_fast) + self.log_fast, np.log(c.alpha_fast) + fit)
        )

    def fit_ratio(self) -> float:
        """``w_fast / w_slow`` (1 before the first correction)."""
        if self.log_slow is None or self.log_fast is None:
            return 1.0
        return float(np.exp(self.log_fast - self.log_slow))

    def inject_fraction(self) -> float:
        """The fraction of random particles the next resampling draws (0 while the fit holds)."""
        return max(0.0, 1.0 - self.fit_ratio() / self.cfg.recovery_ratio)

    def resample(self, w: FloatArray, inject: float = 0.0) -> None:
        """Low-variance resampling of the normalised weights ``w`` ``(N,)`` to the KLD size, a
        fraction ``inject`` of the draws uniform over the free space."""
        c = self.cfg
        first = min(c.max_particles, max(4 * len(self), 4 * c.min_particles))
        cand = self._candidates(w, first, inject)
        keys = bin_keys(cand, c.bin_xy, self._bin_yaw)
        n = kld_sample_size(keys, c.kld_err, c.kld_z, c.min_particles, c.max_particles)
        if n >= first and first < c.max_particles:  # the bound was not met: draw the full set
            cand = self._candidates(w, c.max_particles, inject)
            keys = bin_keys(cand, c.bin_xy, self._bin_yaw)
            n = kld_sample_size(keys, c.kld_err, c.kld_z, c.min_particles, c.max_particles)
        self._set(cand[:n])
        self.resamples += 1

    def _candidates(self, w: FloatArray, m: int, inject: float) -> FloatArray:
        """``(m, 3)`` draws in random order: low-variance draws from ``w``, a random fraction
        ``inject`` of them replaced by uniform poses."""
        cand = self.poses[low_variance_indices(self.rng, w, m)]
        cand = cand[self.rng.permutation(m)]
        if inject > 0.0:
            rand = self.rng.random(m) < inject
            k = int(rand.sum())
            if k:
                cand[rand] = self.uniform_poses(k)
                self.injected += k
        return cand

    # --- estimate -----------------------------------------------------------------------
    def estimate(self) -> ClusterEstimate:
        """The best cluster's weighted mean pose and spread."""
        w = normalized(self.log_w)
        keys = bin_keys(self.poses, self.cfg.bin_xy, self._bin_yaw)
        return best_cluster(self.poses, w, keys, self.cfg.cluster_radius)

    def converged(self, est: ClusterEstimate) -> bool:
        """The cloud has collapsed: the best cluster holds ``converged_mass`` of the weight and its
        x, y std are below ``converged_xy`` and its heading std below ``converged_yaw_deg``."""
        c = self.cfg
        return bool(
            est.mass >= c.converged_mass
            and max(est.std_x, est.std_y) < c.converged_xy
            and est.std_yaw < np.deg2rad(c.converged_yaw_deg)
        )


def _logsumexp(a: FloatArray) -> float:
    m = float(np.max(a))
    return m + float(np.log(np.sum(np.exp(a - m))))
