"""Overhead of the live view (``slam2d run LOG --view``) and of the MCAP recording (``--record``).

    python benchmarks/live_view.py [--log intel] [--max-scans 1500] [--repeats 3] [--record]

Runs ``slam2d run`` on the first ``--max-scans`` scans of the log without and with ``--view``
(and, with ``--record``, with ``--record run.mcap``), interleaved (plain, view, plain, view, ...)
so that a busy machine slows both alike, each in a fresh child process with one kernel thread.
The time compared is the run loop's wall time from report.json (``wall_time_s``: reading,
estimating, the view's drawing or the recording; not the process start or the final writes).
Prints the median of each, the share of its run loop that the drawing or recording took
(``phase_s.view_and_record``, measured inside the run, so it holds on a busy machine too) and
the ratio of the medians (which a busy machine blurs). Without a ``DISPLAY`` it starts its own Xvfb.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from benchlib import data_dir, markdown_table

LOGS = {"intel": "intel.bag", "mit": "mit-csail.clf"}


def start_xvfb() -> tuple[subprocess.Popen[bytes] | None, str]:
    """A private Xvfb and its DISPLAY, or (None, the current DISPLAY)."""
    if os.environ.get("DISPLAY"):
        return None, os.environ["DISPLAY"]
    exe = shutil.which("Xvfb")
    if exe is None:
        sys.exit("live_view: no DISPLAY and no Xvfb (apt-get install xvfb)")
    r, w = os.pipe()
    proc = subprocess.Popen([exe, "-displayfd", str(w), "-screen", "0", "1280x1024x24"], pass_fds=(w,))
    os.close(w)
    with os.fdopen(r) as f:
        return proc, ":" + f.readline().strip()


def one_run(log: Path, max_scans: int, extra: list[str], env: dict[str, str], out: Path) -> dict[str, float]:
    cmd = [
        sys.executable,
        "-m",
        "slam2d.cli",
        "run",
        str(log),
        "--out",
        str(out),
        "--max-scans",
        str(max_scans),
    ]
    subprocess.run([*cmd, *extra], env=env, check=True, capture_output=True, timeout=3600)
    rep = json.loads((out / "report.json").read_text())
    return {"wall": float(rep["wall_time_s"]), "view": float(rep["phase_s"].get("view_and_record", 0.0))}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--log", choices=sorted(LOGS), default="intel")
    ap.add_argument("--max-scans", type=int, default=1500)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--record", action="store_true", help="also time --record run.mcap")
    args = ap.parse_args()
    log = data_dir() / LOGS[args.log]
    xvfb, display = start_xvfb()
    env = dict(os.environ, DISPLAY=display, NUMBA_NUM_THREADS="1", SLAM2D_THREADS="1")
    modes: dict[str, list[str]] = {"plain": [], "--view": ["--view"]}
    times: dict[str, list[dict[str, float]]] = {m: [] for m in modes}
    try:
        with tempfile.TemporaryDirectory() as tmp:
            if args.record:
                modes["--record"] = ["--record", str(Path(tmp) / "run.mcap")]
                times["--record"] = []
            for k in range(args.repeats):
                for mode, extra in modes.items():
                    r = one_run(log, args.max_scans, extra, env, Path(tmp) / f"{mode}-{k}")
                    times[mode].append(r)
                    print(f"  {mode:9s} run {k + 1}: {r['wall']:.2f} s (drawing/recording {r['view']:.2f} s)")
    finally:
        if xvfb is not None:
            xvfb.terminate()
    base = statistics.median(t["wall"] for t in times["plain"])
    rows = []
    for mode in modes:
        med = statistics.median(t["wall"] for t in times[mode])
        own = statistics.median(t["view"] for t in times[mode])
        share = statistics.median(t["view"] / t["wall"] for t in times[mode])
        rows.append([mode, f"{med:.2f}", f"{own:.2f}", f"{100 * share:.1f} %", f"{med / base:.3f}"])
    print(f"\n{args.log}, first {args.max_scans} scans, median of {args.repeats} interleaved runs:\n")
    print(
        markdown_table(
            ["run", "run loop wall time (s)", "of it drawing / recording (s)", "share", "ratio to plain"],
            rows,
        )
    )


if __name__ == "__main__":
    main()
