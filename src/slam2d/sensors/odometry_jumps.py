"""Odometry that jumps further than the robot could have driven: found, reported, held.

A log whose odometry pose leaps by a kilometre between two scans (a reset, a corrupt message, a
wrapped counter) would stretch every map over that distance. A step is a jump when it is longer
than ``min_jump`` m, than ``steps`` times the log's median step, and than ``max_speed`` m/s
over the time between the two scans; the odometry is then held across it (that step becomes
no motion, every later pose is moved by the same rigid correction) and the scan matching takes
the real motion from the scans. The reader says so in a note naming the scan.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from slam2d import geometry
from slam2d.types import Frame

FloatArray = NDArray[np.float64]

__all__ = ["hold_jumps"]


def hold_jumps(
    frames: list[Frame], max_speed: float = 30.0, min_jump: float = 1.0, steps: float = 25.0
) -> tuple[list[Frame], list[tuple[int, float]]]:
    """``frames`` with the odometry held across implausible jumps, and the jumps as ``(scan
    index, length m)``. Frames without a jump are returned unchanged (the same objects)."""
    if len(frames) < 2:
        return frames, []
    odom = np.array([f.odom for f in frames], dtype=np.float64)
    stamps = np.array([f.stamp for f in frames], dtype=np.float64)
    step = np.hypot(*np.diff(odom[:, :2], axis=0).T)
    moving = step[step > 0]
    typical = float(np.median(moving)) if moving.size else 0.0
    limit = np.maximum(max(min_jump, steps * typical), max_speed * np.diff(stamps))
    jumps = np.flatnonzero(step > limit) + 1
    if jumps.size == 0:
        return frames, []
    fixed = odom.copy()
    for k in jumps.tolist():
        # hold the pose over the jump: every later pose keeps its motion relative to scan k
        rel = geometry.between(odom[k], odom[k:])
        fixed[k:] = geometry.compose(fixed[k - 1], rel)
        odom = odom.copy()
        odom[k:] = fixed[k:]
    out = [f if i < int(jumps[0]) else Frame(f.index, f.scan, fixed[i]) for i, f in enumerate(frames)]
    return out, [(int(k), float(step[k - 1])) for k in jumps]
