"""Benchmark: every estimator on every log in the data folder under perturbations; worst and median.

Run by hand:  python benchmarks/robustness.py [--estimators graph pf rbpf] [--logs mit acapulco ...]
              [--perturbations base seed1 seed2 late] [--jobs 1] [--out DIR] [--set key=value ...]

A whole-log figure that swings with the random seed, the last bits of the ranges (another
CPU's float rounding does no more) or where the log starts is luck, not accuracy. Each
(estimator, log, perturbation) is one ``slam2d run`` with the defaults plus:

| name | settings |
|---|---|
| base | ``seed=0`` |
| seed1 | ``seed=1``, ``perturb.range_jitter=0.001`` (1 mm Gaussian jitter drawn from seed 1) |
| seed2 | ``seed=2``, ``perturb.range_jitter=0.001`` |
| late | ``perturb.skip_scans=7`` (the log started 7 scans late) |
| nano | ``seed=13``, ``perturb.range_jitter=1e-9`` (1 nm: float rounding's size) |

Relations logs (Intel, MIT CSAIL) are scored by the mean translational / rotational relations
error (Kümmerle et al. 2009); keyframe logs (radish/*.log.gz) by the SE(2)-aligned ATE RMSE
against their reference trajectory. Raw odometry's figure is printed beside each row. The
table printed at the end is the one in docs/benchmarks.md ("Robustness"); every run's output
folder stays under ``--out``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from slam2d.sensors.perturb import ROBUSTNESS_PERTURBATIONS as PERTURBATIONS

sys.path.insert(0, str(Path(__file__).resolve().parent))
from benchlib import data_dir, logs


def run_one(log: Path, score: list[str], estimator: str, sets: list[str], out: Path) -> dict[str, Any]:
    """One ``slam2d run`` in a child process; returns the figures of its report.json."""
    cmd = [sys.executable, "-m", "slam2d.cli", "run", str(log), "--out", str(out), "--estimator", estimator]
    cmd += score
    for s in sets:
        cmd += ["--set", s]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        tail = (proc.stderr or proc.stdout).strip().splitlines()
        return {"error": tail[-1] if tail else f"exit {proc.returncode}", "wall_s": wall}
    report = json.loads((out / "report.json").read_text())
    m = report["metrics"]
    kind, trans, rot, odo = (
        ("relations", "trans_mean_m", "rot_mean_deg", "relations_odometry")
        if "relations" in m
        else ("ate", "trans_rmse_m", "rot_rmse_deg", "ate_odometry")
    )
    return {
        "metric": kind,
        "trans": m[kind][trans],
        "rot_deg": m[kind][rot],
        "odometry": m[odo][trans],
        "wall_s": wall,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--estimators", nargs="+", default=["graph", "pf", "rbpf"])
    ap.add_argument("--logs", nargs="+", default=None, help="log names (default: every log)")
    ap.add_argument("--perturbations", nargs="+", default=list(PERTURBATIONS), choices=list(PERTURBATIONS))
    ap.add_argument("--jobs", type=int, default=1, help="runs at a time (each is one process)")
    ap.add_argument("--out", type=Path, default=Path("out/robustness"))
    ap.add_argument("--set", dest="sets", action="append", default=[], help="extra key=value for every run")
    args = ap.parse_args()
    available = logs(data_dir())
    names = args.logs or list(available)
    jobs = [(e, n, p) for e in args.estimators for n in names for p in args.perturbations]

    def work(job: tuple[str, str, str]) -> tuple[tuple[str, str, str], dict[str, Any]]:
        e, n, p = job
        log, score = available[n]
        res = run_one(log, score, e, PERTURBATIONS[p] + args.sets, args.out / e / n / p)
        line = (
            res.get("error")
            or f"{res['trans']:.4f} m / {res['rot_deg']:.3f} deg (odometry {res['odometry']:.3f})"
        )
        print(f"{e:6s} {n:9s} {p:6s} {line}  [{res['wall_s']:.0f} s]", flush=True)
        return job, res

    with ThreadPoolExecutor(max_workers=max(args.jobs, 1)) as pool:
        results = dict(pool.map(work, jobs))

    print()
    print("| estimator | log | metric | worst | median | per perturbation | odometry | wall s (median) |")
    print("|---|---|---|---|---|---|---|---|")
    for e in args.estimators:
        for n in names:
            rows = [results[(e, n, p)] for p in args.perturbations]
            ok = [r for r in rows if "error" not in r]
            if not ok:
                print(f"| {e} | {n} | — | failed | | {rows[0].get('error')} | | |")
                continue
            trans = np.array([r["trans"] for r in ok])
            rot = np.array([r["rot_deg"] for r in ok])
            each = ", ".join(
                f"{p} {r['trans']:.3f}" if "error" not in r else f"{p} failed"
                for p, r in zip(args.perturbations, rows, strict=True)
            )
            metric = "relations m / deg" if ok[0]["metric"] == "relations" else "ATE RMSE m / deg"
            print(
                f"| {e} | {n} | {metric} | {trans.max():.4f} / {rot.max():.3f} | "
                f"{np.median(trans):.4f} / {np.median(rot):.3f} | {each} | {ok[0]['odometry']:.3f} | "
                f"{np.median([r['wall_s'] for r in ok]):.0f} |"
            )


if __name__ == "__main__":
    main()
