"""Scan scoring and the RBPF's improved proposal on per-particle TSDF tiles (numba).

Cartographer's TSDF scan matching: a scan point's cost is the interpolated ``|TSDF|`` at its
position. Here the TSDF value ``v`` (normalised to [-1, 1], :mod:`slam2d.maps.tiled_tsdf`) is
interpolated bilinearly between the centres of the observed cells around the point (cells with
weight >= ``min_weight``; the interpolation weights are renormalised over them), and
``d = |v| t`` (``t`` the truncation, m) is read as the point's distance to the surface, so the
point contributes, like the log-odds end-point model of :mod:`slam2d.matching.likelihood`,
``exp(-d^2 / (2 sigma^2))`` to the *score* and ``-d^2 / (2 sigma^2)`` to the *log-likelihood*.
A point on no observed cell, or in the truncated region (``|v| >= 1``), is not matched and
contributes the capped penalty ``-t^2 / (2 sigma^2)``.

:func:`tsdf_hill_climb` and :func:`tsdf_propose` are GMapping's hill climbing and the improved
proposal of :func:`slam2d.matching.likelihood.propose` with this score (same moves, candidates,
motion prior and Gaussian fit, shared from that module).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange
from numpy.typing import NDArray

from slam2d.kernels import COW_TILE_MASK as TILE_MASK
from slam2d.kernels import COW_TILE_SHIFT as TILE_SHIFT
from slam2d.matching.likelihood import climb_move, fit_gaussian, motion_log_prior, proposal_pose

FloatArray = NDArray[np.float64]


@njit(cache=True, inline="always")
def _tsdf_at(
    values: NDArray[np.float32],
    weights: NDArray[np.float32],
    table: NDArray[np.int32],
    u: float,
    v: float,
    min_weight: float,
) -> tuple[float, bool]:
    """Bilinear TSDF value at continuous cell coordinates ``(u, v)`` over the observed cells of the
    four around it; ``(value, observed)``."""
    th, tw = table.shape
    fu = u - 0.5
    fv = v - 0.5
    ix = int(math.floor(fu))
    iy = int(math.floor(fv))
    a = fu - ix
    b = fv - iy
    sw = 0.0
    sv = 0.0
    for dy in range(2):
        for dx in range(2):
            cx = ix + dx
            cy = iy + dy
            if cx < 0 or cy < 0:
                continue
            tx = cx >> TILE_SHIFT
            ty = cy >> TILE_SHIFT
            if tx >= tw or ty >= th:
                continue
            t = table[ty, tx]
            if weights[t, cy & TILE_MASK, cx & TILE_MASK] < min_weight:
                continue
            wt = (a if dx else 1.0 - a) * (b if dy else 1.0 - b)
            sw += wt
            sv += wt * values[t, cy & TILE_MASK, cx & TILE_MASK]
    if sw <= 1e-9:
        return 0.0, False
    return sv / sw, True


@njit(cache=True)
def tsdf_scan_likelihood(
    values: NDArray[np.float32],
    weights: NDArray[np.float32],
    table: NDArray[np.int32],
    origin_x: float,
    origin_y: float,
    resolution: float,
    pts: FloatArray,
    x: float,
    y: float,
    th: float,
    sigma: float,
    trunc: float,
    min_weight: float,
) -> tuple[float, float, int]:
    """``(score, loglik, matched)`` of robot-frame end points ``pts`` ``(M, 2)`` at pose (x, y, th)
    against the TSDF tiles ``table`` of the pools ``values`` / ``weights``."""
    inv_res = 1.0 / resolution
    c = math.cos(th)
    s = math.sin(th)
    inv2s2 = 1.0 / (2.0 * sigma * sigma)
    cap = trunc * trunc * inv2s2
    score = 0.0
    loglik = 0.0
    matched = 0
    for i in range(pts.shape[0]):
        wx = x + c * pts[i, 0] - s * pts[i, 1]
        wy = y + s * pts[i, 0] + c * pts[i, 1]
        u = (wx - origin_x) * inv_res
        v = (wy - origin_y) * inv_res
        val, ok = _tsdf_at(values, weights, table, u, v, min_weight)
        a = abs(val)
        if ok and a < 1.0:
            d2 = (a * trunc) ** 2 * inv2s2
            score += math.exp(-d2)
            loglik -= d2
            matched += 1
        else:
            loglik -= cap
    return score, loglik, matched


@njit(cache=True)
def tsdf_hill_climb(
    values: NDArray[np.float32],
    weights: NDArray[np.float32],
    table: NDArray[np.int32],
    origin_x: float,
    origin_y: float,
    resolution: float,
    pts: FloatArray,
    pose: FloatArray,
    sigma: float,
    trunc: float,
    min_weight: float,
    linear_step: float,
    angular_step: float,
    refinements: int,
) -> tuple[FloatArray, float]:
    """:func:`slam2d.matching.likelihood.hill_climb` on the TSDF score: the pose ``(3,)`` and its score."""
    best = pose.copy()
    best_score, _, _ = tsdf_scan_likelihood(
        values, weights, table, origin_x, origin_y, resolution, pts, best[0], best[1], best[2], sigma, trunc,
        min_weight,
    )  # fmt: skip
    ls = linear_step
    a_s = angular_step
    r = 0
    while r < refinements:
        cand = best.copy()
        cand_score = best_score
        for move in range(6):
            x, y, t = climb_move(best, move, ls, a_s)
            sc, _, _ = tsdf_scan_likelihood(
                values, weights, table, origin_x, origin_y, resolution, pts, x, y, t, sigma, trunc, min_weight
            )
            if sc > cand_score:
                cand_score = sc
                cand[0] = x
                cand[1] = y
                cand[2] = t
        if cand_score > best_score:
            best = cand
            best_score = cand_score
        else:
            ls *= 0.5
            a_s *= 0.5
            r += 1
    return best, best_score


@njit(cache=True, parallel=True)
def tsdf_propose(
    values: NDArray[np.float32],
    weights: NDArray[np.float32],
    tables: NDArray[np.int32],
    origin_x: float,
    origin_y: float,
    resolution: float,
    pts: FloatArray,
    predicted: FloatArray,
    motion_std: FloatArray,
    sigma: float,
    trunc: float,
    min_weight: float,
    linear_step: float,
    angular_step: float,
    refinements: int,
    gain: float,
    kernel: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """:func:`slam2d.matching.likelihood.propose` with every particle's TSDF (``tables[k]``):
    ``(match (N,3), mean (N,3), cov (N,3,3), log_eta (N,), matched_fraction (N,))``."""
    n = predicted.shape[0]
    m = pts.shape[0]
    match = np.empty((n, 3))
    mean = np.empty((n, 3))
    cov = np.zeros((n, 3, 3))
    log_eta = np.empty(n)
    frac = np.empty(n)
    kk = kernel.shape[0]
    for k in prange(n):
        logw = np.empty(kk)
        cand = np.empty((kk, 3))
        table = tables[k]
        pose, _ = tsdf_hill_climb(
            values, weights, table, origin_x, origin_y, resolution, pts, predicted[k], sigma, trunc,
            min_weight, linear_step, angular_step, refinements,
        )  # fmt: skip
        match[k] = pose
        _, _, matched = tsdf_scan_likelihood(
            values, weights, table, origin_x, origin_y, resolution, pts, pose[0], pose[1], pose[2], sigma,
            trunc, min_weight,
        )  # fmt: skip
        frac[k] = matched / max(m, 1)
        for j in range(kk):
            cx, cy, ct = proposal_pose(pose, kernel, j, resolution, angular_step)
            cand[j, 0] = cx
            cand[j, 1] = cy
            cand[j, 2] = ct
            _, ll, _ = tsdf_scan_likelihood(
                values, weights, table, origin_x, origin_y, resolution, pts, cx, cy, ct, sigma, trunc,
                min_weight,
            )  # fmt: skip
            logw[j] = gain * ll + motion_log_prior(cx, cy, ct, predicted[k], motion_std)
        mk, ck, ek = fit_gaussian(cand, logw, pose[2])
        mean[k] = mk
        cov[k] = ck
        log_eta[k] = ek
    return match, mean, cov, log_eta, frac
