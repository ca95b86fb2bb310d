"""Command-line interface: ``slam2d demo | run | simulate | evaluate | register | remap | config``.

Every :class:`slam2d.errors.Slam2dError` (and file-system error) becomes a one-line message on
stderr with exit code 2; Ctrl-C during a run keeps what was done and exits with 130.
"""

from __future__ import annotations

import functools
import shlex
import signal
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, TypeVar

import numpy as np
import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from slam2d import signals
from slam2d.config import SlamConfig, dump_config, load_config
from slam2d.errors import ConfigError, InputError, Slam2dError
from slam2d.estimators import estimator_help
from slam2d.sweep.commands import register as register_sweep_commands
from slam2d.viz_commands import compare_cmd, report_cmd

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    help="2D laser SLAM: particle-filter SLAM on CARMEN logs, ROS bags and simulated worlds.\n\n"
    "Every parameter has a default that works on any log; print them with 'slam2d config' and "
    "change any with --set section.key=value (e.g. --set pf.n_particles=100) or --config FILE.",
)
console = Console(stderr=True, soft_wrap=True)
out = Console()

F = TypeVar("F", bound=Callable[..., Any])

CHECKPOINT_SHARE = 0.05
"""At most this share of a run's wall time goes to checkpoints (their spacing grows with their cost)."""

SetOpt = Annotated[
    list[str] | None,
    typer.Option("--set", "-s", help="override a config value: section.key=value (repeatable)"),
]
ConfigOpt = Annotated[Path | None, typer.Option("--config", "-c", help="YAML config file (may be partial)")]
RelationsOpt = Annotated[
    Path | None, typer.Option(help="reference relations to score the trajectory against")
]
TruthOpt = Annotated[Path | None, typer.Option(help="ground-truth trajectory (TUM) to score against")]
ScanTopicOpt = Annotated[str | None, typer.Option(help="ROS bag: LaserScan topic (default: detected)")]
OdomTopicOpt = Annotated[str | None, typer.Option(help="ROS bag: Odometry topic (default: detected)")]
LaserOpt = Annotated[str, typer.Option(help="CARMEN: front or rear laser")]
ScansOpt = Annotated[
    str | None,
    typer.Option(help="only these scans of the log, by index in Python slice syntax: A:B, :B, A:"),
]


def _clean_errors(fn: F) -> F:
    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except Slam2dError as exc:
            typer.echo(f"error: {exc}", err=True)
            raise typer.Exit(2) from None
        except OSError as exc:
            where = f" {exc.filename}" if exc.filename else ""
            typer.echo(f"error:{where}: {exc.strerror or exc}", err=True)
            raise typer.Exit(2) from None
        except MemoryError:
            typer.echo("error: out of memory", err=True)
            raise typer.Exit(2) from None
        except KeyboardInterrupt as exc:
            signum = getattr(exc, "signum", int(signal.SIGINT))
            typer.echo(f"interrupted ({signals.signal_name(signum)})", err=True)
            raise typer.Exit(signals.exit_code(signum)) from None

    return wrapper  # type: ignore[return-value]


def _config(config: Path | None, sets: list[str] | None, extra: list[str] | None = None) -> SlamConfig:
    return load_config(config, [*(extra or []), *(sets or [])])


class _Progress:
    """A rich progress bar showing scans per second."""

    def __init__(self, total: int, label: str) -> None:
        self.total = total
        self.progress = Progress(
            TextColumn("[bold]{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("{task.fields[rate]:>7.1f} scans/s"),
            TimeElapsedColumn(),
            console=console,
            transient=False,
        )
        self.task = self.progress.add_task(label, total=total, rate=0.0)
        self.t0 = time.perf_counter()

    def __enter__(self) -> _Progress:
        self.progress.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.progress.stop()

    def __call__(self, n: int, _est: object) -> None:
        if n % 10 == 0 or n == self.total:
            dt = time.perf_counter() - self.t0
            self.progress.update(self.task, completed=n, rate=n / dt if dt > 0 else 0.0)


class _StateSaver:
    """Writes ``out_dir/state.npz`` for a run over ``frames`` of the log ``log`` chosen by
    ``selection`` (``extra``: more run fields, such as the sessions of a continued map):
    ``saver(estimator, consumed, status)``."""

    def __init__(
        self,
        out_dir: Path,
        cfg: SlamConfig,
        log: Path,
        frames: list[Any],
        selection: dict[str, Any],
        extra: dict[str, Any] | None = None,
    ) -> None:
        self.out_dir, self.cfg, self.log, self.frames, self.selection = out_dir, cfg, log, frames, selection
        self.extra = extra or {}
        self.failed: str | None = None

    def __call__(self, estimator: Any, consumed: int, status: str) -> None:
        """Save the state; an estimator the state format cannot hold (one made outside slam2d)
        is noted once and the run goes on without a state file."""
        from slam2d.io.state import StateError
        from slam2d.resume import save_state

        if self.failed is not None:
            return
        args = (self.cfg, self.log, self.frames, consumed, self.selection, status, self.extra)
        try:
            save_state(self.out_dir, estimator, *args)
        except StateError as exc:
            self.failed = str(exc)
            console.print(f"[yellow]note:[/yellow] no state saved: {exc}", highlight=False)


def _run_frames(
    cfg: SlamConfig,
    frames: list[Any],
    out_dir: Path,
    report: dict[str, Any],
    label: str,
    saver: _StateSaver | None = None,
    estimator: Any = None,
    start: int = 0,
    shape: Callable[[Any], Any] | None = None,
    watch: Any = None,
) -> Any:
    """Run the configured estimator (or the resumed ``estimator``, from frame ``start``) with
    progress and checkpoints (after 1 s, then every 30 s or 20 times the last one's cost; with
    ``saver`` also the estimator's state) into ``out_dir``. An estimator error before any scan
    is kept is raised; one later ends the run with what was done (``outcome.error``). Returns the
    outcome and the estimator."""
    from slam2d.io.run_output import write_run
    from slam2d.pipeline import make_estimator, run_estimator
    from slam2d.reporting import checkpoint_report

    est = estimator if estimator is not None else make_estimator(cfg)
    if watch is not None:
        watch.attach(est, cfg)

    def checkpoint(result: Any, n: int) -> None:
        if saver is not None:
            saver(est, start + n, "running")
        result = shape(result) if shape is not None else result
        write_run(out_dir, result, cfg, checkpoint_report(report, start + n))

    with _Progress(len(frames), label) as prog:
        prog(start, None)
        outcome = run_estimator(
            est,
            frames.iter_from(start) if hasattr(frames, "iter_from") else frames[start:],
            on_progress=lambda n, e: prog(start + n, e),
            on_checkpoint=checkpoint,
            checkpoint_s=30.0,
            first_checkpoint_s=1.0,
            checkpoint_share=CHECKPOINT_SHARE,
            keep_on_error=True,
            on_frame=watch,
        )
    if outcome.result is None:
        assert outcome.error is not None
        raise outcome.error
    return outcome, est


def _finish(outcome: Any, out_dir: Path) -> None:
    """Exit as the run ended: 2 after an error (its one line), 128 + signal when stopped."""
    out.print(f"outputs in {out_dir}")
    if outcome.error is not None:
        typer.echo(f"error: {outcome.error} (outputs hold the scans processed before it)", err=True)
        raise typer.Exit(2)
    if outcome.interrupted:
        signum = outcome.signum if outcome.signum is not None else int(signal.SIGINT)
        name = signals.signal_name(signum)
        console.print(f"[yellow]interrupted ({name}):[/yellow] outputs hold the scans processed so far")
        raise typer.Exit(signals.exit_code(signum))


def _print_table(title: str, rows: list[tuple[str, str]]) -> None:
    t = Table(title=title, show_header=False)
    t.add_column("metric")
    t.add_column("value", justify="right")
    for k, v in rows:
        t.add_row(k, v)
    out.print(t)


@app.command("config")
@_clean_errors
def config_cmd(config: ConfigOpt = None, set_: SetOpt = None) -> None:
    """Print the full configuration (defaults, then --config FILE, then --set overrides) as YAML."""
    cfg = _config(config, set_)
    sys.stdout.write(dump_config(cfg))


@app.command()
@_clean_errors
def simulate(
    out_dir: Annotated[Path, typer.Option("--out", "-o", help="output folder")] = Path("sim"),
    config: ConfigOpt = None,
    set_: SetOpt = None,
    fmt: Annotated[
        str,
        typer.Option(
            "--format",
            help="carmen: log.clf; rosbag: log.bag (ROS 1, needed for sim.laser_upside_down); "
            "tabular: log.npz with encoders, gyro, lidar and camera (fusion_sim.*)",
        ),
    ] = "carmen",
) -> None:
    """Simulate a world (sim.world), write log.clf (CARMEN), truth.tum, world.npz and world.png
    (--format rosbag: log.bag instead of log.clf; --format tabular: log.npz with encoders, gyro,
    lidar and camera frames)."""
    from slam2d.sim.simulate import simulate as run_sim
    from slam2d.sim.simulate import write_simulation

    cfg = _config(config, set_)
    if fmt == "tabular":
        from slam2d.sim.multisensor import simulate_multisensor, write_multisensor

        ms = simulate_multisensor(cfg)
        paths = write_multisensor(ms, out_dir, cfg)
        out.print(f"simulated {ms.log.lidar_t.shape[0]} scans (multi-sensor) -> {paths['log']}")
        return
    if fmt not in ("carmen", "rosbag"):
        raise typer.BadParameter(f"--format must be carmen, rosbag or tabular, not {fmt!r}")
    res = run_sim(cfg.sim)
    paths = write_simulation(res, out_dir, log_format=fmt)
    out.print(f"simulated {len(res.frames)} scans in the {cfg.sim.world} world -> {paths['log'].parent}")


@app.command()
@_clean_errors
def run(
    log: Annotated[
        Path,
        typer.Argument(
            help="CARMEN log (.clf/.log/.gz), ROS bag (.bag/.db3/.mcap), rover .dat, "
            "tabular .npz or CSV folder"
        ),
    ],
    out_arg: Annotated[str, typer.Option("--out", "-o", help="output folder")] = "out",
    config: ConfigOpt = None,
    set_: SetOpt = None,
    estimator: Annotated[
        str | None,
        typer.Option(help=estimator_help()),
    ] = None,
    relations: RelationsOpt = None,
    truth: TruthOpt = None,
    scan_topic: ScanTopicOpt = None,
    odom_topic: OdomTopicOpt = None,
    laser: LaserOpt = "front",
    max_scans: Annotated[int | None, typer.Option(min=1, help="stop after this many scans")] = None,
    scans: ScansOpt = None,
    texture: Annotated[
        bool, typer.Option(help="also write texture.png from the log's RGB-D or stereo frames (texture.*)")
    ] = False,
    beams: Annotated[
        int | None,
        typer.Option(min=1, help="use only this many evenly spread beams of each scan (sparse sensing)"),
    ] = None,
    resume: Annotated[
        bool,
        typer.Option(
            help="continue the stopped run in --out from its saved state (state.npz), with its "
            "configuration and scan selection"
        ),
    ] = False,
    continue_: Annotated[
        Path | None,
        typer.Option(
            "--continue",
            help="extend the map of this run folder with LOG as a new session (graph estimator): "
            "LOG is placed in the old map by global localization, then mapped into the same graph",
        ),
    ] = None,
    initial_pose: Annotated[
        str | None,
        typer.Option(help="with --continue: where LOG's first scan lies in the old map, x,y,yaw (m, m, rad)"),
    ] = None,
    view: Annotated[
        bool, typer.Option(help="show the map, trajectory and scan in a window while mapping")
    ] = False,
    record: Annotated[
        Path | None,
        typer.Option(help="write a ROS 2 MCAP recording of the run (scans, odometry, tf, map, path)"),
    ] = None,
) -> None:
    """Run SLAM on a log and write map.png, map.pgm/yaml, trajectory.tum, config.yaml, report.json,
    report.html and state.npz (the estimator's state, to resume or continue from)."""
    from slam2d.viz_commands import open_watch

    watch = open_watch(view, record)
    reader = {"laser": laser, "scan_topic": scan_topic, "odom_topic": odom_topic}
    selection: dict[str, Any] = {"reader": reader, "scans": scans, "max_scans": max_scans, "beams": beams}
    plan = _plan_run(
        log,
        out_arg,
        (config, set_, estimator),
        selection,
        (resume, continue_, initial_pose),
        (relations, truth),
    )
    if texture and not plan.data.camera_frames:
        raise InputError(str(log), "no camera frames in the log: --texture needs RGB-D or stereo images")
    _execute_run(plan, texture, watch)


@dataclass
class _RunPlan:
    """A run's inputs, checked before the first scan: the log, its chosen frames, the settings,
    the estimator to start from (a resumed or continued one, or None) and the frame to start at."""

    log: Path
    out_dir: Path
    cfg: SlamConfig
    selection: dict[str, Any]
    data: Any
    frames: Any  # a RunFrames: read from the log as the estimator asks for them
    references: tuple[Any, Any]
    estimator: Any = None
    start: int = 0
    report: dict[str, Any] = field(default_factory=dict)
    state_extra: dict[str, Any] = field(default_factory=dict)
    shape: Callable[[Any], Any] | None = None  # applied to every result before it is written


def _plan_run(
    log: Path,
    out_arg: str,
    settings: tuple[Path | None, list[str] | None, str | None],
    selection: dict[str, Any],
    mode: tuple[bool, Path | None, str | None],
    references: tuple[Path | None, Path | None],
) -> _RunPlan:
    """Everything ``slam2d run`` checks before its first scan (the out folder, the settings, a
    saved state to resume or continue, the log, the references)."""
    from slam2d.io.run_output import check_out_dir
    from slam2d.reporting import check_references, source_report
    from slam2d.threads import choose_threads

    choose_threads()  # a bad SLAM2D_THREADS fails here, before any work
    config, sets, estimator = settings
    resume, continued, initial_pose = mode
    if resume and continued is not None:
        raise ConfigError(
            "--continue", "cannot be combined with --resume (resume the continued run's own folder)"
        )
    out_dir = check_out_dir(out_arg)
    saved = None
    if resume:
        saved, cfg, selection = _resume_options(out_dir, selection, config, sets, estimator)
    elif continued is not None:
        saved, cfg = _continue_options(continued, config, sets, estimator)
    else:
        cfg = _config(config, sets, [f"estimator={estimator}"] if estimator else [])
    relations, truth = references
    rel = _load_relations(relations) if relations else None
    tru = _load_truth(truth) if truth else None
    r = selection
    data, frames = _stream_frames(log, r["reader"], cfg, r["max_scans"], r["beams"], r["scans"])
    plan = _RunPlan(log, out_dir, cfg, selection, data, frames, (rel, tru))
    plan.report = source_report(data, log, r["reader"])
    plan.report["command_line"] = shlex.join(["slam2d", *sys.argv[1:]])
    plan.report["references"] = {
        k: str(v.resolve()) if v else None for k, v in zip(("relations", "truth"), references, strict=True)
    }
    if resume:
        assert saved is not None
        plan.estimator, plan.start = saved.estimator, _resume_start(saved, frames, out_dir)
        plan.report["resumed_at_scan"] = plan.start
        plan.state_extra = {k: saved.meta[k] for k in ("sessions",) if k in saved.meta}
    elif continued is not None:
        _place_session(plan, saved, continued, initial_pose)
    check_references(frames.stamps, rel, relations, tru, truth)
    return plan


def _execute_run(plan: _RunPlan, texture: bool, watch: Any = None) -> None:
    """Run the plan's estimator over its frames and write the final outputs (with ``watch``, a
    :class:`slam2d.viz_commands.RunWatch`: the live view and the recording too)."""
    from slam2d.io.run_output import write_run
    from slam2d.reporting import failed_report, outcome_report, score
    from slam2d.viz_commands import clear_visuals, finish_watch, write_visuals

    cfg, out_dir, start, report = plan.cfg, plan.out_dir, plan.start, plan.report
    clear_visuals(out_dir)
    saver = _StateSaver(out_dir, cfg, plan.log, plan.frames, plan.selection, plan.state_extra)
    label = f"{cfg.estimator} {plan.log.name}"
    shape = plan.shape
    # one deferral from the run loop to the end of the final write: a second signal between them
    # must not cut the write short (the loop's own deferral nests in this one)
    with signals.deferred():
        outcome, est = _run_frames(
            cfg, plan.frames, out_dir, report, label, saver, plan.estimator, start, shape, watch
        )
        saver(est, start + outcome.processed, outcome.status)
        outcome.result = shape(outcome.result) if shape is not None else outcome.result
        report.update(outcome_report(outcome, est))
        report["processed_scans"] = start + outcome.processed
        report["state_saved"] = saver.failed is None
        metrics: dict[str, Any] = {}
        try:
            if texture:
                report["texture"] = _write_texture(out_dir, plan.data, outcome.result.trajectory, cfg)
            metrics = score(outcome.result.trajectory, plan.data.odometry_trajectory(), *plan.references)
            report["metrics"] = metrics
        except Slam2dError as exc:
            report = failed_report(report, exc)
            outcome.error = outcome.error or exc
        finish_watch(watch, outcome.result, report)
        write_run(out_dir, outcome.result, cfg, report)
        write_visuals(out_dir, plan.data, est)
        if outcome.interrupted or outcome.error is not None:
            signals.ignore()  # the outputs are final: a late signal must not turn the exit into a kill
    rows = [
        ("scans", f"{start + outcome.processed} / {len(plan.data)}"),
        ("wall time", f"{outcome.wall_s:.1f} s"),
        ("scans/s", f"{outcome.scans_per_s:.1f}"),
    ]
    rows += _metric_rows(metrics)
    _print_table(f"slam2d run {plan.log.name}", rows)
    _finish(outcome, out_dir)


def _continue_options(
    folder: Path, config: Path | None, sets: list[str] | None, estimator: str | None
) -> tuple[Any, SlamConfig]:
    """The saved state of the run folder ``folder`` to continue and its configuration."""
    from slam2d.resume import load_resume

    if config is not None or sets or estimator:
        raise ConfigError(
            "--continue", "maps on with the saved run's configuration: leave out --config, --set, --estimator"
        )
    if not folder.is_dir():
        raise InputError(folder, "no such run folder")
    return load_resume(folder)


def _place_session(plan: _RunPlan, saved: Any, folder: Path, initial_pose: str | None) -> None:
    """Open a new session of the saved graph for the plan's frames, at ``initial_pose`` or where
    global localization puts the first frames in the old map."""
    from slam2d.lifelong import continue_session

    placed = continue_session(saved, folder, plan.frames.head(), plan.cfg, _parse_pose(initial_pose))
    plan.estimator = placed.estimator
    plan.report["continued_from"] = str(folder.resolve())
    plan.report["session_start"] = placed.report()
    plan.state_extra = {"sessions": placed.sessions(plan.log, len(plan.frames))}
    if placed.overlaps:
        console.print(
            "[yellow]note:[/yellow] the new log's stamps overlap the saved map's: trajectory.tum "
            "holds this session only (state.npz holds every session)",
            highlight=False,
        )
        plan.report["trajectory_holds"] = "this session"
        plan.shape = placed.this_session


def _parse_pose(text: str | None) -> Any:
    """``x,y,yaw`` (m, m, rad) as ``(3,)``; :class:`ConfigError` naming ``--initial-pose``."""
    if text is None:
        return None
    parts = text.replace(" ", "").split(",")
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        vals = []
    if len(vals) != 3 or not all(np.isfinite(vals)):
        raise ConfigError("--initial-pose", f"'{text}' is not x,y,yaw (three finite numbers: m, m, rad)")
    return np.array(vals)


def _resume_options(
    out_dir: Path,
    selection: dict[str, Any],
    config: Path | None,
    sets: list[str] | None,
    estimator: str | None,
) -> tuple[Any, SlamConfig, dict[str, Any]]:
    """The saved state of ``out_dir``, its configuration and its scan selection for ``--resume``;
    a :class:`ConfigError` when the command line asks for other settings than the saved run's."""
    from slam2d.resume import load_resume

    if config is not None or sets or estimator:
        raise ConfigError(
            "--resume", "continues with the saved run's configuration: leave out --config, --set, --estimator"
        )
    saved, cfg = load_resume(out_dir)
    stored = saved.meta.get("selection") or {}
    merged = {"reader": stored.get("reader") or selection["reader"]}
    for key, flag in (("scans", "--scans"), ("max_scans", "--max-scans"), ("beams", "--beams")):
        given, kept = selection[key], stored.get(key)
        if given is not None and given != kept:
            raise ConfigError(flag, f"the saved run used {kept if kept is not None else 'none'}, not {given}")
        merged[key] = kept
    return saved, cfg, merged


def _resume_start(saved: Any, frames: list[Any], out_dir: Path) -> int:
    """How many frames the resumed run has done (0 for a new run)."""
    from slam2d.resume import STATE_FILE, check_frames

    return 0 if saved is None else check_frames(saved, frames, out_dir / STATE_FILE)


def _read_frames(
    log: Path,
    reader: dict[str, Any],
    cfg: SlamConfig,
    max_scans: int | None,
    beams: int | None,
    scans: str | None = None,
) -> tuple[Any, list[Any]]:
    """The log and the frames the run will use (the ``scans`` slice ``A:B`` of the log, perturbed,
    cut to ``max_scans``, thinned to ``beams``); prints the reader's notes."""
    from slam2d.io.logs import read_log
    from slam2d.sensors.perturb import perturb_frames
    from slam2d.sensors.scan_slice import parse_scan_slice, take_scans

    chosen = parse_scan_slice(scans) if scans is not None else None
    data = read_log(log, **reader)
    frames = perturb_frames(data.frames, cfg.perturb, cfg.seed)
    if chosen is not None:
        frames = take_scans(frames, chosen, str(log))
    frames = frames if max_scans is None else frames[:max_scans]
    if beams is not None:
        from slam2d.sensors.beams import subsample_frames

        frames = subsample_frames(frames, beams)
    _print_notes(data)
    return data, frames


def _stream_frames(
    log: Path,
    reader: dict[str, Any],
    cfg: SlamConfig,
    max_scans: int | None,
    beams: int | None,
    scans: str | None = None,
) -> tuple[Any, Any]:
    """:func:`_read_frames` as a stream: the log's summary and its chosen frames as
    :class:`~slam2d.io.selection.RunFrames` (a first pass over the log counts, digests and
    stamps them and keeps them in a temporary file; iterating reads them back, frame by frame);
    prints the reader's notes."""
    from slam2d.io.selection import Choice, RunFrames
    from slam2d.sensors.scan_slice import parse_scan_slice

    chosen = parse_scan_slice(scans) if scans is not None else None
    frames = RunFrames(log, Choice(reader, cfg.perturb, cfg.seed, chosen, max_scans, beams))
    _print_notes(frames.log)
    return frames.log, frames


def _print_notes(data: Any) -> None:
    """The reader's notes and skipped message types, as notes on the console."""
    for note in data.notes:
        console.print(f"[yellow]note:[/yellow] {note}", highlight=False)
    if data.unknown:
        console.print(f"[yellow]note:[/yellow] skipped unknown messages: {data.unknown}", highlight=False)


def _write_texture(out_dir: Path, data: Any, trajectory: Any, cfg: SlamConfig) -> dict[str, Any]:
    """texture.png of the log's camera frames along the estimated trajectory; returns its statistics."""
    from slam2d.io.map_files import write_texture_png
    from slam2d.maps.texture import texture_for_log

    out_dir.mkdir(parents=True, exist_ok=True)
    tex, stats = texture_for_log(data, trajectory, cfg.camera, cfg.texture)
    write_texture_png(out_dir / "texture.png", tex)
    out.print(f"texture: {stats['coloured_cells']} cells from {stats['frames_used']} camera frames")
    return stats


def _load_relations(path: Path) -> Any:
    from slam2d.io.relations import read_relations

    return read_relations(path)


def _load_truth(path: Path) -> Any:
    from slam2d.io.trajectory import read_tum

    return read_tum(path)


def _metric_rows(m: dict[str, Any]) -> list[tuple[str, str]]:
    rows: list[tuple[str, str]] = []
    if "relations" in m:
        r, o = m["relations"], m["relations_odometry"]
        rows.append(("relations", str(r["n"])))
        rows.append(
            (
                "trans error (m)",
                f"{r['trans_mean_m']:.4f} ± {r['trans_std_m']:.4f}  (odometry {o['trans_mean_m']:.3f})",
            )
        )
        rows.append(
            (
                "rot error (deg)",
                f"{r['rot_mean_deg']:.3f} ± {r['rot_std_deg']:.3f}  (odometry {o['rot_mean_deg']:.2f})",
            )
        )
    if "ate" in m:
        rows.append(
            (
                "ATE RMSE (m)",
                f"{m['ate']['trans_rmse_m']:.4f}  (odometry {m['ate_odometry']['trans_rmse_m']:.3f})",
            )
        )
    return rows


@app.command()
@_clean_errors
def evaluate(
    trajectory: Annotated[Path, typer.Argument(help="estimated trajectory (TUM)")],
    relations: Annotated[Path | None, typer.Option(help="reference relations file")] = None,
    truth: Annotated[Path | None, typer.Option(help="ground-truth trajectory (TUM)")] = None,
    json_out: Annotated[bool, typer.Option("--json", help="print the metrics as JSON")] = False,
) -> None:
    """Score a trajectory against reference relations (the Kümmerle et al. metric) or a ground truth."""
    import json

    from slam2d.analysis.metrics import ate, relations_error, rpe
    from slam2d.io.report import to_jsonable
    from slam2d.io.trajectory import read_tum

    if (relations is None) == (truth is None):
        raise typer.BadParameter("give exactly one of --relations FILE or --truth FILE")
    traj = read_tum(trajectory)
    m: dict[str, Any] = {}
    if relations is not None:
        m["relations"] = relations_error(traj, _load_relations(relations)).as_dict()
    else:
        tr = _load_truth(truth)  # type: ignore[arg-type]
        m["ate"] = ate(traj, tr, align=True)
        m["ate_unaligned"] = ate(traj, tr, align=False)
        m["rpe"] = rpe(traj, tr)
    if json_out:
        sys.stdout.write(json.dumps(to_jsonable(m), indent=2) + "\n")
        return
    rows: list[tuple[str, str]] = []
    if "relations" in m:
        r = m["relations"]
        rows += [
            ("relations", str(r["n"])),
            ("trans error (m)", f"{r['trans_mean_m']:.4f} ± {r['trans_std_m']:.4f}"),
            ("rot error (deg)", f"{r['rot_mean_deg']:.3f} ± {r['rot_std_deg']:.3f}"),
            ("trans² (m²)", f"{r['trans2_mean_m2']:.5f} ± {r['trans2_std_m2']:.5f}"),
            ("rot² (deg²)", f"{r['rot2_mean_deg2']:.4f} ± {r['rot2_std_deg2']:.4f}"),
        ]
    else:
        rows += [
            ("ATE RMSE aligned (m)", f"{m['ate']['trans_rmse_m']:.4f}"),
            ("ATE RMSE unaligned (m)", f"{m['ate_unaligned']['trans_rmse_m']:.4f}"),
            ("ATE rot RMSE (deg)", f"{m['ate']['rot_rmse_deg']:.3f}"),
        ]
    _print_table(f"slam2d evaluate {trajectory.name}", rows)


@app.command()
@_clean_errors
def demo(
    out_arg: Annotated[str, typer.Option("--out", "-o", help="output folder")] = "demo-out",
    config: ConfigOpt = None,
    set_: SetOpt = None,
) -> None:
    """Simulate a world (office by default), run SLAM on its CARMEN log, score it against the truth."""
    from slam2d.io.carmen import read_carmen
    from slam2d.io.run_output import check_out_dir, write_run
    from slam2d.io.trajectory import read_tum
    from slam2d.reporting import outcome_report, score_simulation, source_report
    from slam2d.sim.simulate import simulate as run_sim
    from slam2d.sim.simulate import write_simulation
    from slam2d.viz_commands import write_visuals

    out_dir = check_out_dir(out_arg)
    cfg = _config(config, set_)
    sim = run_sim(cfg.sim)
    paths = write_simulation(sim, out_dir / "sim")
    log = read_carmen(paths["log"])
    truth = read_tum(paths["truth"])
    report = source_report(log, paths["log"], demo=True)
    saver = _StateSaver(out_dir, cfg, paths["log"], log.frames, {"reader": {}})
    with signals.deferred():  # from the run loop to the end of the final write, with no gap
        outcome, est = _run_frames(
            cfg, log.frames, out_dir, report, f"{cfg.estimator} simulated {cfg.sim.world}", saver
        )
        res = outcome.result
        saver(est, outcome.processed, outcome.status)
        m = score_simulation(res.trajectory, log.odometry_trajectory(), truth, res.grid, sim.world)
        report.update(outcome_report(outcome, est), metrics=m)
        report["references"] = {"relations": None, "truth": str(paths["truth"].resolve())}
        report["command_line"] = shlex.join(["slam2d", *sys.argv[1:]])
        write_run(out_dir, res, cfg, report)
        write_visuals(out_dir, log, est)
        if outcome.interrupted:
            signals.ignore()  # the outputs are final: a late signal must not turn the exit into a kill
    est_ate, odo_ate, ratio = m["ate"], m["ate_odometry"], m["ate_ratio"]
    _print_table(
        f"slam2d demo (simulated {cfg.sim.world} world)",
        [
            ("scans", str(outcome.processed)),
            ("scans/s", f"{outcome.scans_per_s:.1f}"),
            ("odometry ATE RMSE (m)", f"{odo_ate['trans_rmse_m']:.3f}"),
            (f"{cfg.estimator} ATE RMSE (m)", f"{est_ate['trans_rmse_m']:.3f}"),
            (f"{cfg.estimator} / odometry", f"{ratio:.3f}"),
            ("map error (known cells)", f"{100 * m['map_error']['error_fraction']:.2f} %"),
        ],
    )
    _finish(outcome, out_dir)


@app.command()
@_clean_errors
def register(
    log: Annotated[Path, typer.Argument(help="log to read the two scans from (any format 'run' reads)")],
    source: Annotated[int, typer.Argument(help="index of the scan to move (0-based)")],
    target: Annotated[int, typer.Argument(help="index of the scan it is aligned to")],
    config: ConfigOpt = None,
    set_: SetOpt = None,
    wide: Annotated[
        bool,
        typer.Option(help="correlative search (graph.loop_search_xy/deg) before ICP, for far-off guesses"),
    ] = False,
    laser: LaserOpt = "front",
) -> None:
    """Register two scans of a log with Kd-ICP (point-to-line, normal + MAD rejection) and print
    the result: T_target_source, its covariance, inliers, residual, iterations."""
    from slam2d import geometry
    from slam2d.errors import InputError
    from slam2d.graph.loop_closure import correlative_search, register_maps
    from slam2d.io.logs import read_log
    from slam2d.matching.local_maps import LocalMap
    from slam2d.sensors.preprocess import robot_hits

    cfg = _config(config, set_)
    data = read_log(log, laser=laser)
    n = len(data.frames)
    for what, idx in (("source", source), ("target", target)):
        if not 0 <= idx < n:
            raise InputError(str(log), f"{what} scan index {idx} is outside 0..{n - 1}")
    g = cfg.graph
    clouds = []
    for idx in (source, target):
        pts = robot_hits(data.frames[idx].scan, cfg.laser)
        if pts.shape[0] < 10:
            raise InputError(str(log), f"scan {idx} has only {pts.shape[0]} usable returns")
        clouds.append(LocalMap.from_points(idx, pts, g.cell_size, g.map_radius))
    src_map, tgt_map = clouds
    guess = geometry.between(data.frames[target].odom, data.frames[source].odom)
    start = guess
    score = float("nan")
    if wide:
        match = correlative_search(
            src_map.points, tgt_map.points, guess, g.loop_search_xy, np.deg2rad(g.loop_search_deg)
        )
        start, score = match.pose, match.score
        start = register_maps(src_map, tgt_map, start, g.loop_distance, g.icp_iterations).pose
    res = register_maps(src_map, tgt_map, start, g.track_distance, g.icp_iterations)
    std = np.sqrt(np.clip(np.diag(res.covariance), 0.0, None))
    rows = [
        ("scans", f"{source} -> {target} ({len(src_map)} / {len(tgt_map)} cells)"),
        ("odometry guess", f"x {guess[0]:+.4f} m  y {guess[1]:+.4f} m  yaw {np.degrees(guess[2]):+.3f} deg"),
        (
            "T_target_source",
            f"x {res.pose[0]:+.4f} m  y {res.pose[1]:+.4f} m  yaw {np.degrees(res.pose[2]):+.3f} deg",
        ),
        ("std", f"x {std[0]:.4f} m  y {std[1]:.4f} m  yaw {np.degrees(std[2]):.3f} deg"),
        ("inlier ratio", f"{res.inlier_ratio:.3f}"),
        ("residual RMS (m)", f"{res.residual:.4f}"),
        ("iterations", f"{res.iterations} ({'converged' if res.converged else 'not converged'})"),
    ]
    if wide:
        rows.insert(2, ("correlation score", f"{score:.3f}"))
    _print_table("slam2d register", rows)


@app.command()
@_clean_errors
def remap(
    run_dir: Annotated[Path, typer.Argument(help="output folder of a 'run' or 'demo' (trajectory.tum, ...)")],
    method: Annotated[str, typer.Option(help="map method: map (MAP grid), logodds, tsdf or counts")] = "map",
    log: Annotated[
        Path | None, typer.Option(help="the run's log, if it moved since (default: the one in report.json)")
    ] = None,
    out_dir: Annotated[
        Path | None, typer.Option("--out", "-o", help="where map_<method>.* go (default: RUN_DIR)")
    ] = None,
    world: Annotated[
        Path | None, typer.Option(help="simulator world.npz to score the map against (demo: found itself)")
    ] = None,
    set_: SetOpt = None,
) -> None:
    """Rebuild a run's map from its trajectory and its log's scans with another method; writes
    map_<method>.png, .pgm, .yaml and .json (stats, and the error against a simulated world)."""
    from slam2d.remap import remap_run

    summary = remap_run(run_dir, method, log=log, out_dir=out_dir, world=world, overrides=set_ or [])
    rows = [
        ("scans used", f"{summary['scans_used']} of {summary['scans_on_trajectory']} on the trajectory"),
        ("build time", f"{summary['seconds']:.2f} s"),
        ("grid", f"{summary['grid']['width']} x {summary['grid']['height']} cells"),
    ]
    if "map_error" in summary:
        rows.append(("map error (known cells)", f"{100 * summary['map_error']['error_fraction']:.3f} %"))
    if "surface" in summary:
        s = summary["surface"]
        rows.append(
            (
                "surface within 1 cell",
                f"{100 * s['completeness']:.1f} % of walls, {100 * s['accuracy']:.1f} % of points",
            )
        )
    _print_table(f"slam2d remap {method}", rows)
    out.print(f"outputs in {summary['out_dir']}")


# --- slam2d report, slam2d compare (slam2d.viz_commands) ------------------------------------

app.command("report")(_clean_errors(report_cmd))
app.command("compare")(_clean_errors(compare_cmd))


# --- slam2d localize (Monte Carlo localization in a fixed map) -----------------------------


@app.command()
@_clean_errors
def localize(
    log: Annotated[Path, typer.Argument(help="log to localize (any format 'run' reads)")],
    map_arg: Annotated[
        Path, typer.Option("--map", "-m", help="a slam2d run folder (its map.yaml) or a ROS map_server YAML")
    ],
    out_arg: Annotated[str, typer.Option("--out", "-o", help="output folder")] = "localize-out",
    config: ConfigOpt = None,
    set_: SetOpt = None,
    initial_pose: Annotated[
        str | None,
        typer.Option(
            "--initial-pose",
            help="start around this map-frame pose x,y,yaw (metres, metres, RADIANS); without it the "
            "robot is localized globally from a uniform start over the map's free cells",
        ),
    ] = None,
    relations: RelationsOpt = None,
    truth: TruthOpt = None,
    scan_topic: ScanTopicOpt = None,
    odom_topic: OdomTopicOpt = None,
    laser: LaserOpt = "front",
    scans: ScansOpt = None,
) -> None:
    """Localize a log in a fixed map (Monte Carlo localization with KLD-sampling for the global
    start, then tracking: in a graph run folder by the saved graph's tracking in a new session
    held in memory, else by ICP against the map image and a rolling local map; a watchdog
    relocalizes; settings under localize.*). Writes trajectory.tum,
    map.png (the map with the trajectory), config.yaml and report.json; the map is only read."""
    from slam2d.io.localize_output import read_localize_map
    from slam2d.io.run_output import check_out_dir
    from slam2d.reporting import check_references, source_report

    pose0 = _parse_initial_pose(initial_pose) if initial_pose is not None else None
    out_dir = check_out_dir(out_arg)
    cfg = _config(config, set_)
    state, spec, map_info = read_localize_map(map_arg)
    rel = _load_relations(relations) if relations else None
    tru = _load_truth(truth) if truth else None
    reader = {"laser": laser, "scan_topic": scan_topic, "odom_topic": odom_topic}
    data, frames = _read_frames(log, reader, cfg, None, None, scans)
    check_references(frames, rel, relations, tru, truth)
    report = {**source_report(data, log, reader), **map_info, "scans": scans, "initial_pose": pose0}
    graph = _saved_graph(map_arg, cfg)
    with signals.deferred():  # from the localization loop to the end of the final write, with no gap
        res, how = _localize_frames(frames, state, spec, cfg, pose0, log.name, graph)
        report["localization_path"] = how
        metrics = _write_localization(out_dir, res, data, state, spec, cfg, report, rel, tru)
        if res.interrupted:
            signals.ignore()  # the outputs are final: a late signal must not turn the exit into a kill
    conv = res.converged_at_scan
    rows = [
        ("scans", f"{res.processed} / {len(frames)}"),
        ("converged at scan", "never" if conv is None else str(conv)),
        (
            "particles (start / final)",
            f"{int(res.particles[0])} / {int(res.particles[-1])}" if res.processed else "-",
        ),
        ("matched scans", f"{100 * float(res.matched.mean()):.1f} %" if res.processed else "-"),
        ("tracking", how["tracking"]),
        ("relocalized", ", ".join(map(str, res.relocalized_at)) or "never"),
        ("wall time", f"{res.wall_s:.1f} s"),
        ("scans/s", f"{res.scans_per_s:.1f}"),
    ]
    rows += _metric_rows(metrics)
    _print_table(f"slam2d localize {log.name}", rows)
    out.print(f"outputs in {out_dir}")
    if res.interrupted:
        signum = res.signum if res.signum is not None else int(signal.SIGINT)
        console.print(
            f"[yellow]interrupted ({signals.signal_name(signum)}):[/yellow] outputs hold the scans so far"
        )
        raise typer.Exit(signals.exit_code(signum))


def _parse_initial_pose(text: str) -> tuple[float, float, float]:
    """``x,y,yaw`` (m, m, rad) as three finite floats; anything else is a one-line error."""
    from slam2d.errors import ConfigError

    parts = [p.strip() for p in text.split(",")]
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        vals = []
    if len(vals) != 3 or not all(np.isfinite(vals)):
        raise ConfigError("--initial-pose", f"'{text}' is not three finite numbers x,y,yaw (m, m, rad)")
    return vals[0], vals[1], vals[2]


def _saved_graph(map_arg: Path, cfg: SlamConfig) -> Any:
    """The GraphSlam saved in the run folder ``map_arg`` (its state.npz), or None: a ROS map, a
    folder without a state, a filter's state, or ``localize.graph_tracking`` off."""
    from slam2d.graph.merge import MergeError, as_graph
    from slam2d.io.state import read_state

    path = Path(map_arg) / "state.npz"
    if not (cfg.localize.graph_tracking and Path(map_arg).is_dir() and path.is_file()):
        return None
    try:
        return as_graph(read_state(path).estimator, str(path), "tracked")
    except MergeError:
        return None


def _localize_frames(
    frames: list[Any], state: Any, spec: Any, cfg: SlamConfig, pose0: Any, label: str, graph: Any = None
) -> tuple[Any, dict[str, Any]]:
    """Build the map's likelihood field and localize ``frames`` in it, with a progress bar: by
    the graph's tracking in a new session of ``graph`` (a saved GraphSlam), else by the map
    image's tracker. Returns the result and the path's details (``tracking``)."""
    from slam2d.errors import InputError
    from slam2d.localization.graph_session import localize_in_graph
    from slam2d.localization.likelihood_field import build_likelihood_field
    from slam2d.localization.session import localize_frames

    lc = cfg.localize
    max_range = min(f.scan.range_max for f in frames[: min(len(frames), 100)])
    if cfg.laser.max_range is not None:
        max_range = min(max_range, cfg.laser.max_range)
    field = build_likelihood_field(state, spec, lc.sigma_hit, lc.z_hit, lc.z_rand, max_range, lc.max_dist)
    if pose0 is not None and not bool(spec.contains(spec.world_to_cell(np.array(pose0[:2])))):
        raise InputError("--initial-pose", f"({pose0[0]:g}, {pose0[1]:g}) is outside the map")
    with _Progress(len(frames), f"localize {label}") as prog:
        if graph is not None:
            return localize_in_graph(frames, graph, field, cfg, pose0, on_progress=lambda n: prog(n, None))
        res = localize_frames(frames, field, cfg, pose0, on_progress=lambda n: prog(n, None))
        return res, {"tracking": "map image"}


def _write_localization(
    out_dir: Path,
    res: Any,
    data: Any,
    state: Any,
    spec: Any,
    cfg: SlamConfig,
    report: dict[str, Any],
    rel: Any,
    tru: Any,
) -> dict[str, Any]:
    """Score (from the converged scan on) and write the outputs; returns the metrics."""
    from slam2d.io.localize_output import write_localization
    from slam2d.reporting import score
    from slam2d.types import Trajectory

    c = res.converged_at_scan
    metrics: dict[str, Any] = {}
    if c is not None and (rel is not None or tru is not None):
        t = res.trajectory
        tail = Trajectory(t.stamps[c:], t.poses[c:])
        metrics = score(tail, data.odometry_trajectory(), rel, tru)
        metrics["scored_from_scan"] = c
    status = "interrupted" if res.interrupted else "complete"
    report = {**report, "status": status, "complete": not res.interrupted, "processed_scans": res.processed}
    report["localization"] = {**res.summary(), **report.pop("localization_path", {})}
    report["metrics"] = metrics
    write_localization(out_dir, res.trajectory, state, spec, cfg, report)
    return metrics


# --- slam2d merge (two sessions' maps into one) ---------------------------------------------


@app.command()
@_clean_errors
def merge(
    dir_a: Annotated[Path, typer.Argument(help="run folder of session A (its state.npz): the merged frame")],
    dir_b: Annotated[Path, typer.Argument(help="run folder of session B, placed in A's map")],
    out_arg: Annotated[str, typer.Option("--out", "-o", help="output folder")] = "merged",
    relations: RelationsOpt = None,
    truth: TruthOpt = None,
    set_: SetOpt = None,
) -> None:
    """Merge two graph runs of the same place (their state.npz) into one map: B's map is found
    in A's with no initial guess (a global correlative search), verified by ICP on overlapping
    local maps, and the two graphs are joined and relaxed. Writes map.png, map.pgm/yaml,
    trajectory.tum (A's scans, then B's, in A's frame), config.yaml, report.json and state.npz."""
    from slam2d.graph.merge import merge_graphs
    from slam2d.io.run_output import check_out_dir, write_run
    from slam2d.io.state import STATE_FILE, write_state

    out_dir = check_out_dir(out_arg)
    rel = _load_relations(relations) if relations else None
    tru = _load_truth(truth) if truth else None
    est_a, meta_a, cfg = _merge_input(dir_a, set_)
    est_b, meta_b, _ = _merge_input(dir_b, None)
    t0 = time.perf_counter()
    merged = merge_graphs(est_a, est_b, names=(str(dir_a), str(dir_b)))
    slam = merged.slam
    slam.cfg, slam.gc = cfg, cfg.graph
    result = slam.result()
    wall = time.perf_counter() - t0
    summary: dict[str, Any] = {"a": str(dir_a), "b": str(dir_b), **merged.report()}
    summary["seconds"] = {**summary["seconds"], "total": wall}
    report: dict[str, Any] = {"merge": summary, "status": "complete"}
    report["processed_scans"] = len(result.trajectory)
    with signals.deferred():  # a signal must not cut the final write short
        metrics = _merge_metrics(result.trajectory, rel, tru)
        report["metrics"] = metrics
        write_state(out_dir / STATE_FILE, slam, _merge_meta(cfg, (dir_a, dir_b), (meta_a, meta_b), merged))
        write_run(out_dir, result, cfg, report)
    t = merged.T_a_b
    m = merged.match
    rows = [
        ("scans", f"{merged.stats['scans']['a']} (A) + {merged.stats['scans']['b']} (B)"),
        ("T_A_B", f"x {t[0]:.3f} m, y {t[1]:.3f} m, theta {np.rad2deg(t[2]):.2f} deg"),
        ("global match", f"score {m.score:.3f}, ambiguity {m.ambiguity:.3f}, {m.seconds:.1f} s"),
        ("cross edges", f"{len(merged.cross_edges)} verified, agreeing"),
        ("wall time", f"{wall:.1f} s"),
    ]
    if "relations" in metrics:
        r = metrics["relations"]
        rows.append(("trans error (m)", f"{r['trans_mean_m']:.4f} ± {r['trans_std_m']:.4f}"))
        rows.append(("rot error (deg)", f"{r['rot_mean_deg']:.3f} ± {r['rot_std_deg']:.3f}"))
    if "ate" in metrics:
        rows.append(("ATE RMSE (m)", f"{metrics['ate']['trans_rmse_m']:.4f}"))
    _print_table("slam2d merge", rows)
    out.print(f"outputs in {out_dir}")


def _merge_input(run_dir: Path, sets: list[str] | None) -> tuple[Any, dict[str, Any], SlamConfig]:
    """A run folder's estimator (a graph's, else a one-line error), its state's run fields and
    its configuration (with ``sets`` applied)."""
    from slam2d.config import build_config
    from slam2d.errors import InputError
    from slam2d.graph.merge import as_graph
    from slam2d.resume import STATE_FILE, load_resume

    if not run_dir.is_dir():
        raise InputError(run_dir, "not a run folder (no such folder)")
    if not (run_dir / STATE_FILE).is_file():
        raise InputError(run_dir, f"not a run folder: no {STATE_FILE} (made by 'slam2d run')")
    saved, cfg = load_resume(run_dir)
    if sets:
        import yaml

        cfg = build_config(yaml.safe_load(dump_config(cfg)), sets)
    return as_graph(saved.estimator, str(run_dir)), saved.meta, cfg


def _merge_metrics(traj: Any, rel: Any, tru: Any) -> dict[str, Any]:
    """The merged trajectory's relations error / ATE (:func:`slam2d.reporting.score`; a merge
    has no odometry baseline, so none is reported)."""
    from slam2d.reporting import score

    m = score(traj, traj, rel, tru)
    return {k: v for k, v in m.items() if not k.endswith("_odometry")}


def _merge_meta(
    cfg: SlamConfig, dirs: tuple[Path, Path], metas: tuple[Any, Any], merged: Any
) -> dict[str, Any]:
    """The merged state's run fields: a merge of the two folders, both sessions' logs and scans."""
    sessions = []
    for d, meta, key in zip(dirs, metas, ("a", "b"), strict=True):
        sessions.append(
            {
                "run": str(Path(d).resolve()),
                "scans": merged.stats["scans"][key],
                "log": meta.get("log"),
                "selection": meta.get("selection"),
                "frames_digest": meta.get("frames_digest"),
            }
        )
    return {
        "estimator": cfg.estimator,
        "status": "merged",
        "merge": {"sessions": sessions, "T_a_b": [float(v) for v in merged.T_a_b]},
        "frames_consumed": merged.stats["scans"]["a"] + merged.stats["scans"]["b"],
        "config": dump_config(cfg),
    }


# --- slam2d bound (limited sensing: sensors and the map-error bound) ------------------------


@app.command()
@_clean_errors
def bound(
    sensor: Annotated[str, typer.Option(help="catalogue sensor (slam2d.sensors.specs), e.g. sick_lms200")],
    density: Annotated[float, typer.Option(help="fraction d of occupied cells, inside (0, 1)")],
    size: Annotated[int, typer.Option(help="grid side M in cells")],
    time: Annotated[float, typer.Option("--time", help="mapping time T in seconds")],
    cell: Annotated[float, typer.Option(help="cell size delta in metres")] = 0.1,
) -> None:
    """Print the limited-sensing bound (Beevers) on the expected error of the ML occupancy map: E_E,
    E_F, the lower bound on E[o_ab], p_inc of empty and occupied cells, the convergence condition,
    the Chernoff bound on E[nu] and the laser-normalized running time."""
    from rich.markup import escape

    from slam2d.analysis.bounds import laser_normalized_time, map_error_bound
    from slam2d.errors import ConfigError
    from slam2d.sensors.specs import sensor_spec

    spec = sensor_spec(sensor)
    if size < 1:
        raise ConfigError("size", "must be a positive whole number of cells")
    b = map_error_bound(spec, density, size, time, cell)
    lnt = float(laser_normalized_time(spec, density, cell))
    conv = bool(b.converges)
    rows = [
        ("sensor", f"{spec.name} ({spec.label})"),
        ("d, M, T, delta", f"{density:g}, {size}, {time:g} s, {cell:g} m"),
        ("E_E (1)", f"{float(b.e_empty):.6f}"),
        ("E_F (2)", f"{float(b.e_full):.6f}"),
        ("E[o_ab] >= (3)", f"{float(b.expected_obs):.4g}"),
        ("p(inc | E) <= (6)", f"{float(b.p_inc_empty):.4g}"),
        ("p(inc | F) <= (7)", f"{float(b.p_inc_full):.4g}"),
        ("converges: p_inc < 1/2 (8)", "yes" if conv else "no"),
        ("E[nu] <= (9)", f"{float(b.expected_errors):.4g} cells" if conv else "no bound (M^2)"),
        ("E[nu] / M^2 <=", f"{float(b.error_fraction):.4g}" if conv else "-"),
        ("laser-normalized time", f"{lnt:.4g}" if np.isfinite(lnt) else "inf (no convergence)"),
    ]
    _print_table("slam2d bound", [(escape(k), escape(v)) for k, v in rows])


register_sweep_commands(app, _clean_errors)  # slam2d sweep, benchmark, tune (slam2d.sweep)


def main() -> None:
    """Console-script entry point: stop signals raise :class:`slam2d.signals.Stopped` (one line,
    exit 128 + signal) outside a run and stop a run between frames."""
    signals.install()
    try:
        code = app(standalone_mode=False)
    except typer.Abort:
        typer.echo("interrupted (SIGINT)", err=True)
        sys.exit(signals.exit_code(int(signal.SIGINT)))
    except Exception as exc:
        if not hasattr(exc, "format_message"):  # not a usage error (typer's ClickException)
            raise
        ctx = getattr(exc, "ctx", None)
        command = ctx.command_path if ctx is not None else "slam2d"
        typer.echo(f"error: {command}: {exc.format_message()} (see {command} --help)", err=True)
        sys.exit(int(getattr(exc, "exit_code", 2)))
    signals.ignore()  # the outputs are complete: a late signal must not turn the exit into a kill
    sys.exit(code if isinstance(code, int) else 0)


if __name__ == "__main__":  # pragma: no cover
    main()
