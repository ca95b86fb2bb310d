"""Truth worlds for the simulator: boolean occupancy grids with a reachable free-space mask.

Frames and units: every coordinate is in the world frame, metres; grids follow
:class:`slam2d.maps.grid.GridSpec` (array indexing ``[iy, ix]``, row 0 at the lowest y).
Builders draw every random choice from the passed :class:`numpy.random.Generator`, so a world is
a deterministic function of the generator's state.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from slam2d.config import SimConfig
from slam2d.errors import SimulationError
from slam2d.maps.grid import GridSpec
from slam2d.maps.world import World, clearance_map

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

__all__ = [
    "ROBOT_RADIUS",
    "World",
    "clearance_map",
    "corridor_world",
    "make_world",
    "office_building",
    "office_world",
    "random_world",
    "reachable_free_space",
]

ROBOT_RADIUS = 0.3
"""Radius (m) of the simulated robot's footprint; ``free_space`` keeps this clearance to walls."""


def reachable_free_space(
    occupied: BoolArray, spec: GridSpec, start_xy: tuple[float, float], radius: float = ROBOT_RADIUS
) -> BoolArray:
    """Cells with clearance ``>= radius`` that are 8-connected to the cell of ``start_xy`` (m)."""
    ok = clearance_map(occupied, spec.resolution) >= radius
    labels, _ = ndimage.label(ok, structure=np.ones((3, 3), dtype=bool))
    ix, iy = spec.world_to_cell(np.asarray(start_xy))
    if not (0 <= ix < spec.width and 0 <= iy < spec.height) or labels[iy, ix] == 0:
        raise SimulationError(f"start {start_xy} has less than {radius} m clearance")
    return np.asarray(labels == labels[iy, ix])


class Canvas:
    """Paints axis-aligned boxes (metres, world frame) into a bool grid."""

    def __init__(self, xmin: float, xmax: float, ymin: float, ymax: float, resolution: float) -> None:
        w = int(np.ceil((xmax - xmin) / resolution - 1e-9))
        h = int(np.ceil((ymax - ymin) / resolution - 1e-9))
        self.spec = GridSpec(resolution, xmin, ymin, w, h)
        self.occ = np.zeros((h, w), dtype=bool)

    def _idx(self, v0: float, v1: float, origin: float, n: int) -> tuple[int, int]:
        r = self.spec.resolution
        i0 = round((min(v0, v1) - origin) / r)
        i1 = max(round((max(v0, v1) - origin) / r), i0 + 1)
        return max(0, i0), min(n, i1)

    def box(self, x0: float, y0: float, x1: float, y1: float, value: bool = True) -> None:
        """Set the cells of the box ``[x0, x1] x [y0, y1]`` (at least one cell thick)."""
        i0, i1 = self._idx(x0, x1, self.spec.origin_x, self.spec.width)
        j0, j1 = self._idx(y0, y1, self.spec.origin_y, self.spec.height)
        self.occ[j0:j1, i0:i1] = value

    def world(self, start: tuple[float, float, float], name: str) -> World:
        free = reachable_free_space(self.occ, self.spec, (start[0], start[1]))
        return World(self.spec, self.occ, free, np.asarray(start, dtype=np.float64), name)


def _box_point_dist(box: tuple[float, float, float, float], p: tuple[float, float]) -> float:
    x0, y0, x1, y1 = box
    dx = max(x0 - p[0], 0.0, p[0] - x1)
    dy = max(y0 - p[1], 0.0, p[1] - y1)
    return float(np.hypot(dx, dy))


def office_world(rng: np.random.Generator, resolution: float = 0.05) -> World:
    """A rectilinear office floor of 30 m x 20 m (grid 31 m x 21 m with a margin).

    Layout: 0.15 m outer walls; an east-west corridor ``y in [8.8, 11.2]`` m along the whole
    floor; five rooms south and five north of it (partition positions jittered), each with a
    1.0 m door with jambs onto the corridor and a 1.0 m door into its neighbour (so rooms and
    corridor form many loops); 0.3 m pillars along the corridor walls (alternating sides) and
    2-4 clutter boxes per room kept >= 1.5 m from every door. Start: ``(2.0, 10.0, 0.0)``.
    """
    c = Canvas(-0.5, 30.5, -0.5, 20.5, resolution)
    t_out, t_in = 0.15, 0.1
    cy0, cy1 = 8.8, 11.2  # corridor free band
    c.box(0.0, 0.0, 30.0, t_out)
    c.box(0.0, 20.0 - t_out, 30.0, 20.0)
    c.box(0.0, 0.0, t_out, 20.0)
    c.box(30.0 - t_out, 0.0, 30.0, 20.0)
    c.box(t_out, cy0 - t_in, 30.0 - t_out, cy0)  # corridor south wall
    c.box(t_out, cy1, 30.0 - t_out, cy1 + t_in)  # corridor north wall
    door_w = 1.0
    doors: list[tuple[float, float]] = []
    corridor_doors: list[float] = []
    for side in (-1, 1):
        ry0, ry1 = (t_out, cy0 - t_in) if side < 0 else (cy1 + t_in, 20.0 - t_out)
        parts = np.array([6.0, 12.0, 18.0, 24.0]) + rng.uniform(-1.0, 1.0, 4)
        edges = np.concatenate([[t_out], parts, [30.0 - t_out]])
        for px in parts:
            c.box(px - t_in / 2, ry0, px + t_in / 2, ry1)
            dy = rng.uniform(ry0 + 1.2, ry1 - 1.2 - door_w)
            c.box(px - t_in / 2, dy, px + t_in / 2, dy + door_w, value=False)
            doors.append((float(px), float(dy + door_w / 2)))
        wall_y0, wall_y1 = (cy0 - t_in, cy0) if side < 0 else (cy1, cy1 + t_in)
        for i in range(5):
            lo, hi = edges[i] + 0.8, edges[i + 1] - 0.8 - door_w
            dx = rng.uniform(lo, hi)
            c.box(dx, wall_y0, dx + door_w, wall_y1, value=False)
            # door jambs protruding 0.15 m into the corridor
            jy0, jy1 = (cy0, cy0 + 0.15) if side < 0 else (cy1 - 0.15, cy1)
            c.box(dx - 0.1, jy0, dx, jy1)
            c.box(dx + door_w, jy0, dx + door_w + 0.1, jy1)
            doors.append((float(dx + door_w / 2), float(0.5 * (wall_y0 + wall_y1))))
            corridor_doors.append(float(dx + door_w / 2))
        # clutter: boxes against the room walls plus at most one free-standing table per room
        for i in range(5):
            x0, x1 = edges[i] + t_in / 2, edges[i + 1] - t_in / 2
            placed = 0
            for _ in range(40):
                if placed >= int(rng.integers(2, 5)):
                    break
                bw, bd = rng.uniform(0.4, 1.2), rng.uniform(0.4, 0.8)
                kind = int(rng.integers(0, 4))
                if kind == 0:  # against the outer wall
                    bx = rng.uniform(x0, x1 - bw)
                    box = (bx, ry0, bx + bw, ry0 + bd) if side < 0 else (bx, ry1 - bd, bx + bw, ry1)
                elif kind == 1:  # against the west partition
                    by = rng.uniform(ry0, ry1 - bw)
                    box = (x0, by, x0 + bd, by + bw)
                elif kind == 2:  # against the east partition
                    by = rng.uniform(ry0, ry1 - bw)
                    box = (x1 - bd, by, x1, by + bw)
                else:  # free-standing table, >= 1.3 m from the room walls
                    bx = rng.uniform(x0 + 1.3, x1 - 1.3 - bw)
                    by = rng.uniform(ry0 + 1.3, ry1 - 1.3 - bd)
                    box = (bx, by, bx + bw, by + bd)
                if any(_box_point_dist(box, d) < 1.5 for d in doors):
                    continue
                c.box(*box)
                placed += 1
    # pillars along the corridor, alternating sides, away from doors and the start
    x = 4.0 + rng.uniform(0.0, 1.0)
    side = 1
    while x < 29.0:
        if all(abs(x - d) > door_w / 2 + 0.5 for d in corridor_doors):
            py0, py1 = (cy0, cy0 + 0.3) if side < 0 else (cy1 - 0.3, cy1)
            c.box(x - 0.15, py0, x + 0.15, py1)
            side = -side
        x += rng.uniform(2.5, 4.0)
    return c.world((2.0, 10.0, 0.0), "office")


OFFICE_W, OFFICE_H = 30.0, 20.0
"""Size (m) of one floor of :func:`office_world`, the pitch of :func:`office_building`'s floors."""


def office_building(rng: np.random.Generator, tiles: int, resolution: float = 0.05) -> World:
    """``tiles x tiles`` floors of :func:`office_world` side by side, a building of ``30 tiles`` m x
    ``20 tiles`` m (``tiles == 1``: exactly :func:`office_world`).

    Floor ``(i, j)`` (``i`` east, ``j`` north; drawn from ``rng`` row by row, west to east) lies at
    ``(30 i, 20 j)`` m, so neighbours share their outer wall. East-west neighbours are joined by
    opening that wall over the corridor band (``y in [8.8, 11.2]`` m of each floor): the corridors
    run through. North-south neighbours are joined by a 1.6 m door at ``x in [2.2, 3.8]`` m of
    the floor, from the westmost north room into the westmost south room of the floor above, with
    any clutter within 1.5 m of the door cleared. Start: ``(2.0, 10.0, 0.0)``, in floor ``(0, 0)``.
    """
    if tiles == 1:
        return office_world(rng, resolution=resolution)
    if tiles < 1:
        raise SimulationError(f"office_tiles must be >= 1, got {tiles}")
    c = Canvas(-0.5, tiles * OFFICE_W + 0.5, -0.5, tiles * OFFICE_H + 0.5, resolution)
    for j in range(tiles):
        for i in range(tiles):
            floor = office_world(rng, resolution=resolution)
            h, w = floor.occupied.shape
            i0, j0 = round(i * OFFICE_W / resolution), round(j * OFFICE_H / resolution)
            h, w = min(h, c.spec.height - j0), min(w, c.spec.width - i0)
            c.occ[j0 : j0 + h, i0 : i0 + w] |= floor.occupied[:h, :w]
    for j in range(tiles):
        for i in range(tiles):
            x0, y0 = i * OFFICE_W, j * OFFICE_H
            if i + 1 < tiles:  # corridor to corridor through the shared east wall
                c.box(x0 + OFFICE_W - 0.25, y0 + 8.8, x0 + OFFICE_W + 0.25, y0 + 11.2, value=False)
            if j + 1 < tiles:  # room to room through the shared north wall
                c.box(x0 + 2.2, y0 + OFFICE_H - 1.5, x0 + 3.8, y0 + OFFICE_H + 1.5, value=False)
    return c.world((2.0, 10.0, 0.0), "office")


def random_world(
    rng: np.random.Generator,
    density: float = 0.1,
    size_m: float = 20.0,
    resolution: float = 0.05,
    block_m: float = 0.5,
) -> World:
    """A square world of side ``size_m`` (m) with outer walls and random ``block_m`` blocks.

    Each ``block_m x block_m`` coarse cell is occupied with probability ``density``; the 1.5 m x
    1.5 m square around the centre is kept free and is the start (yaw drawn uniformly).
    """
    if not 0.0 <= density < 1.0:
        raise SimulationError(f"density must be in [0, 1), got {density}")
    c = Canvas(-0.5, size_m + 0.5, -0.5, size_m + 0.5, resolution)
    n = max(1, round(size_m / block_m))
    blocks = rng.random((n, n)) < density
    mid = n // 2
    blocks[max(0, mid - 1) : mid + 2, max(0, mid - 1) : mid + 2] = False
    cell = size_m / n
    ys, xs = np.nonzero(blocks)
    for by, bx in zip(ys.tolist(), xs.tolist(), strict=True):
        c.box(bx * cell, by * cell, (bx + 1) * cell, (by + 1) * cell)
    t = 0.15
    c.box(0.0, 0.0, size_m, t)
    c.box(0.0, size_m - t, size_m, size_m)
    c.box(0.0, 0.0, t, size_m)
    c.box(size_m - t, 0.0, size_m, size_m)
    s = (mid + 0.5) * cell
    return c.world((s, s, float(rng.uniform(-np.pi, np.pi))), "random")


def corridor_world(rng: np.random.Generator, length_m: float = 88.0, resolution: float = 0.05) -> World:
    """A long 2 m wide corridor of ``length_m`` metres along +x with corners, doors and obstacles.

    The corridor interior is ``x in [0, length_m], y in [0, 2]``; at the west end it turns north
    into a 6 m stub, at the east end south into a 6 m stub (two 90-degree corners). Small 3 m x
    3 m rooms open off both walls through 1.0 m doors every 6-12 m; boxes of 0.2-0.5 m stand
    against the walls (at most 0.5 m deep, never in front of a door). Walls are solid outside the
    carved free space. Start: ``(1.0, 1.0, 0.0)``.
    """
    if length_m < 10.0:
        raise SimulationError(f"corridor length must be >= 10 m, got {length_m}")
    L = float(length_m)
    c = Canvas(-1.0, L + 1.0, -8.0, 10.0, resolution)
    c.occ[:] = True
    c.box(0.0, 0.0, L, 2.0, value=False)
    c.box(0.0, 2.0, 2.0, 8.0, value=False)  # west stub going north
    c.box(L - 2.0, -6.0, L, 0.0, value=False)  # east stub going south
    doors: list[float] = []
    x = 4.0 + rng.uniform(0.0, 3.0)
    while x < L - 6.0:
        north = bool(rng.random() < 0.5)
        if north:
            c.box(x - 1.5, 2.15, x + 1.5, 5.15, value=False)
            c.box(x - 0.5, 2.0, x + 0.5, 2.15, value=False)
        else:
            c.box(x - 1.5, -3.15, x + 1.5, -0.15, value=False)
            c.box(x - 0.5, -0.15, x + 0.5, 0.0, value=False)
        doors.append(x)
        x += rng.uniform(6.0, 12.0)
    # obstacles against the walls: boxes and pillars
    x = 3.0 + rng.uniform(0.0, 2.0)
    while x < L - 3.0:
        w = rng.uniform(0.2, 0.5)
        d = rng.uniform(0.2, 0.5)
        if all(abs(x - dx) > 1.2 for dx in doors):
            if rng.random() < 0.5:
                c.box(x, 0.0, x + w, d)
            else:
                c.box(x, 2.0 - d, x + w, 2.0)
        x += rng.uniform(2.0, 5.0)
    return c.world((1.0, 1.0, 0.0), "corridor")


def make_world(cfg: SimConfig, rng: np.random.Generator) -> World:
    """Build the world named by ``cfg.world`` at ``cfg.world_resolution``."""
    if cfg.world == "office":
        return office_building(rng, cfg.office_tiles, resolution=cfg.world_resolution)
    if cfg.world == "random":
        return random_world(rng, density=cfg.density, resolution=cfg.world_resolution)
    if cfg.world == "corridor":
        return corridor_world(rng, resolution=cfg.world_resolution)
    raise SimulationError(f"unknown world {cfg.world!r}")
