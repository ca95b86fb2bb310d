"""Files of the rebuilt maps (``slam2d remap``), of a run's TSDF and of texture maps:
``<stem>.png`` plus the ROS ``<stem>.pgm`` / ``<stem>.yaml``, all written atomically (see
:mod:`slam2d.io.maps`)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import yaml
from numpy.typing import ArrayLike
from PIL import Image

from slam2d.io.atomic import atomic_path, atomic_write_text
from slam2d.io.maps import write_png, write_ros_map, write_tsdf_png
from slam2d.maps.rebuild import BuiltMap
from slam2d.maps.texture import TextureMap
from slam2d.maps.tsdf import TsdfGrid


def write_tsdf_files(out_dir: str | os.PathLike[str], tsdf: TsdfGrid, stem: str = "map_tsdf") -> list[Path]:
    """``<stem>.png`` (colour TSDF, zero-crossing cells black) and the ROS map of its three-state
    reading (surface cells occupied, observed cells in front free)."""
    d = Path(out_dir)
    png = d / f"{stem}.png"
    write_tsdf_png(png, tsdf.values, tsdf.observed(), tsdf.spec, tsdf.surface_cells())
    pgm, yml = write_ros_map(d / stem, tsdf.three_state(), tsdf.spec)
    return [png, pgm, yml]


def write_built_map(
    out_dir: str | os.PathLike[str], built: BuiltMap, trajectory_xy: ArrayLike | None = None
) -> list[Path]:
    """Write ``map_<method>.png`` / ``.pgm`` / ``.yaml`` of ``built`` into ``out_dir`` (created);
    the optional ``(K, 2)`` trajectory is drawn on the PNG (not on the TSDF's)."""
    d = Path(out_dir)
    d.mkdir(parents=True, exist_ok=True)
    stem = f"map_{built.method}"
    if built.tsdf is not None:
        return write_tsdf_files(d, built.tsdf, stem)
    png = d / f"{stem}.png"
    write_png(png, built.image, built.spec, trajectory_xy)
    pgm, yml = write_ros_map(d / stem, built.state, built.spec)
    return [png, pgm, yml]


def write_texture_png(path: str | os.PathLike[str], tex: TextureMap) -> None:
    """Atomically write the texture map as an RGB PNG (+y up, unseen cells white, one pixel per cell)
    and, next to it, a YAML file (same name, ``.yaml``) with ``resolution`` (m) and ``origin``
    ``[x, y, 0]`` (m, the lower-left corner of the lower-left pixel), as a ROS map_server map has."""
    img = tex.image() if tex.spec.width > 0 else np.full((1, 1, 3), 255, dtype=np.uint8)
    with atomic_path(path) as tmp:
        Image.fromarray(img, mode="RGB").save(tmp, format="PNG")
    p = Path(path)
    meta = {
        "image": p.name,
        "resolution": float(tex.spec.resolution),
        "origin": [float(tex.spec.origin_x), float(tex.spec.origin_y), 0.0],
    }
    atomic_write_text(p.with_suffix(".yaml"), yaml.safe_dump(meta, sort_keys=False))
