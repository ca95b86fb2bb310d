"""The frames a run uses, streamed from its log: :class:`RunFrames`.

A run picks frames from a log (``perturb.*``, ``--scans A:B``, ``--max-scans``, ``--beams``)
and must know a few things about them before the first scan is processed: how many there are
(progress, ``state.npz``), their digest (``state.npz``, ``--resume``), their stamps (the
reference checks), and the log's notes and odometry. :class:`RunFrames` learns these in a
first streaming pass over the log (frames discarded from memory as they are summarised: 16 bytes
a chosen frame and 32 a log frame are kept). The pass writes the chosen frames to an unnamed
temporary file (:class:`FrameFile`, up to :data:`FRAME_FILE_BYTES`), from which the run reads them
back one at a time: parsing a log (bz2 chunks, message deserialisation, odometry
interpolation) costs far more than reading its frames back (Intel's bag: 8 s a pass against
about 1 s). Frames past the file's limit are read from the log again. The estimator so never
sees a whole log in memory.
"""

from __future__ import annotations

import hashlib
import itertools
import os
import pickle
import tempfile
import weakref
from array import array
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from slam2d.config import PerturbConfig
from slam2d.io.logs import LogStream, Spool, open_log
from slam2d.sensors.beams import subsample_stream
from slam2d.sensors.perturb import perturb_stream
from slam2d.sensors.scan_slice import slice_stream
from slam2d.types import CameraFrame, CameraIntrinsics, FloatArray, Frame, Trajectory

FRAME_FILE_BYTES = 1 << 30
"""The most bytes of chosen frames :class:`RunFrames` keeps in its temporary file (1 GiB: Intel's
13,631 scans of 180 beams take 46 MB); the frames after it are read from the log again."""


class FrameFile:
    """Frames written one after another to an unnamed temporary file (removed when closed or
    when the process ends) and read back by index, up to ``limit`` bytes (default
    :data:`FRAME_FILE_BYTES`; :attr:`full` once a
    frame was refused). The records are pickles of frames this process made, in a file no
    other process can open by name, read back by this process only: never a file from outside.
    Reads use ``os.pread``, so several iterations may read at once."""

    def __init__(self, limit: int | None = None) -> None:
        self._file = tempfile.TemporaryFile()
        self._fd = self._file.fileno()
        self._ends = array("q", [0])
        self.limit = FRAME_FILE_BYTES if limit is None else limit
        self.full = False

    def __len__(self) -> int:
        return len(self._ends) - 1

    def add(self, frame: Frame) -> None:
        """Append ``frame`` unless the file already holds ``limit`` bytes."""
        if self.full or self._ends[-1] >= self.limit:
            self.full = True
            return
        self._file.write(pickle.dumps(frame, protocol=pickle.HIGHEST_PROTOCOL))
        self._ends.append(self._file.tell())

    def finish(self) -> None:
        """Flush the writes (before the first read)."""
        self._file.flush()

    def frame(self, i: int) -> Frame:
        """The ``i``-th frame added."""
        start, end = self._ends[i], self._ends[i + 1]
        frame: Frame = pickle.loads(os.pread(self._fd, end - start, start))
        return frame

    def close(self) -> None:
        self._file.close()


class FrameDigest:
    """SHA-256 of frames' stamps, odometry and ranges, fed one frame at a time (which frames a
    run saw; :func:`slam2d.resume.frames_digest` of a list)."""

    def __init__(self) -> None:
        self._h = hashlib.sha256()

    def update(self, f: Frame) -> None:
        self._h.update(np.float64(f.stamp).tobytes())
        self._h.update(np.ascontiguousarray(f.odom, dtype=np.float64).tobytes())
        self._h.update(np.ascontiguousarray(f.scan.ranges, dtype=np.float64).tobytes())

    def hexdigest(self) -> str:
        return self._h.hexdigest()


@dataclass(frozen=True)
class Choice:
    """How a run picks its frames from the log: the reader options (laser, scan_topic,
    odom_topic), the perturbations with the run's seed, ``--scans`` (a slice or None),
    ``--max-scans`` and ``--beams`` (None or an int)."""

    reader: dict[str, Any]
    perturb: PerturbConfig
    seed: int
    scans: slice | None = None
    max_scans: int | None = None
    beams: int | None = None

    def apply(self, frames: Iterable[Frame], n_log: int, what: str) -> Iterator[Frame]:
        """The chosen frames of a log of ``n_log`` frames, one at a time; ``ConfigError`` (before
        the first frame is given) when the choice selects none."""
        out: Iterator[Frame] = perturb_stream(frames, self.perturb, self.seed, n_log)
        n = n_log
        if self.perturb.skip_scans or self.perturb.range_jitter:
            n = n_log - self.perturb.skip_scans
        if self.scans is not None:
            out = slice_stream(out, self.scans, n, what)
        if self.max_scans is not None:
            out = itertools.islice(out, self.max_scans)
        return out if self.beams is None else subsample_stream(out, self.beams)


@dataclass
class LogSummary:
    """What a run needs of the log as a whole (as :class:`~slam2d.types.Log` has it, without
    the frames): its path, frame count, notes, skipped message types, odometry at the scan
    stamps and the camera (tabular logs and bags with cameras)."""

    path: str
    n_frames: int
    notes: list[str]
    unknown: dict[str, int]
    odometry: Trajectory
    camera_frames: list[CameraFrame] = field(default_factory=list)
    camera: CameraIntrinsics | None = None

    def __len__(self) -> int:
        return self.n_frames

    def odometry_trajectory(self) -> Trajectory:
        return self.odometry


class RunFrames:
    """The chosen frames of a log, read back from the first pass's :class:`FrameFile` on every
    iteration (see the module docstring). ``len`` is their number, :attr:`stamps` ``(K,)`` s
    their stamps, :attr:`digest` their :class:`FrameDigest`, :attr:`log` the :class:`LogSummary`."""

    def __init__(self, path: str | os.PathLike[str], choice: Choice) -> None:
        self.path = Path(path)
        self.choice = choice
        # a pipe can be read once: it is spooled to a temporary file, read by every pass
        self._spool = Spool(self.path) if Spool.needed(self.path) else None
        if self._spool is not None:
            weakref.finalize(self, self._spool.close)
        digest, stamps = FrameDigest(), array("d")
        self._kept = FrameFile()
        weakref.finalize(self, self._kept.close)
        with self._open() as stream:
            n_log = self._n_log(stream)
            for f in choice.apply(stream, n_log, str(self.path)):
                digest.update(f)
                stamps.append(f.stamp)
                self._kept.add(f)
            self._kept.finish()
            for _ in stream:  # the rest of the log: its notes, its odometry
                pass
            self.log = LogSummary(
                stream.path,
                n_log,
                stream.notes,
                stream.unknown,
                stream.odometry_trajectory(),
                stream.camera_frames,
                stream.camera,
            )
        self.n_log = n_log
        self.stamps: FloatArray = np.frombuffer(stamps, dtype=np.float64).copy()
        self.digest = digest.hexdigest()

    def _open(self, trajectory: bool = True) -> LogStream:
        return open_log(self.path, **self.choice.reader, trajectory=trajectory, spool=self._spool)

    def _n_log(self, stream: LogStream) -> int:
        if stream.count is not None:
            return stream.count
        with self._open() as again:
            return sum(1 for _ in again)

    def __len__(self) -> int:
        return int(self.stamps.shape[0])

    def __iter__(self) -> Iterator[Frame]:
        return self.iter_from(0)

    def iter_from(self, start: int) -> Iterator[Frame]:
        """The chosen frames from the ``start``-th on, as they are asked for (keeping nothing of
        the frames given): from the temporary file of the first pass, then, past its limit, from
        the log read again."""
        kept = len(self._kept)
        for i in range(start, kept):
            yield self._kept.frame(i)
        if not self._kept.full:
            return
        with self._open(trajectory=False) as stream:
            chosen = self.choice.apply(stream, self.n_log, str(self.path))
            yield from itertools.islice(chosen, max(start, kept), None)

    def head(self) -> HeadFrames:
        """The frames as a sequence that reads (and keeps) only as many as are looked at."""
        return HeadFrames(self)


class HeadFrames:
    """The head of :class:`RunFrames` for code that looks at the first frames again and again
    (a session's localization probes): frames are read once, as far as asked, and kept."""

    def __init__(self, frames: RunFrames) -> None:
        self._frames = frames
        self._source = iter(frames)
        self._kept: list[Frame] = []

    def __len__(self) -> int:
        return len(self._frames)

    def __getitem__(self, i: int) -> Frame:
        while len(self._kept) <= i:
            self._kept.append(next(self._source))
        return self._kept[i]

    def __iter__(self) -> Iterator[Frame]:
        for i in range(len(self)):
            yield self[i]
