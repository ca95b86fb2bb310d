"""Odometry motion model (Thrun, Burgard, Fox: Probabilistic Robotics, Table 5.6; seed 003 Fig. 4).

An odometry increment between two odometry poses is decomposed into ``rot1, trans, rot2``;
noise with standard deviations

* ``sigma_rot1  = sqrt(alpha1 * rot1**2  + alpha2 * trans**2)``
* ``sigma_trans = sqrt(alpha3 * trans**2 + alpha4 * (rot1**2 + rot2**2))``
* ``sigma_rot2  = sqrt(alpha1 * rot2**2  + alpha2 * trans**2)``

is added to each part and the noisy increment is applied to every particle pose.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from slam2d.geometry import wrap_angle

FloatArray = NDArray[np.float64]


def decompose(odom_prev: ArrayLike, odom_cur: ArrayLike) -> tuple[float, float, float]:
    """Split the odometry motion between two ``(3,)`` poses into ``(rot1, trans, rot2)``.

    For motions shorter than 1 mm ``rot1`` is taken as 0 so that a turn on the spot is a pure
    ``rot2`` (the decomposition is otherwise ill-defined).
    """
    p = np.asarray(odom_prev, dtype=np.float64)
    c = np.asarray(odom_cur, dtype=np.float64)
    dx, dy = c[0] - p[0], c[1] - p[1]
    trans = float(np.hypot(dx, dy))
    rot1 = float(wrap_angle(np.arctan2(dy, dx) - p[2])) if trans > 1e-3 else 0.0
    # Driving backwards: express as a negative translation with a small rot1.
    if abs(rot1) > np.pi / 2:
        rot1 = float(wrap_angle(rot1 + np.pi))
        trans = -trans
    rot2 = float(wrap_angle(c[2] - p[2] - rot1))
    return rot1, trans, rot2


def motion_stds(
    rot1: float, trans: float, rot2: float, alphas: tuple[float, float, float, float]
) -> tuple[float, float, float]:
    """Standard deviations of ``(rot1, trans, rot2)`` under the alpha1-alpha4 model."""
    a1, a2, a3, a4 = alphas
    s_r1 = np.sqrt(a1 * rot1**2 + a2 * trans**2)
    s_t = np.sqrt(a3 * trans**2 + a4 * (rot1**2 + rot2**2))
    s_r2 = np.sqrt(a1 * rot2**2 + a2 * trans**2)
    return float(s_r1), float(s_t), float(s_r2)


def apply_increment(poses: ArrayLike, rot1: ArrayLike, trans: ArrayLike, rot2: ArrayLike) -> FloatArray:
    """Apply ``(rot1, trans, rot2)`` (scalars or ``(K,)``) to poses ``(K, 3)``; returns ``(K, 3)``."""
    p = np.asarray(poses, dtype=np.float64)
    r1 = np.asarray(rot1, dtype=np.float64)
    tr = np.asarray(trans, dtype=np.float64)
    r2 = np.asarray(rot2, dtype=np.float64)
    h = p[..., 2] + r1
    x = p[..., 0] + tr * np.cos(h)
    y = p[..., 1] + tr * np.sin(h)
    th = wrap_angle(h + r2)
    return np.stack([x, y, th], axis=-1)


def sample_motion_model_odometry(
    rng: np.random.Generator,
    poses: ArrayLike,
    odom_prev: ArrayLike,
    odom_cur: ArrayLike,
    alphas: tuple[float, float, float, float],
    min_std: tuple[float, float] = (0.0, 0.0),
) -> FloatArray:
    """Sample new poses ``(K, 3)`` for particles ``poses`` ``(K, 3)`` given an odometry step.

    ``min_std = (trans_m, rot_rad)`` puts a floor under the noise so that a robot that reports no
    motion still explores a little (useful for slipping wheels).
    """
    p = np.atleast_2d(np.asarray(poses, dtype=np.float64))
    k = p.shape[0]
    rot1, trans, rot2 = decompose(odom_prev, odom_cur)
    s_r1, s_t, s_r2 = motion_stds(rot1, trans, rot2, alphas)
    s_r1 = max(s_r1, min_std[1])
    s_r2 = max(s_r2, min_std[1])
    s_t = max(s_t, min_std[0])
    noise = rng.standard_normal((k, 3))
    return apply_increment(p, rot1 + s_r1 * noise[:, 0], trans + s_t * noise[:, 1], rot2 + s_r2 * noise[:, 2])
