"""Accuracy metrics: the relations metric of the benchmark logs, ATE, RPE, map error, NEES.

Frames and units: trajectories hold robot base poses ``(x, y, theta)`` in the map/world frame
(metres, radians). Rotational errors are wrapped to [-pi, pi) before taking magnitudes.
Standard deviations are population standard deviations (``ddof=0``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage

from slam2d import geometry
from slam2d.errors import InputError
from slam2d.maps.grid import GridSpec
from slam2d.types import OdometryTrack, Trajectory

FloatArray = NDArray[np.float64]

__all__ = [
    "MapError",
    "Relations",
    "RelationsError",
    "align_se2",
    "ate",
    "ate_against_odometry",
    "ate_unaligned",
    "map_error",
    "nees",
    "relations_error",
    "rpe",
]


class Relations(Protocol):
    """Reference relations: ``t1 (M,)``, ``t2 (M,)`` seconds and ``delta (M, 3)``.

    ``delta[k]`` is the reference pose of the robot at ``t2[k]`` expressed in the robot frame at
    ``t1[k]`` (metres, radians).
    """

    @property
    def t1(self) -> NDArray[np.float64]: ...

    @property
    def t2(self) -> NDArray[np.float64]: ...

    @property
    def delta(self) -> NDArray[np.float64]: ...


_DEG = 180.0 / np.pi


@dataclass(frozen=True, eq=False)
class RelationsError:
    """Result of :func:`relations_error`.

    Scalars are means / population standard deviations over the ``n`` relations: translational
    errors in metres (squared: m²), rotational errors in radians (squared: rad²). Per-relation
    arrays ``trans`` (m), ``rot`` (rad) and the error poses ``errors (M, 3)`` follow the order of the
    input relations.
    """

    n: int
    trans_mean: float
    trans_std: float
    rot_mean: float
    rot_std: float
    trans2_mean: float
    trans2_std: float
    rot2_mean: float
    rot2_std: float
    trans: FloatArray
    rot: FloatArray
    errors: FloatArray
    t1: FloatArray
    t2: FloatArray

    def as_dict(self) -> dict[str, float | int]:
        """JSON-able summary; rotational values in both radians and degrees (squares in deg²)."""
        return {
            "n": int(self.n),
            "trans_mean_m": float(self.trans_mean),
            "trans_std_m": float(self.trans_std),
            "trans2_mean_m2": float(self.trans2_mean),
            "trans2_std_m2": float(self.trans2_std),
            "rot_mean_rad": float(self.rot_mean),
            "rot_std_rad": float(self.rot_std),
            "rot_mean_deg": float(self.rot_mean * _DEG),
            "rot_std_deg": float(self.rot_std * _DEG),
            "rot2_mean_rad2": float(self.rot2_mean),
            "rot2_std_rad2": float(self.rot2_std),
            "rot2_mean_deg2": float(self.rot2_mean * _DEG**2),
            "rot2_std_deg2": float(self.rot2_std * _DEG**2),
        }


def _lookup(traj: Trajectory, stamps: FloatArray, tol: float, what: str) -> FloatArray:
    if len(traj) == 0:
        raise InputError(what, "trajectory is empty")
    try:
        return np.asarray(traj.at(stamps, tol), dtype=np.float64)
    except KeyError as exc:
        raise InputError(what, f"no pose at stamp: {exc.args[0] if exc.args else exc}") from exc


def relations_error(traj: Trajectory, relations: Relations, tol: float = 1e-4) -> RelationsError:
    """The benchmark relations metric (data README, "Relations files and the metric").

    For each relation ``d_est = between(x(t1), x(t2))`` with the estimate's poses at exactly those
    stamps (``Trajectory.at`` within ``tol`` s), ``e = between(d_ref, d_est) = inv(d_ref) ⊕ d_est``,
    translational error ``hypot(e.x, e.y)`` (m), rotational error ``|wrap(e.theta)|`` (rad).

    Raises:
        InputError: (path ``"relations"``) when there are no relations or a stamp has no pose.
    """
    t1 = np.asarray(relations.t1, dtype=np.float64).reshape(-1)
    t2 = np.asarray(relations.t2, dtype=np.float64).reshape(-1)
    d_ref = np.asarray(relations.delta, dtype=np.float64).reshape(-1, 3)
    if not (t1.shape[0] == t2.shape[0] == d_ref.shape[0]):
        raise InputError(
            "relations",
            f"inconsistent lengths t1={t1.shape[0]} t2={t2.shape[0]} delta={d_ref.shape[0]}",
        )
    if t1.shape[0] == 0:
        raise InputError("relations", "no relations")
    x1 = _lookup(traj, t1, tol, "relations")
    x2 = _lookup(traj, t2, tol, "relations")
    d_est = geometry.between(x1, x2)
    e = geometry.between(d_ref, d_est)
    trans = np.hypot(e[:, 0], e[:, 1])
    rot = np.abs(geometry.wrap_angle(e[:, 2]))
    t_sq = trans**2
    r_sq = rot**2
    return RelationsError(
        n=int(trans.shape[0]),
        trans_mean=float(trans.mean()),
        trans_std=float(trans.std()),
        rot_mean=float(rot.mean()),
        rot_std=float(rot.std()),
        trans2_mean=float(t_sq.mean()),
        trans2_std=float(t_sq.std()),
        rot2_mean=float(r_sq.mean()),
        rot2_std=float(r_sq.std()),
        trans=trans,
        rot=rot,
        errors=e,
        t1=t1,
        t2=t2,
    )


def align_se2(est: ArrayLike, ref: ArrayLike) -> FloatArray:
    """Least-squares rigid 2D alignment (Kabsch/Umeyama without scale) of ``est`` onto ``ref``.

    Args:
        est, ref: ``(K, 2)`` positions or ``(K, 3)`` poses (only x, y are used), same frame units (m).

    Returns:
        ``T (3,)`` minimising ``sum |R(T) est_k + t(T) - ref_k|²``, so that
        ``geometry.compose(T, est_pose)`` is the aligned estimate. With one point only the
        translation is determined (rotation 0).
    """
    e = np.asarray(est, dtype=np.float64)[:, :2]
    r = np.asarray(ref, dtype=np.float64)[:, :2]
    if e.shape != r.shape or e.shape[0] == 0:
        raise ValueError(f"align_se2 needs matching non-empty point sets, got {e.shape} and {r.shape}")
    mu_e = e.mean(axis=0)
    mu_r = r.mean(axis=0)
    a = e - mu_e
    b = r - mu_r
    # In 2D the optimal rotation is closed-form: angle of sum(conj(a) * b) as complex numbers.
    s = float(np.sum(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]))
    c = float(np.sum(a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1]))
    th = float(np.arctan2(s, c))
    cs, sn = np.cos(th), np.sin(th)
    tx = mu_r[0] - (cs * mu_e[0] - sn * mu_e[1])
    ty = mu_r[1] - (sn * mu_e[0] + cs * mu_e[1])
    return np.array([tx, ty, geometry.wrap_angle(th)])


def ate(est: Trajectory, truth: Trajectory, align: bool = True, tol: float = 1e-4) -> dict[str, Any]:
    """Absolute trajectory error of ``est`` against ``truth`` (world frame, m / rad).

    Each estimated pose is matched with the truth pose at the same stamp (``truth.at`` within
    ``tol`` s; a missing stamp raises :class:`InputError`). With ``align=True`` the estimate is
    first moved by the least-squares SE(2) transform of its positions onto the truth positions
    (:func:`align_se2`), which removes the gauge freedom of SLAM. With ``align=False`` the raw
    poses are compared: meaningful when the estimator is started at the truth's start pose (as in
    the simulator), and it also charges the error of the initial heading.

    Returns:
        dict with ``n``, ``aligned``, ``alignment`` (the applied ``(x, y, theta)``; zeros if not
        aligned), ``trans_rmse_m``, ``trans_mean_m``, ``trans_median_m``, ``trans_max_m``,
        ``rot_rmse_rad``, ``rot_rmse_deg``, ``rot_max_rad``.
    """
    if len(est) == 0:
        raise InputError("trajectory", "estimated trajectory is empty")
    p_est = np.asarray(est.poses, dtype=np.float64).reshape(-1, 3)
    p_ref = _lookup(truth, np.asarray(est.stamps, dtype=np.float64), tol, "truth")
    T = align_se2(p_est, p_ref) if align else np.zeros(3)
    p_al = geometry.compose(T, p_est)
    trans = np.hypot(p_al[:, 0] - p_ref[:, 0], p_al[:, 1] - p_ref[:, 1])
    rot = np.abs(geometry.wrap_angle(p_al[:, 2] - p_ref[:, 2]))
    rot_rmse = float(np.sqrt(np.mean(rot**2)))
    return {
        "n": int(trans.shape[0]),
        "aligned": bool(align),
        "alignment": [float(v) for v in T],
        "trans_rmse_m": float(np.sqrt(np.mean(trans**2))),
        "trans_mean_m": float(trans.mean()),
        "trans_median_m": float(np.median(trans)),
        "trans_max_m": float(trans.max()),
        "rot_rmse_rad": rot_rmse,
        "rot_rmse_deg": rot_rmse * _DEG,
        "rot_max_rad": float(rot.max()),
    }


def ate_unaligned(est: Trajectory, truth: Trajectory, tol: float = 1e-4) -> dict[str, Any]:
    """:func:`ate` without alignment (for estimators started at the truth's start pose)."""
    return ate(est, truth, align=False, tol=tol)


def rpe(
    est: Trajectory,
    truth: Trajectory,
    delta: int = 1,
    distance: float | None = None,
    tol: float = 1e-4,
) -> dict[str, Any]:
    """Relative pose error over pose pairs ``(i, j)`` of the estimate (matched to truth by stamp).

    Pairs are ``j = i + delta`` (index offset), or, if ``distance`` (m) is given, ``j`` is the first
    pose whose truth path length from ``i`` is at least ``distance``. For each pair
    ``e = between(between(truth_i, truth_j), between(est_i, est_j))``.

    Returns:
        dict with ``n`` pairs, ``delta``, ``distance_m``, ``trans_rmse_m``, ``trans_mean_m``,
        ``rot_rmse_rad``, ``rot_rmse_deg``, ``rot_mean_rad``; with no pairs the errors are NaN.
    """
    if delta < 1:
        raise ValueError(f"delta must be >= 1, got {delta}")
    p_est = np.asarray(est.poses, dtype=np.float64).reshape(-1, 3)
    if p_est.shape[0] == 0:
        raise InputError("trajectory", "estimated trajectory is empty")
    p_ref = _lookup(truth, np.asarray(est.stamps, dtype=np.float64), tol, "truth")
    k = p_est.shape[0]
    if distance is None:
        i = np.arange(max(k - delta, 0))
        j = i + delta
    else:
        steps = np.hypot(np.diff(p_ref[:, 0]), np.diff(p_ref[:, 1]))
        s = np.concatenate([[0.0], np.cumsum(steps)])
        j_all = np.searchsorted(s, s + distance, side="left")
        i = np.flatnonzero(j_all < k)
        j = j_all[i]
        keep = j > i
        i, j = i[keep], j[keep]
    e = geometry.between(geometry.between(p_ref[i], p_ref[j]), geometry.between(p_est[i], p_est[j]))
    trans = np.hypot(e[:, 0], e[:, 1])
    rot = np.abs(geometry.wrap_angle(e[:, 2]))
    n = int(trans.shape[0])
    nan = float("nan")
    rot_rmse = float(np.sqrt(np.mean(rot**2))) if n else nan
    return {
        "n": n,
        "delta": None if distance is not None else int(delta),
        "distance_m": None if distance is None else float(distance),
        "trans_rmse_m": float(np.sqrt(np.mean(trans**2))) if n else nan,
        "trans_mean_m": float(trans.mean()) if n else nan,
        "rot_rmse_rad": rot_rmse,
        "rot_rmse_deg": rot_rmse * _DEG,
        "rot_mean_rad": float(rot.mean()) if n else nan,
    }


@dataclass(frozen=True)
class MapError:
    """Result of :func:`map_error`: counts of estimate cells and the wrong fraction of known ones."""

    error_fraction: float
    n_known: int
    n_wrong: int
    false_occupied: int
    false_free: int
    n_occupied: int
    n_free: int

    def as_dict(self) -> dict[str, float | int]:
        return {
            "error_fraction": float(self.error_fraction),
            "n_known": self.n_known,
            "n_wrong": self.n_wrong,
            "false_occupied": self.false_occupied,
            "false_free": self.false_free,
            "n_occupied": self.n_occupied,
            "n_free": self.n_free,
        }


def map_error(
    est: ArrayLike,
    est_spec: GridSpec,
    truth_occupied: ArrayLike,
    truth_spec: GridSpec,
    tolerance_cells: int = 0,
) -> MapError:
    """Fraction of wrongly classified known cells of an estimated map.

    Args:
        est: ``(H, W)`` three-state map indexed ``[iy, ix]``: ``-1`` (any negative) unknown, ``0``
            free, ``1`` (any positive) occupied.
        est_spec: geometry of ``est``.
        truth_occupied: ``(H', W')`` bool occupancy of the truth, indexed ``[iy, ix]``.
        truth_spec: geometry of the truth; origin and resolution may differ from ``est_spec``.
        tolerance_cells: an estimated occupied cell counts as correct if the truth has an occupied
            cell within this Chebyshev distance, in truth cells (0 = exact; 1 absorbs the one-cell
            blur of SLAM maps). Free cells are always compared exactly.

    Each known estimate cell is compared at its centre with the truth cell containing that point
    (nearest-cell lookup); centres outside the truth grid count as truth-free. ``error_fraction``
    is ``(false_occupied + false_free) / n_known`` (NaN when nothing is known).
    """
    e = np.asarray(est)
    t = np.asarray(truth_occupied, dtype=bool)
    if e.shape != est_spec.shape:
        raise ValueError(f"estimate shape {e.shape} does not match its spec {est_spec.shape}")
    if t.shape != truth_spec.shape:
        raise ValueError(f"truth shape {t.shape} does not match its spec {truth_spec.shape}")
    if tolerance_cells < 0:
        raise ValueError(f"tolerance_cells must be >= 0, got {tolerance_cells}")
    iy, ix = np.nonzero(e >= 0)
    centres = est_spec.cell_to_world(np.stack([ix, iy], axis=-1))
    cells = truth_spec.world_to_cell(centres)
    inside = truth_spec.contains(cells)
    cx = np.where(inside, cells[:, 0], 0)
    cy = np.where(inside, cells[:, 1], 0)
    truth_exact = inside & t[cy, cx] if t.size else np.zeros(inside.shape, bool)
    if tolerance_cells > 0 and t.size:
        size = 2 * tolerance_cells + 1
        t_dil = ndimage.binary_dilation(t, structure=np.ones((size, size), dtype=bool))
        truth_near = inside & t_dil[cy, cx]
    else:
        truth_near = truth_exact
    est_occ = e[iy, ix] > 0
    false_occupied = int(np.count_nonzero(est_occ & ~truth_near))
    false_free = int(np.count_nonzero(~est_occ & truth_exact))
    n_known = int(est_occ.shape[0])
    wrong = false_occupied + false_free
    return MapError(
        error_fraction=wrong / n_known if n_known else float("nan"),
        n_known=n_known,
        n_wrong=wrong,
        false_occupied=false_occupied,
        false_free=false_free,
        n_occupied=int(np.count_nonzero(est_occ)),
        n_free=int(n_known - np.count_nonzero(est_occ)),
    )


def nees(errors: ArrayLike, covs: ArrayLike) -> FloatArray:
    """Normalised estimation error squared ``e_k^T Σ_k^{-1} e_k`` for ``(K, 3)`` errors, ``(K, 3, 3)`` covs.

    Errors are used as given (wrap the angle component beforehand); units must match the
    covariances (m, rad). Also accepts a single ``(3,)`` error with a ``(3, 3)`` covariance.
    """
    e = np.asarray(errors, dtype=np.float64)
    s = np.asarray(covs, dtype=np.float64)
    x = np.linalg.solve(s, e[..., None])[..., 0]
    out: FloatArray = np.einsum("...i,...i->...", e, x)
    return out


def trajectory_nees(
    truth: Trajectory, stamps: ArrayLike, means: ArrayLike, covs: ArrayLike, tol: float = 1e-4
) -> FloatArray:
    """Pose NEES ``(K,)`` of a filter's beliefs against the truth (unaligned, world frame).

    ``stamps (K,)`` s, ``means (K, 3)`` and ``covs (K, 3, 3)`` are the filter's pose beliefs (for a
    particle filter: the weighted mean and covariance of the cloud). The angle error is wrapped.
    A consistent filter has NEES ~ chi-square with 3 degrees of freedom (mean 3); a singular
    covariance (a collapsed cloud) gets a 1e-12 floor on its diagonal, so it scores very large.
    """
    st = np.asarray(stamps, dtype=np.float64)
    ref = _lookup(truth, st, tol, "truth")
    err = np.asarray(means, dtype=np.float64).reshape(-1, 3) - ref
    err[:, 2] = geometry.wrap_angle(err[:, 2])
    s = np.asarray(covs, dtype=np.float64).reshape(-1, 3, 3) + 1e-12 * np.eye(3)
    return nees(err, s)


def ate_against_odometry(
    estimate: Trajectory, truth: Trajectory, odometry: OdometryTrack, tol: float = 1e-4
) -> dict[str, float]:
    """Position ATE RMSE (m) of an estimate and of the raw odometry against the truth.

    Keys ``ate``, ``ate_odo`` (unaligned: both start at the true pose, so they also charge the
    map's heading gauge) and ``ate_al``, ``ate_odo_al`` (SE(2)-aligned, the standard ATE).
    """
    odo = Trajectory(odometry.stamps, odometry.poses)
    return {
        "ate": float(ate(estimate, truth, align=False, tol=tol)["trans_rmse_m"]),
        "ate_odo": float(ate(odo, truth, align=False, tol=tol)["trans_rmse_m"]),
        "ate_al": float(ate(estimate, truth, align=True, tol=tol)["trans_rmse_m"]),
        "ate_odo_al": float(ate(odo, truth, align=True, tol=tol)["trans_rmse_m"]),
    }
