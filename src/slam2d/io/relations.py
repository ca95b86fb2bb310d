"""Reader for SLAM-benchmark relations files (Kümmerle et al. 2009).

Each line ``t1 t2 x y z roll pitch yaw``: the reference pose of the robot at ``t2`` (s) expressed
in the robot frame at ``t1`` (metres, radians; z, roll and pitch are ignored).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from slam2d.errors import InputError
from slam2d.io.carmen import parse_numbers, read_text
from slam2d.types import FloatArray

_NAMES = ("t1", "t2", "x", "y", "z", "roll", "pitch", "yaw")


@dataclass(frozen=True, eq=False)
class Relations:
    """Reference relations: stamps ``t1``, ``t2`` ``(M,)`` s and ``delta`` ``(M, 3)`` = (x, y, yaw)."""

    t1: FloatArray
    t2: FloatArray
    delta: FloatArray

    def __len__(self) -> int:
        return int(self.t1.shape[0])


def read_relations(path: str | os.PathLike[str]) -> Relations:
    """Read a relations file; bad lines raise :class:`InputError` naming the line."""
    spath = str(path)
    rows: list[FloatArray] = []
    for lineno, raw in enumerate(read_text(Path(path)).splitlines(), start=1):
        tokens = raw.split()
        if not tokens or tokens[0].startswith("#"):
            continue
        if len(tokens) != 8:
            raise InputError(
                spath, f"expected 8 fields (t1 t2 x y z roll pitch yaw), got {len(tokens)}", line=lineno
            )
        vals = parse_numbers(spath, lineno, tokens, _NAMES)
        if not np.all(np.isfinite(vals)):
            raise InputError(spath, "non-finite value in relation", line=lineno)
        rows.append(vals)
    if not rows:
        raise InputError(spath, "empty relations file")
    a = np.array(rows)
    return Relations(t1=a[:, 0].copy(), t2=a[:, 1].copy(), delta=a[:, [2, 3, 7]].copy())
