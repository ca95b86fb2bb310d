"""The sweep file, the tasks it expands to, and the sweep without Ray (local processes)."""

from __future__ import annotations

import csv
import shutil
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from slam2d.cli import app
from slam2d.sweep import runner as sweep_runner
from slam2d.sweep.results import read_results
from slam2d.sweep.runner import Backend, run_sweep
from slam2d.sweep.spec import load_sweep, parse_sweep
from slam2d.sweep.tasks import expand
from tests.cli_helpers import one_line_error
from tests.sweep.conftest import sweep_yaml

runner = CliRunner()

ISSUE_FORM = """\
logs:
  - path: {data}/mit-csail.clf
    relations: {data}/mit-csail.relations
  - path: {data}/radish/seattle.log.gz
    truth: {data}/radish/seattle.ref.tum
estimators: [graph, rbpf]
grid:
  graph.loop_radius: [2.0, 3.0]
seeds: [0, 1]
"""


def test_the_issue_form_expands_and_a_grid_key_of_another_estimator_is_left_empty(
    data_dir: Path, tmp_path: Path
) -> None:
    spec = parse_sweep(ISSUE_FORM.format(data=data_dir), "s.yaml", tmp_path)
    tasks = expand(spec)
    # graph: 2 logs x 2 radii x 2 seeds; rbpf: the radius does not apply, 2 logs x 2 seeds
    assert len(tasks) == 12
    rbpf = [t for t in tasks if t.estimator == "rbpf"]
    assert len(rbpf) == 4 and all(t.params == {} for t in rbpf)
    assert len({t.key for t in tasks}) == 12
    from slam2d.sweep.execute import task_row
    from slam2d.sweep.results import write_results

    rows = [task_row(t, tmp_path / "none", None, 0.0, 0.0, "") for t in tasks]
    write_results(tmp_path, rows, ["graph.loop_radius"])
    with open(tmp_path / "results.csv", newline="") as f:
        got = list(csv.DictReader(f))
    for col in ("log", "estimator", "seed", "graph.loop_radius", "status", "trans_mean_m", "rot_mean_deg"):
        assert col in got[0]
    for col in ("ate_rmse_m", "wall_s", "peak_rss_mb", "run_dir"):
        assert col in got[0]
    assert {r["graph.loop_radius"] for r in got if r["estimator"] == "rbpf"} == {""}
    assert {r["graph.loop_radius"] for r in got if r["estimator"] == "graph"} == {"2.0", "3.0"}


def test_the_key_follows_the_log_bytes_the_config_and_the_seed(data_dir: Path, tmp_path: Path) -> None:
    log = tmp_path / "mit.clf"
    shutil.copy(data_dir / "mit-csail.clf", log)
    text = f"logs:\n  - path: {log}\ngrid:\n  graph.node_distance: [0.25]\nseeds: [0, 1]\n"
    a = [t.key for t in expand(parse_sweep(text, "s.yaml", tmp_path))]
    assert a == [t.key for t in expand(parse_sweep(text, "s.yaml", tmp_path))]
    assert len(set(a)) == 2  # the seed
    other = [t.key for t in expand(parse_sweep(text.replace("0.25", "0.3"), "s.yaml", tmp_path))]
    assert not set(a) & set(other)
    with open(log, "a") as f:
        f.write("\n")
    assert not set(a) & {t.key for t in expand(parse_sweep(text, "s.yaml", tmp_path))}


CORRUPT = [
    ("logs:\n  - path: {mit}\nfoo: 1\n", ":3: key 'foo': unknown key"),
    ("logs:\n  - path: {mit}\n    relation: x\n", ":3: key 'logs.0.relation': unknown key"),
    ("logs:\n  - path: {missing}\n", ":2: key 'logs.0.path'"),
    ("logs:\n  - path: {mit}\ngrid: {{}}\n", ":3: key 'grid': "),
    ("logs:\n  - path: {mit}\ngrid:\n  graph.node_distance: []\n", ":4: key 'grid.graph.node_distance'"),
    ("logs:\n  - path: {mit}\ngrid:\n  graph.nope: [1]\n", ":4: key 'grid.graph.nope'"),
    ("logs:\n  - path: {mit}\ngrid:\n  graph.node_distance: [abc]\n", ":4: key 'grid.graph.node_distance'"),
    ("logs:\n  - path: {mit}\nestimators: [graph, ekf]\n", ":3: key 'estimators"),
    ("logs: []\n", ":1: key 'logs'"),
    ("logs:\n  - path: {mit}\n    max_scans: 0\n", ":3: key 'logs.0.max_scans'"),
]


@pytest.mark.parametrize(("text", "needle"), CORRUPT)
def test_a_corrupt_sweep_file_is_one_line_before_any_task(
    data_dir: Path, tmp_path: Path, text: str, needle: str
) -> None:
    f = tmp_path / "bad.yaml"
    f.write_text(text.format(mit=data_dir / "mit-csail.clf", missing=tmp_path / "nope.clf"))
    out = tmp_path / "out"
    res = runner.invoke(app, ["sweep", str(f), "--out", str(out), "--local-processes", "1"])
    line = one_line_error(res)
    assert line.startswith(f"error: {f}") and needle in line, line
    assert not out.exists()  # nothing started


def test_without_ray_the_ray_backend_is_one_line(
    monkeypatch: pytest.MonkeyPatch, data_dir: Path, office: Path, tmp_path: Path
) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    f = tmp_path / "s.yaml"
    f.write_text(sweep_yaml(data_dir, office, "  graph.node_distance: [0.25]", "[0]"))
    res = runner.invoke(app, ["sweep", str(f), "--out", str(tmp_path / "out")])
    assert "--local-processes" in one_line_error(res)


def test_local_processes_run_the_sweep_without_ray_and_equal_slam2d_run(
    monkeypatch: pytest.MonkeyPatch, office: Path, tmp_path: Path
) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)
    f = tmp_path / "s.yaml"
    f.write_text(
        f"logs:\n  - path: {office / 'log.clf'}\n    truth: {office / 'truth.tum'}\n"
        "grid:\n  graph.node_distance: [0.2, 0.3]\nseeds: [3]\n"
        "perturbations:\n  - {skip_scans: 5}\n"
    )
    out = tmp_path / "out"
    res = runner.invoke(app, ["sweep", str(f), "--out", str(out), "--local-processes", "2"])
    assert res.exit_code == 0, res.output
    rows = read_results(out)
    assert [r["status"] for r in rows] == ["ok", "ok"]
    assert {r["perturbation"] for r in rows} == {"skip_scans=5"}
    for r in rows:
        alone = tmp_path / f"alone-{r['graph.node_distance']}"
        args = ["run", str(office / "log.clf"), "--out", str(alone), "--truth", str(office / "truth.tum")]
        args += ["--estimator", "graph", "--set", f"graph.node_distance={r['graph.node_distance']}"]
        args += ["--set", "perturb.skip_scans=5", "--set", "seed=3"]
        assert runner.invoke(app, args).exit_code == 0
        assert (out / r["run_dir"] / "trajectory.tum").read_bytes() == (alone / "trajectory.tum").read_bytes()
    assert (out / "summary.md").is_file() and (out / "error_vs_graph.node_distance.png").is_file()


def test_ctrl_c_leaves_a_valid_results_csv_and_is_one_line(
    monkeypatch: pytest.MonkeyPatch, office: Path, tmp_path: Path
) -> None:
    f = tmp_path / "s.yaml"
    f.write_text(
        f"logs:\n  - path: {office / 'log.clf'}\n    truth: {office / 'truth.tum'}\n"
        "grid:\n  graph.node_distance: [0.2, 0.25, 0.3]\n"
    )
    spec = load_sweep(f)
    out = tmp_path / "out"

    def stop_after_first(done: int, running: int, failed: int) -> None:
        if done >= 1:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(spec, out, Backend(processes=1), stop_after_first)
    rows = read_results(out)
    assert len(rows) == 1 and rows[0]["status"] == "ok"

    def interrupted(*args: object, **kwargs: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(sweep_runner, "run_sweep", interrupted)
    res = runner.invoke(app, ["sweep", str(f), "--out", str(out), "--local-processes", "1"])
    assert res.exit_code == 130
    lines = [ln for ln in res.output.splitlines() if ln.startswith("interrupted")]
    assert len(lines) == 1 and "holds the 1 finished tasks" in lines[0]


def test_two_backends_at_once_is_an_error(tmp_path: Path, data_dir: Path) -> None:
    f = tmp_path / "s.yaml"
    f.write_text(f"logs:\n  - path: {data_dir / 'mit-csail.clf'}\n")
    res = runner.invoke(
        app, ["sweep", str(f), "-o", str(tmp_path / "o"), "--local-processes", "2", "--address", "auto"]
    )
    assert "exclude each other" in one_line_error(res)


def test_an_unreachable_ray_head_is_one_line_at_once(data_dir: Path, office: Path, tmp_path: Path) -> None:
    import socket

    with socket.socket() as s:  # a port that nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    f = tmp_path / "s.yaml"
    f.write_text(sweep_yaml(data_dir, office, "  graph.node_distance: [0.25]", "[0]"))
    res = runner.invoke(
        app, ["sweep", str(f), "--out", str(tmp_path / "out"), "--address", f"127.0.0.1:{port}"]
    )
    assert f"cannot reach the Ray head at 127.0.0.1:{port}" in one_line_error(res)
    assert not (tmp_path / "out" / "results.csv").exists()
