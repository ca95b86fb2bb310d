"""A sweep's tasks: every (log x estimator x grid point x perturbation x seed), each keyed by a hash.

The key is the SHA-256 of the log's identity (resolved path, size, SHA-256 of its bytes), the
fully resolved configuration (``config.yaml`` of the run: estimator, seed and perturbations
included), the scan selection and the references; a rerun of the same sweep finds a finished
task by it, whatever else the sweep file gained or lost.
"""

from __future__ import annotations

import hashlib
import itertools
import json
from dataclasses import asdict, dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

from slam2d.config import build_config, dump_config
from slam2d.sweep.spec import LogSpec, SweepSpec, applies, override

__all__ = ["Task", "expand", "file_digest"]


@dataclass(frozen=True)
class Task:
    """One run of a sweep: exactly ``slam2d run LOG --estimator E --set ... [--relations R|--truth T]``
    with ``sets`` (the grid point, the fixed settings, the perturbation and ``seed=S``).

    Attributes:
        key: the hash that names the task (and its run folder).
        log: the log's resolved path; ``label``: its name in the results.
        params: the grid values that apply to this estimator (key -> value).
        perturbation: the perturbation's label (``none`` for none).
        selection: ``max_scans``, ``scans`` and ``laser``, as the run options.
    """

    key: str
    log: str
    label: str
    estimator: str
    seed: int
    params: dict[str, Any]
    perturbation: str
    sets: tuple[str, ...]
    relations: str | None = None
    truth: str | None = None
    selection: dict[str, Any] = field(default_factory=dict)

    @property
    def run_name(self) -> str:
        stem = Path(self.label).name.split(".")[0]
        return f"{stem}-{self.estimator}-s{self.seed}-{self.key[:10]}"

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)

    @staticmethod
    def from_dict(d: dict[str, Any]) -> Task:
        return Task(**{**d, "sets": tuple(d["sets"])})


@lru_cache(maxsize=64)
def _digest(path: str, size: int, mtime_ns: int) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def file_digest(path: str | Path) -> dict[str, Any]:
    """The identity of a file: resolved path, size and the SHA-256 of its bytes."""
    p = Path(path).resolve()
    st = p.stat()
    return {"path": str(p), "size": st.st_size, "sha256": _digest(str(p), st.st_size, st.st_mtime_ns)}


def _task_key(log: LogSpec, cfg_yaml: str, selection: dict[str, Any]) -> str:
    ident = {
        "log": file_digest(log.path),
        "config": cfg_yaml,
        "selection": selection,
        "relations": file_digest(log.relations) if log.relations else None,
        "truth": file_digest(log.truth) if log.truth else None,
    }
    return hashlib.sha256(json.dumps(ident, sort_keys=True).encode()).hexdigest()


def _grid_points(spec: SweepSpec, estimator: str) -> list[dict[str, Any]]:
    """The grid's points for ``estimator``: keys that do not apply to it are left out (and the
    product over them collapses, so it runs each remaining point once)."""
    keys = [k for k in (spec.grid or {}) if applies(k, estimator)]
    values = [(spec.grid or {})[k] for k in keys]
    return [dict(zip(keys, combo, strict=True)) for combo in itertools.product(*values)]


def expand(spec: SweepSpec) -> list[Task]:
    """Every task of the sweep, in a fixed order (log, estimator, grid point, perturbation, seed)."""
    tasks: list[Task] = []
    fixed = [override(k, v) for k, v in spec.set.items()]
    for log in spec.logs:
        selection = {"max_scans": log.max_scans or spec.max_scans, "scans": log.scans, "laser": log.laser}
        for estimator in spec.estimators:
            for point in _grid_points(spec, estimator):
                for pert in spec.perturbations:
                    for seed in spec.seeds:
                        sets = (
                            *fixed,
                            *(override(k, v) for k, v in point.items()),
                            *pert.overrides(),
                            f"seed={seed}",
                        )
                        cfg = build_config(None, [f"estimator={estimator}", *sets])
                        tasks.append(
                            Task(
                                key=_task_key(log, dump_config(cfg), selection),
                                log=str(log.path),
                                label=log.label,
                                estimator=estimator,
                                seed=seed,
                                params=point,
                                perturbation=pert.label,
                                sets=sets,
                                relations=str(log.relations) if log.relations else None,
                                truth=str(log.truth) if log.truth else None,
                                selection=selection,
                            )
                        )
    return tasks
