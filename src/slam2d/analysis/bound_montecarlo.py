"""Monte Carlo check of the map-error bound in Beevers and Huang's own setting (slide "Model").

One trial: an ``M x M`` grid of ``delta`` m cells, each occupied independently with probability
``d``, on a torus (so that every cell has the same surroundings, as the bound assumes); ``T F``
firings of the sensor from poses drawn uniformly at random (position uniform over the grid,
heading uniform); beams on Beevers and Huang's ring ``i 2 pi / rho`` plus ``U[-sigma_beta, sigma_beta]``,
with the beam model of :mod:`slam2d.sim.sparse` (misclassifications included) in its *centre*
geometry by default: a cell is in a beam if its centre lies in the cone ``axis +- Delta_beta``,
at its centre's distance, so that beams hold the number of cells Beevers and Huang's formulas count
(``centre=False`` gives the simulator's traversed beams, at least one cell wide).

Mapping is Beevers and Huang's region-in-beam occupancy update. A beam that reports range ``r`` updates
its cells (distance ``t`` from the sensor, m) in two regions:

- ``C_E``: ``t < r - sigma_r``: ``bel(E) += p0``;
- ``C_F``: ``r - sigma_r <= t <= r + sigma_r``: ``bel(F) += p0``;

a beam with no return updates its cells up to ``r+`` as ``C_E``. With equal increments ``p0``
the maximum-likelihood (ML) estimate of a cell is the kind with more updates; a tie (a cell
never updated included) counts as an error. ``nu`` is the number of cells whose ML estimate
differs from the truth: the quantity the bound (9) of :mod:`slam2d.analysis.bounds` limits.

Every trial also records the mean number of updates per cell and the fractions of updates that
were wrong on empty and on occupied cells, so each step of the bound (3), (6), (7) is checked
on its own.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import NDArray

from slam2d.analysis.bounds import DEFAULT_CELL, MapErrorBound, map_error_bound
from slam2d.errors import ConfigError
from slam2d.sensors.specs import SensorSpec, ring_angles
from slam2d.sim.sparse import beam_cells_kernel, beam_scratch, first_detection

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

__all__ = ["BoundCheck", "TrialStats", "check_bound", "mapping_trial", "run_trials", "torus_size"]


@numba.njit(cache=True)
def _mapping_kernel(
    occ: NDArray[np.bool_],
    poses: FloatArray,
    angles: FloatArray,
    width: float,
    angle_noise: float,
    rmax: float,
    sigma: float,
    eps_empty: float,
    eps_full: float,
    centre: bool,
    rng: np.random.Generator,
    count_e: IntArray,
    count_f: IntArray,
) -> None:
    """Region-in-beam updates (counts per cell, ``(M * M,)``) of ``poses`` ``(K, 3)`` (grid units)."""
    h, w = occ.shape
    occ_flat = occ.ravel()
    stamp, slot, cells, dist = beam_scratch(h * w)
    reach = rmax + 2.0 * sigma
    sid = 0
    for i in range(poses.shape[0]):
        for j in range(angles.shape[0]):
            axis = poses[i, 2] + angles[j]
            if angle_noise > 0.0:
                axis += angle_noise * (2.0 * rng.random() - 1.0)
            n = beam_cells_kernel(
                h,
                w,
                True,
                poses[i, 0],
                poses[i, 1],
                axis,
                width,
                reach,
                centre,
                stamp,
                slot,
                sid,
                cells,
                dist,
            )
            sid += 1
            order = np.argsort(dist[:n], kind="mergesort")
            t = first_detection(occ_flat, cells, dist, order, rmax, eps_empty, eps_full, rng)
            if t < 0.0:
                for q in range(n):
                    k = order[q]
                    if dist[k] > rmax:
                        break
                    count_e[cells[k]] += 1
            else:
                r = t
                if sigma > 0.0:
                    r = max(0.0, t + sigma * (2.0 * rng.random() - 1.0))
                for q in range(n):
                    k = order[q]
                    tk = dist[k]
                    if tk < r - sigma:
                        count_e[cells[k]] += 1
                    elif tk <= r + sigma:
                        count_f[cells[k]] += 1
                    else:
                        break


@dataclass(frozen=True)
class TrialStats:
    """Per-trial results of :func:`run_trials` (each ``(R,)`` for ``R`` trials).

    Attributes:
        errors: nu, cells whose ML estimate is wrong (ties and unobserved cells included).
        errors_empty, errors_full: nu split by the cell's true kind.
        mean_updates: updates per cell, averaged over the grid (compare E[o_ab], eq. (3)).
        inc_empty: fraction of the updates of empty cells that said "occupied" (compare eq. (6)).
        inc_full: fraction of the updates of occupied cells that said "empty" (compare eq. (7)).
    """

    errors: IntArray
    errors_empty: IntArray
    errors_full: IntArray
    mean_updates: FloatArray
    inc_empty: FloatArray
    inc_full: FloatArray


def torus_size(sensor: SensorSpec, cell: float = DEFAULT_CELL, smallest: int = 64, largest: int = 256) -> int:
    """Grid side M (cells) for the check: twice the beam reach, so beams do not wrap onto themselves.

    Clamped to ``[smallest, largest]``; a sensor whose reach exceeds ``largest / 2`` cells (the
    bearing-only sensor, whose range error spans its whole range) wraps around the torus.
    """
    reach = (sensor.max_range + 2.0 * sensor.range_noise) / cell
    return int(min(largest, max(smallest, 2 * math.ceil(reach) + 2)))


def mapping_trial(
    sensor: SensorSpec,
    density: float,
    size: int,
    scans: int,
    rng: np.random.Generator,
    cell: float = DEFAULT_CELL,
    centre: bool = True,
) -> tuple[NDArray[np.bool_], IntArray, IntArray]:
    """One trial: the truth grid ``(M, M)`` and the E / F update counts ``(M, M)`` after ``scans`` firings."""
    if not 0.0 < density < 1.0:
        raise ConfigError("density", "must be inside (0, 1)")
    if size < 1 or scans < 0:
        raise ConfigError("size", "grid size must be >= 1 and the number of scans >= 0")
    occ = rng.random((size, size)) < density
    poses = np.column_stack(
        [rng.uniform(0.0, size, scans), rng.uniform(0.0, size, scans), rng.uniform(-math.pi, math.pi, scans)]
    )
    count_e = np.zeros(size * size, dtype=np.int64)
    count_f = np.zeros(size * size, dtype=np.int64)
    _mapping_kernel(
        occ, poses, ring_angles(sensor.beams), float(sensor.beam_width), float(sensor.angle_noise),
        sensor.max_range / cell, sensor.range_noise / cell, float(sensor.eps_empty), float(sensor.eps_full),
        bool(centre), rng, count_e, count_f,
    )  # fmt: skip
    return occ, count_e.reshape(size, size), count_f.reshape(size, size)


def run_trials(
    sensor: SensorSpec,
    density: float,
    size: int,
    scans: int,
    trials: int,
    rng: np.random.Generator,
    cell: float = DEFAULT_CELL,
    centre: bool = True,
) -> TrialStats:
    """``trials`` independent trials of :func:`mapping_trial`, summarised by :class:`TrialStats`."""
    cols: dict[str, list[float]] = {k: [] for k in ("e", "ee", "ef", "mu", "ie", "if")}
    for _ in range(trials):
        occ, ce, cf = mapping_trial(sensor, density, size, scans, rng, cell, centre)
        wrong = np.where(occ, cf <= ce, ce <= cf)
        cols["e"].append(int(wrong.sum()))
        cols["ee"].append(int(wrong[~occ].sum()))
        cols["ef"].append(int(wrong[occ].sum()))
        cols["mu"].append(float((ce + cf).mean()))
        upd_e = int(ce[~occ].sum() + cf[~occ].sum())
        upd_f = int(ce[occ].sum() + cf[occ].sum())
        cols["ie"].append(float(cf[~occ].sum()) / upd_e if upd_e else 0.0)
        cols["if"].append(float(ce[occ].sum()) / upd_f if upd_f else 0.0)
    return TrialStats(
        errors=np.asarray(cols["e"], dtype=np.int64),
        errors_empty=np.asarray(cols["ee"], dtype=np.int64),
        errors_full=np.asarray(cols["ef"], dtype=np.int64),
        mean_updates=np.asarray(cols["mu"], dtype=np.float64),
        inc_empty=np.asarray(cols["ie"], dtype=np.float64),
        inc_full=np.asarray(cols["if"], dtype=np.float64),
    )


@dataclass(frozen=True)
class BoundCheck:
    """The bound against the Monte Carlo trials for one sensor, density and duration.

    Attributes:
        sensor: catalogue name.
        density, size, time, scans: d, M, T (s) = scans / F.
        bound: the bound (scalar arrays) at exactly that T.
        stats: the trials.
    """

    sensor: str
    density: float
    size: int
    time: float
    scans: int
    bound: MapErrorBound
    stats: TrialStats

    @property
    def bound_errors(self) -> float:
        """The bound on E[nu] (cells)."""
        return float(self.bound.expected_errors)

    @property
    def converges(self) -> bool:
        """Whether the bound claims convergence, condition (8)."""
        return bool(self.bound.converges)

    @property
    def holds_fraction(self) -> float:
        """Fraction of trials with ``nu <= bound``."""
        return float(np.mean(self.stats.errors <= self.bound_errors))

    @property
    def mean_errors(self) -> float:
        """Mean nu over the trials."""
        return float(np.mean(self.stats.errors))

    @property
    def tightness(self) -> float:
        """``bound / mean nu`` (``inf`` if no trial had an error): how loose the bound is."""
        m = self.mean_errors
        return math.inf if m == 0.0 else self.bound_errors / m


def check_bound(
    sensor: SensorSpec,
    density: float,
    time: float,
    trials: int,
    rng: np.random.Generator,
    size: int | None = None,
    cell: float = DEFAULT_CELL,
    centre: bool = True,
) -> BoundCheck:
    """Run ``trials`` trials of ``round(time F)`` firings and evaluate the bound at ``T = scans / F``."""
    m = torus_size(sensor, cell) if size is None else int(size)
    scans = max(1, round(time * sensor.rate_hz))
    t = scans / sensor.rate_hz
    stats = run_trials(sensor, density, m, scans, trials, rng, cell, centre)
    bound = map_error_bound(sensor, density, m, t, cell)
    return BoundCheck(sensor.name, float(density), m, t, scans, bound, stats)
