"""ROS bags read as a stream of frames (``rosbags`` yields messages in bag-time order).

Two passes, neither holding more than a message and a small window of scans:

1. a first pass over the scan and odometry topics reads only the message headers (stamps and
   frame ids, straight from the serialised bytes; the first Odometry message is deserialised
   for the base frame), to check that the header stamps are in time order and to learn the
   laser frames; the laser mountings are then resolved from ``/tf_static`` (or ``/tf``) as
   :func:`slam2d.io.rosbag.read_rosbag` resolves them;
2. the stream deserialises scans and odometry as they come; the odometry is filtered (repeated
   stamps, spikes) and interpolated at the scan stamps over a small window
   (:mod:`slam2d.sensors.stream_sync`).

Frames and notes are :func:`~slam2d.io.rosbag.read_rosbag`'s, bit for bit. Bags whose scan or
odometry header stamps are out of time order (a global re-sort) and bags with ``Imu``,
``Image`` or ``CameraInfo`` messages (gyro fusion over the whole track, camera frames) are read
whole by :func:`~slam2d.io.rosbag.read_rosbag`.
"""

from __future__ import annotations

import os
import struct
from collections.abc import Iterator
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from slam2d.errors import InputError
from slam2d.io import rosbag as rb
from slam2d.io.rosbag_sensors import SENSOR_TYPES
from slam2d.io.source import Source, whole
from slam2d.sensors.stream_sync import OdometryWindow, TrackFilter
from slam2d.types import FloatArray, Frame


def _header(raw: bytes, ros2: bool) -> tuple[float, str] | None:
    """``(stamp s, frame id)`` of a serialised message that starts with a ``std_msgs/Header``,
    read from the bytes: ROS 1 (``seq``, then the stamp at byte 4) or little-endian CDR (4
    bytes of encapsulation, then the stamp); None when the bytes do not say."""
    if ros2 and raw[1:2] != b"\x01":
        return None
    sec, nsec, n = struct.unpack_from("<iII" if ros2 else "<III", raw, 4)
    frame = raw[16 : 16 + n].rstrip(b"\x00").decode("utf-8", errors="replace")
    return float(sec) + float(nsec) * 1e-9, frame


@dataclass
class _Pass1:
    """What the first pass learns: scan count and laser frames, whether the scan and odometry
    header stamps are in time order, the first Odometry message."""

    n_scans: int = 0
    frames: set[str] = field(default_factory=set)
    in_order: bool = True
    first_odom: Any = None


def _first_pass(reader: Any, stopic: str, otopic: str) -> _Pass1:
    out = _Pass1()
    top = {stopic: -np.inf, otopic: -np.inf}
    conns = [c for c in reader.connections if c.topic in (stopic, otopic)]
    for conn, _, raw in reader.messages(connections=conns):
        is_scan = conn.topic == stopic
        head = _header(raw, reader.is2)
        if head is None or (not is_scan and out.first_odom is None):
            m = reader.deserialize(raw, conn.msgtype)
            head = (rb._stamp(m.header), rb._frame(m.header.frame_id))
            if not is_scan and out.first_odom is None:
                out.first_odom = m
        stamp, frame = head
        out.in_order = out.in_order and stamp >= top[conn.topic]
        top[conn.topic] = max(top[conn.topic], stamp)
        if is_scan:
            out.n_scans += 1
            out.frames.add(rb._frame(frame))
    return out


@dataclass
class _BeamCounts:
    """The scans whose ``ranges`` length differs from what their angle fields announce."""

    short: int = 0
    fewer: int = 0
    first: tuple[int, int] | None = None

    def add(self, m: Any) -> None:
        n = len(m.ranges)
        announced = rb._announced_beams(m)
        if announced is not None and abs(announced - n) > 1:
            self.short += 1
            self.fewer += int(n < announced)
            self.first = self.first or (n, announced)

    def notes(self) -> list[str]:
        if self.first is None:
            return []
        n0, a0 = self.first
        return [
            f"{self.short} scans hold a different number of ranges than angle_min..angle_max / "
            f"angle_increment announce ({self.fewer} fewer; first: {n0} for {a0}): read as len(ranges) "
            "beams at angle_min + i * angle_increment"
        ]


@dataclass
class _Stream:
    """Pass 2's state."""

    stopic: str
    otopic: str
    mounts: dict[str, tuple[FloatArray, bool]]
    track: TrackFilter
    window: OdometryWindow[Any] = field(default_factory=OdometryWindow)
    beams: _BeamCounts = field(default_factory=_BeamCounts)


def _messages(reader: Any, st: _Stream) -> Iterator[Frame]:
    """Pass 2: frames of the scan topic with the odometry at their stamps."""
    conns = [c for c in reader.connections if c.topic in (st.stopic, st.otopic)]
    index = 0
    for conn, _, raw in reader.messages(connections=conns):
        m = reader.deserialize(raw, conn.msgtype)
        if conn.topic == st.stopic:
            st.beams.add(m)
            ready = st.window.add_scan(m, rb._stamp(m.header))
        else:
            p = m.pose.pose
            pose = np.array([p.position.x, p.position.y, rb._yaw(p.orientation)], dtype=np.float64)
            ready = st.window.add_samples(st.track.push(rb._stamp(m.header), pose))
        for msg, odom in ready:
            yield _frame(index, msg, odom, st)
            index += 1
    ready = st.window.add_samples(st.track.finish()) + st.window.finish()
    for msg, odom in ready:
        yield _frame(index, msg, odom, st)
        index += 1


def _frame(index: int, m: Any, odom: FloatArray, st: _Stream) -> Frame:
    mount, flipped = st.mounts[rb._frame(m.header.frame_id)]
    return rb._scan_frame(index, m, rb._stamp(m.header), odom, mount, flipped)


def open_rosbag(
    path: str | os.PathLike[str],
    scan_topic: str | None = None,
    odom_topic: str | None = None,
    keep_track: bool = False,
) -> Source:
    """A ROS 1 ``.bag`` or ROS 2 bag as a :class:`Source` of frames (see the module docstring):
    the frames, odometry track (with ``keep_track``) and notes of
    :func:`slam2d.io.rosbag.read_rosbag`."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    p = Path(path)
    if not p.exists():
        raise InputError(p, "file not found")
    stack = ExitStack()
    try:
        with rb.bag_errors(p):
            reader = stack.enter_context(
                AnyReader(rb._bag_paths(p), default_typestore=get_typestore(Stores.ROS2_HUMBLE))
            )
            src = _open(reader, p, scan_topic, odom_topic, keep_track)
    except BaseException:
        stack.close()
        raise
    if src is None:
        stack.close()
        return whole(rb.read_rosbag(p, scan_topic=scan_topic, odom_topic=odom_topic))
    src.close = stack.close
    return src


def _open(reader: Any, p: Path, scan_topic: str | None, odom_topic: str | None, keep: bool) -> Source | None:
    """The stream's :class:`Source` of an open bag, or None when it must be read whole."""
    notes: list[str] = []
    counts, other = rb._count_topics(reader)
    stopic = rb._pick_topic(p, "LaserScan", counts[rb.SCAN_TYPE], scan_topic, notes)
    otopic = rb._pick_topic(p, "Odometry", counts[rb.ODOM_TYPE], odom_topic, notes)
    if stopic is None:
        raise InputError(p, "no sensor_msgs/LaserScan topic in bag")
    if otopic is None:
        raise InputError(p, "no odometry: no nav_msgs/Odometry topic in bag")
    if any(c.msgtype in SENSOR_TYPES and c.msgcount > 0 for c in reader.connections):
        return None
    first = _first_pass(reader, stopic, otopic)
    if first.n_scans == 0:
        raise InputError(p, f"scan topic {stopic} has no messages")
    if first.first_odom is None:
        raise InputError(p, f"no odometry: odometry topic {otopic} has no messages")
    if not first.in_order:
        return None
    base = rb._frame(first.first_odom.child_frame_id)
    odom_edge = (rb._frame(first.first_odom.header.frame_id), base)
    mount_notes: list[str] = []
    mounts = {lf: rb._mount(reader, base, lf, odom_edge, mount_notes) for lf in sorted(first.frames)}
    st = _Stream(stopic, otopic, mounts, TrackFilter(keep=keep))
    for t in SENSOR_TYPES:
        other.pop(t, None)
    return Source(
        frames=_guarded(p, _messages(reader, st)),
        notes=lambda: notes + st.track.notes() + st.window.notes() + mount_notes + st.beams.notes(),
        unknown=other,
        count=first.n_scans,
        odometry=st.track.track if keep else lambda: None,
    )


def _guarded(p: Path, frames: Iterator[Frame]) -> Iterator[Frame]:
    """``frames`` with the bag library's errors as :class:`InputError` naming the bag."""
    with rb.bag_errors(p):
        yield from frames
