"""The simulators: ``slam2d simulate`` / ``demo`` (``sim``) and the multi-sensor log (``fusion_sim``)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, field_validator

from slam2d.config.base import Section

SENSOR_NAMES: tuple[str, ...] = (
    "sick_lms200",
    "polaroid_6500",
    "sharp_gp2d12",
    "hokuyo_urg04lx",
    "ir_ring5",
    "laser_ring5",
    "bearing_only",
    "range_only",
)
"""The keys of the sensor catalogue :mod:`slam2d.sensors.specs`, in catalogue order (``sim.sensor``);
the catalogue checks that it holds exactly these."""


class SimConfig(Section):
    """Simulated world, robot and sensor for ``slam2d simulate`` and ``slam2d demo``."""

    world: Literal["office", "random", "corridor"] = "office"
    office_tiles: int = Field(
        1,
        ge=1,
        le=20,
        description="world=office: a building of N x N office floors (30 m x 20 m each, drawn one after "
        "another) side by side, joined corridor to corridor and room to room; 1: one floor",
    )
    seed: int = 0
    world_resolution: float = Field(0.05, gt=0.0, le=1.0, description="truth-grid cell size, metres")
    density: float = Field(0.1, ge=0.0, le=0.9, description="occupied fraction for the random world")
    steps: int = Field(2400, ge=2, description="number of scans to simulate")
    rate_hz: float = Field(10.0, gt=0.0, description="scan (and odometry) rate")
    speed: float = Field(0.5, gt=0.0, le=5.0, description="cruise speed, m/s")
    turn_rate: float = Field(0.8, gt=0.0, le=10.0, description="maximum yaw rate, rad/s")
    odom_alpha1: float = Field(0.05, ge=0.0)
    odom_alpha2: float = Field(0.02, ge=0.0)
    odom_alpha3: float = Field(0.05, ge=0.0)
    odom_alpha4: float = Field(0.01, ge=0.0)
    odom_trans_bias: float = Field(
        0.0, ge=-0.5, le=0.5, description="systematic odometry scale error (0.01: reports 1% too far)"
    )
    odom_rot_bias: float = Field(0.0, ge=-1.0, le=1.0, description="systematic yaw drift, rad per metre")
    laser_offset_x: float = Field(0.0, ge=-2.0, le=2.0, description="laser mount ahead of the base, metres")
    laser_offset_y: float = Field(0.0, ge=-2.0, le=2.0, description="laser mount left of the base, metres")
    laser_yaw_deg: float = Field(
        0.0, ge=-180.0, le=180.0, description="laser mount yaw on the base (its 0-degree beam), degrees"
    )
    laser_upside_down: bool = Field(
        False,
        description="laser mounted flipped (roll 180 degrees): it reports its beams in mirrored order "
        "(angles increasing clockwise); only a ROS bag can express it (slam2d simulate --format rosbag)",
    )
    odom_fault: Literal["none", "freeze_turn", "jump", "wheel_scale"] = Field(
        "none",
        description="an injected odometry fault (sim/simulate.inject_odometry_fault): freeze_turn: the "
        "odometry holds its value for odom_fault_duration scans over a turn of odom_fault_turn_deg; jump: "
        "the odometry pose jumps by odom_fault_jump m at scan odom_fault_start; wheel_scale: one wheel's "
        "travel is scaled by odom_fault_wheel_scale (differential drive, odom_wheel_base) from that scan",
    )
    odom_fault_start: int = Field(
        300, ge=1, description="scan index the fault starts at (freeze_turn: the first turn at or after it)"
    )
    odom_fault_duration: int = Field(
        30, ge=0, description="freeze_turn / wheel_scale: scans the fault lasts (wheel_scale 0: to the end)"
    )
    odom_fault_turn_deg: float = Field(
        20.0, gt=0.0, le=180.0, description="freeze_turn: the frozen stretch holds a turn of this much (deg)"
    )
    odom_fault_jump: float = Field(1.0, ge=0.0, le=100.0, description="jump: its size (m)")
    odom_fault_jump_deg: float = Field(
        0.0, description="jump: its direction in the odometry frame (deg from the odometry frame's +x)"
    )
    odom_fault_wheel_scale: float = Field(
        1.1, gt=0.0, le=2.0, description="wheel_scale: the faulty wheel reports this times its travel"
    )
    odom_fault_wheel: Literal["left", "right"] = Field("right", description="wheel_scale: the faulty wheel")
    odom_wheel_base: float = Field(
        0.5, gt=0.0, le=5.0, description="wheel_scale: distance between the wheels (m)"
    )
    beams: int = Field(181, ge=1)
    fov_deg: float = Field(180.0, gt=0.0, le=360.0)
    max_range: float = Field(12.0, gt=0.0)
    range_noise: float = Field(0.01, ge=0.0, description="range noise standard deviation, metres")
    trajectory: Literal["explore", "wall_follow"] = Field(
        "explore",
        description="explore: plan paths to unseen places, keeping ~1 m from walls; wall_follow: follow"
        " walls at wall_distance (a short-range sensor's trajectory, e.g. sim.sensor=ir_ring5)",
    )
    wall_distance: float = Field(
        0.4, ge=0.35, le=2.0, description="wall_follow: distance (m) kept from the followed wall"
    )
    wall_side: Literal["right", "left", "either"] = Field(
        "either", description="wall_follow: the followed wall's side ('either': drawn from sim.seed)"
    )
    sensor: str = Field(
        "lidar",
        description="'lidar' (the beams/fov_deg/max_range/range_noise above) or a sensor of "
        "slam2d.sensors.specs (e.g. ir_ring5): its beams, range, noise and misclassifications",
    )

    @field_validator("sensor")
    @classmethod
    def _check_sensor(cls, name: str) -> str:
        if name != "lidar" and name not in SENSOR_NAMES:
            raise ValueError(f"unknown sensor '{name}' (valid: lidar, {', '.join(SENSOR_NAMES)})")
        return name

    @property
    def odom_alphas(self) -> tuple[float, float, float, float]:
        return (self.odom_alpha1, self.odom_alpha2, self.odom_alpha3, self.odom_alpha4)


class FusionSimConfig(Section):
    """Multi-sensor simulation (``slam2d simulate --format tabular``): encoders, gyro, lidar and camera
    at their own rates, from the truth trajectory of ``sim``. Defaults are realistic for a small
    indoor robot with a MEMS gyro and a Kinect-class RGB-D camera."""

    encoder_hz: float = Field(50.0, gt=0.0, description="wheel encoder rate")
    gyro_hz: float = Field(200.0, gt=0.0, description="gyro rate")
    camera_hz: float = Field(0.5, ge=0.0, description="camera frame rate (0: no camera)")
    camera: Literal["rgbd", "stereo", "stereo_pair"] = Field(
        "rgbd",
        description="what the camera records: RGB-D, stereo disparity, or left + right images",
    )
    stamp_jitter: float = Field(0.001, ge=0.0, description="std (s) of the time-stamp jitter")
    still_s: float = Field(2.0, ge=0.0, description="the robot stands still this long (s) at the start")
    ticks_per_rev: int = Field(4096, ge=1, description="encoder ticks per wheel revolution")
    wheel_radius: float = Field(0.1, gt=0.0, description="true wheel radius, m")
    wheel_base: float = Field(0.4, gt=0.0, description="distance between the wheels, m")
    radius_error: float = Field(
        0.002, ge=-0.1, le=0.1, description="relative error of the wheel radii written in the log"
    )
    radius_asymmetry: float = Field(
        0.003,
        ge=-0.1,
        le=0.1,
        description="the true right wheel is this much (relative) larger than the left",
    )
    wheel_slip: float = Field(
        0.01, ge=0.0, description="relative std of each wheel's distance per encoder step"
    )
    gyro_noise: float = Field(
        0.0015, ge=0.0, description="white gyro noise std per sample, rad/s (0.009 deg/s/sqrt(Hz) at 200 Hz)"
    )
    gyro_bias: float = Field(0.01, description="gyro turn-on bias, rad/s")
    gyro_bias_walk: float = Field(2e-5, ge=0.0, description="gyro bias random walk, rad/s per sqrt(s)")
    depth_noise_k: float = Field(1.6e-3, ge=0.0, description="RGB-D depth noise std k * z**2, 1/m")
    disparity_noise: float = Field(0.25, ge=0.0, description="stereo disparity noise std, px")
    colour_noise: float = Field(3.0, ge=0.0, description="colour noise std, levels")
