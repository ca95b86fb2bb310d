"""The estimators' ICP: point-to-line registration of 2D point clouds, its loop compiled (numba).

Frames and units: ``source`` points are in the source frame, ``target`` points in the target
frame, both in metres. Poses are ``(x, y, theta)`` (m, m, rad); the result's ``pose`` is
``T_target_source``, i.e. ``transform_points(pose, source)`` lands on ``target``.

:func:`icp_point_to_line` searches the target through a
:class:`~slam2d.matching.nearest.PointGrid` (exact nearest neighbours within the pair
distance) so that the whole loop runs compiled. Per iteration it rejects pairs by normal
compatibility (when source normals are given) and by the MAD rule, and takes one damped
Gauss-Newton point-to-line step, optionally with a Gaussian prior on the pose. It is the
reference :func:`slam2d.matching.icp_reference.icp` with ``rejection=[DistanceRejection or
NormalRejection, MedianRejection("mad")]``; that module holds the general ICP (point-to-point,
feature channels, five rejection rules) used by the benchmarks and the tests.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from slam2d.geometry import transform_points
from slam2d.kernels import compose_poses, transform_pose_points
from slam2d.matching.nearest import PointGrid, grid_query

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]
BoolArray = NDArray[np.bool_]
GridArrays = tuple[FloatArray, NDArray[np.int64], NDArray[np.int64], float, float, int, int, float]

__all__ = ["IcpResult", "assemble_result", "icp_point_to_line"]


@dataclass(frozen=True, eq=False)
class IcpResult:
    """Outcome of :func:`icp_point_to_line` (and of the reference
    :func:`slam2d.matching.icp_reference.icp`).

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


def assemble_result(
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
# Compiled point-to-line ICP (the estimators' hot loop)
# --------------------------------------------------------------------------------------------


@njit(cache=True)
def _gate_pairs(
    n_target: int,
    tnrm: FloatArray,
    idx: NDArray[np.int64],
    dist: FloatArray,
    snrm: FloatArray,
    pose: FloatArray,
    cos_min: float,
) -> tuple[BoolArray, int]:
    """Pairs with a partner within the pair distance (finite ``dist``) whose normals, where source
    normals ``snrm`` are given, lie within ``acos(cos_min)``: the mask and its count."""
    n = idx.shape[0]
    ok = np.zeros(n, dtype=np.bool_)
    c = math.cos(pose[2])
    s = math.sin(pose[2])
    use_normals = snrm.shape[0] == n
    cnt = 0
    for i in range(n):
        j = idx[i]
        if j >= n_target or not math.isfinite(dist[i]):
            continue
        if use_normals:
            nx = c * snrm[i, 0] - s * snrm[i, 1]
            ny = s * snrm[i, 0] + c * snrm[i, 1]
            if nx * tnrm[j, 0] + ny * tnrm[j, 1] < cos_min:
                continue
        ok[i] = True
        cnt += 1
    return ok, cnt


@njit(cache=True)
def _mad_trim(
    p: FloatArray, dist: FloatArray, ok: BoolArray, cnt: int, mad_k: float, min_distance: float
) -> tuple[int, float, float]:
    """Drop from ``ok`` (in place, ``cnt`` pairs) those farther than
    ``max(median + mad_k * 1.4826 * MAD, min_distance)``; the survivors' count and coordinate sums."""
    n = p.shape[0]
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
    return cnt, cx, cy


@njit(cache=True)
def _normal_equations(
    p: FloatArray,
    tgt: FloatArray,
    tnrm: FloatArray,
    idx: NDArray[np.int64],
    ok: BoolArray,
    cx: float,
    cy: float,
) -> tuple[FloatArray, FloatArray]:
    """Gauss-Newton ``(H (3, 3), g (3,))`` of the point-to-line residuals of the pairs ``ok``,
    the rotation taken about ``(cx, cy)``."""
    h = np.zeros((3, 3))
    g = np.zeros(3)
    jac = np.empty(3)
    for i in range(p.shape[0]):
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
    return h, g


@njit(cache=True)
def _weak_prior_weight(h: FloatArray, prior_w: FloatArray, prior_ratio: float) -> FloatArray:
    """``prior_w`` kept only along the translation eigenvectors of ``h[:2, :2]`` whose eigenvalue is
    below ``prior_ratio`` times the largest (the directions the scan hardly constrains)."""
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
    return w


@njit(cache=True)
def _add_prior(
    h: FloatArray,
    g: FloatArray,
    pose: FloatArray,
    cx: float,
    cy: float,
    prior_pose: FloatArray,
    prior_w: FloatArray,
    prior_ratio: float,
) -> tuple[FloatArray, FloatArray]:
    """``h`` and ``g`` with the prior ``(pose - prior_pose)^T W (pose - prior_pose)`` added."""
    # the new pose is pose + A d to first order, d = (t, dtheta) about the centroid
    amat = np.eye(3)
    amat[0, 2] = -(pose[1] - cy)
    amat[1, 2] = pose[0] - cx
    e0 = pose - prior_pose
    e0[2] = math.atan2(math.sin(e0[2]), math.cos(e0[2]))
    w = prior_w
    if prior_ratio > 0.0:
        w = _weak_prior_weight(h, prior_w, prior_ratio)
    aw = amat.T @ w
    return h + aw @ amat, g + aw @ e0


@njit(cache=True)
def _damped_step(h: FloatArray, g: FloatArray, cx: float, cy: float) -> FloatArray:
    """The increment ``(3,)`` (target frame) of the damped system ``h d = -g`` about ``(cx, cy)``."""
    lam = 1e-6 * (h[0, 0] + h[1, 1] + h[2, 2]) / 3.0 + 1e-12
    for a in range(3):
        h[a, a] += lam
    d = -np.linalg.solve(h, g)
    co = math.cos(d[2])
    si = math.sin(d[2])
    delta = np.zeros(3)
    delta[0] = cx - (co * cx - si * cy) + d[0]
    delta[1] = cy - (si * cx + co * cy) + d[1]
    delta[2] = d[2]
    return delta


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
) -> tuple[FloatArray, BoolArray]:
    """Select pairs (finite distance, normals within ``acos(cos_min)``, MAD rule) and solve the
    damped Gauss-Newton point-to-line increment about the inliers' centroid, with the prior
    ``(pose - prior_pose)^T prior_w (pose - prior_pose)`` added to the cost when ``prior_w`` is
    not zero (a motion prior: it holds the directions the scan does not constrain)."""
    ok, cnt = _gate_pairs(tgt.shape[0], tnrm, idx, dist, snrm, pose, cos_min)
    if cnt < 3:
        return np.zeros(3), ok
    cnt, cx, cy = _mad_trim(p, dist, ok, cnt, mad_k, min_distance)
    if cnt < 3:
        return np.zeros(3), ok
    cx /= cnt
    cy /= cnt
    h, g = _normal_equations(p, tgt, tnrm, idx, ok, cx, cy)
    if prior_w[0, 0] + prior_w[1, 1] + prior_w[2, 2] > 0.0:
        h, g = _add_prior(h, g, pose, cx, cy, prior_pose, prior_w, prior_ratio)
    return _damped_step(h, g, cx, cy), ok


@njit(cache=True)
def _p2l_loop(
    src: FloatArray,
    tgt: FloatArray,
    tnrm: FloatArray,
    snrm: FloatArray,
    grid: GridArrays,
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
) -> tuple[FloatArray, BoolArray, NDArray[np.int64], int, bool]:
    """The whole point-to-line ICP loop on a :class:`PointGrid` target (``grid``: its
    :attr:`~PointGrid.arrays`): pose, inlier mask, matches, iterations and the converged flag."""
    sorted_pts, order, start, xmin, ymin, nx, ny, bucket = grid
    pose = initial.copy()
    n = src.shape[0]
    ok = np.zeros(n, dtype=np.bool_)
    idx = np.zeros(n, dtype=np.int64)
    converged = False
    iterations = 0
    for it in range(max_iterations):
        iterations = it + 1
        p = transform_pose_points(pose, src)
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
        pose = compose_poses(delta, pose)
        if math.hypot(delta[0], delta[1]) < tol_xy and abs(delta[2]) < tol_theta:
            converged = True
            break
    return pose, ok, idx, iterations, converged


def icp_point_to_line(
    source: FloatArray,
    target: FloatArray,
    target_normals: FloatArray,
    target_tree: PointGrid,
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
    """Point-to-line ICP of ``source`` onto a prebuilt target (points, PCA normals and their
    :class:`~slam2d.matching.nearest.PointGrid` ``target_tree``), the whole loop compiled: the
    reference :func:`~slam2d.matching.icp_reference.icp` with ``rejection=[DistanceRejection(max_distance)
    or NormalRejection(max_angle, max_distance), MedianRejection(mad_k, "mad", min_distance)]``
    (normals are checked when ``source_normals`` are given). ``max_points``: an evenly spaced subset
    of at most this many source points is registered (the inlier ratio then refers to the subset).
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
    if prior is None:
        pp, pw = np.zeros(3), np.zeros((3, 3))
    else:
        pp = np.ascontiguousarray(prior[0], dtype=np.float64).reshape(3)
        pw = np.ascontiguousarray(prior[1], dtype=np.float64).reshape(3, 3)
    pose, ok, idx, iterations, converged = _p2l_loop(
        src,
        tgt,
        tnrm,
        snrm,
        target_tree.arrays,
        np.asarray(initial, dtype=np.float64).copy(),
        float(max_distance),
        float(np.cos(max_angle)),
        float(mad_k),
        float(min_distance),
        int(max_iterations),
        float(tolerance[0]),
        float(tolerance[1]),
        pp,
        pw,
        float(prior_ratio),
    )
    return assemble_result(pose, src, tgt, tnrm, np.flatnonzero(ok), idx, iterations, converged, False)
