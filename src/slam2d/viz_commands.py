"""What ``slam2d run`` shows and records while it maps (``--view``, ``--record``), what it leaves
to look at afterwards (report.html), and the commands ``slam2d report`` and ``slam2d compare``.

cli.py only wires these in: :func:`open_watch` before the run, the :class:`RunWatch` as the
pipeline's per-frame callback, :func:`finish_watch` and :func:`write_visuals` at the end.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

__all__ = [
    "RunWatch",
    "clear_visuals",
    "compare_cmd",
    "finish_watch",
    "open_watch",
    "report_cmd",
    "write_visuals",
]


def _say(line: str) -> None:
    typer.echo(f"note: {line}", err=True)


class RunWatch:
    """The live view and/or the MCAP recording of one run; the pipeline calls it after every
    frame as ``watch(n, frame, estimate)``."""

    def __init__(self, view: bool, record: Path | None) -> None:
        from slam2d.io.mcap_record import check_record_target

        self.want_view = view
        self.record = check_record_target(record) if record is not None else None
        self.view: Any = None
        self.recorder: Any = None
        self.estimator: Any = None

    def attach(self, estimator: Any, cfg: Any) -> None:
        """Open the window and the recording for ``estimator`` (just before the first scan)."""
        self.estimator = estimator
        if self.want_view:
            from slam2d.live_view import open_view

            self.view = open_view(_say)
        if self.record is not None:
            from slam2d.io.mcap_record import McapRecorder

            self.recorder = McapRecorder(
                self.record,
                graph=callable(getattr(estimator, "graph_view", None)),
                grid=cfg.grid,
                laser=cfg.laser,
            )

    def _graph(self) -> dict[str, Any] | None:
        fn = getattr(self.estimator, "graph_view", None)
        return fn() if callable(fn) else None

    def __call__(self, n: int, frame: Any, est: Any) -> None:
        rec = self.recorder
        if rec is not None:
            rec.frame(frame, est.pose)
            if rec.due(frame.stamp):
                rec.live_state(frame.stamp, self._graph())
        if self.view is not None:
            self.view.update(frame, est, self.estimator)

    def finish(self, result: Any) -> dict[str, Any]:
        """Close the window and the recording (its final map, path and graph from ``result``);
        returns report.json's ``view`` / ``recording`` fields."""
        out: dict[str, Any] = {}
        if self.view is not None:
            out["view"] = self.view.close()
            self.view = None
        if self.recorder is not None:
            out["recording"] = self.recorder.close(result, self._graph() if result is not None else None)
            self.recorder = None
        return out


def open_watch(view: bool, record: Path | None) -> RunWatch | None:
    """The run's watch, or None without ``--view`` and ``--record``; a bad ``--record`` path is a
    one-line :class:`~slam2d.errors.InputError` before any work."""
    return RunWatch(view, record) if view or record is not None else None


def finish_watch(watch: RunWatch | None, result: Any, report: dict[str, Any]) -> None:
    """At the end of the run: close the watch and put what it did into ``report``."""
    if watch is not None:
        report.update(watch.finish(result))


def write_visuals(out_dir: Path, data: Any, estimator: Any) -> None:
    """odometry.tum, graph.json and report.html into the finished run folder; a failure is one
    note line (the run's outputs are already complete)."""
    from slam2d.report_html import write_run_visuals

    try:
        odo = data.odometry_trajectory() if data is not None else None
        write_run_visuals(out_dir, odo, estimator)
    except Exception as exc:  # the run's own outputs are complete: a failed page is a note
        _say(f"report.html not written: {' '.join(str(exc).split())}")


def clear_visuals(out_dir: Path) -> None:
    """Before a run: remove report.html, odometry.tum and graph.json of an earlier run in
    ``out_dir`` (they are written at the end; a run killed outright must not leave old ones)."""
    from slam2d.report_html import GRAPH_FILE, ODOMETRY_FILE, REPORT_FILE

    for name in (REPORT_FILE, ODOMETRY_FILE, GRAPH_FILE):
        (out_dir / name).unlink(missing_ok=True)


def report_cmd(
    run_dir: Annotated[Path, typer.Argument(help="a run folder (made by 'slam2d run')")],
    out_file: Annotated[
        Path | None, typer.Option("--out", "-o", help="where the page goes (default: RUN_DIR/report.html)")
    ] = None,
) -> None:
    """(Re)build report.html of a run folder: map and trajectory (odometry, loop closures), the
    error against the run's reference over time, time per phase, reader notes, config and command."""
    from slam2d.report_html import build_report

    path = build_report(run_dir, out_file)
    typer.echo(f"wrote {path}")


def compare_cmd(
    run_dirs: Annotated[list[Path], typer.Argument(help="run folders of the same log")],
    out_file: Annotated[Path, typer.Option("--out", "-o", help="the comparison page")] = Path("compare.html"),
) -> None:
    """Compare several runs of one log in one page: their trajectories on the first run's map, their
    errors against the reference over time and as histograms, and their metrics and times."""
    from slam2d.compare import compare_runs

    path, warnings = compare_runs(run_dirs, out_file)
    for w in warnings:
        _say(w)
    typer.echo(f"wrote {path}")
