"""Helpers shared by the hand-run benchmarks (import with ``sys.path`` set to this folder).

- :func:`data_dir`, :func:`logs`: the real logs of the data folder and their scoring arguments;
- :data:`ESTIMATORS`: the ``slam2d run`` arguments of each estimator as the benchmarks run it;
- :func:`figure`: a run's accuracy figure from its report.json;
- :func:`run_measured`: a child process with its wall time, CPU time and peak RSS (``os.wait4``);
- :func:`thread_env`: a child's environment for a fixed number of kernel threads;
- :func:`reference_unit`: the fixed reference workload, timed in a fresh process, that makes
  times comparable between machines and between quiet and busy moments;
- :func:`markdown_table`: a list of rows as a markdown table.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

ESTIMATORS: dict[str, list[str]] = {
    "pf": ["--estimator", "pf"],
    "rbpf": ["--estimator", "rbpf"],
    "rbpf-tsdf": ["--estimator", "rbpf", "--set", "maps.map_type=tsdf"],
    "graph": ["--estimator", "graph"],
    "multiscan": ["--estimator", "multiscan", "--beams", "5"],
}
"""``slam2d run`` arguments by estimator name; multiscan is the sparse-sensing estimator, run on
5 evenly spread beams of each scan as its benchmarks do (on all beams it runs ~11 scans/s)."""

UNIT_CODE = """
import time
import numpy
t0 = time.perf_counter()
rng = numpy.random.default_rng(0)
for _ in range(6):
    rng.random(4_000_000).sort()
s = 0.0
for _ in range(6_000_000):
    s += 1.0
print(time.perf_counter() - t0)
"""
"""The reference workload: six sorts of 4 million random doubles, then a pure-Python loop of 6
million float additions (about 1.15 s on the 2-core development machine when it is quiet)."""

UNIT_REFERENCE_S = 2.2
"""The unit (s) of the machine issue 16's real-time bar is stated for."""


def data_dir() -> Path:
    """The data folder: ``$SLAM2D_DATA`` or ``../shared/data`` beside the project."""
    env = os.environ.get("SLAM2D_DATA")
    return Path(env) if env else Path(__file__).resolve().parents[1].parent / "shared" / "data"


def logs(d: Path) -> dict[str, tuple[Path, list[str]]]:
    """Every scored log of the data folder: name -> (log, the CLI's scoring arguments)."""
    out: dict[str, tuple[Path, list[str]]] = {
        "intel": (d / "intel.bag", ["--relations", str(d / "intel.relations")]),
        "mit": (d / "mit-csail.clf", ["--relations", str(d / "mit-csail.relations")]),
    }
    for ref in sorted((d / "radish").glob("*.ref.tum")):
        name = ref.name.removesuffix(".ref.tum")
        out[name] = (d / "radish" / f"{name}.log.gz", ["--truth", str(ref)])
    return out


def all_logs(d: Path) -> dict[str, tuple[Path, list[str]]]:
    """:func:`logs` plus the logs without a reference (the rover log ``breezy-exp2.dat``)."""
    out = logs(d)
    if (d / "breezy-exp2.dat").exists():
        out["breezy"] = (d / "breezy-exp2.dat", [])
    return out


def figure(report: dict[str, Any]) -> float:
    """The run's score: mean relations error (m) or aligned ATE RMSE (m); NaN without a reference."""
    m = report.get("metrics") or {}
    if "relations" in m:
        return float(m["relations"]["trans_mean_m"])
    if "ate" in m:
        return float(m["ate"]["trans_rmse_m"])
    return float("nan")


@dataclass(frozen=True)
class Measured:
    """A finished child process: exit status, wall time (s), CPU time user + sys (s), peak RSS
    (MiB: ``ru_maxrss`` is KiB on Linux), and its stdout / stderr."""

    returncode: int
    wall_s: float
    cpu_s: float
    peak_rss_mb: float
    stdout: str
    stderr: str


def run_measured(cmd: Sequence[str], env: dict[str, str] | None = None) -> Measured:
    """Run ``cmd`` to its end; its resource use comes from ``os.wait4`` (this child only).

    stdout and stderr go to temporary files (not pipes, which would need reading while it runs).
    """
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        t0 = time.perf_counter()
        proc = subprocess.Popen(list(cmd), stdout=out, stderr=err, env=env)
        _, status, ru = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - t0
        proc.returncode = os.waitstatus_to_exitcode(status)
        out.seek(0)
        err.seek(0)
        return Measured(
            proc.returncode,
            wall,
            ru.ru_utime + ru.ru_stime,
            ru.ru_maxrss / 1024.0,
            out.read().decode(errors="replace"),
            err.read().decode(errors="replace"),
        )


def thread_env(threads: int) -> dict[str, str]:
    """The environment for a child whose numba kernels run on exactly ``threads`` threads:
    ``NUMBA_NUM_THREADS`` (the pool's size) and ``SLAM2D_THREADS`` (the count used; without it,
    slam2d takes the cores the load average leaves idle, at most the pool's size)."""
    return dict(os.environ, NUMBA_NUM_THREADS=str(threads), SLAM2D_THREADS=str(threads))


def reference_unit() -> float:
    """Seconds the reference workload (:data:`UNIT_CODE`) takes in a fresh Python process (its
    imports are outside the timing)."""
    proc = subprocess.run([sys.executable, "-c", UNIT_CODE], capture_output=True, text=True, check=True)
    return float(proc.stdout.strip())


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[object]]) -> str:
    """``rows`` under ``header`` as a markdown table (cells formatted with ``str``)."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)
