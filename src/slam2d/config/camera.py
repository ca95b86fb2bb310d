"""The camera and the texture (floor colour) maps built from its frames."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from slam2d.config.base import Section


class CameraConfig(Section):
    """Pinhole camera of the texture maps: the RGB-D camera, or the left camera of a stereo pair.
    Intrinsics in pixels; the mounting pose of the camera body frame (x forward,
    y left, z up) in the robot base frame (z up from the floor) in metres and degrees
    (roll about x, pitch about y: positive looks down, yaw about z). Logs that carry their own
    intrinsics (ROS CameraInfo, tabular ``camera_K``) override fx, fy, cx, cy, width, height.
    """

    width: int = Field(640, ge=2, le=10000, description="image width, pixels")
    height: int = Field(480, ge=2, le=10000, description="image height, pixels")
    fx: float = Field(525.0, gt=0.0, description="focal length f*s_u, pixels")
    fy: float = Field(525.0, gt=0.0, description="focal length f*s_v, pixels")
    cx: float | None = Field(None, description="principal point u, pixels (None: the image centre)")
    cy: float | None = Field(None, description="principal point v, pixels (None: the image centre)")
    baseline: float = Field(0.12, gt=0.0, le=5.0, description="stereo baseline b (m): d = f s_u b / z")
    x: float = Field(0.15, ge=-5.0, le=5.0, description="camera position in the robot frame, m")
    y: float = Field(0.0, ge=-5.0, le=5.0)
    z: float = Field(0.6, gt=0.0, le=5.0, description="height of the camera above the floor, m")
    roll_deg: float = Field(0.0, ge=-180.0, le=180.0)
    pitch_deg: float = Field(25.0, ge=-90.0, le=90.0, description="tilt, positive looks down")
    yaw_deg: float = Field(0.0, ge=-180.0, le=180.0)


class TextureConfig(Section):
    """Texture (floor colour) map from RGB-D or stereo frames."""

    resolution: float = Field(0.05, gt=0.0, le=10.0, description="texture cell size, metres")
    floor_height: float = Field(
        0.1, gt=0.0, le=2.0, description="points with |z| below this (m, world frame) count as floor"
    )
    min_depth: float = Field(0.3, ge=0.0, description="pixels closer than this (m, optical z) are ignored")
    max_depth: float = Field(4.0, gt=0.0, description="pixels farther than this (m) are ignored")
    depth_noise_k: float = Field(
        1.6e-3, ge=0.0, description="RGB-D depth noise: std k * z**2 (m), Kinect-class sensors 1.6e-3 / m"
    )
    disparity_std: float = Field(0.25, ge=0.0, description="stereo disparity noise std, pixels")
    matched_disparity_std: float = Field(
        0.5,
        ge=0.0,
        description="std (px) of the disparities slam2d's block matcher computes from stereo pairs",
    )
    max_position_std_cells: float = Field(
        1.0,
        gt=0.0,
        description="pixels whose depth noise moves their floor point by more than this many cells "
        "(1 std) are ignored: far stereo pixels",
    )
    source: Literal["auto", "depth", "disparity"] = Field(
        "auto", description="depth image (RGB-D) or disparity (stereo); auto: whichever a frame has"
    )
    max_sync_s: float = Field(
        0.1, gt=0.0, description="camera frames farther than this (s) from any scan are skipped"
    )

    @model_validator(mode="after")
    def _check(self) -> TextureConfig:
        if self.max_depth <= self.min_depth:
            raise ValueError("max_depth must exceed min_depth")
        return self
