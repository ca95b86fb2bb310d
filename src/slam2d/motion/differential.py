"""Differential-drive odometry from wheel encoders and a gyro or fibre-optic gyro (the stereo
particle-filter report, eq. 3).

The stereo report integrates
``x_{t+1} = x_t + tau * (v_t cos(theta_t), v_t sin(theta_t), omega_t)`` with
the linear velocity ``v`` from the encoders and the yaw rate ``omega`` from the FOG. Here each
encoder interval moves ``ds = (ds_left + ds_right) / 2`` metres along the *midpoint* heading
``theta_t + dtheta / 2`` (:func:`dead_reckon`; exact for a constant-curvature step and second
order otherwise, where the Euler form of eq. 3 is first order). ``dtheta`` comes from:

* the gyro: yaw rate (rad/s) at its own rate, bias-corrected and integrated by the trapezoid
  rule to a heading track, which is interpolated at the encoder stamps (:func:`gyro_heading`);
* a FOG that reports angle increments (rad) per sample: their cumulative sum (:func:`fog_heading`);
* or, without either, the wheels: ``(ds_right - ds_left) / wheel_base``.

Gyro bias: whenever the wheels stand still for at least :data:`STILL_MIN_S` seconds (no encoder
tick changes), the mean gyro rate over that span is a bias measurement; the bias used at any
time is interpolated between those measurements (:func:`standstill_bias`). Without standstill the
bias is taken as zero.

Units: metres, radians, seconds; ticks are cumulative counts (wraparound already removed).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.integrate import cumulative_trapezoid

from slam2d import geometry
from slam2d.types import OdometryTrack

FloatArray = NDArray[np.float64]

__all__ = [
    "STILL_MIN_S",
    "WheelGeometry",
    "dead_reckon",
    "differential_odometry",
    "fog_heading",
    "gyro_heading",
    "replace_heading",
    "standstill_bias",
    "standstill_spans",
    "still_spans",
]

STILL_MIN_S = 0.5
"""Shortest wheel standstill (s) that counts as a gyro bias measurement."""


@dataclass(frozen=True)
class WheelGeometry:
    """Encoder and wheel geometry of a differential-drive robot.

    Attributes:
        ticks_per_rev: encoder ticks per wheel revolution.
        left_radius, right_radius: wheel radii in metres.
        wheel_base: distance between the wheels' contact points in metres (twice the half axle).
    """

    ticks_per_rev: float
    left_radius: float
    right_radius: float
    wheel_base: float

    def distances(self, left_ticks: ArrayLike, right_ticks: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Distances ``(K-1,)`` (m) each wheel rolled between consecutive cumulative tick counts ``(K,)``."""
        per_tick = 2.0 * np.pi / self.ticks_per_rev
        dl = np.diff(np.asarray(left_ticks, dtype=np.float64)) * (per_tick * self.left_radius)
        dr = np.diff(np.asarray(right_ticks, dtype=np.float64)) * (per_tick * self.right_radius)
        return dl, dr


def dead_reckon(ds: ArrayLike, dtheta: ArrayLike, start: ArrayLike = (0.0, 0.0, 0.0)) -> FloatArray:
    """Poses ``(K+1, 3)`` from step lengths ``ds`` ``(K,)`` (m) and turns ``dtheta`` ``(K,)`` (rad).

    Each step moves ``ds`` along the midpoint heading and turns ``dtheta`` (counter-clockwise
    positive); the first pose is ``start``. Headings are wrapped to [-pi, pi).
    """
    d = np.asarray(ds, dtype=np.float64).reshape(-1)
    dth = np.asarray(dtheta, dtype=np.float64).reshape(-1)
    s = np.asarray(start, dtype=np.float64).reshape(3)
    th = np.concatenate([[0.0], np.cumsum(dth)])
    mid = s[2] + th[:-1] + 0.5 * dth
    x = s[0] + np.concatenate([[0.0], np.cumsum(d * np.cos(mid))])
    y = s[1] + np.concatenate([[0.0], np.cumsum(d * np.sin(mid))])
    return np.stack([x, y, np.arctan2(np.sin(s[2] + th), np.cos(s[2] + th))], axis=-1)


def standstill_spans(
    stamps: ArrayLike, left_ticks: ArrayLike, right_ticks: ArrayLike, min_s: float = STILL_MIN_S
) -> list[tuple[float, float]]:
    """Time spans ``(t_start, t_end)`` (s) of at least ``min_s`` s in which no wheel tick changed."""
    moving = (np.diff(np.asarray(left_ticks)) != 0) | (np.diff(np.asarray(right_ticks)) != 0)
    return still_spans(stamps, moving, min_s)


def still_spans(
    stamps: ArrayLike, moving: ArrayLike, min_s: float = STILL_MIN_S
) -> list[tuple[float, float]]:
    """Spans ``(t_start, t_end)`` (s) of at least ``min_s`` s over which ``moving`` ``(K-1,)`` (one flag
    per interval between consecutive ``stamps`` ``(K,)``) stays False."""
    t = np.asarray(stamps, dtype=np.float64).reshape(-1)
    moving = np.asarray(moving, dtype=bool).reshape(-1)
    if t.shape[0] < 2:
        return []
    # sample i..i+1 is still when not moving[i]; group runs of still intervals
    still = np.concatenate([[False], ~moving, [False]])
    edges = np.flatnonzero(np.diff(still.astype(np.int8)))
    spans = []
    for a, b in zip(edges[::2], edges[1::2], strict=True):
        t0, t1 = float(t[a]), float(t[b])
        if t1 - t0 >= min_s:
            spans.append((t0, t1))
    return spans


def standstill_bias(
    gyro_t: ArrayLike, rate: ArrayLike, spans: list[tuple[float, float]]
) -> tuple[FloatArray, FloatArray]:
    """Bias measurements of a gyro: mid-times ``(M,)`` (s) and mean rates ``(M,)`` (rad/s) over ``spans``.

    Spans holding fewer than 10 gyro samples are skipped; ``M`` may be 0.
    """
    t = np.asarray(gyro_t, dtype=np.float64).reshape(-1)
    w = np.asarray(rate, dtype=np.float64).reshape(-1)
    times, biases = [], []
    for t0, t1 in spans:
        m = (t >= t0) & (t <= t1)
        if np.count_nonzero(m) >= 10:
            times.append(0.5 * (t0 + t1))
            biases.append(float(np.mean(w[m])))
    return np.asarray(times, dtype=np.float64), np.asarray(biases, dtype=np.float64)


def gyro_heading(
    gyro_t: ArrayLike, rate: ArrayLike, stamps: ArrayLike, bias_t: ArrayLike = (), bias: ArrayLike = ()
) -> FloatArray:
    """Heading change (rad, unwrapped, 0 at the first gyro sample) at ``stamps`` from yaw rates.

    ``rate`` ``(G,)`` rad/s at ``gyro_t`` ``(G,)`` s; the bias (rad/s) is interpolated over
    ``bias_t``/``bias`` (held constant beyond them; zero if none), subtracted, and the rate is
    integrated with the trapezoid rule. Stamps outside the gyro span get the end headings.
    """
    t = np.asarray(gyro_t, dtype=np.float64).reshape(-1)
    w = np.asarray(rate, dtype=np.float64).reshape(-1)
    bt = np.asarray(bias_t, dtype=np.float64).reshape(-1)
    bv = np.asarray(bias, dtype=np.float64).reshape(-1)
    b = np.interp(t, bt, bv) if bt.shape[0] else np.zeros_like(t)
    heading = cumulative_trapezoid(w - b, t, initial=0.0)
    return np.asarray(np.interp(np.asarray(stamps, dtype=np.float64), t, heading), dtype=np.float64)


def fog_heading(fog_t: ArrayLike, dyaw: ArrayLike, stamps: ArrayLike) -> FloatArray:
    """Heading change (rad, 0 at the first FOG sample) at ``stamps`` from per-sample angle increments.

    ``dyaw[i]`` is the rotation between samples ``i - 1`` and ``i`` (``dyaw[0]`` is ignored).
    """
    t = np.asarray(fog_t, dtype=np.float64).reshape(-1)
    d = np.asarray(dyaw, dtype=np.float64).reshape(-1).copy()
    d[0] = 0.0
    return np.asarray(np.interp(np.asarray(stamps, dtype=np.float64), t, np.cumsum(d)), dtype=np.float64)


def replace_heading(track: OdometryTrack, heading: ArrayLike) -> OdometryTrack:
    """Odometry with its turns replaced by a gyro heading ``(K,)`` (rad, unwrapped) at the track's stamps.

    Each step keeps the odometry's translation in the robot frame of the step's start and turns by
    the gyro's heading change, so the path bends as the gyro says (the usual wheel + gyro fusion
    when only poses, not ticks, are logged). Starts at the track's first pose.
    """
    p = track.poses
    h = np.asarray(heading, dtype=np.float64).reshape(-1)
    if p.shape[0] < 2:
        return track
    inc = geometry.between(p[:-1], p[1:])
    theta = p[0, 2] + (h - h[0])
    c, s = np.cos(theta[:-1]), np.sin(theta[:-1])
    dx = c * inc[:, 0] - s * inc[:, 1]
    dy = s * inc[:, 0] + c * inc[:, 1]
    x = p[0, 0] + np.concatenate([[0.0], np.cumsum(dx)])
    y = p[0, 1] + np.concatenate([[0.0], np.cumsum(dy)])
    return OdometryTrack(track.stamps, np.stack([x, y, geometry.wrap_angle(theta)], axis=1))


def differential_odometry(
    stamps: ArrayLike,
    left_ticks: ArrayLike,
    right_ticks: ArrayLike,
    wheels: WheelGeometry,
    heading: ArrayLike | None = None,
) -> OdometryTrack:
    """Odometry track ``T_odom_robot`` at the encoder ``stamps`` ``(K,)`` (strictly increasing).

    ``heading`` ``(K,)`` (rad, unwrapped) is the gyro/FOG heading at the encoder stamps
    (:func:`gyro_heading`, :func:`fog_heading`); without it the wheels give the turn. The track
    starts at ``(0, 0, 0)``.
    """
    t = np.asarray(stamps, dtype=np.float64).reshape(-1)
    dl, dr = wheels.distances(left_ticks, right_ticks)
    ds = 0.5 * (dl + dr)
    if heading is None:
        dth = (dr - dl) / wheels.wheel_base
    else:
        dth = np.diff(np.asarray(heading, dtype=np.float64).reshape(-1))
    poses = dead_reckon(ds, dth)
    poses[:, 2] = geometry.wrap_angle(poses[:, 2])
    return OdometryTrack(stamps=t, poses=poses)
