"""Scan deskewing: undo the motion distortion of a sequentially measured laser scan.

A 2-D rangefinder measures its beams one after the other, so while the robot moves every beam
is taken from a different robot pose. Following Hong et al. (2010) (as the GMapping report does,
section 3.1) the
robot's body velocity ``V = (vx, vy, omega)`` (m/s, m/s, rad/s, robot frame) is assumed constant
over the scan and estimated from odometry by a backward difference
``V = log(T_{i-1}⁻¹ T_i) / dt``. The robot pose at time ``t_ref + tau`` is then
``T(t_ref + tau) = T(t_ref) ⊕ exp(tau V)``, so a point ``p`` measured at ``t_ref + tau`` (robot
frame of that instant) lies at ``exp(tau V) ⊕ p`` in the robot frame at ``t_ref``.

Backward compensation: the reference time is the LAST beam's time, so every ``tau <= 0`` and
the compensated scan is available as soon as its last beam arrives (no one-cycle latency).

Time conventions. ``LaserScan.time_offsets`` are seconds relative to ``LaserScan.stamp``. A scan
without them gets evenly spread offsets over ``scan_duration`` (seconds from the first to the
last beam, beams measured in index order), and the caller says what its stamp refers to:

* ``reference="first"``: the stamp is the FIRST beam's time (ROS ``sensor_msgs/LaserScan``:
  ``header.stamp`` is the first ray, offsets ``i * time_increment >= 0``);
* ``reference="last"``: the stamp is the LAST beam's time (CARMEN logs stamp scans about at
  the end of the sweep), offsets ``<= 0``.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from slam2d import geometry
from slam2d.types import LaserScan

FloatArray = NDArray[np.float64]

__all__ = ["beam_times", "body_velocity", "deskew_points", "deskew_scan", "deskew_scan_with_twist"]

StampReference = Literal["first", "last"]


def beam_times(
    scan: LaserScan, scan_duration: float | None = None, reference: StampReference = "first"
) -> FloatArray:
    """Per-beam time offsets ``(N,)`` in seconds relative to ``scan.stamp``.

    Args:
        scan: the scan; its own ``time_offsets`` are returned (as float64) when present.
        scan_duration: seconds from the first to the last beam, used only when the scan has no
            ``time_offsets``; beams are spread evenly in index order.
        reference: what ``scan.stamp`` is the time of when offsets are synthesised: ``"first"``
            (ROS: offsets ``j * dt_s`` in ``[0, scan_duration]``) or ``"last"`` (CARMEN: offsets
            ``(j - (N - 1)) * dt_s`` in ``[-scan_duration, 0]``), ``dt_s = scan_duration / (N - 1)``.

    Raises:
        ValueError: no ``time_offsets`` and no (finite, non-negative) ``scan_duration``, a
            ``time_offsets`` array of the wrong shape, or an unknown ``reference``.
    """
    n = len(scan)
    if scan.time_offsets is not None:
        t = np.asarray(scan.time_offsets, dtype=np.float64).reshape(-1)
        if t.shape != (n,):
            raise ValueError(f"time_offsets has shape {t.shape}, expected ({n},)")
        return t
    if scan_duration is None or not np.isfinite(scan_duration) or scan_duration < 0.0:
        raise ValueError(f"scan has no time_offsets and scan_duration is {scan_duration!r}")
    if reference not in ("first", "last"):
        raise ValueError(f"reference must be 'first' or 'last', got {reference!r}")
    if n <= 1:
        return np.zeros(n)
    dt_s = float(scan_duration) / (n - 1)
    j = np.arange(n, dtype=np.float64)
    return j * dt_s if reference == "first" else (j - (n - 1)) * dt_s


def body_velocity(odom_prev: ArrayLike, odom_cur: ArrayLike, dt: float) -> FloatArray:
    """Constant body twist ``(vx, vy, omega)`` (m/s, m/s, rad/s; robot frame) from two odometry poses.

    Backward difference on SE(2): ``V = log(T_prev⁻¹ ⊕ T_cur) / dt`` with ``T_prev``, ``T_cur``
    the ``T_odom_robot`` poses ``(3,)`` taken ``dt`` seconds apart (``T_cur`` the later one).
    Exact for motion at a constant body twist (a circular arc), including large turns < pi.
    """
    if not (np.isfinite(dt) and dt > 0.0):
        raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
    return geometry.log_map(geometry.between(odom_prev, odom_cur)) / float(dt)


def deskew_points(points_robot: ArrayLike, times: ArrayLike, twist: ArrayLike) -> FloatArray:
    """Express points measured at different times in the robot frame at the reference time ``t_ref``.

    Args:
        points_robot: ``(N, 2)`` points (m); point ``j`` in the robot frame at ``t_ref + times[j]``.
        times: ``(N,)`` seconds relative to ``t_ref`` (``<= 0`` for backward compensation to
            the last beam).
        twist: ``(3,)`` constant body twist ``(vx, vy, omega)`` (m/s, rad/s; robot frame).

    Returns:
        ``(N, 2)`` points ``exp(times[j] * twist) ⊕ p_j`` in the robot frame at ``t_ref`` (m).
    """
    p = np.asarray(points_robot, dtype=np.float64).reshape(-1, 2)
    t = np.asarray(times, dtype=np.float64).reshape(-1)
    if t.shape[0] != p.shape[0]:
        raise ValueError(f"{p.shape[0]} points but {t.shape[0]} times")
    v = np.asarray(twist, dtype=np.float64).reshape(3)
    poses = geometry.exp_map(t[:, None] * v[None, :])  # (N, 3): robot at t_ref + t in frame at t_ref
    c = np.cos(poses[:, 2])
    s = np.sin(poses[:, 2])
    x = poses[:, 0] + c * p[:, 0] - s * p[:, 1]
    y = poses[:, 1] + s * p[:, 0] + c * p[:, 1]
    return np.stack([x, y], axis=-1)


def deskew_scan_with_twist(
    scan: LaserScan,
    twist: ArrayLike,
    scan_duration: float | None = None,
    *,
    reference: StampReference = "first",
) -> LaserScan:
    """Motion-compensate ``scan`` with a known robot body twist, referenced to its last beam's time.

    Valid beams are mapped laser -> robot (``T_robot_laser``), compensated with
    :func:`deskew_points` using the beam times relative to the latest beam, mapped back
    robot -> laser (the laser frame at the last beam's time) and converted to polar. Invalid
    beams keep their range and angle, so :meth:`LaserScan.valid` selects the same beams
    (indices kept); compensated ranges are clipped into ``[range_min, range_max)`` for that.

    Returns:
        A new scan with ``stamp`` = the last beam's time (s), per-beam ``ranges`` (m) and
        ``angles`` (rad, laser frame; no longer evenly spaced), ``time_offsets`` all zero.
    """
    t = beam_times(scan, scan_duration, reference)
    n = len(scan)
    t_last = float(np.max(t)) if n else 0.0
    rel = t - t_last  # <= 0: seconds before the last beam
    valid = scan.valid()
    ranges = np.array(scan.ranges, dtype=np.float64, copy=True)
    angles = np.array(scan.angles, dtype=np.float64, copy=True)
    if np.any(valid):
        pts_robot = scan.points_robot(valid)
        comp = deskew_points(pts_robot, rel[valid], twist)
        pts_laser = geometry.transform_points(geometry.inverse(scan.T_robot_laser), comp)
        r = np.hypot(pts_laser[:, 0], pts_laser[:, 1])
        upper = np.nextafter(scan.range_max, -np.inf)
        ranges[valid] = np.clip(r, scan.range_min, upper)
        angles[valid] = np.arctan2(pts_laser[:, 1], pts_laser[:, 0])
    return replace(
        scan,
        stamp=float(scan.stamp) + t_last,
        ranges=ranges,
        angles=angles,
        time_offsets=np.zeros(n),
    )


def deskew_scan(
    scan: LaserScan,
    odom_prev: ArrayLike,
    odom_cur: ArrayLike,
    dt_odom: float,
    scan_duration: float | None = None,
    *,
    reference: StampReference = "first",
) -> LaserScan:
    """Motion-compensate ``scan`` with the body twist estimated from two odometry poses.

    Args:
        scan: the raw scan.
        odom_prev, odom_cur: ``(3,)`` ``T_odom_robot`` poses ``dt_odom`` seconds apart around the
            scan (typically the previous scan's and this scan's odometry); see :func:`body_velocity`.
        dt_odom: seconds between the two odometry poses.
        scan_duration: seconds from the first to the last beam when the scan has no ``time_offsets``.
        reference: what ``scan.stamp`` refers to when offsets are synthesised (see :func:`beam_times`).

    Returns:
        See :func:`deskew_scan_with_twist`: stamped at the last beam's time, zero offsets.
    """
    twist = body_velocity(odom_prev, odom_cur, dt_odom)
    return deskew_scan_with_twist(scan, twist, scan_duration, reference=reference)
