"""ROS bags with sensor_msgs/Imu, Image and CameraInfo: gyro-turned odometry and RGB-D frames."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from rosbags.typesys import Stores, get_typestore

from slam2d import geometry
from slam2d.io.rosbag import read_rosbag

from .conftest import _header, _quat

T0_NS = 1_700_000_000_000_000_000
RATE = 0.3  # rad/s true turn rate after the standstill
STILL = 2.0  # s


def _true_yaw(t: np.ndarray) -> np.ndarray:
    return RATE * np.clip(t - STILL, 0.0, None)


def _write(path: Path, rgb: np.ndarray, depth_mm: np.ndarray) -> Path:
    from rosbags.rosbag2 import Writer

    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    ser = ts.serialize_cdr
    vec = T["geometry_msgs/msg/Vector3"]
    with Writer(path, version=9) as w:
        kw: dict[str, Any] = {"typestore": ts}
        c_scan = w.add_connection("/scan", "sensor_msgs/msg/LaserScan", **kw)
        c_odom = w.add_connection("/odom", "nav_msgs/msg/Odometry", **kw)
        c_imu = w.add_connection("/imu", "sensor_msgs/msg/Imu", **kw)
        c_rgb = w.add_connection("/camera/rgb", "sensor_msgs/msg/Image", **kw)
        c_dep = w.add_connection("/camera/depth", "sensor_msgs/msg/Image", **kw)
        c_info = w.add_connection("/camera/info", "sensor_msgs/msg/CameraInfo", **kw)
        # wheel odometry at 20 Hz driving 0.5 m/s, integrated with its own heading, which turns
        # 0.05 rad/s too fast
        ot = np.arange(0.0, 10.0, 0.05)
        odo_yaw = _true_yaw(ot) + 0.05 * np.clip(ot - STILL, 0.0, None)
        v = np.where(ot > STILL, 0.5, 0.0)
        mid = np.concatenate([[0.0], odo_yaw[:-1] + 0.5 * np.diff(odo_yaw)])
        ds = np.concatenate([[0.0], v[1:] * 0.05])
        xy = np.cumsum(np.stack([ds * np.cos(mid), ds * np.sin(mid)], 1), axis=0)
        for k, t in enumerate(ot):
            ns = T0_NS + int(round(t * 1e9))
            pose = T["geometry_msgs/msg/Pose"](
                position=T["geometry_msgs/msg/Point"](x=xy[k, 0], y=xy[k, 1], z=0.0),
                orientation=_quat(float(odo_yaw[k]), ts),
            )
            tw = T["geometry_msgs/msg/Twist"](
                linear=vec(x=0.0, y=0.0, z=0.0), angular=vec(x=0.0, y=0.0, z=0.0)
            )
            m = T["nav_msgs/msg/Odometry"](
                header=_header(ts, ns, "odom", False),
                child_frame_id="base_link",
                pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36)),
                twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=tw, covariance=np.zeros(36)),
            )
            w.write(c_odom, ns, ser(m, "nav_msgs/msg/Odometry"))
        # gyro at 100 Hz: true rate + 0.02 rad/s bias
        for t in np.arange(0.0, 10.0, 0.01):
            ns = T0_NS + int(round(t * 1e9))
            q = T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)
            m = T["sensor_msgs/msg/Imu"](
                header=_header(ts, ns, "imu", False),
                orientation=q,
                orientation_covariance=np.zeros(9),
                angular_velocity=vec(x=0.0, y=0.0, z=(RATE if t > STILL else 0.0) + 0.02),
                angular_velocity_covariance=np.zeros(9),
                linear_acceleration=vec(x=0.0, y=0.0, z=9.81),
                linear_acceleration_covariance=np.zeros(9),
            )
            w.write(c_imu, ns, ser(m, "sensor_msgs/msg/Imu"))
        for t in np.arange(0.0, 10.0, 0.1):
            ns = T0_NS + int(round(t * 1e9))
            m = T["sensor_msgs/msg/LaserScan"](
                header=_header(ts, ns, "base_link", False),
                angle_min=np.float32(-1.0),
                angle_max=np.float32(1.0),
                angle_increment=np.float32(0.5),
                time_increment=np.float32(0.0),
                scan_time=np.float32(0.1),
                range_min=np.float32(0.1),
                range_max=np.float32(30.0),
                ranges=np.full(5, 3.0, dtype=np.float32),
                intensities=np.zeros(0, dtype=np.float32),
            )
            w.write(c_scan, ns, ser(m, "sensor_msgs/msg/LaserScan"))
        h, wd = depth_mm.shape
        for j, t in enumerate((1.0, 5.0)):
            ns = T0_NS + int(round(t * 1e9))
            img = T["sensor_msgs/msg/Image"](
                header=_header(ts, ns, "camera", False),
                height=h,
                width=wd,
                encoding="bgr8",
                is_bigendian=0,
                step=3 * wd,
                data=np.ascontiguousarray(rgb[j][..., ::-1]).reshape(-1),
            )
            w.write(c_rgb, ns, ser(img, "sensor_msgs/msg/Image"))
            ns_d = ns + 10_000_000  # depth 10 ms later: paired by nearest stamp
            dimg = T["sensor_msgs/msg/Image"](
                header=_header(ts, ns_d, "camera", False),
                height=h,
                width=wd,
                encoding="16UC1",
                is_bigendian=0,
                step=2 * wd,
                data=depth_mm[None].astype("<u2").view(np.uint8).reshape(-1),
            )
            w.write(c_dep, ns_d, ser(dimg, "sensor_msgs/msg/Image"))
        info = T["sensor_msgs/msg/CameraInfo"](
            header=_header(ts, T0_NS, "camera", False),
            height=h,
            width=wd,
            distortion_model="plumb_bob",
            d=np.zeros(5),
            k=np.array([60.0, 0, 19.5, 0, 61.0, 14.5, 0, 0, 1]),
            r=np.eye(3).reshape(-1),
            p=np.zeros(12),
            binning_x=0,
            binning_y=0,
            roi=T["sensor_msgs/msg/RegionOfInterest"](
                x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
            ),
        )
        w.write(c_info, T0_NS, ser(info, "sensor_msgs/msg/CameraInfo"))
    return path


def test_imu_turns_odometry_and_images_pair(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, (2, 30, 40, 3), dtype=np.uint8)
    depth_mm = rng.integers(0, 4000, (30, 40)).astype(np.uint16)
    log = read_rosbag(_write(tmp_path / "b", rgb, depth_mm))
    assert any("odometry heading from the IMU gyro (1000 samples, bias +0.02000" in n for n in log.notes)
    assert log.unknown == {}
    t = np.array([f.stamp for f in log.frames]) - T0_NS * 1e-9
    yaw = np.array([f.odom[2] for f in log.frames])
    err = np.abs(geometry.wrap_angle(yaw - _true_yaw(t)))
    assert err.max() < 2e-3  # the odometry's own heading is off by up to 0.4 rad
    # positions follow the true arc (radius 0.5 / 0.3 m)
    end = log.frames[-1].odom
    r = 0.5 / RATE
    th = _true_yaw(np.array([t[-1]]))[0]
    assert np.hypot(end[0] - r * np.sin(th), end[1] - r * (1 - np.cos(th))) < 0.03
    assert len(log.camera_frames) == 2
    f = log.camera_frames[1]
    np.testing.assert_array_equal(f.rgb, rgb[1])
    np.testing.assert_allclose(np.asarray(f.depth), depth_mm * 1e-3, atol=1e-6)
    assert log.camera is not None and (log.camera.fx, log.camera.fy, log.camera.cx) == (60.0, 61.0, 19.5)
