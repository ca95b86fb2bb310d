"""Configuration: one pydantic model per section, :class:`SlamConfig` at the root.

Every value has a default that works on any log; ``slam2d config`` prints them all as YAML,
``--config FILE`` loads a (partial) YAML file over the defaults and ``--set key=value`` overrides
single dotted fields, e.g. ``--set pf.n_particles=100``.

The sections live by owner: :mod:`~slam2d.config.estimators` (``pf``, ``rbpf``, ``graph``,
``multiscan``, ``relocalize``), :mod:`~slam2d.config.localize` (``localize``),
:mod:`~slam2d.config.sensing` (``laser``, ``motion``, ``perturb``),
:mod:`~slam2d.config.maps` (``grid``, ``maps``), :mod:`~slam2d.config.sim` (``sim``,
``fusion_sim``) and :mod:`~slam2d.config.camera` (``camera``, ``texture``); every name is
re-exported here. Keys that moved keep working for one release (:mod:`~slam2d.config.moved`).
This package imports nothing from slam2d but :mod:`slam2d.errors`.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import Field, ValidationError

from slam2d.config.base import Section
from slam2d.config.camera import CameraConfig, TextureConfig
from slam2d.config.estimators import GraphConfig, MultiscanConfig, PFConfig, RBPFConfig, RelocalizeConfig
from slam2d.config.localize import LocalizeConfig
from slam2d.config.maps import GridConfig, MapsConfig
from slam2d.config.moved import MOVED_KEYS, move_keys, rename_key, warn_moved
from slam2d.config.sensing import LaserConfig, MotionConfig, PerturbConfig
from slam2d.config.sim import SENSOR_NAMES, FusionSimConfig, SimConfig
from slam2d.errors import ConfigError

__all__ = [
    "MOVED_KEYS",
    "SENSOR_NAMES",
    "CameraConfig",
    "FusionSimConfig",
    "GraphConfig",
    "GridConfig",
    "LaserConfig",
    "LocalizeConfig",
    "MapsConfig",
    "MotionConfig",
    "MultiscanConfig",
    "PFConfig",
    "PerturbConfig",
    "RBPFConfig",
    "RelocalizeConfig",
    "Section",
    "SimConfig",
    "SlamConfig",
    "TextureConfig",
    "build_config",
    "dump_config",
    "load_config",
]


class SlamConfig(Section):
    """Root configuration of a run."""

    estimator: Literal["pf", "rbpf", "graph", "multiscan"] = "graph"
    seed: int = Field(0, description="seed of every random draw of the run")
    grid: GridConfig = GridConfig()
    laser: LaserConfig = LaserConfig()
    motion: MotionConfig = MotionConfig()
    pf: PFConfig = PFConfig()
    rbpf: RBPFConfig = RBPFConfig()
    graph: GraphConfig = GraphConfig()
    multiscan: MultiscanConfig = MultiscanConfig()
    relocalize: RelocalizeConfig = RelocalizeConfig()
    localize: LocalizeConfig = LocalizeConfig()
    sim: SimConfig = SimConfig()
    maps: MapsConfig = MapsConfig()
    camera: CameraConfig = CameraConfig()
    texture: TextureConfig = TextureConfig()
    fusion_sim: FusionSimConfig = FusionSimConfig()
    perturb: PerturbConfig = PerturbConfig()


def _first_error(exc: ValidationError) -> ConfigError:
    err = exc.errors()[0]
    loc = ".".join(str(p) for p in err["loc"]) or "<root>"
    return ConfigError(loc, err["msg"])


def _set_dotted(data: dict[str, Any], key: str, value: Any) -> None:
    parts = key.split(".")
    node = data
    for p in parts[:-1]:
        child = node.get(p)
        if child is None:
            child = {}
            node[p] = child
        if not isinstance(child, dict):
            raise ConfigError(key, f"'{p}' is a value, not a section")
        node = child
    node[parts[-1]] = value


def _parse_override(item: str) -> tuple[str, Any]:
    """``key=value`` as the dotted key and the value parsed as YAML (unparseable: the raw text)."""
    if "=" not in item:
        raise ConfigError(item, "overrides are written key=value, e.g. pf.n_particles=100")
    key, raw = item.split("=", 1)
    key = key.strip()
    if not key:
        raise ConfigError(item, "empty key")
    try:
        value = yaml.safe_load(raw)
    except yaml.YAMLError:
        value = raw
    return key, value


def build_config(
    base: dict[str, Any] | None = None, overrides: list[str] | tuple[str, ...] = ()
) -> SlamConfig:
    """Build a validated config from a nested dict and ``key=value`` overrides (values parsed as YAML).

    Keys that moved (:data:`MOVED_KEYS`) are accepted under their old names, with one warning
    line each; an override wins over the base whichever spelling either uses.
    """
    data: dict[str, Any] = {} if base is None else dict(base)
    data = yaml.safe_load(yaml.safe_dump(data)) or {}
    old_keys: list[str] = []
    for item in overrides:
        key, value = _parse_override(item)
        if rename_key(key) != key:
            old_keys.append(key)
        _set_dotted(data, rename_key(key), value)
    old_keys += move_keys(data)
    warn_moved(old_keys)
    _check_finite(data, "")
    try:
        cfg = SlamConfig.model_validate(data)
    except ValidationError as exc:
        raise _first_error(exc) from None
    return cfg


def _check_finite(node: Any, prefix: str) -> None:
    if isinstance(node, dict):
        for k, v in node.items():
            _check_finite(v, f"{prefix}.{k}" if prefix else k)
    elif isinstance(node, float) and not math.isfinite(node):
        raise ConfigError(prefix, "must be a finite number")


def load_config(path: str | Path | None, overrides: list[str] | tuple[str, ...] = ()) -> SlamConfig:
    """Load a YAML config file (may be partial) and apply overrides."""
    base: dict[str, Any] = {}
    if path is not None:
        p = Path(path)
        try:
            text = p.read_text(encoding="utf-8")
        except OSError as exc:
            raise ConfigError(str(p), f"cannot read config file: {exc.strerror}") from None
        except UnicodeDecodeError as exc:
            reason = f"not UTF-8 text (byte {exc.start}): a config file is YAML text"
            raise ConfigError(str(p), reason) from None
        try:
            loaded = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            mark = getattr(exc, "problem_mark", None)
            where = f" at line {mark.line + 1}" if mark is not None else ""
            raise ConfigError(str(p), f"not valid YAML{where}") from None
        if loaded is None:
            loaded = {}
        if not isinstance(loaded, dict):
            raise ConfigError(str(p), "the top level must be a mapping of sections")
        base = loaded
    return build_config(base, overrides)


def dump_config(cfg: SlamConfig) -> str:
    """The full resolved configuration as YAML."""
    return yaml.safe_dump(cfg.model_dump(mode="json"), sort_keys=False)
