"""Extra sensors of ROS bags: ``sensor_msgs/Imu`` (gyro yaw rate), ``sensor_msgs/Image`` (colour and
depth) and ``sensor_msgs/CameraInfo`` (intrinsics), read for :mod:`slam2d.io.rosbag`.

* Imu: header stamps and ``angular_velocity.z`` (rad/s) of the busiest Imu topic. When a bag has
  one, the odometry keeps its translations but turns with the gyro
  (:func:`slam2d.motion.differential.replace_heading`), the gyro bias being the mean rate over
  odometry standstills of at least 0.5 s (:func:`slam2d.motion.differential.standstill_bias`).
* Image: ``rgb8``/``bgr8``/``rgba8``/``bgra8`` are colour, ``16UC1`` (mm) and ``32FC1`` (m)
  depth. The busiest colour and depth topics are used; each colour image is paired with the
  depth image of the nearest stamp (the RGB-D particle-filter report's nearest-timestamp
  synchronisation) within
  :data:`PAIR_TOL_S`; a colour topic without depth gives no camera frames (a note says so).
* CameraInfo: ``K`` of the first message gives ``fx, fy, cx, cy`` and its width and height.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from slam2d.motion.differential import gyro_heading, replace_heading, standstill_bias, still_spans
from slam2d.sensors import sync
from slam2d.types import CameraFrame, CameraIntrinsics, FloatArray, OdometryTrack

IMU_TYPE = "sensor_msgs/msg/Imu"
IMAGE_TYPE = "sensor_msgs/msg/Image"
INFO_TYPE = "sensor_msgs/msg/CameraInfo"
SENSOR_TYPES = (IMU_TYPE, IMAGE_TYPE, INFO_TYPE)
COLOUR_ENCODINGS = {"rgb8": (3, False), "bgr8": (3, True), "rgba8": (4, False), "bgra8": (4, True)}
DEPTH_ENCODINGS: dict[str, tuple[np.dtype[Any], float]] = {
    "16UC1": (np.dtype("<u2"), 1e-3),
    "mono16": (np.dtype("<u2"), 1e-3),
    "32FC1": (np.dtype("<f4"), 1.0),
}
PAIR_TOL_S = 0.05
"""A colour image and a depth image this close in time (s) form one RGB-D frame."""


@dataclass
class BagSensors:
    """What the extra topics of a bag held."""

    imu_t: FloatArray | None = None
    imu_wz: FloatArray | None = None
    camera_frames: list[CameraFrame] = field(default_factory=list)
    camera: CameraIntrinsics | None = None


def _stamp(header: Any) -> float:
    return float(header.stamp.sec) + float(header.stamp.nanosec) * 1e-9


def _busiest(reader: Any, msgtype: str, pick: Any = None) -> str | None:
    counts: dict[str, int] = {}
    for c in reader.connections:
        if c.msgtype == msgtype and (pick is None or pick(c.topic)):
            counts[c.topic] = counts.get(c.topic, 0) + c.msgcount
    return max(sorted(counts), key=lambda t: counts[t]) if counts else None


def _messages(reader: Any, topic: str) -> Iterable[Any]:
    conns = [c for c in reader.connections if c.topic == topic]
    for c, _, raw in reader.messages(connections=conns):
        yield reader.deserialize(raw, c.msgtype)


def _image_array(m: Any) -> tuple[str, NDArray[Any]] | None:
    """("colour", (H, W, 3) uint8) or ("depth", (H, W) float32 m) of an Image message, None if unknown."""
    enc = str(m.encoding)
    h, w, step = int(m.height), int(m.width), int(m.step)
    data = np.asarray(m.data, dtype=np.uint8)
    if enc in COLOUR_ENCODINGS:
        ch, bgr = COLOUR_ENCODINGS[enc]
        img = data.reshape(h, step)[:, : w * ch].reshape(h, w, ch)[..., :3]
        return "colour", np.ascontiguousarray(img[..., ::-1] if bgr else img)
    if enc in DEPTH_ENCODINGS:
        dt, scale = DEPTH_ENCODINGS[enc]
        if m.is_bigendian:
            dt = dt.newbyteorder(">")
        rows = data.reshape(h, step)[:, : w * int(dt.itemsize)]
        depth = np.ascontiguousarray(rows).view(dt).reshape(h, w).astype(np.float32) * np.float32(scale)
        return "depth", depth
    return None


def read_bag_sensors(reader: Any, notes: list[str]) -> BagSensors:
    """Read the Imu, Image and CameraInfo topics of an open ``AnyReader`` (see the module docstring)."""
    out = BagSensors()
    imu = _busiest(reader, IMU_TYPE)
    if imu is not None:
        msgs = list(_messages(reader, imu))
        if msgs:
            t = np.array([_stamp(m.header) for m in msgs])
            wz = np.array([float(m.angular_velocity.z) for m in msgs])
            order = np.argsort(t, kind="stable")
            t, wz = t[order], wz[order]
            keep = np.concatenate([[True], np.diff(t) > 0])
            out.imu_t, out.imu_wz = t[keep], wz[keep]
    colour: list[tuple[float, NDArray[Any]]] = []
    depth: list[tuple[float, NDArray[Any]]] = []
    for topic in sorted({c.topic for c in reader.connections if c.msgtype == IMAGE_TYPE}):
        got_c: list[tuple[float, NDArray[Any]]] = []
        got_d: list[tuple[float, NDArray[Any]]] = []
        for m in _messages(reader, topic):
            img = _image_array(m)
            if img is not None:
                (got_c if img[0] == "colour" else got_d).append((_stamp(m.header), img[1]))
        if len(got_c) > len(colour):
            colour = got_c
        if len(got_d) > len(depth):
            depth = got_d
    if colour and not depth:
        notes.append("colour images but no depth images in the bag: no camera frames")
    if colour and depth:
        colour.sort(key=lambda x: x[0])
        depth.sort(key=lambda x: x[0])
        d_t = np.array([d[0] for d in depth])
        c_t = np.array([c[0] for c in colour])
        near = sync.nearest_indices(d_t, c_t)
        for (stamp, rgb), k in zip(colour, near, strict=True):
            if abs(d_t[k] - stamp) <= PAIR_TOL_S and depth[k][1].shape == rgb.shape[:2]:
                out.camera_frames.append(CameraFrame(stamp, rgb, depth=depth[k][1]))
        if len(out.camera_frames) < len(colour):
            notes.append(
                f"{len(colour) - len(out.camera_frames)} colour images had no depth image "
                f"within {PAIR_TOL_S} s (or of another size) and were skipped"
            )
    info = _busiest(reader, INFO_TYPE)
    if info is not None:
        for m in _messages(reader, info):
            k = np.asarray(m.k, dtype=np.float64).reshape(-1)
            if k.shape[0] == 9 and k[0] > 0 and k[4] > 0:
                out.camera = CameraIntrinsics(int(m.width), int(m.height), k[0], k[4], k[2], k[5])
            break
    return out


def fuse_imu(track: OdometryTrack, sensors: BagSensors, notes: list[str]) -> OdometryTrack:
    """The odometry track turned by the bag's gyro (bias from odometry standstills); unchanged without Imu."""
    if sensors.imu_t is None or sensors.imu_wz is None or sensors.imu_t.shape[0] < 2:
        return track
    moving = np.any(np.diff(track.poses, axis=0) != 0.0, axis=1)
    bt, bv = standstill_bias(sensors.imu_t, sensors.imu_wz, still_spans(track.stamps, moving))
    heading = gyro_heading(sensors.imu_t, sensors.imu_wz, track.stamps, bt, bv)
    bias = (
        f"bias {np.mean(bv):+.5f} rad/s from {bt.shape[0]} standstills"
        if bt.shape[0]
        else "bias 0 (no standstill)"
    )
    notes.append(f"odometry heading from the IMU gyro ({sensors.imu_t.shape[0]} samples, {bias})")
    return replace_heading(track, heading)
