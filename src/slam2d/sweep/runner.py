"""Running a sweep's tasks: on Ray (a local Ray by default, ``address`` to join a cluster) or on
a local process pool (``processes``: no Ray needed), with resumption and a clean stop.

A rerun skips the tasks whose row in results.csv says ``ok`` and whose run folder is complete,
and runs the others again (failed ones included). On Ray a task whose worker dies is retried
(``retries`` times) on another worker; only that task is lost meanwhile. Ctrl-C cancels what is
queued or running, writes results.csv of what finished and raises :class:`KeyboardInterrupt`.
"""

from __future__ import annotations

import json
import logging
import os
import socket
import time
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from slam2d.errors import SweepError
from slam2d.sweep.execute import run_task
from slam2d.sweep.results import read_results, write_outputs, write_results
from slam2d.sweep.spec import SweepSpec
from slam2d.sweep.tasks import Task, expand

__all__ = ["WORKER_ENV", "Backend", "SweepOutcome", "import_ray", "ray_session", "run_sweep"]

WORKER_ENV = ("NUMBA_NUM_THREADS", "SLAM2D_THREADS")
"""Thread settings every worker gets (1 each unless this process's environment sets them): one
task per core, each single-threaded."""

WRITE_EVERY_S = 1.0
"""results.csv is rewritten after a finished task at most this often (and always at the end)."""

OBJECT_STORE_MB = 100
"""Object store of a local Ray (tasks pass only small dicts)."""


@dataclass(frozen=True)
class Backend:
    """Where tasks run: ``processes`` > 0: a local process pool of that size; otherwise Ray
    (``address``: an existing cluster, ``auto`` or ``HOST:PORT``; None: a local Ray with
    ``num_cpus`` CPUs, default all). ``retries``: Ray's retries of a task whose worker died."""

    processes: int = 0
    address: str | None = None
    num_cpus: int | None = None
    retries: int = 3

    @property
    def name(self) -> str:
        if self.processes:
            return f"{self.processes} local processes"
        return f"Ray at {self.address}" if self.address else "local Ray"


@dataclass
class SweepOutcome:
    """What a sweep did: ``rows`` (every finished task's row, in task order), ``ran`` (tasks run
    this time), ``skipped`` (finished before), ``failed`` (rows not ok)."""

    rows: list[dict[str, Any]] = field(default_factory=list)
    ran: int = 0
    skipped: int = 0

    @property
    def failed(self) -> int:
        return sum(1 for r in self.rows if r.get("status") != "ok")


Progress = Callable[[int, int, int], None]
"""``progress(done, running, failed)`` after each finished task and now and then."""


def _worker_env() -> dict[str, str]:
    return {k: os.environ.get(k, "1") for k in WORKER_ENV}


def _finished(row: dict[str, Any], out_root: Path) -> bool:
    """A row of a previous run that needs no rerun: ok, and its run folder complete."""
    if row.get("status") != "ok":
        return False
    run_dir = out_root / str(row.get("run_dir", ""))
    try:
        rep = json.loads((run_dir / "report.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return bool(rep.get("complete")) and (run_dir / "trajectory.tum").is_file()


def run_sweep(
    spec: SweepSpec,
    out_root: Path,
    backend: Backend,
    progress: Progress | None = None,
    tasks: list[Task] | None = None,
    grid_keys: list[str] | None = None,
) -> SweepOutcome:
    """Run every unfinished task of ``spec`` (or the given ``tasks``) and write results.csv,
    summary.md and the plots into ``out_root`` (``grid_keys``: the parameter columns, default
    the grid's keys)."""
    tasks = _unique(tasks if tasks is not None else expand(spec))
    out_root.mkdir(parents=True, exist_ok=True)
    previous = {r["key"]: r for r in read_results(out_root)}
    rows: dict[str, dict[str, Any]] = {}
    for t in tasks:
        if t.key in previous and _finished(previous[t.key], out_root):
            same = {"log": t.label, "estimator": t.estimator, "seed": t.seed, "perturbation": t.perturbation}
            rows[t.key] = {**previous[t.key], **same, "params": dict(t.params)}
    pending = [t for t in tasks if t.key not in rows]
    outcome = SweepOutcome(skipped=len(rows))
    grid_keys = list(spec.grid or {}) if grid_keys is None else grid_keys
    failed = [0]
    written = [0.0]

    def on_row(row: dict[str, Any]) -> None:
        rows[row["key"]] = row
        failed[0] += row["status"] != "ok"
        outcome.ran += 1
        if time.monotonic() - written[0] >= WRITE_EVERY_S:  # a long sweep: not a rewrite per task
            write_results(out_root, [rows[t.key] for t in tasks if t.key in rows], grid_keys)
            written[0] = time.monotonic()
        if progress is not None:
            progress(len(rows), 0, failed[0])

    if progress is not None:
        progress(len(rows), 0, 0)
    try:
        if pending:
            run = _run_pool if backend.processes else _run_ray
            run(
                pending,
                out_root,
                backend,
                on_row,
                lambda running: _tick(progress, len(rows), running, failed),
            )
    finally:
        outcome.rows = [rows[t.key] for t in tasks if t.key in rows]
        write_results(out_root, outcome.rows, grid_keys)
    write_outputs(out_root, outcome.rows, grid_keys)
    return outcome


def _tick(progress: Progress | None, done: int, running: int, failed: list[int]) -> None:
    if progress is not None:
        progress(done, running, failed[0])


def _unique(tasks: list[Task]) -> list[Task]:
    seen: dict[str, Task] = {}
    for t in tasks:
        seen.setdefault(t.key, t)
    return list(seen.values())


def _failed_row(task: Task, out_root: Path, message: str) -> dict[str, Any]:
    from slam2d.sweep.execute import RUNS, task_row

    return task_row(task, out_root / RUNS / task.run_name, message, 0.0, 0.0, "")


# --- the process pool --------------------------------------------------------------------------


def _pool_init(env: dict[str, str]) -> None:
    os.environ.update(env)


def _pool_task(task: dict[str, Any], out_root: str) -> dict[str, Any]:
    return run_task(Task.from_dict(task), out_root)


def _run_pool(
    tasks: list[Task],
    out_root: Path,
    backend: Backend,
    on_row: Callable[[dict[str, Any]], None],
    tick: Callable[[int], None],
) -> None:
    import multiprocessing

    ctx = multiprocessing.get_context("spawn")
    pool = ProcessPoolExecutor(  # one process per task, as on Ray (max_calls=1 there)
        backend.processes,
        mp_context=ctx,
        initializer=_pool_init,
        initargs=(_worker_env(),),
        max_tasks_per_child=1,
    )
    futures: dict[Future[dict[str, Any]], Task] = {
        pool.submit(_pool_task, t.as_dict(), str(out_root)): t for t in tasks
    }
    try:
        while futures:
            tick(min(len(futures), backend.processes))
            done, _ = wait(list(futures), timeout=0.5, return_when=FIRST_COMPLETED)
            for fut in done:
                task = futures.pop(fut)
                try:
                    on_row(fut.result())
                except BrokenProcessPool:
                    on_row(_failed_row(task, out_root, "a worker process died (no retries without Ray)"))
                except Exception as exc:
                    on_row(_failed_row(task, out_root, f"{type(exc).__name__}: {exc}"))
    except BaseException:
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown(wait=True)


# --- Ray ---------------------------------------------------------------------------------------


def import_ray() -> Any:
    try:
        import ray
    except ImportError:
        raise SweepError(
            "the Ray backend needs Ray: pip install 'slam2d[sweep]' (or use --local-processes N)"
        ) from None
    return ray


def _check_reachable(address: str) -> None:
    """A ``HOST:PORT`` address must accept a connection (Ray itself retries for minutes)."""
    host, sep, port = address.rpartition(":")
    if not sep or not port.isdigit() or "://" in address:
        return  # auto, ray://..., or a form Ray resolves itself
    try:
        with socket.create_connection((host or "127.0.0.1", int(port)), timeout=5.0):
            pass
    except OSError as exc:
        raise SweepError(f"cannot reach the Ray head at {address}: {exc.strerror or exc}") from None


@contextmanager
def ray_session(backend: Backend) -> Iterator[Any]:
    """Ray for ``backend``: this process's session if it has one, else a new one (a local Ray,
    or the cluster at ``backend.address``), shut down at the end."""
    ray = import_ray()
    started = _ray_init(ray, backend)
    try:
        yield ray
    finally:
        if started:
            ray.shutdown()


def _ray_init(ray: Any, backend: Backend) -> bool:
    """Start or join Ray unless this process is already connected; True when started here."""
    if ray.is_initialized():
        return False
    if backend.address:
        _check_reachable(backend.address)
    kw: dict[str, Any] = {
        "include_dashboard": False,
        "log_to_driver": False,
        "logging_level": logging.ERROR,
        "runtime_env": {"env_vars": _worker_env()},
    }
    if backend.address:
        kw["address"] = backend.address
    else:
        kw.update(num_cpus=backend.num_cpus or os.cpu_count() or 1, _node_ip_address="127.0.0.1")
        kw["object_store_memory"] = OBJECT_STORE_MB * 1024 * 1024
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    try:
        ray.init(**kw)
    except (ConnectionError, RuntimeError, ValueError) as exc:
        where = backend.address or "a local Ray"
        raise SweepError(f"cannot start or join {where}: {str(exc).splitlines()[0]}") from None
    return True


def _ray_remote(ray: Any, retries: int) -> Any:
    def sweep_task(task: dict[str, Any], out_root: str) -> dict[str, Any]:
        return run_task(Task.from_dict(task), out_root)

    # max_calls=1: a fresh worker process per task, so that a task's peak memory is its own (a
    # long-lived worker keeps the heap and the compiled kernels of the tasks before it: the
    # peaks crept from 0.9 to 1.9 GB over one benchmark) and a task cannot leak into the next
    return ray.remote(max_retries=retries, num_cpus=1, scheduling_strategy="SPREAD", max_calls=1)(sweep_task)


def _ray_slots(ray: Any) -> int:
    return max(1, int(ray.cluster_resources().get("CPU", 1)))


def _run_ray(
    tasks: list[Task],
    out_root: Path,
    backend: Backend,
    on_row: Callable[[dict[str, Any]], None],
    tick: Callable[[int], None],
) -> None:
    with ray_session(backend) as ray:
        fn = _ray_remote(ray, backend.retries)
        refs = {fn.remote(t.as_dict(), str(out_root.resolve())): t for t in tasks}
        slots = _ray_slots(ray)
        try:
            for ref, row in _ray_results(ray, refs, out_root, lambda n: tick(min(n, slots))):
                del ref
                on_row(row)
        except BaseException:
            for ref in refs:
                ray.cancel(ref, force=True)
            raise


def _ray_results(
    ray: Any, refs: dict[Any, Task], out_root: Path, tick: Callable[[int], None]
) -> Iterator[tuple[Any, dict[str, Any]]]:
    """(ref, row) as tasks finish; a task that failed for good (its worker died more often than
    the retries allow, or it raised) gives a failed row."""
    while refs:
        tick(len(refs))
        ready, _ = ray.wait(list(refs), num_returns=1, timeout=0.5)
        for ref in ready:
            task = refs.pop(ref)
            try:
                row = ray.get(ref)
            except ray.exceptions.RayError as exc:
                lines = [ln for ln in str(exc).splitlines() if ln.strip()]
                row = _failed_row(task, out_root, f"{type(exc).__name__}: {lines[-1] if lines else exc}")
            yield ref, row
