"""The reference Iterative Closest Point of 2D point clouds (point-to-point and point-to-line).

The estimators register scans with the compiled point-to-line ICP of :mod:`slam2d.matching.icp`
(one fixed rejection chain, a :class:`~slam2d.matching.nearest.PointGrid` target); this module is
the general ICP it was checked against, used by the registration benchmark and the tests.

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

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from slam2d.geometry import compose, estimate_normals, transform_points, wrap_angle
from slam2d.matching.icp import IcpResult, assemble_result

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
    "icp",
    "make_rejection",
]


# --------------------------------------------------------------------------------------------
# Feature coordinates
# --------------------------------------------------------------------------------------------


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
# Solvers and the ICP loop
# --------------------------------------------------------------------------------------------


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
    src, tgt = _clouds(source, target, method)
    strategies = _as_strategies(rejection)
    use_features = source_features is not None and target_features is not None
    need_src_normals = normal_weight > 0.0 or any(s.needs_normals for s in strategies)
    spatial_tree: cKDTree | None = target_tree if (target_tree is not None and target_tree.m == 2) else None
    t_nrm: FloatArray | None = None
    if method == "point_to_line" or need_src_normals:
        t_nrm, spatial_tree = _target_normals(tgt, target_normals, spatial_tree, normal_neighbours)
    s_nrm: FloatArray | None = None
    if need_src_normals:
        s_nrm = (
            np.asarray(source_normals, dtype=np.float64)
            if source_normals is not None
            else estimate_normals(src, normal_neighbours)
        )
    sf = np.asarray(source_features, dtype=np.float64) if use_features else None
    if sf is not None and sf.ndim == 1:
        sf = sf[:, None]
    if target_tree is not None:
        tree = target_tree
    elif not use_features and normal_weight <= 0.0:
        tree = spatial_tree if spatial_tree is not None else cKDTree(tgt)
    else:
        tf = target_features if use_features else None
        tree = cKDTree(augmented_coordinates(tgt, tf, feature_weight, t_nrm, normal_weight))
    fw = np.asarray(feature_weight, dtype=np.float64)
    pairs = _Pairs(src, tgt, t_nrm, s_nrm, tree, sf, fw, normal_weight)
    pose = np.asarray(initial, dtype=np.float64).copy()
    pose, inl_idx, matches, iterations, converged = _iterate(
        pairs, pose, method, strategies, max_iterations, tolerance, min_inliers
    )
    if inl_idx.shape[0] >= 3 and t_nrm is None:
        t_nrm = estimate_normals(tgt, normal_neighbours, cKDTree(tgt))
    point_to_point = method == "point_to_point"
    return assemble_result(pose, src, tgt, t_nrm, inl_idx, matches, iterations, converged, point_to_point)


def _clouds(source: ArrayLike, target: ArrayLike, method: str) -> tuple[FloatArray, FloatArray]:
    """Source and target as contiguous ``(N, 2)`` float64 arrays; checks them and ``method``."""
    src = np.ascontiguousarray(np.asarray(source, dtype=np.float64))
    tgt = np.ascontiguousarray(np.asarray(target, dtype=np.float64))
    if src.ndim != 2 or src.shape[1] != 2 or tgt.ndim != 2 or tgt.shape[1] != 2:
        raise ValueError("source and target must be (N, 2) arrays")
    if method not in ("point_to_line", "point_to_point"):
        raise ValueError(f"unknown method {method!r}")
    return src, tgt


def _target_normals(
    tgt: FloatArray, given: ArrayLike | None, spatial_tree: cKDTree | None, k: int
) -> tuple[FloatArray, cKDTree | None]:
    """The target's normals (``given``, or PCA over ``k`` neighbours) and its 2D kd-tree (built
    here when the normals needed one and none was given)."""
    if given is not None:
        return np.asarray(given, dtype=np.float64), spatial_tree
    if spatial_tree is None:
        spatial_tree = cKDTree(tgt)
    return estimate_normals(tgt, k, spatial_tree), spatial_tree


@dataclass(frozen=True, eq=False)
class _Pairs:
    """What one correspondence search needs: the clouds, their normals (``None`` where not
    needed), the kd-tree over the (augmented) target and the source's feature channels."""

    src: FloatArray
    tgt: FloatArray
    t_nrm: FloatArray | None
    s_nrm: FloatArray | None
    tree: cKDTree
    sf: FloatArray | None
    fw: FloatArray
    normal_weight: float

    def find(
        self, pose: FloatArray
    ) -> tuple[FloatArray, IntArray, FloatArray, FloatArray, FloatArray | None]:
        """Source points at ``pose``, their nearest target indices, those targets, the pair
        distances and the normal cosines (``None`` without both normals)."""
        p = transform_points(pose, self.src)
        rot_nrm = _rotate(float(pose[2]), self.s_nrm) if self.s_nrm is not None else None
        if self.tree.m == 2:
            query = p
        else:
            cols = [p]
            if self.sf is not None:
                cols.append(self.sf * self.fw)
            if self.normal_weight > 0.0 and rot_nrm is not None:
                cols.append(rot_nrm * self.normal_weight)
            query = np.concatenate(cols, axis=1)
        _, matches = self.tree.query(query, k=1)
        q_all = self.tgt[matches]
        dist = np.linalg.norm(p - q_all, axis=1)
        cos_all = (
            np.einsum("ni,ni->n", rot_nrm, self.t_nrm[matches])
            if (rot_nrm is not None and self.t_nrm is not None)
            else None
        )
        return p, matches, q_all, dist, cos_all


def _iterate(
    pairs: _Pairs,
    pose: FloatArray,
    method: str,
    strategies: list[Rejection],
    max_iterations: int,
    tolerance: tuple[float, float],
    min_inliers: int,
) -> tuple[FloatArray, IntArray, IntArray, int, bool]:
    """The ICP iterations from ``pose``: final pose, inlier indices, matches, iterations, converged."""
    last_motion = np.inf
    previous_motion = np.inf
    thresholds = [np.inf] * len(strategies)
    converged = False
    iterations = 0
    inl_idx = np.zeros(0, dtype=np.intp)
    matches = np.zeros(0, dtype=np.intp)
    for it in range(max_iterations):
        iterations = it + 1
        p, matches, q_all, dist, cos_all = pairs.find(pose)
        keep = np.arange(pairs.src.shape[0])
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
            assert pairs.t_nrm is not None
            delta = _solve_point_to_line(pi, qi, pairs.t_nrm[matches[inl_idx]])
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
    return pose, inl_idx, matches, iterations, converged
