"""Readings of any catalogue sensor by Beevers and Huang's beam model (numba kernels).

A beam is the cone ``axis +- Delta_beta`` (``SensorSpec.beam_width``, a half-angle). Its cells
are found by rays spread over the cone (at most half a cell apart at the far end; one ray for a
beam narrower than that), in one of two geometries:

- *traversed* (the simulator's default): every cell a ray passes through, at the distance at
  which the first ray *enters* it, so a beam is at least one cell wide, like a real beam that
  cannot slip between cells;
- *centre* (Beevers and Huang's analysis): the cells whose centre lies inside the cone, at their centre's
  distance; the number of beam cells then follows the cone's area, ``2 Delta_beta tau`` cells at
  distance ``tau``, as Beevers and Huang's formulas count them (a very narrow beam misses most cells).
 The beam runs outwards through its cells in order
of that distance until one *registers as occupied*: an occupied cell registers with probability
``1 - eps_F`` (``eps_full``), an empty one with probability ``eps_E`` (``eps_empty``), each cell
independently. The reading is the distance of that cell plus uniform range noise
``U[-sigma_r, sigma_r]`` (clipped at 0); a beam in which no cell within ``max_range`` registers
gives no return (``inf``). Each beam's axis is its nominal angle plus ``U[-sigma_beta, sigma_beta]``.
With ``beam_width = 0``, no misclassification and no noise the reading is exactly the ray cast of
:func:`slam2d.sim.lidar.cast_rays`.

Grids are ``(H, W)`` bool truth grids on a :class:`~slam2d.maps.grid.GridSpec` (``[iy, ix]``).
``wrap=True`` treats the grid as a torus (the setting of Beevers and Huang's analysis, where every cell
has the same surroundings); otherwise cells outside the grid are free and unmapped. Random draws
come from the caller's :class:`numpy.random.Generator` (passed into the kernels), so a
generator state fixes the result.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from slam2d.maps.grid import GridSpec
from slam2d.sensors.specs import RATE_CELL, SensorSpec
from slam2d.sim.lidar import axis_step

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

__all__ = [
    "BeamWorkspace",
    "beam_cells",
    "beam_cells_kernel",
    "beam_scratch",
    "first_detection",
    "sparse_scans",
]

SUBRAY_SPACING = 0.5
"""Largest gap (cells) between neighbouring rays of a cone at its far end."""


@numba.njit(cache=True)
def _subray_count(half: float, tmax: float) -> int:
    """Rays spread over a cone of half-angle ``half`` rad reaching ``tmax`` cells."""
    arc = 2.0 * half * tmax
    if arc <= SUBRAY_SPACING:
        return 1
    return int(math.ceil(arc / SUBRAY_SPACING)) + 1


@numba.njit(cache=True)
def beam_cells_kernel(
    h: int,
    w: int,
    wrap: bool,
    gx: float,
    gy: float,
    axis: float,
    half: float,
    tmax: float,
    centre: bool,
    stamp: IntArray,
    slot: IntArray,
    stamp_id: int,
    cells: IntArray,
    dist: FloatArray,
) -> int:
    """Fill ``cells``/``dist`` with the beam's flat cell indices and distances (cells); count.

    Distances are entry distances, or centre distances for ``centre`` (then only cells whose
    centre is within ``half`` of ``axis`` and ``tmax`` of the origin count).

    ``stamp``/``slot`` are ``(H * W,)`` scratch arrays; ``stamp_id`` must differ from every id used
    before with the same scratch (cells with ``stamp == stamp_id`` are this beam's).
    """
    n_sub = _subray_count(half, tmax)
    n = 0
    for k in range(n_sub):
        if n_sub == 1:
            a = axis
        else:
            a = axis - half + 2.0 * half * k / (n_sub - 1)
        dx = math.cos(a)
        dy = math.sin(a)
        ix = math.floor(gx)
        iy = math.floor(gy)
        sx, tdx, tnx = axis_step(gx, ix, dx, 0.0)
        sy, tdy, tny = axis_step(gy, iy, dy, 0.0)
        t = 0.0
        while t <= tmax:
            if wrap:
                cx = ix % w
                cy = iy % h
            else:
                if ix < 0 or ix >= w or iy < 0 or iy >= h:
                    break
                cx = ix
                cy = iy
            flat = cy * w + cx
            keep = True
            tc = t
            if centre:
                ex = ix + 0.5 - gx
                ey = iy + 0.5 - gy
                tc = math.sqrt(ex * ex + ey * ey)
                if tc > tmax:
                    keep = False
                elif half < math.pi and tc > 0.0:
                    da = math.atan2(ey, ex) - axis
                    da = (da + math.pi) % (2.0 * math.pi) - math.pi
                    keep = abs(da) <= half
            if keep:
                if stamp[flat] != stamp_id:
                    stamp[flat] = stamp_id
                    slot[flat] = n
                    cells[n] = flat
                    dist[n] = tc
                    n += 1
                elif tc < dist[slot[flat]]:
                    dist[slot[flat]] = tc
            if tnx < tny:
                t = tnx
                tnx += tdx
                ix += sx
            else:
                t = tny
                tny += tdy
                iy += sy
    return n


@numba.njit(cache=True)
def beam_scratch(n_cells: int) -> tuple[IntArray, IntArray, IntArray, FloatArray]:
    """Scratch arrays of :func:`beam_cells_kernel` for a grid of ``n_cells`` cells: ``stamp``
    (-1: unvisited), ``slot``, ``cells`` and ``dist``, each ``(n_cells,)``."""
    stamp = np.full(n_cells, -1, dtype=np.int64)
    slot = np.zeros(n_cells, dtype=np.int64)
    cells = np.zeros(n_cells, dtype=np.int64)
    dist = np.zeros(n_cells, dtype=np.float64)
    return stamp, slot, cells, dist


@numba.njit(cache=True)
def first_detection(
    occ_flat: NDArray[np.bool_],
    cells: IntArray,
    dist: FloatArray,
    order: IntArray,
    rmax: float,
    eps_empty: float,
    eps_full: float,
    rng: np.random.Generator,
) -> float:
    """Entry distance (cells) of the first beam cell (in ``order``) that registers occupied; -1: none."""
    for q in range(order.shape[0]):
        i = order[q]
        t = dist[i]
        if t > rmax:
            return -1.0
        u = rng.random()
        if occ_flat[cells[i]]:
            if u >= eps_full:
                return t
        elif u < eps_empty:
            return t
    return -1.0


class BeamWorkspace:
    """Scratch arrays of :func:`beam_cells_kernel` for one ``(H, W)`` grid (reused across beams)."""

    def __init__(self, h: int, w: int) -> None:
        self.stamp, self.slot, self.cells, self.dist = beam_scratch(h * w)
        self.next_id = 0


def beam_cells(
    shape: tuple[int, int],
    origin_cells: tuple[float, float],
    axis: float,
    half_width: float,
    reach_cells: float,
    wrap: bool = False,
    centre: bool = False,
    workspace: BeamWorkspace | None = None,
) -> tuple[IntArray, FloatArray]:
    """The cells of one beam: ``(iy, ix)`` ``(n, 2)`` int64 and distances ``(n,)`` (cells), sorted.

    ``origin_cells`` is the sensor position in grid units (``x`` along columns, ``y`` along rows),
    ``axis`` and ``half_width`` (rad) the beam's direction and half-angle, ``reach_cells`` its
    length; ``centre`` selects the centre-in-cone geometry (module docstring).
    """
    h, w = shape
    ws = BeamWorkspace(h, w) if workspace is None else workspace
    ws.next_id += 1
    n = beam_cells_kernel(
        h, w, wrap, float(origin_cells[0]), float(origin_cells[1]), float(axis), float(half_width),
        float(reach_cells), bool(centre), ws.stamp, ws.slot, ws.next_id, ws.cells, ws.dist,
    )  # fmt: skip
    order = np.argsort(ws.dist[:n], kind="stable")
    flat = ws.cells[:n][order]
    return np.stack([flat // w, flat % w], axis=1), ws.dist[:n][order].copy()


@numba.njit(cache=True)
def _scan_kernel(
    occ: NDArray[np.bool_],
    ox: float,
    oy: float,
    res: float,
    poses: FloatArray,
    angles: FloatArray,
    width: float,
    angle_noise: float,
    max_range: float,
    range_noise: float,
    eps_empty: float,
    eps_full: float,
    wrap: bool,
    rng: np.random.Generator,
    out: FloatArray,
) -> None:
    h, w = occ.shape
    occ_flat = occ.ravel()
    stamp, slot, cells, dist = beam_scratch(h * w)
    rmax = max_range / res
    sid = 0
    for i in range(poses.shape[0]):
        gx = (poses[i, 0] - ox) / res
        gy = (poses[i, 1] - oy) / res
        for j in range(angles.shape[0]):
            axis = poses[i, 2] + angles[j]
            if angle_noise > 0.0:
                axis += angle_noise * (2.0 * rng.random() - 1.0)
            n = beam_cells_kernel(h, w, wrap, gx, gy, axis, width, rmax, False, stamp, slot, sid, cells, dist)
            sid += 1
            order = np.argsort(dist[:n], kind="mergesort")
            t = first_detection(occ_flat, cells, dist, order, rmax, eps_empty, eps_full, rng)
            if t < 0.0:
                out[i, j] = np.inf
            else:
                r = t * res
                if range_noise > 0.0:
                    r += range_noise * (2.0 * rng.random() - 1.0)
                out[i, j] = max(r, 0.0)


def sparse_scans(
    occupied: NDArray[np.bool_],
    spec: GridSpec,
    sensor_poses: ArrayLike,
    sensor: SensorSpec,
    rng: np.random.Generator,
    angles: ArrayLike | None = None,
    wrap: bool = False,
    rate_cell: float | None = RATE_CELL,
) -> FloatArray:
    """Readings ``(K, N)`` (m; ``inf``: no return) of ``sensor`` from sensor poses ``(K, 3)``.

    ``angles`` ``(N,)`` (rad, sensor frame) default to the sensor's mounted ``beam_angles``. The
    beam model is the module's (Beevers and Huang); every draw comes from ``rng``. The catalogue's
    misclassification rates hold for cells of ``rate_cell`` m; on a grid of cell size ``res``
    they become ``1 - (1 - eps_E)^(res / rate_cell)`` and ``eps_F^(res / rate_cell)``, so that the
    chance of a false return per metre of free space, and of missing a wall of given thickness,
    does not depend on the grid (``None``: use the rates per cell of this grid as they are).
    """
    eps_e, eps_f = sensor.eps_empty, sensor.eps_full
    if rate_cell is not None:
        q = spec.resolution / rate_cell
        eps_e = 1.0 - (1.0 - eps_e) ** q
        eps_f = eps_f**q
    p = np.ascontiguousarray(np.asarray(sensor_poses, dtype=np.float64).reshape(-1, 3))
    a = sensor.beam_angles if angles is None else np.asarray(angles, dtype=np.float64).reshape(-1)
    a = np.ascontiguousarray(a)
    occ = np.ascontiguousarray(occupied, dtype=np.bool_)
    if occ.shape != spec.shape:
        raise ValueError(f"grid shape {occ.shape} does not match spec {spec.shape}")
    out = np.empty((p.shape[0], a.shape[0]), dtype=np.float64)
    _scan_kernel(
        occ, float(spec.origin_x), float(spec.origin_y), float(spec.resolution), p, a,
        float(sensor.beam_width), float(sensor.angle_noise), float(sensor.max_range),
        float(sensor.range_noise), float(eps_e), float(eps_f), bool(wrap), rng, out,
    )  # fmt: skip
    return out
