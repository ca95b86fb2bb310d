"""The one report builder of a run: what was read, what the run did and how well it scored.

``slam2d run``, ``slam2d demo`` and the Python API (:mod:`slam2d.api`) all build report.json
with these functions, so a report has the same fields whichever way the run was started:

- :func:`source_report`: the log (path, reader options, scans, reader notes);
- :func:`score` / :func:`score_simulation`: the metrics against reference relations (Kümmerle
  et al. 2009), a ground-truth trajectory (ATE) or a simulated world, with raw odometry beside;
- :func:`outcome_report`: completion, processed scans, wall time, scans per second;
- :func:`checkpoint_report`: the report of a run still in progress;
- :func:`failed_report`: the report of a run whose outputs are kept after a later step failed.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from slam2d.types import FloatArray, Frame, Log, Trajectory

if TYPE_CHECKING:
    from slam2d.analysis.metrics import Relations
    from slam2d.io.selection import LogSummary
    from slam2d.maps.world import World
    from slam2d.pipeline import RunOutcome

__all__ = [
    "check_references",
    "checkpoint_report",
    "failed_report",
    "outcome_report",
    "score",
    "score_simulation",
    "source_report",
]


def source_report(
    log: Log | LogSummary,
    path: str | os.PathLike[str],
    reader: dict[str, Any] | None = None,
    demo: bool = False,
) -> dict[str, Any]:
    """The log part of report.json: ``log`` (as given), ``log_path`` (absolute), the reader
    options, the scans in the log, the reader's notes and the skipped message types."""
    p = Path(path)
    out: dict[str, Any] = {"log": str(p), "log_path": str(p.resolve())}
    if reader is not None:
        out["reader"] = reader
    out["scans_in_log"] = len(log)
    if demo:
        out["demo"] = True
    else:
        out["reader_notes"] = list(log.notes)
        out["unknown_messages"] = dict(log.unknown)
    return out


def checkpoint_report(source: dict[str, Any], processed: int) -> dict[str, Any]:
    """report.json of a run still in progress after ``processed`` frames (``status: running``)."""
    return {**source, "status": "running", "complete": False, "processed_scans": processed}


def outcome_report(outcome: RunOutcome, estimator: Any = None) -> dict[str, Any]:
    """Completion and timing of a finished run: ``status`` is ``complete``, ``interrupted``
    (``stop_signal`` names the signal) or ``failed`` (``error`` says why); ``phase_s`` the wall
    time (s) per phase of the pipeline (reading, updates, checkpoints, view_and_record,
    final_result) and, under ``estimator``, the estimator's own phases where it times them (the
    graph's tracking, local_registration, loop_closure, optimisation, polish, map_rendering)."""
    from slam2d.signals import signal_name

    out: dict[str, Any] = {
        "status": outcome.status,
        "complete": outcome.status == "complete",
        "interrupted": outcome.interrupted,
        "processed_scans": outcome.processed,
        "wall_time_s": outcome.wall_s,
        "scans_per_s": outcome.scans_per_s,
        "threads": outcome.threads,
    }
    phases: dict[str, Any] = dict(outcome.phase_s or {})
    own = getattr(estimator, "__dict__", {}).get("phase_s")
    if isinstance(own, dict) and own:
        phases["estimator"] = {str(k): float(v) for k, v in own.items()}
    if phases:
        out["phase_s"] = phases
    if outcome.interrupted:
        out["stop_signal"] = (
            signal_name(outcome.signum) if outcome.signum is not None else "KeyboardInterrupt"
        )
    if outcome.error is not None:
        out["error"] = str(outcome.error)
    return out


def failed_report(report: dict[str, Any], error: Exception) -> dict[str, Any]:
    """``report`` of a run whose outputs are kept although a later step failed (``error``)."""
    return {**report, "status": "failed", "complete": False, "error": str(error)}


def score(
    traj: Trajectory,
    odom: Trajectory,
    relations: Relations | None = None,
    truth: Trajectory | None = None,
) -> dict[str, Any]:
    """Metrics of ``traj`` (and of raw odometry ``odom``, the baseline) against reference
    relations (mean relations error, only relations inside the processed span, so that a run
    stopped early or started late is scored on what it did) and/or a ground-truth trajectory
    (SE(2)-aligned ATE)."""
    from slam2d.analysis.metrics import ate as ate_of
    from slam2d.analysis.metrics import relations_error

    m: dict[str, Any] = {}
    if relations is not None and len(traj):
        lo, hi = traj.stamps[0] - 1e-4, traj.stamps[-1] + 1e-4
        t1, t2 = relations.t1, relations.t2
        keep = (np.minimum(t1, t2) >= lo) & (np.maximum(t1, t2) <= hi)
        rel = type(relations)(t1[keep], t2[keep], relations.delta[keep])  # type: ignore[call-arg]
        if len(rel.t1):
            m["relations"] = relations_error(traj, rel).as_dict()
            m["relations_odometry"] = relations_error(odom, rel).as_dict()
    if truth is not None:
        m["ate"] = ate_of(traj, truth, align=True)
        m["ate_odometry"] = ate_of(odom, truth, align=True)
    return m


def score_simulation(
    traj: Trajectory, odom: Trajectory, truth: Trajectory, grid: Any, world: World
) -> dict[str, Any]:
    """Metrics of a run on a simulated world: unaligned ATE of the estimate and of odometry,
    their ratio, and the map error of ``grid`` (an occupancy grid) against the world's cells."""
    from slam2d.analysis.metrics import ate, map_error
    from slam2d.maps.grid import to_three_state

    est_ate = ate(traj, truth, align=False)
    odo_ate = ate(odom, truth, align=False)
    state = to_three_state(grid.probability_with_unknown())
    merr = map_error(state, grid.spec, world.occupied, world.spec, tolerance_cells=1)
    return {
        "ate": est_ate,
        "ate_odometry": odo_ate,
        "ate_ratio": est_ate["trans_rmse_m"] / odo_ate["trans_rmse_m"],
        "map_error": merr.as_dict(),
    }


def check_references(
    frames: Sequence[Frame] | FloatArray,
    relations: Relations | None,
    relations_path: str | os.PathLike[str] | None,
    truth: Trajectory | None,
    truth_path: str | os.PathLike[str] | None,
) -> None:
    """Before the first scan: reference relations must have at least one relation inside the
    frames' time span (``frames``: the frames, or their stamps ``(K,)`` s), and a truth
    trajectory a pose at every frame's stamp (within 0.1 ms); otherwise :class:`InputError`
    names the reference file."""
    from slam2d.errors import InputError

    stamps = frames if isinstance(frames, np.ndarray) else np.array([f.stamp for f in frames])
    if not len(stamps):
        return
    lo, hi = float(stamps.min()) - 1e-4, float(stamps.max()) + 1e-4
    if relations is not None:
        t1, t2 = np.asarray(relations.t1), np.asarray(relations.t2)
        inside = (np.minimum(t1, t2) >= lo) & (np.maximum(t1, t2) <= hi)
        if not inside.any():
            raise InputError(
                relations_path or "relations",
                f"no relation lies within the log's time span [{lo:.3f}, {hi:.3f}] s: "
                "not this log's relations?",
            )
    if truth is not None:
        if len(truth) == 0:
            raise InputError(truth_path or "truth", "the truth trajectory is empty")
        try:
            truth.at(stamps)
        except KeyError as exc:
            raise InputError(
                truth_path or "truth",
                f"has no pose for every scan of the log ({exc.args[0]}): not this log's truth?",
            ) from None
