"""Multi-sensor tabular logs (as in the particle-filter SLAM reports): wheel encoders, gyro or FOG,
lidar and camera, each at its own rate, as one ``.npz`` file or a folder of CSV files.

Layout (documented with examples in ``docs/sensor_fusion.md``). Times are seconds, strictly
increasing within each sensor; lengths metres, angles radians, ticks cumulative counts.

=========================== ============ ===========================================================
npz key / CSV               shape        meaning
=========================== ============ ===========================================================
``encoder_t``               (K,)         encoder sample times (``encoders.csv`` column ``t``)
``encoder_left/right``      (K,)         cumulative wheel ticks (columns ``left``, ``right``)
``wheel_ticks_per_rev``     ()           encoder ticks per wheel revolution (``meta.yaml``)
``wheel_radius_left/right`` ()           wheel radii, m
``wheel_base``              ()           distance between the wheels, m
``gyro_t``, ``gyro_wz``     (G,)         optional yaw rate, rad/s (``gyro.csv``: ``t``, ``wz``)
``fog_t``, ``fog_dyaw``     (F,)         optional FOG yaw increments, rad (``fog.csv``: ``t``, ``dyaw``)
``lidar_t``                 (S,)         scan times (``lidar.csv`` column ``t``)
``lidar_ranges``            (S, N)       ranges, m; NaN, inf, 0 or beyond range_max: no return
                                         (``lidar.csv`` columns ``r0`` .. ``r{N-1}``)
``lidar_angles``            (N,)         beam angles in the laser frame (``meta.yaml``:
                                         ``lidar_angle_min``, ``lidar_angle_increment``)
``lidar_range_min/max``     ()           valid range interval, m
``T_robot_laser``           (3,)         laser mounting pose (x, y, theta) on the base
``camera_t``                (C,)         optional camera frame times (npz only)
``camera_rgb``              (C, H, W, 3) uint8 colour images (stereo: left image)
``camera_depth``            (C, H, W)    optional RGB-D depth: float (optical z, m) or uint16
                                         (mm, as Kinect/ROS ``16UC1``); 0/NaN: none
``camera_disparity``        (C, H, W)    optional stereo disparity ``u_L - u_R``, px (0/NaN: none)
``camera_rgb_right``        (C, H, W, 3) optional right images of a rectified stereo pair (uint8);
                                         matched by :mod:`slam2d.sensors.stereo` when no disparity
``camera_intrinsics``       (4,)         optional ``fx, fy, cx, cy`` px (else the configuration's)
``camera_baseline``         ()           optional stereo baseline, m
=========================== ============ ===========================================================

Odometry is :func:`slam2d.motion.differential.differential_odometry` of the encoders with the
gyro heading (bias from wheel standstills) or the FOG heading where present; it is interpolated
at the scan times by SE(2) geodesic interpolation (:func:`slam2d.sensors.sync.poses_at`). Bad input
(a missing key or column, a non-finite time, encoder count or gyro sample, time going backwards,
shapes that disagree) raises :class:`InputError` naming the file and the row or field.
"""

from __future__ import annotations

import os
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from numpy.typing import NDArray

from slam2d.errors import InputError
from slam2d.io.atomic import atomic_path
from slam2d.motion.differential import (
    WheelGeometry,
    differential_odometry,
    fog_heading,
    gyro_heading,
    standstill_bias,
    standstill_spans,
)
from slam2d.sensors import sync
from slam2d.types import CameraFrame, CameraIntrinsics, FloatArray, Frame, LaserScan, Log, OdometryTrack

__all__ = [
    "FORMAT",
    "TabularLog",
    "load_tabular",
    "read_tabular",
    "tabular_odometry",
    "write_tabular",
    "write_tabular_csv",
]

FORMAT = "slam2d-tabular/1"
CSV_META = "meta.yaml"


@dataclass
class TabularLog:
    """The raw content of a tabular log (see the module docstring for the fields and units)."""

    encoder_t: FloatArray
    encoder_left: NDArray[np.int64]
    encoder_right: NDArray[np.int64]
    wheels: WheelGeometry
    lidar_t: FloatArray
    lidar_ranges: FloatArray
    lidar_angles: FloatArray
    lidar_range_min: float
    lidar_range_max: float
    T_robot_laser: FloatArray
    gyro_t: FloatArray | None = None
    gyro_wz: FloatArray | None = None
    fog_t: FloatArray | None = None
    fog_dyaw: FloatArray | None = None
    camera_t: FloatArray | None = None
    camera_rgb: NDArray[np.uint8] | None = None
    camera_depth: NDArray[np.float32] | None = None
    camera_disparity: NDArray[np.float32] | None = None
    camera_rgb_right: NDArray[np.uint8] | None = None
    camera_intrinsics: FloatArray | None = None
    camera_baseline: float | None = None
    notes: list[str] = field(default_factory=list)


# --------------------------------------------------------------------------------------------
# writing


def _arrays(log: TabularLog) -> dict[str, Any]:
    w = log.wheels
    out: dict[str, Any] = {
        "format": np.array(FORMAT),
        "encoder_t": log.encoder_t,
        "encoder_left": log.encoder_left,
        "encoder_right": log.encoder_right,
        "wheel_ticks_per_rev": w.ticks_per_rev,
        "wheel_radius_left": w.left_radius,
        "wheel_radius_right": w.right_radius,
        "wheel_base": w.wheel_base,
        "lidar_t": log.lidar_t,
        "lidar_ranges": log.lidar_ranges,
        "lidar_angles": log.lidar_angles,
        "lidar_range_min": log.lidar_range_min,
        "lidar_range_max": log.lidar_range_max,
        "T_robot_laser": log.T_robot_laser,
    }
    optional = {
        "gyro_t": log.gyro_t,
        "gyro_wz": log.gyro_wz,
        "fog_t": log.fog_t,
        "fog_dyaw": log.fog_dyaw,
        "camera_t": log.camera_t,
        "camera_rgb": log.camera_rgb,
        "camera_depth": log.camera_depth,
        "camera_disparity": log.camera_disparity,
        "camera_rgb_right": log.camera_rgb_right,
        "camera_intrinsics": log.camera_intrinsics,
        "camera_baseline": log.camera_baseline,
    }
    out.update({k: v for k, v in optional.items() if v is not None})
    if log.camera_depth is not None:  # millimetres, uint16 (0: none), as a Kinect writes it
        mm = np.rint(np.nan_to_num(np.asarray(log.camera_depth, dtype=np.float64), nan=0.0) * 1e3)
        out["camera_depth"] = np.clip(mm, 0, 65535).astype(np.uint16)
    return out


def write_tabular(path: str | os.PathLike[str], log: TabularLog) -> Path:
    """Atomically write ``log`` as a compressed ``.npz`` file; returns the path."""
    p = Path(path)
    with atomic_path(p) as tmp, open(tmp, "wb") as f:
        np.savez_compressed(f, **_arrays(log))
    return p


def write_tabular_csv(folder: str | os.PathLike[str], log: TabularLog) -> Path:
    """Write ``log`` (without camera frames) as a CSV folder: meta.yaml, encoders.csv, lidar.csv,
    gyro.csv / fog.csv. Each file is written atomically; returns the folder."""
    from slam2d.io.atomic import atomic_write_text

    d = Path(folder)
    d.mkdir(parents=True, exist_ok=True)
    a = log.lidar_angles
    inc = float(a[1] - a[0]) if a.shape[0] > 1 else 0.0
    if a.shape[0] > 1 and not np.allclose(np.diff(a), inc, atol=1e-12):
        raise ValueError("CSV logs need evenly spaced beam angles")
    w = log.wheels
    meta = {
        "format": FORMAT,
        "wheel_ticks_per_rev": float(w.ticks_per_rev),
        "wheel_radius_left": float(w.left_radius),
        "wheel_radius_right": float(w.right_radius),
        "wheel_base": float(w.wheel_base),
        "lidar_angle_min": float(a[0]),
        "lidar_angle_increment": inc,
        "lidar_range_min": float(log.lidar_range_min),
        "lidar_range_max": float(log.lidar_range_max),
        "T_robot_laser": [float(v) for v in log.T_robot_laser],
    }
    atomic_write_text(d / CSV_META, yaml.safe_dump(meta, sort_keys=False))

    def table(name: str, header: list[str], cols: list[NDArray[Any]], fmt: list[str]) -> None:
        rows = np.column_stack(cols)
        body = "\n".join(",".join(f % v for f, v in zip(fmt, r, strict=True)) for r in rows)
        atomic_write_text(d / name, ",".join(header) + "\n" + body + "\n")

    table(
        "encoders.csv",
        ["t", "left", "right"],
        [log.encoder_t, log.encoder_left, log.encoder_right],
        ["%.6f", "%d", "%d"],
    )
    if log.gyro_t is not None and log.gyro_wz is not None:
        table("gyro.csv", ["t", "wz"], [log.gyro_t, log.gyro_wz], ["%.6f", "%.9g"])
    if log.fog_t is not None and log.fog_dyaw is not None:
        table("fog.csv", ["t", "dyaw"], [log.fog_t, log.fog_dyaw], ["%.6f", "%.9g"])
    n = a.shape[0]
    table(
        "lidar.csv",
        ["t", *[f"r{i}" for i in range(n)]],
        [log.lidar_t, log.lidar_ranges],
        ["%.6f", *["%.4f"] * n],
    )
    return d


# --------------------------------------------------------------------------------------------
# reading


class _Source:
    """Where a field came from, for error messages: file, and how its rows are counted."""

    def __init__(self, path: Path, what: str, first_row: int) -> None:
        self.path = path
        self.what = what  # "row" (npz, 0-based array index) or "line" (CSV, 1-based file line)
        self.first_row = first_row

    def error(self, name: str, msg: str, row: int | None = None) -> InputError:
        line = None if row is None else row + self.first_row
        return InputError(self.path, f"{name}: {msg}", line=line, what=self.what)


def _finite(src: _Source, name: str, a: NDArray[Any]) -> None:
    bad = ~np.isfinite(np.asarray(a, dtype=np.float64))
    if np.any(bad):
        row = int(np.argmax(bad.reshape(bad.shape[0], -1).any(axis=1))) if bad.ndim else 0
        raise src.error(name, "not a finite number", row if bad.ndim else None)


def _times(src: _Source, name: str, t: NDArray[Any]) -> FloatArray:
    t = np.asarray(t, dtype=np.float64).reshape(-1)
    _finite(src, name, t)
    back = np.flatnonzero(np.diff(t) <= 0.0)
    if back.size:
        i = int(back[0]) + 1
        raise src.error(name, f"time does not increase ({t[i]:.6f} after {t[i - 1]:.6f})", i)
    return t


def _scalar(src: _Source, name: str, v: Any, positive: bool = True) -> float:
    try:
        x = float(np.asarray(v, dtype=np.float64).reshape(()))
    except (TypeError, ValueError):
        raise src.error(name, f"expected one number, got {v!r}") from None
    if not np.isfinite(x) or (positive and x <= 0.0):
        raise src.error(name, f"must be a finite{' positive' if positive else ''} number, got {x}")
    return x


def _same_length(src: _Source, names: tuple[str, ...], arrays: tuple[NDArray[Any], ...]) -> None:
    n = arrays[0].shape[0]
    for name, a in zip(names[1:], arrays[1:], strict=True):
        if a.shape[0] != n:
            raise src.error(name, f"{a.shape[0]} rows but {names[0]} has {n}")


def _npz_fields(p: Path) -> dict[str, NDArray[Any]]:
    try:
        with np.load(p, allow_pickle=False) as z:
            return {k: np.asarray(z[k]) for k in z.files}
    except (
        OSError,
        ValueError,
        KeyError,
        zipfile.BadZipFile,
        EOFError,
        zlib.error,
        NotImplementedError,
    ) as exc:
        raise InputError(p, f"not a readable .npz file: {' '.join(str(exc).split())}") from None


def _csv_table(p: Path, required: tuple[str, ...]) -> dict[str, FloatArray]:
    """Columns of a CSV file with a header row; raises InputError naming the line or column."""
    try:
        lines = p.read_text().splitlines()
    except OSError as exc:
        raise InputError(p, f"cannot read: {exc.strerror}") from None
    if not lines:
        raise InputError(p, "empty file (expected a header row)")
    header = [h.strip() for h in lines[0].split(",")]
    for col in required:
        if col not in header:
            raise InputError(p, f"missing column {col!r} (header: {','.join(header)})", line=1)
    rows = []
    for lineno, raw in enumerate(lines[1:], start=2):
        if not raw.strip():
            continue
        tok = raw.split(",")
        if len(tok) != len(header):
            raise InputError(p, f"{len(tok)} fields, the header has {len(header)}", line=lineno)
        try:
            rows.append([float(x) for x in tok])
        except ValueError:
            bad = next(i for i, x in enumerate(tok) if not _is_float(x))
            raise InputError(
                p, f"column {header[bad]}: not a number: {tok[bad].strip()!r}", line=lineno
            ) from None
    data = np.array(rows, dtype=np.float64).reshape(-1, len(header))
    return {h: data[:, i] for i, h in enumerate(header)}


def _is_float(x: str) -> bool:
    try:
        float(x)
    except ValueError:
        return False
    return True


def _require(src: _Source, f: dict[str, Any], keys: tuple[str, ...]) -> None:
    for k in keys:
        if k not in f:
            raise src.error(k, "missing (required field of a tabular log)")


def load_tabular(path: str | os.PathLike[str]) -> TabularLog:
    """Read and validate the raw content of an ``.npz`` tabular log or a CSV log folder."""
    p = Path(path)
    if not p.exists():
        raise InputError(p, "file not found")
    if p.is_dir():
        return _load_csv(p)
    f = _npz_fields(p)
    src = _Source(p, "row", 0)
    _require(
        src, f, ("encoder_t", "encoder_left", "encoder_right", "lidar_t", "lidar_ranges", "lidar_angles")
    )
    _require(src, f, ("wheel_ticks_per_rev", "wheel_radius_left", "wheel_radius_right", "wheel_base"))
    return _build(src, f, src, src)


def _load_csv(d: Path) -> TabularLog:
    meta_path = d / CSV_META
    if not meta_path.exists():
        raise InputError(d, f"not a tabular log folder: no {CSV_META}")
    try:
        meta = yaml.safe_load(meta_path.read_text()) or {}
    except yaml.YAMLError:
        raise InputError(meta_path, "not valid YAML") from None
    if not isinstance(meta, dict):
        raise InputError(meta_path, "expected a mapping of fields")
    msrc = _Source(meta_path, "line", 0)
    _require(msrc, meta, ("wheel_ticks_per_rev", "wheel_radius_left", "wheel_radius_right", "wheel_base"))
    _require(msrc, meta, ("lidar_angle_min", "lidar_angle_increment", "lidar_range_min", "lidar_range_max"))
    f: dict[str, Any] = {k: meta[k] for k in meta if k != "format"}
    enc = _csv_table(d / "encoders.csv", ("t", "left", "right"))
    f.update(encoder_t=enc["t"], encoder_left=enc["left"], encoder_right=enc["right"])
    lid_path = d / "lidar.csv"
    lid = _csv_table(lid_path, ("t", "r0"))
    n = 0
    while f"r{n}" in lid:
        n += 1
    f["lidar_t"] = lid["t"]
    f["lidar_ranges"] = np.stack([lid[f"r{i}"] for i in range(n)], axis=1)
    a0 = _scalar(msrc, "lidar_angle_min", meta["lidar_angle_min"], positive=False)
    da = _scalar(msrc, "lidar_angle_increment", meta["lidar_angle_increment"], positive=False)
    f["lidar_angles"] = a0 + da * np.arange(n)
    if (d / "gyro.csv").exists():
        g = _csv_table(d / "gyro.csv", ("t", "wz"))
        f.update(gyro_t=g["t"], gyro_wz=g["wz"])
    if (d / "fog.csv").exists():
        g = _csv_table(d / "fog.csv", ("t", "dyaw"))
        f.update(fog_t=g["t"], fog_dyaw=g["dyaw"])
    sources = {
        "encoder": _Source(d / "encoders.csv", "line", 2),
        "lidar": _Source(lid_path, "line", 2),
        "gyro": _Source(d / "gyro.csv", "line", 2),
        "fog": _Source(d / "fog.csv", "line", 2),
    }
    return _build(msrc, f, sources, msrc)


def _table_source(tables: _Source | dict[str, _Source], kind: str) -> _Source:
    """Where the ``kind`` sensor's table lives: the one source of an ``.npz``, or its CSV file."""
    return tables if isinstance(tables, _Source) else tables[kind]


def _encoders(es: _Source, f: dict[str, Any]) -> tuple[FloatArray, NDArray[Any], NDArray[Any]]:
    """Validated encoder times and left/right tick counts (at least 2 samples)."""
    et = _times(es, "encoder_t", f["encoder_t"])
    left = np.asarray(f["encoder_left"]).reshape(-1)
    right = np.asarray(f["encoder_right"]).reshape(-1)
    _same_length(es, ("encoder_t", "encoder_left", "encoder_right"), (et, left, right))
    _finite(es, "encoder_left", left)
    _finite(es, "encoder_right", right)
    if et.shape[0] < 2:
        raise es.error("encoder_t", f"need at least 2 encoder samples, got {et.shape[0]}")
    return et, left, right


def _wheel_geometry(meta: _Source, f: dict[str, Any]) -> WheelGeometry:
    """Validated wheel geometry (positive ticks per revolution, radii and wheel base)."""
    return WheelGeometry(
        _scalar(meta, "wheel_ticks_per_rev", f["wheel_ticks_per_rev"]),
        _scalar(meta, "wheel_radius_left", f["wheel_radius_left"]),
        _scalar(meta, "wheel_radius_right", f["wheel_radius_right"]),
        _scalar(meta, "wheel_base", f["wheel_base"]),
    )


def _lidar(ls: _Source, meta: _Source, f: dict[str, Any]) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Validated scan times, ``(S, N)`` ranges and ``(N,)`` finite beam angles."""
    lt = _times(ls, "lidar_t", f["lidar_t"])
    ranges = np.asarray(f["lidar_ranges"], dtype=np.float64)
    angles = np.asarray(f["lidar_angles"], dtype=np.float64).reshape(-1)
    if ranges.ndim != 2 or ranges.shape[1] != angles.shape[0]:
        raise ls.error("lidar_ranges", f"shape {ranges.shape} does not match {angles.shape[0]} beam angles")
    _same_length(ls, ("lidar_t", "lidar_ranges"), (lt, ranges))
    _finite(meta, "lidar_angles", angles[None, :])
    return lt, ranges, angles


def _laser_mount(meta: _Source, f: dict[str, Any]) -> FloatArray:
    """Validated ``T_robot_laser`` (zero when absent)."""
    t_rl = np.asarray(f.get("T_robot_laser", np.zeros(3)), dtype=np.float64).reshape(-1)
    if t_rl.shape != (3,) or not np.all(np.isfinite(t_rl)):
        raise meta.error("T_robot_laser", f"expected 3 finite numbers (x, y, theta), got {t_rl.tolist()}")
    return t_rl


def _add_heading_sensors(out: TabularLog, f: dict[str, Any], tables: _Source | dict[str, _Source]) -> None:
    """Validate the optional gyro and FOG series and set them on ``out`` (both keys or neither)."""
    for kind, tkey, vkey in (("gyro", "gyro_t", "gyro_wz"), ("fog", "fog_t", "fog_dyaw")):
        if (tkey in f) != (vkey in f):
            raise _table_source(tables, kind).error(
                vkey if tkey in f else tkey, f"missing (given {tkey if tkey in f else vkey})"
            )
        if tkey in f:
            s = _table_source(tables, kind)
            t = _times(s, tkey, f[tkey])
            v = np.asarray(f[vkey], dtype=np.float64).reshape(-1)
            _same_length(s, (tkey, vkey), (t, v))
            _finite(s, vkey, v)
            setattr(out, tkey, t)
            setattr(out, vkey, v)


def _add_camera(out: TabularLog, cam: _Source, f: dict[str, Any]) -> None:
    """Validate the optional camera series (``camera_t`` and what comes with it) and set them on
    ``out``; depth in uint16 millimetres is converted to float metres."""
    if "camera_t" not in f:
        return
    ct = _times(cam, "camera_t", f["camera_t"])
    if "camera_rgb" not in f:
        raise cam.error("camera_rgb", "missing (given camera_t)")
    rgb = np.asarray(f["camera_rgb"])
    if rgb.ndim != 4 or rgb.shape[3] != 3 or rgb.dtype != np.uint8:
        raise cam.error("camera_rgb", f"expected (C, H, W, 3) uint8 images, got {rgb.shape} {rgb.dtype}")
    _same_length(cam, ("camera_t", "camera_rgb"), (ct, rgb))
    out.camera_t, out.camera_rgb = ct, rgb
    for key in ("camera_depth", "camera_disparity"):
        if key in f:
            raw_img = np.asarray(f[key])
            scale = 1e-3 if (key == "camera_depth" and raw_img.dtype == np.uint16) else 1.0
            img = raw_img.astype(np.float32) * np.float32(scale)
            if img.shape != rgb.shape[:3]:
                raise cam.error(key, f"shape {img.shape} does not match the colour images {rgb.shape[:3]}")
            setattr(out, key, img)
    if "camera_rgb_right" in f:
        right = np.asarray(f["camera_rgb_right"])
        if right.shape != rgb.shape or right.dtype != np.uint8:
            raise cam.error(
                "camera_rgb_right", f"expected {rgb.shape} uint8 images, got {right.shape} {right.dtype}"
            )
        out.camera_rgb_right = right
    if "camera_intrinsics" in f:
        k = np.asarray(f["camera_intrinsics"], dtype=np.float64).reshape(-1)
        if k.shape != (4,) or not np.all(np.isfinite(k)) or k[0] <= 0 or k[1] <= 0:
            raise cam.error("camera_intrinsics", f"expected fx, fy, cx, cy (fx, fy > 0), got {k.tolist()}")
        out.camera_intrinsics = k
    if "camera_baseline" in f:
        out.camera_baseline = _scalar(cam, "camera_baseline", f["camera_baseline"])


def _build(
    meta: _Source, f: dict[str, Any], tables: _Source | dict[str, _Source], cam: _Source
) -> TabularLog:
    """Validate the raw fields ``f`` of a tabular log into a :class:`TabularLog`.

    ``meta`` names the scalars' source, ``tables`` the sensor tables' (one source, or one per
    sensor kind) and ``cam`` the camera arrays'.
    """
    et, left, right = _encoders(_table_source(tables, "encoder"), f)
    wheels = _wheel_geometry(meta, f)
    lt, ranges, angles = _lidar(_table_source(tables, "lidar"), meta, f)
    t_rl = _laser_mount(meta, f)
    out = TabularLog(
        encoder_t=et,
        encoder_left=left.astype(np.int64),
        encoder_right=right.astype(np.int64),
        wheels=wheels,
        lidar_t=lt,
        lidar_ranges=ranges,
        lidar_angles=angles,
        lidar_range_min=_scalar(meta, "lidar_range_min", f.get("lidar_range_min", 0.0), positive=False),
        lidar_range_max=_scalar(meta, "lidar_range_max", f.get("lidar_range_max", np.inf), positive=False),
        T_robot_laser=t_rl,
    )
    _add_heading_sensors(out, f, tables)
    _add_camera(out, cam, f)
    return out


def tabular_odometry(log: TabularLog, notes: list[str]) -> OdometryTrack:
    """Encoder + gyro/FOG odometry track of a tabular log (see the module docstring)."""
    heading = None
    if log.gyro_t is not None and log.gyro_wz is not None:
        spans = standstill_spans(log.encoder_t, log.encoder_left, log.encoder_right)
        bt, bv = standstill_bias(log.gyro_t, log.gyro_wz, spans)
        if bt.shape[0]:
            notes.append(
                f"gyro bias from {bt.shape[0]} wheel standstills: {np.mean(bv):+.5f} rad/s on average"
            )
        else:
            notes.append("no wheel standstill of 0.5 s or more: gyro bias taken as zero")
        heading = gyro_heading(log.gyro_t, log.gyro_wz, log.encoder_t, bt, bv)
    elif log.fog_t is not None and log.fog_dyaw is not None:
        heading = fog_heading(log.fog_t, log.fog_dyaw, log.encoder_t)
    else:
        notes.append("no gyro or FOG: heading from the wheel encoders")
    return differential_odometry(log.encoder_t, log.encoder_left, log.encoder_right, log.wheels, heading)


def read_tabular(path: str | os.PathLike[str]) -> Log:
    """Read a tabular log into a :class:`Log`: one frame per scan with the encoder + gyro odometry
    interpolated at its time, and the camera frames."""
    raw = load_tabular(path)
    notes = list(raw.notes)
    track = tabular_odometry(raw, notes)
    poses = sync.poses_at(track, raw.lidar_t, notes)
    angles = raw.lidar_angles
    frames = [
        Frame(
            index=i,
            scan=LaserScan(
                stamp=float(raw.lidar_t[i]),
                ranges=raw.lidar_ranges[i].copy(),
                angles=angles.copy(),
                range_min=raw.lidar_range_min,
                range_max=raw.lidar_range_max,
                T_robot_laser=raw.T_robot_laser.copy(),
            ),
            odom=poses[i].copy(),
        )
        for i in range(raw.lidar_t.shape[0])
    ]
    cams: list[CameraFrame] = []
    intr = None
    if raw.camera_t is not None and raw.camera_rgb is not None:
        for i, t in enumerate(raw.camera_t):
            cams.append(
                CameraFrame(
                    float(t),
                    raw.camera_rgb[i],
                    None if raw.camera_depth is None else raw.camera_depth[i],
                    None if raw.camera_disparity is None else raw.camera_disparity[i],
                    None if raw.camera_rgb_right is None else raw.camera_rgb_right[i],
                )
            )
        if raw.camera_intrinsics is not None:
            h, w = raw.camera_rgb.shape[1:3]
            fx, fy, cx, cy = (float(v) for v in raw.camera_intrinsics)
            intr = CameraIntrinsics(int(w), int(h), fx, fy, cx, cy, raw.camera_baseline)
    return Log(path=str(path), frames=frames, odometry=track, notes=notes, camera_frames=cams, camera=intr)
