"""Exact ray casting in a boolean truth grid (Amanatides-Woo grid traversal, numba).

A ray from the sensor origin travels through the grid cell by cell; its range is the distance
(m) at which it *enters* the first occupied cell, exact up to floating-point rounding. A ray that
meets no occupied cell within ``max_range`` returns ``np.inf``. Cells outside the grid count as
free. Poses are ``(x, y, theta)`` of the sensor in the grid's (world) frame, metres and radians;
beam angles are in the sensor frame.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from slam2d.maps.grid import GridSpec

FloatArray = NDArray[np.float64]

__all__ = ["cast_rays", "cast_rays_batch", "mark_visible"]


@numba.njit(cache=True, inline="always")
def axis_step(p: float, i: int, d: float, t0: float) -> tuple[int, float, float]:
    """One axis of the grid traversal from coordinate ``p`` (cells) in cell ``i`` along direction
    component ``d``, starting at ray parameter ``t0``: the cell step (-1, 0, 1), the parameter
    per cell and the parameter at which the ray leaves cell ``i`` (``inf`` when ``d == 0``)."""
    if d > 0.0:
        return 1, 1.0 / d, t0 + (i + 1 - p) / d
    if d < 0.0:
        return -1, -1.0 / d, t0 + (i - p) / d
    return 0, np.inf, np.inf


@numba.njit(cache=True, inline="always")
def _cast_one(occ: NDArray[np.bool_], gx: float, gy: float, dx: float, dy: float, tmax: float) -> float:
    """Distance in cells along unit direction ``(dx, dy)`` from grid point ``(gx, gy)``; -1: no hit."""
    h, w = occ.shape
    t0 = 0.0
    t1 = tmax
    if dx != 0.0:
        ta = (0.0 - gx) / dx
        tb = (w - gx) / dx
        t0 = max(t0, min(ta, tb))
        t1 = min(t1, max(ta, tb))
    elif gx < 0.0 or gx >= w:
        return -1.0
    if dy != 0.0:
        ta = (0.0 - gy) / dy
        tb = (h - gy) / dy
        t0 = max(t0, min(ta, tb))
        t1 = min(t1, max(ta, tb))
    elif gy < 0.0 or gy >= h:
        return -1.0
    if t0 > t1:
        return -1.0
    px = gx + t0 * dx
    py = gy + t0 * dy
    ix = min(max(math.floor(px), 0), w - 1)
    iy = min(max(math.floor(py), 0), h - 1)
    sx, tdx, tnx = axis_step(px, ix, dx, t0)
    sy, tdy, tny = axis_step(py, iy, dy, t0)
    t = t0
    while True:
        if occ[iy, ix]:
            return t
        if tnx < tny:
            t = tnx
            tnx += tdx
            ix += sx
            if ix < 0 or ix >= w:
                return -1.0
        else:
            t = tny
            tny += tdy
            iy += sy
            if iy < 0 or iy >= h:
                return -1.0
        if t > t1:
            return -1.0


@numba.njit(cache=True, parallel=True)
def _cast_kernel(
    occ: NDArray[np.bool_],
    ox: float,
    oy: float,
    res: float,
    poses: FloatArray,
    angles: FloatArray,
    max_range: float,
    out: FloatArray,
) -> None:
    k = poses.shape[0]
    n = angles.shape[0]
    tmax = max_range / res
    for i in numba.prange(k):
        gx = (poses[i, 0] - ox) / res
        gy = (poses[i, 1] - oy) / res
        th = poses[i, 2]
        for j in range(n):
            a = th + angles[j]
            t = _cast_one(occ, gx, gy, math.cos(a), math.sin(a), tmax)
            d = t * res
            out[i, j] = d if (t >= 0.0 and d <= max_range) else np.inf


def cast_rays_batch(
    occupied: NDArray[np.bool_], spec: GridSpec, poses: ArrayLike, angles: ArrayLike, max_range: float
) -> FloatArray:
    """Ranges ``(K, N)`` in metres for sensor poses ``(K, 3)`` and beam angles ``(N,)``; inf: no hit."""
    p = np.ascontiguousarray(np.asarray(poses, dtype=np.float64).reshape(-1, 3))
    a = np.ascontiguousarray(np.asarray(angles, dtype=np.float64).reshape(-1))
    occ = np.ascontiguousarray(occupied, dtype=np.bool_)
    if occ.shape != spec.shape:
        raise ValueError(f"grid shape {occ.shape} does not match spec {spec.shape}")
    out = np.empty((p.shape[0], a.shape[0]), dtype=np.float64)
    _cast_kernel(
        occ, float(spec.origin_x), float(spec.origin_y), float(spec.resolution), p, a, float(max_range), out
    )
    return out


def cast_rays(
    occupied: NDArray[np.bool_], spec: GridSpec, pose: ArrayLike, angles: ArrayLike, max_range: float
) -> FloatArray:
    """Ranges ``(N,)`` in metres from sensor ``pose`` ``(3,)`` along beam ``angles`` ``(N,)``.

    A beam's range is the distance at which it enters the first occupied cell of ``occupied``
    (``(H, W)`` bool on ``spec``); beams with no hit within ``max_range`` metres get ``np.inf``.
    """
    p = np.asarray(pose, dtype=np.float64).reshape(1, 3)
    return cast_rays_batch(occupied, spec, p, angles, max_range)[0]


@numba.njit(cache=True)
def _mark_kernel(
    occ: NDArray[np.bool_],
    ox: float,
    oy: float,
    res: float,
    poses: FloatArray,
    angles: FloatArray,
    max_range: float,
    seen: NDArray[np.bool_],
) -> None:
    h, w = occ.shape
    tmax = max_range / res
    for i in range(poses.shape[0]):
        gx = (poses[i, 0] - ox) / res
        gy = (poses[i, 1] - oy) / res
        for j in range(angles.shape[0]):
            a = poses[i, 2] + angles[j]
            dx = math.cos(a)
            dy = math.sin(a)
            t = _cast_one(occ, gx, gy, dx, dy, tmax)
            end = tmax if t < 0.0 else t
            # sample at half-cell steps up to the hit (the hit cell itself included)
            n = int(end * 2.0) + 1
            for q in range(n + 1):
                tq = min(q * 0.5, end + 1e-6)
                ix = math.floor(gx + tq * dx)
                iy = math.floor(gy + tq * dy)
                if 0 <= ix < w and 0 <= iy < h:
                    seen[iy, ix] = True


def mark_visible(
    occupied: NDArray[np.bool_],
    spec: GridSpec,
    poses: ArrayLike,
    angles: ArrayLike,
    max_range: float,
    seen: NDArray[np.bool_] | None = None,
) -> NDArray[np.bool_]:
    """Mark (in place, in ``seen``) the cells swept by beams from sensor poses ``(K, 3)``.

    A beam sweeps the cells up to and including the first occupied cell, or up to ``max_range``
    metres (sampled every half cell). Returns the ``(H, W)`` bool mask ``seen``.
    """
    p = np.ascontiguousarray(np.asarray(poses, dtype=np.float64).reshape(-1, 3))
    a = np.ascontiguousarray(np.asarray(angles, dtype=np.float64).reshape(-1))
    occ = np.ascontiguousarray(occupied, dtype=np.bool_)
    out = np.zeros(spec.shape, dtype=np.bool_) if seen is None else seen
    if out.shape != spec.shape or occ.shape != spec.shape:
        raise ValueError("grid shapes do not match the spec")
    _mark_kernel(
        occ, float(spec.origin_x), float(spec.origin_y), float(spec.resolution), p, a, float(max_range), out
    )
    return out
