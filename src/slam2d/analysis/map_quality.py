"""Map-quality figures for logs without ground truth (the rover log).

* :func:`render_map`: the occupancy grid of *every* scan of a log integrated at given poses, so
  trajectories of different estimators (and raw odometry) are judged on maps built the same way.
* :func:`endpoint_hit_fraction`: the fraction of scan end points that fall on occupied cells of a
  map (within ``tol_cells``). Where poses disagree, later scans clear the cells earlier scans
  marked, and end points land on free cells: the figure drops (odometry-only maps score low).
* :func:`closest_revisit`: how close a trajectory comes back to where it was (loop consistency
  can only be measured on a log that revisits a place).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage

from slam2d import geometry
from slam2d.config import GridConfig, LaserConfig
from slam2d.maps.occupancy import OccupancyGrid
from slam2d.sensors.preprocess import prepare_scan, robot_hits
from slam2d.types import Frame

FloatArray = NDArray[np.float64]

__all__ = ["closest_revisit", "endpoint_hit_fraction", "render_map"]


def render_map(
    frames: Sequence[Frame], poses: ArrayLike, grid_cfg: GridConfig, laser_cfg: LaserConfig
) -> OccupancyGrid:
    """Occupancy grid of all ``frames`` integrated at robot poses ``(K, 3)`` (world frame)."""
    P = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    grid = OccupancyGrid(grid_cfg, center=(float(P[0, 0]), float(P[0, 1])))
    for f, pose in zip(frames, P, strict=True):
        pts, mask = prepare_scan(f.scan, laser_cfg).all_points()
        if pts.shape[0]:
            grid.integrate_scan(pose, f.scan.T_robot_laser, pts, mask)
    return grid


def endpoint_hit_fraction(
    grid: OccupancyGrid,
    frames: Sequence[Frame],
    poses: ArrayLike,
    laser_cfg: LaserConfig,
    tol_cells: int = 0,
    threshold: float = 0.0,
) -> float:
    """Fraction of the returns of ``frames`` at ``poses`` ``(K, 3)`` that end on an occupied cell.

    A cell is occupied when its log-odds exceed ``threshold``; with ``tol_cells`` > 0 an end
    point within that many cells (Chebyshev) of an occupied cell counts too.
    """
    occ = grid.logodds > threshold
    if tol_cells > 0:
        occ = ndimage.binary_dilation(occ, iterations=tol_cells, structure=np.ones((3, 3), dtype=bool))
    P = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    ends = [
        geometry.transform_points(p, robot_hits(f.scan, laser_cfg)) for f, p in zip(frames, P, strict=True)
    ]
    pts = np.vstack(ends) if ends else np.zeros((0, 2))
    if pts.shape[0] == 0:
        return float("nan")
    cells = grid.spec.world_to_cell(pts)
    inside = grid.spec.contains(cells)
    hit = np.zeros(pts.shape[0], dtype=bool)
    hit[inside] = occ[cells[inside, 1], cells[inside, 0]]
    return float(np.mean(hit))


def closest_revisit(poses: ArrayLike, min_gap: int) -> tuple[float, int, int]:
    """The closest approach (m) of two poses ``(K, 3)`` at least ``min_gap`` scans apart, and their indices.

    Loop consistency can only be measured where a trajectory comes back to where it has been;
    this tells whether it does.
    """
    from scipy.spatial import cKDTree

    P = np.asarray(poses, dtype=np.float64).reshape(-1, 3)[:, :2]
    best = (float("inf"), -1, -1)
    if P.shape[0] <= min_gap:
        return best
    tree = cKDTree(P)
    d, j = tree.query(P, k=min(P.shape[0], 64))
    idx = np.arange(P.shape[0])[:, None]
    ok = np.abs(j - idx) >= min_gap
    if np.any(ok):
        dd = np.where(ok, d, np.inf)
        i = int(np.argmin(dd.min(axis=1)))
        k = int(np.argmin(dd[i]))
        best = (float(dd[i, k]), i, int(j[i, k]))
    # pairs farther than the 64 nearest neighbours: exact fallback on a coarse subsample
    sub = np.arange(0, P.shape[0], max(1, P.shape[0] // 400))
    D = np.hypot(*(P[sub, None, :] - P[None, sub, :]).transpose(2, 0, 1))
    D[np.abs(sub[:, None] - sub[None, :]) < min_gap] = np.inf
    a, b = np.unravel_index(np.argmin(D), D.shape)
    if D[a, b] < best[0]:
        best = (float(D[a, b]), int(sub[a]), int(sub[b]))
    return best
