"""Shared helpers for the reader tests: synthetic frames, CARMEN text and ROS bag writers."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from slam2d import geometry
from slam2d.types import FloatArray, Frame, LaserScan

T0 = 976052905.167303


def synthetic_frames(
    n_frames: int = 5, n_beams: int = 31, mount: tuple[float, float, float] = (0.2, 0.0, 0.0), seed: int = 0
) -> list[Frame]:
    """Frames with awkward floats (random ranges, NaN/inf/0 beams, wrapped headings)."""
    rng = np.random.default_rng(seed)
    frames = []
    angles = np.linspace(-np.pi / 2, np.pi / 2, n_beams)
    for i in range(n_frames):
        ranges = rng.uniform(0.05, 30.0, n_beams)
        ranges[[1, 2, 3]] = [np.nan, np.inf, 0.0]
        scan = LaserScan(
            stamp=T0 + 0.1 * i + rng.uniform(0, 1e-3),
            ranges=ranges,
            angles=angles.copy(),
            range_min=0.01,
            range_max=80.0,
            T_robot_laser=np.array(mount),
        )
        odom = np.array(
            [rng.normal(0, 100), rng.normal(0, 100), float(geometry.wrap_angle(rng.uniform(-4, 4)))]
        )
        frames.append(Frame(index=i, scan=scan, odom=odom))
    return frames


def flaser_line(
    ranges: list[str] | list[float],
    stamp: float,
    odom: tuple[float, float, float] = (1.0, 2.0, 0.5),
    count: int | None = None,
) -> str:
    """One FLASER line (``count`` overrides num_readings to make bad lines)."""
    n = len(ranges) if count is None else count
    r = " ".join(str(x) for x in ranges)
    o = " ".join(str(x) for x in odom)
    return f"FLASER {n} {r} {o} {o} {stamp!r} host {stamp!r}"


def write_text(path: Path, lines: list[str]) -> Path:
    path.write_text("\n".join(lines) + "\n")
    return path


def _quat(yaw: float, ts: Any) -> Any:
    q = ts.types["geometry_msgs/msg/Quaternion"]
    return q(x=0.0, y=0.0, z=float(np.sin(yaw / 2)), w=float(np.cos(yaw / 2)))


def _header(ts: Any, stamp_ns: int, frame: str, ros1: bool) -> Any:
    time = ts.types["builtin_interfaces/msg/Time"](sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9)
    hdr = ts.types["std_msgs/msg/Header"]
    return hdr(seq=0, stamp=time, frame_id=frame) if ros1 else hdr(stamp=time, frame_id=frame)


def write_bag(
    path: Path,
    scans: FloatArray,
    scan_ns: list[int],
    odom: FloatArray,
    odom_ns: list[int],
    mount: tuple[float, float, float],
    ros1: bool,
    storage: str = "sqlite3",
    extra_scan_topic: str | None = None,
    angle_increment: float | None = None,
) -> Path:
    """Write a ROS1 ``.bag`` or ROS2 bag folder with /scan, /odom and /tf_static (base_link -> laser).

    ``scans`` ``(K, N)`` float32-representable ranges; ``odom`` ``(M, 3)`` poses. The scans announce
    ``-pi/2 .. pi/2`` with ``angle_increment`` (default ``pi / (N - 1)``: as many beams as they hold).
    """
    ts = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    if "tf2_msgs/msg/TFMessage" not in ts.types:  # the noetic store lacks tf2_msgs
        ts.register(
            get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage")
        )
    t = ts.types
    n = scans.shape[1]
    if ros1:
        from rosbags.rosbag1 import Writer as Writer1

        writer: Any = Writer1(path)
        ser = ts.serialize_ros1
    else:
        from rosbags.rosbag2 import StoragePlugin
        from rosbags.rosbag2 import Writer as Writer2

        plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        writer = Writer2(path, version=9, storage_plugin=plugin)
        ser = ts.serialize_cdr
    with writer:
        kw: dict[str, Any] = {"typestore": ts}
        c_tf = writer.add_connection("/tf_static", "tf2_msgs/msg/TFMessage", **kw)
        c_scan = writer.add_connection("/scan", "sensor_msgs/msg/LaserScan", **kw)
        c_odom = writer.add_connection("/odom", "nav_msgs/msg/Odometry", **kw)
        vec = t["geometry_msgs/msg/Vector3"]
        tr = t["geometry_msgs/msg/TransformStamped"](
            header=_header(ts, scan_ns[0], "base_link", ros1),
            child_frame_id="laser",
            transform=t["geometry_msgs/msg/Transform"](
                translation=vec(x=mount[0], y=mount[1], z=0.3), rotation=_quat(mount[2], ts)
            ),
        )
        msg = t["tf2_msgs/msg/TFMessage"](transforms=[tr])
        writer.write(c_tf, scan_ns[0], ser(msg, "tf2_msgs/msg/TFMessage"))
        for k, ns in enumerate(odom_ns):
            pose = t["geometry_msgs/msg/Pose"](
                position=t["geometry_msgs/msg/Point"](x=odom[k, 0], y=odom[k, 1], z=0.0),
                orientation=_quat(float(odom[k, 2]), ts),
            )
            twist = t["geometry_msgs/msg/Twist"](
                linear=vec(x=0.0, y=0.0, z=0.0), angular=vec(x=0.0, y=0.0, z=0.0)
            )
            m = t["nav_msgs/msg/Odometry"](
                header=_header(ts, ns, "odom", ros1),
                child_frame_id="base_link",
                pose=t["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36)),
                twist=t["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=np.zeros(36)),
            )
            writer.write(c_odom, ns, ser(m, "nav_msgs/msg/Odometry"))
        for k, ns in enumerate(scan_ns):
            m = t["sensor_msgs/msg/LaserScan"](
                header=_header(ts, ns, "laser", ros1),
                angle_min=np.float32(-np.pi / 2),
                angle_max=np.float32(np.pi / 2),
                angle_increment=np.float32(np.pi / (n - 1) if angle_increment is None else angle_increment),
                time_increment=np.float32(1e-4),
                scan_time=np.float32(0.1),
                range_min=np.float32(0.1),
                range_max=np.float32(30.0),
                ranges=scans[k].astype(np.float32),
                intensities=np.zeros(0, dtype=np.float32),
            )
            writer.write(c_scan, ns, ser(m, "sensor_msgs/msg/LaserScan"))
            if extra_scan_topic and k == 0:  # a second, sparser LaserScan topic
                c_extra = writer.add_connection(extra_scan_topic, "sensor_msgs/msg/LaserScan", **kw)
                writer.write(c_extra, ns, ser(m, "sensor_msgs/msg/LaserScan"))
    return path


@pytest.fixture
def frames() -> list[Frame]:
    return synthetic_frames()
