"""Pinhole camera geometry for RGB-D and stereo frames.

Frames:

* ``optical``: x right, y down, z forward (the image axes; depth is the optical z);
* ``camera``: the camera body frame, x forward, y left, z up (the robot's axes, rotated by the
  mounting angles);
* ``robot``: the robot base frame, z up from the floor (z = 0 is the floor plane);
* ``world``: the map frame; a planar robot pose ``(x, y, theta)`` lifts to 3D with z = 0.

``T_a_b`` are 4x4 homogeneous transforms mapping b-coordinates into a. Pixel ``(u, v)`` is the
column and row of the pixel centre (``u`` along x, ``v`` along y of the optical frame). The
stereo model (the particle-filter SLAM stereo report) is::

    [u_L, v_L, d]^T = [[f s_u, 0, c_u, 0], [0, f s_v, c_v, 0], [0, 0, 0, f s_u b]] [x, y, z, 1]^T / z

so ``d = u_L - u_R = f s_u b / z`` and depth from disparity is ``z = f s_u b / d``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from slam2d.config import CameraConfig
from slam2d.types import CameraIntrinsics

FloatArray = NDArray[np.float64]

R_OPTICAL_CAMERA: FloatArray = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])
"""Rotation ``oRr`` taking camera-body coordinates (x fwd, y left, z up) into the optical frame."""

__all__ = [
    "R_OPTICAL_CAMERA",
    "CameraIntrinsics",
    "CameraModel",
    "pose_to_matrix3d",
    "transform3d",
]


def pose_to_matrix3d(pose: ArrayLike) -> FloatArray:
    """4x4 ``T_world_robot`` of a planar pose ``(x, y, theta)`` (z = 0, no roll or pitch)."""
    p = np.asarray(pose, dtype=np.float64).reshape(3)
    c, s = np.cos(p[2]), np.sin(p[2])
    m = np.eye(4)
    m[:2, :2] = [[c, -s], [s, c]]
    m[0, 3], m[1, 3] = p[0], p[1]
    return m


def transform3d(T: FloatArray, points: ArrayLike) -> FloatArray:
    """Apply a 4x4 transform to ``(N, 3)`` points."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    return p @ T[:3, :3].T + T[:3, 3]


@dataclass(frozen=True, eq=False)
class CameraModel:
    """Intrinsics (pixels), stereo baseline (m) and mounting ``T_robot_camera`` (4x4) of a camera.

    Attributes:
        width, height: image size in pixels.
        fx, fy: focal lengths ``f s_u``, ``f s_v`` in pixels.
        cx, cy: principal point in pixels.
        baseline: stereo baseline ``b`` in metres (unused for RGB-D).
        T_robot_camera: ``(4, 4)`` pose of the camera body frame in the robot base frame.
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    baseline: float
    T_robot_camera: FloatArray

    @classmethod
    def from_config(cls, cfg: CameraConfig, intrinsics: CameraIntrinsics | None = None) -> CameraModel:
        """The model described by a :class:`CameraConfig` (principal point defaults to the centre).

        ``intrinsics`` from a log replace the configured ones (and the baseline where given); the
        mounting pose always comes from the configuration.
        """
        if intrinsics is not None:
            base = cfg.baseline if intrinsics.baseline is None else intrinsics.baseline
            cfg = cfg.model_copy(
                update={
                    "width": intrinsics.width,
                    "height": intrinsics.height,
                    "fx": intrinsics.fx,
                    "fy": intrinsics.fy,
                    "cx": intrinsics.cx,
                    "cy": intrinsics.cy,
                    "baseline": base,
                }
            )
        rot = Rotation.from_euler("xyz", [cfg.roll_deg, cfg.pitch_deg, cfg.yaw_deg], degrees=True)
        T = np.eye(4)
        T[:3, :3] = rot.as_matrix()
        T[:3, 3] = (cfg.x, cfg.y, cfg.z)
        cx = (cfg.width - 1) / 2.0 if cfg.cx is None else cfg.cx
        cy = (cfg.height - 1) / 2.0 if cfg.cy is None else cfg.cy
        return cls(cfg.width, cfg.height, cfg.fx, cfg.fy, float(cx), float(cy), cfg.baseline, T)

    def right_camera(self) -> CameraModel:
        """The right camera of the rectified stereo pair: the same intrinsics, ``baseline`` m to the
        right (camera body -y), so a point's disparity is ``u_L - u_R = f s_u b / z``."""
        shift = np.eye(4)
        shift[1, 3] = -self.baseline
        return CameraModel(
            self.width,
            self.height,
            self.fx,
            self.fy,
            self.cx,
            self.cy,
            self.baseline,
            self.T_robot_camera @ shift,
        )

    @property
    def T_robot_optical(self) -> FloatArray:
        """``(4, 4)`` pose of the optical frame in the robot base frame."""
        T = np.eye(4)
        T[:3, :3] = R_OPTICAL_CAMERA.T
        return self.T_robot_camera @ T

    def pixel_grid(self) -> tuple[FloatArray, FloatArray]:
        """Pixel-centre coordinates ``u`` (column) and ``v`` (row), each ``(height, width)``."""
        v, u = np.mgrid[0 : self.height, 0 : self.width]
        return u.astype(np.float64), v.astype(np.float64)

    def rays_optical(self) -> FloatArray:
        """``(height*width, 3)`` viewing rays of the pixels in the optical frame, scaled to z = 1.

        A point at depth ``z`` (optical z, metres) seen by a pixel is ``z * ray``.
        """
        u, v = self.pixel_grid()
        x = (u.reshape(-1) - self.cx) / self.fx
        y = (v.reshape(-1) - self.cy) / self.fy
        return np.stack([x, y, np.ones_like(x)], axis=1)

    def backproject(self, depth: ArrayLike) -> tuple[FloatArray, NDArray[np.bool_]]:
        """Optical-frame points ``(height*width, 3)`` of a depth image ``(height, width)`` (m).

        Returns the points (NaN where invalid) and the mask of valid pixels (finite depth > 0),
        in row-major pixel order.
        """
        z = np.asarray(depth, dtype=np.float64)
        if z.shape != (self.height, self.width):
            raise ValueError(f"depth image {z.shape} does not match the camera ({self.height}, {self.width})")
        zf = z.reshape(-1)
        with np.errstate(invalid="ignore"):
            valid = np.isfinite(zf) & (zf > 0.0)
        pts = self.rays_optical() * np.where(valid, zf, np.nan)[:, None]
        return pts, valid

    def project(self, points_optical: ArrayLike) -> FloatArray:
        """The stereo projection: ``(N, 3)`` optical points -> ``(N, 3)`` ``(u_L, v_L, d)``."""
        p = np.asarray(points_optical, dtype=np.float64).reshape(-1, 3)
        z = p[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = self.fx * p[:, 0] / z + self.cx
            v = self.fy * p[:, 1] / z + self.cy
            d = self.fx * self.baseline / z
        return np.stack([u, v, d], axis=1)

    def depth_from_disparity(self, disparity: ArrayLike) -> FloatArray:
        """Depth ``z = f s_u b / d`` (m) of a disparity image (pixels); NaN where ``d <= 0`` or not finite."""
        d = np.asarray(disparity, dtype=np.float64)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(np.isfinite(d) & (d > 0.0), self.fx * self.baseline / d, np.nan)

    def disparity_from_depth(self, depth: ArrayLike) -> FloatArray:
        """Disparity ``d = f s_u b / z`` (pixels) of a depth image (m); NaN where ``z <= 0`` or not finite."""
        z = np.asarray(depth, dtype=np.float64)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(np.isfinite(z) & (z > 0.0), self.fx * self.baseline / z, np.nan)

    def points_world(
        self, depth: ArrayLike, T_world_robot: FloatArray
    ) -> tuple[FloatArray, NDArray[np.bool_]]:
        """World points ``(height*width, 3)`` of a depth image seen from robot pose ``T_world_robot``.

        Optical frame -> camera body -> robot -> world (the RGB-D report's chain). Returns the points and
        the valid-pixel mask, row-major.
        """
        pts, valid = self.backproject(depth)
        return transform3d(T_world_robot @ self.T_robot_optical, pts), valid
