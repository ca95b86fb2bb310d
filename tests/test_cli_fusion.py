"""CLI: simulate a multi-sensor log, run SLAM on it with --texture, and the one-line errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import yaml
from PIL import Image
from typer.testing import CliRunner

from slam2d import geometry
from slam2d.cli import app
from slam2d.io.trajectory import read_tum
from slam2d.maps.grid import GridSpec
from slam2d.sim.camera import decode_floor_position

runner = CliRunner()
SIM = [
    "--set", "sim.steps=200", "--set", "sim.seed=4", "--set", "fusion_sim.camera_hz=2",
    "--set", "camera.width=120", "--set", "camera.height=90", "--set", "camera.fx=98.4",
    "--set", "camera.fy=98.4",
]  # fmt: skip


def test_simulate_tabular_run_texture(tmp_path: Path) -> None:
    sim_dir, out_dir = tmp_path / "sim", tmp_path / "out"
    r = runner.invoke(app, ["simulate", "--format", "tabular", "--out", str(sim_dir), *SIM])
    assert r.exit_code == 0, r.output
    assert (sim_dir / "log.npz").exists() and (sim_dir / "truth.tum").exists()
    r = runner.invoke(
        app,
        [
            "run", str(sim_dir / "log.npz"), "--out", str(out_dir), "--texture",
            "--truth", str(sim_dir / "truth.tum"), *SIM,
        ],
    )  # fmt: skip
    assert r.exit_code == 0, r.output
    report = json.loads((out_dir / "report.json").read_text())
    assert report["texture"]["frames_used"] == report["texture"]["camera_frames"] >= 30
    assert report["metrics"]["ate"]["trans_rmse_m"] < 0.05
    # the written texture, georeferenced by texture.yaml: colours within one cell of their truth
    meta = yaml.safe_load((out_dir / "texture.yaml").read_text())
    img = np.asarray(Image.open(out_dir / "texture.png")).astype(np.float64)
    h, w, _ = img.shape
    spec = GridSpec(meta["resolution"], meta["origin"][0], meta["origin"][1], w, h)
    rows, cols = np.nonzero(np.any(img != 255.0, axis=2))
    cells = np.stack([cols, h - 1 - rows], axis=1)
    # the map frame is the odometry frame: it starts at the robot's first (true) world pose
    T_world_map = read_tum(sim_dir / "truth.tum").poses[0]
    centres = geometry.transform_points(T_world_map, spec.cell_to_world(cells))
    true_world = decode_floor_position(img[rows, cols], centres)
    true_pos = geometry.transform_points(geometry.inverse(T_world_map), true_world)
    within = np.all(np.abs(spec.world_to_cell(true_pos) - cells) <= 1, axis=1)
    assert rows.size > 3000
    assert within.mean() >= 0.95


def test_texture_without_camera_and_bad_log(tmp_path: Path) -> None:
    sim_dir = tmp_path / "sim"
    r = runner.invoke(app, ["simulate", "--out", str(sim_dir), "--set", "sim.steps=20"])
    assert r.exit_code == 0, r.output
    r = runner.invoke(app, ["run", str(sim_dir / "log.clf"), "--out", str(tmp_path / "o"), "--texture"])
    assert r.exit_code == 2
    assert "no camera frames in the log" in r.output and "Traceback" not in r.output
    bad = tmp_path / "bad.npz"
    np.savez(bad, encoder_t=np.array([0.0, np.nan, 2.0]))
    r = runner.invoke(app, ["run", str(bad), "--out", str(tmp_path / "o2")])
    assert r.exit_code == 2
    assert "bad.npz" in r.output and "encoder_left: missing" in r.output
    assert len(r.output.strip().splitlines()) == 1
    r = runner.invoke(app, ["simulate", "--format", "nope", "--out", str(tmp_path / "s2")])
    assert r.exit_code != 0 and "rosbag or tabular" in r.output
