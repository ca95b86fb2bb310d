"""Iterative Closest Point registration of 2D point clouds (point-to-point and point-to-line).

Frames and units: ``source`` points are in the source frame, ``target`` points in the target
frame, both in metres. Poses are ``(x, y, theta)`` (m, m, rad); the result's ``pose`` is
``T_target_source``, i.e. ``transform_points(pose, source)`` lands on ``target``.

Correspondences come from a :class:`scipy.spatial.cKDTree` over the target (built once per
target, or passed in prebuilt). Optional feature channels (intensity, colour, ... and the
surface orientation) are appended to the kd-tree coordinates, each multiplied by a weight in
metres per feature unit, so the nearest neighbour is searched in the combined space
``[x, y, w_f * f, w_n * n]`` as Kd-ICP combines laser geometry with colour and orientation.

Rejection strategies (select by name or pass an instance; a sequence applies them in turn, each
to the survivors of the previous one):

* ``"distance"`` :class:`DistanceRejection`: fixed spatial distance threshold.
* ``"trimmed"`` :class:`TrimmedRejection`: keep the best fraction of pairs.
* ``"median"`` / ``"mad"`` :class:`MedianRejection`: ``d > k * median(d)`` or the MAD rule
  ``d > median(d) + k * 1.4826 * MAD(d)``.
* ``"normal"`` :class:`NormalRejection`: source and target normals within an angle.
* ``"relative_motion"`` (alias ``"kd_icp"``) :class:`RelativeMotionRejection`: Kd-ICP's
  rejection. The seed thesis (Pomerleau, Sherbrooke 2009) names it only in its abstract ("the
  new rejection technique ... is more robust to large initial positioning errors"); chapter 4
  is missing from the seed text, so this implements the relative-motion threshold as
  documented on the class: a distance threshold that starts large and then follows how far the
  points moved in the previous iteration, so it shrinks as the registration converges.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal, Protocol

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from slam2d.geometry import compose, transform_points, wrap_angle
from slam2d.matching.nearest import PointGrid, grid_query

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.intp]

Method = Literal["point_to_line", "point_to_point"]

__all__ = [
    "DistanceRejection",
    "IcpResult",
    "MedianRejection",
    "NormalRejection",
    "Rejection",
    "RejectionContext",
    "RelativeMotionRejection",
    "TrimmedRejection",
    "augmented_coordinates",
    "estimate_normals",
    "icp",
    "icp_point_to_line",
    "make_rejection",
]


# --------------------------------------------------------------------------------------------
# Normals
# --------------------------------------------------------------------------------------------


def estimate_normals(
    points: ArrayLike,
    k: int = 15,
    tree: cKDTree | None = None,
    viewpoint: ArrayLike = (0.0, 0.0),
) -> FloatArray:
    """Unit surface normals ``(N, 2)`` by PCA over the ``k`` nearest neighbours of each point.

    The normal is the eigenvector of the smallest eigenvalue of the neighbourhood covariance,
    flipped to point towards ``viewpoint`` (m, same frame as ``points``; the sensor at the
    frame origin by default), since a laser only sees the side of a surface that faces it.

    Args:
        points: ``(N, 2)`` points (m).
        k: neighbours per point, including the point itself (clipped to ``N``).
        tree: a prebuilt 2D :class:`cKDTree` over ``points`` (built here when ``None``).
        viewpoint: ``(2,)`` point the normals face (m).
    """
    pts = np.asarray(points, dtype=np.float64)
    n = pts.shape[0]
    if n < 2:
        return np.tile(np.array([[1.0, 0.0]]), (n, 1))
    kk = int(min(max(k, 2), n))
    t = tree if tree is not None else cKDTree(pts)
    _, idx = t.query(pts, k=kk)
    nb = pts[idx]  # (N, k, 2)
    centred = nb - nb.mean(axis=1, keepdims=True)
    cov = np.einsum("nki,nkj->nij", centred, centred) / kk
    _, vecs = np.linalg.eigh(cov)  # ascending eigenvalues
    normals = vecs[:, :, 0]
    to_view = np.asarray(viewpoint, dtype=np.float64) - pts
    flip = np.einsum("ni,ni->n", normals, to_view) < 0.0
    normals[flip] *= -1.0
    return np.ascontiguousarray(normals)


def _rotate(theta: float, v: FloatArray) -> FloatArray:
    c, s = np.cos(theta), np.sin(theta)
    return np.stack([c * v[:, 0] - s * v[:, 1], s * v[:, 0] + c * v[:, 1]], axis=1)


def augmented_coordinates(
    points: ArrayLike,
    features: ArrayLike | None = None,
    feature_weight: ArrayLike = 1.0,
    normals: ArrayLike | None = None,
    normal_weight: float = 0.0,
) -> FloatArray:
    """Kd-tree coordinates ``[x, y, w_f * f, w_n * n]`` (``(N, 2 + F (+ 2))``).

    Args:
        points: ``(N, 2)`` points (m).
        features: ``(N, F)`` frame-invariant features (intensity, colour, ...) or ``None``.
        feature_weight: scalar or ``(F,)`` weight, metres per feature unit.
        normals: ``(N, 2)`` unit normals in the same frame as ``points`` (used when
            ``normal_weight > 0``).
        normal_weight: metres per unit of normal vector (surface-orientation channel).

    Build a prebuilt ``target_tree`` for :func:`icp` as ``cKDTree(augmented_coordinates(...))``
    with the same features, weights and normals that are then passed to :func:`icp`.
    """
    cols = [np.asarray(points, dtype=np.float64)]
    if features is not None:
        f = np.asarray(features, dtype=np.float64)
        if f.ndim == 1:
            f = f[:, None]
        cols.append(f * np.asarray(feature_weight, dtype=np.float64))
    if normal_weight > 0.0:
        if normals is None:
            raise ValueError("normal_weight > 0 needs normals")
        cols.append(np.asarray(normals, dtype=np.float64) * normal_weight)
    return np.ascontiguousarray(np.concatenate(cols, axis=1))


# --------------------------------------------------------------------------------------------
# Rejection strategies
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RejectionContext:
    """What a rejection strategy may look at besides the pair distances.

    Attributes:
        iteration: 0-based ICP iteration.
        last_motion: RMS displacement (m) of the inlier source points caused by the previous
            increment; ``inf`` at iteration 0.
        previous_motion: the same for the increment before that (``inf`` when none).
        previous_threshold: distance threshold (m) the strategy returned last iteration
            (``inf`` at iteration 0).
        normal_cos: ``(n,)`` cosine between the (rotated) source normal and the matched target
            normal of each pair, or ``None`` when normals are not computed.
    """

    iteration: int
    last_motion: float
    previous_motion: float
    previous_threshold: float
    normal_cos: FloatArray | None


class Rejection(Protocol):
    """A rejection strategy: ``select(d, ctx) -> (keep mask, threshold in m or inf)``."""

    @property
    def needs_normals(self) -> bool:
        """Whether :class:`RejectionContext.normal_cos` must be computed."""
        ...

    def select(self, distances: FloatArray, ctx: RejectionContext) -> tuple[BoolArray, float]:
        """Keep mask over ``distances`` (m, spatial pair distances) and the threshold used."""
        ...


@dataclass(frozen=True)
class DistanceRejection:
    """Reject pairs farther apart than ``max_distance`` (m)."""

    max_distance: float = 0.5
    needs_normals: bool = field(default=False, init=False)

    def select(self, distances: FloatArray, ctx: RejectionContext) -> tuple[BoolArray, float]:
        """Keep ``d <= max_distance``."""
        return distances <= self.max_distance, self.max_distance


@dataclass(frozen=True)
class TrimmedRejection:
    """Keep the ``keep_fraction`` of pairs with the smallest distances (trimmed ICP)."""

    keep_fraction: float = 0.8
    needs_normals: bool = field(default=False, init=False)

    def select(self, distances: FloatArray, ctx: RejectionContext) -> tuple[BoolArray, float]:
        """Keep the best ``ceil(keep_fraction * n)`` pairs."""
        n = distances.shape[0]
        keep = int(np.clip(np.ceil(self.keep_fraction * n), min(n, 3), n))
        mask = np.zeros(n, dtype=bool)
        if keep == 0:
            return mask, 0.0
        order = np.argpartition(distances, keep - 1)[:keep]
        mask[order] = True
        return mask, float(distances[order].max())


@dataclass(frozen=True)
class MedianRejection:
    """Adaptive median rule.

    ``rule="median"``: reject ``d > k * median(d)``. ``rule="mad"``: reject
    ``d > median(d) + k * 1.4826 * MAD(d)`` (MAD: median absolute deviation, the 1.4826 factor
    makes it a standard deviation for Gaussian data). ``min_distance`` (m) is a floor on the
    threshold so that a perfect fit (median ~ 0) does not reject the noise.
    """

    k: float = 3.0
    rule: Literal["median", "mad"] = "median"
    min_distance: float = 0.02
    needs_normals: bool = field(default=False, init=False)

    def select(self, distances: FloatArray, ctx: RejectionContext) -> tuple[BoolArray, float]:
        """Keep ``d <=`` the median-based threshold."""
        med = float(np.median(distances)) if distances.size else 0.0
        if self.rule == "median":
            thr = self.k * med
        else:
            mad = float(np.median(np.abs(distances - med))) if distances.size else 0.0
            thr = med + self.k * 1.4826 * mad
        thr = max(thr, self.min_distance)
        return distances <= thr, thr


@dataclass(frozen=True)
class NormalRejection:
    """Normal compatibility: reject pairs whose normals differ by more than ``max_angle`` (rad).

    Normals are oriented towards each cloud's sensor (frame origin), so the test is signed and
    tells the two sides of a thin wall apart. ``max_distance`` (m) also caps the pair distance.
    """

    max_angle: float = float(np.deg2rad(30.0))
    max_distance: float = np.inf
    needs_normals: bool = field(default=True, init=False)

    def select(self, distances: FloatArray, ctx: RejectionContext) -> tuple[BoolArray, float]:
        """Keep pairs with ``cos(angle) >= cos(max_angle)`` and ``d <= max_distance``."""
        if ctx.normal_cos is None:
            raise ValueError("NormalRejection needs normals")
        mask = (ctx.normal_cos >= np.cos(self.max_angle)) & (distances <= self.max_distance)
        return mask, self.max_distance


@dataclass(frozen=True)
class RelativeMotionRejection:
    """Kd-ICP's relative-motion threshold (our reading; see the module docstring).

    ICP converges roughly linearly: the point motion of consecutive increments shrinks by a
    ratio ``rho_t = m_t / m_{t-1}``, so the error still left after increment ``t`` is about the
    geometric tail ``m_t * rho_t / (1 - rho_t)``. The threshold follows that estimate:

        ``tau_0 = initial``;  ``tau_t = clip(floor + factor * m_{t-1} * rho / (1 - rho), floor, initial)``

    with ``m`` the RMS displacement (m) of the inlier source points during an increment and
    ``rho`` clipped to ``[0, max_ratio]`` (``max_ratio`` also stands in for the unknown ratio
    after the first increment). While the clouds still move, or convergence is slow (large
    rotations converge slowly), the threshold stays wide so that the true partners of a badly
    initialised registration survive; when the motion dies out it shrinks to ``floor`` (m), the
    noise level, and rejects what a fixed wide threshold keeps.
    """

    initial: float = 1.0
    factor: float = 1.0
    floor: float = 0.1
    max_ratio: float = 0.95
    needs_normals: bool = field(default=False, init=False)

    def select(self, distances: FloatArray, ctx: RejectionContext) -> tuple[BoolArray, float]:
        """Keep ``d <= tau_t``."""
        if ctx.iteration == 0 or not np.isfinite(ctx.last_motion):
            thr = self.initial
        else:
            prev = ctx.previous_motion
            rho = self.max_ratio if not np.isfinite(prev) or prev <= 0.0 else ctx.last_motion / prev
            rho = float(np.clip(rho, 0.0, self.max_ratio))
            tail = ctx.last_motion * rho / (1.0 - rho)
            thr = float(np.clip(self.floor + self.factor * tail, self.floor, self.initial))
        return distances <= thr, thr


RejectionName = Literal["distance", "trimmed", "median", "mad", "normal", "relative_motion", "kd_icp"]


def make_rejection(name: str) -> Rejection:
    """Default-parameter strategy for a name (see the module docstring)."""
    table: dict[str, Rejection] = {
        "distance": DistanceRejection(),
        "trimmed": TrimmedRejection(),
        "median": MedianRejection(rule="median"),
        "mad": MedianRejection(k=3.0, rule="mad"),
        "normal": NormalRejection(max_distance=1.0),
        "relative_motion": RelativeMotionRejection(),
        "kd_icp": RelativeMotionRejection(),
    }
    if name not in table:
        raise ValueError(f"unknown rejection {name!r}; choose from {sorted(table)}")
    return table[name]


def _as_strategies(rejection: str | Rejection | Sequence[str | Rejection]) -> list[Rejection]:
    if isinstance(rejection, str) or not isinstance(rejection, Sequence):
        items: Sequence[str | Rejection] = [rejection]
    else:
        items = rejection
    return [make_rejection(r) if isinstance(r, str) else r for r in items]


# --------------------------------------------------------------------------------------------
# Result and solvers
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class IcpResult:
    """Outcome of :func:`icp`.

    Attributes:
        pose: ``(3,)`` ``T_target_source`` (m, m, rad).
        covariance: ``(3, 3)`` covariance of ``pose`` (m², m·rad, rad²): the simple
            inverse-Hessian estimate ``s² (JᵀJ)⁻¹`` of the point-to-line cost at the final
            inlier pairs, ``J`` the residual Jacobian w.r.t. ``(x, y, theta)`` and
            ``s² = Σ r² / (n - 3)`` the point-to-line residual variance. It is used for both
            methods (point-to-point residuals along a surface are sampling, not information),
            ignores the correspondence uncertainty that Censi's formula adds, and is therefore
            optimistic; it is large along directions the geometry does not constrain (a
            corridor's axis).
        inlier_ratio: inlier pairs / source points at the final iteration.
        residual: RMS (m) of the inlier residuals of the chosen method (point-to-line distance
            or point-to-point distance) at the final pose.
        iterations: iterations run.
        converged: ``True`` when the increment fell below ``tolerance`` before the cap.
        correspondences: ``(N,)`` target index matched to each source point at the last
            iteration, ``-1`` where the pair was rejected.
    """

    pose: FloatArray
    covariance: FloatArray
    inlier_ratio: float
    residual: float
    iterations: int
    converged: bool
    correspondences: IntArray


def _solve_point_to_point(p: FloatArray, q: FloatArray) -> FloatArray:
    """Closed-form rigid increment (target frame) minimising ``Σ |R p + t - q|²``."""
    mp = p.mean(axis=0)
    mq = q.mean(axis=0)
    a = p - mp
    b = q - mq
    th = np.arctan2(
        np.sum(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]), np.sum(a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1])
    )
    c, s = np.cos(th), np.sin(th)
    t = mq - np.array([c * mp[0] - s * mp[1], s * mp[0] + c * mp[1]])
    return np.array([t[0], t[1], th])


def _solve_point_to_line(p: FloatArray, q: FloatArray, nrm: FloatArray) -> FloatArray:
    """Gauss-Newton rigid increment (target frame) for ``Σ (n·(R p + t - q))²``.

    Linearised about the centroid of ``p`` for conditioning, with a tiny Levenberg damping so
    that a degenerate direction (a featureless corridor's axis) takes no step.
    """
    c = p.mean(axis=0)
    pc = p - c
    r = np.einsum("ni,ni->n", nrm, p - q)
    jac = np.column_stack([nrm[:, 0], nrm[:, 1], nrm[:, 1] * pc[:, 0] - nrm[:, 0] * pc[:, 1]])
    h = jac.T @ jac
    g = jac.T @ r
    lam = 1e-6 * (np.trace(h) / 3.0 + 1e-12)
    d = -np.linalg.solve(h + lam * np.eye(3), g)
    co, si = np.cos(d[2]), np.sin(d[2])
    # p -> R (p - c) + c + t  ==  R p + (c - R c + t)
    t = c - np.array([co * c[0] - si * c[1], si * c[0] + co * c[1]]) + d[:2]
    return np.array([t[0], t[1], d[2]])


def _point_to_line_covariance(
    p: FloatArray, q: FloatArray, nrm: FloatArray, pose: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Inverse-Hessian covariance of ``pose`` and the point-to-line residuals (m)."""
    r = np.einsum("ni,ni->n", nrm, p - q)
    rel = p - pose[:2]  # R(theta) p_source, whose theta-derivative is J rel
    jac = np.column_stack([nrm[:, 0], nrm[:, 1], nrm[:, 1] * rel[:, 0] - nrm[:, 0] * rel[:, 1]])
    h = jac.T @ jac
    dof = max(r.shape[0] - 3, 1)
    s2 = float(r @ r) / dof
    lam = 1e-9 * (np.trace(h) / 3.0 + 1e-12)
    cov = s2 * np.linalg.inv(h + lam * np.eye(3))
    return 0.5 * (cov + cov.T), r


def icp(
    source: ArrayLike,
    target: ArrayLike,
    initial: ArrayLike,
    *,
    method: Method = "point_to_line",
    rejection: str | Rejection | Sequence[str | Rejection] = "distance",
    max_iterations: int = 50,
    tolerance: tuple[float, float] = (1e-5, 1e-5),
    target_tree: cKDTree | None = None,
    source_features: ArrayLike | None = None,
    target_features: ArrayLike | None = None,
    feature_weight: ArrayLike = 1.0,
    normal_weight: float = 0.0,
    source_normals: ArrayLike | None = None,
    target_normals: ArrayLike | None = None,
    normal_neighbours: int = 15,
    min_inliers: int = 6,
) -> IcpResult:
    """Register ``source`` onto ``target`` starting from ``initial`` (``T_target_source``).

    Args:
        source: ``(N, 2)`` points in the source frame (m).
        target: ``(M, 2)`` points in the target frame (m).
        initial: ``(3,)`` first guess of ``T_target_source`` (m, m, rad).
        method: ``"point_to_line"`` (Gauss-Newton on target-normal distances) or
            ``"point_to_point"`` (closed-form SVD/atan2 step).
        rejection: strategy name, instance or sequence (see the module docstring).
        max_iterations: iteration cap.
        tolerance: ``(metres, radians)``: stop when the pose increment is below both.
        target_tree: prebuilt :class:`cKDTree` over ``augmented_coordinates(target, ...)`` with
            the same feature/normal channels as this call (plain ``cKDTree(target)`` without
            channels).
        source_features, target_features: ``(N, F)`` / ``(M, F)`` frame-invariant features.
        feature_weight: scalar or ``(F,)``, metres per feature unit in the kd-tree distance.
        normal_weight: metres per unit normal for the surface-orientation channel (0: off).
        source_normals, target_normals: unit normals in their own frames, facing that frame's
            sensor; estimated by PCA (:func:`estimate_normals`) when needed and not given.
        normal_neighbours: ``k`` of the PCA normals.
        min_inliers: stop (not converged) when fewer pairs survive the rejection.

    Returns:
        :class:`IcpResult`.
    """
    src = np.ascontiguousarray(np.asarray(source, dtype=np.float64))
    tgt = np.ascontiguousarray(np.asarray(target, dtype=np.float64))
    if src.ndim != 2 or src.shape[1] != 2 or tgt.ndim != 2 or tgt.shape[1] != 2:
        raise ValueError("source and target must be (N, 2) arrays")
    if method not in ("point_to_line", "point_to_point"):
        raise ValueError(f"unknown method {method!r}")
    pose = np.asarray(initial, dtype=np.float64).copy()
    strategies = _as_strategies(rejection)
    use_features = source_features is not None and target_features is not None
    need_normals = (
        method == "point_to_line" or normal_weight > 0.0 or any(s.needs_normals for s in strategies)
    )
    need_src_normals = normal_weight > 0.0 or any(s.needs_normals for s in strategies)

    spatial_tree: cKDTree | None = target_tree if (target_tree is not None and target_tree.m == 2) else None
    t_nrm: FloatArray | None = None
    if need_normals or method == "point_to_line":
        if target_normals is not None:
            t_nrm = np.asarray(target_normals, dtype=np.float64)
        else:
            if spatial_tree is None:
                spatial_tree = cKDTree(tgt)
            t_nrm = estimate_normals(tgt, normal_neighbours, spatial_tree)
    s_nrm: FloatArray | None = None
    if need_src_normals:
        s_nrm = (
            np.asarray(source_normals, dtype=np.float64)
            if source_normals is not None
            else estimate_normals(src, normal_neighbours)
        )

    tf = target_features if use_features else None
    sf = np.asarray(source_features, dtype=np.float64) if use_features else None
    if sf is not None and sf.ndim == 1:
        sf = sf[:, None]
    if target_tree is not None:
        tree = target_tree
    elif not use_features and normal_weight <= 0.0:
        tree = spatial_tree if spatial_tree is not None else cKDTree(tgt)
    else:
        tree = cKDTree(augmented_coordinates(tgt, tf, feature_weight, t_nrm, normal_weight))
    fw = np.asarray(feature_weight, dtype=np.float64)

    n_src = src.shape[0]
    last_motion = np.inf
    previous_motion = np.inf
    thresholds = [np.inf] * len(strategies)
    converged = False
    iterations = 0
    inl_idx = np.zeros(0, dtype=np.intp)
    matches = np.zeros(0, dtype=np.intp)
    for it in range(max_iterations):
        iterations = it + 1
        p = transform_points(pose, src)
        rot_nrm = _rotate(float(pose[2]), s_nrm) if s_nrm is not None else None
        if tree.m == 2:
            query = p
        else:
            cols = [p]
            if sf is not None:
                cols.append(sf * fw)
            if normal_weight > 0.0 and rot_nrm is not None:
                cols.append(rot_nrm * normal_weight)
            query = np.concatenate(cols, axis=1)
        _, matches = tree.query(query, k=1)
        q_all = tgt[matches]
        dist = np.linalg.norm(p - q_all, axis=1)
        cos_all = (
            np.einsum("ni,ni->n", rot_nrm, t_nrm[matches])
            if (rot_nrm is not None and t_nrm is not None)
            else None
        )
        keep = np.arange(n_src)
        for si, strat in enumerate(strategies):
            ctx = RejectionContext(
                it, last_motion, previous_motion, thresholds[si], None if cos_all is None else cos_all[keep]
            )
            mask, thr = strat.select(dist[keep], ctx)
            thresholds[si] = thr
            keep = keep[mask]
        inl_idx = keep
        if inl_idx.shape[0] < max(min_inliers, 3):
            break
        pi = p[inl_idx]
        qi = q_all[inl_idx]
        if method == "point_to_point":
            delta = _solve_point_to_point(pi, qi)
        else:
            assert t_nrm is not None
            delta = _solve_point_to_line(pi, qi, t_nrm[matches[inl_idx]])
        new_pose = compose(delta, pose)
        moved = transform_points(delta, pi) - pi
        previous_motion = last_motion
        last_motion = float(np.sqrt(np.mean(np.sum(moved * moved, axis=1))))
        step_t = float(np.hypot(*(new_pose[:2] - pose[:2])))
        step_r = abs(float(wrap_angle(new_pose[2] - pose[2])))
        pose = new_pose
        if step_t < tolerance[0] and step_r < tolerance[1]:
            converged = True
            break

    if inl_idx.shape[0] >= 3 and t_nrm is None:
        t_nrm = estimate_normals(tgt, normal_neighbours, cKDTree(tgt))
    return _result(pose, src, tgt, t_nrm, inl_idx, matches, iterations, converged, method == "point_to_point")


def _result(
    pose: FloatArray,
    src: FloatArray,
    tgt: FloatArray,
    t_nrm: FloatArray | None,
    inliers: IntArray,
    matches: IntArray,
    iterations: int,
    converged: bool,
    point_to_point: bool,
) -> IcpResult:
    """Assemble an :class:`IcpResult` from the final pose and inlier pairs ``src[inliers]`` ->
    ``tgt[matches[inliers]]``: covariance and point-to-line residuals at the inliers (the RMS is
    of point-to-point distances for ``point_to_point``)."""
    n_src = src.shape[0]
    corr = np.full(n_src, -1, dtype=np.intp)
    if inliers.shape[0] >= 3 and t_nrm is not None:
        corr[inliers] = matches[inliers]
        p = transform_points(pose, src[inliers])
        q = tgt[matches[inliers]]
        cov, r_line = _point_to_line_covariance(p, q, t_nrm[matches[inliers]], pose)
        r = np.linalg.norm(p - q, axis=1) if point_to_point else r_line
        residual = float(np.sqrt(np.mean(r * r)))
    else:
        cov = np.diag([np.inf, np.inf, np.inf])
        residual = np.inf
        converged = False
    return IcpResult(
        pose=pose,
        covariance=cov,
        inlier_ratio=float(inliers.shape[0]) / max(n_src, 1),
        residual=residual,
        iterations=iterations,
        converged=converged,
        correspondences=corr,
    )


# --------------------------------------------------------------------------------------------
# Compiled point-to-line ICP (the estimator's hot loop)
# --------------------------------------------------------------------------------------------


@njit(cache=True)
def _transform(pose: FloatArray, pts: FloatArray) -> FloatArray:
    c = math.cos(pose[2])
    s = math.sin(pose[2])
    out = np.empty_like(pts)
    for i in range(pts.shape[0]):
        out[i, 0] = pose[0] + c * pts[i, 0] - s * pts[i, 1]
        out[i, 1] = pose[1] + s * pts[i, 0] + c * pts[i, 1]
    return out


@njit(cache=True)
def _compose(a: FloatArray, b: FloatArray) -> FloatArray:
    """``a ⊕ b`` for two ``(3,)`` poses, yaw wrapped."""
    c = math.cos(a[2])
    s = math.sin(a[2])
    th = a[2] + b[2]
    return np.array(
        [a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], math.atan2(math.sin(th), math.cos(th))]
    )


@njit(cache=True)
def _p2l_step(
    p: FloatArray,
    tgt: FloatArray,
    tnrm: FloatArray,
    idx: NDArray[np.int64],
    dist: FloatArray,
    snrm: FloatArray,
    pose: FloatArray,
    cos_min: float,
    mad_k: float,
    min_distance: float,
    prior_pose: FloatArray,
    prior_w: FloatArray,
    prior_ratio: float = 0.0,
) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Select pairs (finite distance, normals within ``acos(cos_min)``, MAD rule) and solve the
    damped Gauss-Newton point-to-line increment about the inliers' centroid, with the prior
    ``(pose - prior_pose)^T prior_w (pose - prior_pose)`` added to the cost when ``prior_w`` is
    not zero (a motion prior: it holds the directions the scan does not constrain)."""
    n = p.shape[0]
    m = tgt.shape[0]
    ok = np.zeros(n, dtype=np.bool_)
    c = math.cos(pose[2])
    s = math.sin(pose[2])
    use_normals = snrm.shape[0] == n
    cnt = 0
    for i in range(n):
        j = idx[i]
        if j >= m or not math.isfinite(dist[i]):
            continue
        if use_normals:
            nx = c * snrm[i, 0] - s * snrm[i, 1]
            ny = s * snrm[i, 0] + c * snrm[i, 1]
            if nx * tnrm[j, 0] + ny * tnrm[j, 1] < cos_min:
                continue
        ok[i] = True
        cnt += 1
    delta = np.zeros(3)
    if cnt < 3:
        return delta, ok
    d_ok = np.empty(cnt)
    k = 0
    for i in range(n):
        if ok[i]:
            d_ok[k] = dist[i]
            k += 1
    med = np.median(d_ok)
    mad = np.median(np.abs(d_ok - med))
    thr = max(med + mad_k * 1.4826 * mad, min_distance)
    cx = 0.0
    cy = 0.0
    cnt = 0
    for i in range(n):
        if ok[i] and dist[i] > thr:
            ok[i] = False
        if ok[i]:
            cx += p[i, 0]
            cy += p[i, 1]
            cnt += 1
    if cnt < 3:
        return delta, ok
    cx /= cnt
    cy /= cnt
    h = np.zeros((3, 3))
    g = np.zeros(3)
    jac = np.empty(3)
    for i in range(n):
        if not ok[i]:
            continue
        j = idx[i]
        nx = tnrm[j, 0]
        ny = tnrm[j, 1]
        r = nx * (p[i, 0] - tgt[j, 0]) + ny * (p[i, 1] - tgt[j, 1])
        jac[0] = nx
        jac[1] = ny
        jac[2] = ny * (p[i, 0] - cx) - nx * (p[i, 1] - cy)
        for a in range(3):
            g[a] += jac[a] * r
            for b in range(3):
                h[a, b] += jac[a] * jac[b]
    if prior_w[0, 0] + prior_w[1, 1] + prior_w[2, 2] > 0.0:
        # the new pose is pose + A d to first order, d = (t, dtheta) about the centroid
        amat = np.eye(3)
        amat[0, 2] = -(pose[1] - cy)
        amat[1, 2] = pose[0] - cx
        e0 = pose - prior_pose
        e0[2] = math.atan2(math.sin(e0[2]), math.cos(e0[2]))
        w = prior_w
        if prior_ratio > 0.0:
            # only along translation directions the scan hardly constrains (a corridor's axis)
            vals, vecs = np.linalg.eigh(h[:2, :2])
            w = np.zeros((3, 3))
            for k in range(2):
                if vals[k] < prior_ratio * vals[1]:
                    v = np.zeros(3)
                    v[0] = vecs[0, k]
                    v[1] = vecs[1, k]
                    wk = v @ prior_w @ v
                    for a in range(3):
                        for b in range(3):
                            w[a, b] += wk * v[a] * v[b]
        aw = amat.T @ w
        h += aw @ amat
        g += aw @ e0
    lam = 1e-6 * (h[0, 0] + h[1, 1] + h[2, 2]) / 3.0 + 1e-12
    for a in range(3):
        h[a, a] += lam
    d = -np.linalg.solve(h, g)
    co = math.cos(d[2])
    si = math.sin(d[2])
    delta[0] = cx - (co * cx - si * cy) + d[0]
    delta[1] = cy - (si * cx + co * cy) + d[1]
    delta[2] = d[2]
    return delta, ok


@njit(cache=True)
def _p2l_loop(
    src: FloatArray,
    tgt: FloatArray,
    tnrm: FloatArray,
    snrm: FloatArray,
    grid: tuple[FloatArray, NDArray[np.int64], NDArray[np.int64], float, float, int, int, float],
    initial: FloatArray,
    max_distance: float,
    cos_min: float,
    mad_k: float,
    min_distance: float,
    max_iterations: int,
    tol_xy: float,
    tol_theta: float,
    prior_pose: FloatArray,
    prior_w: FloatArray,
    prior_ratio: float,
) -> tuple[FloatArray, NDArray[np.bool_], NDArray[np.int64], int, bool]:
    """The whole point-to-line ICP loop on a :class:`PointGrid` target: pose, inlier mask,
    matches, iterations and the converged flag (the same steps as the Python loop below)."""
    sorted_pts, order, start, xmin, ymin, nx, ny, bucket = grid
    pose = initial.copy()
    n = src.shape[0]
    ok = np.zeros(n, dtype=np.bool_)
    idx = np.zeros(n, dtype=np.int64)
    converged = False
    iterations = 0
    for it in range(max_iterations):
        iterations = it + 1
        p = _transform(pose, src)
        dist, idx = grid_query(p, sorted_pts, order, start, xmin, ymin, nx, ny, bucket, max_distance)
        delta, ok = _p2l_step(
            p,
            tgt,
            tnrm,
            idx,
            dist,
            snrm,
            pose,
            cos_min,
            mad_k,
            min_distance,
            prior_pose,
            prior_w,
            prior_ratio,
        )
        if ok.sum() < 6:
            break
        pose = _compose(delta, pose)
        if math.hypot(delta[0], delta[1]) < tol_xy and abs(delta[2]) < tol_theta:
            converged = True
            break
    return pose, ok, idx, iterations, converged


def icp_point_to_line(
    source: FloatArray,
    target: FloatArray,
    target_normals: FloatArray,
    target_tree: cKDTree | PointGrid,
    initial: ArrayLike,
    max_distance: float,
    mad_k: float = 3.0,
    min_distance: float = 0.02,
    max_iterations: int = 30,
    tolerance: tuple[float, float] = (1e-4, 1e-4),
    source_normals: FloatArray | None = None,
    max_angle: float = float(np.deg2rad(60.0)),
    max_points: int | None = None,
    prior: tuple[FloatArray, FloatArray] | None = None,
    prior_ratio: float = 0.0,
) -> IcpResult:
    """Point-to-line ICP with the inner loop compiled: the same algorithm as :func:`icp` with
    ``rejection=[DistanceRejection(max_distance) or NormalRejection(max_angle, max_distance),
    MedianRejection(mad_k, "mad", min_distance)]`` (normals are checked when ``source_normals``
    are given), for a prebuilt target (points, PCA normals, and a kd-tree or, faster, a
    :class:`~slam2d.matching.nearest.PointGrid`: with a grid the whole loop runs compiled and
    gives the same result as with the kd-tree). Frames, units and the
    result are as :func:`icp`. ``max_points``: an evenly spaced subset of at most this many
    source points is registered (the inlier ratio then refers to the subset).
    ``prior``: ``(pose (3,), W (3, 3))`` adds ``(x - pose)^T W (x - pose)`` to the sum of squared
    point-to-line residuals (m²), a Gaussian prior on the result ``x`` (target frame) with
    information ``W`` in those units: ``W = sigma_p² Sigma⁻¹`` for a prior covariance ``Sigma``
    and an effective per-point residual std ``sigma_p`` (m). The result's covariance stays the
    scan's own. ``prior_ratio > 0`` applies the prior only along the translation directions
    whose Hessian eigenvalue is below ``prior_ratio`` times the largest (where the scan hardly
    constrains the pose: a corridor's axis), so elsewhere the scan alone decides.
    """
    src = np.ascontiguousarray(source, dtype=np.float64)
    if max_points is not None and src.shape[0] > max_points:
        keep = np.round(np.linspace(0, src.shape[0] - 1, max_points)).astype(np.int64)
        src = np.ascontiguousarray(src[keep])
        if source_normals is not None:
            source_normals = np.asarray(source_normals)[keep]
    tgt = np.ascontiguousarray(target, dtype=np.float64)
    tnrm = np.ascontiguousarray(target_normals, dtype=np.float64)
    snrm = (
        np.zeros((0, 2)) if source_normals is None else np.ascontiguousarray(source_normals, dtype=np.float64)
    )
    cos_min = float(np.cos(max_angle))
    pose = np.asarray(initial, dtype=np.float64).copy()
    ratio = float(prior_ratio)
    if prior is None:
        pp, pw = np.zeros(3), np.zeros((3, 3))
    else:
        pp = np.ascontiguousarray(prior[0], dtype=np.float64).reshape(3)
        pw = np.ascontiguousarray(prior[1], dtype=np.float64).reshape(3, 3)
    if isinstance(target_tree, PointGrid):
        pose, ok, idx, iterations, converged = _p2l_loop(
            src,
            tgt,
            tnrm,
            snrm,
            target_tree.arrays,
            pose,
            float(max_distance),
            cos_min,
            float(mad_k),
            float(min_distance),
            int(max_iterations),
            float(tolerance[0]),
            float(tolerance[1]),
            pp,
            pw,
            ratio,
        )
        return _result(pose, src, tgt, tnrm, np.flatnonzero(ok), idx, iterations, converged, False)
    n = src.shape[0]
    converged = False
    iterations = 0
    ok = np.zeros(n, dtype=bool)
    idx = np.zeros(n, dtype=np.int64)
    for it in range(max_iterations):
        iterations = it + 1
        p = _transform(pose, src)
        dist, idx = target_tree.query(p, k=1, distance_upper_bound=max_distance)
        delta, ok = _p2l_step(
            p, tgt, tnrm, idx.astype(np.int64), dist, snrm, pose, cos_min, mad_k, min_distance, pp, pw, ratio
        )
        if int(ok.sum()) < 6:
            break
        pose = _compose(delta, pose)
        if math.hypot(delta[0], delta[1]) < tolerance[0] and abs(delta[2]) < tolerance[1]:
            converged = True
            break
    return _result(pose, src, tgt, tnrm, np.flatnonzero(ok), idx, iterations, converged, False)
