"""The reported pose of a particle set: the weighted mean of its best cluster.

The cluster grows from the KLD bin of most weight: the particles within ``radius`` metres of
that bin's mean. Its mean heading is the circular mean ``atan2(Σ w sin, Σ w cos)`` (particles
heading ±179° average to 180°, not 0°); its heading spread is the circular standard deviation
``sqrt(-2 ln R)``, ``R`` the mean resultant length.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from slam2d.geometry import wrap_angle

FloatArray = NDArray[np.float64]

__all__ = ["ClusterEstimate", "best_cluster", "weighted_pose"]


@dataclass(frozen=True)
class ClusterEstimate:
    """Pose ``(3,)`` (map frame, m, m, rad) of the best cluster, its weight (0..1), the weighted
    std of x and y (m) and the circular std of the heading (rad)."""

    pose: FloatArray
    mass: float
    std_x: float
    std_y: float
    std_yaw: float


def weighted_pose(poses: FloatArray, w: FloatArray) -> tuple[FloatArray, float, float, float]:
    """Weighted mean pose ``(3,)`` of ``poses`` ``(N, 3)`` with weights ``w`` ``(N,)`` (any scale,
    sum > 0), the circular mean heading, and the std of x, y (m) and circular std of yaw (rad)."""
    ws = w / w.sum()
    mx, my = float(ws @ poses[:, 0]), float(ws @ poses[:, 1])
    c, s = float(ws @ np.cos(poses[:, 2])), float(ws @ np.sin(poses[:, 2]))
    r = min(max(np.hypot(c, s), 1e-12), 1.0)
    sx = float(np.sqrt(max(ws @ np.square(poses[:, 0] - mx), 0.0)))
    sy = float(np.sqrt(max(ws @ np.square(poses[:, 1] - my), 0.0)))
    return np.array([mx, my, np.arctan2(s, c)]), sx, sy, float(np.sqrt(-2.0 * np.log(r)))


def best_cluster(poses: FloatArray, w: FloatArray, keys: NDArray[np.int64], radius: float) -> ClusterEstimate:
    """The best cluster of ``poses`` ``(N, 3)`` with normalised weights ``w`` ``(N,)`` and KLD bin
    ``keys`` ``(N,)``: seeded at the heaviest bin, grown to every particle within ``radius`` (m)
    and within 60° of its heading, re-centred once."""
    _, inv = np.unique(keys, return_inverse=True)
    mass = np.bincount(inv, weights=w)
    seed = inv == int(np.argmax(mass))
    centre = weighted_pose(poses[seed], w[seed])[0]
    for _ in range(2):
        near = np.hypot(poses[:, 0] - centre[0], poses[:, 1] - centre[1]) <= radius
        near &= np.abs(wrap_angle(poses[:, 2] - centre[2])) <= np.pi / 3
        if not near.any() or w[near].sum() <= 0.0:
            near = seed
        centre, sx, sy, syaw = weighted_pose(poses[near], w[near])
    return ClusterEstimate(centre, float(w[near].sum()), sx, sy, syaw)
