"""``slam2d tune``: a seeded random search over a parameter space for the lowest worst case over a
set of logs, on the sweep machinery (the same tasks, backends, run folders and results.csv).

The tune file is a sweep file whose ``grid`` is replaced by ``space`` (per key: a list of
choices, or ``{low, high}`` with optional ``log: true`` / ``int: true``), ``trials`` (how many
points to draw) and ``search_seed``. Trial 0 is the defaults. A trial's score is its worst ratio,
over every log, seed and perturbation, of its error to the defaults' error on the same log,
seed and perturbation: below 1 it beats the defaults everywhere.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from slam2d.errors import ConfigError, SweepError
from slam2d.io.atomic import atomic_write_text
from slam2d.sweep.results import error_of
from slam2d.sweep.spec import SweepSpec, parse_sweep
from slam2d.sweep.tasks import Task, expand

__all__ = ["Range", "TuneSpec", "draw_points", "load_tune", "rank_trials", "trial_tasks", "tune_markdown"]


class Range(BaseModel):
    """A numeric range of the space: uniform in [low, high] (``log``: in log space; ``int``: whole)."""

    model_config = ConfigDict(extra="forbid", frozen=True, populate_by_name=True)

    low: float
    high: float
    log: bool = False
    integer: bool = Field(False, alias="int")


class TuneSpec(BaseModel):
    """The tune file's own keys; the rest is a sweep file without ``grid``."""

    model_config = ConfigDict(extra="forbid", frozen=True, arbitrary_types_allowed=True)

    sweep: SweepSpec
    space: dict[str, list[Any] | Range] = Field(min_length=1)
    trials: int = Field(20, ge=1)
    search_seed: int = 0


def load_tune(path: Path) -> TuneSpec:
    """Read the tune file ``path``: its sweep part checked as a sweep file, then the space."""
    try:
        data = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError) as exc:
        raise SweepError(f"{path}: cannot read the tune file: {exc}") from None
    if not isinstance(data, dict):
        raise SweepError(f"{path}: the top level must be a mapping")
    if "grid" in data:
        raise SweepError(f"{path}: key 'grid': a tune file names a 'space' to search, not a grid")
    own = {k: data.pop(k) for k in ("space", "trials", "search_seed") if k in data}
    sweep = parse_sweep(yaml.safe_dump(data), str(path), Path(path).resolve().parent)
    try:
        spec = TuneSpec(sweep=sweep, **own)
    except ValidationError as exc:
        err = exc.errors()[0]
        loc = ".".join(str(p) for p in err["loc"])
        raise SweepError(f"{path}: key '{loc}': {err['msg']}") from None
    for key, dim in spec.space.items():
        if isinstance(dim, Range) and not dim.low < dim.high:
            raise SweepError(f"{path}: key 'space.{key}': low must be below high")
        if isinstance(dim, list) and not dim:
            raise SweepError(f"{path}: key 'space.{key}': no choices")
        if isinstance(dim, Range) and dim.log and dim.low <= 0:
            raise SweepError(f"{path}: key 'space.{key}': a log range needs low > 0")
    return spec


def _draw(dim: list[Any] | Range, rng: np.random.Generator) -> Any:
    if isinstance(dim, list):
        return dim[int(rng.integers(len(dim)))]
    if dim.log:
        x = math.exp(rng.uniform(math.log(dim.low), math.log(dim.high)))
    else:
        x = rng.uniform(dim.low, dim.high)
    return round(x) if dim.integer else float(f"{x:.6g}")


def draw_points(spec: TuneSpec) -> list[dict[str, Any]]:
    """Trial 0 (the defaults: no key set) and ``trials`` random points, seeded by ``search_seed``."""
    rng = np.random.default_rng(spec.search_seed)
    points: list[dict[str, Any]] = [{}]
    for _ in range(spec.trials):
        points.append({k: _draw(dim, rng) for k, dim in spec.space.items()})
    return points


def trial_tasks(spec: TuneSpec, points: list[dict[str, Any]], path: str) -> list[list[Task]]:
    """The tasks of each trial (the point as a one-value grid of the sweep)."""
    out: list[list[Task]] = []
    for point in points:
        grid = {k: [v] for k, v in point.items()} or None
        data = spec.sweep.model_dump(mode="json")
        data["grid"] = grid
        try:
            sweep = SweepSpec.model_validate(data)
            out.append(expand(sweep))
        except (ValidationError, ValueError, ConfigError) as exc:
            raise SweepError(f"{path}: a drawn point {point} is not a valid configuration: {exc}") from None
    return out


def rank_trials(
    points: list[dict[str, Any]], tasks: list[list[Task]], rows: dict[str, dict[str, Any]]
) -> list[tuple[float, int]]:
    """(score, trial) from best to worst; a trial with a failed or missing task scores inf."""

    def cell(t: Task) -> tuple[str, str, int, str]:
        return (t.label, t.estimator, t.seed, t.perturbation)

    base = {cell(t): error_of(rows[t.key]) if t.key in rows else None for t in tasks[0]}
    ranked: list[tuple[float, int]] = []
    for i, trial in enumerate(tasks):
        ratios: list[float] = []
        for t in trial:
            e, b = error_of(rows[t.key]) if t.key in rows else None, base.get(cell(t))
            ratios.append(math.inf if e is None or b is None else (e / b if b > 0 else 1.0))
        ranked.append((max(ratios) if ratios else math.inf, i))
    return sorted(ranked)


def tune_markdown(points: list[dict[str, Any]], ranked: list[tuple[float, int]], keys: list[str]) -> str:
    """tune.md: the trials ranked by their worst ratio to the defaults."""
    lines = [
        "# Tune",
        "",
        "Score: the worst ratio, over every log, seed and perturbation, of the trial's error to the "
        "defaults' (trial 0). Below 1: better than the defaults everywhere. Check the winner on "
        "held-out logs before adopting it (docs/sweeps.md).",
        "",
        "| rank | trial | score | " + " | ".join(keys) + " |",
        "|" + "---|" * (len(keys) + 3),
    ]
    for rank, (score, i) in enumerate(ranked, 1):
        vals = [str(points[i].get(k, "default")) for k in keys]
        text = "failed" if math.isinf(score) else f"{score:.4f}"
        lines.append(f"| {rank} | {i} | {text} | " + " | ".join(vals) + " |")
    return "\n".join(lines) + "\n"


def write_tune(out_root: Path, text: str) -> None:
    atomic_write_text(out_root / "tune.md", text)
