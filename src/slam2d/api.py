"""The Python API: configure an estimator, feed it scans, read the map and the trajectory.

Two ways in, both with the same estimators, defaults and outputs as ``slam2d run``:

- a whole log: ``outcome = slam2d.api.run("intel.bag", out_dir="out")``;
- a live driver: ``slam = slam2d.api.Slam()``, then ``slam.add_scan(stamp, ranges, angles,
  odom)`` for every scan your sensor driver delivers, ``slam.trajectory`` / ``slam.grid``
  whenever you want them, ``slam.save("out")`` at the end (the README has a full example).

Units and frames: stamps in seconds (strictly increasing), ranges in metres, beam angles in
radians in the laser frame, the odometry pose ``(x, y, theta)`` of the robot base in the
odometry frame (m, rad), the laser's mounting pose ``laser_pose`` in the robot base frame.
Poses returned are robot base poses in the map frame. Bad input raises
:class:`slam2d.errors.InputError` naming the argument; configuration errors raise
:class:`slam2d.errors.ConfigError` naming the key.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from slam2d.config import SlamConfig, load_config
from slam2d.errors import InputError, Slam2dError
from slam2d.estimator import Estimate, SlamResult
from slam2d.estimators import make_estimator
from slam2d.maps.occupancy import OccupancyGrid
from slam2d.pipeline import RunOutcome, run_estimator
from slam2d.types import Frame, LaserScan, Log, Trajectory

__all__ = ["Slam", "config", "make_frame", "open_log", "run"]


def config(overrides: Sequence[str] = (), file: str | os.PathLike[str] | None = None) -> SlamConfig:
    """The configuration: defaults, then the YAML ``file``, then ``key=value`` overrides
    (``"estimator=rbpf"``, ``"graph.polish=false"``); the same rules as ``slam2d run``."""
    return load_config(Path(file) if file is not None else None, list(overrides))


def open_log(
    path: str | os.PathLike[str],
    scan_topic: str | None = None,
    odom_topic: str | None = None,
    laser: str = "front",
) -> Log:
    """Read a log of any format ``slam2d run`` reads (CARMEN, ROS 1/2 bag, MCAP, rover, tabular)."""
    from slam2d.io.logs import read_log

    return read_log(path, scan_topic=scan_topic, odom_topic=odom_topic, laser=laser)


def make_frame(
    index: int,
    stamp: float,
    ranges: ArrayLike,
    angles: ArrayLike,
    odom: ArrayLike,
    *,
    range_max: float,
    range_min: float = 0.0,
    laser_pose: ArrayLike = (0.0, 0.0, 0.0),
) -> Frame:
    """One frame from plain arrays: ``ranges`` and ``angles`` ``(N,)`` (m, rad; no-returns may be
    NaN, inf, 0 or >= ``range_max``, the sensor's maximum range in m), ``odom`` ``(3,)`` and
    ``laser_pose`` ``(3,)``."""
    r = np.asarray(ranges, dtype=np.float64)
    a = np.asarray(angles, dtype=np.float64)
    o = np.asarray(odom, dtype=np.float64)
    lp = np.asarray(laser_pose, dtype=np.float64)
    where = f"scan {index}"
    if r.ndim != 1 or a.shape != r.shape or r.shape[0] == 0:
        raise InputError(where, f"ranges {r.shape} and angles {a.shape} must be equal, non-empty (N,) arrays")
    if not np.all(np.isfinite(a)):
        raise InputError(where, "angles must be finite")
    if o.shape != (3,) or not np.all(np.isfinite(o)):
        raise InputError(where, f"odom must be a finite (x, y, theta), got {o.tolist()}")
    if lp.shape != (3,) or not np.all(np.isfinite(lp)):
        raise InputError(where, f"laser_pose must be a finite (x, y, theta), got {lp.tolist()}")
    if not math.isfinite(stamp):
        raise InputError(where, f"stamp must be finite, got {stamp}")
    if not 0.0 <= range_min < range_max:
        raise InputError(where, f"need 0 <= range_min < range_max, got {range_min}, {range_max}")
    scan = LaserScan(float(stamp), r, a, float(range_min), float(range_max), T_robot_laser=lp)
    return Frame(index, scan, o)


class Slam:
    """A SLAM session fed one scan at a time, as a sensor driver delivers them.

    ``Slam(config(["estimator=rbpf"]))`` picks an estimator and settings; ``Slam()`` uses the
    defaults. :meth:`add_scan` returns the pose after the scan; :attr:`trajectory` and
    :attr:`grid` read the state so far; :meth:`result` finishes the run (the final optimisation
    of the graph, the best particle of a filter) and :meth:`save` writes the same run folder as
    ``slam2d run``.
    """

    def __init__(self, cfg: SlamConfig | None = None) -> None:
        self.cfg = cfg if cfg is not None else config()
        self.estimator = make_estimator(self.cfg)
        self._n = 0
        self._last_stamp = -math.inf

    def update(self, frame: Frame) -> Estimate:
        """Feed one frame (stamps strictly increasing)."""
        if not frame.stamp > self._last_stamp:
            raise InputError(f"scan {frame.index}", f"stamp {frame.stamp} is not after {self._last_stamp}")
        self._last_stamp = frame.stamp
        self._n += 1
        return self.estimator.update(frame)

    def add_scan(
        self, stamp: float, ranges: ArrayLike, angles: ArrayLike, odom: ArrayLike, **laser: Any
    ) -> Estimate:
        """Feed one scan from plain arrays (see :func:`make_frame` for the arguments)."""
        return self.update(make_frame(self._n, stamp, ranges, angles, odom, **laser))

    @property
    def trajectory(self) -> Trajectory:
        """Robot base poses in the map frame so far (before the final optimisation)."""
        return self.estimator.snapshot().trajectory

    @property
    def grid(self) -> OccupancyGrid:
        """The occupancy map so far."""
        return self.estimator.snapshot().grid

    def result(self) -> SlamResult:
        """The final result: trajectory, map and statistics."""
        return self.estimator.result()

    def save_state(self, path: str | os.PathLike[str]) -> Path:
        """Write the session's state (``state.npz``, :mod:`slam2d.io.state`) to ``path``, to go on
        later with :meth:`from_state`."""
        from slam2d.config import dump_config
        from slam2d.io.state import write_state

        meta = {
            "estimator": self.cfg.estimator,
            "config": dump_config(self.cfg),
            "frames_consumed": self._n,
            "last_stamp": None if math.isinf(self._last_stamp) else self._last_stamp,
            "source": "python api",
        }
        write_state(path, self.estimator, meta)
        return Path(path)

    @classmethod
    def from_state(cls, path: str | os.PathLike[str]) -> Slam:
        """The session saved by :meth:`save_state` (or a run folder's ``state.npz``), ready for
        more scans."""
        import yaml

        from slam2d.config import build_config
        from slam2d.io.state import StateError, read_state

        saved = read_state(path)
        try:
            cfg = build_config(yaml.safe_load(str(saved.meta["config"])))
        except (KeyError, yaml.YAMLError, Slam2dError) as exc:
            raise StateError(path, f"its configuration cannot be read: {exc}") from None
        slam = cls.__new__(cls)
        slam.cfg, slam.estimator = cfg, saved.estimator
        slam._n = int(saved.meta.get("frames_consumed") or 0)
        last = saved.meta.get("last_stamp")
        slam._last_stamp = -math.inf if last is None else float(last)
        return slam

    def save(self, out_dir: str | os.PathLike[str], result: SlamResult | None = None) -> Path:
        """Write the run folder (map.png, map.pgm/yaml, trajectory.tum, config.yaml, report.json)."""
        from slam2d.io.run_output import write_run

        res = result if result is not None else self.result()
        return write_run(out_dir, res, self.cfg, {"source": "python api", "processed_scans": self._n})


def run(
    log: str | os.PathLike[str] | Log | Iterable[Frame],
    cfg: SlamConfig | None = None,
    out_dir: str | os.PathLike[str] | None = None,
    relations: str | os.PathLike[str] | None = None,
    truth: str | os.PathLike[str] | None = None,
) -> tuple[RunOutcome, dict[str, Any]]:
    """Run the configured estimator over a whole log (a path, a :class:`Log` or frames); score it
    against reference ``relations`` or a ``truth`` trajectory file when given; write the run
    folder to ``out_dir`` when given. Returns the outcome and the report (as in report.json)."""
    from slam2d.reporting import outcome_report, score

    c = cfg if cfg is not None else config()
    data = open_log(log) if isinstance(log, str | os.PathLike) else log
    frames = data.frames if isinstance(data, Log) else list(data)
    report: dict[str, Any] = {"source": "python api"}
    if isinstance(data, Log):
        from slam2d.reporting import source_report

        report = source_report(data, Path(data.path))
    outcome = run_estimator(make_estimator(c), frames)
    assert outcome.result is not None  # errors are raised, not kept, here
    report.update(outcome_report(outcome))
    rel = _relations(relations)
    tru = _truth(truth)
    if rel is not None or tru is not None:
        odom = (data if isinstance(data, Log) else Log("frames", frames)).odometry_trajectory()
        report["metrics"] = score(outcome.result.trajectory, odom, rel, tru)
    if out_dir is not None:
        from slam2d.io.run_output import write_run

        write_run(out_dir, outcome.result, c, report)
    return outcome, report


def _relations(path: str | os.PathLike[str] | None) -> Any:
    if path is None:
        return None
    from slam2d.io.relations import read_relations

    return read_relations(path)


def _truth(path: str | os.PathLike[str] | None) -> Trajectory | None:
    if path is None:
        return None
    from slam2d.io.trajectory import read_tum

    return read_tum(path)
