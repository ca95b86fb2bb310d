"""Localization on the Intel split: map the first half (scans :6815) with the graph estimator,
then localize the second half (``--start``, default 6815, to the end or ``--stop``) in it and
print, per case, the tracking path (the graph's, in a new session of the first half's saved
graph, or with ``--image`` the map image's tracker), the convergence scan, the error against the
whole-log graph estimate there,
the share of scans within 0.2 m of it, the relocalizations, the speed and the relations error
from the converged scan on. Cases: global start for seeds 0, 1, 2; the late start (scans
7000:, seed 0); a kidnapped start (the whole-log pose at the first scan moved 10 m in x, given
as the initial pose); the initial pose from the whole-log run. With ``--mit`` also MIT CSAIL
(map scans :994, localize 994: globally, its relations).

    python benchmarks/localize_intel.py [--data DIR] [--work DIR] [--start 6815] [--stop N] [--mit]
        [--image] [--set localize.freeze_map=false]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from slam2d.config import load_config
from slam2d.graph.merge import as_graph
from slam2d.io.logs import read_log
from slam2d.io.maps import read_ros_map
from slam2d.io.relations import read_relations
from slam2d.io.state import read_state
from slam2d.io.trajectory import read_tum
from slam2d.localization.graph_session import localize_in_graph
from slam2d.localization.likelihood_field import build_likelihood_field
from slam2d.localization.session import localize_frames
from slam2d.reporting import score
from slam2d.types import Trajectory


def _graph_run(log: Path, scans: str | None, out: Path) -> None:
    """``slam2d run LOG [--scans S] --out OUT`` (the run folder with its state.npz), unless done."""
    if (out / "state.npz").is_file():
        return
    cmd = [sys.executable, "-m", "slam2d", "run", str(log), "--out", str(out)]
    subprocess.run([*cmd, *(["--scans", scans] if scans else [])], check=True, capture_output=True)


SETS: list[str] = []  # --set overrides for every case (e.g. localize.freeze_map=false)
IMAGE = False  # --image: the map image's tracker instead of the graph's


def _case(name: str, frames: list, mapdir: Path, log, rel, seed: int, pose, ref) -> str:
    state, spec = read_ros_map(mapdir / "map.yaml")
    cfg = load_config(None, [f"seed={seed}", *SETS])
    lc = cfg.localize
    fld = build_likelihood_field(state, spec, lc.sigma_hit, lc.z_hit, lc.z_rand, 80.0, lc.max_dist)
    t0 = time.perf_counter()
    extra = ""
    if IMAGE:
        res = localize_frames(frames, fld, cfg, pose)
    else:  # a fresh copy of the saved graph per case: a session changes the graph in memory
        graph = as_graph(read_state(mapdir / "state.npz").estimator, str(mapdir), "tracked")
        res, det = localize_in_graph(frames, graph, fld, cfg, pose)
        if "initial_pose_fit" in det:
            fit, ok = det["initial_pose_fit"], det["initial_pose_accepted"]
            extra = f", initial pose fit {fit:.2f} accepted {ok}"
        extra += f", sessions at {det['sessions_started_at_scans']}"
    wall = time.perf_counter() - t0
    c = res.converged_at_scan
    line = f"{name:13s} seed {seed}: converged at {c}, relocalized at {res.relocalized_at}{extra}, "
    line += f"{len(frames) / wall:.0f} scans/s"
    if c is None:
        return line
    t = res.trajectory
    if ref is not None:
        err = np.hypot(*(t.poses[:, :2] - ref[:, :2]).T)
        near = np.flatnonzero(err[c:] < 0.2)
        line += (
            f", error at it {err[c]:.3f} m, first within 0.2 m at {c + int(near[0]) if near.size else None}"
        )
        line += f", within 0.2 m after it {100 * float((err[c:] < 0.2).mean()):.1f} %"
    m = score(Trajectory(t.stamps[c:], t.poses[c:]), log.odometry_trajectory(), rel)
    return line + f", relations {m['relations']['trans_mean_m']:.4f} m"


def main() -> None:
    ap = argparse.ArgumentParser()
    default_data = os.environ.get("SLAM2D_DATA", str(Path(__file__).resolve().parents[2] / "shared" / "data"))
    ap.add_argument("--data", default=default_data)
    ap.add_argument("--work", default="/tmp/slam2d-localize-bench")
    ap.add_argument("--start", type=int, default=6815)
    ap.add_argument("--stop", type=int, default=None)
    ap.add_argument("--mit", action="store_true")
    ap.add_argument("--image", action="store_true", help="the map image's tracker (the ROS-map path)")
    ap.add_argument("--set", action="append", default=[], help="a config override for every case")
    a = ap.parse_args()
    global IMAGE
    IMAGE = a.image
    SETS.extend(a.set)
    work = Path(a.work)
    log = read_log(Path(a.data) / "intel.bag")
    rel = read_relations(Path(a.data) / "intel.relations")
    _graph_run(Path(a.data) / "intel.bag", ":6815", work / "A")
    _graph_run(Path(a.data) / "intel.bag", None, work / "W")
    whole = read_tum(work / "W" / "trajectory.tum")
    frames = log.frames[a.start : a.stop]
    ref = whole.poses[a.start : a.start + len(frames)]
    print(f"scans {a.start}:{a.stop} ({len(frames)})", flush=True)
    for seed in (0, 1, 2):
        print(_case("global", frames, work / "A", log, rel, seed, None, ref), flush=True)
    late = log.frames[7000 : a.stop]
    print(_case("late (7000:)", late, work / "A", log, rel, 0, None, whole.poses[7000 : 7000 + len(late)]))
    print(_case("kidnapped", frames, work / "A", log, rel, 0, ref[0] + [10.0, 0.0, 0.0], ref), flush=True)
    print(_case("initial pose", frames, work / "A", log, rel, 0, ref[0], ref), flush=True)
    if a.mit:
        mit = read_log(Path(a.data) / "mit-csail.clf")
        _graph_run(Path(a.data) / "mit-csail.clf", ":994", work / "MIT-A")
        mrel = read_relations(Path(a.data) / "mit-csail.relations")
        print(_case("MIT 994:", mit.frames[994:], work / "MIT-A", mit, mrel, 0, None, None), flush=True)


if __name__ == "__main__":
    main()
