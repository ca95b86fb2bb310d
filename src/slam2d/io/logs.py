"""Format dispatch for sensor logs, streaming and validation.

``open_log`` picks a reader by extension or content: ROS bags (``.bag``, ``.db3``, ``.mcap`` or a
folder with ``metadata.yaml``), CARMEN logs (``.clf``, ``.log``, ``.gz`` or text starting with
``#``/a CARMEN message name), rover ``.dat`` logs and multi-sensor tabular logs (``.npz`` or a
folder with ``meta.yaml``), and gives a :class:`LogStream`: the log's frames one at a time, each
checked by :func:`validate_frame` as it comes, with a memory that does not grow with the log.
``read_log`` gathers the stream into a :class:`~slam2d.types.Log` (every frame in memory).
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from array import array
from collections.abc import Generator, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from slam2d.errors import InputError
from slam2d.io.carmen import GZIP_MAGIC, KNOWN_MESSAGES
from slam2d.io.carmen_stream import open_carmen
from slam2d.io.rosbag_stream import open_rosbag
from slam2d.io.rover import N_BEAMS, N_HEADER, open_rover
from slam2d.io.source import Source, whole
from slam2d.io.tabular import CSV_META, read_tabular
from slam2d.sensors.odometry_jumps import JumpHolder, median_step
from slam2d.types import CameraFrame, CameraIntrinsics, Frame, Log, Trajectory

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


def validate_frame(path: str, i: int, f: Frame) -> None:
    """Check one frame, the ``i``-th of its log: beam count equals angle count, finite angles
    and stamp, finite odometry within :data:`MAX_ODOMETRY_M`, index ``i``. Raises
    :class:`InputError` naming the frame."""
    s = f.scan
    where = f"frame {i} (stamp {s.stamp!r})"
    if f.index != i:
        raise InputError(path, f"{where}: index {f.index} out of sequence")
    if s.ranges.ndim != 1 or s.angles.shape != s.ranges.shape:
        raise InputError(path, f"{where}: {s.ranges.shape[0]} ranges but {s.angles.shape[0]} angles")
    if not np.all(np.isfinite(s.angles)):
        raise InputError(path, f"{where}: non-finite beam angle")
    if not np.isfinite(s.stamp):
        raise InputError(path, f"{where}: non-finite stamp")
    if f.odom.shape != (3,) or not np.all(np.isfinite(f.odom)):
        raise InputError(path, f"{where}: odometry pose is not a finite (3,) vector")
    if np.any(np.abs(f.odom[:2]) > MAX_ODOMETRY_M):
        raise InputError(path, f"{where}: odometry position {f.odom[:2].tolist()} m is beyond any building")
    for name, arr in (("time_offsets", s.time_offsets), ("intensities", s.intensities)):
        if arr is not None and arr.shape != s.ranges.shape:
            raise InputError(path, f"{where}: {name} has {arr.shape[0]} values for {len(s)} beams")


def validate_log(log: Log) -> None:
    """Check every frame (:func:`validate_frame`) and their time order.

    Scans whose beams are all invalid are allowed. Raises :class:`InputError` naming the frame.
    """
    for i, f in enumerate(log.frames):
        validate_frame(log.path, i, f)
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
    """Read any supported log (see module docstring) and validate it: the frames of
    :func:`open_log`, gathered, with the reader's odometry track. A pipe or FIFO (``<(cat
    log)``, ``/dev/stdin``) is read to its end first (every format, gzip included), so nothing
    is lost to a reader that looks at the head and starts again."""
    with open_log(path, scan_topic=scan_topic, odom_topic=odom_topic, laser=laser, keep_track=True) as stream:
        return stream.to_log()


def open_log(
    path: str | os.PathLike[str],
    *,
    scan_topic: str | None = None,
    odom_topic: str | None = None,
    laser: str = "front",
    keep_track: bool = False,
    trajectory: bool = True,
    spool: Spool | None = None,
) -> LogStream:
    """Open any supported log as a :class:`LogStream` of validated frames (reader errors about
    the log as a whole, such as a missing laser or odometry, are raised here). With
    ``keep_track`` the stream also keeps the reader's odometry track (32 bytes a sample) for
    :meth:`LogStream.to_log`; without ``trajectory`` it keeps no odometry trajectory either
    (:meth:`LogStream.odometry_trajectory` is then empty) and its memory does not grow at all
    with the length of the log. A pipe or FIFO is spooled to a temporary file first (or read
    from ``spool``, its :class:`Spool` made earlier, to read it more than once)."""
    reader = {"scan_topic": scan_topic, "odom_topic": odom_topic, "laser": laser}
    return LogStream(Path(path), reader, keep_track, trajectory=trajectory, spool=spool)


class Spool:
    """A pipe or FIFO copied to a temporary regular file (``file``, ``size`` bytes), so that it
    can be read (more than once); removed by :meth:`close`."""

    def __init__(self, stream: Path) -> None:
        self.stream = stream
        self._stack = contextlib.ExitStack()
        self.file, self.size = self._stack.enter_context(_spooled(stream))

    @staticmethod
    def needed(path: Path) -> bool:
        """Whether ``path`` is a pipe, FIFO or device (not a regular file or a folder)."""
        return path.exists() and not path.is_dir() and not path.is_file()

    def note(self) -> str:
        return (
            f"read from a stream ({self.stream}): {self.size} bytes spooled to a temporary file, then parsed"
        )

    def close(self) -> None:
        self._stack.close()


class LogStream:
    """The validated frames of a log, one at a time, in time order.

    Each frame is checked as it comes (:func:`validate_frame`, time order against the frame
    before) and its odometry is held across implausible jumps
    (:class:`~slam2d.sensors.odometry_jumps.JumpHolder`; only when a step is long enough to be
    one is the log's median step needed, and the log's odometry is then read once more to get
    it). ``notes``, ``unknown`` and the camera information grow as the frames are read and
    equal :func:`read_log`'s once the stream is exhausted. :meth:`odometry_trajectory` holds
    the stamps and odometry of the frames read so far (32 bytes a frame; none are kept without
    ``trajectory``). What the readers keep whole: tabular logs (``.npz`` or CSV folders: numpy
    archives are read whole), ROS bags with Imu, Image or CameraInfo messages or with scans or
    odometry out of time order, rover and CARMEN logs out of time order
    (:mod:`slam2d.io.carmen_stream`, :func:`slam2d.io.rover.open_rover`): a global re-sort.
    """

    def __init__(
        self,
        path: Path,
        reader: dict[str, Any],
        keep_track: bool = False,
        hold: bool = True,
        trajectory: bool = True,
        spool: Spool | None = None,
    ) -> None:
        self.path = str(path)
        self._reader = reader
        self._stack = contextlib.ExitStack()
        try:
            if spool is None and Spool.needed(path):
                spool = Spool(path)
                self._stack.callback(spool.close)
            self._spool = spool
            self._file = path if spool is None else spool.file
            self._stream_note = [] if spool is None else [spool.note()]
            self._source = _open(self._file, reader, keep_track)
            self._stack.callback(self._source.close)
        except BaseException:
            self._stack.close()
            raise
        self._holder = JumpHolder(self._median_step) if hold else None
        self._trajectory = trajectory
        self._stamps = array("d")
        self._odom = array("d")
        self._jump_stamps: list[float] = []
        self._frames = self._validated()
        self.exhausted = False

    def __enter__(self) -> LogStream:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Stop reading (the spooled copy of a pipe is removed)."""
        self._frames.close()
        self._stack.close()

    def __iter__(self) -> Iterator[Frame]:
        return self._frames

    def __next__(self) -> Frame:
        return next(self._frames)

    def _validated(self) -> Generator[Frame, None, None]:
        prev = -np.inf
        try:
            for i, f in enumerate(self._source.frames):
                validate_frame(self.path, i, f)
                if f.stamp < prev:
                    raise InputError(self.path, "frames are not in time order")
                prev = f.stamp
                if self._holder is not None:
                    f = self._holder.push(f)
                    if len(self._holder.jumps) > len(self._jump_stamps):
                        self._jump_stamps.append(f.stamp)
                if self._trajectory:
                    self._stamps.append(f.stamp)
                    self._odom.extend(f.odom.tolist())
                yield f
            self.exhausted = True
        finally:
            self._stack.close()

    def _median_step(self) -> float:
        """The median moving step (m) of the whole log's unheld odometry, from a second read."""
        with LogStream(self._file, self._reader, hold=False) as again:
            for _ in again:
                pass
            return median_step(again.odometry_trajectory().poses)

    @property
    def count(self) -> int | None:
        """How many frames the log holds, when the reader knows it before reading them."""
        return self._source.count

    @property
    def unknown(self) -> dict[str, int]:
        return self._source.unknown

    @property
    def camera(self) -> CameraIntrinsics | None:
        return self._source.camera

    @property
    def camera_frames(self) -> list[CameraFrame]:
        return self._source.camera_frames

    @property
    def notes(self) -> list[str]:
        """The reader's notes so far, then the stream's and the odometry jumps held."""
        out = self._source.notes() + self._stream_note
        if self._holder is not None:
            for (k, length), stamp in zip(self._holder.jumps, self._jump_stamps, strict=True):
                out.append(
                    f"odometry jumps {length:.3g} m at scan {k} (t={stamp:.3f}), further than "
                    "the robot could drive: held there, the scans carry the motion"
                )
        return out

    def odometry_trajectory(self) -> Trajectory:
        """Odometry poses at the stamps of the frames read so far (the odometry-only baseline;
        :meth:`Log.odometry_trajectory` of the log once the stream is exhausted)."""
        stamps = np.frombuffer(self._stamps, dtype=np.float64).copy()
        return Trajectory(stamps, np.frombuffer(self._odom, dtype=np.float64).reshape(-1, 3).copy())

    def to_log(self) -> Log:
        """The rest of the stream gathered into a :class:`Log` (with the reader's odometry
        track when the stream keeps it)."""
        frames = list(self)
        return Log(
            path=self.path,
            frames=frames,
            odometry=self._source.odometry(),
            unknown=self.unknown,
            notes=self.notes,
            camera_frames=self.camera_frames,
            camera=self.camera,
        )


def _open(path: Path, reader: dict[str, Any], keep_track: bool) -> Source:
    """The :class:`Source` of the reader for ``path``'s format."""
    fmt = detect_format(path)
    if fmt == "rosbag":
        return open_rosbag(
            path, scan_topic=reader["scan_topic"], odom_topic=reader["odom_topic"], keep_track=keep_track
        )
    if fmt == "carmen":
        return open_carmen(path, laser=reader["laser"], keep_track=keep_track)
    if fmt == "tabular":
        return whole(read_tabular(path))
    return open_rover(path, keep_track=keep_track)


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
