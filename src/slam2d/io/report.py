"""JSON reports: numpy-aware atomic JSON writer and a software-versions record."""

from __future__ import annotations

import dataclasses
import importlib.metadata
import json
import math
import os
import platform
import sys
from pathlib import Path
from typing import Any

import numpy as np

from slam2d.io.atomic import atomic_write_text

__all__ = ["to_jsonable", "versions", "write_report"]


def to_jsonable(obj: Any) -> Any:
    """Convert ``obj`` recursively into plain JSON types.

    numpy scalars -> Python scalars, arrays -> (nested) lists, dataclasses -> dicts (via
    ``as_dict()`` when they have one), paths -> str, tuples/sets -> lists. Non-finite floats become
    ``None`` so the output is strict JSON.
    """
    if hasattr(obj, "as_dict") and callable(obj.as_dict):
        return to_jsonable(obj.as_dict())
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_jsonable(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple | set | frozenset):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return to_jsonable(obj.item())
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    if obj is None or isinstance(obj, bool | int | str):
        return obj
    return str(obj)


def write_report(path: str | os.PathLike[str], data: dict[str, Any], indent: int = 2) -> None:
    """Atomically write ``data`` as strict JSON (numpy values converted, NaN/inf -> null)."""
    text = json.dumps(to_jsonable(data), indent=indent, sort_keys=False, allow_nan=False)
    atomic_write_text(Path(path), text + "\n")


def _version(dist: str) -> str | None:
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return None


def versions() -> dict[str, Any]:
    """Versions of Python, numpy, scipy, numba and slam2d plus the platform, for report headers."""
    import slam2d

    return {
        "python": sys.version.split()[0],
        "implementation": platform.python_implementation(),
        "numpy": np.__version__,
        "scipy": _version("scipy"),
        "numba": _version("numba"),
        "slam2d": getattr(slam2d, "__version__", _version("slam2d")),
        "platform": platform.platform(),
        "machine": platform.machine(),
    }
