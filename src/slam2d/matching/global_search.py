"""Global correlative matching: where does one point cloud lie in another, with no initial guess.

:func:`global_match` finds ``T_target_source`` over the whole extent of the target and every
heading by an exact branch and bound over a multi-resolution likelihood grid (Olson 2009,
"Real-time correlative scan matching"; Hess et al. 2016, Cartographer's branch and bound),
extended to branch over the heading as well as the translation:

- **Likelihood.** The target's points are rasterised at ``resolution`` and turned into a
  likelihood field ``exp(-d^2 / (2 sigma^2))`` of the distance ``d`` to the nearest target point
  (0 beyond ``3 sigma``). A pose's score is the mean likelihood of the source points placed
  there (each point reads the cell it falls in): 1 when every point lies on a target surface.
- **Search space.** The source is centred on its centroid; the centroid ranges over the target's
  bounding box grown by the source's extent ``R`` (the farthest source point from the
  centroid), on the fine grid, and the heading over the whole circle at a step ``<= resolution /
  R`` (the outermost point moves less than a cell from one heading to the next).
- **Levels.** A node of level ``k`` is a block of ``2^k x 2^k`` translations and ``2^k``
  consecutive headings. Its bound reads, for each source point placed at the node's central
  heading, the maximum of the field over the cells any of the node's poses can put the point in
  (the block's ``2^k`` cells plus ``2^(k-1)`` on each side for the heading span): the field
  max-pooled over ``2^(k+1)`` cells (level 0 is the field itself). The bound is never below the
  score of any pose in the node, so the search is exact: it returns the best pose of the fine
  grid. Every root node (the coarsest level) is bounded, then the roots are explored best first,
  depth first, each node's eight children best first, skipping every node whose bound is not
  above the best score found.
- **Two stages.** The whole search runs on a coarse grid (``coarse_resolution``, 0.4 m, the
  likelihood 1.5 cells wide), then the same exact search on the fine grid (``resolution``)
  within two coarse cells and two coarse heading steps of the coarse optimum: a building-sized
  map (Intel, 32 m x 35 m, placing the other half of the log) takes about a second.
- **Ambiguity.** A second search, with the poses within ``distinct_xy`` of the best place *and*
  ``distinct_yaw`` of its heading excluded, finds the best distinct solution (on the coarse
  grid, then refined on the fine one); the ambiguity is its score over the best's (near 1:
  another place or heading explains the source as well, a corridor, a symmetric room, or a
  source that overlaps nothing).

All loops over points, cells and nodes run in numba kernels. Frames: ``source`` and ``target``
are ``(N, 2)`` / ``(M, 2)`` points (m) each in its own frame; the result maps source-frame
points into the target frame, ``p_target = R(theta) p_source + (x, y)``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage

from slam2d.errors import InputError
from slam2d.maps.grid import GridSpec

FloatArray = NDArray[np.float64]

__all__ = ["GlobalMatch", "global_match", "likelihood_field", "thin_points"]

_MAX_ROOTS = 60_000  # the coarsest level is the lowest whose node count stays below this


@dataclass(frozen=True)
class GlobalMatch:
    """Outcome of :func:`global_match`.

    Attributes:
        pose: ``(3,)`` best ``T_target_source`` (m, m, rad).
        score: its mean likelihood in [0, 1] (the fraction of source points on target surfaces).
        ambiguity: the best distinct solution's score over ``score`` (1 when there is none).
        second_pose: ``(3,)`` that distinct solution's ``T_target_source``.
        points: source points used (after thinning).
        heading_step: the heading step of the fine level (rad).
        levels: the number of levels above the fine grid.
        nodes: nodes bounded (both searches).
        seconds: wall time of the whole call.
    """

    pose: FloatArray
    score: float
    ambiguity: float
    second_pose: FloatArray
    points: int
    heading_step: float
    levels: int
    nodes: int
    seconds: float


def thin_points(points: ArrayLike, spacing: float, max_points: int) -> FloatArray:
    """At most one point per ``spacing`` (m) cell (the first of each), then at most
    ``max_points`` of those, evenly spread over them; ``(K, 2)``."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if pts.shape[0] == 0:
        return pts
    keys = np.floor(pts / spacing).astype(np.int64)
    _, first = np.unique(keys, axis=0, return_index=True)
    pts = pts[np.sort(first)]
    if pts.shape[0] > max_points:
        pts = pts[np.round(np.linspace(0, pts.shape[0] - 1, max_points)).astype(np.int64)]
    return pts


def likelihood_field(
    points: ArrayLike, resolution: float, sigma: float, margin: float
) -> tuple[NDArray[np.float32], float, float]:
    """The likelihood field ``exp(-d^2 / (2 sigma^2))`` (0 beyond ``3 sigma``) of the distance
    ``d`` (m) to the nearest of ``points`` ``(M, 2)`` on a grid of ``resolution`` m whose edges
    lie ``margin`` m beyond the points. Returns the ``(H, W)`` field and its origin (m)."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    spec = GridSpec.around(pts, resolution, margin)
    ox, oy, w, h = spec.origin_x, spec.origin_y, spec.width, spec.height
    free = np.ones((h, w), dtype=bool)
    ix = np.clip(np.floor((pts[:, 0] - ox) / resolution).astype(np.int64), 0, w - 1)
    iy = np.clip(np.floor((pts[:, 1] - oy) / resolution).astype(np.int64), 0, h - 1)
    free[iy, ix] = False
    d = ndimage.distance_transform_edt(free) * resolution
    field = np.exp(-0.5 * (d / sigma) ** 2)
    field[d > 3.0 * sigma] = 0.0
    return field.astype(np.float32), ox, oy


def _pooled_levels(field: NDArray[np.float32], levels: int) -> NDArray[np.float32]:
    """``(levels + 1, H, W)``: level 0 the field, level ``k`` its maximum over the cells
    ``[i - 2^(k-1), i + 2^k + 2^(k-1) - 1]`` on both axes (a ``2^(k+1)`` window), 0 outside."""
    h, w = field.shape
    out = np.zeros((levels + 1, h, w), dtype=np.float32)
    out[0] = field
    q = field.copy()  # forward max over [i, i + size - 1] on both axes
    size = 1
    for k in range(1, levels + 1):
        while size < 2 ** (k + 1):
            nxt = q.copy()
            nxt[:-size, :] = np.maximum(nxt[:-size, :], q[size:, :])
            q2 = nxt.copy()
            q2[:, :-size] = np.maximum(q2[:, :-size], nxt[:, size:])
            q = q2
            size *= 2
        m = 2 ** (k - 1)
        out[k, m:, m:] = q[: h - m, : w - m]
    return out


@njit(cache=True)
def _bound(
    pooled: NDArray[np.float32],
    k: int,
    pts: FloatArray,
    theta: float,
    base_u: float,
    base_v: float,
    sx: int,
    sy: int,
    inv_res: float,
) -> float:
    """Sum over the points, placed at heading ``theta`` and shift ``(sx, sy)`` cells, of level
    ``k`` of ``pooled`` (0 outside the grid)."""
    _, h, w = pooled.shape
    c = math.cos(theta)
    s = math.sin(theta)
    acc = 0.0
    for i in range(pts.shape[0]):
        u = (c * pts[i, 0] - s * pts[i, 1]) * inv_res + base_u
        v = (s * pts[i, 0] + c * pts[i, 1]) * inv_res + base_v
        iu = int(math.floor(u)) + sx
        iv = int(math.floor(v)) + sy
        if 0 <= iu < w and 0 <= iv < h:
            acc += pooled[k, iv, iu]
    return acc


@njit(cache=True)
def _inside(k: int, h: int, sx: int, sy: int, excl: FloatArray) -> bool:
    """Whether every pose of node ``(k, h, sx, sy)`` lies in the excluded region ``excl`` =
    ``(on, best_h, best_sx, best_sy, radius_cells, max_heading_steps, n_headings)``: within
    the radius of the best shift and that many heading steps of its heading."""
    if excl[0] == 0.0:
        return False
    n = 2**k
    dx = max(abs(sx - excl[2]), abs(sx + n - 1 - excl[2]))
    dy = max(abs(sy - excl[3]), abs(sy + n - 1 - excl[3]))
    if dx * dx + dy * dy > excl[4] * excl[4]:
        return False
    nh = excl[6]
    for hh in (h * n, h * n + n - 1):
        d = abs(hh - excl[1]) % nh
        if min(d, nh - d) > excl[5]:
            return False
    return True


# long kernel: the depth-first branch and bound (stack, children, ordering) is one loop nest
@njit(cache=True)
def _branch_and_bound(
    pooled: NDArray[np.float32],
    pts: FloatArray,
    dtheta: float,
    base: FloatArray,
    inv_res: float,
    roots: NDArray[np.int64],
    root_bounds: FloatArray,
    n_shift: NDArray[np.int64],
    excl: FloatArray,
) -> tuple[float, int, int, int, int]:
    """The best fine pose ``(score sum, heading index, sx, sy)`` below the ``roots`` ``(R, 3)``
    (heading, sx, sy of the coarsest level; their ``root_bounds``), skipping poses inside
    ``excl`` (:func:`_inside`); also returns the number of nodes bounded."""
    top = pooled.shape[0] - 1
    best = 0.0
    best_h = -1
    best_sx = 0
    best_sy = 0
    nodes = 0
    cap = 8 * (top + 2)
    st_k = np.zeros(cap, dtype=np.int64)
    st_h = np.zeros(cap, dtype=np.int64)
    st_x = np.zeros(cap, dtype=np.int64)
    st_y = np.zeros(cap, dtype=np.int64)
    st_b = np.zeros(cap)
    ch = np.zeros((8, 4), dtype=np.int64)
    cb = np.zeros(8)
    for o in np.argsort(-root_bounds):
        if root_bounds[o] <= best:
            break
        if _inside(top, roots[o, 0], roots[o, 1], roots[o, 2], excl):
            continue
        n = 1
        st_k[0], st_h[0], st_x[0], st_y[0], st_b[0] = (
            top,
            roots[o, 0],
            roots[o, 1],
            roots[o, 2],
            root_bounds[o],
        )
        while n > 0:
            n -= 1
            k, h, sx, sy, b = st_k[n], st_h[n], st_x[n], st_y[n], st_b[n]
            if b <= best:
                continue
            if k == 0:
                best, best_h, best_sx, best_sy = b, h, sx, sy
                continue
            kc = k - 1
            half = 2**kc
            m = 0
            for dh in range(2):
                hc = 2 * h + dh
                theta = (hc * 2**kc + 0.5 * (2**kc - 1)) * dtheta
                for dy in range(2):
                    for dx in range(2):
                        x = sx + dx * half
                        y = sy + dy * half
                        if x >= n_shift[0] or y >= n_shift[1] or _inside(kc, hc, x, y, excl):
                            continue
                        bc = _bound(pooled, kc, pts, theta, base[0], base[1], x, y, inv_res)
                        nodes += 1
                        if kc == 0 and _inside(0, hc, x, y, excl):
                            continue
                        if bc > best:
                            ch[m, 0], ch[m, 1], ch[m, 2], ch[m, 3] = kc, hc, x, y
                            cb[m] = bc
                            m += 1
            order = np.argsort(cb[:m])  # ascending: the best child is popped first
            for t in order:
                st_k[n], st_h[n], st_x[n], st_y[n], st_b[n] = ch[t, 0], ch[t, 1], ch[t, 2], ch[t, 3], cb[t]
                n += 1
    return best, best_h, best_sx, best_sy, nodes


@njit(cache=True)
def _root_bounds(
    pooled: NDArray[np.float32],
    pts: FloatArray,
    dtheta: float,
    base: FloatArray,
    inv_res: float,
    n_shift: NDArray[np.int64],
    h_lo: int,
    h_hi: int,
) -> tuple[NDArray[np.int64], FloatArray]:
    """Every node of the coarsest level ``(R, 3)`` (heading, sx, sy) with heading index in
    ``[h_lo, h_hi)`` (of that level) and its bound ``(R,)``."""
    top = pooled.shape[0] - 1
    size = 2**top
    n_h = h_hi - h_lo
    nx = (n_shift[0] + size - 1) // size
    ny = (n_shift[1] + size - 1) // size
    roots = np.zeros((n_h * nx * ny, 3), dtype=np.int64)
    bounds = np.zeros(n_h * nx * ny)
    r = 0
    for h in range(h_lo, h_hi):
        theta = (h * size + 0.5 * (size - 1)) * dtheta
        for y in range(ny):
            for x in range(nx):
                roots[r, 0], roots[r, 1], roots[r, 2] = h, x * size, y * size
                bounds[r] = _bound(pooled, top, pts, theta, base[0], base[1], x * size, y * size, inv_res)
                r += 1
    return roots, bounds


@dataclass(frozen=True)
class _Problem:
    """A prepared search: the pooled field, the centred source, the heading step (rad), the
    continuous cell of the centroid at shift 0 ``base`` (2,), the shift counts (2,), the root
    headings ``[h_lo, h_hi)``, the centroid and the world position of shift 0 ``t0`` (m)."""

    pooled: NDArray[np.float32]
    pts: FloatArray
    dtheta: float
    base: FloatArray
    n_shift: NDArray[np.int64]
    headings: tuple[int, int]
    centroid: FloatArray
    t0: FloatArray
    resolution: float

    @property
    def levels(self) -> int:
        return int(self.pooled.shape[0] - 1)

    def pose(self, h: int, sx: int, sy: int) -> FloatArray:
        """``T_target_source`` of the fine pose (heading index, shift)."""
        th = h * self.dtheta
        c, s = math.cos(th), math.sin(th)
        t = self.t0 + self.resolution * np.array([sx, sy], dtype=np.float64)
        cx, cy = self.centroid
        return np.array([t[0] - (c * cx - s * cy), t[1] - (s * cx + c * cy), math.remainder(th, 2 * math.pi)])

    def search(self, excl: FloatArray) -> tuple[float, int, int, int, int]:
        """The branch and bound (:func:`_branch_and_bound`) over this problem's roots."""
        inv = 1.0 / self.resolution
        roots, bounds = _root_bounds(
            self.pooled, self.pts, self.dtheta, self.base, inv, self.n_shift, *self.headings
        )
        best, h, sx, sy, nodes = _branch_and_bound(
            self.pooled, self.pts, self.dtheta, self.base, inv, roots, bounds, self.n_shift, excl
        )
        return best, h, sx, sy, nodes + roots.shape[0]


@dataclass(frozen=True)
class _Window:
    """A local search: the source centroid within ``half_xy`` m of ``xy`` (2,), the heading
    within ``half_yaw`` rad of ``theta``."""

    xy: FloatArray
    theta: float
    half_xy: float
    half_yaw: float


def _prepare(
    pts: FloatArray,
    centroid: FloatArray,
    tgt: FloatArray,
    resolution: float,
    sigma: float,
    window: _Window | None,
) -> _Problem:
    """The search of the centred source ``pts`` over the whole target (``window`` None) or a
    window; the levels: the lowest whose root count stays below ``_MAX_ROOTS`` (global), or
    whose root blocks cover the window in about two per axis (local)."""
    extent = max(float(np.sqrt(np.max(np.einsum("ij,ij->i", pts, pts)))), resolution)
    n_fine = int(math.ceil(2.0 * math.pi * extent / resolution))
    if window is None:
        lo = tgt.min(axis=0) - extent
        n_shift = np.ceil((tgt.max(axis=0) + extent - lo) / resolution).astype(np.int64) + 1
        levels = 1
        while levels < 10 and (n_fine / 2**levels) * np.prod(n_shift / 2**levels) > _MAX_ROOTS:
            levels += 1
    else:
        lo = window.xy - window.half_xy
        n_shift = np.full(2, int(np.ceil(2.0 * window.half_xy / resolution)) + 1, dtype=np.int64)
        levels = max(1, int(np.ceil(np.log2(max(float(n_shift[0]) / 2.0, 2.0)))))
    size = 2**levels
    n_fine = (n_fine + size - 1) // size * size
    dtheta = 2.0 * math.pi / n_fine
    if window is None:
        headings = (0, n_fine // size)
    else:
        h0 = int(math.floor((window.theta - window.half_yaw) / dtheta))
        h1 = int(math.ceil((window.theta + window.half_yaw) / dtheta))
        headings = (h0 // size, -(-(h1 + 1) // size))
    margin = 3.0 * sigma + (2 * size + 2) * resolution
    field, ox, oy = likelihood_field(tgt, resolution, sigma, margin)
    base = np.array([(lo[0] - ox) / resolution, (lo[1] - oy) / resolution])
    return _Problem(
        _pooled_levels(field, levels), pts, dtheta, base, n_shift, headings, centroid, lo, resolution
    )


def _refine(
    pc: _Problem,
    node: tuple[int, int, int],
    pts: FloatArray,
    centroid: FloatArray,
    tgt: FloatArray,
    resolution: float,
    sigma: float | None,
) -> tuple[float, FloatArray, int, float]:
    """The fine search within two cells and two heading steps of the coarse problem ``pc``'s
    pose ``node`` (heading, sx, sy): its score sum, pose, node count and heading step."""
    h, sx, sy = node
    coarse = pc.resolution
    xy = pc.t0 + coarse * np.array([sx, sy], dtype=np.float64)
    win = _Window(xy, h * pc.dtheta, 2.0 * coarse, 2.0 * pc.dtheta)
    pf = _prepare(pts, centroid, tgt, resolution, 2.0 * resolution if sigma is None else sigma, win)
    best, hf, sxf, syf, nodes = pf.search(np.zeros(7))
    return best, (pf.pose(hf, sxf, syf) if hf >= 0 else pc.pose(h, sx, sy)), nodes, pf.dtheta


def global_match(
    source: ArrayLike,
    target: ArrayLike,
    resolution: float = 0.05,
    coarse_resolution: float = 0.4,
    sigma: float | None = None,
    max_points: int = 400,
    max_target_points: int = 200_000,
    distinct_xy: float = 2.0,
    distinct_yaw: float = float(np.deg2rad(10.0)),
) -> GlobalMatch:
    """Find ``T_target_source`` with no initial guess: the pose (over the whole target and every
    heading) that puts the most of ``source`` on ``target``'s surfaces (see the module doc).

    Two stages: the branch and bound over the whole target and every heading on a grid of
    ``coarse_resolution`` (which also gives the ambiguity), then over the fine grid of
    ``resolution`` within two coarse cells and two coarse heading steps of its optimum.

    Args:
        source: ``(N, 2)`` points (m) in the source's frame (a scan, or a whole map); thinned to
            one per ``resolution`` cell and at most ``max_points``.
        target: ``(M, 2)`` points (m) in the target's frame (thinned to one per ``resolution / 2``
            cell, at most ``max_target_points``).
        resolution: the fine grid's cell (m): translation step ``resolution``, heading step
            ``<= resolution / R`` (``R`` the source's radius about its centroid).
        coarse_resolution: the global stage's cell (m), at least ``resolution``.
        sigma: the likelihood's width (m) on the fine grid, default ``2 * resolution`` (the
            coarse stage uses ``2 * coarse_resolution``).
        distinct_xy, distinct_yaw: a solution whose source centroid lies farther than
            ``distinct_xy`` m from the best's, or whose heading differs by more than
            ``distinct_yaw`` rad, is *distinct* (for ``ambiguity``).

    Raises:
        InputError: fewer than 3 source or target points.
    """
    t_start = time.perf_counter()
    src = thin_points(source, resolution, max_points)
    tgt = thin_points(target, 0.5 * resolution, max_target_points)
    if src.shape[0] < 3 or tgt.shape[0] < 3:
        raise InputError("global match", f"{src.shape[0]} source and {tgt.shape[0]} target points: too few")
    centroid = src.mean(axis=0)
    pts = np.ascontiguousarray(src - centroid)
    coarse = max(coarse_resolution, resolution)
    pc = _prepare(pts, centroid, tgt, coarse, 1.5 * coarse, None)
    _, h, sx, sy, nodes = pc.search(np.zeros(7))
    n = float(src.shape[0])
    if h < 0:  # nothing of the source reaches the target anywhere
        zero = np.zeros(3)
        return GlobalMatch(zero, 0.0, 1.0, zero, src.shape[0], pc.dtheta, pc.levels, nodes, 0.0)
    n_h = round(2.0 * math.pi / pc.dtheta)
    excl = np.array([1.0, h, sx, sy, distinct_xy / coarse, distinct_yaw / pc.dtheta, n_h])
    _, h2, sx2, sy2, nodes2 = pc.search(excl)
    fine, pose, nodes3, step = _refine(pc, (h, sx, sy), pts, centroid, tgt, resolution, sigma)
    second, pose2 = 0.0, np.zeros(3)
    if h2 >= 0:
        second, pose2, nodes4, _ = _refine(pc, (h2, sx2, sy2), pts, centroid, tgt, resolution, sigma)
        nodes3 += nodes4
    return GlobalMatch(
        pose=pose,
        score=fine / n,
        ambiguity=min(second / fine, 1.0) if fine > 0 else 1.0,
        second_pose=pose2,
        points=src.shape[0],
        heading_step=step,
        levels=pc.levels,
        nodes=nodes + nodes2 + nodes3,
        seconds=time.perf_counter() - t_start,
    )
