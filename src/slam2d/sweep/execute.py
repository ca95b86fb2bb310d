"""One task of a sweep, run through the code path of ``slam2d run`` (its planning and execution
functions, quietly), into ``OUT/runs/<task>/``; returns the task's row of results.csv.

The run folder holds exactly what ``slam2d run`` writes for the same options; the row adds the
scores of its report.json, the wall time, the peak memory of the task and the worker that ran it.
A file ``OUT/.hold/<key>`` makes the task wait before it starts, until the file is removed (for
tests and debugging: a worker can be killed at a known point).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import time
from pathlib import Path
from typing import Any

from slam2d.errors import Slam2dError
from slam2d.sweep.tasks import Task

__all__ = ["RUNS", "run_task", "task_row"]

RUNS = "runs"
"""The folder of OUT that holds one run folder per task."""


def _reset_peak_rss() -> None:
    """Reset this process's peak resident size (Linux: ``clear_refs`` 5), so it measures one task."""
    try:
        Path("/proc/self/clear_refs").write_text("5")
    except OSError:
        pass


def _peak_rss_mb() -> float:
    """This process's peak resident size in MB (VmHWM; else ``getrusage``)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _hold(out_root: Path, task: Task) -> None:
    """Wait while ``OUT/.hold/<key>`` exists."""
    flag = out_root / ".hold" / task.key
    while flag.exists():
        time.sleep(0.05)


def _note_attempt(out_root: Path, task: Task, worker: str) -> None:
    """Record this attempt (pid, worker) in ``OUT/.attempts/<key>`` (one line each)."""
    d = out_root / ".attempts"
    d.mkdir(parents=True, exist_ok=True)
    with open(d / task.key, "a", encoding="utf-8") as f:
        f.write(f"{os.getpid()} {worker}\n")


def _worker_id() -> str:
    """The Ray node id of this worker, else the host name."""
    try:
        import ray

        if ray.is_initialized():
            return str(ray.get_runtime_context().get_node_id())
    except ImportError:
        pass
    return socket.gethostname()


def run_task(task: Task, out_root: str | Path) -> dict[str, Any]:
    """Run ``task`` into ``OUT/runs/<task.run_name>`` and return its row (status ``ok`` or
    ``failed`` with the one-line message ``slam2d run`` would print)."""
    out_root = Path(out_root)
    run_dir = out_root / RUNS / task.run_name
    worker = _worker_id()
    _note_attempt(out_root, task, worker)
    _hold(out_root, task)
    if run_dir.exists():  # a killed attempt's leftovers
        shutil.rmtree(run_dir)
    import slam2d.cli  # noqa: F401  (imported before the clock starts)

    _reset_peak_rss()
    t0 = time.perf_counter()
    error = _run_like_cli(task, run_dir)
    wall = time.perf_counter() - t0
    return task_row(task, run_dir, error, wall, _peak_rss_mb(), worker)


def _run_like_cli(task: Task, run_dir: Path) -> str | None:
    """``slam2d run`` of the task's options (its own planning and execution functions) with its
    console output off; the one-line error it would print, or None."""
    import typer

    from slam2d import cli

    reader = {"laser": task.selection.get("laser", "front"), "scan_topic": None, "odom_topic": None}
    selection = {
        "reader": reader,
        "scans": task.selection.get("scans"),
        "max_scans": task.selection.get("max_scans"),
        "beams": None,
    }
    refs = (Path(task.relations) if task.relations else None, Path(task.truth) if task.truth else None)
    quiet = cli.console.quiet, cli.out.quiet
    cli.console.quiet = cli.out.quiet = True
    handlers = _signal_handlers()
    try:
        plan = cli._plan_run(
            Path(task.log),
            str(run_dir),
            (None, list(task.sets), task.estimator),
            selection,
            (False, None, None),
            refs,
        )
        cli._execute_run(plan, False)
    except typer.Exit as exc:
        return _report_error(run_dir) or f"slam2d run exited with {exc.exit_code}"
    except Slam2dError as exc:
        return str(exc)
    except OSError as exc:
        return f"{exc.filename or ''}: {exc.strerror or exc}".lstrip(": ")
    finally:
        cli.console.quiet, cli.out.quiet = quiet
        _restore_signal_handlers(handlers)
    return None


def _signal_handlers() -> dict[int, Any]:
    """The stop signals' handlers of this worker (main thread only; else none)."""
    import threading

    from slam2d import signals

    if threading.current_thread() is not threading.main_thread():
        return {}
    return {s: signal.getsignal(s) for s in signals.STOP_SIGNALS}


def _restore_signal_handlers(handlers: dict[int, Any]) -> None:
    """Undo what the run did to the stop signals (``slam2d run`` ignores them once its outputs
    are final, as its process exits; a worker goes on to its next task)."""
    from slam2d import signals

    signals.restore(handlers)


def _report(run_dir: Path) -> dict[str, Any]:
    try:
        loaded: dict[str, Any] = json.loads((run_dir / "report.json").read_text(encoding="utf-8"))
        return loaded
    except (OSError, ValueError):
        return {}


def _report_error(run_dir: Path) -> str | None:
    rep = _report(run_dir)
    err = rep.get("error")
    if isinstance(err, dict):
        return str(err.get("message") or err)
    if err:
        return str(err)
    status = rep.get("status")
    return f"run {status}" if status and status != "complete" else None


def task_row(
    task: Task, run_dir: Path, error: str | None, wall: float, peak_mb: float, worker: str
) -> dict[str, Any]:
    """The task's row of results.csv, scores from its run folder's report.json."""
    rep = _report(run_dir)
    m = rep.get("metrics") or {}
    rel, ate = m.get("relations") or {}, m.get("ate") or {}
    return {
        "key": task.key,
        "log": task.label,
        "estimator": task.estimator,
        "seed": task.seed,
        "perturbation": task.perturbation,
        "params": dict(task.params),
        "status": "ok" if error is None else "failed",
        "trans_mean_m": rel.get("trans_mean_m"),
        "rot_mean_deg": rel.get("rot_mean_deg"),
        "ate_rmse_m": ate.get("trans_rmse_m"),
        "processed_scans": rep.get("processed_scans"),
        "wall_s": round(wall, 3),
        "peak_rss_mb": round(peak_mb, 1),
        "run_dir": str(Path(RUNS) / task.run_name),
        "worker": worker,
        "error": error or "",
    }
