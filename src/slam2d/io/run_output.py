"""The output folder of a run: map.png, map.pgm + map.yaml, trajectory.tum, config.yaml, report.json.

Every file is written atomically (temp file + rename), so a folder read at any moment, also
after an interrupted or crashed run, holds complete files of the last checkpoint.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from slam2d.config import SlamConfig, dump_config
from slam2d.estimator import SlamResult
from slam2d.io.atomic import atomic_write_text
from slam2d.io.maps import write_png, write_ros_map
from slam2d.io.report import versions, write_report
from slam2d.io.trajectory import write_tum

OUTPUT_FILES = ("map.png", "map.pgm", "map.yaml", "trajectory.tum", "config.yaml", "report.json")


def write_run(
    out_dir: str | os.PathLike[str], result: SlamResult, cfg: SlamConfig, report: dict[str, Any]
) -> Path:
    """Write the run folder ``out_dir`` (created if needed); returns its path.

    ``report`` is merged with the estimator statistics and the library versions into report.json.
    The trajectory holds the robot base pose at each processed scan's stamp.
    """
    d = Path(out_dir)
    d.mkdir(parents=True, exist_ok=True)
    grid = result.grid
    prob = grid.probability_with_unknown()
    write_tum(d / "trajectory.tum", result.trajectory)
    write_png(d / "map.png", prob, grid.spec, result.trajectory.poses[:, :2])
    write_ros_map(d / "map", prob, grid.spec)
    if result.tsdf is not None:  # maps.map_type: tsdf
        from slam2d.io.map_files import write_tsdf_files

        write_tsdf_files(d, result.tsdf)
    atomic_write_text(d / "config.yaml", dump_config(cfg))
    full = {**report, "estimator_stats": result.stats, "versions": versions()}
    write_report(d / "report.json", full)
    return d
