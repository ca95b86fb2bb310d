"""CARMEN logs (plain text or gzip) read as a stream of frames, line by line.

Two passes over the file, neither holding more than a line and a small window of scans:

1. a *survey* keeps only per-file facts: how many lines of each message type there are, the
   ``PARAM`` values, the unknown message types and, per laser message type, whether its
   timestamps are missing, all equal or out of order (a running maximum). That is what the
   whole-file reader (:func:`slam2d.io.carmen.read_carmen`) decides from the whole file: which
   laser message to read (``front``/``rear`` preference over the whole log), the laser range
   and mounting from ``PARAM`` lines wherever they stand, message-order stamps;
2. the *stream* parses the chosen laser lines and the ``ODOM`` lines as they come; the
   odometry is filtered (repeated stamps, spikes) and interpolated at the scan stamps over a
   small window (:mod:`slam2d.sensors.stream_sync`): a scan waits for the first odometry sample
   after its stamp, or the end of the log.

Frames and notes are those of :func:`~slam2d.io.carmen.read_carmen`, bit for bit. Rare logs
that need a global re-sort fall back to the whole-file reader: laser lines of the chosen type
or ``ODOM`` lines out of time order, timestamps that do not parse or are not finite, and
laser lines with and without timestamps mixed (an error the whole-file reader reports).
"""

from __future__ import annotations

import gzip
import math
import os
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from slam2d.errors import InputError
from slam2d.io import carmen as c
from slam2d.io.source import Source, whole
from slam2d.sensors import sync
from slam2d.sensors.stream_sync import HeldPoses, OdometryWindow, Sample, TrackFilter
from slam2d.types import FloatArray, Frame, LaserScan

_EMBEDDED = ("FLASER", "RLASER", "ROBOTLASER1")
"""Laser messages that carry an odometry pose."""


def text_lines(path: str | os.PathLike[str]) -> Iterator[str]:
    """The lines of a CARMEN log (gunzipped when it starts with the gzip magic bytes), one at a
    time, split as ``str.splitlines`` splits the whole text (UTF-8, undecodable bytes replaced).

    Raises :class:`InputError` as :func:`slam2d.io.carmen.read_text` does."""
    p = Path(path)
    try:
        with p.open("rb") as fh:
            zipped = fh.read(2) == c.GZIP_MAGIC
        with gzip.open(p, "rb") if zipped else p.open("rb") as fh:
            for chunk in fh:
                yield from chunk.decode("utf-8", errors="replace").splitlines()
    except FileNotFoundError:
        raise InputError(p, "file not found") from None
    except (EOFError, zlib.error, gzip.BadGzipFile) as err:
        raise InputError(p, f"corrupt or truncated gzip: {err}") from None
    except OSError as err:
        raise InputError(p, f"cannot read file: {err.strerror or err}") from None


def message_lines(path: str | os.PathLike[str]) -> Iterator[tuple[int, str]]:
    """``(line number, stripped line)`` of the lines that hold a message (not blank, not ``#``)."""
    for lineno, raw in enumerate(text_lines(path), start=1):
        s = raw.strip()
        if s and not s.startswith("#"):
            yield lineno, s


@dataclass
class _Stamps:
    """What the survey learns about one message type's timestamps (``ipc_timestamp``)."""

    n: int = 0
    stamped: int = 0
    first: float | None = None
    all_equal: bool = True
    late: int = 0
    bad: bool = False  # a timestamp that does not parse or is not finite
    top: float = -math.inf

    def add(self, stamp: str | None) -> None:
        self.n += 1
        if stamp is None:
            return
        self.stamped += 1
        try:
            t = float(stamp)
        except ValueError:
            self.bad = True
            return
        if not math.isfinite(t):
            self.bad = True
            return
        if self.first is None:
            self.first = t
        self.all_equal = self.all_equal and t == self.first
        self.late += int(t < self.top)
        self.top = max(self.top, t)


def _stamp_token(tokens: list[str]) -> str | None:
    """The ``ipc_timestamp`` token of a laser or ODOM line (None for a FLASER/RLASER line
    without the timestamp triple; ``""`` where the line is too short to say)."""
    name = tokens[0]
    if name in ("FLASER", "RLASER"):
        try:
            n = int(tokens[1]) if len(tokens) >= 2 else -1
        except ValueError:
            return "?"
        if len(tokens) == n + 8:
            return None
    if name == "ODOM":
        return tokens[7] if len(tokens) == 10 else "?"
    return tokens[-3] if len(tokens) >= 4 else "?"


@dataclass
class Survey:
    """The per-file facts of a CARMEN log (pass 1): message counts, unknown types, ``PARAM``
    values with their lines, timestamp facts per laser message type and of ``ODOM``."""

    counts: dict[str, int] = field(default_factory=dict)
    unknown: dict[str, int] = field(default_factory=dict)
    params: dict[str, tuple[int, str]] = field(default_factory=dict)
    stamps: dict[str, _Stamps] = field(default_factory=dict)


def survey(spath: str, path: str | os.PathLike[str]) -> Survey:
    """Pass 1 over a CARMEN log; the errors of :func:`slam2d.io.carmen._group_lines`."""
    out = Survey()
    for lineno, s in message_lines(path):
        tokens = s.split()
        name = tokens[0]
        if name == "PARAM":
            c.add_param(spath, lineno, tokens, out.params)
        elif name in c.KNOWN_MESSAGES:
            out.counts[name] = out.counts.get(name, 0) + 1
            out.stamps.setdefault(name, _Stamps()).add(_stamp_token(tokens))
        else:
            out.unknown[name] = out.unknown.get(name, 0) + 1
    if not out.counts and not out.unknown and not out.params:
        raise InputError(spath, "empty file: no CARMEN messages")
    return out


@dataclass
class _Plan:
    """How pass 2 reads the log: the laser message, its mounting and range, the stamps
    (``synth``: message order from ``synth_from``), where odometry comes from."""

    chosen: str
    mount: FloatArray | None
    range_max: float
    synth: bool
    synth_from: float
    odom_lines: bool
    notes: list[str]


def _plan(spath: str, sv: Survey, laser: str) -> _Plan | None:
    """The plan of pass 2, or None when the log needs the whole-file reader."""
    chosen = c._choose_laser(spath, sv.counts, laser)  # type: ignore[arg-type]
    st, odom = sv.stamps[chosen], sv.stamps.get("ODOM")
    if st.bad or st.late or 0 < st.stamped < st.n:
        return None
    notes = [
        f"ignored {sv.counts[o]} {o} messages (reading {chosen})"
        for o in c.LASER_MESSAGES
        if o != chosen and o in sv.counts
    ]
    side = "rear" if chosen in ("RLASER", "RAWLASER2") else "front"
    offset, range_max = c._laser_params(spath, sv.params, side)
    mount = (
        None if chosen == "ROBOTLASER1" else np.array([offset or 0.0, 0.0, np.pi if side == "rear" else 0.0])
    )
    what = f"{chosen} lines"
    synth = st.stamped == 0 or (st.n >= 2 and st.all_equal)
    if synth:
        t0 = 0.0 if st.first is None else st.first
        notes.append(sync.message_order_note(st.n, what, None if st.stamped == 0 else t0))
        if chosen not in _EMBEDDED:
            raise InputError(
                spath,
                f"{what} have no usable timestamps and carry no odometry pose: "
                "ODOM lines cannot be matched to the scans without time",
            )
        if sv.counts.get("ODOM"):
            notes.append(
                f"ignored {sv.counts['ODOM']} ODOM lines (no usable laser timestamps to match them by): "
                f"odometry is the pose embedded in the {what}"
            )
        return _Plan(chosen, mount, range_max, True, t0, False, notes)
    if odom is not None and (odom.bad or odom.late):
        return None
    if odom is None and chosen not in _EMBEDDED:
        raise InputError(spath, f"no odometry: no ODOM messages and {chosen} lines carry no odometry pose")
    return _Plan(chosen, mount, range_max, False, 0.0, odom is not None, notes)


def _parse(spath: str, lineno: int, tokens: list[str], plan: _Plan) -> c._Record:
    """One laser line of the chosen type as a record with its laser mounting."""
    if plan.chosen in ("FLASER", "RLASER"):
        rec = c._parse_flaser(spath, lineno, tokens, plan.range_max)
    elif plan.chosen == "ROBOTLASER1":
        return c._parse_robotlaser(spath, lineno, tokens)
    else:
        rec = c._parse_rawlaser(spath, lineno, tokens)
    rec.mount = plan.mount
    return rec


def _frame(index: int, r: c._Record, pose: FloatArray) -> Frame:
    """The :class:`Frame` of a laser record, as :func:`slam2d.io.carmen._frames` makes it."""
    scan = LaserScan(
        stamp=r.stamp,
        ranges=r.ranges,
        angles=r.angles,
        range_min=c.RANGE_MIN,
        range_max=r.range_max,
        T_robot_laser=r.mount if r.mount is not None else np.zeros(3),
        intensities=r.intensities,
    )
    return Frame(index=index, scan=scan, odom=pose)


@dataclass
class _Sync:
    """Pass 2's odometry state: embedded poses re-timed, samples filtered, the scan window."""

    held: HeldPoses = field(default_factory=HeldPoses)
    track: TrackFilter = field(default_factory=TrackFilter)
    window: OdometryWindow[c._Record] = field(default_factory=OdometryWindow)

    def samples(self, samples: list[Sample]) -> list[tuple[c._Record, FloatArray]]:
        good = [g for s in samples for g in self.track.push(*s)]
        return self.window.add_samples(good)

    def finish(self) -> list[tuple[c._Record, FloatArray]]:
        out = self.samples(self.held.finish())
        out += self.window.add_samples(self.track.finish())
        return out + self.window.finish()

    def notes(self, embedded: bool) -> list[str]:
        return (self.held.notes() if embedded else []) + self.track.notes() + self.window.notes()


def _stream(spath: str, path: str | os.PathLike[str], plan: _Plan, sy: _Sync) -> Iterator[Frame]:
    """Pass 2: the frames of the chosen laser lines with odometry at their stamps."""
    index = 0
    n_laser = 0
    for lineno, s in message_lines(path):
        name = s.split(None, 1)[0]
        if name == plan.chosen:
            rec = _parse(spath, lineno, s.split(), plan)
            if plan.synth:
                rec.stamp = plan.synth_from + n_laser * sync.NOMINAL_PERIOD
            n_laser += 1
            ready = sy.window.add_scan(rec, rec.stamp)
            if not plan.odom_lines:
                assert rec.odom is not None
                ready += sy.samples(sy.held.push(rec.stamp, rec.odom))
        elif name == "ODOM" and plan.odom_lines:
            ready = sy.samples([c._parse_odom(spath, lineno, s.split())])
        else:
            continue
        for r, pose in ready:
            yield _frame(index, r, pose)
            index += 1
    for r, pose in sy.finish():
        yield _frame(index, r, pose)
        index += 1


def open_carmen(path: str | os.PathLike[str], laser: str = "front", keep_track: bool = False) -> Source:
    """A CARMEN log (plain or gzip) as a :class:`Source` of frames (see the module docstring);
    the same frames, odometry track (with ``keep_track``) and notes as
    :func:`slam2d.io.carmen.read_carmen`."""
    spath = str(path)
    sv = survey(spath, path)
    plan = _plan(spath, sv, laser)
    if plan is None:
        return whole(c.read_carmen(path, laser=laser))
    sy = _Sync(track=TrackFilter(keep=keep_track))
    embedded = not plan.odom_lines
    return Source(
        frames=_stream(spath, path, plan, sy),
        notes=lambda: plan.notes + sy.notes(embedded),
        unknown=sv.unknown,
        count=sv.counts[plan.chosen],
        odometry=sy.track.track if keep_track else lambda: None,
    )
