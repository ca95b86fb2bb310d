"""Disparity from a rectified stereo pair by block matching (the stereo report's ``compute_stereo`` step).

For every disparity ``d`` in ``[0, max_disparity]`` the cost of pixel ``(u, v)`` of the left image
is the sum of absolute grey-level differences ``|L(u', v') - R(u' - d, v')|`` over a
``window x window`` block (``scipy.ndimage.uniform_filter``); the loop runs over disparities,
every step vectorised over all pixels, and keeps only running minima (memory ``O(H W)``). The
winner is refined to sub-pixel by a parabola through its neighbours' costs. A pixel is invalid
(NaN) when its block is too flat (grey-level std below ``min_texture``), when the second-best
disparity (two or more pixels away) costs less than ``1 + uniqueness`` times the best, when the
block would leave the right image, when it disagrees with the median of its neighbourhood (a
speckle), or when the left-right consistency check fails.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.ndimage import median_filter, uniform_filter

FloatArray = NDArray[np.float64]

__all__ = ["block_matching"]


def _grey(img: ArrayLike) -> NDArray[np.float32]:
    a = np.asarray(img, dtype=np.float32)
    return a.mean(axis=2) if a.ndim == 3 else a


def block_matching(
    left: ArrayLike,
    right: ArrayLike,
    max_disparity: int,
    window: int = 7,
    uniqueness: float = 0.15,
    min_texture: float = 2.0,
    lr_check: float = 1.0,
    speckle: int = 5,
    speckle_tol: float = 0.5,
) -> FloatArray:
    """Disparity ``u_L - u_R`` (px, ``(H, W)``) of the left image of a rectified pair; NaN: no match.

    ``left``/``right`` are ``(H, W, 3)`` colour or ``(H, W)`` grey images of the same size. With
    ``lr_check`` > 0 the right image is matched against the left one too, and a left pixel is
    kept only when the right pixel it matches has a disparity within ``lr_check`` px of its own
    (the left-right consistency check). With ``speckle`` > 1, pixels farther than ``speckle_tol``
    px from the median disparity of their ``speckle x speckle`` neighbourhood are dropped too.
    """
    d_left = _match(left, right, max_disparity, window, uniqueness, min_texture)
    if lr_check > 0:
        d_left = _lr_consistent(d_left, left, right, max_disparity, window, uniqueness, min_texture, lr_check)
    if speckle > 1:
        med = median_filter(np.nan_to_num(d_left, nan=-1e6), size=speckle, mode="nearest")
        d_left = np.where(np.abs(d_left - med) <= speckle_tol, d_left, np.nan)
    return d_left


def _lr_consistent(
    d_left: FloatArray,
    left: ArrayLike,
    right: ArrayLike,
    max_disparity: int,
    window: int,
    uniqueness: float,
    min_texture: float,
    lr_check: float,
) -> FloatArray:
    """``d_left`` where the right image's own match of the pixel agrees within ``lr_check`` px."""
    d_right = _match(
        np.asarray(right)[:, ::-1], np.asarray(left)[:, ::-1], max_disparity, window, uniqueness, min_texture
    )[:, ::-1]
    h, w = d_left.shape
    v, u = np.mgrid[0:h, 0:w]
    with np.errstate(invalid="ignore"):
        u_r = np.rint(u - d_left)
        inside = np.isfinite(u_r) & (u_r >= 0) & (u_r < w)
        back = np.full((h, w), np.nan)
        back[inside] = d_right[v[inside], u_r[inside].astype(np.int64)]
        ok = np.abs(back - d_left) <= lr_check
    return np.where(ok, d_left, np.nan)


def _match(
    left: ArrayLike, right: ArrayLike, max_disparity: int, window: int, uniqueness: float, min_texture: float
) -> FloatArray:
    L = _grey(left)
    R = _grey(right)
    if L.shape != R.shape:
        raise ValueError(f"stereo images differ in size: {L.shape} and {R.shape}")
    h, w = L.shape
    dmax = int(min(max_disparity, w - 1))

    def cost(d: int) -> NDArray[np.float32]:
        diff = np.zeros((h, w), dtype=np.float32)
        diff[:, d:] = np.abs(L[:, d:] - R[:, : w - d])
        c = uniform_filter(diff, window, mode="nearest")
        # blocks reaching left of column d have no partner in the right image
        return np.where(np.arange(w)[None, :] < d + window // 2, np.float32(np.inf), c)

    best = np.full((h, w), np.inf, dtype=np.float32)
    best_d = np.zeros((h, w), dtype=np.int64)
    for d in range(dmax + 1):  # pass 1: the winner
        c = cost(d)
        better = c < best
        best = np.where(better, c, best)
        best_d = np.where(better, d, best_d)
    second = np.full((h, w), np.inf, dtype=np.float32)
    c_minus = np.full((h, w), np.inf, dtype=np.float32)
    c_plus = np.full((h, w), np.inf, dtype=np.float32)
    for d in range(dmax + 1):  # pass 2: the winner's neighbours and the best rival
        c = cost(d)
        off = d - best_d
        c_minus = np.where(off == -1, c, c_minus)
        c_plus = np.where(off == 1, c, c_plus)
        second = np.where(np.abs(off) >= 2, np.minimum(second, c), second)
    with np.errstate(invalid="ignore", divide="ignore"):
        denom = c_minus - 2.0 * best + c_plus
        offset = np.where(np.isfinite(denom) & (denom > 0), 0.5 * (c_minus - c_plus) / denom, 0.0)
    disp = best_d + np.clip(offset, -0.5, 0.5)
    mean = uniform_filter(L, window, mode="nearest")
    var = uniform_filter(L * L, window, mode="nearest") - mean * mean
    ok = np.isfinite(best) & (np.sqrt(np.maximum(var, 0.0)) >= min_texture)
    ok &= second > (1.0 + uniqueness) * best
    return np.where(ok, disp, np.nan).astype(np.float64)
