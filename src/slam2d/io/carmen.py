"""CARMEN log reader and writer (plain text or gzip).

Supported messages: ``FLASER``/``RLASER`` (old format), ``RAWLASER1``-``4``, ``ROBOTLASER1``,
``ODOM`` and ``PARAM``; ``#`` comments and blank lines are skipped, other message types are
counted in :attr:`Log.unknown`. Stamps are the ``ipc_timestamp`` field in seconds. Ranges are in
metres in the laser frame; poses ``(x, y, theta)`` in metres/radians, odometry ``T_odom_robot``.

CARMEN has no minimum-range field: every scan read here gets ``range_min = RANGE_MIN`` (0.01 m).
``FLASER``/``RLASER`` beams are spread evenly over 180° (``-pi/2 .. +pi/2``) with range_max 80 m
unless ``PARAM`` lines say otherwise. No-returns may be coded as a range ``>= range_max``, 0
(below ``range_min``), ``nan`` or ``inf``: all stay in ``ranges`` and are masked by
:meth:`LaserScan.valid`. A laser line whose beam count does not match its tokens is refused
naming the line.

Timestamps: a ``FLASER``/``RLASER`` line may lack the ``ipc_timestamp hostname logger_timestamp``
triple. When no laser line has a timestamp, or all have the same one (zero, say), the laser lines
are taken in message order with synthesised stamps (:func:`slam2d.sensors.sync.stamps_in_message_order`,
noted); their odometry must then be the pose embedded in the laser lines (``ODOM`` lines are
ignored, noted), and a log whose odometry is only in ``ODOM`` lines is refused, since without time
the two streams cannot be matched.
"""

from __future__ import annotations

import gzip
import itertools
import math
import os
import zlib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from slam2d import geometry
from slam2d.errors import InputError
from slam2d.io.atomic import atomic_path, atomic_write_bytes
from slam2d.sensors import sync
from slam2d.types import FloatArray, Frame, LaserScan, Log, OdometryTrack

RANGE_MIN = 0.01
MAX_OFFSET_M = 100.0
"""A PARAM laser offset beyond this (m) is refused as corrupt."""

DEFAULT_RANGE_MAX = 80.0
GZIP_MAGIC = b"\x1f\x8b"
LASER_MESSAGES = ("FLASER", "RLASER", "ROBOTLASER1", "RAWLASER1", "RAWLASER2", "RAWLASER3", "RAWLASER4")
KNOWN_MESSAGES = (*LASER_MESSAGES, "ODOM", "PARAM")
_PREFERENCE = {
    "front": ("FLASER", "ROBOTLASER1", "RAWLASER1"),
    "rear": ("RLASER", "RAWLASER2"),
}
_RANGE_MAX_PARAMS = {
    "front": ("laser_front_laser_max_range", "laser_front_laser_max", "robot_front_laser_max"),
    "rear": ("laser_rear_laser_max_range", "laser_rear_laser_max", "robot_rear_laser_max"),
}


def parse_numbers(path: object, line: int, tokens: Sequence[str], names: Sequence[str] | str) -> FloatArray:
    """Parse ``tokens`` as float64; on failure raise :class:`InputError` naming the bad field.

    ``names`` gives one field name per token, or a single name used as ``name[i]``.
    NaN/inf spellings are accepted (they are numbers, masked later).
    """
    try:
        return np.array(tokens, dtype=np.float64)
    except ValueError:
        for i, tok in enumerate(tokens):
            try:
                float(tok)
            except ValueError:
                name = names[i] if not isinstance(names, str) else f"{names}[{i}]"
                raise InputError(path, f"non-numeric field {name}: {tok!r}", line=line) from None
        raise


def _parse_int(path: object, line: int, tok: str, name: str) -> int:
    try:
        value = int(tok)
    except ValueError:
        raise InputError(path, f"non-numeric field {name}: {tok!r}", line=line) from None
    if value < 0:
        raise InputError(path, f"negative {name}: {value}", line=line)
    return value


def read_text(path: str | os.PathLike[str]) -> str:
    """File contents as text, transparently gunzipped when it starts with the gzip magic bytes."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except FileNotFoundError:
        raise InputError(p, "file not found") from None
    except OSError as err:
        raise InputError(p, f"cannot read file: {err.strerror or err}") from None
    if data[:2] == GZIP_MAGIC:
        try:
            data = gzip.decompress(data)
        except (OSError, EOFError, zlib.error) as err:
            raise InputError(p, f"corrupt or truncated gzip: {err}") from None
    return data.decode("utf-8", errors="replace")


@dataclass
class _Record:
    """One parsed laser line."""

    line: int
    stamp: float
    ranges: FloatArray
    angles: FloatArray
    range_max: float
    mount: FloatArray | None
    odom: FloatArray | None
    intensities: FloatArray | None
    stamped: bool = True


def add_param(spath: str, lineno: int, tokens: list[str], params: dict[str, tuple[int, str]]) -> None:
    """Keep a PARAM line's ``name value`` in ``params`` (with its line); a truncated one is refused."""
    if len(tokens) < 3:
        raise InputError(spath, f"truncated PARAM line: expected 6 fields, got {len(tokens)}", line=lineno)
    params[tokens[1]] = (lineno, tokens[2])


def _check_len(path: object, line: int, name: str, tokens: list[str], need: int) -> None:
    if len(tokens) < need:
        raise InputError(path, f"truncated {name} line: expected {need} fields, got {len(tokens)}", line=line)
    if len(tokens) > need:
        raise InputError(
            path,
            f"beam count mismatch in {name}: counts imply {need} fields, line has {len(tokens)}",
            line=line,
        )


def _parse_flaser(path: object, line: int, tokens: list[str], range_max: float) -> _Record:
    """``FLASER n r1..rn x y theta odom_x odom_y odom_theta ipc_timestamp hostname logger_timestamp``."""
    name = tokens[0]
    if len(tokens) < 2:
        raise InputError(path, f"truncated {name} line: missing num_readings", line=line)
    n = _parse_int(path, line, tokens[1], "num_readings")
    stamped = len(tokens) != n + 8  # n + 8 fields: the poses without the timestamp triple
    _check_len(path, line, name, tokens, n + 11 if stamped else n + 8)
    ranges = parse_numbers(path, line, tokens[2 : 2 + n], "range")
    tail_names = ("x", "y", "theta", "odom_x", "odom_y", "odom_theta", "ipc_timestamp")
    k = 7 if stamped else 6
    tail = parse_numbers(path, line, tokens[2 + n : 2 + n + k], tail_names[:k])
    angles = np.linspace(-np.pi / 2, np.pi / 2, n) if n > 1 else np.zeros(n)
    stamp = float(tail[6]) if stamped else float("nan")
    return _Record(line, stamp, ranges, angles, range_max, None, tail[3:6].copy(), None, stamped)


def _parse_raw_common(path: object, line: int, tokens: list[str]) -> tuple[_Record, int]:
    """Shared head of RAWLASERn/ROBOTLASER1; returns the record and the index after remissions."""
    name = tokens[0]
    if len(tokens) < 9:
        raise InputError(
            path, f"truncated {name} line: expected at least 9 fields, got {len(tokens)}", line=line
        )
    head_names = (
        "laser_type",
        "start_angle",
        "field_of_view",
        "angular_resolution",
        "maximum_range",
        "accuracy",
        "remission_mode",
    )
    head = parse_numbers(path, line, tokens[1:8], head_names)
    n = _parse_int(path, line, tokens[8], "num_readings")
    if len(tokens) < 10 + n:
        raise InputError(
            path, f"truncated {name} line: expected more than {9 + n} fields, got {len(tokens)}", line=line
        )
    ranges = parse_numbers(path, line, tokens[9 : 9 + n], "range")
    try:
        int(tokens[9 + n])
    except ValueError:
        raise InputError(
            path,
            f"beam count mismatch in {name}: num_readings {n} is followed by {tokens[9 + n]!r} "
            "where num_remissions (an integer) belongs",
            line=line,
        ) from None
    m = _parse_int(path, line, tokens[9 + n], "num_remissions")
    start, fov, res = float(head[1]), float(head[2]), float(head[3])
    for value, field in ((start, "start_angle"), (fov, "field_of_view"), (res, "angular_resolution")):
        if not (math.isfinite(value) and abs(value) <= 4 * math.pi):
            raise InputError(path, f"{name}: {field} {value!r} is not an angle in radians", line=line)
    if not (math.isfinite(float(head[4])) and float(head[4]) > 0):
        raise InputError(path, f"{name}: maximum_range {float(head[4])!r} is not a positive range", line=line)
    if n > 1:
        steps = fov / res if res > 0 else -1.0
        if not (res > 0 and abs(steps - round(steps)) < 1e-3 and n - 1 <= round(steps) <= n):
            raise InputError(
                path,
                f"beam count mismatch in {name}: num_readings {n} does not fit field_of_view {fov!r} / "
                f"angular_resolution {res!r}",
                line=line,
            )
    if m not in (0, n):
        raise InputError(
            path, f"beam count mismatch in {name}: num_remissions {m} != num_readings {n}", line=line
        )
    if len(tokens) < 10 + n + m:
        raise InputError(
            path,
            f"truncated {name} line: expected more than {9 + n + m} fields, got {len(tokens)}",
            line=line,
        )
    rem = parse_numbers(path, line, tokens[10 + n : 10 + n + m], "remission") if m else None
    angles = start + np.arange(n, dtype=np.float64) * res
    rec = _Record(line, 0.0, ranges, angles, float(head[4]), None, None, rem)
    return rec, 10 + n + m


def _parse_rawlaser(path: object, line: int, tokens: list[str]) -> _Record:
    rec, k = _parse_raw_common(path, line, tokens)
    _check_len(path, line, tokens[0], tokens, k + 3)
    rec.stamp = float(parse_numbers(path, line, tokens[k : k + 1], ("ipc_timestamp",))[0])
    return rec


def _parse_robotlaser(path: object, line: int, tokens: list[str]) -> _Record:
    rec, k = _parse_raw_common(path, line, tokens)
    _check_len(path, line, tokens[0], tokens, k + 14)
    names = (
        "laser_pose_x",
        "laser_pose_y",
        "laser_pose_theta",
        "robot_pose_x",
        "robot_pose_y",
        "robot_pose_theta",
        "laser_tv",
        "laser_rv",
        "forward_safety_dist",
        "side_safty_dist",
        "turn_axis",
        "ipc_timestamp",
    )
    vals = parse_numbers(path, line, tokens[k : k + 12], names)
    rec.odom = vals[3:6].copy()
    rec.mount = geometry.between(vals[3:6], vals[0:3])
    offset = float(np.hypot(rec.mount[0], rec.mount[1]))
    if not (np.all(np.isfinite(rec.mount)) and offset <= MAX_OFFSET_M):
        raise InputError(
            path,
            f"{tokens[0]}: the laser pose is {offset:.3g} m from the robot pose (more than "
            f"{MAX_OFFSET_M:g} m is no laser mounting)",
            line=line,
        )
    rec.stamp = float(vals[11])
    return rec


def _parse_odom(path: object, line: int, tokens: list[str]) -> tuple[float, FloatArray]:
    """``ODOM x y theta tv rv accel ipc_timestamp hostname logger_timestamp`` -> (stamp, pose)."""
    if len(tokens) < 10:
        raise InputError(path, f"truncated ODOM line: expected 10 fields, got {len(tokens)}", line=line)
    if len(tokens) > 10:
        raise InputError(path, f"ODOM line has {len(tokens)} fields, expected 10", line=line)
    vals = parse_numbers(path, line, tokens[1:8], ("x", "y", "theta", "tv", "rv", "accel", "ipc_timestamp"))
    return float(vals[6]), vals[0:3].copy()


def _param_float(
    path: object, params: dict[str, tuple[int, str]], name: str, lo: float = -math.inf, hi: float = math.inf
) -> float | None:
    """The ``PARAM name`` value (None when absent); a value outside ``[lo, hi]`` or not finite is
    an :class:`InputError` naming the PARAM line."""
    if name not in params:
        return None
    line, value = params[name]
    v = float(parse_numbers(path, line, [value], (name,))[0])
    if not (math.isfinite(v) and lo <= v <= hi):
        raise InputError(
            path, f"PARAM {name} {value!r} is not plausible (expected {lo:g} .. {hi:g})", line=line
        )
    return v


def _group_lines(
    spath: str, text: str
) -> tuple[dict[str, list[tuple[int, list[str]]]], dict[str, int], dict[str, tuple[int, str]]]:
    """Sort the lines of a CARMEN log by message type.

    Returns ``(groups, unknown, params)``: the ``(line, tokens)`` of each known message type, the
    count of each unknown type and each ``PARAM`` value with its line. Comments and blank lines
    are skipped; a file without any message is refused.
    """
    groups: dict[str, list[tuple[int, list[str]]]] = {}
    unknown: dict[str, int] = {}
    params: dict[str, tuple[int, str]] = {}
    any_content = False
    for lineno, raw in enumerate(text.splitlines(), start=1):
        s = raw.strip()
        if not s or s.startswith("#"):
            continue
        any_content = True
        tokens = s.split()
        name = tokens[0]
        if name == "PARAM":
            add_param(spath, lineno, tokens, params)
        elif name in KNOWN_MESSAGES:
            groups.setdefault(name, []).append((lineno, tokens))
        else:
            unknown[name] = unknown.get(name, 0) + 1
    if not any_content:
        raise InputError(spath, "empty file: no CARMEN messages")
    return groups, unknown, params


def _laser_params(spath: str, params: dict[str, tuple[int, str]], side: str) -> tuple[float | None, float]:
    """``(x offset, range_max)`` of the ``side`` laser from the ``PARAM`` lines (offset None and
    :data:`DEFAULT_RANGE_MAX` when absent)."""
    offset = _param_float(spath, params, f"robot_{side}laser_offset", -MAX_OFFSET_M, MAX_OFFSET_M)
    range_max = DEFAULT_RANGE_MAX
    for pname in _RANGE_MAX_PARAMS[side]:
        v = _param_float(spath, params, pname, 1e-3, 1e4)
        if v is not None:
            range_max = v
            break
    return offset, range_max


def _parse_laser_lines(
    spath: str, lines: list[tuple[int, list[str]]], chosen: str, params: dict[str, tuple[int, str]]
) -> list[_Record]:
    """Parse the ``chosen`` laser message's lines into records with their laser mounting."""
    side = "rear" if chosen in ("RLASER", "RAWLASER2") else "front"
    offset, range_max = _laser_params(spath, params, side)
    if chosen in ("FLASER", "RLASER"):
        recs = [_parse_flaser(spath, ln, tk, range_max) for ln, tk in lines]
        mount = np.array([offset or 0.0, 0.0, np.pi if chosen == "RLASER" else 0.0])
        for r in recs:
            r.mount = mount
    elif chosen == "ROBOTLASER1":
        recs = [_parse_robotlaser(spath, ln, tk) for ln, tk in lines]
    else:
        recs = [_parse_rawlaser(spath, ln, tk) for ln, tk in lines]
        mount = np.array([offset or 0.0, 0.0, np.pi if side == "rear" else 0.0])
        for r in recs:
            r.mount = mount
    return recs


def _order_in_time(
    spath: str,
    recs: list[_Record],
    chosen: str,
    groups: dict[str, list[tuple[int, list[str]]]],
    notes: list[str],
) -> tuple[list[_Record], FloatArray]:
    """Records and their stamps in time order, or in message order with synthesised stamps when
    the laser lines have no usable timestamps (then ``ODOM`` lines are dropped from ``groups``)."""
    stamps, time_note = sync.stamps_in_message_order(
        [r.stamp for r in recs], [r.stamped for r in recs], spath, f"{chosen} lines", [r.line for r in recs]
    )
    if time_note is None:
        order, note = sync.check_monotonic(stamps, spath, f"{chosen} lines")
        if note:
            notes.append(note)
        recs = [recs[i] for i in order]
        stamps = stamps[order]
    else:
        notes.append(time_note)
        for r, st in zip(recs, stamps, strict=True):
            r.stamp = float(st)
        if recs[0].odom is None:
            raise InputError(
                spath,
                f"{chosen} lines have no usable timestamps and carry no odometry pose: "
                "ODOM lines cannot be matched to the scans without time",
            )
        if "ODOM" in groups:
            notes.append(
                f"ignored {len(groups['ODOM'])} ODOM lines (no usable laser timestamps to match them by): "
                f"odometry is the pose embedded in the {chosen} lines"
            )
            del groups["ODOM"]
    return recs, stamps


def _odometry(
    spath: str,
    groups: dict[str, list[tuple[int, list[str]]]],
    recs: list[_Record],
    stamps: FloatArray,
    chosen: str,
    notes: list[str],
) -> tuple[OdometryTrack, FloatArray]:
    """Odometry track (from ``ODOM`` lines, else the laser lines' embedded poses) and its poses at
    the scan ``stamps``."""
    track: OdometryTrack
    if "ODOM" in groups:
        od = [_parse_odom(spath, ln, tk) for ln, tk in groups["ODOM"]]
        track = sync.make_track([o[0] for o in od], np.array([o[1] for o in od]), spath, notes)
        poses = sync.poses_at(track, stamps, notes)
    elif recs[0].odom is not None:
        embedded = np.array([r.odom for r in recs]).reshape(-1, 3)
        t_new, p_new = sync.drop_held_samples(stamps, embedded, spath, notes)
        track = sync.make_track(t_new, p_new, spath, notes)
        poses = sync.poses_at(track, stamps, notes)
    else:
        raise InputError(spath, f"no odometry: no ODOM messages and {chosen} lines carry no odometry pose")
    return track, poses


def _frames(recs: list[_Record], poses: FloatArray) -> list[Frame]:
    """One :class:`Frame` per laser record, with its odometry pose."""
    frames = []
    for i, r in enumerate(recs):
        scan = LaserScan(
            stamp=r.stamp,
            ranges=r.ranges,
            angles=r.angles,
            range_min=RANGE_MIN,
            range_max=r.range_max,
            T_robot_laser=r.mount if r.mount is not None else np.zeros(3),
            intensities=r.intensities,
        )
        frames.append(Frame(index=i, scan=scan, odom=poses[i]))
    return frames


def read_carmen(path: str | os.PathLike[str], laser: str = "front") -> Log:
    """Read a CARMEN log (plain or gzip) into a :class:`Log`.

    ``laser`` is ``"front"`` (first present of FLASER, ROBOTLASER1, RAWLASER1), ``"rear"`` (RLASER,
    RAWLASER2) or an explicit message name. Odometry comes from ODOM lines (interpolated at the
    scan stamps) or else from the pose embedded in FLASER/RLASER (``odom_*``) or ROBOTLASER1
    (``robot_pose``) lines. Laser lines out of time order are re-sorted (noted in the log).
    """
    spath = str(path)
    groups, unknown, params = _group_lines(spath, read_text(path))
    chosen = _choose_laser(spath, groups, laser)
    notes: list[str] = []
    for other in LASER_MESSAGES:
        if other != chosen and other in groups:
            notes.append(f"ignored {len(groups[other])} {other} messages (reading {chosen})")
    recs = _parse_laser_lines(spath, groups[chosen], chosen, params)
    recs, stamps = _order_in_time(spath, recs, chosen, groups, notes)
    track, poses = _odometry(spath, groups, recs, stamps, chosen, notes)
    return Log(path=spath, frames=_frames(recs, poses), odometry=track, unknown=unknown, notes=notes)


def _choose_laser(path: str, groups: dict[str, list[tuple[int, list[str]]]], laser: str) -> str:
    present = [m for m in LASER_MESSAGES if m in groups]
    if not present:
        raise InputError(path, "no laser messages (FLASER/RLASER/RAWLASER1-4/ROBOTLASER1) in file")
    if laser.upper() in LASER_MESSAGES:
        wanted: tuple[str, ...] = (laser.upper(),)
    elif laser in _PREFERENCE:
        wanted = _PREFERENCE[laser]
    else:
        raise InputError(path, f"unknown laser {laser!r}: use 'front', 'rear' or a message name")
    for m in wanted:
        if m in groups:
            return m
    raise InputError(
        path, f"no {'/'.join(wanted)} messages for laser {laser!r}; present: {', '.join(present)}"
    )


def _fmt(values: FloatArray) -> str:
    return " ".join(repr(v) for v in np.asarray(values, dtype=np.float64).tolist())


def write_carmen(
    path: str | os.PathLike[str],
    frames: Sequence[Frame],
    odometry: OdometryTrack | None = None,
    header: Sequence[str] = (),
) -> None:
    """Write frames as a CARMEN log of ROBOTLASER1 lines (gzip if ``path`` ends in ``.gz``).

    Floats are written with ``repr`` so ranges, stamps and odometry read back bit-for-bit;
    angles are stored as ``start_angle`` + ``angular_resolution`` and read back as
    ``start + i * res`` (equal to the originals within 1e-12 rad), so each scan's angles must
    be evenly spaced (else ``ValueError``). ``robot_pose`` is ``frame.odom``; ``laser_pose`` is
    ``compose(odom, T_robot_laser)``. A ``PARAM robot_frontlaser_offset`` line is written when all
    scans share one pure-x mounting offset. ``range_min`` and ``time_offsets`` are not stored.
    The file is written atomically (temporary file in the same directory, then ``os.replace``).
    """
    p = Path(path)
    head = [f"# {h}" for h in header]
    mounts = np.array([f.scan.T_robot_laser for f in frames]).reshape(-1, 3)
    if len(frames) and np.all(mounts == mounts[0]) and mounts[0, 1] == 0.0 and mounts[0, 2] == 0.0:
        st = repr(float(frames[0].stamp))
        head.append(f"PARAM robot_frontlaser_offset {float(mounts[0, 0])!r} {st} slam2d {st}")
    # (stamp, kind, index): odometry readings (kind 0) before scans (kind 1) of the same stamp; the
    # lines themselves are made one at a time while writing (a long log's text is never held whole)
    timed: list[tuple[float, int, int]] = []
    if odometry is not None:
        timed.extend((float(odometry.stamps[k]), 0, k) for k in range(len(odometry)))
    timed.extend((f.stamp, 1, k) for k, f in enumerate(frames))
    timed.sort(key=lambda x: (x[0], x[1]))

    def line(kind: int, k: int) -> str:
        if kind == 1:
            return _robotlaser_line(frames[k])
        assert odometry is not None
        st = repr(float(odometry.stamps[k]))
        return f"ODOM {_fmt(odometry.poses[k])} 0.0 0.0 0.0 {st} slam2d {st}"

    lines = itertools.chain(head, (line(kind, k) for _, kind, k in timed))
    if p.suffix == ".gz":
        data = ("\n".join(lines) + "\n").encode("utf-8")
        atomic_write_bytes(p, gzip.compress(data, mtime=0))
        return
    with atomic_path(p) as tmp, open(tmp, "w", encoding="utf-8", newline="") as f:
        empty = True
        for text in lines:
            f.write(text + "\n")
            empty = False
        if empty:  # as "\n".join([]) + "\n"
            f.write("\n")


def _robotlaser_line(f: Frame) -> str:
    s = f.scan
    n = len(s)
    a = np.asarray(s.angles, dtype=np.float64)
    start = float(a[0]) if n else 0.0
    fov = float(a[-1] - a[0]) if n > 1 else 0.0
    res = fov / (n - 1) if n > 1 else 0.0
    if n > 1:
        rebuilt = start + np.arange(n) * res
        if res <= 0 or np.max(np.abs(rebuilt - a)) > 1e-12:
            raise ValueError(f"frame {f.index}: scan angles are not evenly spaced; cannot write CARMEN")
    rem = s.intensities if s.intensities is not None and len(s.intensities) == n else None
    rem_part = f"{n} {_fmt(rem)}" if rem is not None else "0"
    laser_pose = geometry.compose(f.odom, s.T_robot_laser)
    st = repr(float(s.stamp))
    parts = [
        "ROBOTLASER1 0",
        repr(start),
        repr(fov),
        repr(res),
        repr(float(s.range_max)),
        "0.0 0",
        str(n),
        _fmt(s.ranges),
        rem_part,
        _fmt(laser_pose),
        _fmt(f.odom),
        "0.0 0.0 0.0 0.0 0.0",
        st,
        "slam2d",
        st,
    ]
    return " ".join(p for p in parts if p != "")
