"""Scan preprocessing: split beams into returns and no-returns, clip ranges, subsample.

All outputs are in the laser frame (metres); the caller maps them through ``T_robot_laser``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from slam2d.config import LaserConfig
from slam2d.types import LaserScan

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class PreparedScan:
    """Beams of one scan ready for estimation.

    Attributes:
        hits: ``(M, 2)`` end points of real returns, laser frame.
        free: ``(F, 2)`` points up to which free space is cleared along no-return beams, laser frame.
    """

    hits: FloatArray
    free: FloatArray

    def all_points(self) -> tuple[FloatArray, NDArray[np.bool_]]:
        """Stacked ``(M + F, 2)`` points and the matching hit mask (True for returns)."""
        pts = np.vstack([self.hits, self.free])
        mask = np.zeros(pts.shape[0], dtype=bool)
        mask[: self.hits.shape[0]] = True
        return pts, mask


def prepare_scan(scan: LaserScan, cfg: LaserConfig) -> PreparedScan:
    """Classify beams: returns inside ``[max(range_min, cfg.min_range), cap)``; no-returns are beams
    at or beyond the sensor maximum (or +inf), cleared to ``cfg.free_range_cap`` if enabled.

    NaN ranges, zero ranges (a common no-return code) and beams below the minimum range carry no
    information and are dropped.
    """
    r = scan.ranges
    cap = scan.range_max if cfg.max_range is None else min(cfg.max_range, scan.range_max)
    lo = max(scan.range_min, cfg.min_range)
    with np.errstate(invalid="ignore"):
        hit = np.isfinite(r) & (r >= lo) & (r > 0.0) & (r < cap)
        nohit = (r >= cap) | np.isposinf(r)
    a = scan.angles
    hits = np.stack([r[hit] * np.cos(a[hit]), r[hit] * np.sin(a[hit])], axis=-1)
    if cfg.free_max_range and np.any(nohit):
        d = min(cfg.free_range_cap, cap)
        free = np.stack([d * np.cos(a[nohit]), d * np.sin(a[nohit])], axis=-1)
    else:
        free = np.zeros((0, 2))
    return PreparedScan(hits=hits, free=free)


def robot_hits(scan: LaserScan, cfg: LaserConfig) -> FloatArray:
    """End points ``(M, 2)`` of the scan's real returns in the robot frame (m)."""
    from slam2d.geometry import transform_points

    return transform_points(scan.T_robot_laser, prepare_scan(scan, cfg).hits)


def subsample(points: FloatArray, max_points: int) -> FloatArray:
    """Evenly subsample ``(N, 2)`` points to at most ``max_points`` rows, keeping order."""
    n = points.shape[0]
    if n <= max_points:
        return points
    idx = np.round(np.linspace(0, n - 1, max_points)).astype(np.int64)
    return points[idx]
