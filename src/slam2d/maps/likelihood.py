"""Smoothed occupied-evidence field used to score scans against a grid (numba kernels).

``evidence(cell) = clip(logodds, 0, l_max) / l_max`` is 1 for cells confidently occupied and 0
for free or unknown cells. The score field spreads it with a max-convolution,
``score(c) = max_n evidence(n) * exp(-|c - n|^2 / (2 sigma^2))`` over a ``(2r+1)^2``
neighbourhood, so a beam end point close to a wall still scores and the bilinear interpolation
of the field has a usable gradient (a cheap likelihood field). The field is kept up to date
tile by tile: ray casting marks the 32 x 32 tiles whose evidence changed.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from slam2d.kernels import SCORE_TILE


def kernel_weights(radius: int, sigma_cells: float) -> NDArray[np.float32]:
    """``(2r+1, 2r+1)`` Gaussian weights (1 at the centre) for the max-convolution."""
    d = np.arange(-radius, radius + 1, dtype=np.float64)
    dd = d[:, None] ** 2 + d[None, :] ** 2
    return np.exp(-dd / (2.0 * sigma_cells**2)).astype(np.float32)


@njit(cache=True)
def refresh_tiles(
    logodds: NDArray[np.float32],
    score: NDArray[np.float32],
    dirty: NDArray[np.bool_],
    weights: NDArray[np.float32],
    l_max: float,
) -> int:
    """Recompute ``score`` on every tile flagged in ``dirty`` (tiles of 32 x 32 cells) and its halo.

    Returns the number of tiles recomputed; clears ``dirty``.
    """
    h, w = logodds.shape
    r = weights.shape[0] // 2
    th, tw = dirty.shape
    inv = 1.0 / l_max
    # A changed cell affects score within r cells, so refresh the dirty tiles grown by one tile.
    todo = np.zeros((th, tw), dtype=np.bool_)
    for ty in range(th):
        for tx in range(tw):
            if dirty[ty, tx]:
                for a in range(max(0, ty - 1), min(th, ty + 2)):
                    for b in range(max(0, tx - 1), min(tw, tx + 2)):
                        todo[a, b] = True
    count = 0
    for ty in range(th):
        for tx in range(tw):
            if not todo[ty, tx]:
                continue
            count += 1
            y0 = ty * SCORE_TILE
            x0 = tx * SCORE_TILE
            for y in range(y0, min(h, y0 + SCORE_TILE)):
                for x in range(x0, min(w, x0 + SCORE_TILE)):
                    best = 0.0
                    for dy in range(-r, r + 1):
                        yy = y + dy
                        if yy < 0 or yy >= h:
                            continue
                        for dx in range(-r, r + 1):
                            xx = x + dx
                            if xx < 0 or xx >= w:
                                continue
                            v = logodds[yy, xx]
                            if v > 0.0:
                                e = v * inv
                                if e > 1.0:
                                    e = 1.0
                                e *= weights[dy + r, dx + r]
                                if e > best:
                                    best = e
                    score[y, x] = best
    dirty[:, :] = False
    return count


def tiles_shape(shape: tuple[int, int]) -> tuple[int, int]:
    """Tile-array shape covering a grid of ``shape`` cells."""
    return (math.ceil(shape[0] / SCORE_TILE), math.ceil(shape[1] / SCORE_TILE))
