"""Benchmark: how much faster than real time every estimator runs on every log, and in what memory.

Run by hand:  python benchmarks/speed.py [--logs intel mit ...] [--estimators graph rbpf pf multiscan]
              [--threads 1,2] [--max-scans N] [--out DIR] [--markdown FILE] [--jobs 1]

Each (threads, log, estimator) is one ``slam2d run LOG --estimator E --out DIR`` in a child
process with ``NUMBA_NUM_THREADS`` and ``SLAM2D_THREADS`` set to the thread count
(``benchlib.thread_env``: a slam2d that picks its thread count from the idle cores would
otherwise take fewer on a busy machine), scored with the log's relations or reference trajectory
(``benchlib.logs``; the rover log has none). Its wall time is the whole process (reading the log,
compiling or loading the numba kernels, the estimator, writing the outputs); CPU time (user +
sys) and peak RSS come from ``os.wait4``; report.json's ``wall_time_s`` (the estimator loop
alone) is a column of its own. The log's duration is the span of the run's trajectory.tum stamps
(so ``--max-scans`` gives the duration of the scans run), "x real time" is duration / wall.

Every time is also given in units: the reference workload of ``benchlib.UNIT_CODE`` (about
1.15 s on the 2-core development machine when quiet), timed in a fresh process at the start and
at the end of the benchmark; the mean of the two is the unit. Issue 16's bars, checked at the end:

- every log, every estimator: wall <= (duration / 20) x (unit / 2.2 s), i.e. at least 20x faster
  than real time on a machine whose unit is 2.2 s (wall in units <= duration / 44 s);
- every run: peak RSS <= 1 GB (1024 MiB);
- Intel, graph (the default): <= 6 units with 2 threads, <= 12 units with 1 thread, peak RSS
  <= 400 MB, relations <= 0.022 m;
- Intel, rbpf: <= 15 units (checked for each thread count run).

Before the timed runs every (log, estimator) runs once over its first ``WARMUP_SCANS`` scans
(untimed; ``--no-warmup`` skips it) so that numba's on-disk cache holds every kernel: a first run
in a fresh checkout compiles them, which takes minutes. Runs go one at a time by default
(``--jobs 1``): parallel runs distort each other's times.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
from benchlib import (
    ESTIMATORS,
    UNIT_REFERENCE_S,
    all_logs,
    data_dir,
    figure,
    markdown_table,
    reference_unit,
    run_measured,
    thread_env,
)

DEFAULT_ESTIMATORS = ["graph", "rbpf", "pf", "multiscan"]
REALTIME_FACTOR = 20.0
RSS_LIMIT_MB = 1024.0
INTEL_GRAPH_UNITS = {1: 12.0, 2: 6.0}
INTEL_GRAPH_RSS_MB = 400.0
INTEL_GRAPH_RELATIONS_M = 0.022
INTEL_RBPF_UNITS = 15.0
WARMUP_SCANS = 20

HEADER = [
    "threads",
    "log",
    "estimator",
    "wall s",
    "wall units",
    "CPU s",
    "CPU units",
    "estimator s",
    "estimator units",
    "peak RSS MB",
    "log duration s",
    "x real time",
    "accuracy m",
    "bar: wall units <=",
    "ok",
]


def log_duration(trajectory: Path) -> float:
    """Last minus first stamp (s) of a TUM trajectory file."""
    first = last = None
    with trajectory.open() as f:
        for line in f:
            if line.startswith("#") or not line.strip():
                continue
            t = float(line.split(maxsplit=1)[0])
            first = t if first is None else first
            last = t
    return float("nan") if first is None or last is None else last - first


def run_case(
    threads: int, name: str, log: Path, score: list[str], estimator: str, out: Path, max_scans: int | None
) -> dict[str, Any]:
    """One ``slam2d run`` in a child process; its times, memory, duration and figure."""
    cmd = [sys.executable, "-m", "slam2d.cli", "run", str(log), "--out", str(out), *ESTIMATORS[estimator]]
    if max_scans is not None:
        cmd += ["--max-scans", str(max_scans)]
    env = thread_env(threads)
    m = run_measured([*cmd, *score], env)
    if m.returncode != 0 and score and "no relation lies within" in m.stderr:
        m = run_measured(cmd, env)  # a --max-scans run that ends before the first relation: unscored
        score = []
    row: dict[str, Any] = {
        "threads": threads,
        "log": name,
        "estimator": estimator,
        "wall_s": m.wall_s,
        "cpu_s": m.cpu_s,
        "peak_rss_mb": m.peak_rss_mb,
        "out": str(out),
    }
    if m.returncode != 0:
        tail = (m.stderr or m.stdout).strip().splitlines()
        row["error"] = tail[-1] if tail else f"exit {m.returncode}"
        return row
    report = json.loads((out / "report.json").read_text())
    row["estimator_s"] = float(report["wall_time_s"])
    row["threads_used"] = report.get("threads")  # recorded by slam2d versions that choose the count
    row["processed_scans"] = int(report["processed_scans"])
    row["duration_s"] = log_duration(out / "trajectory.tum")
    row["accuracy_m"] = figure(report)
    row["metric"] = (
        "relations trans mean"
        if "relations" in (report.get("metrics") or {})
        else "ATE RMSE"
        if score
        else "none"
    )
    return row


def add_units(row: dict[str, Any], unit: float) -> None:
    """Each time of ``row`` in units, the real-time ratio and the real-time bar."""
    for key in ("wall", "cpu", "estimator"):
        if f"{key}_s" in row:
            row[f"{key}_units"] = row[f"{key}_s"] / unit
    if "duration_s" in row:
        row["x_realtime"] = row["duration_s"] / row["wall_s"]
        # wall <= (duration / 20) * (unit / 2.2 s)  <=>  wall / unit <= duration / (20 * 2.2 s)
        row["bar_units"] = row["duration_s"] / (REALTIME_FACTOR * UNIT_REFERENCE_S)
        row["realtime_ok"] = row["wall_units"] <= row["bar_units"]


def fmt(v: Any, digits: int = 2) -> str:
    if v is None:
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "**no**"
    if isinstance(v, float):
        return "—" if math.isnan(v) else f"{v:,.{digits}f}"
    return str(v)


def table_rows(rows: list[dict[str, Any]]) -> list[list[str]]:
    out = []
    for r in rows:
        if "error" in r:
            out.append(
                [fmt(r["threads"]), r["log"], r["estimator"], fmt(r["wall_s"]), "failed: " + r["error"]]
            )
            continue
        out.append(
            [
                fmt(r["threads"]),
                r["log"],
                r["estimator"],
                fmt(r["wall_s"], 1),
                fmt(r["wall_units"]),
                fmt(r["cpu_s"], 1),
                fmt(r["cpu_units"]),
                fmt(r["estimator_s"], 1),
                fmt(r["estimator_units"]),
                fmt(r["peak_rss_mb"], 0),
                fmt(r["duration_s"], 0),
                fmt(r["x_realtime"], 1),
                fmt(r["accuracy_m"], 4),
                fmt(r["bar_units"]),
                fmt(r["realtime_ok"]),
            ]
        )
    return out


def verdicts(rows: list[dict[str, Any]]) -> list[str]:
    """Issue 16's pass/fail lines for the rows run."""
    ok_rows = [r for r in rows if "error" not in r]
    failed = [f"{r['log']}/{r['estimator']} ({r['threads']} thr)" for r in rows if "error" in r]
    slow = [f"{r['log']}/{r['estimator']} ({r['threads']} thr)" for r in ok_rows if not r["realtime_ok"]]
    lines = []

    def line(ok: bool, text: str) -> None:
        lines.append(f"{'PASS' if ok else 'FAIL'}  {text}")

    line(
        not slow and not failed,
        f"every log, every estimator: wall <= (log duration / {REALTIME_FACTOR:g}) x (unit / "
        f"{UNIT_REFERENCE_S} s)" + (f"; too slow: {', '.join(slow)}" if slow else "")
        + (f"; failed: {', '.join(failed)}" if failed else ""),
    )  # fmt: skip
    big = [
        f"{r['log']}/{r['estimator']} {r['peak_rss_mb']:.0f} MB"
        for r in ok_rows
        if r["peak_rss_mb"] > RSS_LIMIT_MB
    ]
    line(not big, "every run: peak RSS <= 1 GB" + (f"; over: {', '.join(big)}" if big else ""))
    for r in ok_rows:
        if r["log"] != "intel":
            continue
        t = r["threads"]
        if r["estimator"] == "graph":
            bar = INTEL_GRAPH_UNITS.get(t)
            if bar is not None:
                line(
                    r["wall_units"] <= bar,
                    f"Intel graph, {t} thread(s): {r['wall_units']:.2f} <= {bar:g} units",
                )
            line(
                r["peak_rss_mb"] <= INTEL_GRAPH_RSS_MB,
                f"Intel graph, {t} thread(s): peak RSS {r['peak_rss_mb']:.0f} <= {INTEL_GRAPH_RSS_MB:g} MB",
            )
            line(
                r["accuracy_m"] <= INTEL_GRAPH_RELATIONS_M,
                f"Intel graph, {t} thread(s): relations {r['accuracy_m']:.4f} <= {INTEL_GRAPH_RELATIONS_M} m",
            )
        if r["estimator"] == "rbpf":
            line(
                r["wall_units"] <= INTEL_RBPF_UNITS,
                f"Intel rbpf, {t} thread(s): {r['wall_units']:.2f} <= {INTEL_RBPF_UNITS:g} units",
            )
    return lines


def parse_threads(text: str) -> list[int]:
    try:
        values = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"--threads wants a comma list of integers, got {text!r}") from None
    if not values or min(values) < 1:
        raise argparse.ArgumentTypeError("--threads wants integers >= 1")
    return values


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument(
        "--logs", nargs="+", default=None, help="log names (default: every log of the data folder)"
    )
    ap.add_argument("--estimators", nargs="+", default=DEFAULT_ESTIMATORS, choices=list(ESTIMATORS))
    ap.add_argument(
        "--threads", type=parse_threads, default=[1, 2], help="kernel thread counts, e.g. 1,2 (default)"
    )
    ap.add_argument("--max-scans", type=int, default=None, help="stop each run after this many scans")
    ap.add_argument("--out", type=Path, default=None, help="run folders (default: a temporary folder)")
    ap.add_argument("--markdown", type=Path, default=None, help="also write the table here (markdown)")
    ap.add_argument("--no-warmup", action="store_true", help="skip the warm-up runs (numba cache filled)")
    ap.add_argument(
        "--jobs", type=int, default=1, help="runs at a time (default 1: parallel runs distort times)"
    )
    a = ap.parse_args()

    available = all_logs(data_dir())
    names = a.logs or list(available)
    unknown = [n for n in names if n not in available]
    if unknown:
        sys.exit(f"speed: unknown logs {unknown} (available: {', '.join(available)})")
    out = a.out or Path(tempfile.mkdtemp(prefix="slam2d-speed-"))
    out.mkdir(parents=True, exist_ok=True)

    if not a.no_warmup:
        warm = out / "warmup"
        for n in names:
            for e in a.estimators:  # numba's cache filled before any timing (compiling takes minutes)
                log, _ = available[n]
                run_case(max(a.threads), n, log, [], e, warm / n / e, WARMUP_SCANS)
        print(f"numba kernels warmed up ({WARMUP_SCANS} scans of each log with each estimator)", flush=True)
    unit_start = reference_unit()
    print(f"reference unit at the start: {unit_start:.3f} s", flush=True)
    cases = [(t, n, e) for t in a.threads for n in names for e in a.estimators]

    def work(case: tuple[int, str, str]) -> dict[str, Any]:
        t, n, e = case
        log, score = available[n]
        row = run_case(t, n, log, score, e, out / f"t{t}" / n / e, a.max_scans)
        brief = row.get("error") or (
            f"wall {row['wall_s']:.1f} s, CPU {row['cpu_s']:.1f} s, estimator {row['estimator_s']:.1f} s, "
            f"RSS {row['peak_rss_mb']:.0f} MB, duration {row['duration_s']:.0f} s, "
            f"accuracy {row['accuracy_m']:.4f} m"
        )
        print(f"{t} thr  {n:9s} {e:10s} {brief}", flush=True)
        return row

    with ThreadPoolExecutor(max_workers=max(a.jobs, 1)) as pool:
        rows = list(pool.map(work, cases))
    unit_end = reference_unit()
    unit = 0.5 * (unit_start + unit_end)
    for r in rows:
        add_units(r, unit)

    units_line = (
        f"unit: {unit:.3f} s (start {unit_start:.3f} s, end {unit_end:.3f} s; "
        f"the issue's bars assume {UNIT_REFERENCE_S} s)"
    )
    table = markdown_table(HEADER, table_rows(rows))
    checks = verdicts(rows)
    if a.max_scans is not None:
        checks.append(f"(--max-scans {a.max_scans}: partial logs; the issue's bars are for whole logs)")
    print()
    print(units_line)
    print(table)
    print()
    print("\n".join(checks))
    (out / "speed.json").write_text(
        json.dumps(
            {"unit_s": unit, "unit_start_s": unit_start, "unit_end_s": unit_end, "rows": rows}, indent=1
        )
    )
    if a.markdown is not None:
        scope = f"--max-scans {a.max_scans}" if a.max_scans else "whole logs"
        a.markdown.write_text(
            f"{units_line}; {scope}\n\n{table}\n\n" + "\n".join(f"- {c}" for c in checks) + "\n"
        )
    print(f"\nrun folders and speed.json in {out}")


if __name__ == "__main__":
    main()
