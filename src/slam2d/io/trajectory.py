"""TUM trajectory files: one pose per line, ``timestamp tx ty tz qx qy qz qw``.

Planar poses ``(x, y, theta)`` (metres, radians, robot base in the map/world frame) are written
with ``tz = 0`` and the yaw-only quaternion ``qx = qy = 0, qz = sin(theta/2), qw = cos(theta/2)``.
Reading accepts any quaternion and keeps its yaw, ``atan2(2(qw qz + qx qy), 1 - 2(qy² + qz²))``
(after normalisation); ``tz`` and roll/pitch are dropped.
"""

from __future__ import annotations

import io
import os
from pathlib import Path

import numpy as np

from slam2d.errors import InputError
from slam2d.geometry import wrap_angle
from slam2d.io.atomic import atomic_write_text
from slam2d.types import Trajectory

__all__ = ["read_tum", "tum_text", "write_tum"]

_HEADER = "# timestamp tx ty tz qx qy qz qw\n"


def tum_text(traj: Trajectory, header: bool = True) -> str:
    """The TUM text of ``traj``: stamps with 9 decimals (ns), other values with 17 significant digits.

    Both formats round-trip float64 exactly for stamps of the size of Unix times in seconds.
    """
    poses = np.asarray(traj.poses, dtype=np.float64).reshape(-1, 3)
    stamps = np.asarray(traj.stamps, dtype=np.float64).reshape(-1)
    if stamps.shape[0] != poses.shape[0]:
        raise ValueError(f"{stamps.shape[0]} stamps but {poses.shape[0]} poses")
    half = 0.5 * poses[:, 2]
    zeros = np.zeros_like(half)
    table = np.column_stack(
        [stamps, poses[:, 0], poses[:, 1], zeros, zeros, zeros, np.sin(half), np.cos(half)]
    )
    buf = io.StringIO()
    if header:
        buf.write(_HEADER)
    np.savetxt(buf, table, fmt=["%.9f"] + ["%.17g"] * 7, delimiter=" ")
    return buf.getvalue()


def write_tum(path: str | os.PathLike[str], traj: Trajectory) -> None:
    """Atomically write ``traj`` (world-frame robot poses) to ``path`` in TUM format with a ``#`` header."""
    atomic_write_text(Path(path), tum_text(traj))


def read_tum(path: str | os.PathLike[str]) -> Trajectory:
    """Read a TUM trajectory file into a planar :class:`Trajectory`.

    Blank lines and lines starting with ``#`` are skipped; values may be separated by whitespace
    or commas. Raises :class:`InputError` naming the (1-based) line for a line without exactly 8
    finite numbers, a zero quaternion, or a stamp not strictly greater than the previous one, and
    for a file with no poses.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(p, f"cannot read trajectory: {exc}") from exc
    line_nos: list[int] = []
    rows: list[list[float]] = []
    for n, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        tokens = line.replace(",", " ").split()
        if len(tokens) != 8:
            msg = f"expected 8 values 'timestamp tx ty tz qx qy qz qw', got {len(tokens)}"
            raise InputError(p, msg, line=n)
        try:
            values = [float(t) for t in tokens]
        except ValueError as exc:
            raise InputError(p, f"not a number: {exc}", line=n) from exc
        rows.append(values)
        line_nos.append(n)
    if not rows:
        raise InputError(p, "no poses in trajectory file")
    table = np.asarray(rows, dtype=np.float64)
    lines = np.asarray(line_nos)
    bad = ~np.all(np.isfinite(table), axis=1)
    if np.any(bad):
        raise InputError(p, "non-finite value", line=int(lines[bad][0]))
    q = table[:, 4:8]
    huge = np.abs(q).max(axis=1) > 1e3  # a rotation's quaternion is (near) unit length
    if np.any(huge):
        raise InputError(
            p, "the quaternion is not a rotation (a component beyond 1e3)", line=int(lines[huge][0])
        )
    norm = np.linalg.norm(q, axis=1)
    bad = norm < 1e-12
    if np.any(bad):
        raise InputError(p, "zero quaternion", line=int(lines[bad][0]))
    qx, qy, qz, qw = (q / norm[:, None]).T
    stamps = table[:, 0]
    step = np.diff(stamps)
    bad_step = np.flatnonzero(step <= 0.0)
    if bad_step.size:
        i = int(bad_step[0]) + 1
        raise InputError(
            p,
            f"timestamp {stamps[i]:.9f} is not after the previous one ({stamps[i - 1]:.9f})",
            line=int(lines[i]),
        )
    yaw = np.arctan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    poses = np.column_stack([table[:, 1], table[:, 2], wrap_angle(yaw)])
    return Trajectory(stamps.copy(), poses)
