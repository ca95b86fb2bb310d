"""Map correlation between projected scans and an occupancy grid (seeds 001/002), numba kernels.

The correlation of a scan at a pose is the sum, over beam end points, of the map's occupied
evidence in the cell the end point falls in: ``score(cell) = clip(score, 0, l_max) / l_max``
(0 for free or unknown cells, 1 for cells observed occupied until the clamp). This is seed 001's
``sum 1{m_i = y_i}`` over the occupied cells of the scan, graded by confidence.

:func:`window_search` evaluates every pose of a small window in x, y and yaw around each
particle and returns the best; :func:`refine_poses` then moves each pose to the sub-cell optimum
of the bilinearly interpolated evidence with Gauss-Newton (as Hector SLAM does).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange
from numpy.typing import NDArray

from slam2d.kernels import point_to_cell
from slam2d.maps.grid import GridSpec

FloatArray = NDArray[np.float64]


@njit(cache=True, inline="always")
def _evidence(score: NDArray[np.float32], ix: int, iy: int) -> float:
    h, w = score.shape
    if ix < 0 or iy < 0 or ix >= w or iy >= h:
        return 0.0
    return float(score[iy, ix])


@njit(cache=True, inline="always")
def _project_cells(
    pts: FloatArray,
    x: float,
    y: float,
    th: float,
    origin_x: float,
    origin_y: float,
    inv_res: float,
    ix: NDArray[np.int64],
    iy: NDArray[np.int64],
) -> None:
    """Cells ``(ix, iy)`` of the points ``(N, 2)`` placed at pose ``(x, y, th)``."""
    c = math.cos(th)
    s = math.sin(th)
    for i in range(pts.shape[0]):
        u, v = point_to_cell(x, y, c, s, pts[i, 0], pts[i, 1], origin_x, origin_y, inv_res)
        ix[i] = int(math.floor(u))
        iy[i] = int(math.floor(v))


@njit(cache=True)
def _shift_sum(
    score: NDArray[np.float32], ix: NDArray[np.int64], iy: NDArray[np.int64], dx: int, dy: int
) -> float:
    """Correlation of the projected cells ``(ix, iy)`` shifted by ``(dx, dy)`` cells."""
    acc = 0.0
    for i in range(ix.shape[0]):
        acc += _evidence(score, ix[i] + dx, iy[i] + dy)
    return acc


@njit(cache=True, parallel=True)
def score_volume(
    score: NDArray[np.float32],
    origin_x: float,
    origin_y: float,
    resolution: float,
    pts: FloatArray,
    pose: FloatArray,
    yaw_offsets: FloatArray,
    half_cells: int,
) -> FloatArray:
    """Correlation of ``pts`` (``(N, 2)``, robot frame) at every pose of a window around
    ``pose`` (3,): ``out[a, jy, jx]`` for yaw ``pose.theta + yaw_offsets[a]`` and the cell shift
    ``(jx - half_cells, jy - half_cells)``; the whole volume, so that a caller can tell a
    unique optimum from an ambiguous one (:func:`window_search` keeps only the best)."""
    inv_res = 1.0 / resolution
    n = pts.shape[0]
    w = 2 * half_cells + 1
    out = np.zeros((yaw_offsets.shape[0], w, w))
    for a in prange(yaw_offsets.shape[0]):  # yaws are independent: threads, same result
        ix = np.empty(n, dtype=np.int64)
        iy = np.empty(n, dtype=np.int64)
        _project_cells(pts, pose[0], pose[1], pose[2] + yaw_offsets[a], origin_x, origin_y, inv_res, ix, iy)
        for jy in range(w):
            for jx in range(w):
                out[a, jy, jx] = _shift_sum(score, ix, iy, jx - half_cells, jy - half_cells)
    return out


@njit(cache=True)
def window_search(
    score: NDArray[np.float32],
    origin_x: float,
    origin_y: float,
    resolution: float,
    pts: FloatArray,
    poses: FloatArray,
    yaw_offsets: FloatArray,
    half_cells: int,
    penalty_xy: float,
    penalty_yaw: float,
) -> tuple[FloatArray, FloatArray]:
    """Exhaustive correlation search around each pose.

    For each pose ``(K, 3)`` tries every yaw in ``theta + yaw_offsets`` and, for each yaw, every
    integer cell shift in ``[-half_cells, half_cells]^2`` of the projected scan (so an x/y step
    equals the grid resolution) and keeps the one maximising
    ``corr - penalty_xy * (dx^2 + dy^2) - penalty_yaw * dyaw^2`` (dx, dy in metres, dyaw in
    radians): the penalty keeps a particle where the scan does not constrain it (a corridor's
    long axis) instead of letting it slide. Returns the best poses ``(K, 3)`` and their
    (unpenalised) correlations ``(K,)``.
    """
    inv_res = 1.0 / resolution
    n = pts.shape[0]
    k_count = poses.shape[0]
    best_pose = poses.copy()
    best_score = np.full(k_count, -1.0)
    ix = np.empty(n, dtype=np.int64)
    iy = np.empty(n, dtype=np.int64)
    w = 2 * half_cells + 1
    for k in range(k_count):
        best_obj = -1e300
        for a in range(yaw_offsets.shape[0]):
            th = poses[k, 2] + yaw_offsets[a]
            _project_cells(pts, poses[k, 0], poses[k, 1], th, origin_x, origin_y, inv_res, ix, iy)
            for jy in range(w):
                dy = jy - half_cells
                for jx in range(w):
                    dx = jx - half_cells
                    acc = _shift_sum(score, ix, iy, dx, dy)
                    d2 = (dx * dx + dy * dy) * resolution * resolution
                    obj = acc - penalty_xy * d2 - penalty_yaw * yaw_offsets[a] ** 2
                    if obj > best_obj:
                        best_obj = obj
                        best_score[k] = acc
                        best_pose[k, 0] = poses[k, 0] + dx * resolution
                        best_pose[k, 1] = poses[k, 1] + dy * resolution
                        best_pose[k, 2] = th
    return best_pose, best_score


@njit(cache=True, inline="always")
def _bilinear(score: NDArray[np.float32], u: float, v: float) -> tuple[float, float, float]:
    """Evidence and its gradient (per cell) at continuous cell coordinates (u, v); centres at .5."""
    fu = u - 0.5
    fv = v - 0.5
    x0 = int(math.floor(fu))
    y0 = int(math.floor(fv))
    ax = fu - x0
    ay = fv - y0
    m00 = _evidence(score, x0, y0)
    m10 = _evidence(score, x0 + 1, y0)
    m01 = _evidence(score, x0, y0 + 1)
    m11 = _evidence(score, x0 + 1, y0 + 1)
    val = (1 - ay) * ((1 - ax) * m00 + ax * m10) + ay * ((1 - ax) * m01 + ax * m11)
    du = (1 - ay) * (m10 - m00) + ay * (m11 - m01)
    dv = (1 - ax) * (m01 - m00) + ax * (m11 - m10)
    return val, du, dv


@njit(cache=True)
def _correlate(
    score: NDArray[np.float32],
    origin_x: float,
    origin_y: float,
    resolution: float,
    pts: FloatArray,
    poses: FloatArray,
    smooth: bool,
) -> FloatArray:
    inv_res = 1.0 / resolution
    out = np.zeros(poses.shape[0])
    for k in range(poses.shape[0]):
        c = math.cos(poses[k, 2])
        s = math.sin(poses[k, 2])
        acc = 0.0
        for i in range(pts.shape[0]):
            u, v = point_to_cell(
                poses[k, 0], poses[k, 1], c, s, pts[i, 0], pts[i, 1], origin_x, origin_y, inv_res
            )
            if smooth:
                acc += _bilinear(score, u, v)[0]
            else:
                acc += _evidence(score, int(math.floor(u)), int(math.floor(v)))
        out[k] = acc
    return out


@njit(cache=True)
def correlation(
    score: NDArray[np.float32],
    origin_x: float,
    origin_y: float,
    resolution: float,
    pts: FloatArray,
    poses: FloatArray,
) -> FloatArray:
    """Correlation ``(K,)`` of robot-frame end points ``pts`` ``(M, 2)`` seen from each pose ``(K, 3)``
    (each point scores the field value of the cell it falls in)."""
    return _correlate(score, origin_x, origin_y, resolution, pts, poses, False)


@njit(cache=True)
def smooth_correlation(
    score: NDArray[np.float32],
    origin_x: float,
    origin_y: float,
    resolution: float,
    pts: FloatArray,
    poses: FloatArray,
) -> FloatArray:
    """Correlation ``(K,)`` using bilinearly interpolated evidence (continuous in the pose)."""
    return _correlate(score, origin_x, origin_y, resolution, pts, poses, True)


@njit(cache=True)
def refine_poses(
    score: NDArray[np.float32],
    origin_x: float,
    origin_y: float,
    resolution: float,
    pts: FloatArray,
    poses: FloatArray,
    iterations: int,
    max_step: float,
) -> tuple[FloatArray, FloatArray]:
    """Gauss-Newton refinement of each pose ``(K, 3)`` maximising the interpolated evidence.

    Minimises ``sum_i (1 - M(T(pose) p_i))^2`` with M the bilinear evidence; a step is kept only
    if it raises the smooth correlation, and the total displacement is limited to ``max_step``
    metres (and ``max_step`` radians per metre... i.e. yaw to ``max_step`` rad) so the search
    result is only polished, never replaced. Returns refined poses and smooth correlations ``(K,)``.
    """
    return _refine(score, origin_x, origin_y, resolution, pts, poses, iterations, max_step, poses, 0.0, 0.0)


@njit(cache=True)
def _weak_prior(
    score: NDArray[np.float32],
    origin_x: float,
    origin_y: float,
    inv_res: float,
    pts: FloatArray,
    x: float,
    y: float,
    th: float,
    penalty: float,
    weak_ratio: float,
) -> tuple[float, float, float]:
    """The x/y prior matrix ``(p00, p01, p11)`` of :func:`_refine`: ``penalty`` along each eigenvector
    of the scan's x/y Gauss-Newton information at ``(x, y, th)`` whose eigenvalue is below
    ``weak_ratio`` times the largest, 0 along the others (``penalty * I`` where the scan has no
    gradient at all)."""
    c = math.cos(th)
    s = math.sin(th)
    a = 0.0
    b = 0.0
    d = 0.0
    for i in range(pts.shape[0]):
        u, v = point_to_cell(x, y, c, s, pts[i, 0], pts[i, 1], origin_x, origin_y, inv_res)
        _, du, dv = _bilinear(score, u, v)
        a += du * du
        b += du * dv
        d += dv * dv
    half_tr = 0.5 * (a + d)
    disc = math.sqrt(max(0.25 * (a - d) ** 2 + b * b, 0.0))
    lam_max = half_tr + disc
    lam_min = half_tr - disc
    if lam_max <= 1e-12:
        return penalty, 0.0, penalty
    # Unit eigenvector of the larger eigenvalue; the smaller one is orthogonal to it.
    if abs(b) > 1e-12 * lam_max:
        vx = lam_max - d
        vy = b
    elif a >= d:
        vx = 1.0
        vy = 0.0
    else:
        vx = 0.0
        vy = 1.0
    nrm = math.hypot(vx, vy)
    vx /= nrm
    vy /= nrm
    p00 = 0.0
    p01 = 0.0
    p11 = 0.0
    # The largest direction is never weak (lam_max >= weak_ratio * lam_max for weak_ratio < 1).
    if lam_min < weak_ratio * lam_max:
        p00 += penalty * vy * vy
        p01 -= penalty * vx * vy
        p11 += penalty * vx * vx
    return p00, p01, p11


@njit(cache=True, inline="always")
def _prior_objective(
    corr: float, ex: float, ey: float, dth: float, p00: float, p01: float, p11: float, penalty_yaw: float
) -> float:
    """``corr - e^T P e - penalty_yaw dth^2`` with ``P = [[p00, p01], [p01, p11]]``."""
    return corr - (p00 * ex * ex + 2.0 * p01 * ex * ey + p11 * ey * ey) - penalty_yaw * dth * dth


@njit(cache=True)
def _gauss_newton_system(
    score: NDArray[np.float32],
    origin_x: float,
    origin_y: float,
    inv_res: float,
    pts: FloatArray,
    x: float,
    y: float,
    th: float,
) -> tuple[float, float, float, float, float, float, float, float, float]:
    """``(h00, h01, h02, h11, h12, h22, b0, b1, b2)`` of :func:`_refine`'s Gauss-Newton system for
    the residuals ``1 - M(T(pose) p_i)`` at ``(x, y, th)``."""
    c = math.cos(th)
    s = math.sin(th)
    h00 = h01 = h02 = h11 = h12 = h22 = 0.0
    b0 = b1 = b2 = 0.0
    for i in range(pts.shape[0]):
        px = pts[i, 0]
        py = pts[i, 1]
        u, v = point_to_cell(x, y, c, s, px, py, origin_x, origin_y, inv_res)
        val, du, dv = _bilinear(score, u, v)
        gx = du * inv_res
        gy = dv * inv_res
        jt = gx * (-s * px - c * py) + gy * (c * px - s * py)
        r = 1.0 - val
        h00 += gx * gx
        h01 += gx * gy
        h02 += gx * jt
        h11 += gy * gy
        h12 += gy * jt
        h22 += jt * jt
        b0 += gx * r
        b1 += gy * r
        b2 += jt * r
    return h00, h01, h02, h11, h12, h22, b0, b1, b2


@njit(cache=True)
def _refine(
    score: NDArray[np.float32],
    origin_x: float,
    origin_y: float,
    resolution: float,
    pts: FloatArray,
    poses: FloatArray,
    iterations: int,
    max_step: float,
    prior: FloatArray,
    penalty_xy: float,
    penalty_yaw: float,
    weak_ratio: float = 1.0,
) -> tuple[FloatArray, FloatArray]:
    """:func:`refine_poses` maximising ``corr - d^T P d - penalty_yaw dyaw^2`` with ``d = xy - prior_xy``
    (``prior`` ``(K, 3)``); with zero penalties it is exactly :func:`refine_poses`.

    ``P = penalty_xy * sum v v^T`` over the eigenvectors ``v`` of the scan's x/y information (the
    Gauss-Newton Hessian at the start pose) whose eigenvalue is below ``weak_ratio`` times the
    largest: the prior holds the pose only along the directions the scan does not constrain (a
    corridor's axis) and leaves the scan free along the others. ``weak_ratio >= 1`` puts the prior
    on every direction (``P = penalty_xy * I``).
    """
    out = poses.copy()
    scores = np.zeros(poses.shape[0])
    for k in range(poses.shape[0]):
        x, y, th, cur = _refine_one(
            score,
            origin_x,
            origin_y,
            resolution,
            pts,
            poses[k : k + 1],
            iterations,
            max_step,
            prior[k],
            penalty_xy,
            penalty_yaw,
            weak_ratio,
        )
        out[k, 0] = x
        out[k, 1] = y
        out[k, 2] = math.atan2(math.sin(th), math.cos(th))
        scores[k] = cur
    return out, scores


@njit(cache=True)
def _refine_one(
    score: NDArray[np.float32],
    origin_x: float,
    origin_y: float,
    resolution: float,
    pts: FloatArray,
    start: FloatArray,
    iterations: int,
    max_step: float,
    prior: FloatArray,
    penalty_xy: float,
    penalty_yaw: float,
    weak_ratio: float,
) -> tuple[float, float, float, float]:
    """:func:`_refine` of one pose ``start`` ``(1, 3)`` with its ``prior`` ``(3,)``: the refined
    ``(x, y, theta)`` (yaw not wrapped) and its smooth correlation."""
    inv_res = 1.0 / resolution
    x = start[0, 0]
    y = start[0, 1]
    th = start[0, 2]
    px0 = prior[0]
    py0 = prior[1]
    pt0 = prior[2]
    cur = smooth_correlation(score, origin_x, origin_y, resolution, pts, start)[0]
    p00 = penalty_xy
    p01 = 0.0
    p11 = penalty_xy
    if penalty_xy > 0.0 and weak_ratio < 1.0:
        p00, p01, p11 = _weak_prior(score, origin_x, origin_y, inv_res, pts, x, y, th, penalty_xy, weak_ratio)
    dth0 = math.atan2(math.sin(th - pt0), math.cos(th - pt0))
    cur_obj = _prior_objective(cur, x - px0, y - py0, dth0, p00, p01, p11, penalty_yaw)
    for _ in range(iterations):
        h00, h01, h02, h11, h12, h22, b0, b1, b2 = _gauss_newton_system(
            score, origin_x, origin_y, inv_res, pts, x, y, th
        )
        if penalty_xy > 0.0 or penalty_yaw > 0.0:
            # The prior as extra residuals; the acceptance test below is on the exact objective.
            dth = math.atan2(math.sin(th - pt0), math.cos(th - pt0))
            h00 += p00
            h01 += p01
            h11 += p11
            h22 += penalty_yaw
            b0 -= p00 * (x - px0) + p01 * (y - py0)
            b1 -= p01 * (x - px0) + p11 * (y - py0)
            b2 -= penalty_yaw * dth
        hm = np.array([[h00, h01, h02], [h01, h11, h12], [h02, h12, h22]])
        tr = h00 + h11 + h22
        if tr <= 1e-12:
            break
        hm += np.eye(3) * (1e-3 * tr)
        step = np.linalg.solve(hm, np.array([b0, b1, b2]))
        nx = x + step[0]
        ny = y + step[1]
        nth = th + step[2]
        if math.hypot(nx - start[0, 0], ny - start[0, 1]) > max_step or abs(nth - start[0, 2]) > max_step:
            break
        cand = np.array([[nx, ny, nth]])
        sc = smooth_correlation(score, origin_x, origin_y, resolution, pts, cand)[0]
        ndth = math.atan2(math.sin(nth - pt0), math.cos(nth - pt0))
        obj = _prior_objective(sc, nx - px0, ny - py0, ndth, p00, p01, p11, penalty_yaw)
        if obj <= cur_obj:
            break
        x, y, th, cur, cur_obj = nx, ny, nth, sc, obj
        if abs(step[0]) + abs(step[1]) < 1e-4 and abs(step[2]) < 1e-4:
            break
    return x, y, th, cur


def match_poses(
    score: NDArray[np.float32],
    spec: GridSpec,
    pts: FloatArray,
    poses: FloatArray,
    yaw_offsets: FloatArray,
    half_cells: int,
    prior_xy: float,
    prior_yaw: float,
    temperature: float,
    refine: bool = True,
    refine_prior: bool = False,
    weak_ratio: float = 1.0,
    prior_yaw_in_polish: bool = True,
) -> tuple[FloatArray, FloatArray]:
    """Window search then (optionally) Gauss-Newton polish of each pose ``(K, 3)`` on a score field.

    The search maximises ``corr / temperature`` minus a Gaussian prior with stds ``prior_xy`` (m)
    and ``prior_yaw`` (rad) on the displacement from each start pose. Returns the poses ``(K, 3)``
    and their correlations ``(K,)``. With ``refine_prior`` the polish keeps the same prior (a MAP
    polish); without it the polish maximises the correlation alone, which in a corridor slides
    the pose towards where the scan overlaps more of the already mapped walls (the frontier).
    ``weak_ratio < 1`` keeps the polish's x/y prior only along the directions the scan constrains
    weakly (:func:`_refine`); ``prior_yaw_in_polish=False`` leaves the yaw prior out of the polish.
    """
    args = (score, spec.origin_x, spec.origin_y, spec.resolution, pts)
    pen_xy = 0.5 * temperature / prior_xy**2
    pen_yaw = 0.5 * temperature / prior_yaw**2
    out, corr = window_search(*args, poses, yaw_offsets, half_cells, pen_xy, pen_yaw)
    if refine and refine_prior:
        ref_yaw = pen_yaw if prior_yaw_in_polish else 0.0
        out, corr = _refine(*args, out, 10, 2.0 * spec.resolution, poses, pen_xy, ref_yaw, weak_ratio)
    elif refine:
        out, corr = refine_poses(*args, out, 10, 2.0 * spec.resolution)
    return out, corr


# --------------------------------------------------------------------------------------------
# Branch and bound over the same volume
# --------------------------------------------------------------------------------------------

BLOCK = 4
"""Side (shifts) of the blocks :func:`search_volume` bounds before it scores any shift."""


@njit(cache=True)
def _block_max(score: NDArray[np.float32], b: int) -> NDArray[np.float32]:
    """``out[y + b - 1, x + b - 1] = max(score[y : y + b, x : x + b])`` for every window that
    overlaps the field (``y`` from ``1 - b``), cells outside the field counting 0."""
    rows, cols = score.shape
    pad = b - 1
    horiz = np.zeros((rows, cols + pad), dtype=np.float32)
    for y in range(rows):
        for x in range(-pad, cols):
            m = np.float32(0.0)
            for d in range(b):
                xx = x + d
                if 0 <= xx < cols and score[y, xx] > m:
                    m = score[y, xx]
            horiz[y, x + pad] = m
    out = np.zeros((rows + pad, cols + pad), dtype=np.float32)
    for y in range(-pad, rows):
        for x in range(cols + pad):
            m = np.float32(0.0)
            for d in range(b):
                yy = y + d
                if 0 <= yy < rows and horiz[yy, x] > m:
                    m = horiz[yy, x]
            out[y + pad, x] = m
    return out


@njit(cache=True, parallel=True)
def _block_bounds(
    pooled: NDArray[np.float32], b: int, cells_x: NDArray[np.int64], cells_y: NDArray[np.int64], half: int
) -> FloatArray:
    """Upper bound of the correlation sum over each ``b x b`` block of shifts, per yaw."""
    n_yaw = cells_x.shape[0]
    w = 2 * half + 1
    nb = (w + b - 1) // b
    out = np.zeros((n_yaw, nb, nb))
    for a in prange(n_yaw):
        for by in range(nb):
            for bx in range(nb):
                # the block's first shift is (bx * b - half, by * b - half); pooled is offset by b - 1
                out[a, by, bx] = _shift_sum(
                    pooled, cells_x[a], cells_y[a], bx * b - half + b - 1, by * b - half + b - 1
                )
    return out


@njit(cache=True)
def project_yaws(
    pts: FloatArray,
    pose: FloatArray,
    yaw_offsets: FloatArray,
    origin_x: float,
    origin_y: float,
    resolution: float,
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Cells ``(A, N)`` x and y of ``pts`` ``(N, 2)`` placed at ``pose`` with each yaw offset
    (the projection :func:`score_volume` makes)."""
    n = pts.shape[0]
    n_yaw = yaw_offsets.shape[0]
    cells_x = np.empty((n_yaw, n), dtype=np.int64)
    cells_y = np.empty((n_yaw, n), dtype=np.int64)
    inv_res = 1.0 / resolution
    for a in range(n_yaw):
        _project_cells(
            pts,
            pose[0],
            pose[1],
            pose[2] + yaw_offsets[a],
            origin_x,
            origin_y,
            inv_res,
            cells_x[a],
            cells_y[a],
        )
    return cells_x, cells_y


@njit(cache=True)
def block_bounds(
    score: NDArray[np.float32], cells_x: NDArray[np.int64], cells_y: NDArray[np.int64], half: int
) -> FloatArray:
    """Upper bounds ``(A, nb, nb)`` of the correlation *sum* over each ``BLOCK x BLOCK`` block of
    the shift window ``[-half, half]^2`` (block ``(by, bx)`` starts at shift index
    ``(by * BLOCK, bx * BLOCK)``): per point, the field's maximum over the cells the block's
    shifts can reach. Floating-point addition is monotone, so the bound holds to the bit."""
    b = BLOCK
    return _block_bounds(_block_max(score, b), b, cells_x, cells_y, half)


@njit(cache=True)
def _bnb(
    score: NDArray[np.float32],
    cells_x: NDArray[np.int64],
    cells_y: NDArray[np.int64],
    half: int,
    bounds: FloatArray,
    norm: float,
    start: float,
    far_yaw: NDArray[np.bool_],
    far_xy: NDArray[np.bool_],
) -> tuple[int, float]:
    """Branch and bound over the blocks in descending order of ``bounds``: the first maximum
    (C order) of the volume / ``norm`` above ``start``, over every shift (``far_yaw`` empty) or
    over the shifts with ``far_yaw[a] or far_xy[jy, jx]``. Returns ``(flat index, value)``."""
    w = 2 * half + 1
    b = BLOCK
    nb = bounds.shape[1]
    flat = bounds.ravel()
    masked = far_yaw.shape[0] > 0
    best = start
    best_flat = 0
    for o in np.argsort(-flat):
        if flat[o] < best:
            break
        a = o // (nb * nb)
        by = (o // nb) % nb
        bx = o % nb
        for jy in range(by * b, min(by * b + b, w)):
            for jx in range(bx * b, min(bx * b + b, w)):
                if masked and not (far_yaw[a] or far_xy[jy, jx]):
                    continue
                v = _shift_sum(score, cells_x[a], cells_y[a], jx - half, jy - half) / norm
                k = (a * w + jy) * w + jx
                if v > best or (v == best and k < best_flat):
                    best = v
                    best_flat = k
    return best_flat, best


def bnb_best(
    score: NDArray[np.float32],
    cells_x: NDArray[np.int64],
    cells_y: NDArray[np.int64],
    half: int,
    bounds: FloatArray,
    norm: float,
) -> tuple[int, int, int, float]:
    """The maximum of :func:`score_volume`'s volume divided by ``norm``, by branch and bound:
    blocks are scored shift by shift in descending order of ``bounds`` (``block_bounds / norm``)
    until a bound falls below the best value. Returns ``(a, jy, jx, best)``, the first maximum in
    C order (as ``np.argmax`` on the whole volume)."""
    w = 2 * half + 1
    none = np.zeros(0, dtype=np.bool_)
    k, best = _bnb(score, cells_x, cells_y, half, bounds, norm, -1.0, none, np.zeros((0, 0), dtype=np.bool_))
    return k // (w * w), (k // w) % w, k % w, best


def bnb_second(
    score: NDArray[np.float32],
    cells_x: NDArray[np.int64],
    cells_y: NDArray[np.int64],
    half: int,
    bounds: FloatArray,
    norm: float,
    far_yaw: NDArray[np.bool_],
    far_xy: NDArray[np.bool_],
) -> float:
    """The largest value of the volume (divided by ``norm``) over the shifts marked distinct,
    ``far_yaw[a] or far_xy[jy, jx]`` (0 if there is none), by the same branch and bound."""
    return _bnb(score, cells_x, cells_y, half, bounds, norm, 0.0, far_yaw, far_xy)[1]
