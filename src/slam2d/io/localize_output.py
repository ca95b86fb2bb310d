"""``slam2d localize``'s files: the map it reads (a run folder or a ROS ``map_server`` YAML) and
the output folder it writes (trajectory.tum, map.png with the trajectory, config.yaml,
report.json), every file atomically. The input map files are only read."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from slam2d.config import SlamConfig, dump_config
from slam2d.errors import InputError
from slam2d.io.atomic import atomic_write_text
from slam2d.io.maps import read_ros_map, write_png
from slam2d.io.report import versions, write_report
from slam2d.io.trajectory import write_tum
from slam2d.maps.grid import GridSpec
from slam2d.types import Trajectory

__all__ = ["LOCALIZE_FILES", "read_localize_map", "write_localization"]

LOCALIZE_FILES = ("trajectory.tum", "map.png", "config.yaml", "report.json")


def read_localize_map(path: str | os.PathLike[str]) -> tuple[NDArray[np.int8], GridSpec, dict[str, Any]]:
    """The three-state map ``[iy, ix]`` (-1 unknown, 0 free, 1 occupied), its GridSpec and a
    description (``map``: the YAML read, ``kind``: ``run`` or ``ros_map``) of ``path``: a slam2d
    run folder (its map.yaml) or a ROS ``map_server`` YAML. A folder without map.yaml, a map
    without occupied or without free cells raise :class:`InputError`."""
    p = Path(path)
    if p.is_dir():
        yml = p / "map.yaml"
        if not yml.is_file():
            raise InputError(p, "no map.yaml in this folder: --map takes a slam2d run folder or a map YAML")
        kind = "run"
    elif p.exists():
        yml, kind = p, "ros_map"
    else:
        raise InputError(p, "no such map (a slam2d run folder or a ROS map_server YAML)")
    state, spec = read_ros_map(yml)
    if not (state == 1).any():
        raise InputError(yml, "the map has no occupied cell to localize against")
    if not (state == 0).any():
        raise InputError(yml, "the map has no free cell to place the robot in")
    return state, spec, {"map": str(yml), "map_path": str(yml.resolve()), "kind": kind}


def write_localization(
    out_dir: str | os.PathLike[str],
    trajectory: Trajectory,
    state: NDArray[np.int8],
    spec: GridSpec,
    cfg: SlamConfig,
    report: dict[str, Any],
) -> Path:
    """Write ``out_dir``: trajectory.tum (one pose per processed scan), map.png (the map read,
    with the trajectory in red), config.yaml and report.json (``report`` plus the versions;
    written first with ``status: writing`` and again last)."""
    d = Path(out_dir)
    d.mkdir(parents=True, exist_ok=True)
    full = {**report, "versions": versions()}
    write_report(d / "report.json", {**full, "status": "writing", "status_after_writing": full.get("status")})
    write_tum(d / "trajectory.tum", trajectory)
    write_png(d / "map.png", state, spec, trajectory.poses[:, :2])
    atomic_write_text(d / "config.yaml", dump_config(cfg))
    write_report(d / "report.json", full)
    return d
