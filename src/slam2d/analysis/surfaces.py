"""How well extracted surface points (a TSDF's zero crossings) match the walls of a truth grid.

Wall cells are truth-occupied cells with a 4-neighbour that is free (the faces a laser can see);
``observed`` restricts them to the cells some beam actually reached (see
:func:`slam2d.sim.lidar.mark_visible`). Distances are Chebyshev, in truth cells.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage

from slam2d.maps.grid import GridSpec

__all__ = ["SurfaceAgreement", "surface_agreement", "wall_cells"]

_CROSS = ndimage.generate_binary_structure(2, 1)


def wall_cells(occupied: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """``(H, W)`` occupied cells that border a free cell (4-neighbourhood)."""
    occ = np.asarray(occupied, dtype=bool)
    free_near = ndimage.binary_dilation(~occ, structure=_CROSS, border_value=0)
    return occ & free_near


@dataclass(frozen=True)
class SurfaceAgreement:
    """``completeness``: fraction of the observed wall cells with a surface point within ``tol``
    cells; ``accuracy``: fraction of the surface points within ``tol`` cells of an occupied cell."""

    completeness: float
    accuracy: float
    n_walls: int
    n_points: int

    def as_dict(self) -> dict[str, float | int]:
        return {
            "completeness": float(self.completeness),
            "accuracy": float(self.accuracy),
            "n_walls": self.n_walls,
            "n_points": self.n_points,
        }


def surface_agreement(
    points: ArrayLike,
    truth_occupied: ArrayLike,
    truth_spec: GridSpec,
    observed: ArrayLike | None = None,
    tol_cells: int = 1,
) -> SurfaceAgreement:
    """Compare ``(K, 2)`` world surface points (m) with the truth's wall cells.

    ``observed`` is an optional ``(H, W)`` bool mask on ``truth_spec``; wall cells outside it are
    not counted. Points outside the truth grid count as inaccurate.
    """
    occ = np.asarray(truth_occupied, dtype=bool)
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    walls = wall_cells(occ)
    if observed is not None:
        walls &= np.asarray(observed, dtype=bool)
    size = 2 * tol_cells + 1
    cells = truth_spec.world_to_cell(p)
    inside = truth_spec.contains(cells)
    near_occ = ndimage.maximum_filter(occ, size=size, mode="constant", cval=False)
    c_in = cells[inside]
    good = np.zeros(p.shape[0], dtype=bool)
    good[inside] = near_occ[c_in[:, 1], c_in[:, 0]]
    hit = np.zeros(occ.shape, dtype=bool)
    hit[c_in[:, 1], c_in[:, 0]] = True
    covered = ndimage.maximum_filter(hit, size=size, mode="constant", cval=False)
    n_walls = int(walls.sum())
    completeness = float(covered[walls].mean()) if n_walls else float("nan")
    accuracy = float(good.mean()) if p.shape[0] else float("nan")
    return SurfaceAgreement(completeness, accuracy, n_walls, int(p.shape[0]))
