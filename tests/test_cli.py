"""The command line: clean one-line errors, outputs written atomically, interrupts keep results."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from slam2d import pipeline
from slam2d.cli import app
from slam2d.io.maps import read_ros_map
from slam2d.io.trajectory import read_tum
from tests.cli_helpers import failing_after, one_line_error

runner = CliRunner()


@pytest.fixture(scope="module")
def sim_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("sim")
    res = runner.invoke(app, ["simulate", "--out", str(d), "--set", "sim.steps=300"])
    assert res.exit_code == 0, res.output
    return d


def test_config_prints_every_section_and_applies_overrides() -> None:
    res = runner.invoke(app, ["config", "--set", "pf.n_particles=77"])
    assert res.exit_code == 0
    data = yaml.safe_load(res.stdout)
    assert set(data) >= {"estimator", "seed", "grid", "laser", "motion", "pf", "sim"}
    assert data["pf"]["n_particles"] == 77


@pytest.mark.parametrize(
    ("override", "field"),
    [
        ("pf.n_particles=-3", "pf.n_particles"),
        ("grid.resolution=abc", "grid.resolution"),
        ("pf.nope=1", "pf.nope"),
    ],
)
def test_bad_config_values_giveone_line_error(override: str, field: str, tmp_path: Path) -> None:
    line = one_line_error(runner.invoke(app, ["config", "--set", override]))
    assert field in line


def test_run_writes_valid_outputs_and_evaluate_reads_them(sim_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    res = runner.invoke(
        app, ["run", str(sim_dir / "log.clf"), "--out", str(out), "--truth", str(sim_dir / "truth.tum")]
    )
    assert res.exit_code == 0, res.output
    for name in ("map.png", "map.pgm", "map.yaml", "trajectory.tum", "config.yaml", "report.json"):
        assert (out / name).stat().st_size > 0
    report = json.loads((out / "report.json").read_text())
    assert report["complete"] and report["processed_scans"] == 300
    assert report["metrics"]["ate"]["trans_rmse_m"] < 0.4 * report["metrics"]["ate_odometry"]["trans_rmse_m"]
    traj = read_tum(out / "trajectory.tum")
    assert len(traj) == 300
    state, spec = read_ros_map(out / "map.yaml")
    assert state.shape == spec.shape and (state == 1).sum() > 500
    ev = runner.invoke(
        app, ["evaluate", str(out / "trajectory.tum"), "--truth", str(sim_dir / "truth.tum"), "--json"]
    )
    assert ev.exit_code == 0, ev.output
    metrics = json.loads(ev.stdout)
    assert metrics["ate"]["trans_rmse_m"] == pytest.approx(report["metrics"]["ate"]["trans_rmse_m"], rel=1e-6)


def test_interrupt_keeps_what_was_done(
    sim_dir: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    stopping = failing_after(pipeline.make_estimator, 120, KeyboardInterrupt())
    monkeypatch.setattr(pipeline, "make_estimator", stopping)
    out = tmp_path / "out"
    res = runner.invoke(app, ["run", str(sim_dir / "log.clf"), "--out", str(out)])
    assert res.exit_code == 130
    report = json.loads((out / "report.json").read_text())
    assert report["interrupted"] is True and report["processed_scans"] == 120
    assert len(read_tum(out / "trajectory.tum")) == 120
    assert not list(out.glob("*.tmp*"))


def test_corrupt_log_givesone_line_error(tmp_path: Path) -> None:
    bad = tmp_path / "bad.clf"
    bad.write_text("FLASER 3 1.0 2.0\n")
    line = one_line_error(runner.invoke(app, ["run", str(bad), "--out", str(tmp_path / "o")]))
    assert "bad.clf" in line and "line 1" in line


def test_missing_log_and_bad_evaluate_arguments(tmp_path: Path) -> None:
    line = one_line_error(runner.invoke(app, ["run", str(tmp_path / "nope.clf"), "--out", str(tmp_path)]))
    assert "nope.clf" in line
    traj = tmp_path / "t.tum"
    traj.write_text("1.0 0 0 0 0 0 0 1\n0.5 0 0 0 0 0 0 1\n")
    line = one_line_error(runner.invoke(app, ["evaluate", str(traj), "--truth", str(traj)]))
    assert "t.tum" in line and "line 2" in line


def test_nan_ranges_are_masked_not_fatal(sim_dir: Path, tmp_path: Path) -> None:
    src = (sim_dir / "log.clf").read_text().splitlines()
    lines = []
    for ln in src:
        if ln.startswith("ROBOTLASER1") and len(lines) % 7 == 0:
            tok = ln.split()
            tok[9] = "nan"
            tok[10] = "inf"
            ln = " ".join(tok)
        lines.append(ln)
    p = tmp_path / "nan.clf"
    p.write_text("\n".join(lines) + "\n")
    res = runner.invoke(app, ["run", str(p), "--out", str(tmp_path / "o"), "--max-scans", "100"])
    assert res.exit_code == 0, res.output
    traj = read_tum(tmp_path / "o" / "trajectory.tum")
    assert np.all(np.isfinite(traj.poses))


def test_demo_command_reports_ratio_and_map_error(tmp_path: Path) -> None:
    res = runner.invoke(app, ["demo", "--out", str(tmp_path), "--set", "sim.steps=600"])
    assert res.exit_code == 0, res.output
    assert "graph / odometry" in res.stdout  # the default estimator
    report = json.loads((tmp_path / "report.json").read_text())
    m = report["metrics"]
    assert m["ate_ratio"] <= 0.4
    assert m["map_error"]["error_fraction"] <= 0.05
    assert (tmp_path / "sim" / "log.clf").exists() and (tmp_path / "map.pgm").exists()


def test_register_prints_the_icp_result(sim_dir: Path) -> None:
    res = runner.invoke(app, ["register", str(sim_dir / "log.clf"), "12", "10"])
    assert res.exit_code == 0, res.output
    for key in ("T_target_source", "inlier ratio", "residual RMS", "iterations"):
        assert key in res.stdout
    wide = runner.invoke(app, ["register", str(sim_dir / "log.clf"), "40", "10", "--wide"])
    assert wide.exit_code == 0, wide.output
    assert "correlation score" in wide.stdout


def test_register_against_truth(sim_dir: Path) -> None:
    """The printed T_target_source matches the simulator's truth between the two scans."""
    import numpy as np

    from slam2d import geometry

    truth = read_tum(sim_dir / "truth.tum").poses
    res = runner.invoke(app, ["register", str(sim_dir / "log.clf"), "25", "15", "--wide"])
    assert res.exit_code == 0, res.output
    line = next(ln for ln in res.stdout.splitlines() if "T_target_source" in ln)
    nums = [float(t) for t in line.replace("│", " ").split() if t.lstrip("+-").replace(".", "", 1).isdigit()]
    x, y, yaw = nums[0], nums[1], np.deg2rad(nums[2])
    ref = geometry.between(truth[15], truth[25])
    assert np.hypot(x - ref[0], y - ref[1]) < 0.03
    assert abs(geometry.wrap_angle(yaw - ref[2])) < np.deg2rad(0.5)


def test_register_bad_index_is_one_line(sim_dir: Path) -> None:
    line = one_line_error(runner.invoke(app, ["register", str(sim_dir / "log.clf"), "0", "5000"]))
    assert "target scan index 5000" in line
