"""Simulated RGB-D and stereo frames of a textured world (truth for the texture maps).

The 2D truth world (:mod:`slam2d.sim.worlds`) is extruded to 3D: occupied cells are walls from
the floor (z = 0) to :data:`WALL_HEIGHT`, with a ceiling at that height. The floor carries a known
colour pattern that encodes position (:func:`floor_colour`): red is a triangle wave of x, green a
triangle wave of y (period :data:`PATTERN_PERIOD`, about 8 mm per colour level), blue a 0.5 m
checkerboard (levels 60 and 200). :func:`decode_floor_position` inverts it, so a test can tell
where the colour in any texture cell truly lies. Walls carry the same red/green position code
with blue :data:`WALL_BLUE` (so a wall's foot, which passes any floor threshold, still decodes
to where it stands, and wall pixels can be told from floor pixels); the ceiling is
:data:`CEILING_COLOUR`.

Rendering is exact ray casting per pixel centre (vectorised: the horizontal part of every
pixel ray goes through the numba 2D ray caster, the floor and ceiling are planes). Depth is the
optical z in metres (NaN where nothing is hit within ``max_depth``); disparity is
``f s_u b / z`` pixels. Noise models (realistic defaults): Kinect-like depth noise with std
``depth_noise_k * z**2`` (Khoshelham and Elberink 2012: about 4 cm at 5 m), stereo disparity
noise of ``disparity_noise`` px std quantised to 1/16 px (semi-global matching output), colour
noise of ``colour_noise`` levels std.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from slam2d.sensors.camera import CameraModel, pose_to_matrix3d
from slam2d.sim.lidar import cast_rays_batch
from slam2d.sim.worlds import World

FloatArray = NDArray[np.float64]
UInt8Array = NDArray[np.uint8]

__all__ = [
    "CEILING_COLOUR",
    "PATTERN_PERIOD",
    "WALL_BLUE",
    "WALL_HEIGHT",
    "RenderedFrame",
    "decode_floor_position",
    "floor_colour",
    "render_frame",
]

WALL_HEIGHT = 2.5
"""Height (m) of the extruded walls and of the ceiling."""
PATTERN_PERIOD = 4.0
"""Period (m) of the red/green triangle waves of the floor pattern."""
CHECKER = 0.5
"""Tile size (m) of the blue checkerboard."""
WALL_BLUE = 255
"""Blue level of wall pixels (the floor's blue is 60 or 200)."""
CEILING_COLOUR = (230, 230, 230)
MAX_RENDER_RANGE = 20.0


def _triangle(x: FloatArray) -> FloatArray:
    """Triangle wave in [0, 1] of period :data:`PATTERN_PERIOD`: 0 at multiples, 1 half-way."""
    phase = np.mod(x / PATTERN_PERIOD, 1.0)
    return np.asarray(1.0 - np.abs(2.0 * phase - 1.0), dtype=np.float64)


def floor_colour(xy: ArrayLike) -> UInt8Array:
    """Floor colour ``(N, 3)`` uint8 at world points ``(N, 2)`` (m)."""
    p = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    r = np.rint(255.0 * _triangle(p[:, 0]))
    g = np.rint(255.0 * _triangle(p[:, 1]))
    tiles = np.floor(p[:, 0] / CHECKER) + np.floor(p[:, 1] / CHECKER)
    b = np.where(np.mod(tiles, 2.0) == 0.0, 60.0, 200.0)
    return np.stack([r, g, b], axis=1).astype(np.uint8)


def _decode_axis(level: FloatArray, ref: FloatArray) -> FloatArray:
    """Coordinates whose triangle-wave value is ``level`` (0..255), nearest to ``ref`` (m)."""
    half = np.clip(level / 255.0, 0.0, 1.0) / 2.0
    k0 = np.floor(ref / PATTERN_PERIOD)
    cands = []
    for dk in (-1.0, 0.0, 1.0):
        for ph in (half, 1.0 - half):
            cands.append(PATTERN_PERIOD * (k0 + dk + ph))
    c = np.stack(cands, axis=1)
    pick = np.argmin(np.abs(c - ref[:, None]), axis=1)
    return np.asarray(c[np.arange(c.shape[0]), pick], dtype=np.float64)


def decode_floor_position(colours: ArrayLike, near_xy: ArrayLike) -> FloatArray:
    """World positions ``(N, 2)`` where the floor has the red/green of ``colours`` ``(N, 3)``.

    The pattern repeats every :data:`PATTERN_PERIOD` m and the triangle wave is two-valued, so
    the candidate nearest to ``near_xy`` ``(N, 2)`` is returned: within half a colour level
    (4 mm) of the true position when ``near_xy`` is close to it, and never farther than twice
    the reference's own error (the mirror candidate near a crest of the wave).
    """
    c = np.asarray(colours, dtype=np.float64).reshape(-1, 3)
    ref = np.asarray(near_xy, dtype=np.float64).reshape(-1, 2)
    return np.stack([_decode_axis(c[:, 0], ref[:, 0]), _decode_axis(c[:, 1], ref[:, 1])], axis=1)


@dataclass(frozen=True, eq=False)
class RenderedFrame:
    """One simulated camera frame.

    Attributes:
        rgb: ``(H, W, 3)`` uint8 colour image (the left image for stereo).
        depth: ``(H, W)`` float32 optical depth (m), NaN where nothing is seen; the noisy
            measurement for RGB-D.
        disparity: ``(H, W)`` float32 disparity (px), NaN where nothing is seen; noisy for stereo.
        surface: ``(H, W)`` int8 what each pixel sees: 0 nothing, 1 floor, 2 wall, 3 ceiling.
    """

    rgb: UInt8Array
    depth: NDArray[np.float32]
    disparity: NDArray[np.float32]
    surface: NDArray[np.int8]


def render_frame(
    world: World,
    model: CameraModel,
    pose: ArrayLike,
    rng: np.random.Generator | None = None,
    *,
    max_depth: float = 8.0,
    depth_noise_k: float = 0.0,
    disparity_noise: float = 0.0,
    colour_noise: float = 0.0,
) -> RenderedFrame:
    """Render what ``model`` sees from robot pose ``pose`` ``(x, y, theta)`` in ``world``.

    Noise is added only when a generator is given and the corresponding std is positive: depth
    noise ``depth_noise_k * z**2`` m on ``depth``, disparity noise ``disparity_noise`` px on
    ``disparity`` (each computed from the true depth independently), colour noise on ``rgb``.
    """
    T_world_optical = pose_to_matrix3d(pose) @ model.T_robot_optical
    rays = model.rays_optical() @ T_world_optical[:3, :3].T  # world directions per unit depth
    origin = T_world_optical[:3, 3]
    n = rays.shape[0]
    dz = rays[:, 2]
    h = np.hypot(rays[:, 0], rays[:, 1])
    with np.errstate(divide="ignore", invalid="ignore"):
        t_floor = np.where(dz < 0.0, -origin[2] / dz, np.inf)
        t_ceil = np.where(dz > 0.0, (WALL_HEIGHT - origin[2]) / dz, np.inf)
    az = np.arctan2(rays[:, 1], rays[:, 0])
    s_wall = cast_rays_batch(
        world.occupied, world.spec, np.array([[origin[0], origin[1], 0.0]]), az, MAX_RENDER_RANGE
    )[0]
    with np.errstate(divide="ignore", invalid="ignore"):
        t_wall = np.where((h > 1e-12) & np.isfinite(s_wall), s_wall / h, np.inf)
    t = np.stack([np.full(n, np.inf), t_floor, t_wall, t_ceil], axis=1)
    t[:, 0] = max_depth
    surface = np.argmin(t, axis=1).astype(np.int8)
    depth = t[np.arange(n), surface]
    hit = surface > 0
    pts = origin + rays * depth[:, None]
    rgb = np.zeros((n, 3), dtype=np.float64)
    floor = surface == 1
    rgb[floor] = floor_colour(pts[floor, :2])
    wall = surface == 2
    rgb[wall] = floor_colour(pts[wall, :2])
    rgb[wall, 2] = WALL_BLUE
    rgb[surface == 3] = CEILING_COLOUR
    true_depth = np.where(hit, depth, np.nan)
    meas_depth = true_depth.copy()
    disparity = model.disparity_from_depth(true_depth)
    if rng is not None:
        if depth_noise_k > 0.0:
            meas_depth = meas_depth + depth_noise_k * meas_depth**2 * rng.standard_normal(n)
        if disparity_noise > 0.0:
            noisy = disparity + disparity_noise * rng.standard_normal(n)
            disparity = np.where(noisy > 0.0, np.round(noisy * 16.0) / 16.0, np.nan)
        if colour_noise > 0.0:
            rgb = np.where(hit[:, None], rgb + colour_noise * rng.standard_normal(rgb.shape), rgb)
    shape = (model.height, model.width)
    return RenderedFrame(
        rgb=np.clip(np.rint(rgb), 0, 255).astype(np.uint8).reshape(*shape, 3),
        depth=meas_depth.reshape(shape).astype(np.float32),
        disparity=disparity.reshape(shape).astype(np.float32),
        surface=surface.reshape(shape),
    )
