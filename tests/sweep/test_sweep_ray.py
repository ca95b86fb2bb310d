"""``slam2d sweep`` on a local Ray of 2 CPUs: every row equals ``slam2d run`` of its combination
alone, a rerun does no work, and a worker killed mid-task (SIGKILL) loses only that attempt.

One Ray session serves the whole file (Ray starts in seconds), on one xdist worker.
"""

from __future__ import annotations

import json
import logging
import os
import signal
import subprocess
import sys
import threading
from collections.abc import Iterator
from pathlib import Path

import pytest
import ray
from typer.testing import CliRunner

from slam2d.cli import app
from slam2d.sweep.results import read_results
from slam2d.sweep.runner import Backend, run_sweep
from slam2d.sweep.spec import load_sweep
from slam2d.sweep.tasks import expand
from tests.sweep.conftest import MIT_SCANS, office_yaml, sweep_yaml

pytestmark = pytest.mark.xdist_group("ray")

runner = CliRunner()
GRID = "  graph.node_distance: [0.2, 0.25, 0.3]"


@pytest.fixture(scope="module")
def local_ray() -> Iterator[None]:
    """A local Ray of 2 CPUs (small object store, no dashboard), shared by the file's tests."""
    env = {k: os.environ.get(k, "1") for k in ("NUMBA_NUM_THREADS", "SLAM2D_THREADS")}
    ray.init(
        num_cpus=2,
        include_dashboard=False,
        object_store_memory=100 * 1024 * 1024,
        log_to_driver=False,
        logging_level=logging.ERROR,
        runtime_env={"env_vars": env},
        _node_ip_address="127.0.0.1",
    )
    yield
    ray.shutdown()


@pytest.fixture(scope="module")
def swept(local_ray: None, data_dir: Path, office: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """2 logs (MIT CSAIL's first scans, the simulated office) x 3 node distances x 2 seeds."""
    d = tmp_path_factory.mktemp("sweep")
    (d / "sweep.yaml").write_text(sweep_yaml(data_dir, office, GRID))
    res = runner.invoke(app, ["sweep", str(d / "sweep.yaml"), "--out", str(d / "out")])
    assert res.exit_code == 0, res.output
    assert "12 tasks: 12 run, 0 already done, 0 failed (local Ray)" in res.output
    return d


def _run_alone(row: dict[str, str], data_dir: Path, office: Path, out: Path) -> list[str]:
    """The ``slam2d run`` arguments of one row's combination."""
    if row["log"] == "office":
        args = ["run", str(office / "log.clf"), "--truth", str(office / "truth.tum")]
    else:
        args = ["run", str(data_dir / "mit-csail.clf"), "--relations", str(data_dir / "mit-csail.relations")]
        args += ["--max-scans", str(MIT_SCANS)]
    args += ["--out", str(out), "--estimator", row["estimator"]]
    return [
        *args,
        "--set",
        f"graph.node_distance={row['graph.node_distance']}",
        "--set",
        f"seed={row['seed']}",
    ]


def test_every_row_equals_slam2d_run_of_its_combination(
    swept: Path, data_dir: Path, office: Path, tmp_path: Path
) -> None:
    rows = read_results(swept / "out")
    assert len(rows) == 12 and {r["status"] for r in rows} == {"ok"}
    assert {(r["log"], r["graph.node_distance"], r["seed"]) for r in rows} == {
        (log, v, s) for log in ("mit-csail.clf", "office") for v in ("0.2", "0.25", "0.3") for s in ("0", "1")
    }
    for i, row in enumerate(rows):
        alone = tmp_path / f"alone{i}"
        res = runner.invoke(app, _run_alone(row, data_dir, office, alone))
        assert res.exit_code == 0, res.output
        run_dir = swept / "out" / row["run_dir"]
        assert (run_dir / "trajectory.tum").read_bytes() == (alone / "trajectory.tum").read_bytes()
        assert (run_dir / "config.yaml").read_bytes() == (alone / "config.yaml").read_bytes()
        metrics = json.loads((alone / "report.json").read_text())["metrics"]
        if row["log"] == "office":
            assert float(row["ate_rmse_m"]) == metrics["ate"]["trans_rmse_m"] and row["trans_mean_m"] == ""
        else:
            assert float(row["trans_mean_m"]) == metrics["relations"]["trans_mean_m"]
            assert float(row["rot_mean_deg"]) == metrics["relations"]["rot_mean_deg"]
        assert int(row["processed_scans"]) > 0 and float(row["peak_rss_mb"]) > 0
    # and one through the real console command, in its own process
    row = rows[0]
    alone = tmp_path / "real"
    cmd = [sys.executable, "-m", "slam2d", *_run_alone(row, data_dir, office, alone)]
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr
    run_dir = swept / "out" / row["run_dir"]
    assert (run_dir / "trajectory.tum").read_bytes() == (alone / "trajectory.tum").read_bytes()
    summary = (swept / "out" / "summary.md").read_text()
    assert "| mit-csail.clf | graph |" in summary and "| office | graph |" in summary
    assert (swept / "out" / "error_vs_graph.node_distance.png").stat().st_size > 1000


def test_a_rerun_of_the_finished_sweep_does_no_work(swept: Path) -> None:
    out = swept / "out"
    before = (out / "results.csv").read_bytes()
    attempts = {p.name: p.read_text() for p in (out / ".attempts").iterdir()}
    res = runner.invoke(app, ["sweep", str(swept / "sweep.yaml"), "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert "12 tasks: 0 run, 12 already done" in res.output
    assert (out / "results.csv").read_bytes() == before
    assert {p.name: p.read_text() for p in (out / ".attempts").iterdir()} == attempts


def test_a_failed_task_is_run_again_on_the_rerun(swept: Path) -> None:
    out = swept / "out"
    rows = read_results(out)
    victim = rows[3]
    (out / victim["run_dir"] / "report.json").unlink()  # as if that run had not finished
    res = runner.invoke(app, ["sweep", str(swept / "sweep.yaml"), "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert "12 tasks: 1 run, 11 already done" in res.output
    assert read_results(out)[3]["trans_mean_m"] == victim["trans_mean_m"]


def test_a_killed_worker_loses_only_its_task(local_ray: None, office: Path, tmp_path: Path) -> None:
    f = tmp_path / "sweep.yaml"
    f.write_text(office_yaml(office, "  graph.node_distance: [0.25, 0.3]"))
    spec = load_sweep(f)
    tasks = expand(spec)
    victim = tasks[1]
    out = tmp_path / "out"
    (out / ".hold").mkdir(parents=True)
    (out / ".hold" / victim.key).write_text("")  # the victim's task waits here until released
    done: dict[str, object] = {}
    sweep = threading.Thread(target=lambda: done.update(o=run_sweep(spec, out, Backend(retries=2))))
    sweep.start()
    attempts = out / ".attempts" / victim.key
    for _ in range(2400):  # at most 2 min for the worker to start the task
        if attempts.is_file() and attempts.read_text().endswith("\n"):
            break
        threading.Event().wait(0.05)
    pid = int(attempts.read_text().split()[0])
    assert pid != os.getpid()
    (out / ".hold" / victim.key).unlink()
    os.kill(pid, signal.SIGKILL)
    sweep.join(timeout=300)
    assert not sweep.is_alive()
    rows = read_results(out)
    assert len(rows) == 4 and {r["status"] for r in rows} == {"ok"}, rows
    pids = [int(line.split()[0]) for line in attempts.read_text().splitlines()]
    assert len(pids) == 2 and pids[0] == pid and pids[1] != pid  # retried in another worker
    outcome = run_sweep(spec, out, Backend())
    assert outcome.ran == 0 and outcome.skipped == 4
