"""Localization on the Intel split: map the first half (scans :6815) with the graph estimator,
then localize the second half (or ``--start``/``--stop``) globally for seeds 0, 1, 2, and from a
kidnapped start (the whole-log graph pose at the first scan moved 10 m in x), and print the
convergence scan, the error against the whole-log graph estimate, the relations error from the
converged scan on, and the speed.

    python benchmarks/localize_intel.py [--data DIR] [--work DIR] [--start 6815] [--stop N]
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

from slam2d.config import load_config
from slam2d.io.logs import read_log
from slam2d.io.maps import read_ros_map
from slam2d.io.relations import read_relations
from slam2d.io.run_output import write_run
from slam2d.io.trajectory import read_tum
from slam2d.localization.likelihood_field import build_likelihood_field
from slam2d.localization.session import localize_frames
from slam2d.pipeline import make_estimator, run_estimator
from slam2d.reporting import score
from slam2d.types import Trajectory


def _graph_run(frames: list, out: Path) -> None:
    if (out / "map.yaml").is_file():
        return
    cfg = load_config(None)
    outcome = run_estimator(make_estimator(cfg), frames)
    write_run(out, outcome.result, cfg, {"status": "complete"})


def main() -> None:
    ap = argparse.ArgumentParser()
    default_data = os.environ.get("SLAM2D_DATA", str(Path(__file__).resolve().parents[2] / "shared" / "data"))
    ap.add_argument("--data", default=default_data)
    ap.add_argument("--work", default="/tmp/slam2d-localize-bench")
    ap.add_argument("--start", type=int, default=6815)
    ap.add_argument("--stop", type=int, default=None)
    a = ap.parse_args()
    work = Path(a.work)
    log = read_log(Path(a.data) / "intel.bag")
    rel = read_relations(Path(a.data) / "intel.relations")
    _graph_run(log.frames[:6815], work / "A")
    _graph_run(log.frames, work / "W")
    state, spec = read_ros_map(work / "A" / "map.yaml")
    whole = read_tum(work / "W" / "trajectory.tum")
    frames = log.frames[a.start : a.stop]
    ref = whole.poses[a.start : a.start + len(frames)]
    cases = [("global", s, None) for s in (0, 1, 2)] + [("kidnapped", 0, ref[0] + [10.0, 0.0, 0.0])]
    cases.append(("initial pose", 0, ref[0]))
    print(f"scans {a.start}:{a.stop} ({len(frames)})")
    for name, seed, pose in cases:
        cfg = load_config(None, [f"seed={seed}"])
        lc = cfg.localize
        fld = build_likelihood_field(state, spec, lc.sigma_hit, lc.z_hit, lc.z_rand, 80.0, lc.max_dist)
        t0 = time.perf_counter()
        res = localize_frames(frames, fld, cfg, pose)
        wall = time.perf_counter() - t0
        err = np.hypot(*(res.trajectory.poses[:, :2] - ref[:, :2]).T)
        c = res.converged_at_scan
        line = f"{name:13s} seed {seed}: converged at {c}, {len(frames) / wall:.0f} scans/s"
        if c is not None:
            t = res.trajectory
            m = score(Trajectory(t.stamps[c:], t.poses[c:]), log.odometry_trajectory(), rel)
            ok = float((err[c:] < 0.2).mean())
            line += f", error at it {err[c]:.3f} m, within 0.2 m after it {100 * ok:.1f} %"
            line += f", relations {m['relations']['trans_mean_m']:.4f} m"
        print(line, flush=True)


if __name__ == "__main__":
    main()
