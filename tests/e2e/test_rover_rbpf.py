"""The rover log (breezy-exp2.dat, no ground truth) mapped with the RBPF at its defaults."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from slam2d.analysis.map_quality import closest_revisit, endpoint_hit_fraction, render_map
from slam2d.config import build_config
from slam2d.io.logs import read_log
from slam2d.pipeline import make_estimator, run_estimator


def test_rover_log_rbpf_map_is_consistent(data_dir: Path) -> None:
    log = read_log(data_dir / "breezy-exp2.dat")
    cfg = build_config(overrides=["estimator=rbpf"])
    outcome = run_estimator(make_estimator(cfg), log.frames)
    assert outcome.processed == len(log.frames) == 641
    poses = outcome.result.trajectory.poses
    odom = np.array([f.odom for f in log.frames])
    length = float(np.sum(np.hypot(*np.diff(poses[:, :2], axis=0).T)))
    # PF SLAM and the wheels both give 44.5-45.1 m
    assert 42.0 < length < 52.0
    est_map = render_map(log.frames, poses, cfg.grid, cfg.laser)
    odo_map = render_map(log.frames, odom, cfg.grid, cfg.laser)
    est_hit = endpoint_hit_fraction(est_map, log.frames, poses, cfg.laser, tol_cells=1)
    odo_hit = endpoint_hit_fraction(odo_map, log.frames, odom, cfg.laser, tol_cells=1)
    est_exact = endpoint_hit_fraction(est_map, log.frames, poses, cfg.laser)
    odo_exact = endpoint_hit_fraction(odo_map, log.frames, odom, cfg.laser)
    print(f"path {length:.2f} m, end points on walls {est_hit:.3f} (odometry {odo_hit:.3f}), "
          f"exact cell {est_exact:.3f} (odometry {odo_exact:.3f})")  # fmt: skip
    assert est_hit >= 0.87 and est_hit >= odo_hit + 0.05
    assert est_exact >= odo_exact + 0.05
    # the log never returns to where it was: no loop to measure
    assert closest_revisit(poses, 150)[0] > 1.0
