"""Benchmark: time per scan and peak memory against log length and against map area (simulated logs).

Run by hand:  python benchmarks/scaling.py [--lengths 600,3600,14400] [--tiles 4]
              [--areas 1,2,4] [--area-length 600] [--estimators graph,rbpf] [--threads 2]
              [--out DIR] [--markdown FILE]
              python benchmarks/scaling.py --quick        (60 s and 300 s logs: checks the script)

The logs come from ``slam2d simulate`` in the office building of ``sim.office_tiles`` x
``sim.office_tiles`` floors of 30 m x 20 m (``--tiles 4``: 120 m x 80 m), exploring at the
default 0.5 m/s with scans at 10 Hz (``sim.steps`` = length x 10), one simulation per (tiles,
length), kept under ``--out`` and reused when the folder is given again.

Each run is a child process (``--child``) that streams the log as ``slam2d run`` does (frames
read as the estimator asks for them), runs the estimator over its first ``WARMUP_SCANS`` scans
once and throws that away (numba's kernels load outside the timing), then streams the whole log
to a fresh estimator through :func:`slam2d.pipeline.run_estimator` with an ``on_progress`` callback that notes
``time.perf_counter()`` and the resident memory every ``RECORD_EVERY`` scans; ``result()`` (the
graph's final optimisation) is timed apart. The parent takes the child's wall time, CPU time and
peak RSS from ``os.wait4``. Reported per run: time per scan in the first and the last tenth of the
log (and in the first and the last simulated hour for logs of 2 h or more), the process's peak
RSS, the RSS after the warm-up, and the most the RSS grew while the timed
estimator ran (the estimator's own memory). Times
are also given in units of the reference workload (``benchlib.UNIT_CODE``, timed at the start and
the end; their mean is the unit).

Issue 16's bars: on the 4 h log, time per scan in the last hour <= 1.5 x the first hour, and peak
RSS <= 2 x the 1 h log's.
"""

from __future__ import annotations

import argparse
import ctypes
import gc
import json
import math
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
from benchlib import markdown_table, reference_unit, run_measured, thread_env

RATE_HZ = 10.0
RECORD_EVERY = 100
"""Scans between two time / memory records in the child (fewer on logs of under 10,000 scans, so
that every log has at least 100 records)."""
WARMUP_SCANS = 200
"""Scans of a throwaway run before the timed one: numba's kernels are loaded (or compiled) outside
the first window and outside the memory baseline."""
WINDOWS = 10
HOUR_S = 3600.0
GROWTH_BAR = 1.5
RSS_BAR = 2.0


def rss_mb() -> float:
    """The process's resident memory now (MiB), from ``/proc/self/statm``."""
    with open("/proc/self/statm") as f:
        pages = int(f.read().split()[1])
    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


def release_freed_memory() -> None:
    """Collect garbage and hand freed heap pages back to the system (glibc ``malloc_trim``), so
    that the RSS after reading the log is what the log holds, not what parsing it left free."""
    gc.collect()
    try:
        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except (OSError, AttributeError):
        pass


def child(log: Path, truth: Path, estimator: str, result: Path) -> None:
    """Run ``estimator`` over ``log`` in this process and write the records to ``result``."""
    import itertools

    from slam2d.api import config
    from slam2d.estimators import make_estimator
    from slam2d.io.logs import open_log
    from slam2d.io.trajectory import read_tum
    from slam2d.pipeline import run_estimator
    from slam2d.reporting import score

    cfg = config([f"estimator={estimator}"])
    t0 = time.perf_counter()
    run_estimator(make_estimator(cfg), itertools.islice(open_log(log, trajectory=False), WARMUP_SCANS))
    t_warmup = time.perf_counter() - t0
    t_read = 0.0  # the log is streamed: read as the estimator asks for frames
    release_freed_memory()
    rss_log = rss_mb()
    data = open_log(log)
    est = make_estimator(cfg)
    every = RECORD_EVERY
    records: list[tuple[int, float, float]] = [(0, time.perf_counter(), rss_mb())]
    stamps: list[float] = []

    def frames() -> Any:
        for f in data:
            if not stamps:
                stamps.append(f.stamp)
            yield f
        stamps.append(f.stamp)

    last = [0, time.perf_counter()]

    def on_progress(n: int, _est: Any) -> None:
        last[0], last[1] = n, time.perf_counter()
        if n % every == 0:
            records.append((n, last[1], rss_mb()))

    out = run_estimator(est, frames(), on_progress=on_progress)
    n_frames = out.processed
    if records[-1][0] != n_frames:
        records.append((n_frames, float(last[1]), rss_mb()))
    t_loop_end = time.perf_counter()
    assert out.result is not None
    # run_estimator calls result() after the loop: the time from the last frame to its return
    # run_estimator calls result() after the loop: the time from the last frame to its return
    t_final = t_loop_end - float(last[1])
    metrics = score(out.result.trajectory, data.odometry_trajectory(), None, read_tum(truth))
    t_end = time.perf_counter()
    result.write_text(
        json.dumps(
            {
                "scans": n_frames,
                "duration_s": stamps[-1] - stamps[0],
                "read_s": t_read,
                "warmup_s": t_warmup,
                "loop_s": out.wall_s,
                "final_s": t_final,
                "score_s": t_end - t_loop_end,
                "rss_after_read_mb": rss_log,
                "records": records,
                "threads_used": getattr(out, "threads", None),
                "ate_m": metrics["ate"]["trans_rmse_m"],
                "ate_odometry_m": metrics["ate_odometry"]["trans_rmse_m"],
                "stats": {k: v for k, v in out.result.stats.items() if isinstance(v, int | float)},
            }
        )
    )


def simulate(out: Path, tiles: int, length_s: float) -> dict[str, Any]:
    """The simulated log of ``length_s`` seconds in a building of ``tiles`` x ``tiles`` floors."""
    d = out / f"sim-t{tiles}-{int(length_s)}s"
    steps = round(length_s * RATE_HZ)
    info = d / "simulated.json"
    if info.exists() and json.loads(info.read_text()).get("steps") == steps:
        return json.loads(info.read_text())
    sets = [f"sim.office_tiles={tiles}", f"sim.steps={steps}", f"sim.rate_hz={RATE_HZ}"]
    cmd = [sys.executable, "-m", "slam2d.cli", "simulate", "--out", str(d)]
    for s in sets:
        cmd += ["--set", s]
    m = run_measured(cmd)
    if m.returncode != 0:
        sys.exit(f"scaling: {' '.join(cmd)} failed:\n{m.stderr[-2000:]}")
    rec = {
        "dir": str(d),
        "steps": steps,
        "tiles": tiles,
        "area_m2": 600.0 * tiles * tiles,
        "sim_wall_s": m.wall_s,
        "sim_rss_mb": m.peak_rss_mb,
        "log_mb": (d / "log.clf").stat().st_size / 2**20,
    }
    info.write_text(json.dumps(rec))
    return rec


def per_scan_ms(records: list[list[float]], lo: float, hi: float) -> float:
    """Mean wall time per scan (ms) between the records nearest scan ``lo`` and scan ``hi``."""
    ns = [r[0] for r in records]
    i = min(range(len(ns)), key=lambda k: abs(ns[k] - lo))
    j = min(range(len(ns)), key=lambda k: abs(ns[k] - hi))
    if j <= i:
        return float("nan")
    return 1000.0 * (records[j][1] - records[i][1]) / (records[j][0] - records[i][0])


def run_case(sim: dict[str, Any], estimator: str, threads: int, out: Path) -> dict[str, Any]:
    """One child run on a simulated log; the figures of the row."""
    d = Path(sim["dir"])
    res = out / f"run-{d.name}-{estimator}-t{threads}.json"
    cmd = [sys.executable, str(Path(__file__).resolve()), "--child", str(d / "log.clf")]
    cmd += ["--truth", str(d / "truth.tum"), "--estimator", estimator, "--result", str(res)]
    env = thread_env(threads)
    m = run_measured(cmd, env)
    row: dict[str, Any] = {
        "estimator": estimator,
        "threads": threads,
        "tiles": sim["tiles"],
        "area_m2": sim["area_m2"],
        "wall_s": m.wall_s,
        "cpu_s": m.cpu_s,
        "peak_rss_mb": m.peak_rss_mb,
        "sim_wall_s": sim["sim_wall_s"],
        "log_mb": sim["log_mb"],
    }
    if m.returncode != 0:
        tail = (m.stderr or m.stdout).strip().splitlines()
        row["error"] = tail[-1] if tail else f"exit {m.returncode}"
        return row
    r = json.loads(res.read_text())
    n, rec = r["scans"], r["records"]
    row.update({k: r[k] for k in ("scans", "duration_s", "read_s", "loop_s", "final_s", "ate_m")})
    row["ate_odometry_m"] = r["ate_odometry_m"]
    row["rss_after_read_mb"] = r["rss_after_read_mb"]
    row["threads_used"] = r.get("threads_used")
    row["estimator_growth_mb"] = max(x[2] for x in rec) - r["rss_after_read_mb"]
    row["ms_per_scan"] = 1000.0 * r["loop_s"] / n
    row["first_ms"] = per_scan_ms(rec, 0, n / WINDOWS)
    row["last_ms"] = per_scan_ms(rec, n - n / WINDOWS, n)
    row["last_over_first"] = row["last_ms"] / row["first_ms"]
    if r["duration_s"] >= 2 * HOUR_S - 1:
        h = HOUR_S * RATE_HZ
        row["first_hour_ms"] = per_scan_ms(rec, 0, h)
        row["last_hour_ms"] = per_scan_ms(rec, n - h, n)
        row["last_hour_over_first"] = row["last_hour_ms"] / row["first_hour_ms"]
    row["window_ms"] = [per_scan_ms(rec, k * n / WINDOWS, (k + 1) * n / WINDOWS) for k in range(WINDOWS)]
    row["x_realtime"] = r["duration_s"] / m.wall_s
    return row


def fmt(v: Any, digits: int = 2) -> str:
    if v is None:
        return "—"
    if isinstance(v, float):
        return "—" if math.isnan(v) else f"{v:,.{digits}f}"
    return str(v)


HEADER = [
    "estimator",
    "world m²",
    "length s",
    "scans",
    "wall s",
    "wall units",
    "x real time",
    "ms/scan",
    "first 10 % ms/scan",
    "last 10 % ms/scan",
    "last / first",
    "last h / first h",
    "final s",
    "peak RSS MB",
    "RSS after warm-up MB",
    "estimator growth MB",
    "ATE m (odometry)",
]


def table(rows: list[dict[str, Any]], unit: float) -> str:
    body = []
    for r in rows:
        if "error" in r:
            body.append([r["estimator"], fmt(r["area_m2"], 0), "—", "failed: " + r["error"]])
            continue
        body.append(
            [
                r["estimator"],
                fmt(r["area_m2"], 0),
                fmt(r["duration_s"], 0),
                fmt(r["scans"]),
                fmt(r["wall_s"], 1),
                fmt(r["wall_s"] / unit, 1),
                fmt(r["x_realtime"], 1),
                fmt(r["ms_per_scan"]),
                fmt(r["first_ms"]),
                fmt(r["last_ms"]),
                fmt(r["last_over_first"]),
                fmt(r.get("last_hour_over_first")),
                fmt(r["final_s"], 1),
                fmt(r["peak_rss_mb"], 0),
                fmt(r["rss_after_read_mb"], 0),
                fmt(r["estimator_growth_mb"], 0),
                f"{r['ate_m']:.3f} ({r['ate_odometry_m']:.2f})",
            ]
        )
    return markdown_table(HEADER, body)


def checks(rows: list[dict[str, Any]]) -> list[str]:
    """Issue 16's bars on the length rows: the last hour against the first on the longest log of
    2 h or more, and the longest log's peak RSS against the 1 h log's (else the shortest's)."""
    lines = []
    by_est: dict[str, list[dict[str, Any]]] = {}
    for r in rows:
        if "error" not in r:
            by_est.setdefault(r["estimator"], []).append(r)
    for est, rs in by_est.items():
        rs = sorted(rs, key=lambda r: r["duration_s"])
        longest = rs[-1]
        ratio = longest.get("last_hour_over_first", longest["last_over_first"])
        what = "last hour / first hour" if "last_hour_over_first" in longest else "last 10 % / first 10 %"
        ok = "PASS" if ratio <= GROWTH_BAR else "FAIL"
        lines.append(
            f"{ok}  {est}, {longest['duration_s']:.0f} s log: time per scan {what} "
            f"{ratio:.2f} <= {GROWTH_BAR}"
        )
        if len(rs) > 1:
            ref = min(rs[:-1], key=lambda r: abs(r["duration_s"] - HOUR_S))
            q = longest["peak_rss_mb"] / ref["peak_rss_mb"]
            ok = "PASS" if q <= RSS_BAR else "FAIL"
            lines.append(
                f"{ok}  {est}: peak RSS {longest['duration_s']:.0f} s log / {ref['duration_s']:.0f} s log "
                f"{longest['peak_rss_mb']:.0f} / {ref['peak_rss_mb']:.0f} MB = {q:.2f} <= {RSS_BAR} "
                f"(estimator growth {longest['estimator_growth_mb']:.0f} / "
                f"{ref['estimator_growth_mb']:.0f} MB)"
            )
    if any(r["duration_s"] < 4 * HOUR_S - 1 for r in rows if "error" not in r) and not any(
        r.get("duration_s", 0) >= 4 * HOUR_S - 1 for r in rows
    ):
        lines.append("(no 4 h log in this run: the issue's bars are stated for the 4 h log)")
    return lines


def parse_list(text: str, kind: type = float) -> list[Any]:
    try:
        return [kind(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"want a comma list, got {text!r}") from None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--lengths", type=parse_list, default=[600.0, 3600.0, 14400.0], help="log lengths, s")
    ap.add_argument("--tiles", type=int, default=4, help="building of N x N floors for the lengths")
    ap.add_argument("--areas", type=lambda s: parse_list(s, int), default=[1, 2, 4], help="tiles, for area")
    ap.add_argument("--area-length", type=float, default=600.0, help="log length (s) of the area runs")
    ap.add_argument(
        "--estimators", type=lambda s: parse_list(s, str), default=["graph"], help="e.g. graph,rbpf"
    )
    ap.add_argument("--threads", type=int, default=2, help="kernel threads of the runs (benchlib.thread_env)")
    ap.add_argument("--quick", action="store_true", help="60 s and 300 s logs, areas 1,2 at 60 s")
    ap.add_argument("--out", type=Path, default=None, help="simulated logs and results (default: temporary)")
    ap.add_argument("--markdown", type=Path, default=None, help="also write the tables here (markdown)")
    ap.add_argument("--child", type=Path, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--truth", type=Path, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--estimator", default="graph", help=argparse.SUPPRESS)
    ap.add_argument("--result", type=Path, default=None, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child is not None:
        child(a.child, a.truth, a.estimator, a.result)
        return
    if a.quick:
        a.lengths, a.areas, a.area_length = [60.0, 300.0], [1, 2], 60.0
    out = a.out or Path(tempfile.mkdtemp(prefix="slam2d-scaling-"))
    out.mkdir(parents=True, exist_ok=True)

    unit_start = reference_unit()
    print(f"reference unit at the start: {unit_start:.3f} s", flush=True)
    length_rows, area_rows = [], []
    for est in a.estimators:
        for length in a.lengths:
            sim = simulate(out, a.tiles, length)
            print(f"simulated {length:.0f} s, {sim['area_m2']:.0f} m²: {sim['sim_wall_s']:.0f} s", flush=True)
            length_rows.append(run_case(sim, est, a.threads, out))
            print(json.dumps(length_rows[-1]), flush=True)
        for tiles in a.areas:
            sim = simulate(out, tiles, a.area_length)
            area_rows.append(run_case(sim, est, a.threads, out))
            print(json.dumps(area_rows[-1]), flush=True)
    unit_end = reference_unit()
    unit = 0.5 * (unit_start + unit_end)
    units_line = f"unit: {unit:.3f} s (start {unit_start:.3f} s, end {unit_end:.3f} s)"
    t_len = table(length_rows, unit)
    t_area = table(area_rows, unit)
    lines = checks(length_rows)
    text = (
        f"{units_line}; {a.threads} numba thread(s)\n\n"
        f"Against log length ({a.tiles} x {a.tiles} floors, {600 * a.tiles**2:,} m²):\n\n{t_len}\n\n"
        f"Against map area ({a.area_length:.0f} s logs):\n\n{t_area}\n\n" + "\n".join(f"- {x}" for x in lines)
    )
    print()
    print(text)
    (out / "scaling.json").write_text(
        json.dumps({"unit_s": unit, "lengths": length_rows, "areas": area_rows}, indent=1)
    )
    if a.markdown is not None:
        a.markdown.write_text(text + "\n")
    print(f"\nsimulated logs and scaling.json in {out}")


if __name__ == "__main__":
    main()
