"""Maximum a posteriori occupancy grid with a forward sensor model (the GMapping report §3.3.1, Fig. 5;
Thrun, Burgard, Fox, *Probabilistic Robotics* §9.4).

The map ``m`` (one binary value per cell) maximises ``sum_i m_i l0 + sum_t log p(z_t | x_t, m)``
with ``l0 = logit(p(m_i))``. The forward model of one beam depends on the map only through the
expected range ``z*``: the distance along the beam to its first occupied cell. A return at range
``z`` has the density

    p(z | z*) = w_hit N(z; z*, sigma^2) + w_short lambda exp(-lambda z) [z < z*] + w_rand / z_max,

and a no-return beam (free space cleared up to a cap) has probability ``w_max`` if a cell on it
is occupied, ``1 - w_max`` otherwise. Hill climbing (Fig. 5) starts from the all-free map and
visits the cells in raster order, flipping a cell whenever the flip raises the log posterior,
until a sweep flips nothing. A flip's gain is exact and cheap: setting cell ``c`` occupied changes
only the beams whose first occupied cell lies beyond ``c``; freeing it changes only the beams whose
first occupied cell *is* ``c`` (their ``z*`` moves to the next occupied cell).

Each beam's cells are traced once (Bresenham) up to ``z + 4 sigma`` (farther cells cannot change
its likelihood) and stored in flat arrays, with the inverse index from cell to its beam
incidences; the sweep runs in numba. Cells that no beam reaches, or that lie only behind the
first occupied cell of every beam through them, are not decided by the data: they are reported
unknown (``-1``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import NDArray

from slam2d.config import MapsConfig
from slam2d.errors import ConfigError
from slam2d.maps.grid import GridSpec, grid_around
from slam2d.maps.raycast import line_into
from slam2d.maps.world_scans import WorldScan

FloatArray = NDArray[np.float64]
_SQRT_2PI = math.sqrt(2.0 * math.pi)


@dataclass(frozen=True)
class ForwardModel:
    """Parameters of the beam forward model (ranges in metres)."""

    sigma: float
    w_hit: float
    w_short: float
    lambda_short: float
    w_rand: float
    w_max: float

    @classmethod
    def from_config(cls, cfg: MapsConfig) -> ForwardModel:
        return cls(
            cfg.map_sigma, cfg.map_w_hit, cfg.map_w_short, cfg.map_lambda_short, cfg.map_w_rand, cfg.map_w_max
        )


@dataclass(frozen=True, eq=False)
class MapEstimate:
    """Result of :func:`map_occupancy_grid`.

    Attributes:
        spec: grid geometry.
        state: ``(H, W)`` int8: 1 occupied, 0 free, -1 not decided by the data.
        log_posterior: the maximised ``sum m_i l0 + sum log p(z | x, m)`` (up to a constant).
        sweeps: hill-climbing sweeps run; ``flips``: cell flips made; ``converged``: the last
            sweep flipped nothing; ``incidences``: beam-cell entries traced.
    """

    spec: GridSpec
    state: NDArray[np.int8]
    log_posterior: float
    sweeps: int
    flips: int
    converged: bool
    incidences: int = 0

    def probability_with_unknown(self) -> FloatArray:
        """``(H, W)`` 1.0 occupied, 0.0 free, NaN undecided (for the image writers)."""
        return np.where(self.state < 0, np.nan, self.state.astype(np.float64))


@njit(cache=True)
def _trace_lengths(
    ox: float, oy: float, res: float, starts: FloatArray, stops: FloatArray, lengths: NDArray[np.int64]
) -> None:
    for b in range(starts.shape[0]):
        x0 = int(math.floor((starts[b, 0] - ox) / res))
        y0 = int(math.floor((starts[b, 1] - oy) / res))
        x1 = int(math.floor((stops[b, 0] - ox) / res))
        y1 = int(math.floor((stops[b, 1] - oy) / res))
        lengths[b] = max(abs(x1 - x0), abs(y1 - y0)) + 1


@njit(cache=True)
def _trace(
    ox: float,
    oy: float,
    res: float,
    width: int,
    starts: FloatArray,
    stops: FloatArray,
    ptr: NDArray[np.int64],
    cells: NDArray[np.int64],
    dist: NDArray[np.float32],
) -> None:
    """Fill each beam's cells (flat ``iy * width + ix``) and their distances along the beam (m)."""
    nmax = 1
    for b in range(starts.shape[0]):
        nmax = max(nmax, ptr[b + 1] - ptr[b])
    buf = np.empty((nmax, 2), dtype=np.int64)
    for b in range(starts.shape[0]):
        sx = starts[b, 0]
        sy = starts[b, 1]
        dx = stops[b, 0] - sx
        dy = stops[b, 1] - sy
        n = math.sqrt(dx * dx + dy * dy)
        ux = dx / n if n > 0 else 1.0
        uy = dy / n if n > 0 else 0.0
        x0 = int(math.floor((sx - ox) / res))
        y0 = int(math.floor((sy - oy) / res))
        x1 = int(math.floor((stops[b, 0] - ox) / res))
        y1 = int(math.floor((stops[b, 1] - oy) / res))
        m = line_into(x0, y0, x1, y1, buf)
        q = ptr[b]
        for j in range(m):
            ix = buf[j, 0]
            iy = buf[j, 1]
            cells[q + j] = iy * width + ix
            cx = ox + (ix + 0.5) * res - sx
            cy = oy + (iy + 0.5) * res - sy
            dist[q + j] = max(cx * ux + cy * uy, 0.0)


@njit(cache=True, inline="always")
def _loglik(
    z: float,
    hit: bool,
    zmax: float,
    zstar: float,
    sigma: float,
    w_hit: float,
    w_short: float,
    lam: float,
    w_rand: float,
    w_max: float,
) -> float:
    """Log of the forward model of one beam with expected range ``zstar`` (inf: nothing occupied)."""
    if not hit:
        return math.log(w_max) if zstar < math.inf else math.log(1.0 - w_max)
    p = w_rand / zmax
    if z < zstar:
        p += w_short * lam * math.exp(-lam * z)
    if zstar < math.inf:
        e = (z - zstar) / sigma
        p += w_hit * math.exp(-0.5 * e * e) / (_SQRT_2PI * sigma)
    return math.log(p)


@njit(cache=True)
def _flip(
    c: int,
    apply: bool,
    beams: tuple[Any, ...],
    model: FloatArray,
    l0: float,
    occ: NDArray[np.bool_],
    first: NDArray[np.int64],
    cur: FloatArray,
    dirty: NDArray[np.bool_],
) -> float:
    """The exact change of the log posterior if compact cell ``c`` flips; with ``apply`` the flip is
    made (``occ``, ``first``, ``cur`` updated, and every cell of a beam whose state changed marked
    in ``dirty``: their gains changed). Flipping twice restores the state exactly.
    ``beams`` is ``(ptr, inc_cell, inc_dist, inc_beam, cell_ptr, cell_inc, z, hit, zmax)``."""
    ptr, inc_cell, inc_dist, inc_beam, cell_ptr, cell_inc, z, hit, zmax = beams
    sig, wh, ws, lam, wr, wm = model[0], model[1], model[2], model[3], model[4], model[5]
    to_occ = not occ[c]
    gain = l0 if to_occ else -l0
    if apply:
        occ[c] = to_occ
    for k in range(cell_ptr[c], cell_ptr[c + 1]):
        q = cell_inc[k]
        b = inc_beam[q]
        j = q - ptr[b]
        if to_occ:
            if j < first[b]:
                ll = _loglik(z[b], hit[b], zmax[b], inc_dist[q], sig, wh, ws, lam, wr, wm)
                gain += ll - cur[b]
                if apply:
                    first[b] = j
                    cur[b] = ll
                    for r in range(ptr[b], ptr[b + 1]):
                        dirty[inc_cell[r]] = True
        elif j == first[b]:
            nxt = ptr[b + 1] - ptr[b]
            zs = math.inf
            for r in range(q + 1, ptr[b + 1]):
                if occ[inc_cell[r]]:
                    nxt = r - ptr[b]
                    zs = inc_dist[r]
                    break
            ll = _loglik(z[b], hit[b], zmax[b], zs, sig, wh, ws, lam, wr, wm)
            gain += ll - cur[b]
            if apply:
                first[b] = nxt
                cur[b] = ll
                for r in range(ptr[b], ptr[b + 1]):
                    dirty[inc_cell[r]] = True
    return gain


@njit(cache=True)
def _mark_beams(
    c: int,
    ptr: NDArray[np.int64],
    inc_cell: NDArray[np.int32],
    inc_beam: NDArray[np.int32],
    cell_ptr: NDArray[np.int64],
    cell_inc: NDArray[np.int32],
    dirty: NDArray[np.bool_],
) -> None:
    """Mark every cell of every beam through compact cell ``c``."""
    for k in range(cell_ptr[c], cell_ptr[c + 1]):
        b = inc_beam[cell_inc[k]]
        for r in range(ptr[b], ptr[b + 1]):
            dirty[inc_cell[r]] = True


# long kernel: the sweep over cells with its incremental log-posterior bookkeeping is one loop nest
@njit(cache=True)
def _hill_climb(
    ptr: NDArray[np.int64],
    inc_cell: NDArray[np.int32],
    inc_dist: NDArray[np.float32],
    inc_beam: NDArray[np.int32],
    cell_ptr: NDArray[np.int64],
    cell_inc: NDArray[np.int32],
    flat: NDArray[np.int64],
    dense: NDArray[np.int32],
    width: int,
    z: FloatArray,
    hit: NDArray[np.bool_],
    zmax: FloatArray,
    model: FloatArray,
    l0: float,
    max_sweeps: int,
    occ: NDArray[np.bool_],
    first: NDArray[np.int64],
    cur: FloatArray,
) -> tuple[int, int, bool]:
    """Hill climbing from the all-free map. A sweep visits every compact cell in raster order and
    flips it if that raises the log posterior (Fig. 5), then tries to *move* every occupied cell to
    one of its 8 neighbours (free the cell, occupy the neighbour; kept if the pair raises the log
    posterior): single flips alone get stuck when a cell in front of a wall was set occupied before
    the wall cell was visited. ``dense`` maps a flat cell index to its compact id (-1: none).
    After the first sweep only cells on beams that changed are revisited, until a full sweep
    changes nothing. Returns (sweeps, changes, converged)."""
    nb = ptr.shape[0] - 1
    for b in range(nb):
        first[b] = ptr[b + 1] - ptr[b]
        m = model
        cur[b] = _loglik(z[b], hit[b], zmax[b], math.inf, m[0], m[1], m[2], m[3], m[4], m[5])
    ncell = cell_ptr.shape[0] - 1
    total = 0
    sweeps = 0
    converged = False
    eps = 1e-9
    beams = (ptr, inc_cell, inc_dist, inc_beam, cell_ptr, cell_inc, z, hit, zmax)
    dirty = np.ones(ncell, dtype=np.bool_)
    scratch = np.zeros(ncell, dtype=np.bool_)
    while sweeps < max_sweeps:
        sweeps += 1
        # only cells on beams that changed since the last visit can gain; when none are left, a
        # full sweep confirms convergence (and catches moves whose neighbour changed)
        full = sweeps == 1 or not dirty.any()
        todo = dirty.copy()
        dirty[:] = False
        changed = 0
        for c in range(ncell):
            if not (full or todo[c]):
                continue
            g = _flip(c, False, beams, model, l0, occ, first, cur, dirty)
            if g > eps:
                _flip(c, True, beams, model, l0, occ, first, cur, dirty)
                changed += 1
        for c in range(ncell):
            if not occ[c] or not (full or todo[c] or dirty[c]):
                continue
            fx = flat[c] % width
            fy = flat[c] // width
            for dy in range(-1, 2):
                for dx in range(-1, 2):
                    if (dx == 0 and dy == 0) or not occ[c]:
                        continue
                    nx = fx + dx
                    ny = fy + dy
                    if nx < 0 or ny < 0 or nx >= width or ny * width + nx >= dense.shape[0]:
                        continue
                    n = dense[ny * width + nx]
                    if n < 0 or occ[n]:
                        continue
                    # tentative: changes are marked in scratch, real marks only if the move is kept
                    g1 = _flip(c, True, beams, model, l0, occ, first, cur, scratch)
                    g2 = _flip(n, False, beams, model, l0, occ, first, cur, scratch)
                    if g1 + g2 > eps:
                        _flip(n, True, beams, model, l0, occ, first, cur, scratch)
                        _mark_beams(c, ptr, inc_cell, inc_beam, cell_ptr, cell_inc, dirty)
                        _mark_beams(n, ptr, inc_cell, inc_beam, cell_ptr, cell_inc, dirty)
                        changed += 1
                    else:
                        _flip(c, True, beams, model, l0, occ, first, cur, scratch)
        total += changed
        if changed == 0 and full:
            converged = True
            break
    return sweeps, total, converged


@njit(cache=True)
def _support(
    ptr: NDArray[np.int64], inc_cell: NDArray[np.int32], first: NDArray[np.int64], ncell: int
) -> NDArray[np.int64]:
    """Per compact cell, the number of beams on which it lies before or at their first occupied cell
    (the beams whose likelihood depends on the cell's value)."""
    out = np.zeros(ncell, dtype=np.int64)
    for b in range(ptr.shape[0] - 1):
        stop = min(ptr[b] + first[b], ptr[b + 1] - 1)
        for q in range(ptr[b], stop + 1):
            out[inc_cell[q]] += 1
    return out


@dataclass(frozen=True, eq=False)
class BeamCells:
    """The traced beams: beam ``b`` covers incidences ``ptr[b]:ptr[b+1]`` (in order along it), each
    with a compact cell id ``cell`` (into ``flat``: ``iy * width + ix``) and a distance ``dist`` (m);
    ``cell_ptr`` / ``cell_inc`` index the incidences of each compact cell. ``z``, ``hit``, ``zmax``
    are per beam."""

    spec: GridSpec
    ptr: NDArray[np.int64]
    cell: NDArray[np.int32]
    dist: NDArray[np.float32]
    beam: NDArray[np.int32]
    flat: NDArray[np.int64]
    cell_ptr: NDArray[np.int64]
    cell_inc: NDArray[np.int32]
    z: FloatArray
    hit: NDArray[np.bool_]
    zmax: FloatArray


def trace_beams(scans: Sequence[WorldScan], resolution: float, cfg: MapsConfig) -> BeamCells:
    """Trace every beam of ``scans`` on the grid of cell size ``resolution`` covering them all."""
    margin = 4.0 * cfg.map_sigma
    starts_l, stops_l, z_l, hit_l, zmax_l = [], [], [], [], []
    for s in scans:
        if s.ends.shape[0] == 0:
            continue
        d = s.ends - s.origin[None, :]
        r = np.hypot(d[:, 0], d[:, 1])
        ok = r > 0.0
        u = d[ok] / r[ok, None]
        rr = r[ok]
        h = s.hits[ok]
        reach = np.where(h, rr + margin, rr)
        starts_l.append(np.broadcast_to(s.origin, (rr.shape[0], 2)))
        stops_l.append(s.origin[None, :] + u * reach[:, None])
        z_l.append(rr)
        hit_l.append(h)
        zmax_l.append(np.full(rr.shape[0], max(s.range_max, float(rr.max()) + margin)))
    if not starts_l:
        raise ValueError("no beams to build a MAP grid from")
    starts = np.ascontiguousarray(np.vstack(starts_l))
    stops = np.ascontiguousarray(np.vstack(stops_l))
    spec = grid_around(np.vstack([starts, stops]), resolution, resolution)
    res, ox, oy = spec.resolution, spec.origin_x, spec.origin_y
    lengths = np.empty(starts.shape[0], dtype=np.int64)
    _trace_lengths(ox, oy, res, starts, stops, lengths)
    total = int(lengths.sum())
    if total > cfg.map_max_incidences:
        raise ConfigError(
            "maps.map_max_incidences",
            f"the MAP grid needs {total} beam-cell entries (limit {cfg.map_max_incidences}); "
            "use fewer scans (maps.keyframe_distance) or raise the limit",
        )
    ptr = np.zeros(starts.shape[0] + 1, dtype=np.int64)
    np.cumsum(lengths, out=ptr[1:])
    flat = np.empty(total, dtype=np.int64)
    dist = np.empty(total, dtype=np.float32)
    _trace(ox, oy, res, spec.width, starts, stops, ptr, flat, dist)
    # compact cell ids and the inverse index (cell -> incidences), vectorised
    uniq, inverse = np.unique(flat, return_inverse=True)
    del flat
    compact = inverse.astype(np.int32).reshape(-1)
    del inverse
    order = np.argsort(compact, kind="stable").astype(np.int32)
    cell_ptr = np.zeros(uniq.shape[0] + 1, dtype=np.int64)
    np.cumsum(np.bincount(compact, minlength=uniq.shape[0]), out=cell_ptr[1:])
    beam = np.repeat(np.arange(starts.shape[0], dtype=np.int32), lengths)
    return BeamCells(
        spec,
        ptr,
        compact,
        dist,
        beam,
        uniq.astype(np.int64),
        cell_ptr,
        order,
        np.concatenate(z_l),
        np.ascontiguousarray(np.concatenate(hit_l)),
        np.concatenate(zmax_l),
    )


def map_occupancy_grid(scans: Sequence[WorldScan], resolution: float, cfg: MapsConfig) -> MapEstimate:
    """The MAP occupancy grid of ``scans`` (world frame, known poses) on the grid of cell size
    ``resolution`` m (on the lattice of its multiples) that covers every beam. Raises
    :class:`ConfigError` when the beams would need more than ``maps.map_max_incidences`` beam-cell
    entries (memory)."""
    bc = trace_beams(scans, resolution, cfg)
    model = ForwardModel.from_config(cfg)
    params = np.array(
        [model.sigma, model.w_hit, model.w_short, model.lambda_short, model.w_rand, model.w_max],
        dtype=np.float64,
    )
    l0 = math.log(cfg.map_prior / (1.0 - cfg.map_prior))
    ncell = bc.flat.shape[0]
    nbeam = bc.ptr.shape[0] - 1
    occ = np.zeros(ncell, dtype=np.bool_)
    first = np.empty(nbeam, dtype=np.int64)
    cur = np.empty(nbeam, dtype=np.float64)
    dense = np.full(bc.spec.width * bc.spec.height, -1, dtype=np.int32)
    dense[bc.flat] = np.arange(ncell, dtype=np.int32)
    sweeps, flips, converged = _hill_climb(
        bc.ptr,
        bc.cell,
        bc.dist,
        bc.beam,
        bc.cell_ptr,
        bc.cell_inc,
        bc.flat,
        dense,
        bc.spec.width,
        bc.z,
        bc.hit,
        bc.zmax,
        params,
        l0,
        cfg.map_max_sweeps,
        occ,
        first,
        cur,
    )
    decided = _support(bc.ptr, bc.cell, first, ncell) >= cfg.map_min_support
    spec = bc.spec
    state = np.full(spec.width * spec.height, -1, dtype=np.int8)
    state[bc.flat[decided]] = occ[decided].astype(np.int8)
    log_post = float(cur.sum() + l0 * occ.sum())
    return MapEstimate(
        spec, state.reshape(spec.shape), log_post, int(sweeps), int(flips), bool(converged), int(bc.ptr[-1])
    )
