"""The output folder of a run: map.png, map.pgm + map.yaml, trajectory.tum, config.yaml, report.json.

Every file is written atomically (temp file + rename), so a folder read at any moment, also
after an interrupted or crashed run, holds complete files of the last checkpoint.
:func:`write_run` writes a folder, :func:`read_run` reads one back (for ``slam2d remap`` and
anything else that continues from a run).
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from slam2d.config import SlamConfig, dump_config, load_config
from slam2d.errors import InputError
from slam2d.estimator import SlamResult
from slam2d.io.atomic import atomic_write_text
from slam2d.io.maps import write_png, write_ros_map
from slam2d.io.report import versions, write_report
from slam2d.io.trajectory import read_tum, write_tum
from slam2d.types import Trajectory

OUTPUT_FILES = ("map.png", "map.pgm", "map.yaml", "trajectory.tum", "config.yaml", "report.json")


def write_run(
    out_dir: str | os.PathLike[str], result: SlamResult, cfg: SlamConfig, report: dict[str, Any]
) -> Path:
    """Write the run folder ``out_dir`` (created if needed); returns its path.

    ``report`` is merged with the estimator statistics and the library versions into report.json.
    The trajectory holds the robot base pose at each processed scan's stamp. report.json is
    written first with ``status: writing`` and again last, so a folder whose writing was cut
    short (a SIGKILL) says so; temporary files left by such a cut are removed first. The time
    (s) the map and trajectory files took goes into report.json's ``phase_s.map_writing``.
    """
    d = Path(out_dir)
    d.mkdir(parents=True, exist_ok=True)
    remove_stale_temporaries(d)
    full = {**report, "estimator_stats": result.stats, "versions": versions()}
    status = full.get("status")
    write_report(d / "report.json", {**full, "status": "writing", "status_after_writing": status})
    t0 = time.perf_counter()
    grid = result.grid
    prob = grid.probability_with_unknown()
    write_tum(d / "trajectory.tum", result.trajectory)
    write_png(d / "map.png", prob, grid.spec, result.trajectory.poses[:, :2])
    write_ros_map(d / "map", prob, grid.spec)
    if result.tsdf is not None:  # maps.map_type: tsdf
        from slam2d.io.map_files import write_tsdf_files

        write_tsdf_files(d, result.tsdf)
    atomic_write_text(d / "config.yaml", dump_config(cfg))
    full["phase_s"] = {**(full.get("phase_s") or {}), "map_writing": time.perf_counter() - t0}
    write_report(d / "report.json", full)
    return d


def remove_stale_temporaries(out_dir: Path) -> int:
    """Remove the temporary files (``.NAME.XXXX.tmp.EXT``) an interrupted atomic write left in
    ``out_dir``; returns how many."""
    n = 0
    for tmp in out_dir.glob(".*.tmp*"):
        if tmp.is_file():
            try:
                tmp.unlink()
                n += 1
            except OSError:
                pass
    return n


def check_out_dir(out_dir: str | os.PathLike[str]) -> Path:
    """The output folder, made and proven writable before any work: an empty name, an existing
    file, a path under a file or a folder that cannot be written raise :class:`InputError`."""
    if str(out_dir).strip() == "":
        raise InputError("--out", "the output folder name is empty")
    d = Path(out_dir)
    if d.exists() and not d.is_dir():
        raise InputError(d, "the output folder is an existing file")
    for parent in d.parents:
        if parent.exists() and not parent.is_dir():
            raise InputError(d, f"the output folder is inside a file ({parent})")
    try:
        d.mkdir(parents=True, exist_ok=True)
        atomic_write_text(d / ".slam2d-write-test", "ok\n")
        (d / ".slam2d-write-test").unlink()
    except OSError as exc:
        raise InputError(d, f"the output folder is not writable: {exc.strerror or exc}") from None
    return d


@dataclass(frozen=True, eq=False)
class RunFolder:
    """A run folder read back by :func:`read_run`.

    Attributes:
        path: the folder.
        trajectory: the robot base poses at the processed scans (map frame).
        config: the run's full configuration (config.yaml, then any overrides).
        report: report.json (empty when the folder has none).
        log_path: the log the run read (report.json's ``log_path``, older runs ``log``), or None.
        reader: the reader options of that run (``laser``, ``scan_topic``, ``odom_topic``).
    """

    path: Path
    trajectory: Trajectory
    config: SlamConfig
    report: dict[str, Any] = field(default_factory=dict)
    log_path: Path | None = None
    reader: dict[str, Any] = field(default_factory=dict)

    def read_log_again(self, log: str | os.PathLike[str] | None = None) -> Any:
        """The run's log (``log`` overrides the recorded path) read with the run's reader options."""
        from slam2d.io.logs import read_log

        p = Path(log) if log is not None else self.log_path
        if p is None:
            raise InputError(self.path / "report.json", "names no log; pass --log PATH")
        if not p.exists():
            raise InputError(p, "the run's log is not there (moved or deleted?); pass --log PATH")
        r = self.reader
        laser = str(r.get("laser") or "front")
        return read_log(p, scan_topic=r.get("scan_topic"), odom_topic=r.get("odom_topic"), laser=laser)


def read_run(run_dir: str | os.PathLike[str], overrides: list[str] | tuple[str, ...] = ()) -> RunFolder:
    """Read the run folder ``run_dir`` written by :func:`write_run`; ``overrides`` (``key=value``)
    apply on top of its config.yaml. Raises :class:`InputError` naming the missing or
    unreadable file."""
    d = Path(run_dir)
    if not d.is_dir():
        raise InputError(d, "no such run folder")
    for name in ("trajectory.tum", "config.yaml"):
        if not (d / name).is_file():
            raise InputError(d / name, "missing: not the output folder of a slam2d run")
    cfg = load_config(d / "config.yaml", list(overrides))
    report: dict[str, Any] = {}
    rep = d / "report.json"
    if rep.is_file():
        try:
            loaded = json.loads(rep.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise InputError(rep, f"not readable JSON: {exc}") from None
        if isinstance(loaded, dict):
            report = loaded
    reader = report.get("reader")
    reader = reader if isinstance(reader, dict) else {}
    return RunFolder(d, read_tum(d / "trajectory.tum"), cfg, report, _log_path(d, report), reader)


def _log_path(run_dir: Path, report: dict[str, Any]) -> Path | None:
    for key in ("log_path", "log"):
        v = report.get(key)
        if isinstance(v, str) and v:
            p = Path(v)
            if not p.is_absolute() and not p.exists() and (run_dir / p).exists():
                p = run_dir / p
            return p
    return None
