"""The common face of every estimator: ``update(frame) -> Estimate``, ``snapshot()`` and ``result()``.

The registry of estimators by name is :mod:`slam2d.estimators`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from slam2d.config import GridConfig
from slam2d.errors import EstimatorError
from slam2d.maps.occupancy import OccupancyGrid
from slam2d.maps.tsdf import TsdfGrid
from slam2d.types import Frame, Trajectory

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Estimate:
    """The estimator's belief after one frame.

    Attributes:
        stamp: the frame's time in seconds.
        pose: ``(3,)`` robot base pose ``(x, y, theta)`` in the map frame (m, rad): the current
            best estimate (a filter's best particle, the graph's tracked pose).
        n_eff: effective number of particles after the frame (NaN for estimators without particles).
        matched: True when this frame's scan corrected the pose (a scan match or a filter update
            used it); False when the pose is the motion prediction alone (a frame between a
            filter's selective updates, a scan buffered into a multiscan, a failed match).
        score: the scan match's score where the estimator has one (NaN otherwise).
    """

    stamp: float
    pose: NDArray[np.float64]
    n_eff: float = float("nan")
    matched: bool = False
    score: float = float("nan")


@dataclass
class SlamResult:
    """Outcome of a run: one pose per processed scan, the map, and run statistics (and, with
    ``maps.map_type: tsdf``, the TSDF built from the trajectory)."""

    trajectory: Trajectory
    grid: OccupancyGrid
    stats: dict[str, Any] = field(default_factory=dict)
    tsdf: TsdfGrid | None = None


class Estimator(Protocol):
    """What every estimator offers (see docs/adding_an_estimator.md)."""

    def update(self, frame: Frame) -> Estimate:
        """Consume the next frame (frames arrive in time order) and return the belief after it."""
        ...

    def snapshot(self) -> SlamResult:
        """The result so far, for checkpoints during a run: may be cheaper than :meth:`result`
        (no final optimisation) and must not change the run."""
        ...

    def result(self) -> SlamResult:
        """The final result: trajectory (one pose per processed scan), map and statistics."""
        ...


MIN_MATCH_POINTS = 10
"""Fewest scan points a scan match (ICP, hill climbing, a correlative search) is run with: fewer
constrain a 2D pose too weakly, and the pose is predicted instead."""

NO_USABLE_SCAN = (
    "no scan had a usable beam, so there is nothing to map (are the ranges all NaN, 0 or max range?)"
)


def skipped_scan(frame: Frame) -> Estimate:
    """The estimate for a scan skipped before the map starts (it had no usable beam): the frame's
    odometry pose, not matched. Such scans get no trajectory pose; ``skipped_scans`` counts them."""
    return Estimate(frame.stamp, np.asarray(frame.odom, dtype=np.float64).copy(), float("nan"), False)


def no_scans_error(skipped: int) -> EstimatorError:
    """The error of a result asked for before any scan was processed."""
    return EstimatorError(f"{NO_USABLE_SCAN} ({skipped} skipped)" if skipped else "no scans were processed")


class ScanLog:
    """The processed scans an estimator keeps to render its final map at its final poses.

    ``stamps`` holds each processed scan's stamp (s); ``beams`` its beam end points ``(M, 2)`` in
    the laser frame, their hit mask ``(M,)`` (False: a max-range ray that only clears cells) and
    the mounting pose ``T_robot_laser`` ``(3,)``.
    """

    def __init__(self) -> None:
        self.stamps: list[float] = []
        self.beams: list[tuple[FloatArray, NDArray[np.bool_], FloatArray]] = []

    def __len__(self) -> int:
        return len(self.stamps)

    def trajectory(self, poses: FloatArray) -> Trajectory:
        """The trajectory of ``poses`` ``(K, 3)``, one per logged stamp."""
        return Trajectory(np.asarray(self.stamps, dtype=np.float64), poses)

    def render(self, cfg: GridConfig, poses: FloatArray, skip_empty: bool = True) -> OccupancyGrid:
        """The log-odds grid of every logged scan integrated at ``poses`` ``(K, 3)`` (map frame),
        centred on the first pose. ``skip_empty=False`` also integrates scans without beams (they
        still extend the grid to the robot's position)."""
        first = (float(poses[0, 0]), float(poses[0, 1])) if len(poses) else (0.0, 0.0)
        grid = OccupancyGrid(cfg, center=first)
        for pose, (pts, mask, T_rl) in zip(poses, self.beams, strict=True):
            if pts.shape[0] or not skip_empty:
                grid.integrate_scan(pose, T_rl, pts, mask)
        return grid
