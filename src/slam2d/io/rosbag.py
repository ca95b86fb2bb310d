"""ROS 1 / ROS 2 bag reader (``sensor_msgs/LaserScan`` + ``nav_msgs/Odometry``) via ``rosbags``.

Stamps are header stamps in seconds (``sec + nanosec * 1e-9``); ranges in metres; beam angles
``angle_min + i * angle_increment`` rad in the scan's ``header.frame_id``. Odometry poses are
``T_odom_robot`` = (x, y, yaw of the quaternion) of the Odometry pose, interpolated at scan
stamps. ``T_robot_laser`` is the static transform chain from the odometry ``child_frame_id`` to
the scan frame, taken from ``/tf_static`` (or ``/tf`` when only there), projected to 2D.
``sensor_msgs/Imu``, ``Image`` and ``CameraInfo`` topics are read by :mod:`slam2d.io.rosbag_sensors`
(gyro-turned odometry, RGB-D camera frames, intrinsics).
"""

from __future__ import annotations

import os
import struct
from collections import deque
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from slam2d import geometry
from slam2d.errors import InputError
from slam2d.io import sync
from slam2d.io.rosbag_sensors import SENSOR_TYPES, fuse_imu, read_bag_sensors
from slam2d.types import FloatArray, Frame, LaserScan, Log

SCAN_TYPE = "sensor_msgs/msg/LaserScan"
ODOM_TYPE = "nav_msgs/msg/Odometry"
TF_TYPE = "tf2_msgs/msg/TFMessage"


def _yaw(q: Any) -> float:
    """Yaw (rad) of a ``geometry_msgs/Quaternion``."""
    return float(np.arctan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z)))


def _stamp(header: Any) -> float:
    return float(header.stamp.sec) + float(header.stamp.nanosec) * 1e-9


def _frame(name: str) -> str:
    return name.lstrip("/")


def _bag_paths(p: Path) -> list[Path]:
    """Paths for ``AnyReader``: the ``.bag`` file, or the rosbag2 folder (holding metadata.yaml)."""
    if p.is_dir():
        if not (p / "metadata.yaml").exists():
            raise InputError(p, "directory is not a rosbag2 recording (no metadata.yaml)")
        return [p]
    if p.suffix == ".bag":
        return [p]
    if (p.parent / "metadata.yaml").exists():
        return [p.parent]
    raise InputError(p, "rosbag2 storage file without metadata.yaml next to it; pass the bag folder")


def _pick_topic(
    path: Path, kind: str, topics: dict[str, int], wanted: str | None, notes: list[str]
) -> str | None:
    if wanted is not None:
        if wanted not in topics:
            avail = ", ".join(sorted(topics)) or "none"
            raise InputError(path, f"{kind} topic {wanted!r} not in bag; available {kind} topics: {avail}")
        return wanted
    if not topics:
        return None
    best = max(sorted(topics), key=lambda t: topics[t])
    if len(topics) > 1:
        others = ", ".join(t for t in sorted(topics) if t != best)
        notes.append(f"several {kind} topics: using {best} ({topics[best]} messages), ignored {others}")
    return best


def _find_chain(edges: dict[tuple[str, str], FloatArray], src: str, dst: str) -> FloatArray | None:
    """Pose of ``dst`` in ``src`` composed along parent->child edges (either direction), or None."""
    adj: dict[str, list[tuple[str, FloatArray]]] = {}
    for (parent, child), t in edges.items():
        adj.setdefault(parent, []).append((child, t))
        adj.setdefault(child, []).append((parent, geometry.inverse(t)))
    seen = {src: np.zeros(3)}
    queue = deque([src])
    while queue:
        cur = queue.popleft()
        if cur == dst:
            return seen[cur]
        for nxt, t in adj.get(cur, []):
            if nxt not in seen:
                seen[nxt] = geometry.compose(seen[cur], t)
                queue.append(nxt)
    return None


def _tf_edges(msgs: Iterable[Any], skip: set[tuple[str, str]]) -> dict[tuple[str, str], FloatArray]:
    edges: dict[tuple[str, str], FloatArray] = {}
    for m in msgs:
        for tr in m.transforms:
            key = (_frame(tr.header.frame_id), _frame(tr.child_frame_id))
            if key in skip or key in edges:
                continue
            t = tr.transform
            edges[key] = np.array([t.translation.x, t.translation.y, _yaw(t.rotation)])
    return edges


def read_rosbag(
    path: str | os.PathLike[str], scan_topic: str | None = None, odom_topic: str | None = None
) -> Log:
    """Read LaserScan and Odometry messages of a ROS 1 ``.bag`` or ROS 2 bag into a :class:`Log`."""
    from rosbags.highlevel import AnyReader, AnyReaderError
    from rosbags.rosbag1 import ReaderError as Reader1Error
    from rosbags.rosbag2 import ReaderError as Reader2Error
    from rosbags.serde import SerdeError
    from rosbags.typesys import Stores, TypesysError, get_typestore

    p = Path(path)
    if not p.exists():
        raise InputError(p, "file not found")
    errors = (
        AnyReaderError,
        Reader1Error,
        Reader2Error,
        SerdeError,
        TypesysError,
        struct.error,
        OSError,
        EOFError,
        ValueError,
        KeyError,
        IndexError,
        AssertionError,
    )
    try:
        with AnyReader(_bag_paths(p), default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
            return _read(reader, p, scan_topic, odom_topic)
    except InputError:
        raise
    except errors as err:
        msg = " ".join(str(err).split()) or type(err).__name__
        raise InputError(p, f"corrupt or unreadable bag: {msg}") from None


def _read(reader: Any, p: Path, scan_topic: str | None, odom_topic: str | None) -> Log:
    notes: list[str] = []
    counts: dict[str, dict[str, int]] = {SCAN_TYPE: {}, ODOM_TYPE: {}}
    other: dict[str, int] = {}
    for c in reader.connections:
        if c.msgtype in counts:
            counts[c.msgtype][c.topic] = counts[c.msgtype].get(c.topic, 0) + c.msgcount
        elif c.msgtype != TF_TYPE:
            other[c.msgtype] = other.get(c.msgtype, 0) + c.msgcount
    stopic = _pick_topic(p, "LaserScan", counts[SCAN_TYPE], scan_topic, notes)
    otopic = _pick_topic(p, "Odometry", counts[ODOM_TYPE], odom_topic, notes)
    if stopic is None:
        raise InputError(p, "no sensor_msgs/LaserScan topic in bag")
    if otopic is None:
        raise InputError(p, "no odometry: no nav_msgs/Odometry topic in bag")

    def messages(topic: str) -> Iterable[Any]:
        conns = [c for c in reader.connections if c.topic == topic]
        for c, _, raw in reader.messages(connections=conns):
            yield reader.deserialize(raw, c.msgtype)

    scans = list(messages(stopic))
    odoms = list(messages(otopic))
    if not scans:
        raise InputError(p, f"scan topic {stopic} has no messages")
    if not odoms:
        raise InputError(p, f"no odometry: odometry topic {otopic} has no messages")
    ostamps = np.array([_stamp(m.header) for m in odoms])
    oposes = np.array(
        [[m.pose.pose.position.x, m.pose.pose.position.y, _yaw(m.pose.pose.orientation)] for m in odoms]
    )
    track = sync.make_track(ostamps, oposes, p, notes)
    extras = read_bag_sensors(reader, notes)
    track = fuse_imu(track, extras, notes)
    for t in SENSOR_TYPES:
        other.pop(t, None)
    base = _frame(odoms[0].child_frame_id)
    odom_edge = (_frame(odoms[0].header.frame_id), base)

    stamps = np.array([_stamp(m.header) for m in scans])
    order, note = sync.check_monotonic(stamps, p, "scans")
    if note:
        notes.append(note)
    scans = [scans[i] for i in order]
    stamps = stamps[order]
    poses = sync.poses_at(track, stamps, notes)

    mounts: dict[str, FloatArray] = {}
    for lf in sorted({_frame(m.header.frame_id) for m in scans}):
        mounts[lf] = _mount(reader, base, lf, odom_edge, notes)

    frames = []
    for i, m in enumerate(scans):
        ranges = np.asarray(m.ranges, dtype=np.float64)
        n = ranges.shape[0]
        angles = float(m.angle_min) + np.arange(n, dtype=np.float64) * float(m.angle_increment)
        inten = np.asarray(m.intensities, dtype=np.float64)
        toff = np.arange(n, dtype=np.float64) * float(m.time_increment) if m.time_increment > 0 else None
        scan = LaserScan(
            stamp=float(stamps[i]),
            ranges=ranges,
            angles=angles,
            range_min=float(m.range_min),
            range_max=float(m.range_max),
            T_robot_laser=mounts[_frame(m.header.frame_id)].copy(),
            time_offsets=toff,
            intensities=inten if inten.shape[0] == n and n > 0 else None,
        )
        frames.append(Frame(index=i, scan=scan, odom=poses[i]))
    return Log(
        path=str(p),
        frames=frames,
        odometry=track,
        unknown=other,
        notes=notes,
        camera_frames=extras.camera_frames,
        camera=extras.camera,
    )


def _mount(reader: Any, base: str, laser: str, odom_edge: tuple[str, str], notes: list[str]) -> FloatArray:
    """Static ``T_base_laser`` from /tf_static, else from /tf (excluding the odometry edge)."""
    if base == laser:
        return np.zeros(3)
    for topic in ("/tf_static", "/tf"):
        conns = [c for c in reader.connections if c.topic == topic and c.msgtype == TF_TYPE]
        if not conns:
            continue
        msgs = (reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(connections=conns))
        chain = _find_chain(_tf_edges(msgs, {odom_edge}), base, laser)
        if chain is not None:
            return np.asarray(chain, dtype=np.float64)
    notes.append(f"no transform from {base} to {laser} in /tf_static or /tf: using identity mounting")
    return np.zeros(3)
