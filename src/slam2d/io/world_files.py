"""Truth-world files: ``world.npz`` (the grids, the spec, the start and the name) and
``world.png`` (a grey picture), both written atomically."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from PIL import Image

from slam2d.errors import InputError
from slam2d.io.atomic import atomic_path
from slam2d.maps.grid import GridSpec
from slam2d.maps.world import World

__all__ = ["load_world", "save_world", "world_image", "write_world_png"]


def world_image(world: World) -> NDArray[np.uint8]:
    """Grey image (+y up): occupied 0, reachable free space 255, other free cells 170."""
    img = np.full(world.occupied.shape, 170, dtype=np.uint8)
    img[world.free_space] = 255
    img[world.occupied] = 0
    return np.ascontiguousarray(img[::-1])


def save_world(world: World, path: str | os.PathLike[str]) -> None:
    """Atomically write ``world`` to an ``.npz`` file (grids, spec fields, start, name)."""
    s = world.spec
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        np.savez_compressed(
            f,
            occupied=world.occupied,
            free_space=world.free_space,
            resolution=s.resolution,
            origin_x=s.origin_x,
            origin_y=s.origin_y,
            width=s.width,
            height=s.height,
            start=world.start,
            name=np.array(world.name),
        )


def load_world(path: str | os.PathLike[str]) -> World:
    """Read a world written by :func:`save_world`."""
    try:
        with np.load(Path(path), allow_pickle=False) as z:
            spec = GridSpec(
                float(z["resolution"]),
                float(z["origin_x"]),
                float(z["origin_y"]),
                int(z["width"]),
                int(z["height"]),
            )
            occ = np.asarray(z["occupied"], dtype=bool)
            free = np.asarray(z["free_space"], dtype=bool)
            start = np.asarray(z["start"], dtype=np.float64)
            name = str(z["name"])
    except (OSError, KeyError, ValueError) as exc:
        raise InputError(path, f"not a slam2d world file: {exc}") from None
    if occ.shape != spec.shape or free.shape != spec.shape or start.shape != (3,):
        raise InputError(path, "grid shapes do not match the stored spec")
    return World(spec, occ, free, start, name)


def write_world_png(world: World, path: str | os.PathLike[str]) -> None:
    """Atomically write :func:`world_image` of ``world`` as a PNG."""
    with atomic_path(path) as tmp:
        Image.fromarray(world_image(world), mode="L").save(tmp, format="PNG")
