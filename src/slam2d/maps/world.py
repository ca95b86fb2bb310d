"""A truth world: a boolean occupancy grid with the free space a robot can reach from its start.

The simulator builds worlds (:mod:`slam2d.sim.worlds`), :mod:`slam2d.io.world_files` stores
them, and the map-error metrics score estimated maps against them. Coordinates in the world
frame, metres; grids follow :class:`slam2d.maps.grid.GridSpec`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from slam2d.maps.grid import GridSpec

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

__all__ = ["World", "clearance_map"]


@dataclass(frozen=True, eq=False)
class World:
    """A simulated world.

    Attributes:
        spec: grid geometry (cell size ``sim.world_resolution``, metres).
        occupied: ``(H, W)`` bool truth grid, ``True`` for walls and obstacles.
        free_space: ``(H, W)`` bool mask of cells the robot centre can reach from ``start``
            while keeping at least :data:`slam2d.sim.worlds.ROBOT_RADIUS` to every occupied cell.
        start: ``(3,)`` start pose ``(x, y, theta)`` of the robot base in the world frame.
        name: world kind (``"office"``, ``"random"``, ``"corridor"``).
    """

    spec: GridSpec
    occupied: BoolArray
    free_space: BoolArray
    start: FloatArray
    name: str

    def clearance(self) -> FloatArray:
        """``(H, W)`` distance (m) from each cell centre to the nearest occupied cell's boundary."""
        return clearance_map(self.occupied, self.spec.resolution)


def clearance_map(occupied: BoolArray, resolution: float) -> FloatArray:
    """Distance (m) from each cell centre to the nearest occupied cell, minus half a cell.

    The Euclidean distance transform measures centre-to-centre distances; subtracting
    ``resolution / 2`` approximates the distance to the occupied cell's boundary (exact for
    axis-aligned walls). Occupied cells get 0.
    """
    if not occupied.any():
        return np.full(occupied.shape, np.inf)
    d = ndimage.distance_transform_edt(~occupied) * resolution - 0.5 * resolution
    return np.maximum(np.asarray(d, dtype=np.float64), 0.0)
