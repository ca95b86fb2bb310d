"""Multi-sensor simulation figures: encoder + gyro odometry and RGB-D / stereo texture maps.

Run by hand:  python benchmarks/fusion_sim.py [--steps 600] [--seeds 0 1 2] [--kinds rgbd stereo]
[--out docs/figures]  (``stereo_pair`` block-matches 640x480 pairs: about 9 minutes per seed here)

For each seed and camera kind (``rgbd``, ``stereo`` disparity, ``stereo_pair`` images): a
simulated tabular log (defaults of ``fusion_sim`` and ``camera``: 640x480 at 0.5 Hz, 50 Hz
encoders, 200 Hz gyro, 10 Hz lidar);
the encoder + gyro odometry's largest position error as a percentage of the path length (and the
wheels alone); the texture map built from the truth poses and from PF SLAM's trajectory, with
the fraction of coloured cells whose colour truly lies within one cell, and the texture time
of the run as a ratio to the time of the whole simulation (same run). With ``--out``
the texture maps of the first seed are written as ``texture_<kind>.png``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from slam2d import geometry
from slam2d.config import build_config
from slam2d.io.map_files import write_texture_png
from slam2d.io.tabular import read_tabular, tabular_odometry, write_tabular
from slam2d.maps.texture import TextureMap, texture_for_log
from slam2d.motion.differential import differential_odometry
from slam2d.pipeline import make_estimator, run_estimator
from slam2d.sim.camera import decode_floor_position
from slam2d.sim.multisensor import simulate_multisensor
from slam2d.types import Trajectory


def within_one_cell(tex: TextureMap, T_world_map: np.ndarray) -> float:
    iy, ix = np.nonzero(tex.coloured())
    cells = np.stack([ix, iy], axis=1)
    centres = geometry.transform_points(T_world_map, tex.spec.cell_to_world(cells))
    truth = decode_floor_position(tex.mean_colour()[iy, ix], centres)
    back = geometry.transform_points(geometry.inverse(T_world_map), truth)
    return float(np.mean(np.all(np.abs(tex.spec.world_to_cell(back) - cells) <= 1, axis=1)))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--steps", type=int, default=600)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--kinds", nargs="+", default=["rgbd", "stereo", "stereo_pair"])
    args = ap.parse_args()
    print(f"{'seed':>4} {'camera':>11} {'path m':>7} {'odo %':>6} {'wheels %':>8} {'frames':>6} "
          f"{'cells':>6} {'truth':>6} {'slam':>6} {'tex/sim':>10}")  # fmt: skip
    for seed in args.seeds:
        for kind in args.kinds:
            cfg = build_config(
                overrides=[f"sim.seed={seed}", f"sim.steps={args.steps}", f"fusion_sim.camera={kind}"]
            )
            t0 = time.perf_counter()
            ms = simulate_multisensor(cfg)
            sim_s = time.perf_counter() - t0
            raw = ms.log
            notes: list[str] = []
            track = tabular_odometry(raw, notes)
            truth = ms.truth_at(track.stamps)
            length = float(np.sum(np.hypot(*np.diff(truth[:, :2], axis=0).T)))

            def worst(poses: np.ndarray, truth: np.ndarray = truth) -> float:
                est = geometry.compose(truth[0], poses)
                return float(np.max(np.hypot(*(est[:, :2] - truth[:, :2]).T)))

            wheels = differential_odometry(raw.encoder_t, raw.encoder_left, raw.encoder_right, raw.wheels)
            path = Path(f"/tmp/fusion_sim_{seed}_{kind}.npz")
            log = read_tabular(write_tabular(path, raw))
            path.unlink()
            T_world_map = ms.truth.poses[0]
            in_map = geometry.compose(geometry.inverse(T_world_map), ms.truth.poses)
            truth_map = Trajectory(ms.truth.stamps, in_map)
            t1 = time.perf_counter()
            tex_truth, stats = texture_for_log(log, truth_map, cfg.camera, cfg.texture)
            tex_s = time.perf_counter() - t1
            slam = run_estimator(make_estimator(cfg), log.frames).result.trajectory
            tex_slam, _ = texture_for_log(log, slam, cfg.camera, cfg.texture)
            n_frames = stats["frames_used"]
            # the simulator's time is dominated by rendering the camera frames
            ratio = tex_s / sim_s
            ok_truth = within_one_cell(tex_truth, T_world_map)
            ok_slam = within_one_cell(tex_slam, T_world_map)
            print(f"{seed:4d} {kind:>11} {length:7.1f} {100 * worst(track.poses) / length:6.2f} "
                  f"{100 * worst(wheels.poses) / length:8.2f} {n_frames:6d} {stats['coloured_cells']:6d} "
                  f"{ok_truth:6.3f} {ok_slam:6.3f} {ratio:10.3f}", flush=True)  # fmt: skip
            if args.out is not None and seed == args.seeds[0]:
                args.out.mkdir(parents=True, exist_ok=True)
                write_texture_png(args.out / f"texture_{kind}.png", tex_slam)


if __name__ == "__main__":
    main()
