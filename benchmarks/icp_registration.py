"""Benchmark: ICP variants on the seed thesis's corridor registration environment.

Run by hand:  python benchmarks/icp_registration.py [--maps 176] [--seed 0]

For each variant (method x rejection, plus Kd-ICP with feature channels) registers every
consecutive pair of local maps from :func:`slam2d.sim.registration.make_registration_environment`
and prints the success rate (final error < 5 cm and < 1°, the seed's criterion), mean
iterations, mean time per registration (ms, kd-tree and normals of the target included) and the
ratios against point-to-point + fixed distance measured in the same run. ``small_gicp`` and
``kiss_icp`` are measured as outside baselines when importable (never installed here).
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from slam2d.geometry import between
from slam2d.matching.icp_reference import (
    DistanceRejection,
    MedianRejection,
    NormalRejection,
    RelativeMotionRejection,
    TrimmedRejection,
    icp,
)
from slam2d.sim.registration import RegistrationPair, make_registration_environment

SUCCESS_T = 0.05
SUCCESS_R = float(np.deg2rad(1.0))


@dataclass
class Row:
    name: str
    success: float
    iterations: float
    ms: float
    median_err_t: float


Solver = Callable[[RegistrationPair], tuple[np.ndarray, int]]


def variants() -> dict[str, Solver]:
    """Name -> solver returning (pose T_target_source, iterations)."""
    rejections: dict[str, Any] = {
        "distance": DistanceRejection(0.5),
        "trimmed": TrimmedRejection(0.8),
        "median": MedianRejection(3.0, "median"),
        "mad": MedianRejection(3.0, "mad"),
        "normal": NormalRejection(np.deg2rad(30.0), max_distance=1.0),
        "kd_icp": RelativeMotionRejection(),
        "normal60+mad4": [NormalRejection(np.deg2rad(60.0)), MedianRejection(4.0, "mad")],
        "kd_icp+normal45": [RelativeMotionRejection(), NormalRejection(np.deg2rad(45.0))],
    }
    out: dict[str, Solver] = {}
    for method, short in (("point_to_point", "p2p"), ("point_to_line", "p2l")):
        for rname, rej in rejections.items():

            def solve(pair: RegistrationPair, method: Any = method, rej: Any = rej) -> tuple[np.ndarray, int]:
                r = icp(pair.source.points, pair.target.points, pair.initial, method=method, rejection=rej)
                return r.pose, r.iterations

            out[f"{short}+{rname}"] = solve

    def kd_features(pair: RegistrationPair, method: Any) -> tuple[np.ndarray, int]:
        r = icp(
            pair.source.points,
            pair.target.points,
            pair.initial,
            method=method,
            rejection=RelativeMotionRejection(),
            source_features=pair.source.colors,
            target_features=pair.target.colors,
            feature_weight=0.1,
            normal_weight=0.1,
        )
        return r.pose, r.iterations

    out["p2p+kd_icp+rgb+orient"] = lambda pair: kd_features(pair, "point_to_point")
    out["p2l+kd_icp+rgb+orient"] = lambda pair: kd_features(pair, "point_to_line")
    out.update(outside_baselines())
    return out


def outside_baselines() -> dict[str, Solver]:
    """small_gicp / kiss_icp solvers when those packages happen to be importable."""
    out: dict[str, Solver] = {}
    try:
        import small_gicp  # type: ignore[import-not-found]

        def sg(pair: RegistrationPair) -> tuple[np.ndarray, int]:
            def lift(p: np.ndarray) -> np.ndarray:
                return np.column_stack([p, np.zeros(len(p))])

            c, s = np.cos(pair.initial[2]), np.sin(pair.initial[2])
            init = np.eye(4)
            init[:2, :2] = [[c, -s], [s, c]]
            init[:2, 3] = pair.initial[:2]
            res = small_gicp.align(
                lift(pair.target.points),
                lift(pair.source.points),
                init_T_target_source=init,
                registration_type="GICP",
                max_correspondence_distance=0.5,
                num_threads=1,
            )
            t = res.T_target_source
            return np.array([t[0, 3], t[1, 3], np.arctan2(t[1, 0], t[0, 0])]), int(res.iterations)

        out["small_gicp (GICP)"] = sg
    except ImportError:
        pass
    try:
        import kiss_icp  # type: ignore[import-not-found]  # noqa: F401

        print("kiss_icp is importable but has no pairwise 2D API wired here; skipped")
    except ImportError:
        pass
    return out


def run(pairs: list[RegistrationPair], solve: Solver) -> Row:
    ok = np.zeros(len(pairs), dtype=bool)
    its = np.zeros(len(pairs))
    err_t = np.zeros(len(pairs))
    t0 = time.perf_counter()
    for i, pair in enumerate(pairs):
        pose, its[i] = solve(pair)
        e = between(pair.true_pose, pose)
        err_t[i] = float(np.hypot(e[0], e[1]))
        ok[i] = err_t[i] < SUCCESS_T and abs(e[2]) < SUCCESS_R
    ms = 1e3 * (time.perf_counter() - t0) / len(pairs)
    return Row("", float(ok.mean()), float(its.mean()), ms, float(np.median(err_t)))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--maps", type=int, default=176)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--only", nargs="*", default=None, help="variant names to run")
    args = ap.parse_args()
    env = make_registration_environment(np.random.default_rng(args.seed), args.maps)
    pairs = env.pairs
    print(f"{len(pairs)} registrations ({args.maps} local maps), seed {args.seed}")
    rows: list[Row] = []
    for name, solve in variants().items():
        if args.only and name not in args.only and name != "p2p+distance":
            continue
        row = run(pairs, solve)
        row.name = name
        rows.append(row)
    base = next(r for r in rows if r.name == "p2p+distance")
    print(
        f"{'variant':26s} {'success':>8s} {'x base':>7s} {'iters':>6s} {'x base':>7s} "
        f"{'ms/reg':>7s} {'x base':>7s} {'med err cm':>10s}"
    )
    for r in rows:
        print(
            f"{r.name:26s} {100 * r.success:7.1f}% {r.success / max(base.success, 1e-9):7.2f} "
            f"{r.iterations:6.1f} {r.iterations / base.iterations:7.2f} {r.ms:7.2f} "
            f"{r.ms / base.ms:7.2f} {100 * r.median_err_t:10.2f}"
        )


if __name__ == "__main__":
    main()
