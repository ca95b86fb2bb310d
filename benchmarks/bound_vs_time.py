"""Figure: the seed-000 map-error bound against mapping time for the seed's three real sensors.

Run by hand:  python benchmarks/bound_vs_time.py [--size 100] [--cell 0.1] [--out PNG]
(default PNG: docs/figures/bound_vs_time.png)

One panel per density (0.01, 0.05, 0.1, 0.3): the bound (9) on E[nu] / M^2 for the SICK LMS 200,
the Polaroid 6500 ring and the Sharp GP2D12 ring on an M x M grid, against T on a log axis; a
sensor for which (8) fails is drawn flat at 1 (no bound). Prints the laser-normalized running
times of the three sensors at each density.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from slam2d.analysis.bounds import DEFAULT_CELL, laser_normalized_time, map_error_bound
from slam2d.io.atomic import atomic_path
from slam2d.sensors.specs import SEED_REAL_SENSORS, sensor_spec

DENSITIES = (0.01, 0.05, 0.1, 0.3)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=100)
    ap.add_argument("--cell", type=float, default=DEFAULT_CELL)
    ap.add_argument("--out", type=Path, default=Path("docs/figures/bound_vs_time.png"))
    args = ap.parse_args()
    times = np.logspace(-1, 7, 400)
    fig, axes = plt.subplots(1, len(DENSITIES), figsize=(4.0 * len(DENSITIES), 3.6), sharey=True)
    print(f"M = {args.size}, delta = {args.cell} m; laser-normalized running time T_sensor / T_laser:")
    for ax, d in zip(axes, DENSITIES, strict=True):
        for name in SEED_REAL_SENSORS:
            s = sensor_spec(name)
            b = map_error_bound(s, d, args.size, times, args.cell)
            lnt = float(laser_normalized_time(s, d, args.cell))
            label = f"{s.label.split(' (')[0]}" + ("" if bool(b.converges[0]) else " (no convergence)")
            ax.loglog(times, np.maximum(b.error_fraction, 1e-12), label=label)
            print(f"  d = {d:<5} {name:15s} {lnt:.4g}")
        ax.set_title(f"d = {d}")
        ax.set_xlabel("mapping time T (s)")
        ax.set_ylim(1e-6, 2.0)
        ax.grid(True, which="major", alpha=0.3)
    axes[0].set_ylabel("bound on E[nu] / M^2")
    axes[0].legend(fontsize=7, loc="lower left")
    fig.suptitle(f"Seed-000 bound on the ML map error, M = {args.size}, delta = {args.cell} m", fontsize=10)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(args.out) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
