"""Line landmarks with one 2x2 EKF per landmark and particle (FastSLAM style).

A landmark is an infinite line ``(r, alpha)`` in the world frame: the points ``p`` with
``p . (cos alpha, sin alpha) = r`` (metres, radians; ``r`` may be negative, so a line through
the origin needs no special case). A measurement is the same line in a robot frame (the
reference pose of a multiscan): ``r_z >= 0`` (the robot is never on the wall), ``alpha_z``.

The per-particle maps are padded arrays, vectorised over particles: ``mean (N, K, 2)``,
``cov (N, K, 2, 2)``, ``count (N,)`` (landmarks ``[0, count)`` are live), ``n_obs (N, K)`` and
the per-landmark flag ``constrained (N, K)`` of Beevers and Huang's rectilinearity constraints (the
particles' rectilinear frames are kept by the filter, see :mod:`slam2d.filters.constraints`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

__all__ = ["LandmarkMaps", "ekf_update", "init_landmark", "predict_measurement"]


@dataclass(eq=False)
class LandmarkMaps:
    """The line-landmark maps of N particles (plain arrays, writable to npz)."""

    mean: FloatArray
    cov: FloatArray
    count: IntArray
    n_obs: IntArray
    constrained: BoolArray

    @classmethod
    def empty(cls, n_particles: int, capacity: int = 16) -> LandmarkMaps:
        n, k = n_particles, capacity
        return cls(
            mean=np.zeros((n, k, 2)),
            cov=np.zeros((n, k, 2, 2)),
            count=np.zeros(n, dtype=np.int64),
            n_obs=np.zeros((n, k), dtype=np.int64),
            constrained=np.zeros((n, k), dtype=np.bool_),
        )

    @property
    def capacity(self) -> int:
        return int(self.mean.shape[1])

    def reserve(self, needed: int) -> None:
        """Grow the padded landmark axis to hold at least ``needed`` landmarks per particle."""
        k = self.capacity
        if needed <= k:
            return
        new = max(needed, 2 * k)
        pad = new - k
        self.mean = np.concatenate([self.mean, np.zeros((self.mean.shape[0], pad, 2))], axis=1)
        self.cov = np.concatenate([self.cov, np.zeros((self.cov.shape[0], pad, 2, 2))], axis=1)
        self.n_obs = np.concatenate([self.n_obs, np.zeros((self.n_obs.shape[0], pad), np.int64)], axis=1)
        self.constrained = np.concatenate(
            [self.constrained, np.zeros((self.constrained.shape[0], pad), np.bool_)], axis=1
        )

    def take(self, idx: IntArray) -> LandmarkMaps:
        """The maps of particles ``idx`` (copies), e.g. after resampling."""
        return LandmarkMaps(
            mean=self.mean[idx],
            cov=self.cov[idx],
            count=self.count[idx],
            n_obs=self.n_obs[idx],
            constrained=self.constrained[idx],
        )


@njit(cache=True)
def predict_measurement(lm: FloatArray, pose: FloatArray) -> tuple[float, float, float, float]:
    """Line ``lm = (r_w, alpha_w)`` seen from ``pose (x, y, theta)``.

    Returns ``(r, alpha, sign, d)``: the robot-frame line (``r >= 0``), the sign flip applied
    (+1/-1) and ``d = dr/dalpha_w`` before the flip, so the Jacobian w.r.t. the landmark is
    ``[[sign, sign * d], [0, 1]]``.
    """
    c = math.cos(lm[1])
    s = math.sin(lm[1])
    r = lm[0] - (pose[0] * c + pose[1] * s)
    a = lm[1] - pose[2]
    d = pose[0] * s - pose[1] * c
    sign = 1.0
    if r < 0.0:
        r = -r
        a = a + math.pi
        sign = -1.0
    a = (a + math.pi) % (2.0 * math.pi) - math.pi
    return r, a, sign, d


@njit(cache=True)
def init_landmark(
    z: FloatArray, R: FloatArray, pose: FloatArray, out_mean: FloatArray, out_cov: FloatArray
) -> None:
    """Write the world line and covariance of a robot-frame measurement ``z (2,)``, ``R (2, 2)``."""
    a = z[1] + pose[2]
    a = (a + math.pi) % (2.0 * math.pi) - math.pi
    out_mean[0] = z[0] + pose[0] * math.cos(a) + pose[1] * math.sin(a)
    out_mean[1] = a
    g = -pose[0] * math.sin(a) + pose[1] * math.cos(a)
    # G = [[1, g], [0, 1]];  P = G R G^T
    out_cov[0, 0] = R[0, 0] + 2.0 * g * R[0, 1] + g * g * R[1, 1]
    out_cov[0, 1] = R[0, 1] + g * R[1, 1]
    out_cov[1, 0] = out_cov[0, 1]
    out_cov[1, 1] = R[1, 1]


@njit(cache=True)
def ekf_update(
    mean: FloatArray, cov: FloatArray, z: FloatArray, R: FloatArray, pose: FloatArray, apply: bool
) -> tuple[float, float]:
    """Mahalanobis distance² and log-likelihood of ``z`` for the landmark; updates it if ``apply``.

    ``mean (2,)`` and ``cov (2, 2)`` are modified in place when ``apply`` is True.
    """
    r, a, sign, d = predict_measurement(mean, pose)
    h00 = sign
    h01 = sign * d
    # S = H P H^T + R with H = [[h00, h01], [0, 1]]
    p00, p01, p11 = cov[0, 0], cov[0, 1], cov[1, 1]
    hp00 = h00 * p00 + h01 * p01
    hp01 = h00 * p01 + h01 * p11
    hp10 = p01
    hp11 = p11
    s00 = hp00 * h00 + hp01 * h01 + R[0, 0]
    s01 = hp01 + R[0, 1]
    s11 = hp11 + R[1, 1]
    det = s00 * s11 - s01 * s01
    if det <= 0.0:
        return np.inf, -np.inf
    v0 = z[0] - r
    v1 = z[1] - a
    v1 = (v1 + math.pi) % (2.0 * math.pi) - math.pi
    i00 = s11 / det
    i01 = -s01 / det
    i11 = s00 / det
    d2 = v0 * (i00 * v0 + i01 * v1) + v1 * (i01 * v0 + i11 * v1)
    ll = -0.5 * d2 - math.log(2.0 * math.pi) - 0.5 * math.log(det)
    if apply:
        # K = P H^T S^-1;  P H^T = (H P)^T
        pht00, pht01 = hp00, hp10
        pht10, pht11 = hp01, hp11
        k00 = pht00 * i00 + pht01 * i01
        k01 = pht00 * i01 + pht01 * i11
        k10 = pht10 * i00 + pht11 * i01
        k11 = pht10 * i01 + pht11 * i11
        mean[0] += k00 * v0 + k01 * v1
        mean[1] += k10 * v0 + k11 * v1
        mean[1] = (mean[1] + math.pi) % (2.0 * math.pi) - math.pi
        # P = P - K (H P)
        n00 = p00 - (k00 * hp00 + k01 * hp10)
        n01 = p01 - (k00 * hp01 + k01 * hp11)
        n11 = p11 - (k10 * hp01 + k11 * hp11)
        cov[0, 0] = n00
        cov[0, 1] = n01
        cov[1, 0] = n01
        cov[1, 1] = n11
    return d2, ll


@njit(cache=True)
def gate_distance(
    mean: FloatArray,
    cov: FloatArray,
    z: FloatArray,
    R: FloatArray,
    pose: FloatArray,
    pose_cov: FloatArray,
    one_sided: bool = False,
) -> float:
    """Mahalanobis distance² of ``z`` to the landmark with the pose's uncertainty ``pose_cov (3, 3)``
    (world frame) added to the innovation covariance (association before the pose is refined).

    ``one_sided``: a landmark is one face of a wall, seen only from the side it was first seen
    from (its world normal points away from that side): seen from behind, the distance is inf.
    The two faces of a thin wall are then two landmarks, never confused."""
    r, a, sign, d = predict_measurement(mean, pose)
    if one_sided and sign < 0.0:
        return np.inf
    c = math.cos(mean[1])
    s = math.sin(mean[1])
    # H_l = [[sign, sign d], [0, 1]];  H_x = [[-sign c, -sign s, 0], [0, 0, -1]]
    h01 = sign * d
    p00, p01, p11 = cov[0, 0], cov[0, 1], cov[1, 1]
    s00 = p00 + 2.0 * h01 * sign * p01 + h01 * h01 * p11 + R[0, 0]
    s01 = sign * p01 + h01 * p11 + R[0, 1]
    s11 = p11 + R[1, 1]
    hx0 = -sign * c
    hx1 = -sign * s
    q00 = hx0 * hx0 * pose_cov[0, 0] + 2.0 * hx0 * hx1 * pose_cov[0, 1] + hx1 * hx1 * pose_cov[1, 1]
    q01 = -(hx0 * pose_cov[0, 2] + hx1 * pose_cov[1, 2])
    q11 = pose_cov[2, 2]
    s00 += q00
    s01 += q01
    s11 += q11
    det = s00 * s11 - s01 * s01
    if det <= 0.0:
        return np.inf
    v0 = z[0] - r
    v1 = (z[1] - a + math.pi) % (2.0 * math.pi) - math.pi
    return (s11 * v0 * v0 - 2.0 * s01 * v0 * v1 + s00 * v1 * v1) / det
