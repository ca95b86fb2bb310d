"""Core data types shared by readers, estimators and writers.

Frames: the odometry frame ``odom`` (where wheel odometry integrates), the robot base frame
``robot`` and the laser frame ``laser``; ``T_robot_laser`` is the laser's mounting pose on the base.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from slam2d import geometry

FloatArray = NDArray[np.float64]


def _zeros3() -> FloatArray:
    return np.zeros(3)


@dataclass(frozen=True, eq=False)
class LaserScan:
    """One planar laser scan.

    Attributes:
        stamp: time of the scan in seconds (the time odometry is interpolated to).
        ranges: ``(N,)`` ranges in metres; invalid beams may hold NaN, inf, 0 or values beyond
            ``range_max`` and are masked by :meth:`valid`, never deleted.
        angles: ``(N,)`` beam angles in radians in the laser frame.
        range_min, range_max: valid range interval in metres.
        T_robot_laser: ``(3,)`` mounting pose of the laser in the robot base frame.
        time_offsets: optional ``(N,)`` per-beam time offsets in seconds relative to ``stamp``.
        intensities: optional ``(N,)`` remission values.
    """

    stamp: float
    ranges: FloatArray
    angles: FloatArray
    range_min: float
    range_max: float
    T_robot_laser: FloatArray = field(default_factory=_zeros3)
    time_offsets: FloatArray | None = None
    intensities: FloatArray | None = None

    def __len__(self) -> int:
        return int(self.ranges.shape[0])

    def valid(self) -> NDArray[np.bool_]:
        """``(N,)`` mask of beams with a finite return inside ``[range_min, range_max)``.

        A range of exactly 0 is never a return (sensors code no-returns as 0, NaN, inf or
        ``range_max``), even when ``range_min`` is 0."""
        r = self.ranges
        with np.errstate(invalid="ignore"):
            return np.isfinite(r) & (r >= self.range_min) & (r > 0.0) & (r < self.range_max)

    def points_laser(self, mask: NDArray[np.bool_] | None = None) -> FloatArray:
        """``(M, 2)`` end points in the laser frame for the beams selected by ``mask`` (default: valid)."""
        m = self.valid() if mask is None else mask
        r = self.ranges[m]
        a = self.angles[m]
        return np.stack([r * np.cos(a), r * np.sin(a)], axis=-1)

    def points_robot(self, mask: NDArray[np.bool_] | None = None) -> FloatArray:
        """``(M, 2)`` end points in the robot base frame."""
        return geometry.transform_points(self.T_robot_laser, self.points_laser(mask))


@dataclass(frozen=True, eq=False)
class Frame:
    """A scan with the odometry pose ``T_odom_robot`` ``(3,)`` interpolated at the scan's stamp."""

    index: int
    scan: LaserScan
    odom: FloatArray

    @property
    def stamp(self) -> float:
        return self.scan.stamp


@dataclass(frozen=True, eq=False)
class OdometryTrack:
    """Odometry poses ``T_odom_robot`` ``(K, 3)`` at strictly increasing ``stamps`` ``(K,)`` seconds."""

    stamps: FloatArray
    poses: FloatArray

    def __len__(self) -> int:
        return int(self.stamps.shape[0])


@dataclass(frozen=True, eq=False)
class Trajectory:
    """Robot base poses ``(K, 3)`` in the map/world frame at ``stamps`` ``(K,)`` seconds."""

    stamps: FloatArray
    poses: FloatArray

    def __len__(self) -> int:
        return int(self.stamps.shape[0])

    def at(self, stamps: NDArray[np.float64], tol: float = 1e-4) -> FloatArray:
        """Poses at exactly the given stamps (nearest stamp within ``tol`` s); raises KeyError if absent."""
        idx = np.searchsorted(self.stamps, stamps)
        idx = np.clip(idx, 1, len(self) - 1) if len(self) > 1 else np.zeros_like(idx)
        left = np.clip(idx - 1, 0, len(self) - 1)
        pick = np.where(np.abs(self.stamps[left] - stamps) <= np.abs(self.stamps[idx] - stamps), left, idx)
        bad = np.abs(self.stamps[pick] - stamps) > tol
        if np.any(bad):
            first = float(np.asarray(stamps)[bad][0])
            raise KeyError(f"no pose within {tol} s of stamp {first:.6f}")
        return self.poses[pick]


@dataclass(frozen=True)
class CameraIntrinsics:
    """Intrinsics a log carries (ROS CameraInfo, tabular ``camera_intrinsics``): pixels; baseline in m
    or None when the log does not give it."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    baseline: float | None = None


@dataclass(frozen=True, eq=False)
class CameraFrame:
    """One camera frame of a multi-sensor log.

    Attributes:
        stamp: capture time in seconds.
        rgb: ``(H, W, 3)`` uint8 colour image (RGB-D: registered to the depth; stereo: the left image).
        depth: optional ``(H, W)`` optical depth in metres (0 or NaN: no measurement).
        disparity: optional ``(H, W)`` stereo disparity ``u_L - u_R`` in pixels (0 or NaN: none).
        rgb_right: optional ``(H, W, 3)`` uint8 right image of a rectified stereo pair (the
            disparity is then computed by block matching where ``disparity`` is absent).
    """

    stamp: float
    rgb: NDArray[np.uint8]
    depth: NDArray[np.floating] | None = None
    disparity: NDArray[np.floating] | None = None
    rgb_right: NDArray[np.uint8] | None = None


@dataclass
class Log:
    """A whole sensor log as read from a file: frames in time order plus reader statistics.

    ``unknown`` counts message types the reader skipped; ``notes`` holds documented recoveries
    (for example lines re-sorted into time order).
    """

    path: str
    frames: list[Frame]
    odometry: OdometryTrack | None = None
    unknown: dict[str, int] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    camera_frames: list[CameraFrame] = field(default_factory=list)
    camera: CameraIntrinsics | None = None
    """Camera intrinsics the log carries (``None``: the configured ones are used)."""

    def __len__(self) -> int:
        return len(self.frames)

    def odometry_trajectory(self) -> Trajectory:
        """Odometry poses at the scan stamps, as a trajectory (the odometry-only baseline)."""
        return Trajectory(
            np.array([f.stamp for f in self.frames]),
            np.array([f.odom for f in self.frames]).reshape(-1, 3),
        )
