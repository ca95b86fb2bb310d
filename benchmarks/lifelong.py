"""Benchmark: continue mapping and pruning on every log of the data folder.

Run by hand:  python benchmarks/lifelong.py [--logs intel mit acapulco fhw seattle] [--out DIR]
              [--skip-again]

For each log (default estimator, default settings, one ``slam2d run`` per step in a child
process):

1. ``whole``: the whole log, the reference figure;
2. ``first``: its first half (``--scans :N/2``);
3. ``continued``: the second half (``--scans N/2:``) continued from ``first`` with global
   localization (no initial pose): the continued map's figure over the whole log, how far the
   session start landed from ``whole``'s pose at that scan, and the ratio to ``whole``;
4. ``again`` (unless ``--skip-again``): the whole log continued over ``whole`` itself, placed by
   ``--initial-pose`` (``whole``'s first pose), pruning on: local maps kept before and after, and
   the second pass's figure.

Relations logs are scored by the mean translational relations error, keyframe logs
(radish/*.log.gz) by the SE(2)-aligned ATE RMSE against their reference trajectory. The table
printed at the end is the one in docs/lifelong.md.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from slam2d.geometry import between, compose

sys.path.insert(0, str(Path(__file__).resolve().parent))
from benchlib import data_dir, figure, logs


def slam2d(*args: str) -> tuple[dict[str, Any], float]:
    """One ``slam2d run`` in a child process: its report.json and wall time (s)."""
    t0 = time.perf_counter()
    cmd = [sys.executable, "-m", "slam2d", "run", *args]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=None)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed:\n{proc.stderr[-2000:]}")
    out = Path(args[args.index("--out") + 1])
    return json.loads((out / "report.json").read_text()), wall


def tum_poses(path: Path) -> np.ndarray:
    a = np.loadtxt(path, comments="#")
    return np.column_stack([a[:, 1], a[:, 2], 2.0 * np.arctan2(a[:, 6], a[:, 7])])


def one_log(name: str, log: Path, score: list[str], out: Path, again: bool) -> dict[str, Any]:
    whole, t_whole = slam2d(str(log), "--out", str(out / "whole"), *score)
    n = int(whole["processed_scans"])
    half = n // 2
    slam2d(str(log), "--scans", f":{half}", "--out", str(out / "first"))
    cont, t_cont = slam2d(
        str(log), "--scans", f"{half}:", "--continue", str(out / "first"), "--out", str(out / "cont"), *score
    )
    ref = tum_poses(out / "whole" / "trajectory.tum")
    start = np.array(cont["session_start"]["pose"])
    # where the second half starts in the first half's own frame: its last pose moved by the
    # whole run's step between the two scans
    expected = compose(tum_poses(out / "first" / "trajectory.tum")[-1], between(ref[half - 1], ref[half]))
    row: dict[str, Any] = {
        "log": name,
        "whole": figure(whole),
        "continued": figure(cont),
        "ratio": figure(cont) / figure(whole),
        "start_error_m": float(np.hypot(*(start[:2] - expected[:2]))),
        "probe_scans": cont["session_start"].get("probe_scans"),
        "wall_whole_s": t_whole,
        "wall_continued_s": t_cont,
    }
    if again:
        p = ref[0]
        rep, _ = slam2d(
            str(log), "--continue", str(out / "whole"), "--out", str(out / "again"),
            f"--initial-pose={p[0]},{p[1]},{p[2]}", *score,
        )  # fmt: skip
        row["maps_before"] = whole["estimator_stats"]["local_maps_kept"]
        row["maps_after"] = rep["estimator_stats"]["local_maps_kept"]
        row["maps_made"] = rep["estimator_stats"]["local_maps"]
        row["again"] = figure(rep)
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--logs", nargs="*", default=None)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--skip-again", action="store_true")
    a = ap.parse_args()
    out = a.out or Path(tempfile.mkdtemp(prefix="slam2d-lifelong-"))
    available = logs(data_dir())
    rows = []
    for name in a.logs or list(available):
        log, score = available[name]
        row = one_log(name, log, score, out / name, not a.skip_again)
        rows.append(row)
        print(json.dumps(row), flush=True)
    print("\n| log | whole (m) | first half + continued (m) | ratio | session start error (m) | "
          "local maps kept: once / twice (made) | second pass (m) |")  # fmt: skip
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        maps = f"{r['maps_before']} / {r['maps_after']} ({r['maps_made']})" if "maps_after" in r else "-"
        again = f"{r['again']:.4f}" if "again" in r else "-"
        print(
            f"| {r['log']} | {r['whole']:.4f} | {r['continued']:.4f} | {r['ratio']:.3f} | "
            f"{r['start_error_m']:.3f} | {maps} | {again} |"
        )
    print(f"\nrun folders in {out}")


if __name__ == "__main__":
    main()
