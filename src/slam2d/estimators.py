"""The estimator registry: every estimator by name, and building one from a configuration.

A new estimator is one module (a class with ``__init__(cfg: SlamConfig)``, ``update``,
``snapshot`` and ``result``: the :class:`slam2d.estimator.Estimator` protocol), one config
class (its section of :class:`slam2d.config.SlamConfig`) and one :data:`REGISTRY` entry; see
docs/adding_an_estimator.md. The class is imported only when it is built, so naming all of them
costs nothing at start-up.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

from slam2d.errors import ConfigError

if TYPE_CHECKING:  # the registry itself stays light: the CLI reads it for its help text
    from slam2d.config import SlamConfig
    from slam2d.estimator import Estimate, Estimator, SlamResult
    from slam2d.types import Frame

__all__ = ["REGISTRY", "EstimatorInfo", "TsdfMapping", "estimator_help", "make_estimator"]


@dataclass(frozen=True)
class EstimatorInfo:
    """One registered estimator.

    Attributes:
        name: the value of ``estimator`` in the configuration (``--estimator NAME``).
        target: ``"module:Class"`` of its implementation.
        summary: one line for the CLI help.
        own_tsdf: True when the estimator carries TSDF maps itself under ``maps.map_type: tsdf``
            (otherwise :class:`TsdfMapping` adds the TSDF of its final trajectory).
    """

    name: str
    target: str
    summary: str
    own_tsdf: bool = False

    def load(self) -> type:
        module, _, cls = self.target.partition(":")
        loaded: type = getattr(importlib.import_module(module), cls)
        return loaded


REGISTRY: dict[str, EstimatorInfo] = {
    e.name: e
    for e in (
        EstimatorInfo(
            "graph",
            "slam2d.graph.slam:GraphSlam",
            "local-map graph SLAM with Kd-ICP and robust loop closure (the default)",
        ),
        EstimatorInfo(
            "rbpf",
            "slam2d.filters.rbpf:RaoBlackwellizedPF",
            "Rao-Blackwellized particle filter, per-particle maps (Grisetti et al. 2007)",
            own_tsdf=True,
        ),
        EstimatorInfo("pf", "slam2d.filters.pf_slam:ParticleFilterSlam", "particle filter on one shared map"),
        EstimatorInfo(
            "multiscan",
            "slam2d.filters.fastslam:MultiscanSlam",
            "multiscan SLAM for sparse sensing (Beevers and Huang 2006)",
        ),
    )
}


def estimator_help() -> str:
    """One line per registered estimator, for the CLI's ``--estimator`` help."""
    return "estimator: " + "; ".join(f"{e.name} ({e.summary})" for e in REGISTRY.values())


def make_estimator(cfg: SlamConfig) -> Estimator:
    """The estimator named by ``cfg.estimator``. With ``maps.map_type: tsdf`` an estimator that
    does not carry TSDFs itself is wrapped in :class:`TsdfMapping`, so its result also holds the
    TSDF of its trajectory. Raises :class:`ConfigError` for an unknown name."""
    info = REGISTRY.get(cfg.estimator)
    if info is None:
        raise ConfigError("estimator", f"'{cfg.estimator}' is not one of {', '.join(REGISTRY)}")
    est: Estimator = info.load()(cfg)
    if cfg.maps.map_type == "tsdf" and not info.own_tsdf:
        return TsdfMapping(est, cfg)
    return est


class TsdfMapping:
    """An estimator wrapper that adds the TSDF of the final trajectory to the result.

    Estimation (scan matching, the occupancy map, the trajectory) is exactly the wrapped
    estimator's; the frames are kept and, in :meth:`result`, every frame with a pose on the
    trajectory is integrated into a TSDF (``result.tsdf``). Checkpoint snapshots carry no TSDF.
    """

    def __init__(self, inner: Estimator, cfg: SlamConfig) -> None:
        self.inner = inner
        self.cfg = cfg
        self._frames: list[Frame] = []

    def update(self, frame: Frame) -> Estimate:
        est = self.inner.update(frame)
        self._frames.append(frame)
        return est

    def snapshot(self) -> SlamResult:
        return self.inner.snapshot()

    def result(self) -> SlamResult:
        from slam2d.maps.rebuild import build_tsdf, frames_on_trajectory
        from slam2d.maps.world_scans import world_scans

        res = self.inner.result()
        frames, poses = frames_on_trajectory(self._frames, res.trajectory.stamps, res.trajectory.poses)
        scans = world_scans(frames, poses, self.cfg.laser)
        return replace(res, tsdf=build_tsdf(scans, self.cfg) if scans else None)
