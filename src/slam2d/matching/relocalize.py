"""The final polish of every scan's pose against a finished map (``relocalize`` settings).

An estimator's poses are each fixed while its map is still growing; once the map is final, each
scan is matched again against it: a correlative window search (``window_cells``, ``yaw_steps``
x ``yaw_step_deg``) around the pose on the map's score field and a Gauss-Newton refinement,
with a Gaussian prior (``prior_xy``, ``prior_yaw_deg``) that keeps the pose where the scan says
little (a corridor's length). The map itself is not changed.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from slam2d.config import RelocalizeConfig
from slam2d.maps.grid import GridSpec
from slam2d.matching.correlation import match_poses

FloatArray = NDArray[np.float64]

__all__ = ["relocalize_poses"]


def relocalize_poses(
    score: NDArray[np.float32],
    spec: GridSpec,
    scan_points: Sequence[FloatArray],
    poses: FloatArray,
    cfg: RelocalizeConfig,
) -> FloatArray:
    """Polished copies of ``poses`` ``(K, 3)`` (map frame): scan ``i``'s matching points
    ``scan_points[i]`` ``(M, 2)`` (robot frame) matched on ``score`` ``(H, W)`` on ``spec``;
    scans with fewer than ``cfg.min_points`` points keep their pose."""
    yaw = np.deg2rad(np.arange(-cfg.yaw_steps, cfg.yaw_steps + 1) * cfg.yaw_step_deg)
    prior_yaw = np.deg2rad(cfg.prior_yaw_deg)
    out = poses.copy()
    for i, pts in enumerate(scan_points):
        if pts.shape[0] >= cfg.min_points:
            cand, _ = match_poses(
                score,
                spec,
                pts,
                poses[i : i + 1],
                yaw,
                cfg.window_cells,
                cfg.prior_xy,
                prior_yaw,
                cfg.temperature,
            )
            out[i] = cand[0]
    return out
