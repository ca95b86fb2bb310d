"""Refactoring guard: every estimator's trajectory.tum (and map.pgm) must stay byte-identical.

Run by hand:  python benchmarks/trajectory_hashes.py --record      (on main, before a refactor)
              python benchmarks/trajectory_hashes.py               (after each step: compare)
              [--full] [--max-scans N] [--jobs 2] [--only intel:graph ...] [--keep DIR]

Each case is one ``slam2d run`` in a child process with ``NUMBA_NUM_THREADS=1``: the simulated
office (``slam2d simulate`` with its defaults), Intel and MIT CSAIL from the data folder, each
with every estimator (``pf``, ``rbpf``, ``rbpf`` on TSDF maps, ``graph``, ``multiscan --beams
5``). By default a run stops after ``--max-scans`` scans (1,000) so that a check takes minutes;
``--full`` runs the whole logs. The SHA-256 of each output is compared with the stored ones in
``benchmarks/trajectory_hashes.json``; the exit status is 1 when any differs.

Float rounding differs between CPUs and library builds, so the stored hashes belong to the
machine that recorded them (its CPU and the numpy/numba versions are stored beside them):
record on main, on your machine, before you start, and compare on the same machine.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import platform
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
from benchlib import ESTIMATORS, data_dir

HASHES = Path(__file__).with_name("trajectory_hashes.json")
OUTPUTS = ("trajectory.tum", "map.pgm")


def machine() -> dict[str, str]:
    import numba
    import numpy

    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    py = platform.python_version()
    return {"cpu": cpu, "numpy": numpy.__version__, "numba": numba.__version__, "python": py}


def run_case(log: Path, args: list[str], max_scans: int | None, out: Path) -> dict[str, str]:
    cmd = [sys.executable, "-m", "slam2d.cli", "run", str(log), "--out", str(out), *args]
    if max_scans is not None:
        cmd += ["--max-scans", str(max_scans)]
    env = dict(os.environ, NUMBA_NUM_THREADS="1")
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False, env=env)
    if proc.returncode != 0:
        tail = (proc.stderr or proc.stdout).strip().splitlines()
        return {"error": tail[-1] if tail else f"exit {proc.returncode}"}
    return {name: hashlib.sha256((out / name).read_bytes()).hexdigest() for name in OUTPUTS}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--record", action="store_true", help="store the hashes instead of comparing")
    ap.add_argument("--full", action="store_true", help="whole logs (no --max-scans)")
    ap.add_argument("--max-scans", type=int, default=1000)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--only", nargs="*", default=None, help="cases as log:estimator (e.g. intel:graph)")
    ap.add_argument("--keep", type=Path, default=None, help="keep the run folders here")
    a = ap.parse_args()

    work = a.keep or Path(tempfile.mkdtemp(prefix="slam2d-hashes-"))
    work.mkdir(parents=True, exist_ok=True)
    office = work / "office"
    if not (office / "log.clf").exists():
        sim = [sys.executable, "-m", "slam2d.cli", "simulate", "--out", str(office)]
        subprocess.run(sim, check=True, capture_output=True)
    d = data_dir()
    logs = {"office": office / "log.clf", "intel": d / "intel.bag", "mit": d / "mit-csail.clf"}
    for name, path in logs.items():
        if not path.exists():
            sys.exit(f"trajectory_hashes: {name} log not found: {path} (set SLAM2D_DATA)")
    cases = [(lg, est) for lg in logs for est in ESTIMATORS]
    if a.only:
        cases = [c for c in cases if f"{c[0]}:{c[1]}" in a.only]
    max_scans = None if a.full else a.max_scans
    mode = "full" if a.full else f"max_scans={a.max_scans}"

    def job(case: tuple[str, str]) -> tuple[str, dict[str, str]]:
        lg, est = case
        return f"{lg}:{est}", run_case(logs[lg], ESTIMATORS[est], max_scans, work / f"{lg}-{est}")

    with ThreadPoolExecutor(max_workers=a.jobs) as pool:
        results = dict(pool.map(job, cases))

    stored: dict[str, Any] = json.loads(HASHES.read_text()) if HASHES.exists() else {}
    if a.record:
        section = stored.setdefault(mode, {"machine": machine(), "cases": {}})
        section["machine"] = machine()
        section["cases"].update(results)
        HASHES.write_text(json.dumps(stored, indent=1, sort_keys=True) + "\n")
        for k, v in results.items():
            print(f"{k:22s} {'ERROR ' + v['error'] if 'error' in v else 'recorded'}")
        return
    if mode not in stored:
        sys.exit(f"trajectory_hashes: no stored hashes for {mode}; run with --record on main first")
    if stored[mode]["machine"] != machine():
        print(f"warning: hashes were recorded on {stored[mode]['machine']}, this is {machine()}")
    bad = 0
    for k, v in results.items():
        ref = stored[mode]["cases"].get(k)
        if ref is None:
            status = "not recorded"
        elif "error" in v:
            status, bad = "ERROR " + v["error"], bad + 1
        else:
            diff = [n for n in OUTPUTS if v.get(n) != ref.get(n)]
            status = "same" if not diff else "DIFFERENT: " + ", ".join(diff)
            bad += bool(diff)
        print(f"{k:22s} {status}")
    print(f"{len(results) - bad} of {len(results)} unchanged ({mode}; run folders in {work})")
    sys.exit(1 if bad else 0)


if __name__ == "__main__":
    main()
