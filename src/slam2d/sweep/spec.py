"""The sweep file (YAML): logs, estimators, a parameter grid, seeds and perturbations.

Every problem is one :class:`~slam2d.errors.SweepError` line naming the file, the line and the
key, raised before any task starts: unknown keys, logs or references that do not exist, an empty
grid or an empty value list, a grid key or value the configuration rejects (checked with the
machinery of ``--set``), an estimator that is not registered.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from slam2d.config import build_config
from slam2d.errors import ConfigError, SweepError
from slam2d.estimators import REGISTRY

__all__ = [
    "LogSpec",
    "Perturbation",
    "SweepSpec",
    "applies",
    "load_sweep",
    "override",
    "parse_sweep",
]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class LogSpec(_Strict):
    """One log of the sweep and what scores it (relations or a reference trajectory)."""

    path: Path
    relations: Path | None = None
    truth: Path | None = None
    name: str | None = Field(None, description="label in results.csv (default: the file name)")
    max_scans: int | None = Field(None, ge=1, description="stop after this many scans (--max-scans)")
    scans: str | None = Field(None, description="only these scans, A:B (--scans)")
    laser: str = Field("front", description="CARMEN: front or rear laser (--laser)")

    @property
    def label(self) -> str:
        return self.name or self.path.name


class Perturbation(_Strict):
    """One input perturbation (``perturb.*`` of the configuration); all defaults: none."""

    name: str | None = None
    skip_scans: int | None = Field(None, ge=0)
    range_jitter: float | None = Field(None, ge=0.0)
    seed: int | None = None

    def overrides(self) -> list[str]:
        vals = self.model_dump(exclude={"name"}, exclude_none=True)
        return [override(f"perturb.{k}", v) for k, v in vals.items()]

    @property
    def label(self) -> str:
        if self.name:
            return self.name
        vals = self.model_dump(exclude={"name"}, exclude_none=True)
        return ",".join(f"{k}={v}" for k, v in vals.items()) or "none"


class SweepSpec(_Strict):
    """The sweep file's keys (see docs/sweeps.md)."""

    logs: list[LogSpec] = Field(min_length=1)
    estimators: list[str] = Field(default_factory=lambda: ["graph"], min_length=1)
    grid: dict[str, list[Any]] | None = None
    seeds: list[int] = Field(default_factory=lambda: [0], min_length=1)
    perturbations: list[Perturbation] = Field(default_factory=lambda: [Perturbation()], min_length=1)
    set: dict[str, Any] = Field(default_factory=dict, description="fixed --set overrides of every task")
    max_scans: int | None = Field(None, ge=1, description="default max_scans of every log")

    @field_validator("estimators")
    @classmethod
    def _known_estimators(cls, value: list[str]) -> list[str]:
        for name in value:
            if name not in REGISTRY:
                raise ValueError(f"unknown estimator {name!r} (known: {', '.join(REGISTRY)})")
        if len(set(value)) != len(value):
            raise ValueError("an estimator is named twice")
        return value

    @field_validator("seeds")
    @classmethod
    def _unique_seeds(cls, value: list[int]) -> list[int]:
        if len(set(value)) != len(value):
            raise ValueError("a seed is named twice")
        return value

    @field_validator("grid")
    @classmethod
    def _grid_not_empty(cls, value: dict[str, list[Any]] | None) -> dict[str, list[Any]] | None:
        if value is not None and not value:
            raise ValueError("the grid is empty: name at least one key and its values, or leave grid out")
        return value


def override(key: str, value: Any) -> str:
    """``key=value`` for ``--set``, the value written so that it parses back to itself."""
    return f"{key}={json.dumps(value)}"


def applies(key: str, estimator: str) -> bool:
    """Whether the config key ``key`` matters to ``estimator``: the section of another
    registered estimator (``rbpf.*`` for ``graph``) does not; every other section does."""
    section = key.split(".", 1)[0]
    return not (section in REGISTRY and section != estimator)


def _line_of(root: yaml.Node | None, loc: tuple[Any, ...]) -> int | None:
    """The 1-based line of the node at ``loc`` (keys and list indices) in the composed YAML."""
    node, line = root, None
    for part in loc:
        if isinstance(node, yaml.MappingNode):
            hit = next(((k, v) for k, v in node.value if k.value == str(part)), None)
            if hit is None:
                break
            line, node = hit[0].start_mark.line + 1, hit[1]
        elif isinstance(node, yaml.SequenceNode) and isinstance(part, int) and part < len(node.value):
            node = node.value[part]
            line = node.start_mark.line + 1
        else:
            break
    return line


def _error(path: str, root: yaml.Node | None, loc: tuple[Any, ...], msg: str) -> SweepError:
    line = _line_of(root, loc)
    where = f"{path}:{line}" if line is not None else path
    key = ".".join(str(p) for p in loc)
    return SweepError(f"{where}: key '{key}': {msg}" if key else f"{where}: {msg}")


def load_sweep(path: Path) -> SweepSpec:
    """Read and check the sweep file ``path`` (relative paths inside it: from its own folder, else
    from the current folder)."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise SweepError(f"{path}: cannot read the sweep file: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise SweepError(f"{path}: not UTF-8 text: a sweep file is YAML") from None
    return parse_sweep(text, str(path), Path(path).resolve().parent)


def parse_sweep(text: str, name: str, base: Path) -> SweepSpec:
    """The checked sweep of the YAML ``text`` (called ``name`` in errors; paths from ``base``)."""
    try:
        root = yaml.compose(text)
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"{name}:{mark.line + 1}" if mark is not None else name
        raise SweepError(f"{where}: not valid YAML") from None
    if not isinstance(data, dict):
        raise SweepError(f"{name}: the top level must be a mapping (logs, estimators, grid, seeds, ...)")
    try:
        spec = SweepSpec.model_validate(data)
    except ValidationError as exc:
        err = exc.errors()[0]
        loc = tuple(p for p in err["loc"] if not (isinstance(p, str) and p in ("list", "dict")))
        msg = "unknown key" if err["type"] == "extra_forbidden" else err["msg"]
        raise _error(name, root, loc, msg) from None
    spec = spec.model_copy(
        update={"logs": [_resolved(log, i, base, name, root) for i, log in enumerate(spec.logs)]}
    )
    _check_settings(spec, name, root)
    return spec


def _resolved(log: LogSpec, i: int, base: Path, name: str, root: yaml.Node | None) -> LogSpec:
    """``log`` with its paths made absolute; a missing file is an error naming its key."""
    if log.relations is not None and log.truth is not None:
        raise _error(name, root, ("logs", i, "truth"), "give relations or truth, not both")
    update: dict[str, Path] = {}
    for key in ("path", "relations", "truth"):
        p = getattr(log, key)
        if p is None:
            continue
        found = next((c for c in (base / p, Path.cwd() / p) if c.exists()), None)
        if found is None:
            raise _error(name, root, ("logs", i, key), f"{p}: no such file")
        update[key] = found.resolve()
    return log.model_copy(update=update)


def _check_settings(spec: SweepSpec, name: str, root: yaml.Node | None) -> None:
    """Every grid value, fixed setting and perturbation must be a valid configuration."""

    def check(loc: tuple[Any, ...], sets: list[str]) -> None:
        try:
            build_config(None, sets)
        except ConfigError as exc:
            raise _error(name, root, loc, str(exc)) from None

    for key, value in spec.set.items():
        check(("set", key), [override(key, value)])
    for key, values in (spec.grid or {}).items():
        if key in ("estimator", "seed"):
            raise _error(name, root, ("grid", key), f"'{key}' is swept by the '{key}s' key, not the grid")
        if not values:
            raise _error(name, root, ("grid", key), "no values: give a list of at least one value")
        if not any(applies(key, e) for e in spec.estimators):
            raise _error(name, root, ("grid", key), "applies to none of the sweep's estimators")
        for value in values:
            check(("grid", key), [override(key, value)])
    for i, p in enumerate(spec.perturbations):
        check(("perturbations", i), p.overrides())
