"""``slam2d remap``: rebuild a demo run's map with every method, score it against the truth world,
and one-line errors for missing folders, missing trajectories, moved logs and bad methods."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from typer.testing import CliRunner

from slam2d.analysis.metrics import map_error
from slam2d.cli import app
from slam2d.io.maps import read_ros_map
from slam2d.io.world_files import load_world
from tests.cli_helpers import one_line_error

runner = CliRunner()

# error fraction of the known cells (1-cell tolerance on occupied cells) each method must beat on
# the 200-scan demo run (measured: map 0.5 %, logodds 0.05 %, counts 0.6 %, tsdf 1.7 %)
BOUNDS = {"map": 0.012, "logodds": 0.005, "counts": 0.012, "tsdf": 0.04}


@pytest.fixture(scope="module")
def demo_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("demo")
    res = runner.invoke(app, ["demo", "--out", str(d), "--set", "sim.steps=200"])
    assert res.exit_code == 0, res.output
    return d


@pytest.mark.parametrize("method", ["map", "logodds", "tsdf", "counts"])
def test_remap_each_method(demo_dir: Path, method: str, tmp_path: Path) -> None:
    out = tmp_path / "maps"
    res = runner.invoke(app, ["remap", str(demo_dir), "--method", method, "--out", str(out)])
    assert res.exit_code == 0, res.output
    for ext in ("png", "pgm", "yaml", "json"):
        assert (out / f"map_{method}.{ext}").is_file()
    summary = json.loads((out / f"map_{method}.json").read_text())
    assert summary["scans_on_trajectory"] == 200 and 0 < summary["scans_used"] < 200
    # score the written ROS map itself against the truth
    state, spec = read_ros_map(out / f"map_{method}.yaml")
    world = load_world(demo_dir / "sim" / "world.npz")
    err = map_error(state, spec, world.occupied, world.spec, tolerance_cells=1)
    assert err.n_occupied > 300
    assert err.error_fraction < BOUNDS[method]
    assert summary["map_error"]["error_fraction"] == pytest.approx(err.error_fraction)
    if method == "tsdf":
        assert summary["surface"]["completeness"] >= 0.9 and summary["surface"]["accuracy"] >= 0.9


def test_remap_writes_into_the_run_folder_by_default(demo_dir: Path) -> None:
    res = runner.invoke(app, ["remap", str(demo_dir), "--method", "counts"])
    assert res.exit_code == 0, res.output
    assert (demo_dir / "map_counts.pgm").is_file() and (demo_dir / "map.pgm").is_file()


def test_remap_errors_are_one_line(demo_dir: Path, tmp_path: Path) -> None:
    line = one_line_error(runner.invoke(app, ["remap", str(tmp_path / "nope")]))
    assert "no such run folder" in line

    bare = tmp_path / "bare"
    bare.mkdir()
    shutil.copy(demo_dir / "config.yaml", bare / "config.yaml")
    line = one_line_error(runner.invoke(app, ["remap", str(bare)]))
    assert "trajectory.tum" in line

    moved = tmp_path / "moved"
    moved.mkdir()
    for name in ("trajectory.tum", "config.yaml"):
        shutil.copy(demo_dir / name, moved / name)
    rep = json.loads((demo_dir / "report.json").read_text())
    rep["log_path"] = str(tmp_path / "gone" / "log.clf")
    (moved / "report.json").write_text(json.dumps(rep))
    line = one_line_error(runner.invoke(app, ["remap", str(moved), "--method", "logodds"]))
    assert "moved" in line and "log.clf" in line
    ok = runner.invoke(
        app, ["remap", str(moved), "--method", "logodds", "--log", str(demo_dir / "sim" / "log.clf")]
    )
    assert ok.exit_code == 0, ok.output
    assert (moved / "map_logodds.pgm").is_file()

    line = one_line_error(runner.invoke(app, ["remap", str(demo_dir), "--method", "voxels"]))
    assert "voxels" in line
    line = one_line_error(runner.invoke(app, ["remap", str(demo_dir), "--set", "maps.map_sigma=-1"]))
    assert "maps.map_sigma" in line
