"""Benchmark: whole-log accuracy of an estimator under perturbations, and the worst case (issue 12).

Run by hand:  python benchmarks/robustness.py [--log intel] [--estimator rbpf] [--seeds 0 1 2]

Runs the estimator on the log once per perturbation: each seed in ``--seeds`` as it is, then
``perturb.skip_scans=7`` (the log started 7 scans late) and ``perturb.range_jitter=0.001`` (a
seeded 1 mm range jitter, a stand-in for another CPU's rounding), both with the first seed.
Prints, per run, the relations error (mean translational m / rotational deg) and wall time, then
the worst. Intel's RBPF (4-5 min a run on the development machine) is checked here rather than in
the test suite. Data from ../shared/data or $SLAM2D_DATA.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

from slam2d.analysis.metrics import relations_error
from slam2d.config import build_config
from slam2d.io.logs import read_log
from slam2d.io.relations import read_relations
from slam2d.pipeline import make_estimator, run_estimator
from slam2d.sensors.perturb import perturb_frames

LOGS = {"intel": ("intel.bag", "intel.relations"), "mit": ("mit-csail.clf", "mit-csail.relations")}


def data_dir() -> Path:
    env = os.environ.get("SLAM2D_DATA")
    return Path(env) if env else Path(__file__).resolve().parents[1].parent / "shared" / "data"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--log", choices=sorted(LOGS), default="intel")
    ap.add_argument("--estimator", choices=["pf", "rbpf", "graph", "multiscan"], default="rbpf")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--scans", type=int, default=None, help="only the first N scans (a smoke test)")
    ap.add_argument("--set", dest="overrides", action="append", default=[], help="extra key=value")
    args = ap.parse_args()
    d = data_dir()
    log_name, rel_name = LOGS[args.log]
    log = read_log(d / log_name)
    rel = read_relations(d / rel_name)
    s0 = args.seeds[0]
    runs = [[f"seed={s}"] for s in args.seeds]
    runs += [[f"seed={s0}", "perturb.skip_scans=7"], [f"seed={s0}", "perturb.range_jitter=0.001"]]
    print(f"{args.estimator} on {log_name}")
    print(f"{'perturbation':<40} {'trans m':>8} {'rot deg':>8} {'wall s':>8}")
    worst = 0.0
    for sets in runs:
        cfg = build_config(None, [f"estimator={args.estimator}", *args.overrides, *sets])
        frames = perturb_frames(log.frames, cfg.perturb, cfg.seed)
        frames = frames if args.scans is None else frames[: args.scans]
        t0 = time.perf_counter()
        out = run_estimator(make_estimator(cfg), frames)
        wall = time.perf_counter() - t0
        traj = out.result.trajectory
        lo, hi = traj.stamps[0] - 1e-4, traj.stamps[-1] + 1e-4
        keep = (np.minimum(rel.t1, rel.t2) >= lo) & (np.maximum(rel.t1, rel.t2) <= hi)
        err = relations_error(traj, type(rel)(rel.t1[keep], rel.t2[keep], rel.delta[keep]))
        worst = max(worst, err.trans_mean)
        print(f"{' '.join(sets):<40} {err.trans_mean:>8.4f} {np.degrees(err.rot_mean):>8.3f} {wall:>8.1f}")
    print(f"worst translational error: {worst:.4f} m")


if __name__ == "__main__":
    main()
