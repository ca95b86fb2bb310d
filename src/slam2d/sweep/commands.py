"""The ``slam2d sweep``, ``slam2d benchmark`` and ``slam2d tune`` commands, registered on the CLI's app by
:func:`register` (the heavy modules are imported when a command runs)."""

from __future__ import annotations

import signal
from collections.abc import Callable
from contextlib import nullcontext
from pathlib import Path
from typing import Annotated, Any

import typer

__all__ = ["register"]

AddressOpt = Annotated[
    str | None,
    typer.Option(help="join this Ray cluster (auto, or HOST:PORT of its head); default: start a local Ray"),
]
ProcessesOpt = Annotated[
    int,
    typer.Option(
        "--local-processes", min=0, help="run on a pool of N local processes instead of Ray (no Ray needed)"
    ),
]
CpusOpt = Annotated[int | None, typer.Option(min=1, help="local Ray: CPUs to use (default: all)")]
RetriesOpt = Annotated[int, typer.Option(min=0, help="Ray: retries of a task whose worker died")]


class _SweepProgress:
    """A rich progress bar: tasks done / running / failed, elapsed time and ETA."""

    def __init__(self, total: int, label: str) -> None:
        from rich.console import Console
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        self.progress = Progress(
            TextColumn("[bold]{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("running {task.fields[running]}, [red]failed {task.fields[failed]}[/red]"),
            TimeElapsedColumn(),
            TextColumn("ETA"),
            TimeRemainingColumn(),
            console=Console(stderr=True),
        )
        self.task = self.progress.add_task(label, total=total, running=0, failed=0)

    def __enter__(self) -> _SweepProgress:
        self.progress.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.progress.stop()

    def __call__(self, done: int, running: int, failed: int) -> None:
        self.progress.update(self.task, completed=done, running=running, failed=failed)


def _run(spec: Any, out_dir: Path, backend: Any, label: str, tasks: Any = None, grid_keys: Any = None) -> Any:
    """Run the sweep with a progress bar; Ctrl-C: one line, results.csv kept, exit 130."""
    from slam2d import signals
    from slam2d.sweep.results import RESULTS, read_results
    from slam2d.sweep.runner import ray_session, run_sweep
    from slam2d.sweep.tasks import expand

    tasks = expand(spec) if tasks is None else tasks
    try:
        with (
            nullcontext() if backend.processes else ray_session(backend),
            _SweepProgress(len({t.key for t in tasks}), label) as prog,
        ):
            outcome = run_sweep(spec, out_dir, backend, prog, tasks, grid_keys)
    except KeyboardInterrupt as exc:
        signum = getattr(exc, "signum", int(signal.SIGINT))
        done = len(read_results(out_dir))
        typer.echo(
            f"interrupted ({signals.signal_name(signum)}): {out_dir / RESULTS} holds the {done} "
            "finished tasks; run the same command again to go on",
            err=True,
        )
        raise typer.Exit(signals.exit_code(signum)) from None
    typer.echo(
        f"{len(outcome.rows)} tasks: {outcome.ran} run, {outcome.skipped} already done, "
        f"{outcome.failed} failed ({backend.name}); results in {out_dir}"
    )
    return outcome


def _backend(local_processes: int, address: str | None, num_cpus: int | None, retries: int) -> Any:
    from slam2d.errors import SweepError
    from slam2d.sweep.runner import Backend, import_ray

    if local_processes and address:
        raise SweepError("--local-processes and --address exclude each other")
    if not local_processes:
        import_ray()  # no Ray: one line before anything starts
    return Backend(processes=local_processes, address=address, num_cpus=num_cpus, retries=retries)


def _check_failures(outcome: Any, out_dir: Path) -> None:
    if outcome.failed:
        typer.echo(
            f"error: {outcome.failed} tasks failed (their error column in {out_dir / 'results.csv'})",
            err=True,
        )
        raise typer.Exit(1)


def sweep(
    sweep_file: Annotated[Path, typer.Argument(help="sweep file (YAML): logs, estimators, grid, seeds, ...")],
    out_dir: Annotated[Path, typer.Option("--out", "-o", help="output folder (results.csv, runs/, ...)")],
    address: AddressOpt = None,
    local_processes: ProcessesOpt = 0,
    num_cpus: CpusOpt = None,
    retries: RetriesOpt = 3,
) -> None:
    """Run every combination of a sweep file (log x estimator x grid x perturbation x seed) as
    one 'slam2d run' each, on a local Ray, a Ray cluster (--address) or local processes; write
    results.csv, summary.md, error_vs_<param>.png and one run folder per task. A rerun skips the
    finished tasks (docs/sweeps.md)."""
    from slam2d.io.run_output import check_out_dir
    from slam2d.sweep.spec import load_sweep

    backend = _backend(local_processes, address, num_cpus, retries)
    spec = load_sweep(sweep_file)
    out = check_out_dir(out_dir)
    outcome = _run(spec, out, backend, f"sweep {sweep_file.name}")
    _check_failures(outcome, out)


def benchmark(
    data_dir: Annotated[
        Path, typer.Argument(help="folder of logs with X.relations or X.ref.tum beside them")
    ],
    out_dir: Annotated[Path, typer.Option("--out", "-o", help="output folder of the sweep")] = Path(
        "bench-out"
    ),
    estimators: Annotated[
        str | None, typer.Option(help="comma-separated estimators (default: every registered one)")
    ] = None,
    max_scans: Annotated[int | None, typer.Option(min=1, help="only the first N scans of each log")] = None,
    seeds: Annotated[str, typer.Option(help="comma-separated seeds")] = "0",
    write_docs: Annotated[
        Path | None, typer.Option(help="put the table between the benchmark markers of this file")
    ] = None,
    address: AddressOpt = None,
    local_processes: ProcessesOpt = 0,
    num_cpus: CpusOpt = None,
    retries: RetriesOpt = 3,
) -> None:
    """Run every estimator on every log of DATA_DIR that has relations or a reference (one
    sweep) and print the markdown table of docs/benchmarks.md (--write-docs: update that file)."""
    import sys

    from slam2d.errors import SweepError
    from slam2d.io.atomic import atomic_write_text
    from slam2d.io.run_output import check_out_dir
    from slam2d.sweep.benchmark import benchmark_spec, benchmark_table, replace_block

    backend = _backend(local_processes, address, num_cpus, retries)
    try:
        seed_list = [int(s) for s in seeds.split(",") if s.strip()]
    except ValueError:
        raise SweepError(f"--seeds: '{seeds}' is not a comma-separated list of integers") from None
    names = [e.strip() for e in estimators.split(",") if e.strip()] if estimators else None
    spec = benchmark_spec(data_dir, names, max_scans, seed_list or [0])
    out = check_out_dir(out_dir)
    outcome = _run(spec, out, backend, f"benchmark {data_dir.name}")
    command = "slam2d benchmark " + " ".join(_benchmark_args(data_dir, estimators, max_scans, seeds))
    table = benchmark_table(outcome.rows, spec, command)
    atomic_write_text(out / "benchmark.md", table)
    sys.stdout.write(table)
    if write_docs is not None:
        replace_block(write_docs, table)
        typer.echo(f"table written into {write_docs}")
    _check_failures(outcome, out)


def _benchmark_args(data_dir: Path, estimators: str | None, max_scans: int | None, seeds: str) -> list[str]:
    args = [str(data_dir)]
    if estimators:
        args.append(f"--estimators {estimators}")
    if max_scans:
        args.append(f"--max-scans {max_scans}")
    if seeds != "0":
        args.append(f"--seeds {seeds}")
    return args


def tune(
    tune_file: Annotated[Path, typer.Argument(help="tune file: a sweep file with 'space' instead of 'grid'")],
    out_dir: Annotated[Path, typer.Option("--out", "-o", help="output folder (tune.md, results.csv, ...)")],
    trials: Annotated[
        int | None, typer.Option(min=1, help="random points to draw (default: the file's)")
    ] = None,
    address: AddressOpt = None,
    local_processes: ProcessesOpt = 0,
    num_cpus: CpusOpt = None,
    retries: RetriesOpt = 3,
) -> None:
    """Random search over a parameter space (seeded) for the lowest worst case, over the file's
    logs, seeds and perturbations, of the error relative to the defaults; writes tune.md (the
    trials ranked) beside the sweep's files. Check the winner on held-out logs (docs/sweeps.md)."""
    from slam2d.io.run_output import check_out_dir
    from slam2d.sweep.tune import draw_points, load_tune, rank_trials, trial_tasks, tune_markdown, write_tune

    backend = _backend(local_processes, address, num_cpus, retries)
    spec = load_tune(tune_file)
    if trials is not None:
        spec = spec.model_copy(update={"trials": trials})
    points = draw_points(spec)
    per_trial = trial_tasks(spec, points, str(tune_file))
    out = check_out_dir(out_dir)
    flat = [t for trial in per_trial for t in trial]
    outcome = _run(spec.sweep, out, backend, f"tune {tune_file.name}", flat, list(spec.space))
    ranked = rank_trials(points, per_trial, {r["key"]: r for r in outcome.rows})
    write_tune(out, tune_markdown(points, ranked, list(spec.space)))
    score, best = ranked[0]
    typer.echo(
        f"best: trial {best} {points[best] or '(the defaults)'}, worst ratio to the defaults {score:.4f}"
    )
    _check_failures(outcome, out)


def register(app: typer.Typer, clean_errors: Callable[[Any], Any]) -> None:
    """Add ``sweep``, ``benchmark`` and ``tune`` to ``app``, their errors made one line by
    ``clean_errors``."""
    app.command("sweep")(clean_errors(sweep))
    app.command("benchmark")(clean_errors(benchmark))
    app.command("tune")(clean_errors(tune))
