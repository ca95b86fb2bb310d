"""Odometry motion model (Thrun, Burgard, Fox: Probabilistic Robotics, Table 5.6; the GMapping report Fig. 4).

An odometry increment between two odometry poses is decomposed into ``rot1, trans, rot2``;
noise with standard deviations

* ``sigma_rot1  = sqrt(alpha1 * rot1**2  + alpha2 * trans**2)``
* ``sigma_trans = sqrt(alpha3 * trans**2 + alpha4 * (rot1**2 + rot2**2))``
* ``sigma_rot2  = sqrt(alpha1 * rot2**2  + alpha2 * trans**2)``

is added to each part and the noisy increment is applied to every particle pose.

GMapping's variant (the GMapping report §4.2, ``MotionModel::drawFromMotion``) perturbs the
Cartesian increment
``(dx, dy, dtheta)`` expressed in the previous robot frame instead; see
:func:`sample_motion_model_gmapping`. :func:`odometry_pose_covariance` and
:func:`gmapping_pose_covariance` give the first/second moments of both models in closed form (for
error propagation, e.g. pose-graph edges), and :func:`sample_motion` dispatches on a model name.
"""

from __future__ import annotations

from typing import Literal, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from slam2d.geometry import between, compose, wrap_angle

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


# --------------------------------------------------------------------------------------------------
# GMapping's motion model (the GMapping report §4.2; openslam_gmapping gridfastslam/motionmodel.cpp)
# --------------------------------------------------------------------------------------------------

GMAPPING_DEFAULTS: dict[str, float] = {"srr": 0.1, "srt": 0.2, "str_": 0.1, "stt": 0.2}
"""GMapping's default noise gains: srr (m/m), srt (rad/m), str (m/rad), stt (rad/rad)."""


def gmapping_stds(
    delta: ArrayLike, srr: float, srt: float, str_: float, stt: float, split_rotation: bool = True
) -> FloatArray:
    """Standard deviations ``(s_x [m], s_y [m], s_theta [rad])`` of GMapping's noisy increment.

    ``delta = (dx, dy, dtheta)`` is the odometry increment in the previous robot frame (m, m, rad),
    i.e. ``between(odom_prev, odom_cur)``. With ``sxy = 0.3 * srr`` and ``d = hypot(dx, dy)``:

    * ``s_x = srr*|dx| + str*|dtheta| + sxy*|dy|``
    * ``s_y = srr*|dy| + str*|dtheta| + sxy*|dx|``

    The gains are *standard deviations* (GMapping's ``sampleGaussian`` takes sigma), so the model is
    linear in |motion|, unlike Thrun's variance-based alphas.

    Heading, ``split_rotation=True`` (the GMapping report's §4.2 code, default): two independent
    draws, one per
    rotation part, ``stt*|alpha1| + srt*d`` and ``stt*|alpha2| + srt*d``, so
    ``s_theta = hypot(stt*|alpha1| + srt*d, stt*|alpha2| + srt*d)``. Here ``alpha1, alpha2`` are
    :func:`decompose`'s ``rot1, rot2`` of ``delta``: ``alpha1 = atan2(dy, dx)`` (0 below 1 mm of
    translation, folded by pi when driving backwards) and ``alpha2 = dtheta - alpha1``. The GMapping report's
    code writes ``atan2(delta.y, delta.x) - pold.theta``, but its ``delta`` is already in the previous
    robot frame, so subtracting the absolute odometry heading again would make the noise depend on
    where the robot faces in the odometry frame; we use the frame-consistent bearing.

    ``split_rotation=False`` is upstream GMapping's single draw, ``s_theta = stt*|dtheta| + srt*d``.
    """
    d = np.asarray(delta, dtype=np.float64)
    if d.shape != (3,):
        raise ValueError(f"delta must have shape (3,), got {d.shape}")
    dx, dy, dth = float(d[0]), float(d[1]), float(wrap_angle(d[2]))
    sxy = 0.3 * srr
    trans = float(np.hypot(dx, dy))
    s_x = srr * abs(dx) + str_ * abs(dth) + sxy * abs(dy)
    s_y = srr * abs(dy) + str_ * abs(dth) + sxy * abs(dx)
    if split_rotation:
        alpha1, _, alpha2 = decompose(np.zeros(3), d)
        s_th = float(np.hypot(stt * abs(alpha1) + srt * trans, stt * abs(alpha2) + srt * trans))
    else:
        s_th = stt * abs(dth) + srt * trans
    return np.array([s_x, s_y, s_th], dtype=np.float64)


def sample_motion_model_gmapping(
    rng: np.random.Generator,
    poses: ArrayLike,
    odom_prev: ArrayLike,
    odom_cur: ArrayLike,
    srr: float,
    srt: float,
    str_: float,
    stt: float,
    split_rotation: bool = True,
) -> FloatArray:
    """Sample new particle poses ``(K, 3)`` (world frame; m, m, rad) with GMapping's model.

    ``delta = between(odom_prev, odom_cur)`` (previous robot frame) gets independent zero-mean
    Gaussian noise with the standard deviations of :func:`gmapping_stds`, and the noisy increment
    is composed onto each particle in the particle's own frame (GMapping's ``absoluteSum``):
    ``new = compose(pose, delta + noise)``. ``poses`` is ``(K, 3)`` or ``(3,)``; the odometry poses
    are ``(3,)`` in the odometry frame. The GMapping report's two heading draws are merged into one draw with
    the summed variance (same distribution, one ``rng.standard_normal((K, 3))`` call).
    """
    p = np.atleast_2d(np.asarray(poses, dtype=np.float64))
    delta = between(odom_prev, odom_cur)
    sd = gmapping_stds(delta, srr, srt, str_, stt, split_rotation)
    noisy = delta + rng.standard_normal((p.shape[0], 3)) * sd
    return compose(p, noisy)


# --------------------------------------------------------------------------------------------------
# Closed-form moments (error propagation)
# --------------------------------------------------------------------------------------------------


def _pose_stack(pose: ArrayLike) -> tuple[FloatArray, bool]:
    p = np.asarray(pose, dtype=np.float64)
    if p.shape[-1:] != (3,) or p.ndim > 2:
        raise ValueError(f"pose must have shape (3,) or (K, 3), got {p.shape}")
    return np.atleast_2d(p), p.ndim == 1


def odometry_pose_covariance(
    pose: ArrayLike,
    odom_prev: ArrayLike,
    odom_cur: ArrayLike,
    alphas: tuple[float, float, float, float],
    min_std: tuple[float, float] = (0.0, 0.0),
    method: Literal["linearised", "exact"] = "linearised",
) -> tuple[FloatArray, FloatArray]:
    """Mean ``(3,)`` and covariance ``(3, 3)`` of :func:`sample_motion_model_odometry`'s output.

    Frames and units: ``pose`` is the particle pose ``(x, y, theta)`` in the world frame (m, m,
    rad); ``odom_prev``/``odom_cur`` are odometry-frame poses. The result is the distribution of the
    new pose in the *world* frame, ordered ``(x, y, theta)``, with ``cov`` in m², m·rad, rad²;
    theta is treated as a real number around the mean (no wrapping, valid for sigma << pi). A
    ``(K, 3)`` stack of poses gives ``(K, 3)`` means and ``(K, 3, 3)`` covariances. Passing
    ``pose = (0, 0, 0)`` gives the increment's distribution in the previous robot frame, i.e. the
    covariance of the measurement ``between(odom_prev, odom_cur)`` for a pose-graph edge.

    ``method="linearised"`` (first order): mean = noiseless pose ``apply_increment(pose, rot1,
    trans, rot2)``, ``cov = J diag(s_r1², s_t², s_r2²) J^T`` with ``J`` the Jacobian of
    :func:`apply_increment` w.r.t. ``(rot1, trans, rot2)`` at the nominal decomposition. The true
    mean of x/y is shrunk towards the start by the factor ``exp(-s_r1²/2)`` along the translation
    (a second-order bias of ``|trans| * s_r1² / 2``), so this is accurate for small ``s_r1``.

    ``method="exact"``: the exact moments. With ``h = theta + rot1`` Gaussian and independent of the
    Gaussian ``trans``, ``E[cos h] = cos(h̄) e^{-s²/2}``, ``E[cos² h] = (1 + cos(2h̄) e^{-2s²}) / 2``
    etc., and ``Cov(cos h, h) = -s² E[sin h]`` (Stein's lemma), giving closed forms for every entry.
    """
    p, single = _pose_stack(pose)
    rot1, trans, rot2 = decompose(odom_prev, odom_cur)
    s_r1, s_t, s_r2 = motion_stds(rot1, trans, rot2, alphas)
    s_r1, s_t, s_r2 = max(s_r1, min_std[1]), max(s_t, min_std[0]), max(s_r2, min_std[1])
    h = p[:, 2] + rot1
    c, s = np.cos(h), np.sin(h)
    k = p.shape[0]
    cov = np.empty((k, 3, 3))
    if method == "linearised":
        mean = apply_increment(p, rot1, trans, rot2)
        jac = np.zeros((k, 3, 3))
        jac[:, 0, 0] = -trans * s
        jac[:, 0, 1] = c
        jac[:, 1, 0] = trans * c
        jac[:, 1, 1] = s
        jac[:, 2, 0] = 1.0
        jac[:, 2, 2] = 1.0
        cov = np.einsum("kij,j,klj->kil", jac, np.array([s_r1**2, s_t**2, s_r2**2]), jac)
    elif method == "exact":
        a = np.exp(-0.5 * s_r1**2)  # E[cos(h)] = a cos(h̄)
        b = np.exp(-2.0 * s_r1**2)  # E[cos(2h)] = b cos(2h̄)
        m2 = trans**2 + s_t**2  # E[trans²]
        mean = np.column_stack([p[:, 0] + a * trans * c, p[:, 1] + a * trans * s, h + rot2])
        mean[:, 2] = wrap_angle(mean[:, 2])
        c2, s2 = np.cos(2.0 * h), np.sin(2.0 * h)
        cov[:, 0, 0] = 0.5 * m2 * (1.0 + b * c2) - (a * trans * c) ** 2
        cov[:, 1, 1] = 0.5 * m2 * (1.0 - b * c2) - (a * trans * s) ** 2
        cov[:, 0, 1] = cov[:, 1, 0] = 0.5 * m2 * b * s2 - (a * trans) ** 2 * c * s
        cov[:, 0, 2] = cov[:, 2, 0] = -trans * s_r1**2 * a * s
        cov[:, 1, 2] = cov[:, 2, 1] = trans * s_r1**2 * a * c
        cov[:, 2, 2] = s_r1**2 + s_r2**2
    else:
        raise ValueError(f"method must be 'linearised' or 'exact', got {method!r}")
    return (mean[0], cov[0]) if single else (mean, cov)


def gmapping_pose_covariance(
    pose: ArrayLike,
    odom_prev: ArrayLike,
    odom_cur: ArrayLike,
    srr: float,
    srt: float,
    str_: float,
    stt: float,
    split_rotation: bool = True,
) -> tuple[FloatArray, FloatArray]:
    """Exact mean ``(3,)`` and covariance ``(3, 3)`` of :func:`sample_motion_model_gmapping`.

    Frames and units as :func:`odometry_pose_covariance`: ``pose`` world frame (m, m, rad), result
    in the world frame ordered ``(x, y, theta)``; ``pose = (0, 0, 0)`` gives the covariance of the
    increment in the previous robot frame, ``diag(gmapping_stds(...)**2)``. Since
    ``compose(pose, delta + n)`` is affine in ``n`` for a fixed pose (x/y rotate by the particle
    heading, theta adds), mean = ``compose(pose, delta)`` and ``cov = R diag(s²) R^T`` with
    ``R = blockdiag(rot(theta), 1)`` hold exactly (theta up to wrapping, i.e. for s_theta << pi).
    ``(K, 3)`` poses give ``(K, 3)`` and ``(K, 3, 3)``.
    """
    p, single = _pose_stack(pose)
    delta = between(odom_prev, odom_cur)
    var = gmapping_stds(delta, srr, srt, str_, stt, split_rotation) ** 2
    c, s = np.cos(p[:, 2]), np.sin(p[:, 2])
    k = p.shape[0]
    rot = np.zeros((k, 3, 3))
    rot[:, 0, 0], rot[:, 0, 1], rot[:, 1, 0], rot[:, 1, 1], rot[:, 2, 2] = c, -s, s, c, 1.0
    cov = np.einsum("kij,j,klj->kil", rot, var, rot)
    mean = compose(p, delta)
    return (mean[0], cov[0]) if single else (mean, cov)


# --------------------------------------------------------------------------------------------------
# Dispatch
# --------------------------------------------------------------------------------------------------

MotionModelName = Literal["thrun", "gmapping"]


class MotionNoiseParams(Protocol):
    """Anything carrying both models' noise gains (a config object, a dataclass, a namespace).

    Thrun: ``alpha1..alpha4`` (variance gains: rad²/rad², rad²/m², m²/m², m²/rad²). GMapping:
    ``srr`` (m/m), ``srt`` (rad/m), ``str_`` (m/rad), ``stt`` (rad/rad), standard-deviation gains.
    Optional ``min_std_xy`` (m) / ``min_std_theta`` (rad) floors are used by the Thrun model only.
    """

    @property
    def alpha1(self) -> float: ...
    @property
    def alpha2(self) -> float: ...
    @property
    def alpha3(self) -> float: ...
    @property
    def alpha4(self) -> float: ...
    @property
    def srr(self) -> float: ...
    @property
    def srt(self) -> float: ...
    @property
    def str_(self) -> float: ...
    @property
    def stt(self) -> float: ...


def _thrun_args(params: MotionNoiseParams) -> tuple[tuple[float, float, float, float], tuple[float, float]]:
    alphas = (float(params.alpha1), float(params.alpha2), float(params.alpha3), float(params.alpha4))
    min_std = (float(getattr(params, "min_std_xy", 0.0)), float(getattr(params, "min_std_theta", 0.0)))
    return alphas, min_std


def sample_motion(
    model: str,
    rng: np.random.Generator,
    poses: ArrayLike,
    odom_prev: ArrayLike,
    odom_cur: ArrayLike,
    params: MotionNoiseParams,
) -> FloatArray:
    """Sample new poses ``(K, 3)`` with ``model`` ``"thrun"`` or ``"gmapping"`` (case-insensitive).

    ``"thrun"`` calls :func:`sample_motion_model_odometry` with ``params.alpha1..4`` (and the
    optional ``min_std_xy``/``min_std_theta`` floors); ``"gmapping"`` calls
    :func:`sample_motion_model_gmapping` with ``params.srr, srt, str_, stt``.
    """
    name = model.lower()
    if name == "thrun":
        alphas, min_std = _thrun_args(params)
        return sample_motion_model_odometry(rng, poses, odom_prev, odom_cur, alphas, min_std)
    if name == "gmapping":
        return sample_motion_model_gmapping(
            rng, poses, odom_prev, odom_cur, params.srr, params.srt, params.str_, params.stt
        )
    raise ValueError(f"unknown motion model {model!r}: expected 'thrun' or 'gmapping'")


def motion_pose_covariance(
    model: str,
    pose: ArrayLike,
    odom_prev: ArrayLike,
    odom_cur: ArrayLike,
    params: MotionNoiseParams,
) -> tuple[FloatArray, FloatArray]:
    """Mean and covariance (world frame) of :func:`sample_motion`'s output for ``model``.

    Thrun: first-order :func:`odometry_pose_covariance`; GMapping: exact
    :func:`gmapping_pose_covariance`.
    """
    name = model.lower()
    if name == "thrun":
        alphas, min_std = _thrun_args(params)
        return odometry_pose_covariance(pose, odom_prev, odom_cur, alphas, min_std)
    if name == "gmapping":
        return gmapping_pose_covariance(
            pose, odom_prev, odom_cur, params.srr, params.srt, params.str_, params.stt
        )
    raise ValueError(f"unknown motion model {model!r}: expected 'thrun' or 'gmapping'")
