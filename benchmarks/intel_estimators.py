"""Benchmark: the estimators on the whole Intel log, the trunk's PF (30 particles) as baseline.

Run by hand:  python benchmarks/intel_estimators.py [--estimators pf rbpf graph] [--scans N]
              [--set key=value ...]

Each estimator runs in its own child process so that its peak memory (max RSS) is its own.
Prints wall time, scans/s, ms per processed scan (graph: per local map), peak RSS, the RBPF's
tile-map storage and the
relations error, with the PF as the baseline measured in the same run.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import resource
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
from benchlib import data_dir


def _child(estimator: str, scans: int | None, sets: list[str], q: Any) -> None:
    import numpy as np

    from slam2d.analysis.metrics import relations_error
    from slam2d.config import build_config
    from slam2d.io.logs import read_log
    from slam2d.io.relations import read_relations
    from slam2d.pipeline import make_estimator, run_estimator

    d = data_dir()
    log = read_log(d / "intel.bag")
    rel = read_relations(d / "intel.relations")
    frames = log.frames if scans is None else log.frames[:scans]
    cfg = build_config(None, [f"estimator={estimator}", "pf.n_particles=30", "rbpf.n_particles=30", *sets])
    run_estimator(make_estimator(cfg), frames[:50])  # compile the numba kernels outside the timing
    t0 = time.perf_counter()
    out = run_estimator(make_estimator(cfg), frames)
    wall = time.perf_counter() - t0
    t_end = out.result.trajectory.stamps[-1]
    keep = (rel.t1 <= t_end) & (rel.t2 <= t_end)
    err = relations_error(out.result.trajectory, type(rel)(rel.t1[keep], rel.t2[keep], rel.delta[keep]))
    stats = out.result.stats
    processed = stats.get("processed", stats.get("local_maps", stats.get("matched", len(frames))))
    q.put(
        {
            "estimator": estimator,
            "wall_s": wall,
            "scans_per_s": len(frames) / wall,
            "processed": processed,
            "ms_per_processed": 1000 * wall / max(processed, 1),
            "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
            "map_mb": stats.get("peak_map_bytes", 0) / 2**20,
            "trans_m": err.trans_mean,
            "rot_deg": float(np.degrees(err.rot_mean)),
        }
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--scans", type=int, default=None)
    ap.add_argument("--set", dest="sets", action="append", default=[])
    ap.add_argument(
        "--estimators", nargs="+", default=["pf", "rbpf", "graph"], help="the first is the baseline"
    )
    args = ap.parse_args()
    ctx = mp.get_context("spawn")
    rows = []
    for est in args.estimators:
        q = ctx.Queue()
        p = ctx.Process(target=_child, args=(est, args.scans, args.sets, q))
        p.start()
        rows.append(q.get())
        p.join()
    base = rows[0]
    print(
        f"{'estimator':>9} {'wall s':>7} {'scans/s':>8} {'processed':>9} {'ms/proc':>8} "
        f"{'RSS MB':>7} {'maps MB':>7} {'trans m':>8} {'rot deg':>8} {'x base':>7}"
    )
    for r in rows:
        print(
            f"{r['estimator']:>9} {r['wall_s']:>7.1f} {r['scans_per_s']:>8.1f} {r['processed']:>9} "
            f"{r['ms_per_processed']:>8.2f} {r['peak_rss_mb']:>7.0f} {r['map_mb']:>7.1f} "
            f"{r['trans_m']:>8.4f} {r['rot_deg']:>8.3f} {r['wall_s'] / base['wall_s']:>7.2f}"
        )


if __name__ == "__main__":
    main()
