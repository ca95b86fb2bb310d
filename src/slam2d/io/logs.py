"""Format dispatch for sensor logs and whole-log validation.

``read_log`` picks a reader by extension or content: ROS bags (``.bag``, ``.db3``, ``.mcap`` or a
folder with ``metadata.yaml``), CARMEN logs (``.clf``, ``.log``, ``.gz`` or text starting with
``#``/a CARMEN message name), rover ``.dat`` logs and multi-sensor tabular logs (``.npz`` or a
folder with ``meta.yaml``); every log is checked by :func:`validate_log`.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from slam2d.errors import InputError
from slam2d.io.carmen import GZIP_MAGIC, KNOWN_MESSAGES, read_carmen
from slam2d.io.rosbag import read_rosbag
from slam2d.io.rover import N_BEAMS, N_HEADER, read_rover
from slam2d.io.tabular import CSV_META, read_tabular
from slam2d.sensors.odometry_jumps import hold_jumps
from slam2d.types import Log

MAX_ODOMETRY_M = 1e7
"""An odometry coordinate beyond this (m, 10,000 km) is refused as corrupt."""

_BAG_SUFFIXES = {".bag", ".db3", ".mcap"}
_CARMEN_SUFFIXES = {".clf", ".log", ".gz"}
_BAG_MAGIC = (b"#ROSBAG", b"\x89MCAP", b"SQLite format 3\x00")


def detect_format(path: str | os.PathLike[str]) -> str:
    """Return ``"rosbag"``, ``"carmen"``, ``"rover"`` or ``"tabular"`` for ``path``.

    Raises :class:`InputError` for anything else."""
    p = Path(path)
    if not p.exists():
        raise InputError(p, "file not found")
    if p.is_dir():
        if (p / "metadata.yaml").exists():
            return "rosbag"
        if (p / CSV_META).exists():
            return "tabular"
        raise InputError(p, f"unknown log format: directory without metadata.yaml or {CSV_META}")
    suffix = p.suffix.lower()
    if suffix in _BAG_SUFFIXES:
        return "rosbag"
    if suffix in _CARMEN_SUFFIXES:
        return "carmen"
    if suffix == ".dat":
        return "rover"
    if suffix == ".npz":
        return "tabular"
    with p.open("rb") as fh:
        head = fh.read(65536)
    if any(head.startswith(m) for m in _BAG_MAGIC):
        return "rosbag"
    if head.startswith(GZIP_MAGIC):
        return "carmen"
    if head.startswith(b"PK\x03\x04"):  # a zip archive: numpy .npz
        return "tabular"
    text = head.decode("utf-8", errors="replace")
    for line in text.splitlines():
        tokens = line.split()
        if not tokens:
            continue
        if tokens[0].startswith("#") or tokens[0] in KNOWN_MESSAGES:
            return "carmen"
        if len(tokens) >= N_HEADER + N_BEAMS and tokens[0].isdigit():
            return "rover"
        break
    raise InputError(p, "unknown log format (expected a ROS bag, CARMEN log or rover .dat file)")


def validate_log(log: Log) -> None:
    """Check every frame: beam count equals angle count, finite angles and stamps, index order.

    Scans whose beams are all invalid are allowed. Raises :class:`InputError` naming the frame.
    """
    for i, f in enumerate(log.frames):
        s = f.scan
        where = f"frame {i} (stamp {s.stamp!r})"
        if f.index != i:
            raise InputError(log.path, f"{where}: index {f.index} out of sequence")
        if s.ranges.ndim != 1 or s.angles.shape != s.ranges.shape:
            raise InputError(log.path, f"{where}: {s.ranges.shape[0]} ranges but {s.angles.shape[0]} angles")
        if not np.all(np.isfinite(s.angles)):
            raise InputError(log.path, f"{where}: non-finite beam angle")
        if not np.isfinite(s.stamp):
            raise InputError(log.path, f"{where}: non-finite stamp")
        if f.odom.shape != (3,) or not np.all(np.isfinite(f.odom)):
            raise InputError(log.path, f"{where}: odometry pose is not a finite (3,) vector")
        if np.any(np.abs(f.odom[:2]) > MAX_ODOMETRY_M):
            raise InputError(
                log.path, f"{where}: odometry position {f.odom[:2].tolist()} m is beyond any building"
            )
        for name, arr in (("time_offsets", s.time_offsets), ("intensities", s.intensities)):
            if arr is not None and arr.shape != s.ranges.shape:
                raise InputError(log.path, f"{where}: {name} has {arr.shape[0]} values for {len(s)} beams")
    stamps = np.array([f.stamp for f in log.frames])
    if stamps.shape[0] > 1 and np.any(np.diff(stamps) < 0):
        raise InputError(log.path, "frames are not in time order")


def read_log(
    path: str | os.PathLike[str],
    *,
    scan_topic: str | None = None,
    odom_topic: str | None = None,
    laser: str = "front",
) -> Log:
    """Read any supported log (see module docstring) and validate it. A pipe or FIFO (``<(cat
    log)``, ``/dev/stdin``) is read to its end first (every format, gzip included), so nothing
    is lost to a reader that looks at the head and starts again."""
    p = Path(path)
    if p.exists() and not p.is_dir() and not p.is_file():
        with _spooled(p) as (copy, size):
            log = _read(copy, scan_topic, odom_topic, laser)
        log.path = str(p)
        log.notes.append(f"read from a stream ({p}): {size} bytes, then parsed whole")
    else:
        log = _read(p, scan_topic, odom_topic, laser)
    validate_log(log)
    log.frames, jumps = hold_jumps(log.frames)
    for k, length in jumps:
        log.notes.append(
            f"odometry jumps {length:.3g} m at scan {k} (t={log.frames[k].stamp:.3f}), further than the "
            "robot could drive: held there, the scans carry the motion"
        )
    return log


def _read(path: Path, scan_topic: str | None, odom_topic: str | None, laser: str) -> Log:
    fmt = detect_format(path)
    if fmt == "rosbag":
        return read_rosbag(path, scan_topic=scan_topic, odom_topic=odom_topic)
    if fmt == "carmen":
        return read_carmen(path, laser=laser)
    if fmt == "tabular":
        return read_tabular(path)
    return read_rover(path)


@contextlib.contextmanager
def _spooled(stream: Path) -> Iterator[tuple[Path, int]]:
    """A temporary regular-file copy of everything ``stream`` delivers, named with a suffix the
    format detection recognises from the content (gzip, bag, CARMEN text)."""
    with tempfile.TemporaryDirectory(prefix="slam2d-stream-") as d:
        raw = Path(d) / "stream"
        with stream.open("rb") as src, raw.open("wb") as dst:
            shutil.copyfileobj(src, dst, length=1 << 20)
        size = raw.stat().st_size
        if size == 0:
            raise InputError(stream, "empty stream: nothing was read")
        with raw.open("rb") as fh:
            head = fh.read(16)
        suffix = ".gz" if head.startswith(GZIP_MAGIC) else ".bag" if head.startswith(b"#ROSBAG") else ""
        suffix = ".mcap" if head.startswith(b"\x89MCAP") else suffix
        named = raw.with_name("stream" + (suffix or stream.suffix))
        raw.rename(named)
        yield named, size
