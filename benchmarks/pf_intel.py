"""Benchmark: PF SLAM throughput (scans/s) on the Intel log for 1, 30 and 100 particles.

Run by hand:  python benchmarks/pf_intel.py [--scans N] [--particles 1 30 100]

Prints, for each particle count, wall time, scans/s, the ratio against the 1-particle baseline
measured in the same run, and the relations error of the run. Data from ../shared/data or
$SLAM2D_DATA.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

from slam2d.analysis.metrics import relations_error
from slam2d.config import build_config
from slam2d.filters.pf_slam import ParticleFilterSlam
from slam2d.io.logs import read_log
from slam2d.io.relations import read_relations
from slam2d.pipeline import run_estimator


def data_dir() -> Path:
    env = os.environ.get("SLAM2D_DATA")
    return Path(env) if env else Path(__file__).resolve().parents[1].parent / "shared" / "data"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--scans", type=int, default=None, help="only the first N scans")
    ap.add_argument("--particles", type=int, nargs="+", default=[1, 30, 100])
    args = ap.parse_args()
    d = data_dir()
    t0 = time.perf_counter()
    log = read_log(d / "intel.bag")
    print(f"read {len(log.frames)} scans in {time.perf_counter() - t0:.1f} s")
    rel = read_relations(d / "intel.relations")
    frames = log.frames if args.scans is None else log.frames[: args.scans]
    # Warm the numba kernels so compilation is not timed.
    run_estimator(ParticleFilterSlam(build_config(None, ["pf.n_particles=2"])), frames[:20])
    base = None
    print(f"{'particles':>9} {'wall s':>8} {'scans/s':>8} {'x baseline':>10} {'trans m':>8} {'rot deg':>8}")
    for n in args.particles:
        cfg = build_config(None, [f"pf.n_particles={n}"])
        out = run_estimator(ParticleFilterSlam(cfg), frames)
        rate = out.scans_per_s
        base = rate if base is None else base
        t_end = out.result.trajectory.stamps[-1]
        keep = (rel.t1 <= t_end) & (rel.t2 <= t_end)
        err = relations_error(out.result.trajectory, type(rel)(rel.t1[keep], rel.t2[keep], rel.delta[keep]))
        print(
            f"{n:>9} {out.wall_s:>8.1f} {rate:>8.1f} {rate / base:>10.3f} "
            f"{err.trans_mean:>8.4f} {np.degrees(err.rot_mean):>8.3f}"
        )


if __name__ == "__main__":
    main()
