"""Scan tracking of a localized robot against the old map and a rolling local map of its recent
scans (slam_toolbox's localization mode; Cartographer's pure localization).

Each scan (fused to one point per ``localize.track_cell``) is registered by point-to-line ICP
(:func:`~slam2d.matching.icp.icp_point_to_line`) from the previous tracked pose carried by the
odometry, against one target cloud: (a) the old map's occupied cells within
``track_map_radius`` of the robot (cell centres with PCA normals) and (b) the rolling local map,
the last ``track_keyframes`` keyframe scans (one every ``keyframe_d`` m or
``keyframe_a_deg``) at their tracked poses, fused into ``track_cell`` cells. Where the old map
shows the place, (a) pins the pose globally; where it does not (a room the first visit never
saw), (b) keeps the scan-to-scan accuracy. The rolling map lives only here: it is never written
into the map, and scans drop out of it as the robot moves on.

A registration is accepted as the graph's tracking accepts one
(:func:`~slam2d.matching.verify.verify`: inlier ratio, RMS residual, bounded correction); a
failure falls back to a wide ICP pass, then to the odometry prediction.

:meth:`ScanTracker.old_fit` is the fraction of a scan's points within ``fit_distance`` of an
occupied cell of the old map: the watchdog's measure of whether the old map explains the scan.

Frames: poses are the robot base in the map frame (m, m, rad); scans enter in the robot frame.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from slam2d.config import LocalizeConfig
from slam2d.geometry import between, compose, estimate_normals, transform_points, wrap_angle
from slam2d.localization.likelihood_field import LikelihoodField
from slam2d.matching.icp import IcpResult, icp_point_to_line
from slam2d.matching.local_maps import fuse_cells
from slam2d.matching.nearest import PointGrid
from slam2d.matching.verify import verify

FloatArray = NDArray[np.float64]

__all__ = ["OldMap", "ScanTracker", "TrackStep", "old_map_points"]

#: fewest scan / target points a registration needs
MIN_POINTS = 20


@dataclass(frozen=True, eq=False)
class OldMap:
    """The old map as a cloud: occupied cell centres ``points`` ``(K, 2)`` (map frame, m) and
    their unit PCA ``normals`` ``(K, 2)``."""

    points: FloatArray
    normals: FloatArray


def old_map_points(field: LikelihoodField, normal_neighbours: int = 8) -> OldMap:
    """The occupied cells of ``field``'s map as points with normals (any ROS map image works)."""
    occ = np.argwhere(field.distance <= 1e-6)[:, ::-1]  # (ix, iy) of the occupied cells
    pts = field.spec.cell_to_world(occ).astype(np.float64).reshape(-1, 2)
    nrm = estimate_normals(pts, normal_neighbours) if pts.shape[0] > normal_neighbours else np.zeros_like(pts)
    return OldMap(pts, nrm)


@dataclass(frozen=True)
class TrackStep:
    """One tracked scan: its pose ``(3,)``, whether a registration was accepted, and the old
    map's fit of the scan there (:meth:`ScanTracker.old_fit`)."""

    pose: FloatArray
    matched: bool
    old_fit: float


class ScanTracker:
    """Tracks the robot by scan matching against the old map and the rolling local map."""

    def __init__(self, old: OldMap, field: LikelihoodField, cfg: LocalizeConfig) -> None:
        self.old = old
        self.field = field
        self.cfg = cfg
        self.pose: FloatArray | None = None
        self.prev_odom: FloatArray | None = None
        self._keys: deque[FloatArray] = deque(maxlen=cfg.track_keyframes)
        self._last_key: FloatArray | None = None
        self._target: tuple[FloatArray, FloatArray, PointGrid] | None = None
        self._dirty = True
        self.matched = 0
        self.failed = 0
        w = np.diag([cfg.track_prior_xy, cfg.track_prior_xy, np.deg2rad(cfg.track_prior_yaw_deg)]) ** 2
        self._prior_w = cfg.track_point_std**2 * np.linalg.inv(w)

    @property
    def active(self) -> bool:
        return self.pose is not None

    def reset(self, pose: ArrayLike | None, odom: ArrayLike | None = None) -> None:
        """Start tracking at ``pose`` ``(3,)`` (or stop, ``None``) with an empty rolling map."""
        self.pose = None if pose is None else np.asarray(pose, dtype=np.float64).reshape(3).copy()
        self.prev_odom = None if odom is None else np.asarray(odom, dtype=np.float64).copy()
        self._keys.clear()
        self._last_key = None
        self._dirty = True

    def old_fit(self, points: FloatArray, pose: ArrayLike, distance: float | None = None) -> float:
        """Fraction of ``points`` ``(M, 2)`` (robot frame) at ``pose`` within ``distance`` (m;
        default ``fit_distance``) of an occupied cell of the old map (0 for no points)."""
        if points.shape[0] == 0:
            return 0.0
        f = self.field
        c = f.spec.world_to_cell(transform_points(np.asarray(pose, dtype=np.float64), points))
        inside = f.spec.contains(c)
        near = np.zeros(c.shape[0], dtype=bool)
        near[inside] = (
            f.distance[c[inside, 1], c[inside, 0]]
            <= (self.cfg.fit_distance if distance is None else distance) + 1e-6
        )
        return float(near.mean())

    def step(self, hits: FloatArray, odom: ArrayLike) -> TrackStep:
        """Track the scan ``hits`` ``(M, 2)`` (robot frame) seen at odometry ``odom`` ``(3,)``."""
        assert self.pose is not None, "reset() first"
        od = np.asarray(odom, dtype=np.float64)
        predicted = self.pose if self.prev_odom is None else compose(self.pose, between(self.prev_odom, od))
        src, _ = fuse_cells(hits, self.cfg.track_cell)
        res = self._register(src, predicted)
        pose = predicted if res is None else res.pose
        pose = np.array([pose[0], pose[1], float(wrap_angle(pose[2]))])
        self.matched += res is not None
        self.failed += res is None
        self.pose, self.prev_odom = pose, od
        if res is not None:  # an unmatched scan's pose is a guess: it stays out of the rolling map
            self._add_keyframe(src, pose)
        return TrackStep(pose.copy(), res is not None, self.old_fit(src, pose))

    def _register(self, src: FloatArray, predicted: FloatArray) -> IcpResult | None:
        """The accepted ICP result from ``predicted`` (tight pass, else wide then tight), or None."""
        if self._dirty or self._target is None:
            self._build_target(predicted)
        t = self._target
        if t is None or t[0].shape[0] < MIN_POINTS or src.shape[0] < MIN_POINTS:
            return None
        c = self.cfg

        def run(start: FloatArray, distance: float) -> IcpResult:
            return icp_point_to_line(
                src,
                t[0],
                t[1],
                t[2],
                start,
                distance,
                max_iterations=c.track_iterations,
                prior=(predicted, self._prior_w),
                prior_ratio=c.track_prior_ratio,
            )

        def ok(r: IcpResult, max_deg: float = c.track_max_correction_deg) -> bool:
            v = verify(
                r,
                predicted,
                c.track_min_inliers,
                c.track_max_residual,
                c.track_max_correction,
                float(np.deg2rad(max_deg)),
                require_converged=False,
            )
            return v.ok

        res = run(predicted, c.track_distance)
        if ok(res):
            return res
        res = run(run(predicted, 2.0 * c.track_distance).pose, c.track_distance)
        if ok(res):
            return res
        return self._turn_search(predicted, run, ok)

    def _turn_search(
        self,
        predicted: FloatArray,
        run: Callable[[FloatArray, float], IcpResult],
        ok: Callable[[IcpResult, float], bool],
    ) -> IcpResult | None:
        """The odometry may have missed or invented part of a turn (seen on Intel: 19 deg in one
        scan, a stamp a second late): ICP from ``track_yaw_starts`` headings on each side of the
        prediction; the best result is kept only when it pairs ``track_turn_min_inliers`` of the
        scan and no result at a heading 5 deg or more from it pairs nearly as many (a wrong
        heading in the rolling map would be kept by every later scan)."""
        c = self.cfg
        wide = c.track_max_correction_deg + c.track_yaw_starts * c.track_yaw_step_deg
        found: list[IcpResult] = []
        for k in range(1, c.track_yaw_starts + 1):
            for sign in (-1.0, 1.0):
                start = predicted + np.array([0.0, 0.0, sign * k * np.deg2rad(c.track_yaw_step_deg)])
                r = run(run(start, 2.0 * c.track_distance).pose, c.track_distance)
                if ok(r, wide):
                    found.append(r)
        if not found:
            return None
        best = max(found, key=lambda r: r.inlier_ratio)
        if best.inlier_ratio < c.track_turn_min_inliers:
            return None
        for r in found:
            far = abs(float(wrap_angle(r.pose[2] - best.pose[2]))) >= np.deg2rad(5.0)
            if far and r.inlier_ratio >= c.track_turn_ambiguity * best.inlier_ratio:
                return None
        return best

    def _add_keyframe(self, src: FloatArray, pose: FloatArray) -> None:
        c = self.cfg
        if self._last_key is not None:
            d = between(self._last_key, pose)
            if np.hypot(d[0], d[1]) < c.keyframe_d and abs(float(d[2])) < np.deg2rad(c.keyframe_a_deg):
                return
        self._keys.append(transform_points(pose, src))
        self._last_key = pose.copy()
        self._dirty = True

    def _build_target(self, pose: FloatArray) -> None:
        """The target cloud: the old map near ``pose`` and the fused rolling map, with normals."""
        c = self.cfg
        o = self.old
        near = np.einsum("ij,ij->i", o.points - pose[:2], o.points - pose[:2]) <= c.track_map_radius**2
        pts, nrm = [o.points[near]], [o.normals[near]]
        if self._keys:
            roll, _ = fuse_cells(np.vstack(list(self._keys)), c.track_cell)
            if roll.shape[0] > 8:
                pts.append(roll)
                nrm.append(estimate_normals(roll, 8, viewpoint=pose[:2]))
        p = np.ascontiguousarray(np.vstack(pts))
        self._target = (p, np.ascontiguousarray(np.vstack(nrm)), PointGrid(p)) if p.shape[0] else None
        self._dirty = False
