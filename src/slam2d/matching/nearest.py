"""Exact nearest-neighbour search in 2D through a uniform bucket grid, compiled with numba.

ICP asks for one nearest target point per source point, within a pair distance of a few
decimetres, for hundreds of points at a time and tens of thousands of times per log. A kd-tree
answers that well, but every query crosses from Python into scipy; :class:`PointGrid` holds the
target sorted into square buckets so a numba loop (the compiled ICP in
:mod:`slam2d.matching.icp`) can search it without leaving compiled code. The search visits the
query's bucket, then rings of buckets outwards, and stops as soon as a ring cannot hold anything
nearer than the best point found, so it returns the *exact* nearest neighbour, the same as
``cKDTree.query(points, k=1, distance_upper_bound=bound)`` (distances ``inf`` and index ``N``
where no point lies within the bound).

Units: metres; points ``(N, 2)`` float64 in whatever frame the caller uses.
"""

from __future__ import annotations

import math
import weakref
from collections import OrderedDict
from collections.abc import Callable
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
GridArrays = tuple[FloatArray, IntArray, IntArray, float, float, int, int, float]

__all__ = ["PointGrid"]

DEFAULT_BUCKET = 0.1
"""Bucket side (m): a few ICP pair distances' worth of buckets per query, a handful of points in each."""

INDEX_CACHE_BYTES = 64 << 20
"""Most bytes of built :class:`PointGrid` bucket indexes kept at once (least recently used dropped)."""


@njit(cache=True)
def _bucket_sort(
    pts: FloatArray, xmin: float, ymin: float, nx: int, ny: int, bucket: float
) -> tuple[FloatArray, IntArray, IntArray]:
    """Points sorted by bucket (stable), their original indices and the bucket start offsets
    ``(nx * ny + 1,)`` (bucket ``c = ix * ny + iy`` holds ``sorted[start[c]:start[c + 1]]``)."""
    n = pts.shape[0]
    key = np.empty(n, dtype=np.int64)
    for i in range(n):
        ix = min(int((pts[i, 0] - xmin) / bucket), nx - 1)
        iy = min(int((pts[i, 1] - ymin) / bucket), ny - 1)
        key[i] = ix * ny + iy
    order = np.argsort(key, kind="mergesort")
    start = np.zeros(nx * ny + 1, dtype=np.int64)
    for i in range(n):
        start[key[i] + 1] += 1
    for c in range(nx * ny):
        start[c + 1] += start[c]
    return pts[order].copy(), order.astype(np.int64), start


@njit(cache=True)
def grid_query(
    q: FloatArray,
    sorted_pts: FloatArray,
    order: IntArray,
    start: IntArray,
    xmin: float,
    ymin: float,
    nx: int,
    ny: int,
    bucket: float,
    bound: float,
) -> tuple[FloatArray, IntArray]:
    """Nearest point of the grid to each query ``q`` ``(M, 2)`` strictly within ``bound`` (m):
    distances ``(M,)`` (``inf`` if none) and original indices ``(M,)`` (``N`` if none)."""
    m = q.shape[0]
    n = sorted_pts.shape[0]
    dist = np.full(m, np.inf)
    idx = np.full(m, n, dtype=np.int64)
    rmax = int(math.ceil(bound / bucket))
    for i in range(m):
        qx = q[i, 0]
        qy = q[i, 1]
        cx = int(math.floor((qx - xmin) / bucket))
        cy = int(math.floor((qy - ymin) / bucket))
        best = bound * bound
        bj = -1
        for r in range(rmax + 1):
            if r > 1:
                lo = (r - 1) * bucket - 1e-9  # nothing in ring r is nearer than this
                if lo * lo >= best:
                    break
            for ix in range(max(cx - r, 0), min(cx + r, nx - 1) + 1):
                edge_x = ix == cx - r or ix == cx + r
                step = 1 if edge_x else 2 * r
                iy = cy - r
                while iy <= cy + r:
                    if 0 <= iy < ny:
                        c = ix * ny + iy
                        for k in range(start[c], start[c + 1]):
                            dx = qx - sorted_pts[k, 0]
                            dy = qy - sorted_pts[k, 1]
                            d2 = dx * dx + dy * dy
                            if d2 < best:
                                best = d2
                                bj = k
                    iy += step
        if bj >= 0:
            dist[i] = math.sqrt(best)
            idx[i] = order[bj]
    return dist, idx


class PointGrid:
    """Points ``(N, 2)`` (m) in square buckets of ``bucket`` metres, for exact nearest-neighbour
    queries (:meth:`query`, or :func:`grid_query` on :attr:`arrays` inside numba code).

    The bucket index (sorted points, order and bucket offsets over the points' bounding box) is
    built on first use and kept in a process-wide cache of at most :data:`INDEX_CACHE_BYTES`;
    the least recently used indexes are dropped beyond it and rebuilt, identically, when next
    asked for. A long run holds thousands of local maps, each with a grid, but searches only
    the few near the robot: without the cache their indexes (a few hundred kB each, growing
    with the map's extent, not its points) made memory grow with the log's length.

    Attributes:
        n: number of points.
        arrays: the tuple ``(sorted_points, order, start, xmin, ymin, nx, ny, bucket)`` that
            :func:`grid_query` takes after the query points.
    """

    def __init__(self, points: ArrayLike, bucket: float = DEFAULT_BUCKET, copy: bool = True) -> None:
        """``copy=False``: keep ``points`` itself when it is a C-ordered float64 ``(N, 2)`` array
        (no copy) and make it read-only, for an owner that never changes its points."""
        if copy:
            pts = np.array(points, dtype=np.float64, order="C", copy=True).reshape(-1, 2)
        else:
            pts = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 2)
        if not bucket > 0.0:
            raise ValueError(f"bucket must be positive, got {bucket}")
        pts.setflags(write=False)
        self.n = int(pts.shape[0])
        self._points = pts
        self._bucket = float(bucket)
        self._arrays: GridArrays | None = None

    @property
    def arrays(self) -> GridArrays:
        """The bucket index (built, or rebuilt after the cache dropped it, on demand)."""
        if self._arrays is None:
            self._arrays = self._build()
            _INDEX_CACHE.add(self)
        else:
            _INDEX_CACHE.touch(self)
        return self._arrays

    def _build(self) -> GridArrays:
        pts, bucket = self._points, self._bucket
        if self.n:
            xmin, ymin = float(pts[:, 0].min()), float(pts[:, 1].min())
            nx = int((float(pts[:, 0].max()) - xmin) / bucket) + 1
            ny = int((float(pts[:, 1].max()) - ymin) / bucket) + 1
        else:
            xmin = ymin = 0.0
            nx = ny = 1
        sorted_pts, order, start = _bucket_sort(pts, xmin, ymin, nx, ny, bucket)
        return (sorted_pts, order, start, xmin, ymin, nx, ny, bucket)

    def drop_index(self) -> None:
        """Free the bucket index (it is rebuilt on the next query)."""
        self._arrays = None

    @property
    def index_bytes(self) -> int:
        """Bytes held by the built index (0 when not built)."""
        a = self._arrays
        return 0 if a is None else int(a[0].nbytes + a[1].nbytes + a[2].nbytes)

    def state_dict(self) -> dict[str, Any]:
        """What rebuilds this grid (for a saved state): the points in their given order and the
        bucket size; the bucket index is rebuilt, not saved (it can be far larger)."""
        return {"points": self._points, "bucket": self._bucket}

    @classmethod
    def from_state_dict(cls, state: dict[str, Any]) -> PointGrid:
        """The grid of :meth:`state_dict`."""
        return cls(state["points"], float(state["bucket"]), copy=False)

    def query(self, points: ArrayLike, distance_upper_bound: float = np.inf) -> tuple[FloatArray, IntArray]:
        """Nearest grid point to each of ``points`` ``(M, 2)`` strictly within the bound (m):
        ``(dist (M,), index (M,))`` with ``inf`` / ``N`` where there is none, as ``cKDTree``."""
        q = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 2)
        bound = float(distance_upper_bound)
        if not math.isfinite(bound) and q.shape[0]:  # farther than the farthest grid corner
            _, _, _, xmin, ymin, nx, ny, b = self.arrays
            far_x = np.maximum(np.abs(q[:, 0] - xmin), np.abs(q[:, 0] - (xmin + nx * b)))
            far_y = np.maximum(np.abs(q[:, 1] - ymin), np.abs(q[:, 1] - (ymin + ny * b)))
            bound = float(np.hypot(far_x, far_y).max()) + b
        return grid_query(q, *self.arrays[:7], self.arrays[7], bound)


class _IndexCache:
    """The built :class:`PointGrid` indexes, least recently used first, within a byte budget.
    Grids are held weakly: a grid that is garbage-collected leaves the cache at once."""

    def __init__(self, budget: int) -> None:
        self.budget = budget
        self.bytes = 0
        self._entries: OrderedDict[int, tuple[weakref.ref[PointGrid], int]] = OrderedDict()

    def add(self, grid: PointGrid) -> None:
        key = id(grid)
        self._forget(key)
        size = grid.index_bytes
        self._entries[key] = (weakref.ref(grid, self._forgetter(key)), size)
        self.bytes += size
        while self.bytes > self.budget and len(self._entries) > 1:
            _, (ref, old) = self._entries.popitem(last=False)
            self.bytes -= old
            victim = ref()
            if victim is not None:
                victim.drop_index()

    def touch(self, grid: PointGrid) -> None:
        key = id(grid)
        if key in self._entries:
            self._entries.move_to_end(key)

    def _forgetter(self, key: int) -> Callable[[weakref.ref[PointGrid]], None]:
        def forget(_ref: weakref.ref[PointGrid]) -> None:
            self._forget(key)

        return forget

    def _forget(self, key: int) -> None:
        entry = self._entries.pop(key, None)
        if entry is not None:
            self.bytes -= entry[1]


_INDEX_CACHE = _IndexCache(INDEX_CACHE_BYTES)
