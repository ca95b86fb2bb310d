"""Simulated multi-sensor logs: wheel encoders, gyro, lidar and an RGB-D or stereo camera, each at
its own rate with realistic noise, written in the tabular layout (:mod:`slam2d.io.tabular`).

The truth trajectory is :func:`slam2d.sim.simulate.plan_trajectory` at the lidar rate
(``sim.rate_hz``) after ``fusion_sim.still_s`` seconds of standstill. Between two truth poses the
robot moves with a constant twist (the planner integrates a unicycle), so the SE(2) geodesic
interpolation of :func:`slam2d.sensors.sync.interpolate_poses` gives the exact truth at any time, and
the wheel arc lengths grow linearly within a step.

Sensor models (``FusionSimConfig``): encoder ticks are ``floor`` of the wheel's rolled distance
(with per-step multiplicative slip noise) over ``2 pi r / ticks_per_rev``; the true right wheel
is ``radius_asymmetry`` larger than the left and the log states one radius for both, off by
``radius_error`` (so wheel-only headings drift, as real ones do); the gyro measures the true
yaw rate plus a turn-on bias, a bias random walk and white noise; every sensor's stamps carry
Gaussian jitter. Every random draw comes from ``np.random.default_rng(sim.seed)`` in a fixed order.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from slam2d import geometry
from slam2d.config import FusionSimConfig, SimConfig, SlamConfig
from slam2d.io.tabular import TabularLog, write_tabular
from slam2d.io.world_files import save_world, write_world_png
from slam2d.motion.differential import WheelGeometry
from slam2d.sensors.camera import CameraModel
from slam2d.sensors.sync import interpolate_poses
from slam2d.sim.camera import render_frame
from slam2d.sim.simulate import T0, plan_trajectory, simulate_scans
from slam2d.sim.worlds import World, make_world
from slam2d.types import FloatArray, OdometryTrack, Trajectory

__all__ = ["MultiSensorSim", "simulate_multisensor", "write_multisensor"]


@dataclass(frozen=True, eq=False)
class MultiSensorSim:
    """A simulated multi-sensor run.

    Attributes:
        log: the tabular log (what a robot would record).
        world: the truth world.
        truth: true robot poses at the lidar stamps (world frame).
        truth_track: the truth at the planner's steps (an exact interpolation basis for any time).
    """

    log: TabularLog
    world: World
    truth: Trajectory
    truth_track: OdometryTrack

    def truth_at(self, stamps: FloatArray) -> FloatArray:
        """True poses ``(K, 3)`` at any ``stamps`` (s) inside the run."""
        return interpolate_poses(self.truth_track, stamps)[0]


def _stamps(rng: np.random.Generator, t0: float, t1: float, hz: float, jitter: float) -> FloatArray:
    """Sample times at ``hz`` over ``[t0, t1]`` with Gaussian jitter (clipped to 0.3 periods); the
    first sample is exactly at ``t0``, so every sensor starts with the encoders."""
    base = t0 + np.arange(int(np.floor((t1 - t0) * hz)) + 1) / hz
    j = np.clip(jitter * rng.standard_normal(base.shape[0]), -0.3 / hz, 0.3 / hz)
    j[0] = 0.0
    return np.asarray(np.clip(base + j, t0, t1), dtype=np.float64)


def _truth_track(moving: FloatArray, sc: SimConfig, fc: FusionSimConfig) -> OdometryTrack:
    """Truth poses at the lidar rate from ``T0``: ``fc.still_s`` of standstill, then ``moving``."""
    n_still = int(round(fc.still_s * sc.rate_hz))
    poses = np.concatenate([np.repeat(moving[:1], n_still, axis=0), moving])
    stamps = T0 + np.arange(poses.shape[0]) / sc.rate_hz
    return OdometryTrack(stamps, poses)


def _encoder_ticks(
    rng: np.random.Generator, fc: FusionSimConfig, track: OdometryTrack, twist: FloatArray
) -> tuple[FloatArray, list[NDArray[np.int64]], WheelGeometry]:
    """Encoder stamps, cumulative ``[left, right]`` ticks with slip noise, and the wheel geometry
    the log states (radii off by ``radius_error``)."""
    # arc lengths from the twist of every planner step (exact for constant twist)
    stamps = track.stamps
    half = 0.5 * fc.wheel_base
    arc_l = np.concatenate([[0.0], np.cumsum(twist[:, 0] - half * twist[:, 2])])
    arc_r = np.concatenate([[0.0], np.cumsum(twist[:, 0] + half * twist[:, 2])])
    enc_t = _stamps(rng, T0, float(stamps[-1]), fc.encoder_hz, fc.stamp_jitter)
    counts = []
    for arc, radius in ((arc_l, fc.wheel_radius), (arc_r, fc.wheel_radius * (1.0 + fc.radius_asymmetry))):
        per_tick = 2.0 * np.pi * radius / fc.ticks_per_rev
        d = np.diff(np.interp(enc_t, stamps, arc))
        d = d * (1.0 + fc.wheel_slip * rng.standard_normal(d.shape[0]))
        s = np.concatenate([[0.0], np.cumsum(d)])
        counts.append(np.floor(s / per_tick + 1e-9).astype(np.int64))
    r_log = fc.wheel_radius * (1.0 + fc.radius_error)
    wheels = WheelGeometry(float(fc.ticks_per_rev), r_log, r_log, fc.wheel_base)
    return enc_t, counts, wheels


def _gyro_rates(
    rng: np.random.Generator, sc: SimConfig, fc: FusionSimConfig, track: OdometryTrack, twist: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Gyro stamps and yaw rates: the true rate (constant within a planner step) + bias + bias walk
    + white noise."""
    stamps = track.stamps
    gyro_t = _stamps(rng, T0, float(stamps[-1]), fc.gyro_hz, fc.stamp_jitter)
    rate = twist[:, 2] * sc.rate_hz
    step = np.clip(np.searchsorted(stamps, gyro_t, side="right") - 1, 0, rate.shape[0] - 1)
    dt = np.diff(gyro_t, prepend=gyro_t[0])
    walk = np.cumsum(fc.gyro_bias_walk * np.sqrt(dt) * rng.standard_normal(gyro_t.shape[0]))
    wz = rate[step] + fc.gyro_bias + walk + fc.gyro_noise * rng.standard_normal(gyro_t.shape[0])
    return gyro_t, wz


def _add_camera(
    log: TabularLog, cfg: SlamConfig, world: World, track: OdometryTrack, rng: np.random.Generator
) -> None:
    """Render the camera frames (``fusion_sim.camera``: RGB-D, stereo disparity or an image pair)
    at their own jittered stamps and set them, with the intrinsics, on ``log``."""
    fc = cfg.fusion_sim
    model = CameraModel.from_config(cfg.camera)
    cam_t = _stamps(rng, T0, float(track.stamps[-1]), fc.camera_hz, fc.stamp_jitter)
    cam_poses = interpolate_poses(track, cam_t)[0]
    rgb, meas, rights = [], [], []
    right_model = model.right_camera()
    for pose in cam_poses:
        fr = render_frame(
            world,
            model,
            pose,
            rng,
            depth_noise_k=fc.depth_noise_k,
            disparity_noise=fc.disparity_noise,
            colour_noise=fc.colour_noise,
        )
        rgb.append(fr.rgb)
        meas.append(fr.depth if fc.camera == "rgbd" else fr.disparity)
        if fc.camera == "stereo_pair":
            rights.append(render_frame(world, right_model, pose, rng, colour_noise=fc.colour_noise).rgb)
    log.camera_t = cam_t
    log.camera_rgb = np.stack(rgb)
    stack: NDArray[np.float32] = np.stack(meas).astype(np.float32)
    if fc.camera == "rgbd":
        log.camera_depth = stack
    elif fc.camera == "stereo":
        log.camera_disparity = stack
    else:
        log.camera_rgb_right = np.stack(rights)
    if fc.camera != "rgbd":
        log.camera_baseline = model.baseline
    log.camera_intrinsics = np.array([model.fx, model.fy, model.cx, model.cy])


def simulate_multisensor(cfg: SlamConfig | None = None) -> MultiSensorSim:
    """Simulate a multi-sensor log from ``cfg.sim`` (world, trajectory, lidar), ``cfg.fusion_sim``
    (rates, noise) and ``cfg.camera`` (intrinsics, mounting). Same config, same result."""
    cfg = SlamConfig() if cfg is None else cfg
    sc, fc = cfg.sim, cfg.fusion_sim
    rng = np.random.default_rng(sc.seed)
    world = make_world(sc, rng)
    track = _truth_track(plan_trajectory(world, sc, rng), sc, fc)
    twist = geometry.log_map(geometry.between(track.poses[:-1], track.poses[1:]))
    enc_t, counts, wheels = _encoder_ticks(rng, fc, track, twist)
    gyro_t, wz = _gyro_rates(rng, sc, fc, track, twist)

    # lidar at its own (jittered) stamps
    lidar_t = _stamps(rng, T0, float(track.stamps[-1]), sc.rate_hz, fc.stamp_jitter)
    truth_l = interpolate_poses(track, lidar_t)[0]
    ranges, angles, t_rl = simulate_scans(world, truth_l, sc, rng)

    log = TabularLog(
        encoder_t=enc_t,
        encoder_left=counts[0],
        encoder_right=counts[1],
        wheels=wheels,
        lidar_t=lidar_t,
        lidar_ranges=ranges,
        lidar_angles=angles,
        lidar_range_min=0.0,
        lidar_range_max=sc.max_range,
        T_robot_laser=t_rl,
        gyro_t=gyro_t,
        gyro_wz=wz,
    )
    if fc.camera_hz > 0:
        _add_camera(log, cfg, world, track, rng)
    return MultiSensorSim(log, world, Trajectory(lidar_t, truth_l), track)


def write_multisensor(
    result: MultiSensorSim, out_dir: str | os.PathLike[str], cfg: SlamConfig
) -> dict[str, Path]:
    """Write ``log.npz`` (tabular), ``truth.tum`` (truth at the lidar stamps), ``world.npz``,
    ``world.png`` and ``sim.json`` (the configuration) into ``out_dir``, each atomically."""
    from slam2d.io.atomic import atomic_write_text
    from slam2d.io.trajectory import write_tum

    d = Path(out_dir)
    d.mkdir(parents=True, exist_ok=True)
    paths = {
        "log": d / "log.npz",
        "truth": d / "truth.tum",
        "world": d / "world.npz",
        "image": d / "world.png",
        "config": d / "sim.json",
    }
    write_tabular(paths["log"], result.log)
    write_tum(paths["truth"], result.truth)
    save_world(result.world, paths["world"])
    write_world_png(result.world, paths["image"])
    keep = {k: cfg.model_dump(mode="json")[k] for k in ("sim", "fusion_sim", "camera")}
    atomic_write_text(paths["config"], json.dumps(keep, indent=2, sort_keys=True) + "\n")
    return paths
