"""Simulated laser logs: a truth world, a collision-free trajectory, noisy odometry and scans.

Frames: ``world`` (truth map frame), ``odom`` (the frame wheel odometry integrates in; it coincides
with ``world`` at the first pose), ``robot`` (base) and ``laser`` (mounted at ``T_robot_laser``).
Units: metres, radians, seconds. Every random draw comes from ``np.random.default_rng(cfg.seed)``
in a fixed order (world, trajectory, odometry noise, range noise), so a seed fixes the result.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import contourpy
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from slam2d import geometry
from slam2d.config import SimConfig
from slam2d.errors import SimulationError
from slam2d.io.world_files import load_world, save_world, write_world_png
from slam2d.maps.grid import GridSpec
from slam2d.sensors.specs import sensor_spec
from slam2d.sim.lidar import cast_rays_batch, mark_visible
from slam2d.sim.sparse import sparse_scans
from slam2d.sim.worlds import World, make_world
from slam2d.types import Frame, LaserScan, OdometryTrack, Trajectory

FloatArray = NDArray[np.float64]

__all__ = [
    "OdometryFault",
    "SimResult",
    "beam_angles",
    "follow_wall",
    "inject_odometry_fault",
    "load_world",
    "plan_trajectory",
    "save_world",
    "simulate",
    "simulate_odometry",
    "simulate_scans",
    "write_simulation",
]

T0 = 1000.0
"""Stamp (s) of the first simulated frame."""

HEADER_IF_SET = ("office_tiles",)
"""``sim`` settings the log header names only when they differ from their default, so that the logs
of the settings that existed before them are unchanged to the byte."""

PLAN_RES = 0.1  # planning grid cell (m)
PLAN_CLEARANCE = 0.4  # hard clearance (m) of planning-graph nodes
GOAL_CLEARANCE = 0.6  # goals are drawn among nodes with at least this clearance (m)
COST_REF = 1.0  # clearance (m) above which a node costs nothing extra
COST_WEIGHT = 5.0  # extra cost factor of a node at PLAN_CLEARANCE
SAFE_CLEARANCE = 0.3  # the controller never moves into a cell with less clearance (m)
VISIT_RANGE = 4.0  # nodes seen within this range (m) from the driven path count as visited
VISIT_EVERY = 5  # ... checked from every VISIT_EVERY-th pose
VISIT_ANGLES = np.linspace(-np.pi, np.pi, 120, endpoint=False)  # ... in all directions
MIN_GOAL_DIST = 2.0  # goals are at least this far (m, along the graph) from the robot
P_RANDOM_GOAL = 0.05  # probability of a uniformly random goal instead of the nearest unvisited one
LOOKAHEAD = 0.4  # pure-pursuit look-ahead (m)
K_TURN = 2.0  # yaw-rate gain (1/s) on the heading error
STOP_ANGLE = 0.6  # heading error (rad) at which the robot stops and turns on the spot
ACCEL = 1.0  # forward acceleration limit (m/s^2)
GOAL_TOL = 0.3  # a goal counts as reached within this distance (m)
WALL_LOOKAHEAD = 0.2  # pure-pursuit look-ahead (m) when following walls: cuts corners by < 5 cm


@dataclass(frozen=True, eq=False)
class SimResult:
    """A simulated run.

    Attributes:
        world: the truth world.
        truth: true robot base poses in the world frame at the frame stamps.
        odometry: noisy odometry poses ``T_odom_robot`` at the same stamps.
        frames: one :class:`Frame` per step (scan + odometry pose).
        config: the configuration that produced it.
        fault: the injected odometry fault (``sim.odom_fault``), None without one.
    """

    world: World
    truth: Trajectory
    odometry: OdometryTrack
    frames: list[Frame]
    config: SimConfig
    fault: OdometryFault | None = None


@dataclass(frozen=True)
class OdometryFault:
    """Where an injected odometry fault is: ``kind`` (``sim.odom_fault``), the scans
    ``start <= k < end`` whose odometry it changes directly (a jump: ``end = start + 1``; the
    odometry after ``end`` carries its offset on), and ``size``: the jump (m), the truth's turn
    over a frozen stretch (deg) or the wheel's scale factor."""

    kind: str
    start: int
    end: int
    size: float


# --------------------------------------------------------------------------------------------
# trajectory planning


class _Planner:
    """8-connected planning graph on a ``PLAN_RES`` grid of cells with clearance >= PLAN_CLEARANCE."""

    def __init__(self, world: World) -> None:
        spec = world.spec
        f = max(1, round(PLAN_RES / spec.resolution))
        self.res = f * spec.resolution
        h, w = spec.height // f, spec.width // f
        self.shape = (h, w)
        self.ox, self.oy = spec.origin_x, spec.origin_y
        self.fine_clear = world.clearance()
        clear = self.fine_clear[: h * f, : w * f].reshape(h, f, w, f).min(axis=(1, 3))
        free = world.free_space[: h * f, : w * f].reshape(h, f, w, f).all(axis=(1, 3))
        ok = free & (clear >= PLAN_CLEARANCE)
        labels, _ = ndimage.label(ok, structure=np.ones((3, 3), dtype=bool))
        sx, sy = self.cell(world.start[0], world.start[1])
        if not (0 <= sx < w and 0 <= sy < h) or labels[sy, sx] == 0:
            raise SimulationError("the start pose is not on the planning graph (too close to a wall)")
        self.node_mask = labels == labels[sy, sx]
        self.node_id = np.full((h, w), -1, dtype=np.int64)
        ys, xs = np.nonzero(self.node_mask)
        self.node_id[ys, xs] = np.arange(ys.size)
        self.node_xy = np.stack([self.ox + (xs + 0.5) * self.res, self.oy + (ys + 0.5) * self.res], axis=1)
        self.node_fine = np.stack([ys * f + f // 2, xs * f + f // 2], axis=1)
        node_clear = clear[ys, xs]
        self.good_goal = node_clear >= GOAL_CLEARANCE
        pen = np.clip((COST_REF - node_clear) / (COST_REF - PLAN_CLEARANCE), 0.0, 1.0) ** 2
        rows: list[NDArray[np.int64]] = []
        cols: list[NDArray[np.int64]] = []
        wts: list[FloatArray] = []
        for dy, dx in ((0, 1), (1, 0), (1, 1), (1, -1)):
            a = self.node_id[max(0, -dy) : h - max(0, dy), max(0, -dx) : w - max(0, dx)]
            b = self.node_id[max(0, dy) : h - max(0, -dy), max(0, dx) : w - max(0, -dx)]
            m = (a >= 0) & (b >= 0)
            ia, ib = a[m], b[m]
            step = self.res * math.hypot(dx, dy)
            rows.append(ia)
            cols.append(ib)
            wts.append(step * (1.0 + COST_WEIGHT * 0.5 * (pen[ia] + pen[ib])))
        n = ys.size
        self.graph = coo_matrix(
            (np.concatenate(wts), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)
        ).tocsr()

    def cell(self, x: float, y: float) -> tuple[int, int]:
        return math.floor((x - self.ox) / self.res), math.floor((y - self.oy) / self.res)

    def nearest_node(self, x: float, y: float) -> int:
        d = np.hypot(self.node_xy[:, 0] - x, self.node_xy[:, 1] - y)
        return int(np.argmin(d))

    def fine_clearance_at(self, spec: GridSpec, x: float, y: float) -> float:
        ix = math.floor((x - spec.origin_x) / spec.resolution)
        iy = math.floor((y - spec.origin_y) / spec.resolution)
        if not (0 <= ix < spec.width and 0 <= iy < spec.height):
            return 0.0
        return float(self.fine_clear[iy, ix])


def _smooth(path: FloatArray, window: int = 5) -> FloatArray:
    """Moving average of a ``(M, 2)`` polyline, endpoints kept."""
    if path.shape[0] <= window:
        return path
    k = np.ones(window) / window
    pad = window // 2
    padded = np.concatenate([np.repeat(path[:1], pad, 0), path, np.repeat(path[-1:], pad, 0)])
    out = np.stack([np.convolve(padded[:, i], k, mode="valid") for i in range(2)], axis=1)
    out[0], out[-1] = path[0], path[-1]
    return out


def _unicycle(x: float, y: float, th: float, v: float, w: float, dt: float) -> tuple[float, float, float]:
    """Exact unicycle integration over ``dt`` s at forward speed ``v`` m/s and yaw rate ``w`` rad/s."""
    if abs(w) < 1e-9:
        return x + v * dt * math.cos(th), y + v * dt * math.sin(th), th
    th2 = th + w * dt
    r = v / w
    return x + r * (math.sin(th2) - math.sin(th)), y - r * (math.cos(th2) - math.cos(th)), th2


def _pursue(
    path: FloatArray,
    pose: tuple[float, float, float, float],
    out: FloatArray,
    k: int,
    k_stop: int,
    cfg: SimConfig,
    clearance_at: Callable[[float, float], float],
    lookahead: float = LOOKAHEAD,
) -> tuple[int, tuple[float, float, float, float]]:
    """Follow the ``(M, 2)`` polyline ``path`` by pure pursuit, writing poses to ``out[k:k_stop]``.

    ``pose`` is ``(x, y, theta, v_prev)`` (m, rad, m/s); the target is the first path point
    ``lookahead`` m or more away. Stops at ``k_stop`` or when the end of
    the path is within ``GOAL_TOL``; never moves into a place with less than ``SAFE_CLEARANCE``
    m of clearance (``clearance_at(x, y)``, metres). Returns the next free index and pose.
    """
    x, y, th, v_prev = pose
    dt = 1.0 / cfg.rate_hz
    m = path.shape[0]
    i = 0
    gx, gy = path[-1]
    while k < k_stop:
        while i < m - 1 and math.hypot(path[i, 0] - x, path[i, 1] - y) < lookahead:
            i += 1
        d_goal = math.hypot(gx - x, gy - y)
        if i == m - 1 and d_goal < GOAL_TOL:
            break
        tx, ty = path[i]
        e = float(geometry.wrap_angle(math.atan2(ty - y, tx - x) - th))
        om = max(-cfg.turn_rate, min(cfg.turn_rate, K_TURN * e))
        v = cfg.speed * max(0.0, 1.0 - abs(e) / STOP_ANGLE)
        v = min(v, v_prev + ACCEL * dt, 0.5 * d_goal + 0.1)
        nx, ny, nth = _unicycle(x, y, th, v, om, dt)
        if v > 0.0 and clearance_at(nx, ny) < SAFE_CLEARANCE:
            v = 0.0
            nx, ny, nth = _unicycle(x, y, th, 0.0, om, dt)
        x, y, th = nx, ny, nth
        v_prev = v
        out[k] = (x, y, th)
        k += 1
    return k, (x, y, th, v_prev)


def wall_contour(world: World, distance: float, side: str) -> FloatArray:
    """The closed ``(M, 2)`` polyline (world frame, m) at ``distance`` m from the building's walls.

    It is the longest iso-line of the clearance field at ``distance`` (the one around the largest
    connected set of walls: the outer walls with every wall joined to them, rooms entered through
    their doors), ordered so that the walls lie on the robot's ``side`` ("right" or "left") and
    resampled every 0.1 m.
    """
    spec = world.spec
    res = spec.resolution
    clear = world.clearance()
    xs = spec.origin_x + (np.arange(spec.width) + 0.5) * res
    ys = spec.origin_y + (np.arange(spec.height) + 0.5) * res
    lines = contourpy.contour_generator(xs, ys, clear).lines(distance)
    loops = [np.asarray(ln, dtype=np.float64) for ln in lines if len(ln) > 3]
    # only iso-lines in the free space the robot can reach from the start
    loops = [lp for lp in loops if _reachable_fraction(world, lp) >= 0.9]
    if not loops:
        raise SimulationError(f"no reachable wall to follow at sim.wall_distance={distance} m")
    lengths = [float(np.hypot(*np.diff(lp, axis=0).T).sum()) for lp in loops]
    loop = loops[int(np.argmax(lengths))]
    # resample every 0.1 m and smooth the cell steps away
    seg = np.hypot(*np.diff(loop, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    t = np.arange(0.0, s[-1], 0.1)
    loop = np.stack([np.interp(t, s, loop[:, 0]), np.interp(t, s, loop[:, 1])], axis=1)
    loop = _smooth(loop)
    # walls on the requested side: the clearance grows to the left of the direction of travel
    grads: list[FloatArray] = list(np.gradient(clear, res))
    grad_y, grad_x = grads
    ix = np.clip(((loop[:, 0] - spec.origin_x) / res).astype(np.int64), 0, spec.width - 1)
    iy = np.clip(((loop[:, 1] - spec.origin_y) / res).astype(np.int64), 0, spec.height - 1)
    tang = np.roll(loop, -1, axis=0) - loop
    left = tang[:, 0] * grad_y[iy, ix] - tang[:, 1] * grad_x[iy, ix]
    if (float(np.sum(left)) > 0.0) != (side == "right"):
        loop = loop[::-1].copy()
    return loop


def _reachable_fraction(world: World, points: FloatArray) -> float:
    """Fraction of the ``(M, 2)`` points (m) in ``world.free_space``."""
    spec = world.spec
    ix = np.floor((points[:, 0] - spec.origin_x) / spec.resolution).astype(np.int64)
    iy = np.floor((points[:, 1] - spec.origin_y) / spec.resolution).astype(np.int64)
    ok = (ix >= 0) & (ix < spec.width) & (iy >= 0) & (iy < spec.height)
    inside = np.zeros(points.shape[0], dtype=bool)
    inside[ok] = world.free_space[iy[ok], ix[ok]]
    return float(inside.mean())


def follow_wall(world: World, cfg: SimConfig, rng: np.random.Generator) -> FloatArray:
    """True robot poses ``(cfg.steps, 3)`` of a wall-following robot, one every ``1 / cfg.rate_hz`` s.

    The robot drives from the start (on the explorer's planning graph) to the nearest point of
    :func:`wall_contour` (walls at
    ``cfg.wall_distance`` m on its ``cfg.wall_side``, drawn from ``rng`` for ``"either"``) and
    follows it round and round with the explorer's pure-pursuit controller and limits. This is how
    a robot with short-range sensors (IR rangefinders reaching 0.8 m) maps a building: the
    explorer of :func:`plan_trajectory` stays ~1 m from walls, out of their reach.
    """
    side = cfg.wall_side
    if side == "either":
        side = "right" if rng.random() < 0.5 else "left"
    loop = wall_contour(world, cfg.wall_distance, side)
    clear = world.clearance()
    spec = world.spec

    def clearance_at(x: float, y: float) -> float:
        ix = math.floor((x - spec.origin_x) / spec.resolution)
        iy = math.floor((y - spec.origin_y) / spec.resolution)
        if not (0 <= ix < spec.width and 0 <= iy < spec.height):
            return 0.0
        return float(clear[iy, ix])

    out = np.empty((cfg.steps, 3))
    pose = (float(world.start[0]), float(world.start[1]), float(world.start[2]), 0.0)
    out[0] = pose[:3]
    # the way to the wall: the explorer's planning graph, to the loop point nearest along it
    planner = _Planner(world)
    origin = planner.nearest_node(pose[0], pose[1])
    dist, pred = dijkstra(planner.graph, directed=False, indices=origin, return_predecessors=True)
    near = np.array([planner.nearest_node(px, py) for px, py in loop[::5]])
    j = 5 * int(np.argmin(dist[near]))
    if not np.isfinite(dist[near[j // 5]]):
        raise SimulationError("the wall to follow is not reachable from the start")
    nodes = [int(near[j // 5])]
    while pred[nodes[-1]] >= 0:
        nodes.append(int(pred[nodes[-1]]))
    approach = np.concatenate([planner.node_xy[np.array(nodes[::-1])], loop[j : j + 1]])
    k, pose = _pursue(approach, pose, out, 1, cfg.steps, cfg, clearance_at)
    loop = np.roll(loop, -j, axis=0)
    length = float(np.hypot(*np.diff(loop, axis=0).T).sum())
    laps = int(cfg.steps * cfg.speed / cfg.rate_hz / max(length, 1e-3)) + 2
    path = np.tile(loop, (laps, 1))
    k, _ = _pursue(path, pose, out, k, cfg.steps, cfg, clearance_at, WALL_LOOKAHEAD)
    out[k:] = out[k - 1]
    out[:, 2] = geometry.wrap_angle(out[:, 2])
    return out


def plan_trajectory(world: World, cfg: SimConfig, rng: np.random.Generator) -> FloatArray:
    """True robot poses ``(cfg.steps, 3)`` in the world frame, one every ``1 / cfg.rate_hz`` s.

    The robot starts at ``world.start`` and explores: it repeatedly picks a goal (mostly the
    nearest node of the planning graph not yet seen within ``VISIT_RANGE`` m from the driven
    path, sometimes a random one; once everything is seen the marks are cleared, so areas are
    revisited and loops closed), plans a clearance-weighted
    Dijkstra path on a ``PLAN_RES`` grid inflated to ``PLAN_CLEARANCE`` and follows it with a
    pure-pursuit unicycle controller limited by ``cfg.speed`` and ``cfg.turn_rate``. The robot
    never moves into a cell with less than ``SAFE_CLEARANCE`` m clearance.
    """
    planner = _Planner(world)
    spec = world.spec
    dt = 1.0 / cfg.rate_hz
    n_steps = cfg.steps
    out = np.empty((n_steps, 3))
    x, y, th = (float(v) for v in world.start)
    out[0] = (x, y, th)
    k = 1
    v_prev = 0.0
    visited = np.zeros(planner.node_xy.shape[0], dtype=bool)
    while k < n_steps:
        cur = planner.nearest_node(x, y)
        dist, pred = dijkstra(planner.graph, directed=False, indices=cur, return_predecessors=True)
        reach = np.isfinite(dist)
        cand = reach & ~visited & planner.good_goal & (dist > MIN_GOAL_DIST)
        if not cand.any():
            visited[:] = False
            cand = reach & planner.good_goal & (dist > MIN_GOAL_DIST)
        if not cand.any():
            cand = reach & (dist > 2.0 * planner.res)
        if not cand.any():  # nowhere to go: turn on the spot
            while k < n_steps:
                th += cfg.turn_rate * dt
                out[k] = (x, y, th)
                k += 1
            break
        idx = np.flatnonzero(cand)
        if rng.random() < P_RANDOM_GOAL:
            goal = int(idx[rng.integers(idx.size)])
        else:
            goal = int(idx[np.argmin(dist[idx] * rng.uniform(1.0, 1.5, idx.size))])
        nodes = [goal]
        while nodes[-1] != cur:
            nodes.append(int(pred[nodes[-1]]))
        path = _smooth(planner.node_xy[np.array(nodes[::-1])])
        budget = int(3.0 * dist[goal] / (cfg.speed * dt)) + int(2.0 * math.pi / (cfg.turn_rate * dt)) + 20
        k_start = k
        k, (x, y, th, v_prev) = _pursue(
            path,
            (x, y, th, v_prev),
            out,
            k,
            min(n_steps, k_start + budget),
            cfg,
            lambda px, py: planner.fine_clearance_at(spec, px, py),
        )
        # nodes seen (within VISIT_RANGE) from the driven segment count as visited
        seg = out[max(0, k_start - 1) : k : VISIT_EVERY]
        seen = mark_visible(world.occupied, spec, seg, VISIT_ANGLES, VISIT_RANGE)
        visited |= seen[planner.node_fine[:, 0], planner.node_fine[:, 1]]
    out[:, 2] = geometry.wrap_angle(out[:, 2])
    return out


# --------------------------------------------------------------------------------------------
# odometry and laser


def _decompose_batch(poses: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Vectorised :func:`slam2d.motion.odometry.decompose` of consecutive poses ``(K, 3)`` -> ``(K-1,)``."""
    d = poses[1:, :2] - poses[:-1, :2]
    trans = np.hypot(d[:, 0], d[:, 1])
    rot1 = np.where(trans > 1e-3, geometry.wrap_angle(np.arctan2(d[:, 1], d[:, 0]) - poses[:-1, 2]), 0.0)
    back = np.abs(rot1) > np.pi / 2
    rot1 = np.where(back, geometry.wrap_angle(rot1 + np.pi), rot1)
    trans = np.where(back, -trans, trans)
    rot2 = geometry.wrap_angle(poses[1:, 2] - poses[:-1, 2] - rot1)
    return rot1, trans, rot2


def simulate_odometry(
    truth: ArrayLike,
    alphas: tuple[float, float, float, float],
    rng: np.random.Generator,
    trans_bias: float = 0.0,
    rot_bias: float = 0.0,
) -> FloatArray:
    """Noisy odometry poses ``(K, 3)`` in the odom frame for true poses ``(K, 3)``.

    Each true increment is decomposed into ``(rot1, trans, rot2)``; zero-mean Gaussian noise with
    the standard deviations of :func:`slam2d.motion.odometry.motion_stds` is added, then the
    systematic errors: ``trans *= 1 + trans_bias`` (relative scale error) and
    ``rot2 += rot_bias * |trans|`` (rad per metre driven). The noisy increments are integrated
    from ``truth[0]`` (the odom frame coincides with the world frame at the start).
    """
    p = np.asarray(truth, dtype=np.float64).reshape(-1, 3)
    rot1, trans, rot2 = _decompose_batch(p)
    a1, a2, a3, a4 = alphas
    s_r1 = np.sqrt(a1 * rot1**2 + a2 * trans**2)
    s_t = np.sqrt(a3 * trans**2 + a4 * (rot1**2 + rot2**2))
    s_r2 = np.sqrt(a1 * rot2**2 + a2 * trans**2)
    noise = rng.standard_normal((rot1.shape[0], 3))
    r1 = rot1 + s_r1 * noise[:, 0]
    t = trans * (1.0 + trans_bias) + s_t * noise[:, 1]
    r2 = rot2 + s_r2 * noise[:, 2] + rot_bias * np.abs(trans)
    theta = p[0, 2] + np.concatenate([[0.0], np.cumsum(r1 + r2)])
    heading = theta[:-1] + r1
    x = p[0, 0] + np.concatenate([[0.0], np.cumsum(t * np.cos(heading))])
    y = p[0, 1] + np.concatenate([[0.0], np.cumsum(t * np.sin(heading))])
    return np.stack([x, y, geometry.wrap_angle(theta)], axis=1)


def _arc(ds: FloatArray, dth: FloatArray) -> FloatArray:
    """Increments ``(K, 3)`` (previous robot frame) of arcs of length ``ds`` (m) turning ``dth`` (rad)."""
    h = 0.5 * dth
    return np.stack([ds * np.cos(h), ds * np.sin(h), dth], axis=1)


def _integrate(start: FloatArray, inc: FloatArray) -> FloatArray:
    """Poses ``(K + 1, 3)`` from ``start`` ``(3,)`` and ``K`` increments ``(K, 3)`` (each in the
    previous pose's frame)."""
    theta = start[2] + np.concatenate([[0.0], np.cumsum(inc[:, 2])])
    c, s = np.cos(theta[:-1]), np.sin(theta[:-1])
    x = start[0] + np.concatenate([[0.0], np.cumsum(c * inc[:, 0] - s * inc[:, 1])])
    y = start[1] + np.concatenate([[0.0], np.cumsum(s * inc[:, 0] + c * inc[:, 1])])
    return np.stack([x, y, geometry.wrap_angle(theta)], axis=1)


def _turn_window(truth: FloatArray, start: int, length: int, turn: float) -> int:
    """First scan ``k0 >= start`` where the truth's heading changes by at least ``turn`` (rad)
    over ``length`` scans, moved on (within ``length`` scans) to where that change is largest, so
    the window ``[k0, k0 + length]`` holds the whole turn. Deterministic."""
    yaw = np.unwrap(truth[:, 2])
    net = np.abs(yaw[start + length :] - yaw[start : yaw.shape[0] - length])
    hit = np.flatnonzero(net >= turn)
    if hit.size == 0:
        raise SimulationError(
            f"sim.odom_fault=freeze_turn: no turn of {np.rad2deg(turn):.0f} deg within "
            f"{length} scans after scan {start}"
        )
    k0 = int(hit[0])
    return start + k0 + int(np.argmax(net[k0 : k0 + length + 1]))


def inject_odometry_fault(
    odom: ArrayLike, truth: ArrayLike, cfg: SimConfig
) -> tuple[FloatArray, OdometryFault | None]:
    """The odometry poses ``(K, 3)`` (odom frame) with ``cfg.odom_fault`` injected, and where.

    * ``freeze_turn``: the odometry holds its value at scan ``k0`` for the next
      ``cfg.odom_fault_duration`` scans (it reports no motion), then goes on with its own
      increments from there; ``k0`` is the first turn of ``odom_fault_turn_deg`` at or after
      ``odom_fault_start`` (:func:`_turn_window`).
    * ``jump``: from scan ``odom_fault_start`` on, every odometry pose is moved by
      ``odom_fault_jump`` m along ``odom_fault_jump_deg`` (odometry frame): one step jumps.
    * ``wheel_scale``: from ``odom_fault_start`` for ``odom_fault_duration`` scans (0: to the end)
      one wheel of a differential drive with wheel base ``b = odom_wheel_base`` reports
      ``odom_fault_wheel_scale`` times its travel. The wheels' travel comes from the true
      increment (arc length ``ds``, turn ``dth``: ``ds ± b dth / 2``); the faulty wheel's is
      scaled, and the difference between the recombined arc and the true one is added to the
      noisy odometry increment.

    ``odom_fault="none"`` returns the input unchanged (the same array values) and ``None``.
    """
    o = np.asarray(odom, dtype=np.float64).reshape(-1, 3)
    p = np.asarray(truth, dtype=np.float64).reshape(-1, 3)
    kind = cfg.odom_fault
    n = o.shape[0]
    if kind == "none":
        return o, None
    if cfg.odom_fault_start >= n:
        raise SimulationError(f"sim.odom_fault_start={cfg.odom_fault_start} is past the last scan ({n - 1})")
    inc = geometry.between(o[:-1], o[1:])  # inc[k - 1]: from scan k - 1 to scan k
    if kind == "jump":
        k = cfg.odom_fault_start
        a = math.radians(cfg.odom_fault_jump_deg)
        out = o.copy()
        out[k:, 0] += cfg.odom_fault_jump * math.cos(a)
        out[k:, 1] += cfg.odom_fault_jump * math.sin(a)
        return out, OdometryFault(kind, k, k + 1, cfg.odom_fault_jump)
    length = cfg.odom_fault_duration
    if kind == "freeze_turn":
        if length < 1 or cfg.odom_fault_start + length >= n:
            raise SimulationError("sim.odom_fault=freeze_turn needs 1 <= odom_fault_duration < scans left")
        k0 = _turn_window(p, cfg.odom_fault_start, length, math.radians(cfg.odom_fault_turn_deg))
        inc[k0 : k0 + length] = 0.0  # scans k0 + 1 .. k0 + length report scan k0's odometry
        turned = float(np.rad2deg(abs(np.unwrap(p[:, 2])[k0 + length] - np.unwrap(p[:, 2])[k0])))
        return _integrate(o[0], inc), OdometryFault(kind, k0 + 1, k0 + length + 1, turned)
    # wheel_scale
    k0 = cfg.odom_fault_start
    k1 = n if length == 0 else min(n, k0 + length)
    true_inc = geometry.between(p[k0 - 1 : k1 - 1], p[k0:k1])
    dth = geometry.wrap_angle(true_inc[:, 2])
    ds = np.sign(true_inc[:, 0]) * np.hypot(true_inc[:, 0], true_inc[:, 1])
    half = 0.5 * cfg.odom_wheel_base * dth
    right, left = ds + half, ds - half
    if cfg.odom_fault_wheel == "right":
        right = right * cfg.odom_fault_wheel_scale
    else:
        left = left * cfg.odom_fault_wheel_scale
    ds2, dth2 = 0.5 * (right + left), (right - left) / cfg.odom_wheel_base
    inc[k0 - 1 : k1 - 1] += _arc(ds2, dth2) - _arc(ds, dth)
    return _integrate(o[0], inc), OdometryFault(kind, k0, k1, cfg.odom_fault_wheel_scale)


def beam_angles(beams: int, fov_deg: float) -> FloatArray:
    """``(beams,)`` angles (rad, laser frame) evenly over ``fov_deg`` centred on the front (+x)."""
    fov = math.radians(fov_deg)
    if beams == 1:
        return np.zeros(1)
    if fov_deg >= 360.0:
        return np.asarray(-math.pi + np.arange(beams) * (2.0 * math.pi / beams), dtype=np.float64)
    return np.linspace(-0.5 * fov, 0.5 * fov, beams)


def laser_mount(cfg: SimConfig) -> FloatArray:
    """``T_robot_laser`` ``(3,)`` of the simulated laser: ``(laser_offset_x, laser_offset_y, yaw)``.

    An upside-down laser (``cfg.laser_upside_down``) has the same 2D mounting pose; its scans carry
    mirrored angles (``-a`` for the angle ``a`` the sensor reports) so the robot-frame beams are right.
    """
    return np.array([cfg.laser_offset_x, cfg.laser_offset_y, math.radians(cfg.laser_yaw_deg)])


def simulate_scans(
    world: World, poses: ArrayLike, cfg: SimConfig, rng: np.random.Generator
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Noisy ranges ``(K, N)``, beam angles ``(N,)`` and ``T_robot_laser`` ``(3,)`` for robot poses.

    Rays are cast from ``compose(pose, T_robot_laser)``; hits get Gaussian noise of
    ``cfg.range_noise`` m and are clipped to ``[0, max_range]``; no-return beams are exactly
    ``cfg.max_range``. With ``cfg.sensor`` naming a catalogue sensor
    (:mod:`slam2d.sensors.specs`) the readings come from :func:`slam2d.sim.sparse.sparse_scans`
    instead (its beams, range limit, noise and misclassifications; no-returns are its
    ``max_range``).
    """
    p = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    t_rl = laser_mount(cfg)
    laser_poses = geometry.compose(p, t_rl)
    if cfg.sensor != "lidar":
        if cfg.laser_upside_down:
            raise SimulationError("sim.laser_upside_down needs sim.sensor=lidar")
        sensor = sensor_spec(cfg.sensor)
        r = sparse_scans(world.occupied, world.spec, laser_poses, sensor, rng)
        ranges = np.where(np.isfinite(r), np.minimum(r, sensor.max_range), sensor.max_range)
        return ranges, sensor.beam_angles, t_rl
    angles = beam_angles(cfg.beams, cfg.fov_deg)
    if cfg.laser_upside_down:  # the flipped laser's beam i points at -angles[i] in the mount frame
        angles = -angles
    r = cast_rays_batch(world.occupied, world.spec, laser_poses, angles, cfg.max_range)
    hit = np.isfinite(r)
    noisy = r + cfg.range_noise * rng.standard_normal(r.shape)
    ranges = np.where(hit, np.clip(noisy, 0.0, cfg.max_range), cfg.max_range)
    return ranges, angles, t_rl


def simulate(cfg: SimConfig | None = None, world: World | None = None) -> SimResult:
    """Simulate a run of ``cfg.steps`` frames; the same config (seed) gives an identical result.

    ``world`` replaces the world ``cfg.world`` would draw (then ``cfg.world`` is unused and the
    trajectory, odometry and scan draws start from a fresh ``default_rng(cfg.seed)``).
    """
    cfg = SimConfig.model_validate({}) if cfg is None else cfg
    rng = np.random.default_rng(cfg.seed)
    if world is None:
        world = make_world(cfg, rng)
    follow = cfg.trajectory == "wall_follow"
    truth = follow_wall(world, cfg, rng) if follow else plan_trajectory(world, cfg, rng)
    odom = simulate_odometry(truth, cfg.odom_alphas, rng, cfg.odom_trans_bias, cfg.odom_rot_bias)
    odom, fault = inject_odometry_fault(odom, truth, cfg)
    ranges, angles, t_rl = simulate_scans(world, truth, cfg, rng)
    stamps = T0 + np.arange(cfg.steps) / cfg.rate_hz
    range_min, range_max = 0.0, cfg.max_range
    if cfg.sensor != "lidar":
        sensor = sensor_spec(cfg.sensor)
        range_min, range_max = sensor.min_range, sensor.max_range
    frames = [
        Frame(
            index=k,
            scan=LaserScan(
                stamp=float(stamps[k]),
                ranges=ranges[k],
                angles=angles,
                range_min=range_min,
                range_max=range_max,
                T_robot_laser=t_rl,
            ),
            odom=odom[k],
        )
        for k in range(cfg.steps)
    ]
    return SimResult(world, Trajectory(stamps, truth), OdometryTrack(stamps, odom), frames, cfg, fault)


# --------------------------------------------------------------------------------------------
# files


def write_simulation(
    result: SimResult,
    out_dir: str | os.PathLike[str],
    header: Sequence[str] = (),
    log_format: str = "carmen",
) -> dict[str, Path]:
    """Write ``log.clf`` (CARMEN), ``truth.tum``, ``world.npz`` and ``world.png`` into ``out_dir``.

    ``log_format="rosbag"`` writes ``log.bag`` (ROS 1: /scan, /odom, /tf_static) instead of
    ``log.clf``; an upside-down laser (``sim.laser_upside_down``) needs it, since CARMEN has no way
    to say that a laser's beams run clockwise. Returns the paths by kind: ``log``, ``truth``,
    ``world``, ``image``. Every file is written atomically (the bag: replaced at the end);
    ``out_dir`` is created if needed.
    """
    from slam2d.io.carmen import write_carmen
    from slam2d.io.trajectory import write_tum

    cfg = result.config
    if log_format not in ("carmen", "rosbag"):
        raise SimulationError(f"unknown simulated log format {log_format!r} (carmen or rosbag)")
    if log_format == "carmen" and cfg.laser_upside_down:
        raise SimulationError(
            "sim.laser_upside_down: a CARMEN log cannot express an upside-down laser; "
            "write a ROS bag (slam2d simulate --format rosbag)"
        )
    d = Path(out_dir)
    d.mkdir(parents=True, exist_ok=True)
    paths = {
        "log": d / ("log.clf" if log_format == "carmen" else "log.bag"),
        "truth": d / "truth.tum",
        "world": d / "world.npz",
        "image": d / "world.png",
    }
    dumped = cfg.model_dump(mode="json")
    for key in HEADER_IF_SET:  # settings added later appear only when set (older logs stay the same)
        if dumped[key] == SimConfig.model_fields[key].default:
            del dumped[key]
    lines = [
        f"slam2d simulated log: world={cfg.world} seed={cfg.seed} steps={cfg.steps}",
        "sim config: " + json.dumps(dumped, sort_keys=True),
        *header,
    ]
    if log_format == "carmen":
        write_carmen(paths["log"], result.frames, odometry=None, header=lines)
    else:
        from slam2d.io.rosbag import replace_rosbag

        replace_rosbag(paths["log"], result.frames)
    write_tum(paths["truth"], result.truth)
    save_world(result.world, paths["world"])
    write_world_png(result.world, paths["image"])
    return paths
