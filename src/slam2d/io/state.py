"""The saved state of an estimator: ``state.npz``, the file a run is resumed or continued from.

Format (version :data:`STATE_VERSION`): a NumPy ``.npz`` archive, read with
``allow_pickle=False``, of three members:

- ``meta``: UTF-8 JSON: ``format`` (``"slam2d-state"``), ``version``, the slam2d version that
  wrote it, the run's own fields (estimator, frames consumed, the last frame's stamp, the
  log's identity, the options that chose the frames) and the SHA-256 of the other two members;
- ``tree``: UTF-8 JSON: the estimator's object tree (below);
- ``blob``: ``uint8``: every array's bytes, one after another (8-byte aligned).

The object tree is JSON in which a number, string, boolean, null or list is itself and every
other value is an object with a ``"$"`` key: ``{"$": "nd", "i": k}`` the ``k``-th array (its
dtype, shape and offset in ``arrays``), ``{"$": "obj", "c": "module:Class", "id": n, "d":
{...}}`` an object of one of slam2d's own classes with its attributes, ``{"$": "ref", "id": n}``
a second reference to an object or container already written (shared references and cycles
survive), and ``tuple``, ``dict``, ``deque``, ``set``, ``float`` (non-finite), ``np`` (a NumPy scalar),
``rng`` (a NumPy random generator's bit-generator state), ``cfg`` (a configuration section, as
its JSON) and ``state`` (a class's own :meth:`state_dict` / :meth:`from_state_dict`).

Safety: loading executes no code from the file. Classes are looked up only among slam2d's own
modules (and NumPy's random bit generators) and must be defined in the module named; objects are
made with ``object.__new__`` and their attributes set directly (no ``__init__``, no
``__setstate__``); arrays of Python objects are refused. ``functools.cached_property`` values
are not saved (they are rebuilt on first use).
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib
import io
import json
import math
import os
import zipfile
from collections import Counter, OrderedDict, deque
from collections.abc import Iterator
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel

from slam2d.errors import InputError
from slam2d.io.atomic import atomic_path

STATE_FORMAT = "slam2d-state"
STATE_VERSION = 1
STATE_FILE = "state.npz"

_CONTAINERS: dict[str, type] = {"dict": dict, "Counter": Counter, "OrderedDict": OrderedDict}
_BIT_GENERATORS = ("PCG64", "PCG64DXSM", "Philox", "SFC64", "MT19937")


class StateError(InputError):
    """A state file that cannot be written or read back (corrupt, truncated, another version,
    another log): names the file."""


class _Unsaveable(Exception):
    """A value the state format has no encoding for (a function, an open file, a C++ object)."""


def _class_name(cls: type) -> str:
    return f"{cls.__module__}:{cls.__qualname__}"


def _resolve_class(name: str) -> type:
    """The slam2d class ``module:Qualname``; ValueError for anything else."""
    module, _, qual = name.partition(":")
    if not (module == "slam2d" or module.startswith("slam2d.")) or not qual:
        raise ValueError(f"class '{name}' is not one of slam2d's")
    obj: Any = importlib.import_module(module)
    for part in qual.split("."):
        obj = getattr(obj, part, None)
    if not isinstance(obj, type) or obj.__module__ != module or obj.__qualname__ != qual:
        raise ValueError(f"'{name}' is not a class of slam2d")
    return obj


def _skipped_attributes(cls: type) -> set[str]:
    """Attributes not saved: cached properties (rebuilt on first use)."""
    out: set[str] = set()
    for klass in cls.__mro__:
        for k, v in vars(klass).items():
            if isinstance(v, cached_property):
                out.add(k)
    return out


class _Encoder:
    """Turns an object graph into the JSON tree and the list of arrays."""

    def __init__(self) -> None:
        self.arrays: list[np.ndarray] = []
        self.memo: dict[int, int] = {}
        self.keep: list[Any] = []  # keeps every memoised object alive, so ids stay unique

    def _remember(self, obj: Any) -> int:
        n = len(self.memo)
        self.memo[id(obj)] = n
        self.keep.append(obj)
        return n

    def encode(self, obj: Any, path: str) -> Any:
        if obj is None or isinstance(obj, (bool, str)):
            return obj
        if isinstance(obj, int) and not isinstance(obj, np.integer):
            return int(obj)
        if isinstance(obj, float) and not isinstance(obj, np.floating):
            return obj if math.isfinite(obj) else {"$": "float", "v": repr(obj)}
        if id(obj) in self.memo:
            return {"$": "ref", "id": self.memo[id(obj)]}
        if isinstance(obj, np.ndarray):
            return self._array(obj, path)
        if isinstance(obj, np.generic):
            return {"$": "np", "d": obj.dtype.str, "v": self.encode(obj.item(), path)}
        if isinstance(obj, tuple):
            return {"$": "tuple", "v": [self.encode(v, f"{path}[{k}]") for k, v in enumerate(obj)]}
        if isinstance(obj, list):
            n = self._remember(obj)
            return {"$": "list", "id": n, "v": [self.encode(v, f"{path}[{k}]") for k, v in enumerate(obj)]}
        if isinstance(obj, dict):
            return self._dict(obj, path)
        if isinstance(obj, deque):
            n = self._remember(obj)
            items = [self.encode(v, f"{path}[{k}]") for k, v in enumerate(obj)]
            return {"$": "deque", "id": n, "maxlen": obj.maxlen, "v": items}
        if isinstance(obj, (set, frozenset)):
            items = sorted((self.encode(v, path) for v in obj), key=json.dumps)
            return {"$": "set", "frozen": isinstance(obj, frozenset), "v": items}
        if isinstance(obj, np.random.Generator):
            bg = obj.bit_generator
            return {"$": "rng", "bg": type(bg).__name__, "s": self.encode(bg.state, path)}
        if isinstance(obj, BaseModel):
            return {"$": "cfg", "c": _class_name(type(obj)), "v": obj.model_dump(mode="json")}
        return self._object(obj, path)

    def _array(self, a: np.ndarray, path: str) -> Any:
        if a.dtype.hasobject:
            raise _Unsaveable(f"{path}: an array of Python objects")
        n = self._remember(a)
        self.arrays.append(a)
        return {"$": "nd", "id": n, "i": len(self.arrays) - 1}

    def _dict(self, d: dict[Any, Any], path: str) -> Any:
        kind = type(d).__name__
        if type(d) not in _CONTAINERS.values():
            raise _Unsaveable(f"{path}: a {kind}")
        n = self._remember(d)
        keys = [self.encode(k, path) for k in d]
        values = [self.encode(v, f"{path}[{k!r}]") for k, v in d.items()]
        return {"$": "dict", "kind": kind, "id": n, "k": keys, "v": values}

    def _object(self, obj: Any, path: str) -> Any:
        cls = type(obj)
        name = _class_name(cls)
        try:
            _resolve_class(name)
        except (ValueError, ImportError):
            raise _Unsaveable(f"{path}: a {name}") from None
        n = self._remember(obj)
        if hasattr(cls, "state_dict") and hasattr(cls, "from_state_dict"):
            return {"$": "state", "c": name, "id": n, "v": self.encode(obj.state_dict(), path)}
        attrs = _attributes(obj)
        skip = _skipped_attributes(cls)
        d = {k: self.encode(v, f"{path}.{k}") for k, v in attrs.items() if k not in skip}
        return {"$": "obj", "c": name, "id": n, "d": d}


def _attributes(obj: Any) -> dict[str, Any]:
    """An object's attributes: its ``__dict__`` and its slots."""
    out = dict(getattr(obj, "__dict__", {}))
    for klass in type(obj).__mro__:
        for s in getattr(klass, "__slots__", ()):
            if s not in ("__dict__", "__weakref__") and hasattr(obj, s):
                out[s] = getattr(obj, s)
    return out


class _Decoder:
    """Rebuilds the object graph from the JSON tree and the arrays."""

    def __init__(self, arrays: list[np.ndarray]) -> None:
        self.arrays = arrays
        self.memo: dict[int, Any] = {}

    def decode(self, node: Any) -> Any:
        if node is None or isinstance(node, (bool, int, float, str)):
            return node
        if isinstance(node, list):
            raise ValueError("a bare list in the tree")
        kind = node["$"]
        if kind == "ref":
            return self.memo[int(node["id"])]
        if kind == "float":
            return float(node["v"])
        if kind == "nd":
            a = self.arrays[int(node["i"])]
            self.memo[int(node["id"])] = a
            return a
        if kind == "np":
            return np.dtype(node["d"]).type(self.decode(node["v"]))
        if kind == "tuple":
            return tuple(self.decode(v) for v in node["v"])
        if kind == "list":
            out: list[Any] = []
            self.memo[int(node["id"])] = out
            out.extend(self.decode(v) for v in node["v"])
            return out
        if kind == "dict":
            return self._dict(node)
        if kind == "deque":
            dq: deque[Any] = deque(maxlen=node["maxlen"])
            self.memo[int(node["id"])] = dq
            dq.extend(self.decode(v) for v in node["v"])
            return dq
        if kind == "set":
            items = [self.decode(v) for v in node["v"]]
            return frozenset(items) if node["frozen"] else set(items)
        if kind == "rng":
            return self._rng(node)
        if kind == "cfg":
            cls = _resolve_class(node["c"])
            if not issubclass(cls, BaseModel):
                raise ValueError(f"'{node['c']}' is not a configuration section")
            return cls.model_validate(node["v"])
        if kind in ("obj", "state"):
            return self._object(node)
        raise ValueError(f"unknown node kind '{kind}'")

    def _dict(self, node: dict[str, Any]) -> Any:
        cls = _CONTAINERS.get(node["kind"])
        if cls is None:
            raise ValueError(f"unknown container '{node['kind']}'")
        out = cls()
        self.memo[int(node["id"])] = out
        for k, v in zip(node["k"], node["v"], strict=True):
            out[self.decode(k)] = self.decode(v)
        return out

    def _rng(self, node: dict[str, Any]) -> np.random.Generator:
        name = node["bg"]
        if name not in _BIT_GENERATORS:
            raise ValueError(f"unknown bit generator '{name}'")
        bg = getattr(np.random, name)()
        bg.state = self.decode(node["s"])
        return np.random.Generator(bg)

    def _object(self, node: dict[str, Any]) -> Any:
        cls = _resolve_class(node["c"])
        if node["$"] == "state":
            if not (hasattr(cls, "state_dict") and hasattr(cls, "from_state_dict")):
                raise ValueError(f"'{node['c']}' has no saved-state form")
            obj = cls.from_state_dict(self.decode(node["v"]))
            self.memo[int(node["id"])] = obj
            return obj
        obj = object.__new__(cls)
        self.memo[int(node["id"])] = obj
        for k, v in node["d"].items():
            object.__setattr__(obj, k, self.decode(v))
        return obj


def encode_state(obj: Any) -> tuple[bytes, list[np.ndarray], int]:
    """``(tree JSON bytes, the arrays, the blob's length in bytes)`` of ``obj``;
    :class:`ValueError` names the attribute path of a value the format cannot hold. The blob
    is the arrays' bytes one after another, each padded to 8 bytes (:func:`blob_chunks`)."""
    enc = _Encoder()
    try:
        tree = enc.encode(obj, type(obj).__name__)
    except _Unsaveable as exc:
        raise ValueError(f"cannot save the state: {exc}") from None
    table: list[dict[str, Any]] = []
    offset = 0
    for a in enc.arrays:
        table.append({"dtype": a.dtype.str, "shape": list(a.shape), "offset": offset})
        offset += a.nbytes + (-a.nbytes) % 8
    body = json.dumps({"arrays": table, "root": tree}, separators=(",", ":"), allow_nan=False)
    return body.encode("utf-8"), enc.arrays, offset


def blob_chunks(arrays: list[np.ndarray]) -> Iterator[bytes]:
    """The blob of :func:`encode_state`, one array (padded to 8 bytes) at a time."""
    for a in arrays:
        raw = np.ascontiguousarray(a).tobytes()
        yield raw + b"\0" * ((-len(raw)) % 8)


def decode_state(tree_bytes: bytes, blob: bytes | np.ndarray) -> Any:
    """The object of :func:`encode_state`'s output; ValueError/KeyError/TypeError when malformed."""
    body = json.loads(tree_bytes.decode("utf-8"))
    arrays: list[np.ndarray] = []
    for entry in body["arrays"]:
        dt = np.dtype(entry["dtype"])
        if dt.hasobject:
            raise ValueError("an array of Python objects")
        shape = tuple(int(s) for s in entry["shape"])
        count = int(np.prod(shape, dtype=np.int64))
        a = np.frombuffer(blob, dtype=dt, count=count, offset=int(entry["offset"]))
        arrays.append(a.reshape(shape).copy())
    return _Decoder(arrays).decode(body["root"])


@dataclasses.dataclass
class SavedState:
    """A state file's contents: the estimator and the run's fields (``meta``)."""

    estimator: Any
    meta: dict[str, Any]


def _npy(data: bytes) -> bytes:
    """``data`` as the ``.npy`` file of a ``uint8`` array."""
    buf = io.BytesIO()
    np.save(buf, np.frombuffer(data, dtype=np.uint8), allow_pickle=False)
    return buf.getvalue()


def _write_npz(fileobj: Any, estimator: Any, meta: dict[str, Any]) -> None:
    """The state file into the open binary ``fileobj``. The blob is streamed array by array
    (never held whole in memory) and hashed on the way; then the tree and the header."""
    from slam2d.io.report import versions

    tree, arrays, total = encode_state(estimator)
    digest = hashlib.sha256()
    with zipfile.ZipFile(fileobj, "w", compression=zipfile.ZIP_STORED, allowZip64=True) as z:
        with z.open("blob.npy", "w", force_zip64=True) as f:
            header = {"descr": "|u1", "fortran_order": False, "shape": (total,)}
            np.lib.format.write_array_header_1_0(f, header)
            for chunk in blob_chunks(arrays):
                f.write(chunk)
                digest.update(chunk)
        head = {
            **meta,
            "format": STATE_FORMAT,
            "version": STATE_VERSION,
            "slam2d": versions().get("slam2d"),
            "sha256": {"tree": hashlib.sha256(tree).hexdigest(), "blob": digest.hexdigest()},
        }
        z.writestr("tree.npy", _npy(tree))
        z.writestr("meta.npy", _npy(json.dumps(head).encode("utf-8")))


def state_bytes(estimator: Any, meta: dict[str, Any]) -> bytes:
    """The bytes of a state file holding ``estimator`` and the run fields ``meta``."""
    buf = io.BytesIO()
    _write_npz(buf, estimator, meta)
    return buf.getvalue()


def write_state(path: str | os.PathLike[str], estimator: Any, meta: dict[str, Any]) -> None:
    """Write the state file ``path`` atomically (temp file + rename), streaming the arrays."""
    try:
        with atomic_path(path) as tmp, open(tmp, "wb") as f:
            _write_npz(f, estimator, meta)
    except ValueError as exc:
        raise StateError(path, str(exc)) from None


def read_state_meta(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The run fields of the state file ``path`` (checked: format and version)."""
    return _read(path, decode=False).meta


def read_state(path: str | os.PathLike[str]) -> SavedState:
    """The estimator and run fields of the state file ``path``. Raises :class:`StateError`
    naming the file when it is missing, truncated, corrupt or of another version."""
    return _read(path, decode=True)


def _read(path: str | os.PathLike[str], decode: bool) -> SavedState:
    p = Path(path)
    if not p.is_file():
        raise StateError(p, "no saved state here (was the run made by this version of slam2d?)")
    try:
        with np.load(p, allow_pickle=False) as z:
            members = {k: z[k] for k in ("meta", "tree", "blob")}
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile) as exc:
        raise StateError(p, f"not a readable state file (truncated or corrupt): {_one_line(exc)}") from None
    try:
        meta = json.loads(members["meta"].tobytes().decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as exc:
        raise StateError(p, f"corrupt state header: {_one_line(exc)}") from None
    if not isinstance(meta, dict) or meta.get("format") != STATE_FORMAT:
        raise StateError(p, "not a slam2d state file")
    if meta.get("version") != STATE_VERSION:
        raise StateError(
            p,
            f"state format version {meta.get('version')} is not this slam2d's ({STATE_VERSION}): "
            "rerun the log with this version",
        )
    sums = meta.get("sha256") or {}
    for key in ("tree", "blob"):
        if hashlib.sha256(members[key]).hexdigest() != sums.get(key):
            raise StateError(p, f"corrupt state file: the checksum of its {key} does not match")
    if not decode:
        return SavedState(None, meta)
    try:
        est = decode_state(members["tree"].tobytes(), members["blob"])
    except (ValueError, KeyError, TypeError, IndexError, ImportError, AttributeError) as exc:
        raise StateError(p, f"cannot rebuild the saved state: {_one_line(exc)}") from None
    return SavedState(est, meta)


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__
