"""Benchmark: do numba's threads pay? Threading layer x OpenMP wait policy x thread count.

Run by hand:  python benchmarks/threading_layers.py [--logs mit] [--estimators rbpf graph]
              [--max-scans 400] [--layers omp workqueue] [--threads 1,2] [--busy 0,1]

Each case is one ``slam2d run`` in a child process (wall, CPU, peak RSS from ``os.wait4``) with
``NUMBA_THREADING_LAYER`` (``omp``: GNU OpenMP; ``workqueue``: numba's own; TBB is not
installable here), ``OMP_WAIT_POLICY`` (``active``: idle threads spin; ``passive``: they sleep,
slam2d's default) and the kernel thread count (``NUMBA_NUM_THREADS`` = ``SLAM2D_THREADS``).
``--busy 1`` runs one single-threaded busy loop beside each case, as another process on a robot
or a second test worker would. The reference unit (benchlib) is timed at the start and the end;
the table gives every wall time also in units and as a ratio to the one-thread passive OpenMP
case of the same log, estimator and load.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from benchlib import (
    ESTIMATORS,
    data_dir,
    logs,
    markdown_table,
    reference_unit,
    run_measured,
    thread_env,
)

HEADER = ["log", "estimator", "busy", "layer", "wait policy", "threads", "wall s", "CPU s", "units", "vs 1"]


def _spin(stop: mp.Event) -> None:  # type: ignore[type-arg]
    x = 0.0
    while not stop.is_set():
        for _ in range(100_000):
            x += 1.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--logs", nargs="+", default=["mit"])
    ap.add_argument("--estimators", nargs="+", default=["rbpf", "graph"])
    ap.add_argument("--max-scans", type=int, default=400)
    ap.add_argument("--layers", nargs="+", default=["omp", "workqueue"])
    ap.add_argument("--policies", nargs="+", default=["passive", "active"])
    ap.add_argument("--threads", default="1,2")
    ap.add_argument("--busy", default="0,1", help="busy processes beside each case, comma-separated")
    ap.add_argument("--markdown", type=Path, default=None)
    args = ap.parse_args()
    known = logs(data_dir())
    threads = [int(t) for t in args.threads.split(",")]
    busy_levels = [int(b) for b in args.busy.split(",")]
    unit0 = reference_unit()
    rows: list[list[object]] = []
    base: dict[tuple[str, str, int], float] = {}
    with tempfile.TemporaryDirectory(prefix="slam2d-threads-") as tmp:
        for busy in busy_levels:
            for name in args.logs:
                log, score = known[name]
                for est in args.estimators:
                    for layer in args.layers:
                        for policy in args.policies:
                            for n in threads:
                                env = dict(thread_env(n), NUMBA_THREADING_LAYER=layer, OMP_WAIT_POLICY=policy)
                                out = Path(tmp) / f"{name}-{est}-{layer}-{policy}-{n}-{busy}"
                                cmd = [sys.executable, "-m", "slam2d", "run", str(log), "--out", str(out)]
                                cmd += [*ESTIMATORS[est], *score, "--max-scans", str(args.max_scans)]
                                stop = mp.Event()
                                spinners = [mp.Process(target=_spin, args=(stop,)) for _ in range(busy)]
                                for p in spinners:
                                    p.start()
                                m = run_measured(cmd, env)
                                stop.set()
                                for p in spinners:
                                    p.join()
                                if m.returncode != 0:
                                    print(m.stderr[-2000:], file=sys.stderr)
                                key = (name, est, busy)
                                if layer == "omp" and policy == "passive" and n == 1:
                                    base[key] = m.wall_s
                                ratio = m.wall_s / base[key] if key in base else float("nan")
                                rows.append(
                                    [
                                        name,
                                        est,
                                        busy,
                                        layer,
                                        policy,
                                        n,
                                        f"{m.wall_s:.1f}",
                                        f"{m.cpu_s:.1f}",
                                        f"{m.wall_s / unit0:.2f}",
                                        f"{ratio:.2f}",
                                    ]
                                )
                                print(" | ".join(str(c) for c in rows[-1]), flush=True)
    unit1 = reference_unit()
    table = markdown_table(
        [
            "log",
            "estimator",
            "busy",
            "layer",
            "wait policy",
            "threads",
            "wall s",
            "CPU s",
            "units",
            "vs 1 thread",
        ],
        rows,
    )
    text = f"unit {unit0:.2f} s at the start, {unit1:.2f} s at the end\n\n{table}\n"
    print(text)
    if args.markdown is not None:
        args.markdown.write_text(text)


if __name__ == "__main__":
    main()
