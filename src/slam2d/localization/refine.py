"""Scan-to-map refinement of a localized pose, as slam_toolbox's localization mode matches each
scan against the fixed map: a correlative window search around the pose on the map's evidence
field and a Gauss-Newton polish (the graph's own final polish,
:func:`slam2d.matching.correlation.match_poses`), with a Gaussian prior on the displacement.

The evidence field is ``exp(-d² / 2)`` of the distance ``d`` (in cells) to the nearest occupied
cell, zero beyond 2 cells: the score field an occupancy grid of saturated cells has
(:mod:`slam2d.maps.likelihood`, radius 2, sigma 1 cell). A match is accepted only when the mean
evidence of the scan's points reaches ``refine_min_support``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from slam2d.config import LocalizeConfig
from slam2d.localization.likelihood_field import LikelihoodField
from slam2d.matching.correlation import match_poses

FloatArray = NDArray[np.float64]

__all__ = ["MapMatcher"]

RADIUS_CELLS = 2.0


class MapMatcher:
    """Matches scans against a fixed map's evidence field ``score`` ``(H, W)`` float32 in [0, 1]."""

    def __init__(self, field: LikelihoodField, cfg: LocalizeConfig) -> None:
        d = field.distance.astype(np.float64) / field.spec.resolution
        score = np.where(d <= RADIUS_CELLS + 1e-6, np.exp(-0.5 * d * d), 0.0)
        self.score = np.ascontiguousarray(score, dtype=np.float32)
        self.spec = field.spec
        self.cfg = cfg
        steps = np.arange(-cfg.refine_yaw_steps, cfg.refine_yaw_steps + 1)
        self.yaw = np.deg2rad(steps * cfg.refine_yaw_step_deg)

    def refine(self, pose: ArrayLike, points: FloatArray) -> tuple[FloatArray, float]:
        """The matched pose ``(3,)`` (map frame) of the end points ``points`` ``(M, 2)`` (robot
        frame, m) near ``pose`` ``(3,)``, and the mean evidence of the points there (0..1)."""
        p = np.asarray(pose, dtype=np.float64).reshape(1, 3)
        if points.shape[0] == 0:
            return p[0].copy(), 0.0
        c = self.cfg
        out, corr = match_poses(
            self.score,
            self.spec,
            np.ascontiguousarray(points, dtype=np.float64),
            p,
            self.yaw,
            c.refine_window_cells,
            c.refine_prior_xy,
            float(np.deg2rad(c.refine_prior_yaw_deg)),
            c.refine_temperature,
            refine=True,
            refine_prior=True,
            weak_ratio=c.refine_weak_ratio,
        )
        return out[0], float(corr[0]) / points.shape[0]
