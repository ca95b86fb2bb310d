"""Numba helpers shared by the maps and the scan matchers: tile addressing, pose transforms.

Two kinds of square tiles cut a grid into blocks, with different sizes and purposes:

* the *copy-on-write* tiles of the particles' maps (:mod:`slam2d.maps.tiled`,
  :mod:`slam2d.maps.tiled_tsdf`): ``COW_TILE x COW_TILE`` cells, cell ``(ix, iy)`` in tile
  ``(ix >> COW_TILE_SHIFT, iy >> COW_TILE_SHIFT)`` of a particle's table at
  ``(iy & COW_TILE_MASK, ix & COW_TILE_MASK)`` of that tile's pool slot;
* the *score-refresh* tiles of a dense occupancy grid (:mod:`slam2d.maps.likelihood`): blocks of
  ``SCORE_TILE x SCORE_TILE`` cells whose smoothed score field is recomputed when flagged dirty.

Poses are ``(x, y, theta)`` (m, m, rad); world coordinates in metres, cell coordinates in cells
of ``resolution`` metres from the lattice origin. This module imports nothing from
:mod:`slam2d.maps` or :mod:`slam2d.matching` (both import it).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

COW_TILE_SHIFT = 6
"""log2 of the side (cells) of a copy-on-write map tile (:mod:`slam2d.maps.tiled`)."""
COW_TILE = 1 << COW_TILE_SHIFT
COW_TILE_MASK = COW_TILE - 1

SCORE_TILE_SHIFT = 5
"""log2 of the side (cells) of a score-refresh tile of a dense grid (:mod:`slam2d.maps.likelihood`)."""
SCORE_TILE = 1 << SCORE_TILE_SHIFT


@njit(cache=True, inline="always")
def tile_of(table: NDArray[np.int32], ix: int, iy: int) -> int:
    """Pool index of the copy-on-write tile holding cell ``(ix, iy)`` in a particle's ``table``
    ``(tiles_y, tiles_x)``; -1 for a cell outside the table (0 is the shared unknown tile)."""
    th, tw = table.shape
    tx = ix >> COW_TILE_SHIFT
    ty = iy >> COW_TILE_SHIFT
    if ix < 0 or iy < 0 or tx >= tw or ty >= th:
        return -1
    return table[ty, tx]


@njit(cache=True, inline="always")
def mark_tile(flags: NDArray[np.bool_], ix: int, iy: int, shift: int) -> None:
    """Flag, in ``flags`` ``(tiles_y, tiles_x)``, the tile of ``2**shift`` cells square holding cell
    ``(ix, iy)``; cells outside are ignored."""
    th, tw = flags.shape
    tx = ix >> shift
    ty = iy >> shift
    if 0 <= tx < tw and 0 <= ty < th:
        flags[ty, tx] = True


@njit(cache=True, inline="always")
def point_to_cell(
    x: float,
    y: float,
    c: float,
    s: float,
    px: float,
    py: float,
    origin_x: float,
    origin_y: float,
    inv_res: float,
) -> tuple[float, float]:
    """Continuous cell coordinates ``(u, v)`` of the robot-frame point ``(px, py)`` seen from the
    pose ``(x, y, theta)`` with ``c, s = cos, sin(theta)`` (``inv_res`` cells per metre)."""
    wx = x + c * px - s * py
    wy = y + s * px + c * py
    return (wx - origin_x) * inv_res, (wy - origin_y) * inv_res


@njit(cache=True)
def transform_pose_points(pose: FloatArray, pts: FloatArray) -> FloatArray:
    """``(N, 2)`` points ``pts`` of the frame of ``pose`` (3,) in its parent frame."""
    c = math.cos(pose[2])
    s = math.sin(pose[2])
    out = np.empty_like(pts)
    for i in range(pts.shape[0]):
        out[i, 0] = pose[0] + c * pts[i, 0] - s * pts[i, 1]
        out[i, 1] = pose[1] + s * pts[i, 0] + c * pts[i, 1]
    return out


@njit(cache=True)
def compose_poses(a: FloatArray, b: FloatArray) -> FloatArray:
    """``a ⊕ b`` for two ``(3,)`` poses, yaw wrapped."""
    c = math.cos(a[2])
    s = math.sin(a[2])
    th = a[2] + b[2]
    return np.array(
        [a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], math.atan2(math.sin(th), math.cos(th))]
    )
