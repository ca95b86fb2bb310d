"""The TSDF cell model of the scan matcher (:mod:`slam2d.matching.likelihood`), numba.

Cartographer's TSDF scan matching: a scan point's cost is the interpolated ``|TSDF|`` at its
position. Here the TSDF value ``v`` (normalised to [-1, 1], :mod:`slam2d.maps.tiled_tsdf`) is
interpolated bilinearly between the centres of the observed cells around the point (cells with
weight >= ``min_weight``; the interpolation weights are renormalised over them), and
``d = |v| t`` (``t`` the truncation, m) is read as the point's distance to the surface, so the
point contributes, like the log-odds end-point model, ``exp(-d^2 / (2 sigma^2))`` to the
*score* and ``-d^2 / (2 sigma^2)`` to the *log-likelihood*. A point on no observed cell, or in
the truncated region (``|v| >= 1``), is not matched and contributes the capped penalty
``-t^2 / (2 sigma^2)``.

With :class:`TsdfCells`, :func:`~slam2d.matching.likelihood.scan_likelihood`,
:func:`~slam2d.matching.likelihood.hill_climb` and :func:`~slam2d.matching.likelihood.propose`
are GMapping's hill climbing and improved proposal on this score (same moves, candidates, motion
prior and Gaussian fit).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numba import njit
from numba.extending import overload
from numpy.typing import NDArray

from slam2d.kernels import COW_TILE_MASK, tile_of
from slam2d.matching.likelihood import endpoint_cost, is_cell_model, miss_cost

FloatArray = NDArray[np.float64]


class TsdfCells(NamedTuple):
    """The TSDF cell model: the value and weight pools ``(capacity, 64, 64)`` of a
    :class:`~slam2d.maps.tiled_tsdf.TiledTsdf`, its lattice origin (m) and resolution (m per
    cell), the truncation ``t`` (m) and the weight below which a cell counts as unobserved."""

    values: NDArray[np.float32]
    weights: NDArray[np.float32]
    origin_x: float
    origin_y: float
    resolution: float
    truncation: float
    min_weight: float


@njit(cache=True, inline="always")
def _tsdf_at(
    values: NDArray[np.float32],
    weights: NDArray[np.float32],
    table: NDArray[np.int32],
    u: float,
    v: float,
    min_weight: float,
) -> tuple[float, bool]:
    """Bilinear TSDF value at continuous cell coordinates ``(u, v)`` over the observed cells of the
    four around it; ``(value, observed)``."""
    fu = u - 0.5
    fv = v - 0.5
    ix = int(math.floor(fu))
    iy = int(math.floor(fv))
    a = fu - ix
    b = fv - iy
    sw = 0.0
    sv = 0.0
    for dy in range(2):
        for dx in range(2):
            cx = ix + dx
            cy = iy + dy
            t = tile_of(table, cx, cy)
            if t < 0:
                continue
            if weights[t, cy & COW_TILE_MASK, cx & COW_TILE_MASK] < min_weight:
                continue
            wt = (a if dx else 1.0 - a) * (b if dy else 1.0 - b)
            sw += wt
            sv += wt * values[t, cy & COW_TILE_MASK, cx & COW_TILE_MASK]
    if sw <= 1e-9:
        return 0.0, False
    return sv / sw, True


@njit(cache=True, inline="always")
def _tsdf_cost(
    cells: TsdfCells, table: NDArray[np.int32], u: float, v: float, inv2s2: float
) -> tuple[bool, float]:
    """``d = |TSDF| t`` where the point lies on observed cells inside the truncation band."""
    val, ok = _tsdf_at(cells.values, cells.weights, table, u, v, cells.min_weight)
    a = abs(val)
    if ok and a < 1.0:
        return True, (a * cells.truncation) ** 2 * inv2s2
    return False, 0.0


@overload(endpoint_cost, inline="always")
def _endpoint_cost_tsdf(cells: Any, table: Any, u: Any, v: Any, inv2s2: Any) -> Any:
    if is_cell_model(cells, TsdfCells):

        def impl(cells: Any, table: Any, u: Any, v: Any, inv2s2: Any) -> Any:
            return _tsdf_cost(cells, table, u, v, inv2s2)

        return impl
    return None


@overload(miss_cost, inline="always")
def _miss_cost_tsdf(cells: Any, inv2s2: Any) -> Any:
    if is_cell_model(cells, TsdfCells):

        def impl(cells: Any, inv2s2: Any) -> Any:
            return cells.truncation * cells.truncation * inv2s2

        return impl
    return None
