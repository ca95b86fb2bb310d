"""Rover log (breezy-exp2.dat) figures: the RBPF against PF SLAM and raw wheel odometry.

Run by hand:  python benchmarks/rover_rbpf.py [--out docs/figures] [--seeds 0 1 2]

For each estimator (and odometry alone): wall time, scans/s, path length, the fraction of
scan end points on occupied cells of the map rendered from its trajectory with every scan
(exact cell and within one cell), and the closest revisit (m) of two poses at least 150 scans
apart (the log never comes back to where it was, so loop consistency cannot be measured on
it). Wall times are on this machine, in the same run; each is printed as a ratio to PF SLAM's
mean. With ``--out`` the RBPF map is written as ``rover_rbpf.png`` (map with trajectory,
under 200 KB) and every scan rendered at the RBPF trajectory as ``rover_rbpf_all_scans.png``.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

from slam2d.analysis.map_quality import closest_revisit, endpoint_hit_fraction, render_map
from slam2d.config import build_config
from slam2d.io.logs import read_log
from slam2d.pipeline import make_estimator, run_estimator


def data_dir() -> Path:
    env = os.environ.get("SLAM2D_DATA")
    return Path(env) if env else Path(__file__).resolve().parents[1].parent / "shared" / "data"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", type=Path, default=None, help="folder for rover_rbpf.png")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    args = ap.parse_args()
    log = read_log(data_dir() / "breezy-exp2.dat")
    frames = log.frames
    odom = np.array([f.odom for f in frames])
    rows = []
    base = build_config()
    results = {"odometry": (odom, 0.0)}
    for est in ("pf", "rbpf"):
        for seed in args.seeds:
            cfg = build_config(overrides=[f"estimator={est}", f"seed={seed}"])
            t0 = time.perf_counter()
            outcome = run_estimator(make_estimator(cfg), frames)
            wall = time.perf_counter() - t0
            results[f"{est} seed {seed}"] = (outcome.result.trajectory.poses, wall)
            if est == "rbpf" and seed == args.seeds[0] and args.out is not None:
                from slam2d.io.maps import write_png

                args.out.mkdir(parents=True, exist_ok=True)
                grid = outcome.result.grid
                poses = outcome.result.trajectory.poses
                write_png(
                    args.out / "rover_rbpf.png", grid.probability_with_unknown(), grid.spec, poses[:, :2]
                )
                full = render_map(frames, poses, base.grid, base.laser)
                write_png(
                    args.out / "rover_rbpf_all_scans.png",
                    full.probability_with_unknown(),
                    full.spec,
                    poses[:, :2],
                )
    for name, (poses, wall) in results.items():
        grid = render_map(frames, poses, base.grid, base.laser)
        length = float(np.sum(np.hypot(*np.diff(poses[:, :2], axis=0).T)))
        hit0 = endpoint_hit_fraction(grid, frames, poses, base.laser, tol_cells=0)
        hit1 = endpoint_hit_fraction(grid, frames, poses, base.laser, tol_cells=1)
        revisit = closest_revisit(poses, 150)[0]
        rows.append((name, wall, length, hit0, hit1, revisit))
    pf_wall = np.mean([r[1] for r in rows if r[0].startswith("pf")])
    print(f"{'run':<14} {'wall s':>7} {'scans/s':>8} {'/pf':>5} {'path m':>7} {'hit':>6} {'hit±1':>6} "
          f"{'revisit m':>9}")  # fmt: skip
    for name, wall, length, h0, h1, rv in rows:
        sps = len(frames) / wall if wall > 0 else float("nan")
        ratio = wall / pf_wall if wall > 0 else float("nan")
        print(f"{name:<14} {wall:7.1f} {sps:8.1f} {ratio:5.2f} {length:7.2f} {h0:6.3f} {h1:6.3f} "
              f"{rv:9.2f}")  # fmt: skip


if __name__ == "__main__":
    main()
