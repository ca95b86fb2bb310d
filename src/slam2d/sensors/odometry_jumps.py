"""Odometry that jumps further than the robot could have driven: found, reported, held.

A log whose odometry pose leaps by a kilometre between two scans (a reset, a corrupt message, a
wrapped counter) would stretch every map over that distance. A step is a jump when it is longer
than ``min_jump`` m, than ``steps`` times the log's median step, and than ``max_speed`` m/s
over the time between the two scans; the odometry is then held across it (that step becomes
no motion, every later pose is moved by the same rigid correction) and the scan matching takes
the real motion from the scans. The reader says so in a note naming the scan.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from slam2d import geometry
from slam2d.types import Frame

FloatArray = NDArray[np.float64]

__all__ = ["JumpHolder", "hold_jumps", "median_step"]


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


class JumpHolder:
    """:func:`hold_jumps` one frame at a time, with the same results bit for bit.

    A step can only be a jump when it is longer than ``min_jump`` and than ``max_speed`` over
    its time step; only then is the log's median step needed, and ``median()`` is called (once)
    to get it: the median of the moving steps of the whole log's *unheld* odometry, which the
    caller computes (for a stream: by reading the log's odometry once more). Every held jump
    adds one rigid correction, applied to every later frame in order as :func:`hold_jumps`
    applies them. ``jumps`` lists ``(scan index, length m)`` of the jumps so far.
    """

    def __init__(
        self,
        median: Callable[[], float],
        max_speed: float = 30.0,
        min_jump: float = 1.0,
        steps: float = 25.0,
    ) -> None:
        self._median = median
        self._typical: float | None = None
        self.max_speed, self.min_jump, self.steps = max_speed, min_jump, steps
        self.jumps: list[tuple[int, float]] = []
        self._prev: tuple[float, FloatArray] | None = None  # (stamp s, unheld odometry) of the last frame
        self._last_out: FloatArray | None = None  # the last frame's held odometry
        self._levels: list[tuple[FloatArray, FloatArray]] = []  # (held pose before, pose at) per jump
        self._n = 0  # frames pushed

    def push(self, frame: Frame) -> Frame:
        """``frame`` with its odometry held across the jumps so far (the same object when there
        was none yet)."""
        odom = np.asarray(frame.odom, dtype=np.float64)
        if self._prev is not None and self._is_jump(frame.stamp, odom):
            assert self._last_out is not None
            self._levels.append((self._last_out, self._apply(odom)))
        self._prev = (frame.stamp, odom)
        self._n += 1
        if not self._levels:
            self._last_out = odom
            return frame
        held = self._apply(odom)
        self._last_out = held
        return Frame(frame.index, frame.scan, held)

    def _is_jump(self, stamp: float, odom: FloatArray) -> bool:
        assert self._prev is not None
        t0, o0 = self._prev
        step = float(np.hypot(odom[0] - o0[0], odom[1] - o0[1]))
        speed_limit = float(self.max_speed * (stamp - t0))
        if not step > max(self.min_jump, speed_limit):
            return False
        if self._typical is None:
            self._typical = float(self._median())
        if not step > max(max(self.min_jump, self.steps * self._typical), speed_limit):
            return False
        self.jumps.append((self._n, step))
        return True

    def _apply(self, odom: FloatArray) -> FloatArray:
        """``odom`` through every correction so far, as :func:`hold_jumps` composes them."""
        p = odom[None, :]
        for before, at in self._levels:
            p = geometry.compose(before, geometry.between(at, p))
        return p[0]


def median_step(odom: FloatArray) -> float:
    """Median length (m) of the moving steps of odometry poses ``(K, 3)`` (0 when none moves),
    as :func:`hold_jumps` takes it."""
    step = np.hypot(*np.diff(np.asarray(odom, dtype=np.float64)[:, :2], axis=0).T)
    moving = step[step > 0]
    return float(np.median(moving)) if moving.size else 0.0
