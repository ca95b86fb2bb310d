"""Local maps (Pomerleau 2009 §3.2): the robot's perceptual space around one pose-graph node.

A local map has an origin pose in the world (its node, ``T_world_map``; changed by
registration and by the pose-graph optimisation) and a set of cells in its own frame kept in a
hash table keyed by the integer cell coordinates, so repeated hits of the same cell are fused
into one point (the mean of the hits) with a hit count (:class:`CellHash`). When the map stops
being the active one its cells become a point cloud (cells within ``radius`` of the origin and
with at least ``min_hits`` hits), with PCA normals and a kd-tree for registration
(:class:`LocalMap`). :class:`LocalMapStore` keeps the closed maps and answers "which maps lie
within ``r`` metres of this position" from their current world poses.

Frames: cells and points are in the local map's frame (m); poses ``(x, y, theta)`` m, m, rad.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from slam2d.geometry import between, estimate_normals, transform_points
from slam2d.matching.nearest import PointGrid

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

__all__ = ["CellHash", "LocalMap", "LocalMapStore", "cell_keys", "fuse_cells"]

_KEY_OFFSET = np.int64(1 << 31)


def cell_keys(points: FloatArray, resolution: float) -> IntArray:
    """One int64 hash key per point: its cell ``(floor(x/r), floor(y/r))`` packed in 64 bits."""
    ij = np.floor(points / resolution).astype(np.int64)
    return (ij[:, 0] + _KEY_OFFSET) << np.int64(32) | (ij[:, 1] + _KEY_OFFSET)


def fuse_cells(points: ArrayLike, resolution: float) -> tuple[FloatArray, IntArray]:
    """Fuse ``(N, 2)`` points (m) that fall into the same ``resolution`` cell.

    Returns the per-cell mean points ``(K, 2)`` and hit counts ``(K,)``, in key order.
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if pts.shape[0] == 0:
        return np.zeros((0, 2)), np.zeros(0, dtype=np.int64)
    _, inv, counts = np.unique(cell_keys(pts, resolution), return_inverse=True, return_counts=True)
    sx = np.bincount(inv, weights=pts[:, 0])
    sy = np.bincount(inv, weights=pts[:, 1])
    return np.column_stack([sx / counts, sy / counts]), counts.astype(np.int64)


class CellHash:
    """A hash table of cells (key -> summed hit position, hit count) that fuses repeated hits.

    The table is kept as sorted key / sum / count arrays and merged a scan at a time, which is
    the vectorised form of inserting every hit into a dictionary.
    """

    def __init__(self, resolution: float) -> None:
        self.resolution = float(resolution)
        self.keys = np.zeros(0, dtype=np.int64)
        self.sums = np.zeros((0, 2))
        self.counts = np.zeros(0, dtype=np.int64)

    def __len__(self) -> int:
        return int(self.keys.shape[0])

    def add(self, points: ArrayLike) -> None:
        """Insert ``(N, 2)`` hit points (map frame, m)."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        if pts.shape[0] == 0:
            return
        keys = np.concatenate([self.keys, cell_keys(pts, self.resolution)])
        uniq, inv = np.unique(keys, return_inverse=True)
        sums = np.zeros((uniq.shape[0], 2))
        n_old = self.keys.shape[0]
        ones = np.ones(pts.shape[0], dtype=np.int64)
        counts = np.bincount(inv, weights=np.concatenate([self.counts, ones]), minlength=uniq.shape[0])
        np.add.at(sums, inv[:n_old], self.sums)
        np.add.at(sums, inv[n_old:], pts)
        self.keys, self.sums, self.counts = uniq, sums, counts.astype(np.int64)

    def points(self) -> tuple[FloatArray, IntArray]:
        """Fused points ``(K, 2)`` (mean of each cell's hits) and their hit counts ``(K,)``."""
        if self.keys.shape[0] == 0:
            return np.zeros((0, 2)), np.zeros(0, dtype=np.int64)
        return self.sums / self.counts[:, None], self.counts.copy()


@dataclass(eq=False)
class LocalMap:
    """A closed local map: its cloud, normals and kd-tree in its own frame.

    Attributes:
        index: node index in the pose graph.
        scan_index: index of the scan whose pose is the map's origin.
        points: ``(K, 2)`` fused cell points, map frame (m).
        counts: ``(K,)`` hits fused into each point.
        normals: ``(K, 2)`` unit PCA normals facing the map origin.
        grid: exact nearest-neighbour index over ``points`` for registration
            (:class:`~slam2d.matching.nearest.PointGrid`: the same neighbours as a kd-tree, and
            the compiled ICP searches it without leaving numba); :attr:`tree` is the kd-tree.
    """

    index: int
    scan_index: int
    points: FloatArray
    counts: IntArray
    normals: FloatArray
    grid: PointGrid = field(repr=False)

    @cached_property
    def tree(self) -> cKDTree:
        """:class:`cKDTree` over ``points`` (built on first use)."""
        return cKDTree(self.points)

    @classmethod
    def from_cells(
        cls,
        index: int,
        scan_index: int,
        cells: CellHash,
        radius: float,
        min_hits: int = 1,
        normal_neighbours: int = 8,
    ) -> LocalMap:
        """Close an active map: keep cells within ``radius`` (m) of the origin with at least
        ``min_hits`` hits, estimate normals, build the kd-tree."""
        pts, counts = cells.points()
        keep = (np.hypot(pts[:, 0], pts[:, 1]) <= radius) & (counts >= min_hits)
        pts, counts = pts[keep], counts[keep]
        normals = estimate_normals(pts, normal_neighbours) if pts.shape[0] else np.zeros((0, 2))
        return cls(index, scan_index, pts, counts, normals, PointGrid(pts, copy=False))

    @classmethod
    def from_points(cls, index: int, points: ArrayLike, cell_size: float, radius: float) -> LocalMap:
        """A local map of one cloud ``(N, 2)`` (m) fused into ``cell_size`` cells."""
        cells = CellHash(cell_size)
        cells.add(points)
        return cls.from_cells(index, index, cells, radius)

    def __len__(self) -> int:
        return int(self.points.shape[0])


class LocalMapStore:
    """Closed local maps with their current world poses ``(K, 3)``; a *retired* map (made
    redundant by a newer one covering the same place) keeps its index and pose but no points, and
    :meth:`near` no longer finds it."""

    retired: frozenset[int] | set[int] = frozenset()

    def __init__(self) -> None:
        self.maps: list[LocalMap] = []
        self._poses = np.zeros((0, 3))
        # world-frame clouds of the maps in the last world-frame cloud(), keyed by map index
        # and valid while the map's pose is unchanged (most poses are between optimisations)
        self._world: dict[int, tuple[FloatArray, FloatArray, FloatArray]] = {}

    def __len__(self) -> int:
        return len(self.maps)

    def add(self, local_map: LocalMap, pose: ArrayLike) -> None:
        """Store a closed map at world pose ``pose`` (3,)."""
        self.maps.append(local_map)
        self._poses = np.vstack([self._poses, np.asarray(pose, dtype=np.float64)[None, :]])

    @property
    def poses(self) -> FloatArray:
        """``(K, 3)`` world poses of the stored maps (a view; use :meth:`set_poses` to change)."""
        return self._poses

    def set_poses(self, poses: ArrayLike) -> None:
        """Replace the world poses (after an optimisation), ``(K, 3)``."""
        p = np.asarray(poses, dtype=np.float64)
        if p.shape != self._poses.shape:
            raise ValueError(f"expected poses of shape {self._poses.shape}, got {p.shape}")
        self._poses = p.copy()

    def near(self, position: ArrayLike, radius: float, exclude_after: int | None = None) -> IntArray:
        """Indices of maps whose origin lies within ``radius`` m of ``position`` (2,), nearest first.

        ``exclude_after``: only maps with index ``<= exclude_after``.
        """
        n = len(self.maps) if exclude_after is None else min(len(self.maps), exclude_after + 1)
        if n <= 0:
            return np.zeros(0, dtype=np.int64)
        pos = np.asarray(position, dtype=np.float64).reshape(-1)
        d = np.hypot(self._poses[:n, 0] - pos[0], self._poses[:n, 1] - pos[1])
        idx = np.flatnonzero(d <= radius)
        if self.retired:
            idx = idx[~np.isin(idx, np.fromiter(self.retired, dtype=np.int64))]
        return idx[np.argsort(d[idx], kind="stable")].astype(np.int64)

    def retire(self, index: int) -> None:
        """Free map ``index``'s cloud (its index and pose stay; :meth:`near` skips it)."""
        m = self.maps[index]
        empty = np.zeros((0, 2))
        self.maps[index] = LocalMap(
            m.index, m.scan_index, empty, np.zeros(0, dtype=np.int64), empty.copy(), PointGrid(empty)
        )
        self.retired = set(self.retired) | {int(index)}
        self._world.pop(int(index), None)

    @property
    def n_kept(self) -> int:
        """Maps not retired."""
        return len(self.maps) - len(self.retired)

    def cloud(self, indices: ArrayLike, frame: ArrayLike | None = None) -> tuple[FloatArray, FloatArray]:
        """Points ``(P, 2)`` and normals ``(P, 2)`` of the maps ``indices`` stacked, in the world
        frame or, with ``frame`` = a world pose ``(3,)``, in that frame."""
        pts: list[FloatArray] = []
        nrm: list[FloatArray] = []
        ref = None if frame is None else np.asarray(frame, dtype=np.float64)
        world: dict[int, tuple[FloatArray, FloatArray, FloatArray]] = {}
        for i in np.asarray(indices, dtype=np.int64).tolist():
            m = self.maps[i]
            pose = self._poses[i] if ref is None else between(ref, self._poses[i])
            hit = self._world.get(i) if ref is None else None
            if hit is not None and np.array_equal(hit[0], pose):
                p, n = hit[1], hit[2]
            else:
                p = transform_points(pose, m.points)
                c, s = np.cos(pose[2]), np.sin(pose[2])
                n = m.normals @ np.array([[c, s], [-s, c]])
            if ref is None:
                world[i] = (pose.copy(), p, n)
            pts.append(p)
            nrm.append(n)
        if ref is None:
            self._world = world
        if not pts:
            return np.zeros((0, 2)), np.zeros((0, 2))
        return np.vstack(pts), np.vstack(nrm)

    def submap(self, center: int, indices: ArrayLike) -> LocalMap:
        """The maps ``indices`` joined into one cloud in the frame of map ``center`` (a run of
        consecutive maps is consistent with itself, and overlaps a later visit far more than
        one 25 cm map does)."""
        pts, nrm = self.cloud(indices, self._poses[center])
        m = self.maps[center]
        counts = np.ones(pts.shape[0], dtype=np.int64)
        return LocalMap(m.index, m.scan_index, pts, counts, nrm, PointGrid(pts, copy=False))

    def run_around(self, center: int, before: int, after: int) -> LocalMap:
        """:meth:`submap` of the consecutive maps ``center - before .. center + after`` (clipped
        to the stored ones), in the frame of map ``center``."""
        return self.submap(
            center, np.arange(max(center - before, 0), min(center + after + 1, len(self.maps)))
        )
