"""Error propagation for dead reckoning (Pomerleau 2009, appendix B; Siegwart & Nourbakhsh §5.2.4).

The law is ``Sigma' = F_p Sigma F_p^T + F_u Sigma_u F_u^T`` with ``F_p`` the Jacobian of the pose
update with respect to the previous pose and ``F_u`` with respect to the increment. Two forms:

* :func:`differential_drive_step`: the appendix's example, a differential-drive robot whose wheel
  travels ``ds_r``, ``ds_l`` (m) have variances ``k_r |ds_r|`` and ``k_l |ds_l|`` (m²);
* :func:`compound`: a relative pose ``T_a_b`` with covariance, followed by an increment
  ``T_b_c`` with its own covariance (the odometry increment of one message), giving ``T_a_c``.
  :class:`RelativePoseAccumulator` chains it over the odometry messages between two pose-graph
  nodes, which is how the graph's odometry edges get their covariances.

Poses are ``(x, y, theta)`` (m, m, rad); covariances ``(3, 3)`` ordered the same way (m², m·rad,
rad²), expressed in the frame named by the docstring.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from slam2d.geometry import compose
from slam2d.motion.odometry import odometry_pose_covariance

FloatArray = NDArray[np.float64]

__all__ = ["RelativePoseAccumulator", "compound", "differential_drive_step"]


def compound(
    T_ab: ArrayLike, cov_ab: ArrayLike, T_bc: ArrayLike, cov_bc: ArrayLike
) -> tuple[FloatArray, FloatArray]:
    """``T_a_c = T_a_b ⊕ T_b_c`` and its first-order covariance in frame ``a``.

    ``cov_ab`` is the covariance of ``T_a_b`` (frame ``a``), ``cov_bc`` that of ``T_b_c`` (frame
    ``b``); the two are taken as independent.
    """
    a = np.asarray(T_ab, dtype=np.float64)
    b = np.asarray(T_bc, dtype=np.float64)
    c, s = np.cos(a[2]), np.sin(a[2])
    f_p = np.array([[1.0, 0.0, -s * b[0] - c * b[1]], [0.0, 1.0, c * b[0] - s * b[1]], [0.0, 0.0, 1.0]])
    f_u = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    cov = (
        f_p @ np.asarray(cov_ab, dtype=np.float64) @ f_p.T
        + f_u @ np.asarray(cov_bc, dtype=np.float64) @ f_u.T
    )
    return compose(a, b), 0.5 * (cov + cov.T)


def differential_drive_step(
    pose: ArrayLike,
    cov: ArrayLike,
    ds_r: float,
    ds_l: float,
    wheel_base: float,
    k_r: float,
    k_l: float,
) -> tuple[FloatArray, FloatArray]:
    """One dead-reckoning step of a differential-drive robot and its propagated covariance.

    Args:
        pose: ``(3,)`` world pose before the step (m, m, rad).
        cov: ``(3, 3)`` its covariance (world frame).
        ds_r, ds_l: distances travelled by the right and left wheels (m).
        wheel_base: distance between the wheels ``b`` (m).
        k_r, k_l: error constants (m per metre travelled): ``Var(ds) = k |ds|``.

    Returns:
        The new pose ``p + (ds cos(theta + dth/2), ds sin(theta + dth/2), dth)`` with
        ``ds = (ds_r + ds_l)/2``, ``dth = (ds_r - ds_l)/b``, and its covariance.
    """
    p = np.asarray(pose, dtype=np.float64)
    ds = 0.5 * (ds_r + ds_l)
    dth = (ds_r - ds_l) / wheel_base
    h = p[2] + 0.5 * dth
    c, s = np.cos(h), np.sin(h)
    new = p + np.array([ds * c, ds * s, dth])
    f_p = np.array([[1.0, 0.0, -ds * s], [0.0, 1.0, ds * c], [0.0, 0.0, 1.0]])
    b = wheel_base
    f_u = np.array(
        [
            [0.5 * c - ds / (2 * b) * s, 0.5 * c + ds / (2 * b) * s],
            [0.5 * s + ds / (2 * b) * c, 0.5 * s - ds / (2 * b) * c],
            [1.0 / b, -1.0 / b],
        ]
    )
    sig_u = np.diag([k_r * abs(ds_r), k_l * abs(ds_l)])
    out = f_p @ np.asarray(cov, dtype=np.float64) @ f_p.T + f_u @ sig_u @ f_u.T
    return new, 0.5 * (out + out.T)


class RelativePoseAccumulator:
    """The odometry between two instants as a relative pose ``T_start_now`` with its covariance.

    ``add(odom_prev, odom_cur)`` appends one odometry increment whose covariance comes from the
    alpha1-alpha4 motion model (:func:`slam2d.motion.odometry.odometry_pose_covariance` at the
    origin, i.e. in the previous robot frame) plus the ``min_std`` floors ``(m, rad)`` on every
    axis, and propagates it with :func:`compound`.
    """

    def __init__(self, alphas: tuple[float, float, float, float], min_std: tuple[float, float]) -> None:
        self.alphas = alphas
        self.min_std = min_std
        self.reset()

    def reset(self) -> None:
        """Start again at the identity with zero covariance."""
        self.pose = np.zeros(3)
        self.cov = np.zeros((3, 3))
        self.last_cov = np.zeros((3, 3))

    def add(self, odom_prev: ArrayLike, odom_cur: ArrayLike) -> None:
        """Append the increment from ``odom_prev`` to ``odom_cur`` (odometry-frame poses)."""
        delta, q = odometry_pose_covariance(np.zeros(3), odom_prev, odom_cur, self.alphas, self.min_std)
        # The model's covariance has rank 2 for a pure rotation or translation; the floors make
        # every step's noise full rank (isotropic x/y floor, yaw floor).
        q = q + np.diag([self.min_std[0] ** 2, self.min_std[0] ** 2, self.min_std[1] ** 2])
        self.last_cov = q  # the increment's covariance (previous robot frame)
        self.pose, self.cov = compound(self.pose, self.cov, delta, q)

    def add_increment(self, delta: ArrayLike, cov: ArrayLike) -> None:
        """Append an increment ``delta`` ``(3,)`` (previous robot frame) with its own covariance
        ``cov`` ``(3, 3)`` (e.g. a tracked step standing in for faulty odometry)."""
        self.pose, self.cov = compound(self.pose, self.cov, delta, cov)
