"""Line features from a multiscan: split-and-merge segmentation and total-least-squares lines.

A *multiscan* (Beevers & Huang, "SLAM with sparse sensing", 2006) groups ``m`` consecutive
sparse scans (e.g. 5 IR readings each) and puts their end points into one frame using the
trajectory of one particle. The points of one beam over the ``m`` scans trace the surfaces that
beam swept; each such trace is an ordered *sequence*, segmented here by iterative end-point fit
(split) with gap breaks, and every segment is fitted with a line by total least squares.

Lines are ``(r, alpha)``: the points ``p`` with ``p . (cos alpha, sin alpha) = r`` in the frame of
the points (metres, radians); the fitted ``r`` is >= 0. The covariance of ``(r, alpha)`` follows
from the TLS fit with per-point noise variance ``sigma**2`` (the larger of the fit's residual
variance and ``sigma_floor**2``) and at most ``max_points_info`` independent points (points of
one beam trace share the particle's pose errors, so they are not independent).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

__all__ = ["LineFit", "fit_lines", "segment_sequences"]


@njit(cache=True)
def _split_range(
    pts: FloatArray, idx: IntArray, lo: int, hi: int, split_dist: float, out: IntArray, n_out: int
) -> int:
    """Iterative end-point fit on ``pts[idx[lo:hi]]``; appends ``(start, stop)`` ranges to ``out``."""
    stack = np.empty((hi - lo + 1, 2), dtype=np.int64)
    top = 0
    stack[0, 0] = lo
    stack[0, 1] = hi
    top = 1
    while top > 0:
        top -= 1
        a = stack[top, 0]
        b = stack[top, 1]
        if b - a < 3:
            out[n_out, 0] = a
            out[n_out, 1] = b
            n_out += 1
            continue
        p0x = pts[idx[a], 0]
        p0y = pts[idx[a], 1]
        dx = pts[idx[b - 1], 0] - p0x
        dy = pts[idx[b - 1], 1] - p0y
        norm = np.sqrt(dx * dx + dy * dy)
        best = -1.0
        arg = a
        for k in range(a + 1, b - 1):
            qx = pts[idx[k], 0] - p0x
            qy = pts[idx[k], 1] - p0y
            if norm > 1e-12:
                d = abs(qx * dy - qy * dx) / norm
            else:
                d = np.sqrt(qx * qx + qy * qy)
            if d > best:
                best = d
                arg = k
        if best > split_dist:
            # push the right half first so segments come out in sequence order
            stack[top, 0] = arg
            stack[top, 1] = b
            top += 1
            stack[top, 0] = a
            stack[top, 1] = arg + 1
            top += 1
        else:
            out[n_out, 0] = a
            out[n_out, 1] = b
            n_out += 1
    return n_out


@njit(cache=True)
def _segment_kernel(
    points: FloatArray,
    valid: BoolArray,
    seq_start: IntArray,
    split_dist: float,
    max_gap: float,
    min_points: int,
    min_length: float,
) -> IntArray:
    n_part = points.shape[0]
    n_pts = points.shape[1]
    seg = np.full((n_part, n_pts), -1, dtype=np.int64)
    n_seq = seq_start.shape[0] - 1
    for i in range(n_part):
        pts = points[i]
        next_id = 0
        for s in range(n_seq):
            idx = np.empty(seq_start[s + 1] - seq_start[s], dtype=np.int64)
            n = 0
            for k in range(seq_start[s], seq_start[s + 1]):
                if valid[k]:
                    idx[n] = k
                    n += 1
            if n < min_points:
                continue
            ranges = np.empty((2 * n + 2, 2), dtype=np.int64)
            n_r = 0
            # break the sequence where consecutive points are far apart (another surface)
            a = 0
            for k in range(1, n + 1):
                if (
                    k == n
                    or np.hypot(pts[idx[k], 0] - pts[idx[k - 1], 0], pts[idx[k], 1] - pts[idx[k - 1], 1])
                    > max_gap
                ):
                    if k - a >= min_points:
                        n_r = _split_range(pts, idx, a, k, split_dist, ranges, n_r)
                    a = k
            for r in range(n_r):
                a, b = ranges[r, 0], ranges[r, 1]
                if b - a < min_points:
                    continue
                lx = pts[idx[b - 1], 0] - pts[idx[a], 0]
                ly = pts[idx[b - 1], 1] - pts[idx[a], 1]
                if lx * lx + ly * ly < min_length * min_length:
                    continue
                for k in range(a, b):
                    seg[i, idx[k]] = next_id
                next_id += 1
    return seg


def segment_sequences(
    points: FloatArray,
    valid: BoolArray,
    seq_start: IntArray,
    split_dist: float,
    max_gap: float,
    min_points: int,
    min_length: float,
) -> IntArray:
    """Segment ordered point sequences into straight runs, for many particles at once.

    Args:
        points: ``(N, P, 2)`` points (m) of N particles; the same ``P`` measurements in every
            particle, each particle's points in its own frame.
        valid: ``(P,)`` mask of real returns.
        seq_start: ``(S + 1,)`` boundaries: sequence ``s`` is ``points[:, seq_start[s]:seq_start[s+1]]``
            in order (one beam over the multiscan's scans).
        split_dist: a run splits at the point farthest from its chord if that is farther (m).
        max_gap: consecutive points farther apart than this (m) start a new run.
        min_points, min_length: shorter runs (points, chord length in m) are dropped.

    Returns:
        ``(N, P)`` int64 segment id per point (numbered per particle from 0), -1 for none.
    """
    return np.asarray(
        _segment_kernel(
            np.ascontiguousarray(points, dtype=np.float64),
            np.ascontiguousarray(valid, dtype=np.bool_),
            np.ascontiguousarray(seq_start, dtype=np.int64),
            float(split_dist),
            float(max_gap),
            int(min_points),
            float(min_length),
        )
    )


@dataclass(frozen=True, eq=False)
class LineFit:
    """Lines fitted to labelled points of N particles, flattened over (particle, segment).

    Attributes:
        particle: ``(L,)`` particle index of each line.
        segment: ``(L,)`` segment id within the particle.
        params: ``(L, 2)`` ``(r m, alpha rad)``, ``r >= 0``, alpha in [-pi, pi).
        covs: ``(L, 2, 2)`` covariance of ``(r, alpha)`` (m², m rad, rad²).
        n_points: ``(L,)`` points per line.
        rms: ``(L,)`` RMS orthogonal residual (m).
        length: ``(L,)`` extent of the points along the line (m).
    """

    particle: IntArray
    segment: IntArray
    params: FloatArray
    covs: FloatArray
    n_points: IntArray
    rms: FloatArray
    length: FloatArray

    def __len__(self) -> int:
        return int(self.particle.shape[0])


def fit_lines(
    points: FloatArray,
    seg: IntArray,
    n_segments: int,
    sigma_floor: float,
    max_points_info: int,
    alpha_floor: float = 0.0,
) -> LineFit:
    """Total-least-squares lines of every labelled segment, vectorised over particles and segments.

    Args:
        points: ``(N, P, 2)`` points (m).
        seg: ``(N, P)`` segment ids from :func:`segment_sequences` (-1: unused), each < ``n_segments``.
        n_segments: upper bound on segment ids (slots per particle).
        sigma_floor: lower bound (m) on the per-point noise std used for the covariance.
        max_points_info: the covariance counts at most this many independent points per line.
        alpha_floor: std (rad) added in quadrature to every line's angle (unmodelled biases: a
            segment that clips a corner, a slightly bent trace).

    Returns:
        a :class:`LineFit` with one row per non-empty (particle, segment), ordered by particle.
    """
    n_part = points.shape[0]
    used = seg >= 0
    key = (np.arange(n_part)[:, None] * n_segments + seg)[used]
    px = points[..., 0][used]
    py = points[..., 1][used]
    size = n_part * n_segments
    cnt = np.bincount(key, minlength=size).astype(np.float64)
    keep = np.flatnonzero(cnt > 0)
    c = cnt[keep]
    mx = np.bincount(key, px, size)[keep] / c
    my = np.bincount(key, py, size)[keep] / c
    # centred second moments (two-pass for accuracy)
    inv = np.searchsorted(keep, key)
    dx = px - mx[inv]
    dy = py - my[inv]
    sxx = np.bincount(inv, dx * dx, keep.size)
    syy = np.bincount(inv, dy * dy, keep.size)
    sxy = np.bincount(inv, dx * dy, keep.size)
    # normal direction: minor eigenvector of the scatter matrix
    phi = 0.5 * np.arctan2(-2.0 * sxy, syy - sxx)
    nx, ny = np.cos(phi), np.sin(phi)
    r = mx * nx + my * ny
    flip = r < 0
    r = np.where(flip, -r, r)
    alpha = np.where(flip, phi + np.pi, phi)
    alpha = (alpha + np.pi) % (2.0 * np.pi) - np.pi
    nx, ny = np.cos(alpha), np.sin(alpha)
    # along-line coordinate s = p . t with t = (-sin a, cos a)
    s_along = -px * ny[inv] + py * nx[inv]
    s_c = -mx * ny + my * nx
    ds = s_along - s_c[inv]
    sum_ds2 = np.bincount(inv, ds * ds, keep.size)
    resid = (px * nx[inv] + py * ny[inv]) - r[inv]
    rss = np.bincount(inv, resid * resid, keep.size)
    rms = np.sqrt(rss / c)
    smin = np.full(keep.size, np.inf)
    smax = np.full(keep.size, -np.inf)
    np.minimum.at(smin, inv, ds)
    np.maximum.at(smax, inv, ds)
    dof = np.maximum(c - 2.0, 1.0)
    var = np.maximum(rss / dof, sigma_floor**2)
    scale = np.maximum(c / float(max_points_info), 1.0)  # discount correlated points
    var_a = scale * var / np.maximum(sum_ds2, 1e-12) + alpha_floor**2
    var_d = scale * var / c
    covs = np.empty((keep.size, 2, 2))
    covs[:, 0, 0] = var_d + s_c**2 * var_a
    covs[:, 0, 1] = covs[:, 1, 0] = s_c * var_a
    covs[:, 1, 1] = var_a
    return LineFit(
        particle=(keep // n_segments).astype(np.int64),
        segment=(keep % n_segments).astype(np.int64),
        params=np.stack([r, alpha], axis=1),
        covs=covs,
        n_points=c.astype(np.int64),
        rms=rms,
        length=smax - smin,
    )
