"""Pomerleau's (2009) ICP test environment (Pomerleau 2009, section 3.1), rebuilt geometrically.

An 88 m corridor along the world x axis (free band ``|y| < 1.1`` m) with straight walls, a
circular rotunda and semicircular alcoves, side corridors (intersections, with their corners),
recessed doors, wall steps (corners) and obstacles (boxes, round pillars). Walls are polylines
and circular arcs (world frame, metres), rasterised at the 4 cm pixel size of the thesis's map
image. Each colour-coded primitive carries an RGB colour and an outward surface normal.

Local maps sit on ``y = 0`` along x, 20-60 cm apart (uniform). A local map holds the obstacle
pixels within 5 m of its position (the thesis cuts local maps out of the global map image, so
there is no line-of-sight), degraded as in the seed:

* Gaussian noise: sub-pixel position noise (``position_sigma``), colour noise (10 % of the
  channel range) and sporadic spurious readings in free space (the thesis's alpha-channel noise,
  ``spurious_fraction`` of the points);
* sensor imprecision: every pixel is spread by up to 2 pixels in x and y (GIMP's Spread);
* occlusion: a 0.8 m radius disc centred on a random point of the map is deleted.

Pair ``k`` registers map ``k + 1`` (source) onto map ``k`` (target). The target cloud is in the
frame ``(x_k, 0, 0)``; the source cloud is in the frame ``(x_{k+1}, 0, delta_k)``, i.e. rotated by a
random orientation error ``delta_k`` uniform in ±25° (the thesis adds it to the point clouds). The
first guess is the odometry-like ``(0.4, 0, 0)``, so its error is the translation
``dx - 0.4`` in ±20 cm plus the rotation ``delta_k``. Everything is drawn from the passed
:class:`numpy.random.Generator`, so the environment is a deterministic function of its state.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from slam2d.geometry import between, transform_points

FloatArray = NDArray[np.float64]

__all__ = [
    "CorridorGeometry",
    "LocalMap",
    "RegistrationEnvironment",
    "RegistrationPair",
    "build_corridor",
    "check_pair",
    "make_registration_environment",
]

PIXEL = 0.04
"""Pixel size (m) of the thesis's map image."""
HALF_WIDTH = 1.1
"""Half width (m) of the corridor's free band around ``y = 0``."""


@dataclass(frozen=True, eq=False)
class CorridorGeometry:
    """Rasterised corridor walls (world frame).

    Attributes:
        points: ``(P, 2)`` obstacle pixel centres (m), unique, on the 4 cm grid.
        normals: ``(P, 2)`` unit wall normals (sign arbitrary; oriented per local map).
        colors: ``(P, 3)`` RGB in ``[0, 1]`` of the primitive each pixel belongs to.
        labels: ``(P,)`` index of that primitive.
        length: corridor length along x (m).
    """

    points: FloatArray
    normals: FloatArray
    colors: FloatArray
    labels: NDArray[np.int64]
    length: float


@dataclass(frozen=True, eq=False)
class LocalMap:
    """One local map in its own frame.

    Attributes:
        pose: ``(3,)`` world pose of the local map frame (m, m, rad).
        points: ``(N, 2)`` points in the local frame (m).
        colors: ``(N, 3)`` noisy RGB in ``[0, 1]``.
        normals: ``(N, 2)`` unit surface normals in the local frame, facing the map origin.
    """

    pose: FloatArray
    points: FloatArray
    colors: FloatArray
    normals: FloatArray


@dataclass(frozen=True, eq=False)
class RegistrationPair:
    """A source/target registration problem with ground truth.

    Attributes:
        source, target: the two local maps (source = map ``k + 1``, target = map ``k``).
        true_pose: ``(3,)`` true ``T_target_source`` (m, m, rad).
        initial: ``(3,)`` first guess of ``T_target_source``.
    """

    source: LocalMap
    target: LocalMap
    true_pose: FloatArray
    initial: FloatArray


@dataclass(frozen=True, eq=False)
class RegistrationEnvironment:
    """The corridor, its local map positions and the consecutive registration pairs."""

    corridor: CorridorGeometry
    positions: FloatArray
    pairs: list[RegistrationPair]


# --------------------------------------------------------------------------------------------
# Corridor construction
# --------------------------------------------------------------------------------------------


class _Builder:
    """Collects segments and arcs (world frame, m), each with a colour."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng
        self.pts: list[FloatArray] = []
        self.nrm: list[FloatArray] = []
        self.col: list[FloatArray] = []
        self.lab: list[NDArray[np.int64]] = []

    def _color(self) -> FloatArray:
        return self.rng.uniform(0.0, 1.0, 3)

    def _add(self, p: FloatArray, n: FloatArray) -> None:
        k = len(self.pts)
        self.pts.append(p)
        self.nrm.append(n)
        self.col.append(np.tile(self._color(), (p.shape[0], 1)))
        self.lab.append(np.full(p.shape[0], k, dtype=np.int64))

    def segment(self, x0: float, y0: float, x1: float, y1: float) -> None:
        length = float(np.hypot(x1 - x0, y1 - y0))
        if length < 1e-9:
            return
        m = int(np.ceil(length / (0.5 * PIXEL))) + 1
        s = np.linspace(0.0, 1.0, m)[:, None]
        p = np.array([x0, y0]) + s * np.array([x1 - x0, y1 - y0])
        n = np.array([-(y1 - y0), x1 - x0]) / length
        self._add(p, np.tile(n, (m, 1)))

    def arc(self, cx: float, cy: float, r: float, a0: float, a1: float) -> None:
        m = int(np.ceil(abs(a1 - a0) * r / (0.5 * PIXEL))) + 1
        a = np.linspace(a0, a1, m)
        u = np.column_stack([np.cos(a), np.sin(a)])
        self._add(np.array([cx, cy]) + r * u, u)

    def circle(self, cx: float, cy: float, r: float) -> None:
        self.arc(cx, cy, r, 0.0, 2.0 * np.pi)

    def box(self, x0: float, y0: float, x1: float, y1: float) -> None:
        self.segment(x0, y0, x1, y0)
        self.segment(x1, y0, x1, y1)
        self.segment(x1, y1, x0, y1)
        self.segment(x0, y1, x0, y0)


def _fill_wall(b: _Builder, y: float, gaps: list[tuple[float, float]], length: float) -> None:
    """Straight wall at ``y`` over ``[0, length]`` with the given x gaps (m)."""
    x = 0.0
    for g0, g1 in sorted(gaps):
        if g0 > x:
            b.segment(x, y, g0, y)
        x = max(x, g1)
    if x < length:
        b.segment(x, y, length, y)


_Gaps = dict[int, list[tuple[float, float]]]
"""Wall gaps ``(x0, x1)`` (m) on each side (``1``: ``y = +HALF_WIDTH``, ``-1``: ``y = -HALF_WIDTH``)."""


def _add_door(b: _Builder, rng: np.random.Generator, x: float, side: int, gaps: _Gaps) -> float:
    """Recessed door at ``x`` (0.9 m gap, 0.25-0.4 m jambs, closed leaf); returns its end x."""
    w = HALF_WIDTH
    dw, depth = 0.9, float(rng.uniform(0.25, 0.4))
    y0, y1 = side * w, side * (w + depth)
    b.segment(x, y0, x, y1)
    b.segment(x + dw, y0, x + dw, y1)
    b.segment(x, y1, x + dw, y1)
    gaps[side].append((x, x + dw))
    return x + dw


def _add_intersection(b: _Builder, rng: np.random.Generator, x: float, side: int, gaps: _Gaps) -> float:
    """2 m side corridor at ``x`` (one or both sides, walls running 4 m out); returns its end x."""
    w = HALF_WIDTH
    cw = 2.0
    sides = [-1, 1] if rng.uniform() < 0.5 else [side]
    for s in sides:
        b.segment(x, s * w, x, s * (w + 4.0))
        b.segment(x + cw, s * w, x + cw, s * (w + 4.0))
        gaps[s].append((x, x + cw))
    return x + cw


def _add_rotunda(b: _Builder, rng: np.random.Generator, x: float, side: int, gaps: _Gaps) -> float:
    """Circle of radius 2.6-3.2 m starting at ``x``, centred on the path; returns its end x."""
    w = HALF_WIDTH
    r = float(rng.uniform(2.6, 3.2))
    a = float(np.sqrt(r * r - w * w))
    cx = x + r
    phi = float(np.arcsin(w / r))
    b.arc(cx, 0.0, r, phi, np.pi - phi)
    b.arc(cx, 0.0, r, np.pi + phi, 2.0 * np.pi - phi)
    gaps[1].append((cx - a, cx + a))
    gaps[-1].append((cx - a, cx + a))
    return cx + r


def _add_alcove(b: _Builder, rng: np.random.Generator, x: float, side: int, gaps: _Gaps) -> float:
    """Semicircular alcove of radius 0.6-1.0 m starting at ``x``; returns its end x."""
    w = HALF_WIDTH
    r = float(rng.uniform(0.6, 1.0))
    cx = x + r
    a0, a1 = (0.0, np.pi) if side > 0 else (np.pi, 2.0 * np.pi)
    b.arc(cx, side * w, r, a0, a1)
    gaps[side].append((cx - r, cx + r))
    return cx + r


def _add_step(b: _Builder, rng: np.random.Generator, x: float, side: int, gaps: _Gaps) -> float:
    """Wall set back 0.6-1.2 m for 2-4 m from ``x`` (two corners); returns its end x."""
    w = HALF_WIDTH
    d = float(rng.uniform(0.6, 1.2))
    ln = float(rng.uniform(2.0, 4.0))
    b.segment(x, side * w, x, side * (w + d))
    b.segment(x, side * (w + d), x + ln, side * (w + d))
    b.segment(x + ln, side * (w + d), x + ln, side * w)
    gaps[side].append((x, x + ln))
    return x + ln


def _add_box(b: _Builder, rng: np.random.Generator, x: float, side: int, gaps: _Gaps) -> float:
    """Box obstacle (0.3-0.6 m sides) against the wall at ``x``; returns its end x."""
    w = HALF_WIDTH
    sx, sy = rng.uniform(0.3, 0.6, 2)
    b.box(x, side * w, x + sx, side * (w - sy))
    return float(x + sx)


def _add_pillar(b: _Builder, rng: np.random.Generator, x: float, side: int, gaps: _Gaps) -> float:
    """Round pillar (radius 0.1-0.2 m, >= 0.5 m from ``y = 0``) at ``x``; returns its end x."""
    w = HALF_WIDTH
    r = float(rng.uniform(0.1, 0.2))
    yc = side * float(rng.uniform(0.5 + r, w - r))
    b.circle(x + r, yc, r)
    return x + 2 * r


_FEATURES = {
    "door": _add_door,
    "intersection": _add_intersection,
    "rotunda": _add_rotunda,
    "alcove": _add_alcove,
    "step": _add_step,
    "box": _add_box,
    "pillar": _add_pillar,
}
"""Corridor features by kind, in the order of ``_FEATURE_PROBS``."""
_FEATURE_PROBS = np.array([0.3, 0.12, 0.06, 0.12, 0.12, 0.14, 0.14])
"""Probability of each kind of feature."""


def _rasterise(b: _Builder, length: float) -> CorridorGeometry:
    """The builder's walls on the 4 cm pixel grid, one point (the first drawn) per pixel."""
    pts = np.concatenate(b.pts)
    nrm = np.concatenate(b.nrm)
    col = np.concatenate(b.col)
    lab = np.concatenate(b.lab)
    pix = np.round(pts / PIXEL).astype(np.int64)
    _, first = np.unique(pix, axis=0, return_index=True)
    return CorridorGeometry(
        points=pix[first].astype(np.float64) * PIXEL,
        normals=nrm[first],
        colors=col[first],
        labels=lab[first],
        length=length,
    )


def build_corridor(rng: np.random.Generator, length: float = 88.0) -> CorridorGeometry:
    """Lay out the corridor: features every 1-3 m along x, alternating kinds and sides.

    Kinds: recessed door (0.9 m gap, 0.25-0.4 m jambs, closed leaf), intersection (2 m side
    corridor, one or both sides, walls running 4 m out), rotunda (circle of radius 2.6-3.2 m
    centred on the path), semicircular alcove (radius 0.6-1.0 m), wall step (the wall sets back
    0.6-1.2 m for 2-4 m: two corners), box obstacle and round pillar (>= 0.5 m from ``y = 0``).
    The ends of the corridor are closed.
    """
    b = _Builder(rng)
    w = HALF_WIDTH
    gaps: _Gaps = {1: [], -1: []}
    kinds = list(_FEATURES)
    x = 1.5
    while x < length - 5.0:
        kind = kinds[int(rng.choice(len(kinds), p=_FEATURE_PROBS))]
        side = int(rng.choice([-1, 1]))
        x = _FEATURES[kind](b, rng, x, side, gaps)
        x += float(rng.uniform(1.0, 3.0))
    _fill_wall(b, w, gaps[1], length)
    _fill_wall(b, -w, gaps[-1], length)
    b.segment(0.0, -w, 0.0, w)
    b.segment(length, -w, length, w)
    return _rasterise(b, length)


# --------------------------------------------------------------------------------------------
# Local maps and pairs
# --------------------------------------------------------------------------------------------


def _world_local_map(
    corridor: CorridorGeometry,
    centre: FloatArray,
    rng: np.random.Generator,
    radius: float,
    spread_pixels: int,
    position_sigma: float,
    color_sigma: float,
    spurious_fraction: float,
    occlusion_radius: float,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Degraded obstacle pixels near ``centre``: world points, colours and normals."""
    near = np.hypot(*(corridor.points - centre).T) <= radius + spread_pixels * PIXEL
    pix = np.round(corridor.points[near] / PIXEL).astype(np.int64)
    col = corridor.colors[near]
    nrm = corridor.normals[near]
    # Sensor imprecision: spread every pixel by up to spread_pixels in x and y.
    pix = pix + rng.integers(-spread_pixels, spread_pixels + 1, size=pix.shape)
    _, first = np.unique(pix, axis=0, return_index=True)
    pts = pix[first].astype(np.float64) * PIXEL
    col, nrm = col[first], nrm[first]
    # Sporadic readings (alpha-channel noise): spurious pixels in the perception disc.
    n_sp = int(rng.poisson(spurious_fraction * pts.shape[0]))
    rr = radius * np.sqrt(rng.uniform(0.0, 1.0, n_sp))
    aa = rng.uniform(0.0, 2.0 * np.pi, n_sp)
    sp = centre + np.column_stack([rr * np.cos(aa), rr * np.sin(aa)])
    sp = np.round(sp / PIXEL) * PIXEL
    ang = rng.uniform(0.0, 2.0 * np.pi, n_sp)
    pts = np.concatenate([pts, sp])
    col = np.concatenate([col, rng.uniform(0.0, 1.0, (n_sp, 3))])
    nrm = np.concatenate([nrm, np.column_stack([np.cos(ang), np.sin(ang)])])
    # Perception radius.
    keep = np.hypot(*(pts - centre).T) <= radius
    pts, col, nrm = pts[keep], col[keep], nrm[keep]
    # Occlusion: delete a disc centred on a random point of the map.
    if pts.shape[0] > 0 and occlusion_radius > 0.0:
        c = pts[int(rng.integers(pts.shape[0]))]
        keep = np.hypot(*(pts - c).T) > occlusion_radius
        pts, col, nrm = pts[keep], col[keep], nrm[keep]
    # Gaussian position and colour noise.
    pts = pts + rng.normal(0.0, position_sigma, pts.shape)
    col = np.clip(col + rng.normal(0.0, color_sigma, col.shape), 0.0, 1.0)
    # Normals face the local map origin (a laser sees the side facing it).
    flip = np.einsum("ni,ni->n", nrm, centre - pts) < 0.0
    nrm = np.where(flip[:, None], -nrm, nrm)
    return pts, col, nrm


def _to_frame(frame: FloatArray, pts: FloatArray, col: FloatArray, nrm: FloatArray) -> LocalMap:
    """Express world points and normals in ``frame`` (world pose)."""
    c, s = np.cos(frame[2]), np.sin(frame[2])
    d = pts - frame[:2]
    local = np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]])
    ln = np.column_stack([c * nrm[:, 0] + s * nrm[:, 1], -s * nrm[:, 0] + c * nrm[:, 1]])
    return LocalMap(pose=frame.copy(), points=local, colors=col, normals=ln)


def make_registration_environment(
    rng: np.random.Generator,
    n_maps: int = 176,
    *,
    length: float = 88.0,
    start_x: float = 4.0,
    spacing: tuple[float, float] = (0.2, 0.6),
    guess_dx: float = 0.4,
    max_rotation_error: float = float(np.deg2rad(25.0)),
    radius: float = 5.0,
    spread_pixels: int = 2,
    position_sigma: float = 0.01,
    color_sigma: float = 0.1,
    spurious_fraction: float = 0.01,
    occlusion_radius: float = 0.8,
) -> RegistrationEnvironment:
    """Build the corridor, ``n_maps`` local maps and their ``n_maps - 1`` consecutive pairs.

    Args:
        rng: the only source of randomness.
        n_maps: local maps (the thesis uses 176, i.e. 175 registrations).
        length: corridor length (m).
        start_x: x (m) of the first local map.
        spacing: range (m) of the uniform spacing between consecutive maps along x.
        guess_dx: first-guess x translation (m) of every pair.
        max_rotation_error: bound (rad) of the uniform orientation error of the source cloud.
        radius: perception radius (m).
        spread_pixels: pixel spreading (pixels of 4 cm).
        position_sigma: Gaussian position noise (m).
        color_sigma: Gaussian colour noise (fraction of the channel range).
        spurious_fraction: sporadic readings as a fraction of the map's points.
        occlusion_radius: radius (m) of the deleted disc.
    """
    corridor = build_corridor(rng, length)
    xs = start_x + np.concatenate([[0.0], np.cumsum(rng.uniform(spacing[0], spacing[1], n_maps - 1))])
    if xs[-1] > length - 0.5:
        raise ValueError("local maps run past the end of the corridor; lower n_maps or spacing")
    world = [
        _world_local_map(
            corridor,
            np.array([x, 0.0]),
            rng,
            radius,
            spread_pixels,
            position_sigma,
            color_sigma,
            spurious_fraction,
            occlusion_radius,
        )
        for x in xs
    ]
    deltas = rng.uniform(-max_rotation_error, max_rotation_error, n_maps - 1)
    pairs = []
    for k in range(n_maps - 1):
        t_frame = np.array([xs[k], 0.0, 0.0])
        s_frame = np.array([xs[k + 1], 0.0, deltas[k]])
        target = _to_frame(t_frame, *world[k])
        source = _to_frame(s_frame, *world[k + 1])
        pairs.append(
            RegistrationPair(
                source=source,
                target=target,
                true_pose=between(t_frame, s_frame),
                initial=np.array([guess_dx, 0.0, 0.0]),
            )
        )
    return RegistrationEnvironment(corridor=corridor, positions=xs, pairs=pairs)


def check_pair(pair: RegistrationPair) -> float:
    """Max distance (m) between the true-pose-mapped source and ``source`` in the target frame.

    A self-check of the frames: mapping ``source.points`` with ``true_pose`` must equal mapping
    them world-wards with the source pose and back with the target pose (returns ~0).
    """
    via_world = transform_points(pair.source.pose, pair.source.points)
    c, s = np.cos(pair.target.pose[2]), np.sin(pair.target.pose[2])
    d = via_world - pair.target.pose[:2]
    back = np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]])
    return float(np.max(np.abs(transform_points(pair.true_pose, pair.source.points) - back)))
