"""The common face of every estimator: ``update(frame) -> Estimate`` and ``result() -> SlamResult``."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from slam2d.maps.occupancy import OccupancyGrid
from slam2d.maps.tsdf import TsdfGrid
from slam2d.types import Frame, Trajectory


@dataclass(frozen=True)
class Estimate:
    """The estimator's belief after one frame: robot pose ``(3,)`` in the map frame at ``stamp`` s."""

    stamp: float
    pose: NDArray[np.float64]
    n_eff: float = float("nan")
    matched: bool = False
    score: float = float("nan")


@dataclass
class SlamResult:
    """Outcome of a run: one pose per processed scan, the map, and run statistics (and, with
    ``maps.map_type: tsdf``, the TSDF built from the trajectory)."""

    trajectory: Trajectory
    grid: OccupancyGrid
    stats: dict[str, Any] = field(default_factory=dict)
    tsdf: TsdfGrid | None = None


class Estimator(Protocol):
    def update(self, frame: Frame) -> Estimate: ...

    def result(self) -> SlamResult: ...
