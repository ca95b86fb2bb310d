"""The state file: every estimator saved mid-run and rebuilt continues exactly as the original;
corrupt, truncated, foreign and other-version files are refused naming the file; loading runs no
code from the file."""

from __future__ import annotations

import hashlib
import io
import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

from slam2d.api import config
from slam2d.estimators import make_estimator
from slam2d.io.state import STATE_VERSION, StateError, read_state, state_bytes, write_state
from slam2d.sensors.beams import subsample_frames
from slam2d.sim.simulate import simulate

ESTIMATORS = {
    "graph": ["estimator=graph"],
    "pf": ["estimator=pf", "pf.n_particles=20"],
    "rbpf": ["estimator=rbpf", "rbpf.n_particles=8"],
    "rbpf-tsdf": ["estimator=rbpf", "rbpf.n_particles=8", "maps.map_type=tsdf"],
    "multiscan": ["estimator=multiscan"],
}


@pytest.fixture(scope="module")
def frames() -> list:
    return simulate(config(["sim.steps=300"]).sim).frames


@pytest.mark.parametrize("name", list(ESTIMATORS))
def test_a_rebuilt_estimator_continues_exactly(frames: list, tmp_path: Path, name: str) -> None:
    cfg = config(ESTIMATORS[name])
    if name == "multiscan":  # sparse sensing: five beams per scan
        frames = subsample_frames(frames, 5)
    a = make_estimator(cfg)
    for f in frames[:150]:
        a.update(f)
    write_state(tmp_path / "state.npz", a, {"estimator": name})
    saved = read_state(tmp_path / "state.npz")
    assert saved.meta["estimator"] == name and saved.meta["version"] == STATE_VERSION
    b = saved.estimator
    assert type(b) is type(a)
    for f in frames[150:]:
        ea, eb = a.update(f), b.update(f)
        np.testing.assert_array_equal(ea.pose, eb.pose)
    ra, rb = a.result(), b.result()
    np.testing.assert_array_equal(ra.trajectory.poses, rb.trajectory.poses)
    np.testing.assert_array_equal(ra.grid.probability_with_unknown(), rb.grid.probability_with_unknown())


@pytest.fixture(scope="module")
def good(frames: list) -> bytes:
    est = make_estimator(config(["estimator=pf"]))
    for f in frames[:30]:
        est.update(f)
    return state_bytes(est, {"estimator": "pf"})


def _members(data: bytes) -> dict[str, bytes]:
    with np.load(io.BytesIO(data), allow_pickle=False) as z:
        return {k: z[k].tobytes() for k in ("meta", "tree", "blob")}


def _pack(members: dict[str, bytes], meta_changes: dict | None = None, resum: bool = True) -> bytes:
    meta = json.loads(members["meta"])
    meta.update(meta_changes or {})
    if resum:
        meta["sha256"] = {k: hashlib.sha256(members[k]).hexdigest() for k in ("tree", "blob")}
    buf = io.BytesIO()
    arrays = {k: np.frombuffer(v, dtype=np.uint8) for k, v in members.items()}
    arrays["meta"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    np.savez(buf, **arrays)
    return buf.getvalue()


def _refused(tmp_path: Path, data: bytes, match: str) -> str:
    p = tmp_path / "state.npz"
    p.write_bytes(data)
    with pytest.raises(StateError, match=match) as info:
        read_state(p)
    msg = str(info.value)
    assert msg.startswith(str(p)) and "\n" not in msg
    return msg


def test_truncated_and_flipped_files_are_refused(tmp_path: Path, good: bytes) -> None:
    for cut in (10, len(good) // 3, len(good) - 100):
        _refused(tmp_path, good[:cut], "truncated or corrupt")
    m = _members(good)
    blob = bytearray(m["blob"])
    blob[len(blob) // 2] ^= 0xFF
    _refused(tmp_path, _pack({**m, "blob": bytes(blob)}, resum=False), "checksum of its blob")
    _refused(tmp_path, b"not a zip at all", "truncated or corrupt")


def test_other_versions_and_foreign_files_are_refused(tmp_path: Path, good: bytes) -> None:
    m = _members(good)
    _refused(tmp_path, _pack(m, {"version": STATE_VERSION + 1}), "version")
    _refused(tmp_path, _pack(m, {"format": "something-else"}), "not a slam2d state file")
    with zipfile.ZipFile(tmp_path / "x.npz", "w") as z:
        z.writestr("other.npy", b"")
    _refused(tmp_path, (tmp_path / "x.npz").read_bytes(), "truncated or corrupt")
    with pytest.raises(StateError, match="no saved state"):
        read_state(tmp_path / "missing.npz")


@pytest.mark.parametrize("cls", ["os:system", "builtins:eval", "slam2d.cli:subprocess", "numpy:ndarray"])
def test_classes_outside_slam2d_are_never_built(tmp_path: Path, good: bytes, cls: str) -> None:
    m = _members(good)
    tree = json.loads(m["tree"])
    tree["root"] = {"$": "obj", "c": cls, "id": 0, "d": {}}
    msg = _refused(tmp_path, _pack({**m, "tree": json.dumps(tree).encode()}), "cannot rebuild")
    assert "slam2d" in msg


def test_unsaveable_values_name_their_attribute(tmp_path: Path) -> None:
    class Holder:  # a class slam2d cannot name
        pass

    est = make_estimator(config(["estimator=pf"]))
    est.callback = lambda: None  # type: ignore[attr-defined]
    with pytest.raises(StateError, match="callback"):
        write_state(tmp_path / "s.npz", est, {})
    assert not (tmp_path / "s.npz").exists()
    with pytest.raises(StateError, match="Holder"):
        write_state(tmp_path / "s.npz", Holder(), {})
