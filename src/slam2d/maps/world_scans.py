"""Scans placed in the world by a trajectory: the input of every map built with known poses.

A :class:`WorldScan` holds one scan's laser position and beam end points in the world frame
(metres), split into returns and no-returns by :func:`slam2d.sensors.preprocess.prepare_scan`, so
every map method sees exactly the beams the estimators integrate.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from slam2d import geometry
from slam2d.config import LaserConfig
from slam2d.sensors.preprocess import prepare_scan
from slam2d.types import Frame

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class WorldScan:
    """One scan in the world frame.

    Attributes:
        origin: ``(2,)`` laser position (m).
        ends: ``(M, 2)`` beam end points (m): returns, then the free-space ends of no-return beams.
        hits: ``(M,)`` True for a real return.
        range_max: the sensor's maximum range (m), for the MAP grid's random-return density.
    """

    origin: FloatArray
    ends: FloatArray
    hits: NDArray[np.bool_]
    range_max: float


def world_scans(frames: Sequence[Frame], poses: FloatArray, laser: LaserConfig) -> list[WorldScan]:
    """Place ``frames`` at the robot base poses ``(K, 3)`` (one per frame, world frame)."""
    p = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    if p.shape[0] != len(frames):
        raise ValueError(f"{len(frames)} frames but {p.shape[0]} poses")
    out = []
    for f, pose in zip(frames, p, strict=True):
        pts, mask = prepare_scan(f.scan, laser).all_points()
        T_wl = geometry.compose(pose, f.scan.T_robot_laser)
        out.append(
            WorldScan(T_wl[:2].copy(), geometry.transform_points(T_wl, pts), mask, float(f.scan.range_max))
        )
    return out


def keyframes(poses: FloatArray, distance: float, angle: float) -> NDArray[np.int64]:
    """Indices of the poses ``(K, 3)`` reached after moving ``distance`` m or turning ``angle`` rad
    since the previous kept one (the first is always kept; 0 and 0 keep all)."""
    p = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    if p.shape[0] == 0:
        return np.zeros(0, dtype=np.int64)
    keep = [0]
    for i in range(1, p.shape[0]):
        d = geometry.between(p[keep[-1]], p[i])
        if np.hypot(d[0], d[1]) >= distance or abs(float(d[2])) >= angle:
            keep.append(i)
    return np.asarray(keep, dtype=np.int64)
