"""Map writers/readers: PNG previews and the ROS ``map_server`` format (PGM + YAML).

Grid arrays follow :mod:`slam2d.maps.grid`: indexed ``[iy, ix]`` with row 0 the lowest y; images
are flipped so that +y points up (first image row = highest y). Occupancy probabilities are in
[0, 1] with NaN for unknown; three-state maps are int8 ``-1`` unknown, ``0`` free, ``1`` occupied.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import yaml
from numpy.typing import ArrayLike, NDArray
from PIL import Image, ImageDraw

from slam2d.errors import InputError
from slam2d.io.atomic import atomic_path, atomic_write_bytes, atomic_write_text
from slam2d.maps.grid import GridSpec, to_three_state

__all__ = [
    "PGM_FREE",
    "PGM_OCCUPIED",
    "PGM_UNKNOWN",
    "read_ros_map",
    "to_three_state",
    "write_png",
    "write_ros_map",
    "write_tsdf_png",
]

PGM_FREE = 254
PGM_OCCUPIED = 0
PGM_UNKNOWN = 205


def _check_shape(a: NDArray[np.generic], spec: GridSpec) -> None:
    if a.shape != spec.shape:
        raise ValueError(f"map shape {a.shape} does not match its GridSpec shape {spec.shape}")


def write_png(
    path: str | os.PathLike[str],
    prob: ArrayLike,
    spec: GridSpec,
    trajectory_xy: ArrayLike | None = None,
    line_width: int = 1,
) -> None:
    """Atomically write a greyscale PNG preview of an occupancy map, one pixel per cell.

    White = free (p = 0), black = occupied (p = 1), grey 128 = unknown (NaN), linear in between;
    +y is up. An optional ``(K, 2)`` world-frame trajectory (m) is drawn in red (the image is then
    RGB, otherwise mode ``L``). Integer (three-state) input is accepted as well.
    """
    a = np.asarray(prob)
    _check_shape(a, spec)
    if np.issubdtype(a.dtype, np.integer) or a.dtype == np.bool_:
        s = a.astype(np.int64)
        p = np.where(s < 0, np.nan, np.where(s > 0, 1.0, 0.0))
    else:
        p = a.astype(np.float64)
    grey = np.where(np.isfinite(p), np.round(255.0 * (1.0 - np.clip(p, 0.0, 1.0))), 128.0).astype(np.uint8)
    img = Image.fromarray(np.ascontiguousarray(grey[::-1]), mode="L")
    if trajectory_xy is not None:
        xy = np.asarray(trajectory_xy, dtype=np.float64).reshape(-1, 2)
        img = img.convert("RGB")
        if xy.shape[0] > 0:
            px = (xy[:, 0] - spec.origin_x) / spec.resolution
            py = spec.height - (xy[:, 1] - spec.origin_y) / spec.resolution
            pts = list(zip(px.tolist(), py.tolist(), strict=True))
            draw = ImageDraw.Draw(img)
            if len(pts) == 1:
                draw.point(pts, fill=(255, 0, 0))
            else:
                draw.line(pts, fill=(255, 0, 0), width=line_width)
    with atomic_path(path) as tmp:
        img.save(tmp, format="PNG")


def _stem(stem_path: str | os.PathLike[str]) -> Path:
    p = Path(stem_path)
    return p.with_suffix("") if p.suffix.lower() in (".yaml", ".yml", ".pgm") else p


def write_ros_map(
    stem_path: str | os.PathLike[str],
    prob: ArrayLike,
    spec: GridSpec,
    occupied_thresh: float = 0.65,
    free_thresh: float = 0.196,
) -> tuple[Path, Path]:
    """Write a ROS ``map_server`` map: ``<stem>.pgm`` (P5) and ``<stem>.yaml`` (``mode: trinary``).

    Cells with ``p > occupied_thresh`` are written 0 (occupied), ``p < free_thresh`` 254 (free),
    the rest and NaN 205 (unknown); rows are flipped so the first image row is the highest y. The
    YAML's ``origin`` is the world pose (m) of the lower-left corner of the lower-left cell.
    ``stem_path`` may end in ``.yaml``/``.pgm`` (stripped). Both files are written atomically,
    the image first. Returns ``(pgm_path, yaml_path)``.
    """
    a = np.asarray(prob)
    _check_shape(a, spec)
    state = to_three_state(a, occupied_thresh, free_thresh)
    pix = np.full(state.shape, PGM_UNKNOWN, dtype=np.uint8)
    pix[state == 0] = PGM_FREE
    pix[state == 1] = PGM_OCCUPIED
    stem = _stem(stem_path)
    pgm = stem.with_name(stem.name + ".pgm")
    yml = stem.with_name(stem.name + ".yaml")
    header = f"P5\n{spec.width} {spec.height}\n255\n".encode("ascii")
    atomic_write_bytes(pgm, header + np.ascontiguousarray(pix[::-1]).tobytes())
    text = (
        f"image: {pgm.name}\n"
        "mode: trinary\n"
        f"resolution: {float(spec.resolution)!r}\n"
        f"origin: [{float(spec.origin_x)!r}, {float(spec.origin_y)!r}, 0.0]\n"
        "negate: 0\n"
        f"occupied_thresh: {float(occupied_thresh)!r}\n"
        f"free_thresh: {float(free_thresh)!r}\n"
    )
    atomic_write_text(yml, text)
    return pgm, yml


def read_ros_map(yaml_path: str | os.PathLike[str]) -> tuple[NDArray[np.int8], GridSpec]:
    """Read a ROS ``map_server`` map into a three-state int8 array ``[iy, ix]`` and its GridSpec.

    Follows map_server's rule: ``p = (255 - v) / 255`` (``v / 255`` if ``negate``), occupied if
    ``p > occupied_thresh``, free if ``p < free_thresh``, else unknown. Modes ``trinary`` and
    ``scale`` are read this way (intermediate ``scale`` values become unknown); ``raw`` and rotated
    origins are rejected with :class:`InputError`.
    """
    yp = Path(yaml_path)
    try:
        meta = yaml.safe_load(yp.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise InputError(yp, f"cannot read map YAML: {' '.join(str(exc).split())}") from None
    if not isinstance(meta, dict):
        raise InputError(yp, "map YAML is not a mapping")
    try:
        image = Path(str(meta["image"]))
        resolution = float(meta["resolution"])
        origin = [float(v) for v in meta["origin"]]
        occ_t = float(meta.get("occupied_thresh", 0.65))
        free_t = float(meta.get("free_thresh", 0.196))
        negate = bool(int(meta.get("negate", 0)))
        mode = str(meta.get("mode", "trinary"))
    except (KeyError, TypeError, ValueError, OverflowError) as exc:
        raise InputError(yp, f"bad or missing map YAML field: {' '.join(str(exc).split())}") from None
    if len(origin) != 3:
        raise InputError(yp, f"origin must have 3 values, got {len(origin)}")
    if abs(math.remainder(origin[2], 2.0 * math.pi)) > 1e-9:
        raise InputError(yp, f"rotated map origins are not supported (yaw {origin[2]})")
    if mode not in ("trinary", "scale"):
        raise InputError(yp, f"unsupported map mode '{mode}'")
    if not (resolution > 0.0 and math.isfinite(resolution)):
        raise InputError(yp, f"resolution must be positive, got {resolution}")
    img_path = image if image.is_absolute() else yp.parent / image
    try:
        with Image.open(img_path) as im:
            v = np.asarray(im if im.mode == "L" else im.convert("L"), dtype=np.float64)
    except (OSError, ValueError, Image.DecompressionBombError) as exc:
        raise InputError(img_path, f"cannot read map image: {' '.join(str(exc).split())}") from None
    p = v / 255.0 if negate else (255.0 - v) / 255.0
    state: NDArray[np.int8] = np.full(p.shape, -1, dtype=np.int8)
    state[p > occ_t] = 1
    state[p < free_t] = 0
    state = np.ascontiguousarray(state[::-1])
    h, w = int(state.shape[0]), int(state.shape[1])
    return state, GridSpec(resolution=resolution, origin_x=origin[0], origin_y=origin[1], width=w, height=h)


TSDF_FRONT = (40.0, 110.0, 230.0)
TSDF_BEHIND = (220.0, 50.0, 30.0)


def write_tsdf_png(
    path: str | os.PathLike[str],
    values: ArrayLike,
    observed: ArrayLike,
    spec: GridSpec,
    surface: ArrayLike | None = None,
) -> None:
    """Atomically write an RGB PNG of a TSDF, one pixel per cell, +y up.

    ``values`` ``(H, W)`` in [-1, 1] (> 0 in front of a surface) fade from white at 0 to blue at +1
    and to red at -1; cells not ``observed`` (``(H, W)`` bool) are grey 128; the ``(H, W)`` bool
    ``surface`` cells (the zero crossings) are drawn black.
    """
    v = np.clip(np.asarray(values, dtype=np.float64), -1.0, 1.0)
    obs = np.asarray(observed, dtype=bool)
    _check_shape(v, spec)
    _check_shape(obs, spec)
    a = np.abs(v)[..., None]
    col = np.where(v[..., None] >= 0.0, np.array(TSDF_FRONT), np.array(TSDF_BEHIND))
    rgb = 255.0 * (1.0 - a) + col * a
    rgb[~obs] = 128.0
    if surface is not None:
        s = np.asarray(surface, dtype=bool)
        _check_shape(s, spec)
        rgb[s] = 0.0
    img = Image.fromarray(np.ascontiguousarray(np.round(rgb[::-1]).astype(np.uint8)), mode="RGB")
    with atomic_path(path) as tmp:
        img.save(tmp, format="PNG")
