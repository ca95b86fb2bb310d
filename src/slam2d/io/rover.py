"""Reader for the BreezySLAM rover log format (``breezy-exp2.dat``).

One line per scan, whitespace separated: timestamp (µs), an unused field, left and right wheel
ticks, 20 further fields, then 682 ranges in mm from a Hokuyo URG-04LX (240° field of view
centred on the front, 0 = no return, stored here as ``inf``). Lines may carry one extra trailing
field, which is ignored (BreezySLAM's own loader drops the last token too).

Odometry is integrated from the wheel ticks (differential drive, midpoint heading) starting at
``(0, 0, 0)`` at the first scan: wheel angle [deg] = ticks * 180 / 2000, wheel radius 0.077 m,
half axle 0.165 m. The laser is mounted ``T_robot_laser = (0.145, 0, 0)`` m. No tick wraparound
occurs in the data, so none is handled.
"""

from __future__ import annotations

import itertools
import math
import os
from collections.abc import Iterator

import numpy as np

from slam2d.errors import InputError
from slam2d.io.carmen import parse_numbers
from slam2d.io.carmen_stream import text_lines
from slam2d.io.source import Source, whole
from slam2d.motion.differential import WheelGeometry, dead_reckon
from slam2d.sensors import sync
from slam2d.sensors.stream_sync import TrackFilter
from slam2d.types import FloatArray, Frame, LaserScan, Log, OdometryTrack

N_HEADER = 24
N_BEAMS = 682
FOV = np.deg2rad(240.0)
RANGE_MIN = 0.02
RANGE_MAX = 4.0
T_ROBOT_LASER = (0.145, 0.0, 0.0)
WHEEL_RADIUS = 0.077
HALF_AXLE = 0.165
# The data README gives "wheel angle in degrees = ticks * 180 / 2000" together with BreezySLAM's
# formulas, which move r * (angle_l + angle_r) and turn (r / half_axle) * (angle_r - angle_l):
# twice the textbook differential drive. Both together mean 2000 ticks per wheel revolution, the
# constant used here; scan matching agrees (PF SLAM on breezy-exp2.dat drives 43.8 m, the
# 180-degree reading would give 22.3 m of odometry).
TICKS_PER_TURN = 2000.0


ROVER_WHEELS = WheelGeometry(TICKS_PER_TURN, WHEEL_RADIUS, WHEEL_RADIUS, 2.0 * HALF_AXLE)


def wheel_odometry(left_ticks: FloatArray, right_ticks: FloatArray) -> FloatArray:
    """Integrate differential-drive odometry ``(K, 3)`` from cumulative wheel ticks ``(K,)``.

    The first pose is ``(0, 0, 0)``; each step moves ``(dl + dr) / 2`` along the midpoint heading
    and turns ``(dr - dl) / (2 * HALF_AXLE)`` rad (counter-clockwise positive), as
    :func:`slam2d.motion.differential.dead_reckon`.
    """
    dl, dr = ROVER_WHEELS.distances(left_ticks, right_ticks)
    return dead_reckon(0.5 * (dl + dr), (dr - dl) / ROVER_WHEELS.wheel_base)


def _scan(stamp: float, ranges: FloatArray, angles: FloatArray) -> LaserScan:
    """One rover scan: ``ranges`` (m, copied) at ``angles`` (rad, copied), stamp in seconds."""
    return LaserScan(
        stamp=stamp,
        ranges=ranges.copy(),
        angles=angles.copy(),
        range_min=RANGE_MIN,
        range_max=RANGE_MAX,
        T_robot_laser=np.array(T_ROBOT_LASER),
    )


def read_rover(path: str | os.PathLike[str]) -> Log:
    """Read a rover ``.dat`` log: ranges in metres, stamps in seconds, odometry from wheel ticks."""
    spath = str(path)
    rows = [row for _, row in _rows(spath, path)]
    if not rows:
        raise InputError(spath, "empty file: no scans")
    data = np.array(rows)
    notes: list[str] = []
    order, note = sync.check_monotonic(data[:, 0], spath, "scan lines")
    if note:
        notes.append(note)
    data = data[order]
    stamps = data[:, 0] * 1e-6
    poses = wheel_odometry(data[:, 2], data[:, 3])
    mm = data[:, N_HEADER:]
    ranges = np.where(mm == 0.0, np.inf, mm * 1e-3)
    angles = np.linspace(-FOV / 2, FOV / 2, N_BEAMS)
    track = sync.make_track(stamps, poses, spath, notes)
    frames = [
        Frame(index=i, scan=_scan(float(stamps[i]), ranges[i], angles), odom=poses[i].copy())
        for i in range(data.shape[0])
    ]
    return Log(path=spath, frames=frames, odometry=OdometryTrack(track.stamps, track.poses), notes=notes)


_BLOCK = 64
"""Rover lines parsed and dead-reckoned together (one vectorised step) while streaming."""


def _rows(spath: str, path: str | os.PathLike[str]) -> Iterator[tuple[int, FloatArray]]:
    """``(line number, row)`` of every scan line: the header fields and ranges as float64."""
    names = ["timestamp", "unused", "left_ticks", "right_ticks"] + [f"field{i}" for i in range(4, N_HEADER)]
    names += [f"range[{i}]" for i in range(N_BEAMS)]
    for lineno, raw in enumerate(text_lines(path), start=1):
        tokens = raw.split()
        if not tokens or tokens[0].startswith("#"):
            continue
        if len(tokens) not in (N_HEADER + N_BEAMS, N_HEADER + N_BEAMS + 1):
            raise InputError(
                spath,
                f"expected {N_HEADER + N_BEAMS} fields ({N_BEAMS} ranges), got {len(tokens)}",
                line=lineno,
            )
        yield lineno, parse_numbers(spath, lineno, tokens[: N_HEADER + N_BEAMS], names)


def _stamps_in_order(path: str | os.PathLike[str]) -> tuple[int, bool]:
    """Pass 1: the number of scan lines and whether their timestamps are finite and in order
    (from the first field of each line only)."""
    n, top, ok = 0, -math.inf, True
    for raw in text_lines(path):
        head = raw.split(None, 1)
        if not head or head[0].startswith("#"):
            continue
        n += 1
        try:
            t = float(head[0])
        except ValueError:
            t = math.nan
        ok = ok and math.isfinite(t) and t >= top
        top = max(top, t) if math.isfinite(t) else top
    return n, ok


class _Reckoner:
    """:func:`wheel_odometry` block by block, bit for bit: the running sums of the heading and
    of the position steps carry over from one block to the next."""

    def __init__(self) -> None:
        self.last: FloatArray | None = None  # the previous row's (left, right) ticks
        self.sums = np.zeros(3)  # heading, x and y sums so far

    def poses(self, left: FloatArray, right: FloatArray) -> FloatArray:
        """Poses ``(B, 3)`` of the block's rows (the first row of the log at ``(0, 0, 0)``)."""
        first = self.last is None
        lt = left if first else np.concatenate([[self.last[0]], left])  # type: ignore[index]
        rt = right if first else np.concatenate([[self.last[1]], right])  # type: ignore[index]
        self.last = np.array([left[-1], right[-1]])
        dl, dr = ROVER_WHEELS.distances(lt, rt)
        ds, dth = 0.5 * (dl + dr), (dr - dl) / ROVER_WHEELS.wheel_base
        th = np.cumsum(np.concatenate([[self.sums[0]], dth]))
        mid = 0.0 + th[:-1] + 0.5 * dth
        x = np.cumsum(np.concatenate([[self.sums[1]], ds * np.cos(mid)]))
        y = np.cumsum(np.concatenate([[self.sums[2]], ds * np.sin(mid)]))
        self.sums = np.array([th[-1], x[-1], y[-1]])
        keep = slice(0, None) if first else slice(1, None)
        th, x, y = th[keep], 0.0 + x[keep], 0.0 + y[keep]
        return np.stack([x, y, np.arctan2(np.sin(0.0 + th), np.cos(0.0 + th))], axis=-1)


def _frames(spath: str, path: str | os.PathLike[str], track: TrackFilter) -> Iterator[Frame]:
    """Pass 2: the frames, ``_BLOCK`` lines at a time."""
    angles = np.linspace(-FOV / 2, FOV / 2, N_BEAMS)
    reckon = _Reckoner()
    index = 0
    rows = _rows(spath, path)
    while block := [row for _, row in itertools.islice(rows, _BLOCK)]:
        data = np.array(block)
        stamps = data[:, 0] * 1e-6
        poses = reckon.poses(data[:, 2], data[:, 3])
        mm = data[:, N_HEADER:]
        ranges = np.where(mm == 0.0, np.inf, mm * 1e-3)
        for i in range(data.shape[0]):
            track.push(float(stamps[i]), poses[i])
            yield Frame(index=index, scan=_scan(float(stamps[i]), ranges[i], angles), odom=poses[i].copy())
            index += 1
    track.finish()


def open_rover(path: str | os.PathLike[str], keep_track: bool = False) -> Source:
    """A rover ``.dat`` log as a :class:`Source` of frames, read line by line: the frames, odometry
    track (with ``keep_track``) and notes of :func:`read_rover`. A first pass reads only each
    line's timestamp; a log out of time order (a global re-sort) is read whole by
    :func:`read_rover`."""
    spath = str(path)
    n, in_order = _stamps_in_order(path)
    if n == 0:
        raise InputError(spath, "empty file: no scans")
    if not in_order:
        return whole(read_rover(path))
    track = TrackFilter(keep=keep_track)
    return Source(
        frames=_frames(spath, path, track),
        notes=track.notes,
        count=n,
        odometry=track.track if keep_track else lambda: None,
    )
