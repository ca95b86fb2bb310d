"""Texture (floor colour) maps from RGB-D and stereo frames (the particle-filter SLAM reports).

Per frame: depth (RGB-D) or depth from disparity ``z = f s_u b / d`` (stereo) -> points in the
optical frame -> camera body -> robot -> world (:meth:`CameraModel.points_world`); points with
``|z_world| < floor_height`` are the floor (the RGB-D particle-filter report's threshold); their
pixels' colours are
accumulated into the grid cell under them. A cell's colour is the mean of every floor pixel that
landed in it. All steps are vectorised over pixels; accumulation is one ``np.bincount`` per
channel.

The grid follows :mod:`slam2d.maps.grid` (``[iy, ix]``, row 0 the lowest y) on the lattice of
cell size ``resolution`` through the world origin, and grows in blocks as frames arrive.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from slam2d.config import CameraConfig, TextureConfig
from slam2d.errors import InputError
from slam2d.maps.grid import GridSpec
from slam2d.sensors import sync
from slam2d.sensors.camera import CameraModel, pose_to_matrix3d
from slam2d.types import CameraFrame, Log, OdometryTrack, Trajectory

FloatArray = NDArray[np.float64]
UInt8Array = NDArray[np.uint8]

__all__ = [
    "TextureMap",
    "floor_points",
    "frame_depth",
    "texture_for_log",
    "texture_from_frames",
]

CHUNK = 64
UNKNOWN_COLOUR = (255, 255, 255)


def floor_points(
    model: CameraModel,
    rgb: ArrayLike,
    depth: ArrayLike,
    T_world_robot: ArrayLike,
    cfg: TextureConfig,
    depth_std: ArrayLike | None = None,
) -> tuple[FloatArray, UInt8Array]:
    """Floor points ``(M, 2)`` (world x, y in m) and their colours ``(M, 3)`` uint8 of one frame.

    ``rgb`` is ``(H, W, 3)`` uint8 registered to ``depth`` ``(H, W)`` (optical z, m; 0 or NaN: no
    measurement); ``T_world_robot`` a planar pose ``(3,)`` or a 4x4 transform. Pixels outside
    ``[cfg.min_depth, cfg.max_depth]`` are dropped, and, where ``depth_std`` ``(H, W)`` (m) is
    given, pixels whose depth noise moves their point horizontally by more than
    ``cfg.max_position_std_cells`` cells (one std).
    """
    img = np.asarray(rgb)
    if img.shape != (model.height, model.width, 3):
        raise ValueError(
            f"colour image {img.shape} does not match the camera ({model.height}, {model.width}, 3)"
        )
    T = np.asarray(T_world_robot, dtype=np.float64)
    T4 = pose_to_matrix3d(T) if T.shape == (3,) else T
    pts, valid = model.points_world(depth, T4)
    z_opt = np.asarray(depth, dtype=np.float64).reshape(-1)
    with np.errstate(invalid="ignore"):
        keep = (
            valid
            & (z_opt >= cfg.min_depth)
            & (z_opt <= cfg.max_depth)
            & (np.abs(pts[:, 2]) < cfg.floor_height)
        )
    if depth_std is not None:
        # a depth error dz moves the point along its viewing ray by dz * |ray| (ray scaled to z = 1)
        origin = (T4 @ model.T_robot_optical)[:2, 3]
        with np.errstate(invalid="ignore", divide="ignore"):
            horiz = np.hypot(pts[:, 0] - origin[0], pts[:, 1] - origin[1]) / z_opt
            std = np.asarray(depth_std, dtype=np.float64).reshape(-1) * horiz
            keep &= std <= cfg.max_position_std_cells * cfg.resolution
    return pts[keep, :2], img.reshape(-1, 3)[keep]


@dataclass
class TextureMap:
    """Mean floor colour per cell.

    Attributes:
        spec: grid geometry (metres).
        colour_sum: ``(H, W, 3)`` float64 sum of the colours of the pixels in each cell.
        count: ``(H, W)`` int64 number of pixels per cell (0: never seen).
    """

    spec: GridSpec
    colour_sum: FloatArray
    count: NDArray[np.int64]

    @classmethod
    def empty(cls, resolution: float) -> TextureMap:
        spec = GridSpec(resolution, 0.0, 0.0, 0, 0)
        return cls(spec, np.zeros((0, 0, 3)), np.zeros((0, 0), dtype=np.int64))

    def _grow(self, points: FloatArray) -> None:
        lo = points.min(axis=0)
        hi = points.max(axis=0)
        r = self.spec.resolution
        if self.spec.width == 0:
            ix0, iy0 = np.floor(lo / r).astype(np.int64) - 1
            ix1, iy1 = np.floor(hi / r).astype(np.int64) + 1
            new = GridSpec(r, ix0 * r, iy0 * r, int(ix1 - ix0 + 1), int(iy1 - iy0 + 1))
        else:
            new = self.spec.covering(float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1]), CHUNK)
            if new == self.spec:
                return
        s = np.zeros((*new.shape, 3))
        c = np.zeros(new.shape, dtype=np.int64)
        if self.spec.width > 0:
            dx, dy = self.spec.offset_in(new)
            h, w = self.spec.shape
            s[dy : dy + h, dx : dx + w] = self.colour_sum
            c[dy : dy + h, dx : dx + w] = self.count
        self.spec, self.colour_sum, self.count = new, s, c

    def add(self, points: ArrayLike, colours: ArrayLike) -> None:
        """Accumulate colours ``(N, 3)`` (0..255) at world points ``(N, 2)`` (m)."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        col = np.asarray(colours, dtype=np.float64).reshape(-1, 3)
        if p.shape[0] == 0:
            return
        self._grow(p)
        cells = self.spec.world_to_cell(p)
        flat = cells[:, 1] * self.spec.width + cells[:, 0]
        size = self.spec.width * self.spec.height
        self.count += np.bincount(flat, minlength=size).reshape(self.spec.shape)
        for ch in range(3):
            self.colour_sum[..., ch] += np.bincount(flat, weights=col[:, ch], minlength=size).reshape(
                self.spec.shape
            )

    def add_frame(
        self,
        model: CameraModel,
        rgb: ArrayLike,
        depth: ArrayLike,
        T_world_robot: ArrayLike,
        cfg: TextureConfig,
        depth_std: ArrayLike | None = None,
    ) -> int:
        """Add one registered RGB + depth frame seen from ``T_world_robot``; returns the floor pixels used."""
        pts, col = floor_points(model, rgb, depth, T_world_robot, cfg, depth_std)
        self.add(pts, col)
        return int(pts.shape[0])

    def coloured(self) -> NDArray[np.bool_]:
        """``(H, W)`` mask of cells that received at least one floor pixel."""
        return self.count > 0

    def mean_colour(self) -> FloatArray:
        """``(H, W, 3)`` mean colour (0..255) of each cell, NaN where never seen."""
        with np.errstate(invalid="ignore", divide="ignore"):
            return self.colour_sum / np.where(self.count > 0, self.count, np.nan)[..., None]

    def image(self) -> UInt8Array:
        """``(H, W, 3)`` uint8 image, +y up (first row the highest y); unseen cells white."""
        m = self.mean_colour()
        img = np.where(np.isfinite(m), np.rint(np.nan_to_num(m)), np.array(UNKNOWN_COLOUR, dtype=np.float64))
        return np.ascontiguousarray(img.astype(np.uint8)[::-1])


def frame_depth(
    model: CameraModel, frame: CameraFrame, cfg: TextureConfig
) -> tuple[FloatArray, FloatArray] | None:
    """Depth image (m) of a camera frame and its noise std (m), or None when it has neither.

    RGB-D: the depth, std ``cfg.depth_noise_k * z**2``. Stereo: ``z = f s_u b / d``, std
    ``z**2 * cfg.disparity_std / (f s_u b)`` (first-order propagation of the disparity noise); a
    frame with a right image but no disparity is matched first
    (:func:`slam2d.sensors.stereo.block_matching`, disparities up to ``f s_u b / min_depth``,
    std ``cfg.matched_disparity_std``).
    """
    if cfg.source in ("auto", "depth") and frame.depth is not None:
        z = np.asarray(frame.depth, dtype=np.float64)
        return z, cfg.depth_noise_k * z**2
    if cfg.source in ("auto", "disparity") and (frame.disparity is not None or frame.rgb_right is not None):
        if frame.disparity is not None:
            disparity = np.asarray(frame.disparity, dtype=np.float64)
            sd = cfg.disparity_std
        else:
            from slam2d.sensors.stereo import block_matching

            dmax = int(np.ceil(model.fx * model.baseline / max(cfg.min_depth, 1e-3)))
            disparity = block_matching(frame.rgb, frame.rgb_right, dmax)  # type: ignore[arg-type]
            sd = cfg.matched_disparity_std
        z = model.depth_from_disparity(disparity)
        return z, z**2 * sd / (model.fx * model.baseline)
    return None


def texture_from_frames(
    frames: Sequence[CameraFrame], poses: ArrayLike, model: CameraModel, cfg: TextureConfig
) -> TextureMap:
    """Texture map of camera ``frames`` seen from robot poses ``(K, 3)`` (world frame, one per frame)."""
    P = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    if P.shape[0] != len(frames):
        raise ValueError(f"{len(frames)} camera frames but {P.shape[0]} poses")
    tex = TextureMap.empty(cfg.resolution)
    for f, pose in zip(frames, P, strict=True):
        got = frame_depth(model, f, cfg)
        if got is not None:
            tex.add_frame(model, f.rgb, got[0], pose, cfg, got[1])
    return tex


def texture_for_log(
    log: Log, trajectory: Trajectory, camera: CameraConfig, cfg: TextureConfig
) -> tuple[TextureMap, dict[str, Any]]:
    """Texture map of a log's camera frames seen from an estimated trajectory.

    Each camera frame's robot pose is the trajectory interpolated at its stamp (SE(2) geodesic,
    :func:`slam2d.sensors.sync.interpolate_poses`); frames farther than ``cfg.max_sync_s`` from the
    nearest trajectory stamp (:func:`slam2d.sensors.sync.nearest_indices`) are skipped. Intrinsics
    come from the log where it has them, else from ``camera``. Returns the map and statistics.
    Raises :class:`InputError` if the log has no camera frames.
    """
    if not log.camera_frames:
        raise InputError(log.path, "no camera frames in the log: --texture needs RGB-D or stereo images")
    model = CameraModel.from_config(camera, log.camera)
    stamps = np.array([f.stamp for f in log.camera_frames])
    near = sync.nearest_indices(trajectory.stamps, stamps)
    ok = np.abs(trajectory.stamps[near] - stamps) <= cfg.max_sync_s
    track = OdometryTrack(trajectory.stamps, trajectory.poses)
    poses = sync.interpolate_poses(track, stamps[ok])[0]
    frames = [f for f, k in zip(log.camera_frames, ok, strict=True) if k]
    tex = texture_from_frames(frames, poses, model, cfg)
    stats = {
        "camera_frames": len(log.camera_frames),
        "frames_used": len(frames),
        "coloured_cells": int(tex.coloured().sum()),
        "resolution_m": cfg.resolution,
    }
    return tex, stats
