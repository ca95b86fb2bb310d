"""The likelihood field of a fixed map (Thrun, Burgard, Fox, Probabilistic Robotics, ch. 6.4).

A beam end point at distance ``d`` (m) from the nearest occupied cell has the likelihood
``p = z_hit * exp(-d² / (2 sigma_hit²)) + z_rand / max_range`` (AMCL's unnormalised Gaussian;
``d`` capped at ``max_dist``, also outside the map). ``log p`` is precomputed once per cell from a
Euclidean distance transform of the occupied cells; a scan's log-likelihood at a pose is the sum
over its end points (:func:`score_poses`, compiled).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import NDArray
from scipy.ndimage import distance_transform_edt

from slam2d.maps.grid import GridSpec

FloatArray = NDArray[np.float64]

__all__ = ["LikelihoodField", "build_likelihood_field", "score_poses"]


@dataclass(frozen=True, eq=False)
class LikelihoodField:
    """A map's precomputed beam end-point log-likelihood.

    Attributes:
        spec: the map's grid geometry.
        log_p: ``(H, W)`` float32 ``log p`` of an end point in each cell (``[iy, ix]``).
        distance: ``(H, W)`` float32 distance (m) of each cell centre to the nearest occupied
            cell centre, capped at ``max_dist``.
        outside: ``log p`` of an end point outside the map (the capped distance).
        free_xy: ``(F, 2)`` world centres (m) of the map's free cells (the uniform draws).
    """

    spec: GridSpec
    log_p: NDArray[np.float32]
    distance: NDArray[np.float32]
    outside: float
    free_xy: FloatArray

    def point_log_p(self, points: FloatArray) -> FloatArray:
        """``log p`` of ``(N, 2)`` world points (m); ``(N,)``."""
        c = self.spec.world_to_cell(points)
        inside = self.spec.contains(c)
        out = np.full(c.shape[0], self.outside)
        out[inside] = self.log_p[c[inside, 1], c[inside, 0]]
        return out


def build_likelihood_field(
    state: NDArray[np.int8],
    spec: GridSpec,
    sigma_hit: float,
    z_hit: float,
    z_rand: float,
    max_range: float,
    max_dist: float,
) -> LikelihoodField:
    """The likelihood field of a three-state map ``state`` ``(H, W)`` (-1 unknown, 0 free,
    1 occupied) on ``spec``: ``sigma_hit``, ``max_range``, ``max_dist`` in metres, ``z_hit``,
    ``z_rand`` mixture weights. A map without occupied cells has ``d = max_dist`` everywhere."""
    occ = np.asarray(state) == 1
    if occ.any():
        dist = distance_transform_edt(~occ) * spec.resolution
        dist = np.minimum(dist, max_dist)
    else:
        dist = np.full(occ.shape, max_dist)
    rand = z_rand / max(max_range, 1e-3)

    def log_p_of(d: FloatArray | float) -> FloatArray:
        return np.log(z_hit * np.exp(-np.square(d) / (2.0 * sigma_hit**2)) + rand)

    free = np.argwhere(np.asarray(state) == 0)[:, ::-1]  # (ix, iy)
    return LikelihoodField(
        spec=spec,
        log_p=np.ascontiguousarray(log_p_of(dist), dtype=np.float32),
        distance=np.ascontiguousarray(dist, dtype=np.float32),
        outside=float(log_p_of(max_dist)),
        free_xy=spec.cell_to_world(free),
    )


@njit(cache=True)
def _score(
    log_p: NDArray[np.float32],
    origin_x: float,
    origin_y: float,
    inv_res: float,
    outside: float,
    points: FloatArray,
    poses: FloatArray,
) -> FloatArray:
    h, w = log_p.shape
    n = poses.shape[0]
    out = np.empty(n)
    for k in range(n):
        c = math.cos(poses[k, 2])
        s = math.sin(poses[k, 2])
        px = poses[k, 0]
        py = poses[k, 1]
        acc = 0.0
        for i in range(points.shape[0]):
            u = points[i, 0]
            v = points[i, 1]
            ix = int(math.floor((px + c * u - s * v - origin_x) * inv_res))
            iy = int(math.floor((py + s * u + c * v - origin_y) * inv_res))
            if 0 <= ix < w and 0 <= iy < h:
                acc += log_p[iy, ix]
            else:
                acc += outside
        out[k] = acc
    return out


def score_poses(field: LikelihoodField, points: FloatArray, poses: FloatArray) -> FloatArray:
    """Log-likelihood ``(N,)`` of the end points ``points`` ``(M, 2)`` (robot frame, m) seen
    from each pose ``(N, 3)`` (map frame): the sum of the cells' ``log p``."""
    sp = field.spec
    return _score(
        field.log_p,
        float(sp.origin_x),
        float(sp.origin_y),
        1.0 / float(sp.resolution),
        float(field.outside),
        np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 2),
        np.ascontiguousarray(poses, dtype=np.float64).reshape(-1, 3),
    )
