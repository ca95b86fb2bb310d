"""``slam2d remap``: rebuild a run's map from its trajectory with another map method.

A run folder (see :mod:`slam2d.io.run_output`) holds ``trajectory.tum``, ``config.yaml`` and
``report.json``, whose ``log_path`` (absolute; older runs: ``log``) and ``reader`` options name the
log. The log is read again, its scans are matched to the trajectory's stamps (within 0.1 ms), the
keyframes (``maps.keyframe_distance`` / ``keyframe_angle_deg``) are placed at their poses and
the map is built (:func:`slam2d.maps.rebuild.build_map`) and written as ``map_<method>.png``,
``.pgm``, ``.yaml`` and ``.json`` (build stats; for a simulated run also the error against the
truth world).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from slam2d import geometry
from slam2d.errors import ConfigError, InputError

__all__ = ["remap_run"]


def _against_world(world_path: Path, built: Any, used: list[Any], poses: Any) -> dict[str, Any]:
    """The rebuilt map's error against a simulated world (and, for a TSDF, the agreement of its
    surface with the world's walls in the cells the scans saw)."""
    from slam2d.analysis.metrics import map_error
    from slam2d.io.world_files import load_world

    w = load_world(world_path)
    s = built.spec
    out: dict[str, Any] = {"world": str(world_path)}
    out["map_error"] = map_error(built.state, s, w.occupied, w.spec, tolerance_cells=1).as_dict()
    if built.tsdf is not None:
        from slam2d.analysis.surfaces import surface_agreement
        from slam2d.sim.lidar import mark_visible

        seen = np.zeros(w.spec.shape, dtype=bool)
        for f, pose in zip(used, poses, strict=True):
            lp = geometry.compose(pose, f.scan.T_robot_laser)
            mark_visible(w.occupied, w.spec, lp[None, :], f.scan.angles, f.scan.range_max, seen)
        out["surface"] = surface_agreement(built.tsdf.surface_points(), w.occupied, w.spec, seen).as_dict()
    return out


def remap_run(
    run_dir: str | os.PathLike[str],
    method: str,
    log: str | os.PathLike[str] | None = None,
    out_dir: str | os.PathLike[str] | None = None,
    world: str | os.PathLike[str] | None = None,
    overrides: list[str] | tuple[str, ...] = (),
) -> dict[str, Any]:
    """Rebuild the map of the run in ``run_dir`` with ``method``; returns the summary (also written
    to ``map_<method>.json``). Raises :class:`InputError` / :class:`ConfigError` on bad input."""
    from slam2d.io.map_files import write_built_map
    from slam2d.io.report import write_report
    from slam2d.io.run_output import read_run
    from slam2d.maps.rebuild import METHODS, build_map, frames_on_trajectory
    from slam2d.maps.world_scans import keyframes, world_scans

    if method not in METHODS:
        raise ConfigError("method", f"'{method}' is not one of {', '.join(METHODS)}")
    run = read_run(run_dir, list(overrides))
    if not (run.path / "report.json").is_file() and log is None:
        raise InputError(run.path / "report.json", "missing, so the run's log is unknown; pass --log PATH")
    data = run.read_log_again(log)
    log_path = Path(log) if log is not None else run.log_path
    rd, cfg, report, traj = run.path, run.config, run.report, run.trajectory
    traj_path = rd / "trajectory.tum"
    frames, poses = frames_on_trajectory(data.frames, traj.stamps, traj.poses)
    if not frames:
        raise InputError(log_path, f"no scan's stamp matches {traj_path.name}: not the log of this run?")
    m = cfg.maps
    keep = keyframes(poses, m.keyframe_distance, float(np.deg2rad(m.keyframe_angle_deg)))
    used = [frames[i] for i in keep]
    scans = world_scans(used, poses[keep], cfg.laser)
    built = build_map(method, scans, cfg)
    od = Path(out_dir) if out_dir is not None else rd
    files = write_built_map(od, built, poses[:, :2])
    s = built.spec
    summary: dict[str, Any] = {
        "method": method,
        "run_dir": str(rd),
        "log": str(log_path),
        "out_dir": str(od),
        "scans_on_trajectory": len(frames),
        "scans_used": len(used),
        "seconds": built.seconds,
        "grid": {
            "resolution": s.resolution,
            "origin": [s.origin_x, s.origin_y],
            "width": s.width,
            "height": s.height,
        },
        "stats": built.stats,
        "files": [str(f) for f in files],
    }
    world_path = Path(world) if world is not None else None
    if world_path is None and report.get("demo") and (rd / "sim" / "world.npz").is_file():
        world_path = rd / "sim" / "world.npz"
    if world_path is not None:
        summary.update(_against_world(world_path, built, used, poses[keep]))
    write_report(od / f"map_{method}.json", summary)
    return summary
