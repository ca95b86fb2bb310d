"""ROS 1 / ROS 2 bag reader (``sensor_msgs/LaserScan`` + ``nav_msgs/Odometry``) via ``rosbags``.

Stamps are header stamps in seconds (``sec + nanosec * 1e-9``); ranges in metres; beam angles
``angle_min + i * angle_increment`` rad in the scan's ``header.frame_id``. Odometry poses are
``T_odom_robot`` = (x, y, yaw of the quaternion) of the Odometry pose, interpolated at scan
stamps. ``T_robot_laser`` is the static transform chain from the odometry ``child_frame_id`` to
the scan frame, taken from ``/tf_static`` (or ``/tf`` when only there), composed in 3D and
projected to 2D. A laser mounted upside down (its z axis pointing down in the base frame, e.g. a
roll of pi) sweeps clockwise seen from above: its beams are mirrored into the robot frame
(``angles = -(angle_min + i * angle_increment)``, noted in :attr:`Log.notes`); a laser plane
tilted by more than 5 degrees is noted too. No-returns (NaN, +/-inf, 0 or ``>= range_max``) stay
in ``ranges`` and are masked by :meth:`LaserScan.valid`. A scan whose ``ranges`` holds fewer (or
more) beams than ``angle_min``..``angle_max`` / ``angle_increment`` announce is read with
``len(ranges)`` beams at ``angle_min + i * angle_increment`` (noted).
:func:`write_rosbag` writes frames as a ROS 1 bag or ROS 2 bag folder (the simulator's
``--format rosbag``).
``sensor_msgs/Imu``, ``Image`` and ``CameraInfo`` topics are read by :mod:`slam2d.io.rosbag_sensors`
(gyro-turned odometry, RGB-D camera frames, intrinsics).
"""

from __future__ import annotations

import contextlib
import os
import struct
from collections import deque
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from slam2d.errors import InputError
from slam2d.io.rosbag_sensors import SENSOR_TYPES, fuse_imu, read_bag_sensors
from slam2d.sensors import sync
from slam2d.types import FloatArray, Frame, LaserScan, Log, OdometryTrack

SCAN_TYPE = "sensor_msgs/msg/LaserScan"
ODOM_TYPE = "nav_msgs/msg/Odometry"
TF_TYPE = "tf2_msgs/msg/TFMessage"


TILT_NOTE_DEG = 5.0
"""A laser plane tilted more than this from the base's xy plane gets a reader note."""


def _yaw(q: Any) -> float:
    """Yaw (rad) of a ``geometry_msgs/Quaternion``."""
    return float(np.arctan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z)))


def _rotation(q: Any) -> FloatArray:
    """``(3, 3)`` rotation matrix of a ``geometry_msgs/Quaternion`` (normalised first)."""
    v = np.array([q.w, q.x, q.y, q.z], dtype=np.float64)
    norm = float(np.linalg.norm(v))
    w, x, y, z = v / norm if norm > 0 else (1.0, 0.0, 0.0, 0.0)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def project_mount(T: FloatArray) -> tuple[FloatArray, bool, float]:
    """2D mounting of a 3D ``(4, 4)`` ``T_base_laser``: ``((x, y, yaw), flipped, tilt_deg)``.

    ``yaw`` is the heading of the laser's x axis projected on the base's xy plane; ``flipped`` is
    True when the laser's z axis points down (mounted upside down: its counter-clockwise beam
    angles run clockwise in the base frame); ``tilt_deg`` is the angle between the two planes.
    """
    R = T[:3, :3]
    yaw = float(np.arctan2(R[1, 0], R[0, 0]))
    tilt = float(np.degrees(np.arccos(min(1.0, abs(float(R[2, 2]))))))
    return np.array([T[0, 3], T[1, 3], yaw]), bool(R[2, 2] < 0.0), tilt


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


def _inverse_h(T: FloatArray) -> FloatArray:
    out = np.eye(4)
    out[:3, :3] = T[:3, :3].T
    out[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return out


def _find_chain(edges: dict[tuple[str, str], FloatArray], src: str, dst: str) -> FloatArray | None:
    """``(4, 4)`` pose of ``dst`` in ``src`` composed along parent->child edges (either direction),
    or None."""
    adj: dict[str, list[tuple[str, FloatArray]]] = {}
    for (parent, child), t in edges.items():
        adj.setdefault(parent, []).append((child, t))
        adj.setdefault(child, []).append((parent, _inverse_h(t)))
    seen = {src: np.eye(4)}
    queue = deque([src])
    while queue:
        cur = queue.popleft()
        if cur == dst:
            return seen[cur]
        for nxt, t in adj.get(cur, []):
            if nxt not in seen:
                seen[nxt] = seen[cur] @ t
                queue.append(nxt)
    return None


def _tf_edges(msgs: Iterable[Any], skip: set[tuple[str, str]]) -> dict[tuple[str, str], FloatArray]:
    """Homogeneous ``(4, 4)`` transforms parent->child of the TF messages (first of each pair)."""
    edges: dict[tuple[str, str], FloatArray] = {}
    for m in msgs:
        for tr in m.transforms:
            key = (_frame(tr.header.frame_id), _frame(tr.child_frame_id))
            if key in skip or key in edges:
                continue
            t = tr.transform
            T = np.eye(4)
            T[:3, :3] = _rotation(t.rotation)
            T[:3, 3] = [t.translation.x, t.translation.y, t.translation.z]
            edges[key] = T
    return edges


def read_rosbag(
    path: str | os.PathLike[str], scan_topic: str | None = None, odom_topic: str | None = None
) -> Log:
    """Read LaserScan and Odometry messages of a ROS 1 ``.bag`` or ROS 2 bag into a :class:`Log`."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    p = Path(path)
    if not p.exists():
        raise InputError(p, "file not found")
    with (
        bag_errors(p),
        AnyReader(_bag_paths(p), default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader,
    ):
        return _read(reader, p, scan_topic, odom_topic)


@contextlib.contextmanager
def bag_errors(p: Path) -> Iterator[None]:
    """The bag library's errors (and the struct, OS and value errors a corrupt bag causes) as
    one-line :class:`InputError` naming the bag; an :class:`InputError` passes unchanged."""
    from rosbags.highlevel import AnyReaderError
    from rosbags.rosbag1 import ReaderError as Reader1Error
    from rosbags.rosbag2 import ReaderError as Reader2Error
    from rosbags.serde import SerdeError
    from rosbags.typesys import TypesysError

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
        yield
    except InputError:
        raise
    except errors as err:
        msg = " ".join(str(err).split()) or type(err).__name__
        raise InputError(p, f"corrupt or unreadable bag: {msg}") from None


def _count_topics(reader: Any) -> tuple[dict[str, dict[str, int]], dict[str, int]]:
    """Message counts per topic of the LaserScan and Odometry types, and per message type of the
    other types (TF not counted)."""
    counts: dict[str, dict[str, int]] = {SCAN_TYPE: {}, ODOM_TYPE: {}}
    other: dict[str, int] = {}
    for c in reader.connections:
        if c.msgtype in counts:
            counts[c.msgtype][c.topic] = counts[c.msgtype].get(c.topic, 0) + c.msgcount
        elif c.msgtype != TF_TYPE:
            other[c.msgtype] = other.get(c.msgtype, 0) + c.msgcount
    return counts, other


def _topic_messages(reader: Any, topic: str) -> list[Any]:
    """All messages of ``topic``, deserialised, in bag order."""
    conns = [c for c in reader.connections if c.topic == topic]
    return [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(connections=conns)]


def _odometry_track(odoms: list[Any], p: Path, notes: list[str]) -> OdometryTrack:
    """Odometry track ``(x, y, yaw)`` of the Odometry messages at their header stamps."""
    ostamps = np.array([_stamp(m.header) for m in odoms])
    oposes = np.array(
        [[m.pose.pose.position.x, m.pose.pose.position.y, _yaw(m.pose.pose.orientation)] for m in odoms]
    )
    return sync.make_track(ostamps, oposes, p, notes)


def _scan_frame(
    index: int, m: Any, stamp: float, odom: FloatArray, mount: FloatArray, flipped: bool
) -> Frame:
    """:class:`Frame` of one LaserScan message (beams mirrored when the laser is ``flipped``)."""
    ranges = np.asarray(m.ranges, dtype=np.float64)
    n = ranges.shape[0]
    angles = float(m.angle_min) + np.arange(n, dtype=np.float64) * float(m.angle_increment)
    if flipped:
        angles = -angles
    inten = np.asarray(m.intensities, dtype=np.float64)
    toff = np.arange(n, dtype=np.float64) * float(m.time_increment) if m.time_increment > 0 else None
    scan = LaserScan(
        stamp=stamp,
        ranges=ranges,
        angles=angles,
        range_min=float(m.range_min),
        range_max=float(m.range_max),
        T_robot_laser=mount.copy(),
        time_offsets=toff,
        intensities=inten if inten.shape[0] == n and n > 0 else None,
    )
    return Frame(index=index, scan=scan, odom=odom)


def _beam_count_note(scans: list[Any]) -> str | None:
    """Note on the scans whose ``ranges`` hold a different number of beams than their angle fields
    announce (None when all agree within one beam)."""
    short: list[tuple[int, int]] = []  # (beams in ranges, beams announced) of mismatching scans
    for m in scans:
        n = len(m.ranges)
        announced = _announced_beams(m)
        if announced is not None and abs(announced - n) > 1:
            short.append((n, announced))
    if not short:
        return None
    fewer = sum(1 for n, a in short if n < a)
    n0, a0 = short[0]
    return (
        f"{len(short)} scans hold a different number of ranges than angle_min..angle_max / "
        f"angle_increment announce ({fewer} fewer; first: {n0} for {a0}): read as len(ranges) "
        "beams at angle_min + i * angle_increment"
    )


def _read(reader: Any, p: Path, scan_topic: str | None, odom_topic: str | None) -> Log:
    """:class:`Log` of the scan and odometry topics (and the sensor topics) of an open bag reader."""
    notes: list[str] = []
    counts, other = _count_topics(reader)
    stopic = _pick_topic(p, "LaserScan", counts[SCAN_TYPE], scan_topic, notes)
    otopic = _pick_topic(p, "Odometry", counts[ODOM_TYPE], odom_topic, notes)
    if stopic is None:
        raise InputError(p, "no sensor_msgs/LaserScan topic in bag")
    if otopic is None:
        raise InputError(p, "no odometry: no nav_msgs/Odometry topic in bag")
    scans = _topic_messages(reader, stopic)
    odoms = _topic_messages(reader, otopic)
    if not scans:
        raise InputError(p, f"scan topic {stopic} has no messages")
    if not odoms:
        raise InputError(p, f"no odometry: odometry topic {otopic} has no messages")
    track = _odometry_track(odoms, p, notes)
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

    mounts: dict[str, tuple[FloatArray, bool]] = {}
    for lf in sorted({_frame(m.header.frame_id) for m in scans}):
        mounts[lf] = _mount(reader, base, lf, odom_edge, notes)
    frames = []
    for i, m in enumerate(scans):
        mount, flipped = mounts[_frame(m.header.frame_id)]
        frames.append(_scan_frame(i, m, float(stamps[i]), poses[i], mount, flipped))
    beam_note = _beam_count_note(scans)
    if beam_note is not None:
        notes.append(beam_note)
    return Log(
        path=str(p),
        frames=frames,
        odometry=track,
        unknown=other,
        notes=notes,
        camera_frames=extras.camera_frames,
        camera=extras.camera,
    )


def _announced_beams(m: Any) -> int | None:
    """Beam count ``(angle_max - angle_min) / angle_increment + 1`` a LaserScan announces (None if
    its angle fields cannot say)."""
    inc = float(m.angle_increment)
    span = float(m.angle_max) - float(m.angle_min)
    if not (np.isfinite(inc) and np.isfinite(span)) or inc == 0.0 or span / inc < 0:
        return None
    return int(round(span / inc)) + 1


def _mount(
    reader: Any, base: str, laser: str, odom_edge: tuple[str, str], notes: list[str]
) -> tuple[FloatArray, bool]:
    """Static 2D ``T_base_laser`` and whether the laser is upside down, from /tf_static, else from
    /tf (excluding the odometry edge)."""
    if base == laser:
        return np.zeros(3), False
    for topic in ("/tf_static", "/tf"):
        conns = [c for c in reader.connections if c.topic == topic and c.msgtype == TF_TYPE]
        if not conns:
            continue
        msgs = (reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(connections=conns))
        chain = _find_chain(_tf_edges(msgs, {odom_edge}), base, laser)
        if chain is not None:
            mount, flipped, tilt = project_mount(chain)
            if flipped:
                notes.append(
                    f"laser frame {laser} is mounted upside down (z axis down in {base}): "
                    "its beams were mirrored into the robot frame"
                )
            if tilt > TILT_NOTE_DEG:
                notes.append(
                    f"laser frame {laser} is tilted {tilt:.1f} deg from the {base} plane: "
                    "projected to 2D as if level"
                )
            return mount, flipped
    notes.append(f"no transform from {base} to {laser} in /tf_static or /tf: using identity mounting")
    return np.zeros(3), False


def _scan_layout(f: Frame) -> tuple[float, float, bool]:
    """``(angle_min, angle_increment, flipped)`` of a frame's evenly spaced beams.

    Decreasing angles are an upside-down laser: written as increasing angles ``-a`` in a laser
    frame with roll pi, which :func:`read_rosbag` mirrors back."""
    a = np.asarray(f.scan.angles, dtype=np.float64)
    n = a.shape[0]
    if n < 2:
        return (float(a[0]) if n else 0.0), 0.0, False
    flipped = bool(a[1] < a[0])
    if flipped:
        a = -a
    inc = float(a[-1] - a[0]) / (n - 1)
    if inc <= 0 or np.max(np.abs(a[0] + np.arange(n) * inc - a)) > 1e-9:
        raise ValueError(f"frame {f.index}: scan angles are not evenly spaced; cannot write a LaserScan")
    return float(a[0]), inc, flipped


def _header_msg(t: Any, ros1: bool, stamp: float, frame: str) -> Any:
    """``std_msgs/Header`` at ``stamp`` (s) in ``frame`` (ROS 1 headers carry ``seq = 0``)."""
    ns = int(round(stamp * 1e9))
    time = t["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
    hdr = t["std_msgs/msg/Header"]
    return hdr(seq=0, stamp=time, frame_id=frame) if ros1 else hdr(stamp=time, frame_id=frame)


def _quaternion_msg(t: Any, yaw: float, roll_pi: bool) -> Any:
    """``geometry_msgs/Quaternion`` of a rotation by ``yaw`` about z, then by pi about x when
    ``roll_pi``."""
    q = t["geometry_msgs/msg/Quaternion"]
    c, s = float(np.cos(yaw / 2)), float(np.sin(yaw / 2))
    return q(x=c, y=s, z=0.0, w=0.0) if roll_pi else q(x=0.0, y=0.0, z=s, w=c)


def _tf_static_msg(t: Any, ros1: bool, stamp: float, mount: FloatArray, roll_pi: bool) -> Any:
    """``tf2_msgs/TFMessage`` with the one transform ``base_link`` -> ``laser`` (0.2 m up)."""
    vec = t["geometry_msgs/msg/Vector3"]
    tr = t["geometry_msgs/msg/TransformStamped"](
        header=_header_msg(t, ros1, stamp, "base_link"),
        child_frame_id="laser",
        transform=t["geometry_msgs/msg/Transform"](
            translation=vec(x=float(mount[0]), y=float(mount[1]), z=0.2),
            rotation=_quaternion_msg(t, float(mount[2]), roll_pi),
        ),
    )
    return t[TF_TYPE](transforms=[tr])


def _odometry_msg(t: Any, ros1: bool, f: Frame) -> Any:
    """``nav_msgs/Odometry`` ``odom`` -> ``base_link`` of a frame's odometry pose (zero twist)."""
    vec = t["geometry_msgs/msg/Vector3"]
    zero = vec(x=0.0, y=0.0, z=0.0)
    pose = t["geometry_msgs/msg/Pose"](
        position=t["geometry_msgs/msg/Point"](x=float(f.odom[0]), y=float(f.odom[1]), z=0.0),
        orientation=_quaternion_msg(t, float(f.odom[2]), False),
    )
    return t[ODOM_TYPE](
        header=_header_msg(t, ros1, f.stamp, "odom"),
        child_frame_id="base_link",
        pose=t["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36)),
        twist=t["geometry_msgs/msg/TwistWithCovariance"](
            twist=t["geometry_msgs/msg/Twist"](linear=zero, angular=zero), covariance=np.zeros(36)
        ),
    )


def _scan_msg(t: Any, ros1: bool, f: Frame, amin: float, inc: float) -> Any:
    """``sensor_msgs/LaserScan`` in frame ``laser`` of a frame's scan with beams at ``amin + i * inc``."""
    s = f.scan
    n = len(s)
    inten = s.intensities if s.intensities is not None else np.zeros(0)
    return t[SCAN_TYPE](
        header=_header_msg(t, ros1, f.stamp, "laser"),
        angle_min=np.float32(amin),
        angle_max=np.float32(amin + (n - 1) * inc),
        angle_increment=np.float32(inc),
        time_increment=np.float32(0.0),
        scan_time=np.float32(0.0),
        range_min=np.float32(s.range_min),
        range_max=np.float32(s.range_max),
        ranges=np.asarray(s.ranges, dtype=np.float32),
        intensities=np.asarray(inten, dtype=np.float32),
    )


def _bag_writer(p: Path, ros1: bool, ts: Any) -> tuple[Any, Any]:
    """``(writer, serialize)``: a ROS 1 bag writer with ROS 1 serialisation, or a ROS 2 (version 9)
    bag writer with CDR serialisation."""
    if ros1:
        from rosbags.rosbag1 import Writer as Writer1

        return Writer1(p), ts.serialize_ros1
    from rosbags.rosbag2 import Writer as Writer2

    return Writer2(p, version=9), ts.serialize_cdr


def write_rosbag(path: str | os.PathLike[str], frames: list[Frame]) -> Path:
    """Write frames as a ROS 1 bag (``path`` ending in ``.bag``) or a ROS 2 bag folder (sqlite3).

    Topics: ``/scan`` (``sensor_msgs/LaserScan``, frame ``laser``), ``/odom`` (``nav_msgs/Odometry``
    ``odom`` -> ``base_link``, ``frame.odom`` at each scan stamp) and ``/tf_static``
    (``base_link`` -> ``laser``: the first frame's ``T_robot_laser``, with roll pi when its scan
    angles decrease, i.e. an upside-down laser). Ranges are stored as float32 (as ROS does), so
    they read back to float32 precision; NaN/inf are kept. Replaces nothing: the bag must not
    exist. Returns ``path``.
    """
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    p = Path(path)
    ros1 = p.suffix == ".bag"
    ts = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    if TF_TYPE not in ts.types:  # the noetic store lacks tf2_msgs
        ts.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", TF_TYPE))
    t = ts.types
    if not frames:
        raise ValueError("no frames to write")
    layout = [_scan_layout(f) for f in frames]
    flipped = {fl for _, _, fl in layout}
    if len(flipped) > 1:
        raise ValueError("frames mix mirrored and normal beam orders; one bag has one laser mounting")
    mount = np.asarray(frames[0].scan.T_robot_laser, dtype=np.float64)
    writer, ser = _bag_writer(p, ros1, ts)
    with writer:
        kw: dict[str, Any] = {"typestore": ts}
        c_tf = writer.add_connection("/tf_static", TF_TYPE, **kw)
        c_odom = writer.add_connection("/odom", ODOM_TYPE, **kw)
        c_scan = writer.add_connection("/scan", SCAN_TYPE, **kw)
        tf_msg = _tf_static_msg(t, ros1, frames[0].stamp, mount, flipped == {True})
        writer.write(c_tf, int(round(frames[0].stamp * 1e9)), ser(tf_msg, TF_TYPE))
        for f, (amin, inc, _) in zip(frames, layout, strict=True):
            ns = int(round(f.stamp * 1e9))
            writer.write(c_odom, ns, ser(_odometry_msg(t, ros1, f), ODOM_TYPE))
            writer.write(c_scan, ns, ser(_scan_msg(t, ros1, f, amin, inc), SCAN_TYPE))
    return p


def replace_rosbag(path: str | os.PathLike[str], frames: list[Frame]) -> Path:
    """:func:`write_rosbag` to a temporary bag next to ``path``, then rename it over ``path``, so
    that ``path`` is never half a bag."""
    p = Path(path)
    tmp = p.with_name(f".{p.stem}.tmp{p.suffix}")
    tmp.unlink(missing_ok=True)
    write_rosbag(tmp, frames)
    os.replace(tmp, p)
    return p
