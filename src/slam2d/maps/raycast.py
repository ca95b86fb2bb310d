"""Bresenham ray casting into a log-odds grid (numba kernels).

Cells are integer ``(ix, iy)``; the grid array is indexed ``[iy, ix]``. A beam from the sensor
cell to its end cell lowers the log-odds of every cell it passes through (the end cell
excluded) by ``l_free`` and, for a real return, raises the end cell by ``l_occ``. No occupied
update is made for max-range (no-return) beams. Log-odds are clamped to ``[l_min, l_max]``.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray


@njit(cache=True)
def line_into(x0: int, y0: int, x1: int, y1: int, buf: NDArray[np.int64]) -> int:
    """Write the 8-connected Bresenham line from (x0, y0) to (x1, y1), both ends included, into
    ``buf`` ``(>= L, 2)`` as ``(ix, iy)`` rows in order from the start; returns ``L``.

    ``buf`` must hold ``max(|x1 - x0|, |y1 - y0|) + 1`` rows (see :func:`line_length`).
    """
    dx = abs(x1 - x0)
    dy = abs(y1 - y0)
    n = max(dx, dy) + 1
    sx = 1 if x1 >= x0 else -1
    sy = 1 if y1 >= y0 else -1
    err = dx - dy
    x = x0
    y = y0
    for k in range(n):
        buf[k, 0] = x
        buf[k, 1] = y
        e2 = 2 * err
        if e2 > -dy:
            err -= dy
            x += sx
        if e2 < dx:
            err += dx
            y += sy
    return n


@njit(cache=True)
def max_line_length(x0: int, y0: int, ends: NDArray[np.int64]) -> int:
    """Length in cells of the longest line from (x0, y0) to the rows of ``ends`` ``(M, 2)``."""
    best = 1
    for k in range(ends.shape[0]):
        n = max(abs(ends[k, 0] - x0), abs(ends[k, 1] - y0)) + 1
        if n > best:
            best = n
    return best


@njit(cache=True)
def bresenham_cells(x0: int, y0: int, x1: int, y1: int) -> NDArray[np.int64]:
    """All cells of the 8-connected Bresenham line from (x0, y0) to (x1, y1), both ends included.

    Returns an ``(L, 2)`` int64 array of ``(ix, iy)`` in order from the start.
    """
    buf = np.empty((max(abs(x1 - x0), abs(y1 - y0)) + 1, 2), dtype=np.int64)
    n = line_into(x0, y0, x1, y1, buf)
    return buf[:n]


@njit(cache=True)
def integrate_beams(
    logodds: NDArray[np.float32],
    x0: int,
    y0: int,
    ends: NDArray[np.int64],
    hits: NDArray[np.bool_],
    l_free: float,
    l_occ: float,
    l_min: float,
    l_max: float,
    dirty: NDArray[np.bool_],
    tile_shift: int,
) -> None:
    """Update ``logodds`` in place for beams from cell (x0, y0) to each ``ends[k]`` ``(M, 2)``.

    ``hits[k]`` is True for a real return (end cell marked occupied) and False for a no-return
    beam (free space only, end cell included). All free updates of the scan are applied before
    the occupied ones, so a beam grazing past another beam's end cell does not erase it. Cells
    outside the array are ignored. Tiles (``2**tile_shift`` cells square) in which a cell's
    occupied evidence (positive log-odds) changed are flagged in ``dirty``.
    """
    h, w = logodds.shape
    buf = np.empty((max_line_length(x0, y0, ends), 2), dtype=np.int64)
    for k in range(ends.shape[0]):
        n = line_into(x0, y0, ends[k, 0], ends[k, 1], buf)
        if hits[k]:
            n -= 1
        for j in range(n):
            x = buf[j, 0]
            y = buf[j, 1]
            if 0 <= x < w and 0 <= y < h:
                old = logodds[y, x]
                if old > 0.0:
                    dirty[y >> tile_shift, x >> tile_shift] = True
                v = old + l_free
                logodds[y, x] = v if v > l_min else l_min
    for k in range(ends.shape[0]):
        if hits[k]:
            x1 = ends[k, 0]
            y1 = ends[k, 1]
            if 0 <= x1 < w and 0 <= y1 < h:
                v = logodds[y1, x1] + l_occ
                logodds[y1, x1] = v if v < l_max else l_max
                dirty[y1 >> tile_shift, x1 >> tile_shift] = True
