"""Benchmark: the seed-000 map-error bound against Monte Carlo trials, every catalogue sensor.

Run by hand:  python benchmarks/bound_montecarlo.py [--trials 20] [--max-scans 4000] [--seed 0]
              [--geometry centre|traversed] [--densities 0.01,0.05,0.1,0.2,0.3] [--sensors a,b]

For each sensor and density the durations are chosen where the bound (9) says something: the
times at which it promises E[nu] <= 50 %, 10 % and 1 % of the M x M cells (capped at
``--max-scans`` firings; sensors for which (8) fails run ``--max-scans / 10`` firings). Each row
runs ``--trials`` trials (a sixth of them, and a quarter of the firings, for the sonar ring, whose
wide long beams are slow) of
:func:`slam2d.analysis.bound_montecarlo.check_bound` and prints: the bound's E[o_ab] and the
measured mean updates per cell, the bounds (6)/(7) on incorrect updates and the measured
fractions, the bound on E[nu], the mean and largest nu, the fraction of trials with
``nu <= bound`` and the ratio bound / mean nu (how loose the bound is). The last lines say, over
all rows where the bound claims convergence, the smallest fraction of trials it held in.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from slam2d.analysis.bound_montecarlo import BoundCheck, check_bound, torus_size
from slam2d.analysis.bounds import DEFAULT_CELL, incorrect_update_probabilities, observation_rate
from slam2d.sensors.specs import SENSOR_NAMES, sensor_spec

TARGETS = (0.5, 0.1, 0.01)


def durations(name: str, density: float, max_scans: int, cell: float) -> list[float]:
    """Times (s) at which the bound reaches each target fraction of the map (capped)."""
    s = sensor_spec(name)
    m = torus_size(s, cell)
    p = max(float(x) for x in incorrect_update_probabilities(s, density, cell))
    t_cap = max_scans / s.rate_hz
    if p >= 0.5:
        return [max(1, max_scans // 10) / s.rate_hz]
    k = float(observation_rate(s, density, m, cell))
    out = []
    for f in TARGETS:
        t = math.log(1.0 / f) / (2.0 * k * (0.5 - p) ** 2)
        out.append(min(t, t_cap))
    return sorted(set(out))


def fmt_row(c: BoundCheck, seconds: float) -> str:
    b, st = c.bound, c.stats
    tight = c.tightness
    return (
        f"{c.sensor:15s} {c.density:5.2f} {c.size:4d} {c.time:9.2f} {c.scans:6d} "
        f"{float(b.expected_obs):8.2f} {st.mean_updates.mean():8.2f} "
        f"{float(b.p_inc_empty):7.3f} {st.inc_empty.mean():6.3f} "
        f"{float(b.p_inc_full):7.3f} {st.inc_full.mean():6.3f} "
        f"{'y' if c.converges else 'n'} {c.bound_errors:10.1f} {c.mean_errors:9.1f} "
        f"{int(st.errors.max()):7d} "
        f"{c.holds_fraction:6.3f} {('inf' if math.isinf(tight) else f'{tight:.3g}'):>8s} {seconds:6.1f}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--max-scans", type=int, default=4000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--cell", type=float, default=DEFAULT_CELL)
    ap.add_argument("--geometry", choices=("centre", "traversed"), default="centre")
    ap.add_argument("--densities", default="0.01,0.05,0.1,0.2,0.3")
    ap.add_argument("--sensors", default=",".join(SENSOR_NAMES))
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    densities = [float(x) for x in args.densities.split(",")]
    print(
        f"geometry={args.geometry} trials={args.trials} max_scans={args.max_scans} cell={args.cell} m "
        f"seed={args.seed}"
    )
    print(
        f"{'sensor':15s} {'d':>5s} {'M':>4s} {'T (s)':>9s} {'scans':>6s} {'E[o]>=':>8s} {'upd/cell':>8s} "
        f"{'pinc|E':>7s} {'meas':>6s} {'pinc|F':>7s} {'meas':>6s} c {'E[nu]<=':>10s} {'mean nu':>9s} "
        f"{'max nu':>7s} {'holds':>6s} {'bound/nu':>8s} {'sec':>6s}"
    )
    worst = 1.0
    rows = 0
    for name in args.sensors.split(","):
        spec = sensor_spec(name)
        wide = spec.beam_width > 0.1 and spec.beams > 1  # the sonar ring: slow, fewer and shorter runs
        trials = max(2, args.trials // 6) if wide else args.trials
        max_scans = args.max_scans // 4 if wide else args.max_scans
        for d in densities:
            for t in durations(name, d, max_scans, args.cell):
                t0 = time.perf_counter()
                c = check_bound(spec, d, t, trials, rng, cell=args.cell, centre=args.geometry == "centre")
                print(fmt_row(c, time.perf_counter() - t0), flush=True)
                if c.converges:
                    worst = min(worst, c.holds_fraction)
                    rows += 1
    print(
        f"rows where the bound claims convergence: {rows}; smallest fraction of trials it held: {worst:.3f}"
    )


if __name__ == "__main__":
    main()
