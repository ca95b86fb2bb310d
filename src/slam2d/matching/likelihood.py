"""GMapping's scan matching on per-particle tiled maps, written once over the per-cell score (numba).

A beam end point at continuous cell coordinates ``(u, v)`` of a particle's map either *matches*,
at a squared distance ``d^2`` (m^2) from the surface, or does not. A matched point contributes
``exp(-d^2 / (2 sigma^2))`` to the scan's *score* and ``-d^2 / (2 sigma^2)`` to its
*log-likelihood*; an unmatched one contributes a capped penalty ``-r^2 / (2 sigma^2)`` to the
log-likelihood (robust to unmapped space). This is GMapping's scoring (``ScanMatcher::score`` /
``likelihoodAndScore``). How ``d`` and ``r`` are read from a map is the map's *cell model*, a
small named tuple of the map's pools and parameters:

* :class:`LogOddsCells` (here), copy-on-write log-odds tiles (:mod:`slam2d.maps.tiled`): ``d``
  is the distance to the centre of the nearest occupied cell (log-odds above ``occ_threshold``)
  among the 3 x 3 around the point, ``r = 1.5`` cells;
* :class:`~slam2d.matching.tsdf_likelihood.TsdfCells`, TSDF tiles
  (:mod:`slam2d.maps.tiled_tsdf`): ``d`` read from the interpolated ``|TSDF|``, ``r`` the
  truncation.

A cell model supplies :func:`endpoint_cost` and :func:`miss_cost` (numba overloads, chosen at
compile time by the model's type, so each model gets its own compiled matcher with no run-time
dispatch); :func:`scan_likelihood`, :func:`hill_climb` and :func:`propose` are written once
over them. :func:`propose` runs, for every particle, hill climbing from its predicted pose, then
evaluates the likelihood times the motion prior at ``K = 27`` poses around the optimum (Grisetti
et al. 2007, the improved proposal) and returns the Gaussian (mean, covariance) fitted to them
and the log of their sum (the particle's weight factor).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numba import njit, prange
from numba.core import types
from numba.extending import overload
from numpy.typing import NDArray

from slam2d.kernels import COW_TILE_MASK, COW_TILE_SHIFT, point_to_cell

FloatArray = NDArray[np.float64]


class LogOddsCells(NamedTuple):
    """The log-odds cell model: the tile pool ``(capacity, 64, 64)`` of a
    :class:`~slam2d.maps.tiled.TiledMaps`, its lattice origin (m) and resolution (m per cell), and
    the log-odds above which a cell counts as occupied."""

    pool: NDArray[np.float32]
    origin_x: float
    origin_y: float
    resolution: float
    occ_threshold: float


def endpoint_cost(
    cells: Any, table: NDArray[np.int32], u: float, v: float, inv2s2: float
) -> tuple[bool, float]:
    """``(matched, d^2 / (2 sigma^2))`` of an end point at cell coordinates ``(u, v)`` of the map
    ``table`` (``inv2s2 = 1 / (2 sigma^2)``); compiled code only, one overload per cell model."""
    raise NotImplementedError("endpoint_cost runs in compiled code only")


def miss_cost(cells: Any, inv2s2: float) -> float:
    """``r^2 / (2 sigma^2)``, the cost of an unmatched end point; compiled code only."""
    raise NotImplementedError("miss_cost runs in compiled code only")


def is_cell_model(cells: Any, model: type) -> bool:
    """Whether the numba type ``cells`` is the named tuple class ``model`` (for the overloads)."""
    return isinstance(cells, types.BaseNamedTuple) and getattr(cells, "instance_class", None) is model


@njit(cache=True, inline="always")
def _logodds(pool: NDArray[np.float32], table: NDArray[np.int32], ix: int, iy: int) -> float:
    # kernels.tile_of's addressing written out: through that helper this kernel ran 3x slower
    th, tw = table.shape
    tx = ix >> COW_TILE_SHIFT
    ty = iy >> COW_TILE_SHIFT
    if ix < 0 or iy < 0 or tx >= tw or ty >= th:
        return 0.0
    return float(pool[table[ty, tx], iy & COW_TILE_MASK, ix & COW_TILE_MASK])


@njit(cache=True, inline="always")
def _logodds_cost(
    cells: LogOddsCells, table: NDArray[np.int32], u: float, v: float, inv2s2: float
) -> tuple[bool, float]:
    """Nearest occupied cell centre among the 3 x 3 around ``(u, v)``."""
    pool = cells.pool
    occ_threshold = cells.occ_threshold
    resolution = cells.resolution
    ix = int(math.floor(u))
    iy = int(math.floor(v))
    best = 1e30
    for dy in range(-1, 2):
        for dx in range(-1, 2):
            if _logodds(pool, table, ix + dx, iy + dy) > occ_threshold:
                du = u - (ix + dx + 0.5)
                dv = v - (iy + dy + 0.5)
                d2 = (du * du + dv * dv) * resolution * resolution
                if d2 < best:
                    best = d2
    if best < 1e29:
        return True, best * inv2s2
    return False, 0.0


@overload(endpoint_cost, inline="always")
def _endpoint_cost_logodds(cells: Any, table: Any, u: Any, v: Any, inv2s2: Any) -> Any:
    if is_cell_model(cells, LogOddsCells):

        def impl(cells: Any, table: Any, u: Any, v: Any, inv2s2: Any) -> Any:
            return _logodds_cost(cells, table, u, v, inv2s2)

        return impl
    return None


@overload(miss_cost, inline="always")
def _miss_cost_logodds(cells: Any, inv2s2: Any) -> Any:
    if is_cell_model(cells, LogOddsCells):

        def impl(cells: Any, inv2s2: Any) -> Any:
            return (1.5 * cells.resolution) ** 2 * inv2s2

        return impl
    return None


@njit(cache=True)
def scan_likelihood(
    cells: Any, table: NDArray[np.int32], pts: FloatArray, x: float, y: float, th: float, sigma: float
) -> tuple[float, float, int]:
    """``(score, loglik, matched)`` of robot-frame end points ``pts`` ``(M, 2)`` at pose (x, y, th)
    against the map ``table`` of the cell model ``cells``."""
    inv_res = 1.0 / cells.resolution
    c = math.cos(th)
    s = math.sin(th)
    inv2s2 = 1.0 / (2.0 * sigma * sigma)
    miss = miss_cost(cells, inv2s2)
    score = 0.0
    loglik = 0.0
    matched = 0
    for i in range(pts.shape[0]):
        u, v = point_to_cell(x, y, c, s, pts[i, 0], pts[i, 1], cells.origin_x, cells.origin_y, inv_res)
        ok, e = endpoint_cost(cells, table, u, v, inv2s2)
        if ok:
            score += math.exp(-e)
            loglik -= e
            matched += 1
        else:
            loglik -= miss
    return score, loglik, matched


@njit(cache=True, inline="always")
def climb_move(best: FloatArray, move: int, ls: float, a_s: float) -> tuple[float, float, float]:
    """Hill-climbing move ``move`` (0-5: +x, -x, +y, -y, +theta, -theta) of steps ``ls`` (m) /
    ``a_s`` (rad) from ``best`` (3,)."""
    x = best[0]
    y = best[1]
    t = best[2]
    if move == 0:
        x += ls
    elif move == 1:
        x -= ls
    elif move == 2:
        y += ls
    elif move == 3:
        y -= ls
    elif move == 4:
        t += a_s
    else:
        t -= a_s
    return x, y, t


@njit(cache=True)
def hill_climb(
    cells: Any,
    table: NDArray[np.int32],
    pts: FloatArray,
    pose: FloatArray,
    sigma: float,
    linear_step: float,
    angular_step: float,
    refinements: int,
) -> tuple[FloatArray, float]:
    """GMapping's ``ScanMatcher::optimize``: try +-x, +-y, +-theta moves, keep the best, halve the
    steps when none improves, ``refinements`` times. Returns the pose ``(3,)`` and its score."""
    best = pose.copy()
    best_score, _, _ = scan_likelihood(cells, table, pts, best[0], best[1], best[2], sigma)
    ls = linear_step
    a_s = angular_step
    r = 0
    while r < refinements:
        cand = best.copy()
        cand_score = best_score
        for move in range(6):
            x, y, t = climb_move(best, move, ls, a_s)
            sc, _, _ = scan_likelihood(cells, table, pts, x, y, t, sigma)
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


@njit(cache=True, inline="always")
def proposal_pose(
    pose: FloatArray, kernel: FloatArray, j: int, resolution: float, angular_step: float
) -> tuple[float, float, float]:
    """Candidate ``j`` of the improved proposal around ``pose`` (3,): ``kernel[j]`` in cells /
    quarter angular steps."""
    cx = pose[0] + kernel[j, 0] * resolution
    cy = pose[1] + kernel[j, 1] * resolution
    ct = pose[2] + kernel[j, 2] * angular_step * 0.25
    return cx, cy, ct


@njit(cache=True, inline="always")
def motion_log_prior(cx: float, cy: float, ct: float, predicted: FloatArray, motion_std: FloatArray) -> float:
    """Log of the (unnormalised) Gaussian motion prior of pose ``(cx, cy, ct)`` around ``predicted``."""
    ex = (cx - predicted[0]) / motion_std[0]
    ey = (cy - predicted[1]) / motion_std[1]
    et = math.atan2(math.sin(ct - predicted[2]), math.cos(ct - predicted[2])) / motion_std[2]
    return -0.5 * (ex * ex + ey * ey + et * et)


@njit(cache=True, inline="always")
def fit_gaussian(cand: FloatArray, logw: FloatArray, theta0: float) -> tuple[FloatArray, FloatArray, float]:
    """Gaussian fitted to the candidate poses ``cand`` ``(K, 3)`` with log-weights ``logw`` ``(K,)``
    (yaw averaged relative to ``theta0``): ``(mean (3,), cov (3, 3), log of the weights' sum)``."""
    kk = cand.shape[0]
    mx = logw.max()
    tot = 0.0
    mu0 = 0.0
    mu1 = 0.0
    mu2 = 0.0
    for j in range(kk):
        w = math.exp(logw[j] - mx)
        tot += w
        mu0 += w * cand[j, 0]
        mu1 += w * cand[j, 1]
        mu2 += w * (cand[j, 2] - theta0)
    mu0 /= tot
    mu1 /= tot
    mu2 = mu2 / tot + theta0
    c = np.zeros((3, 3))
    for j in range(kk):
        w = math.exp(logw[j] - mx) / tot
        d0 = cand[j, 0] - mu0
        d1 = cand[j, 1] - mu1
        d2 = cand[j, 2] - mu2
        c[0, 0] += w * d0 * d0
        c[0, 1] += w * d0 * d1
        c[0, 2] += w * d0 * d2
        c[1, 1] += w * d1 * d1
        c[1, 2] += w * d1 * d2
        c[2, 2] += w * d2 * d2
    c[1, 0] = c[0, 1]
    c[2, 0] = c[0, 2]
    c[2, 1] = c[1, 2]
    mean = np.empty(3)
    mean[0] = mu0
    mean[1] = mu1
    mean[2] = math.atan2(math.sin(mu2), math.cos(mu2))
    return mean, c, mx + math.log(tot)


@njit(cache=True, parallel=True)
def propose(
    cells: Any,
    tables: NDArray[np.int32],
    pts: FloatArray,
    predicted: FloatArray,
    motion_std: FloatArray,
    sigma: float,
    linear_step: float,
    angular_step: float,
    refinements: int,
    gain: float,
    kernel: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """Improved proposal for every particle ``k`` (its map ``tables[k]``, prediction ``predicted[k]``).

    Returns ``(match (N,3), mean (N,3), cov (N,3,3), log_eta (N,), matched_fraction (N,))``:
    the hill-climbed pose, the Gaussian fitted to ``gain * loglik + log prior`` over the poses
    ``match + kernel[j] * step`` (``kernel`` ``(K, 3)`` in units of one cell / ``angular_step``),
    and the log-sum of those weights. ``motion_std`` ``(3,)`` is the prior's x, y, theta spread.
    """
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
        pose, _ = hill_climb(cells, table, pts, predicted[k], sigma, linear_step, angular_step, refinements)
        match[k] = pose
        _, _, matched = scan_likelihood(cells, table, pts, pose[0], pose[1], pose[2], sigma)
        frac[k] = matched / max(m, 1)
        for j in range(kk):
            cx, cy, ct = proposal_pose(pose, kernel, j, cells.resolution, angular_step)
            cand[j, 0] = cx
            cand[j, 1] = cy
            cand[j, 2] = ct
            _, ll, _ = scan_likelihood(cells, table, pts, cx, cy, ct, sigma)
            logw[j] = gain * ll + motion_log_prior(cx, cy, ct, predicted[k], motion_std)
        mk, ck, ek = fit_gaussian(cand, logw, pose[2])
        mean[k] = mk
        cov[k] = ck
        log_eta[k] = ek
    return match, mean, cov, log_eta, frac


def proposal_kernel() -> FloatArray:
    """The 27 offsets ``{-1, 0, 1}^3`` (cells, cells, quarter angular steps) of the proposal."""
    g = np.array(np.meshgrid([-1.0, 0.0, 1.0], [-1.0, 0.0, 1.0], [-1.0, 0.0, 1.0], indexing="ij"))
    return np.ascontiguousarray(g.reshape(3, -1).T)
