"""Multiscan landmark SLAM with a 5-beam ring: proposals and rectilinearity compared (seed 000).

Runs on the simulator's office world (``--world office``, default) or the uncluttered floor of
:mod:`slam2d.sim.sparse_world` (``--world floor``) with the catalogue's 5-beam ring ``laser_ring5``
(-90..90 deg, 5 m range) on the exploring trajectory, or with the 0.8 m IR ring on a wall-following
one (``--steps 2400 --set sim.sensor=ir_ring5 --set sim.trajectory=wall_follow``), and the
simulator's default odometry noise, which the filter's motion model is set to:

1. plain / roughening / block proposals at the same particle count, several sim seeds: ATE
   (unaligned and SE(2)-aligned) against odometry's, mean and median pose NEES (chi-square
   expectation 3), wall time;
2. rectilinearity off / on over particle counts: mean ATE over the seeds.

Usage::

    PYTHONPATH=src python benchmarks/multiscan_sparse.py [--world office] [--steps 1200] [--seeds 0 1 2 3]
        [--filter-seeds 0 100] [--particles 100] [--counts 10 20 50 100 200] [--proposal roughening]
        [--set multiscan.multiscan=70 ...] [--skip-rect]

Prints two tables; every figure is measured in this run. Each figure is a mean over the filter
seeds (``multiscan.seed``): one filter seed is too noisy to rank configurations.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass

import numpy as np

from slam2d.analysis.metrics import ate_against_odometry, trajectory_nees
from slam2d.config import build_config
from slam2d.filters.fastslam import MultiscanSlam
from slam2d.pipeline import run_estimator
from slam2d.sim.simulate import SimResult, simulate
from slam2d.sim.sparse_world import rectilinear_floor

SPARSE = [
    "sim.sensor=laser_ring5",
    "motion.alpha1=0.05",
    "motion.alpha2=0.02",
    "motion.alpha3=0.05",
    "motion.alpha4=0.01",
]


@dataclass
class Row:
    ate: float
    ate_odo: float
    ate_al: float
    ate_odo_al: float
    nees_mean: float
    nees_median: float
    wall_s: float


def simulate_run(seed: int, steps: int, world: str) -> SimResult:
    cfg = build_config(None, [*SPARSE, f"sim.steps={steps}", f"sim.seed={seed}"])
    if world == "office":
        return simulate(cfg.sim)
    return simulate(cfg.sim, world=rectilinear_floor(np.random.default_rng(seed)))


def run_one(sim: SimResult, overrides: list[str], filter_seeds: list[int]) -> Row:
    """The mean over ``filter_seeds`` of one configuration's figures on one simulation."""
    rows = [_run_one(sim, [*overrides, f"multiscan.seed={fs}"]) for fs in filter_seeds]
    return Row(*(float(np.mean([getattr(r, f) for r in rows])) for f in Row.__dataclass_fields__))


def _run_one(sim: SimResult, overrides: list[str]) -> Row:
    cfg = build_config(None, [*SPARSE, *overrides])
    est = MultiscanSlam(cfg)
    t0 = time.perf_counter()
    res = run_estimator(est, sim.frames).result
    wall = time.perf_counter() - t0
    st, mu, cv = est.beliefs()
    nz = trajectory_nees(sim.truth, st, mu, cv)
    return Row(
        **ate_against_odometry(res.trajectory, sim.truth, sim.odometry),
        nees_mean=float(nz.mean()),
        nees_median=float(np.median(nz)),
        wall_s=wall,
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--world", choices=("office", "floor"), default="office")
    ap.add_argument("--steps", type=int, default=1200)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3])
    ap.add_argument("--filter-seeds", type=int, nargs="+", default=[0, 100])
    ap.add_argument("--particles", type=int, default=100)
    ap.add_argument("--counts", type=int, nargs="+", default=[10, 20, 50, 100, 200])
    ap.add_argument("--proposal", default="roughening", help="proposal for the rectilinearity table")
    ap.add_argument(
        "--set", dest="sets", action="append", default=[], help="extra config override (repeatable)"
    )
    ap.add_argument("--skip-rect", action="store_true", help="only the proposals table")
    args = ap.parse_args()
    global SPARSE
    SPARSE = [*SPARSE, *args.sets]
    sims = {s: simulate_run(s, args.steps, args.world) for s in args.seeds}

    print(
        f"## Proposals, {args.world} world, {args.particles} particles, {args.steps} scans, "
        f"sim seeds {args.seeds}, "
        f"means over filter seeds {args.filter_seeds}\n"
    )
    print(
        "| proposal | seed | ATE m | odometry m | ratio | aligned ATE m | aligned odometry m "
        "| NEES mean | NEES median | s |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    summary: dict[str, list[Row]] = {}
    for proposal in ("plain", "roughening", "block"):
        for s, sim in sims.items():
            r = run_one(
                sim,
                [f"multiscan.proposal={proposal}", f"multiscan.n_particles={args.particles}"],
                args.filter_seeds,
            )
            summary.setdefault(proposal, []).append(r)
            print(
                f"| {proposal} | {s} | {r.ate:.3f} | {r.ate_odo:.3f} | {r.ate / r.ate_odo:.2f} "
                f"| {r.ate_al:.3f} | {r.ate_odo_al:.3f} | {r.nees_mean:.3g} | {r.nees_median:.3g} "
                f"| {r.wall_s:.1f} |"
            )
    print(
        "\n| proposal | mean ATE m | mean odometry m | ratio of means | mean aligned ATE m "
        "| mean aligned odometry m | aligned ratio | mean NEES (all seeds) | mean of median NEES |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for proposal, rows in summary.items():
        m_ate = float(np.mean([r.ate for r in rows]))
        m_odo = float(np.mean([r.ate_odo for r in rows]))
        m_al = float(np.mean([r.ate_al for r in rows]))
        m_odo_al = float(np.mean([r.ate_odo_al for r in rows]))
        print(
            f"| {proposal} | {m_ate:.3f} | {m_odo:.3f} | {m_ate / m_odo:.2f} "
            f"| {m_al:.3f} | {m_odo_al:.3f} | {m_al / m_odo_al:.2f} "
            f"| {np.mean([r.nees_mean for r in rows]):.3g} "
            f"| {np.mean([r.nees_median for r in rows]):.3g} |"
        )

    if args.skip_rect:
        return
    print(
        f"\n## Rectilinearity over particle counts ({args.proposal} proposal), mean over sim seeds "
        f"{args.seeds} and filter seeds {args.filter_seeds}\n"
    )
    print("| particles | unconstrained ATE m | aligned | rectilinear ATE m | aligned |")
    print("|---|---|---|---|---|")
    for n in args.counts:
        cells = []
        for rect in ("false", "true"):
            rows = [
                run_one(
                    sim,
                    [
                        f"multiscan.proposal={args.proposal}",
                        f"multiscan.n_particles={n}",
                        f"multiscan.rectilinear={rect}",
                    ],
                    args.filter_seeds,
                )
                for sim in sims.values()
            ]
            cells.append(f"{np.mean([r.ate for r in rows]):.3f} | {np.mean([r.ate_al for r in rows]):.3f}")
        print(f"| {n} | {cells[0]} | {cells[1]} |")


if __name__ == "__main__":
    main()
