"""``slam2d localize`` on a simulated log: outputs, determinism and one-line errors for bad input."""

from __future__ import annotations

import json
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
