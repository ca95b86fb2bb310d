"""Benchmark: the map methods (MAP grid, log-odds, TSDF, hit/miss counts) on the simulated office.

Run by hand:  python benchmarks/map_methods.py [--steps 600] [--seed 1] [--noise 0.01 0.05 0.1]
              [--set maps.tsdf_truncation=0.3 ...]

For each range-noise level the office world is simulated with the default 181-beam laser, the
keyframes (remap's default selection: 0.1 m / 5 deg) are placed at their *true* poses and every
method builds its map, as ``slam2d remap`` does. Printed per method: the cell error of the known
cells against the truth (``analysis.metrics.map_error``, occupied cells within 1 cell count as
right), the number of known cells, the build time (numba compiled beforehand) and its ratio to the
log-odds grid's time measured in the same run; for the TSDF also the fraction of observed wall
cells with a zero crossing within one cell and of the crossings within one cell of a wall. The MAP
grid's forward model uses ``maps.map_sigma`` = the simulated noise (at least 0.05 m).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from slam2d import geometry
from slam2d.analysis.metrics import map_error
from slam2d.analysis.surfaces import surface_agreement
from slam2d.config import LaserConfig, SimConfig, build_config
from slam2d.maps.rebuild import METHODS, build_map
from slam2d.maps.world_scans import keyframes, world_scans
from slam2d.sim.lidar import mark_visible
from slam2d.sim.simulate import simulate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=600)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--noise", type=float, nargs="+", default=[0.01, 0.05, 0.1])
    ap.add_argument("--set", dest="sets", action="append", default=[], help="config override key=value")
    args = ap.parse_args()
    warm = simulate(SimConfig(steps=30, seed=args.seed))
    wscans = world_scans(warm.frames, warm.truth.poses, LaserConfig())
    for m in METHODS:  # compile the kernels
        build_map(m, wscans, build_config({}))
    for noise in args.noise:
        sim = simulate(SimConfig(steps=args.steps, seed=args.seed, range_noise=noise))
        kf = keyframes(sim.truth.poses, 0.1, np.deg2rad(5.0))
        scans = world_scans([sim.frames[i] for i in kf], sim.truth.poses[kf], LaserConfig())
        cfg = build_config({}, [f"maps.map_sigma={max(noise, 0.05)}", *args.sets])
        w = sim.world
        lp = geometry.compose(sim.truth.poses[kf], sim.frames[0].scan.T_robot_laser)
        seen = mark_visible(w.occupied, w.spec, lp, sim.frames[0].scan.angles, sim.config.max_range)
        print(f"\nrange noise {noise:.3f} m, {len(scans)} keyframes of {args.steps} scans, seed {args.seed}")
        print(
            f"{'method':>8} {'cell error %':>12} {'known':>7} {'false occ':>9} {'false free':>10} "
            f"{'time s':>7} {'x logodds':>9}  surface"
        )
        rows = []
        for m in METHODS:
            t0 = time.perf_counter()
            b = build_map(m, scans, cfg)
            dt = time.perf_counter() - t0
            e = map_error(b.state, b.spec, w.occupied, w.spec, tolerance_cells=1)
            extra = ""
            if b.tsdf is not None:
                a = surface_agreement(b.tsdf.surface_points(), w.occupied, w.spec, seen)
                extra = f"walls {100 * a.completeness:.1f} %, points {100 * a.accuracy:.1f} %"
            if m == "map":
                extra = f"sweeps {b.stats['sweeps']}, converged {b.stats['converged']}"
            rows.append((m, e, dt, extra))
        base = next(dt for m, _, dt, _ in rows if m == "logodds")
        for m, e, dt, extra in rows:
            print(
                f"{m:>8} {100 * e.error_fraction:12.3f} {e.n_known:7d} {e.false_occupied:9d} "
                f"{e.false_free:10d} {dt:7.2f} {dt / base:9.1f}  {extra}"
            )


if __name__ == "__main__":
    main()
