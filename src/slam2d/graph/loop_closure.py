"""Registration of local maps and loop-closure candidates with their verification (Pomerleau 2009).

A *registration* aligns a new local map (source) to a stored one (target) with point-to-line
ICP (``matching.icp``), rejecting pairs by normal compatibility and by the MAD rule, the best
variant of ``benchmarks/icp_registration.py``. A registration becomes a pose-graph edge only
after it passes :func:`verify`: enough paired points (inlier ratio), a small RMS residual, a
converged solution, and a correction from the current estimate no larger than the graph can
explain. Loop-closure candidates (:func:`loop_candidates`) are old maps near the current
estimate, one per earlier visit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage

from slam2d.geometry import wrap_angle
from slam2d.maps.grid import GridSpec
from slam2d.matching.correlation import block_bounds, bnb_best, bnb_second, project_yaws
from slam2d.matching.icp import IcpResult, icp_point_to_line
from slam2d.matching.local_maps import LocalMap, LocalMapStore
from slam2d.matching.verify import Verdict, verify

FloatArray = NDArray[np.float64]

__all__ = [
    "CorrelativeMatch",
    "Verdict",
    "correlative_search",
    "loop_candidates",
    "register_maps",
    "score_field",
    "verify",
]


def score_field(
    points: ArrayLike, resolution: float, margin: float, sigma_cells: float = 1.0
) -> tuple[NDArray[np.float32], float, float]:
    """A smoothed hit field of ``(N, 2)`` points (m) on a grid of ``resolution`` m.

    Each point's cell gets 1 and the field is blurred by a Gaussian of ``sigma_cells`` cells,
    rescaled so that an isolated hit keeps 1 at its centre and clipped to 1: the same kind of
    evidence field the particle filter correlates against, built from a point cloud. Returns
    the ``(H, W)`` float32 field and its origin (m) ``(origin_x, origin_y)``.
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    spec = GridSpec.around(pts, resolution, margin)
    ox, oy, w, h = spec.origin_x, spec.origin_y, spec.width, spec.height
    grid = np.zeros((h, w), dtype=np.float64)
    ix = np.floor((pts[:, 0] - ox) / resolution).astype(np.int64)
    iy = np.floor((pts[:, 1] - oy) / resolution).astype(np.int64)
    grid[iy, ix] = 1.0
    peak = 1.0 / (2.0 * np.pi * sigma_cells**2)
    field = ndimage.gaussian_filter(grid, sigma_cells, mode="constant", truncate=3.0) / peak
    return np.minimum(field, 1.0).astype(np.float32), ox, oy


@dataclass(frozen=True)
class CorrelativeMatch:
    """Outcome of :func:`correlative_search`.

    Attributes:
        pose: ``(3,)`` best ``T_target_source`` (m, m, rad).
        score: its mean evidence in [0, 1] (the fraction of source points on target surfaces).
        ambiguity: best score elsewhere (farther than ``distinct_xy`` m or ``distinct_yaw`` rad
            from the optimum) over the optimum's score; near 1 means another alignment explains
            the clouds as well (a corridor's axis, a repeated room), so the match is not unique.
    """

    pose: FloatArray
    score: float
    ambiguity: float


def correlative_search(
    source: ArrayLike,
    target: ArrayLike,
    initial: ArrayLike,
    search_xy: float,
    search_yaw: float,
    resolution: float = 0.1,
    yaw_step: float = float(np.deg2rad(1.0)),
    max_points: int = 150,
    distinct_xy: float = 0.5,
    distinct_yaw: float = float(np.deg2rad(5.0)),
) -> CorrelativeMatch:
    """Exhaustive correlative search of ``T_target_source`` around ``initial`` (a wide basin).

    ``source`` ``(N, 2)`` and ``target`` ``(M, 2)`` are point clouds in their own frames (m).
    Every yaw in ``initial.theta ± search_yaw`` (rad, step ``yaw_step``) and every x/y shift
    within ``± search_xy`` (m) at ``resolution`` is scored by the mean smoothed evidence of the
    (evenly subsampled) source points on the target's field (:func:`score_field`), with the
    numba kernel :func:`slam2d.matching.correlation.score_volume`'s correlation, its optimum
    found by branch and bound (:func:`~slam2d.matching.correlation.bnb_best`: the same pose,
    score and ambiguity as the whole volume gives, several times faster).
    """
    src = np.asarray(source, dtype=np.float64).reshape(-1, 2)
    if src.shape[0] > max_points:
        src = src[np.round(np.linspace(0, src.shape[0] - 1, max_points)).astype(np.int64)]
    src = np.ascontiguousarray(src)
    field, ox, oy = score_field(target, resolution, search_xy + 1.0)
    half = int(np.ceil(search_xy / resolution))
    n_yaw = int(np.floor(search_yaw / yaw_step))
    yaws = np.arange(-n_yaw, n_yaw + 1, dtype=np.float64) * yaw_step
    start = np.asarray(initial, dtype=np.float64)
    norm = float(max(src.shape[0], 1))
    cells_x, cells_y = project_yaws(src, start, yaws, ox, oy, resolution)
    bounds = block_bounds(field, cells_x, cells_y, half) / norm
    a, jy, jx, best = bnb_best(field, cells_x, cells_y, half, bounds, norm)
    shift = (np.arange(2 * half + 1) - half) * resolution
    far_xy = np.hypot(shift[:, None] - shift[jy], shift[None, :] - shift[jx]) > distinct_xy
    far_yaw = np.abs(yaws - yaws[a]) > distinct_yaw
    second = bnb_second(field, cells_x, cells_y, half, bounds, norm, far_yaw, far_xy)
    pose = np.array([start[0] + shift[jx], start[1] + shift[jy], wrap_angle(start[2] + yaws[a])])
    return CorrelativeMatch(pose, best, second / best if best > 0 else 1.0)


def register_maps(
    source: LocalMap,
    target: LocalMap,
    initial: ArrayLike,
    pair_distance: float,
    iterations: int,
    max_points: int | None = None,
) -> IcpResult:
    """ICP of ``source`` onto ``target`` from ``initial`` = first guess of ``T_target_source``.

    Pairs farther than ``pair_distance`` (m) or with normals more than 60 deg apart are
    rejected, then the MAD rule (k = 4) trims the rest. ``max_points`` caps the source points
    (evenly spaced subset).
    """
    return icp_point_to_line(
        source.points,
        target.points,
        target.normals,
        target.grid,
        initial,
        pair_distance,
        mad_k=4.0,
        max_iterations=iterations,
        source_normals=source.normals,
        max_angle=float(np.deg2rad(60.0)),
        max_points=max_points,
    )


def loop_candidates(
    store: LocalMapStore,
    position: ArrayLike,
    newest: int,
    radius: float,
    gap: int,
    max_count: int,
) -> NDArray[np.int64]:
    """Old stored maps (index ``<= newest - gap``) within ``radius`` m of ``position`` (2,).

    Nearest first, and at most one per earlier visit: a candidate within ``gap`` nodes of one
    already chosen is skipped, so the closures tie the new map to different passes.
    """
    pos = np.asarray(position, dtype=np.float64)
    near = store.near(pos, radius, exclude_after=newest - gap)
    chosen: list[int] = []
    for j in near:
        if len(chosen) >= max_count:
            break
        if all(abs(int(j) - c) >= gap for c in chosen):
            chosen.append(int(j))
    return np.array(chosen, dtype=np.int64)
