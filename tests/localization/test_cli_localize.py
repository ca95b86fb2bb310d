"""``slam2d localize`` on a simulated log: outputs, determinism and one-line errors for bad input."""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path

import pytest
from typer.testing import CliRunner

from slam2d.cli import app
from tests.cli_helpers import one_line_error

runner = CliRunner()


@pytest.fixture(scope="module")
def world(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("loc")
    res = runner.invoke(app, ["simulate", "--out", str(d / "sim"), "--set", "sim.steps=600"])
    assert res.exit_code == 0, res.output
    res = runner.invoke(app, ["run", str(d / "sim" / "log.clf"), "--scans", ":400", "--out", str(d / "A")])
    assert res.exit_code == 0, res.output
    return d


def _loc(world: Path, out: str, *extra: str) -> object:
    args = ["localize", str(world / "sim" / "log.clf"), "--map", str(world / "A"), "--out", str(world / out)]
    return runner.invoke(app, [*args, "--scans", "400:", *extra])


def test_localize_writes_its_outputs_and_is_deterministic(world: Path) -> None:
    res = _loc(world, "L1", "--truth", str(world / "sim" / "truth.tum"))
    assert res.exit_code == 0, res.output
    for name in ("trajectory.tum", "map.png", "config.yaml", "report.json"):
        assert (world / "L1" / name).is_file()
    rep = json.loads((world / "L1" / "report.json").read_text())
    assert rep["status"] == "complete" and rep["processed_scans"] == 200
    assert rep["localization"]["converged_at_scan"] is not None
    assert len(rep["localization"]["particles_per_scan"]) == 200
    assert "ate" in rep["metrics"]
    res2 = _loc(world, "L2", "--truth", str(world / "sim" / "truth.tum"))
    assert res2.exit_code == 0, res2.output
    assert (world / "L1" / "trajectory.tum").read_text() == (world / "L2" / "trajectory.tum").read_text()


@pytest.mark.parametrize("pose", ["1,2", "1,2,3,4", "a,b,c", "1,nan,0", "1,inf,0", ""])
def test_bad_initial_pose_is_one_line(world: Path, pose: str) -> None:
    line = one_line_error(_loc(world, "Lbad", "--initial-pose", pose))
    assert "--initial-pose" in line


def test_initial_pose_outside_the_map(world: Path) -> None:
    assert "--initial-pose" in one_line_error(_loc(world, "Lout", "--initial-pose", "1e6,0,0"))


def test_bad_config_value_is_one_line(world: Path) -> None:
    assert "localize.max_particles" in one_line_error(
        _loc(world, "Lcfg", "--set", "localize.max_particles=5")
    )


def test_broken_map_yaml(world: Path, tmp_path: Path) -> None:
    y = tmp_path / "m.yaml"
    y.write_text("image: [unclosed\n")
    args = ["localize", str(world / "sim" / "log.clf"), "--map", str(y), "--out", str(tmp_path / "o")]
    assert "m.yaml" in one_line_error(runner.invoke(app, args))


def test_map_image_missing(world: Path, tmp_path: Path) -> None:
    y = tmp_path / "m.yaml"
    y.write_text("image: gone.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n")
    args = ["localize", str(world / "sim" / "log.clf"), "--map", str(y), "--out", str(tmp_path / "o")]
    assert "gone.pgm" in one_line_error(runner.invoke(app, args))


def test_run_folder_without_a_map(world: Path, tmp_path: Path) -> None:
    d = tmp_path / "run"
    d.mkdir()
    (d / "trajectory.tum").write_text("")
    args = ["localize", str(world / "sim" / "log.clf"), "--map", str(d), "--out", str(tmp_path / "o")]
    assert "map.yaml" in one_line_error(runner.invoke(app, args))


def _digest(folder: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir())}


def test_a_graph_run_folder_is_tracked_by_the_graph_and_never_written(world: Path) -> None:
    before = _digest(world / "A")
    res = _loc(world, "G1", "--truth", str(world / "sim" / "truth.tum"))
    assert res.exit_code == 0, res.output
    loc = json.loads((world / "G1" / "report.json").read_text())["localization"]
    assert loc["tracking"] == "graph" and loc["freeze_map"] is True and loc["frozen_nodes"] > 0
    assert loc["sessions_started_at_scans"] == [loc["converged_at_scan"]]
    assert _digest(world / "A") == before


def test_the_map_image_path_for_a_ros_map_or_when_switched_off(world: Path) -> None:
    args = ["localize", str(world / "sim" / "log.clf"), "--map", str(world / "A" / "map.yaml")]
    res = runner.invoke(app, [*args, "--scans", "400:", "--out", str(world / "R1")])
    assert res.exit_code == 0, res.output
    assert json.loads((world / "R1" / "report.json").read_text())["localization"]["tracking"] == "map image"
    res = _loc(world, "R2", "--set", "localize.graph_tracking=false")
    assert res.exit_code == 0, res.output
    assert json.loads((world / "R2" / "report.json").read_text())["localization"]["tracking"] == "map image"


def _last_pose(folder: Path) -> list[float]:
    row = [float(v) for v in (folder / "trajectory.tum").read_text().split("\n")[-2].split()]
    x, y, qz, qw = row[1], row[2], row[6], row[7]
    return [x, y, 2.0 * math.atan2(qz, qw)]


def test_initial_pose_is_checked_against_the_map(world: Path) -> None:
    x, y, yaw = _last_pose(world / "A")  # scan 399 of the map's own run
    base = ["localize", str(world / "sim" / "log.clf"), "--map", str(world / "A"), "--scans", "399:"]
    res = runner.invoke(app, [*base, "--out", str(world / "I1"), "--initial-pose", f"{x},{y},{yaw}"])
    assert res.exit_code == 0, res.output
    loc = json.loads((world / "I1" / "report.json").read_text())["localization"]
    assert loc["initial_pose_accepted"] is True and loc["converged_at_scan"] == 0
    kid = f"{x + 10.0},{y},{yaw}"
    res = runner.invoke(app, [*base, "--out", str(world / "I2"), "--initial-pose", kid])
    assert res.exit_code == 0, res.output
    loc = json.loads((world / "I2" / "report.json").read_text())["localization"]
    assert loc["initial_pose_accepted"] is False and loc["initial_pose_fit"] < 0.5
