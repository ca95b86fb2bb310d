"""Property-based fuzzing of every reader: a mutated real snippet is either read (and the result is
valid) or refused with a :class:`slam2d.errors.Slam2dError`; never another exception, never a hang.

Each reader starts from a small valid file of its format (a simulated CARMEN log, plain and gzip;
a ROS 1 bag; a ROS 2 bag; the rover log's first lines; a tabular ``.npz``; relations; TUM; a
config YAML; a ROS map YAML) and hypothesis mutates it: bytes flipped, cut short, lines dropped,
duplicated or swapped, numbers replaced by NaN, inf, huge, negative or non-numeric tokens. Every
case runs under a 10 s alarm. About 2,500 cases in all, plus 100 whole `slam2d run` commands on
mutated CARMEN logs (25 per estimator).
"""

from __future__ import annotations

import contextlib
import gzip
import signal
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from slam2d.config import build_config, load_config
from slam2d.errors import Slam2dError
from slam2d.io.carmen import write_carmen
from slam2d.io.logs import read_log, validate_log
from slam2d.io.maps import read_ros_map, write_ros_map
from slam2d.io.relations import read_relations
from slam2d.io.rosbag import write_rosbag
from slam2d.io.trajectory import read_tum, write_tum
from slam2d.maps.grid import GridSpec
from slam2d.sim.simulate import simulate
from slam2d.types import Log

pytestmark = pytest.mark.filterwarnings("error::RuntimeWarning")  # a numeric fault is a failure too

DATA = Path(__file__).resolve().parents[2].parent / "shared" / "data"
TOKENS = [
    "nan",
    "NaN",
    "inf",
    "-inf",
    "1e300",
    "-1e300",
    "0",
    "-1",
    "1e-300",
    "x",
    "",
    "99999999999",
    "3.5.1",
]
FUZZ = settings(
    max_examples=250,
    deadline=None,
    derandomize=True,
    suppress_health_check=list(HealthCheck),
    database=None,
    print_blob=False,
)


@contextlib.contextmanager
def _alarm(seconds: int) -> Iterator[None]:
    def hang(_sig: int, _frame: Any) -> None:
        raise TimeoutError(f"a reader ran for more than {seconds} s")

    old = signal.signal(signal.SIGALRM, hang)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def _check(read: Callable[[Path], Any], path: Path) -> None:
    """The property: a clean result or a Slam2dError, within the alarm."""
    with _alarm(10):
        try:
            out = read(path)
        except Slam2dError as exc:
            assert str(exc).strip() and "\n" not in str(exc).strip(), repr(exc)
            return
    if isinstance(out, Log):
        validate_log(out)


@st.composite
def mutated(draw: st.DrawFn, seed: bytes) -> bytes:
    """``seed`` with one to three mutations (byte flips, truncation, line edits, bad numbers)."""
    data = bytearray(seed)
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(["flip", "cut", "drop", "dup", "swap", "token", "insert"]))
        if not data:
            break
        if kind == "flip":
            i = draw(st.integers(0, len(data) - 1))
            data[i] = draw(st.integers(0, 255))
        elif kind == "cut":
            data = data[: draw(st.integers(0, len(data)))]
        elif kind in ("drop", "dup", "swap", "token"):
            lines = bytes(data).split(b"\n")
            i = draw(st.integers(0, len(lines) - 1))
            if kind == "drop":
                del lines[i]
            elif kind == "dup":
                lines.insert(i, lines[i])
            elif kind == "swap":
                j = draw(st.integers(0, len(lines) - 1))
                lines[i], lines[j] = lines[j], lines[i]
            else:
                words = lines[i].split(b" ")
                k = draw(st.integers(0, len(words) - 1))
                words[k] = draw(st.sampled_from(TOKENS)).encode()
                lines[i] = b" ".join(words)
            data = bytearray(b"\n".join(lines))
        else:
            i = draw(st.integers(0, len(data)))
            data[i:i] = draw(st.binary(min_size=1, max_size=16))
    return bytes(data)


@pytest.fixture(scope="module")
def seeds(tmp_path_factory: pytest.TempPathFactory) -> dict[str, bytes]:
    d = tmp_path_factory.mktemp("fuzz-seeds")
    sim = simulate(build_config(None, ["sim.steps=12", "sim.beams=31"]).sim)
    out: dict[str, bytes] = {}
    write_carmen(d / "log.clf", sim.frames)
    out["carmen"] = (d / "log.clf").read_bytes()
    out["gzip"] = gzip.compress(out["carmen"], mtime=0)
    write_rosbag(d / "log.bag", sim.frames[:6])
    out["rosbag"] = (d / "log.bag").read_bytes()
    write_rosbag(d / "ros2", sim.frames[:6])
    db = next((d / "ros2").glob("*.db3"))
    out["ros2_db3"] = db.read_bytes()
    out["ros2_meta"] = (d / "ros2" / "metadata.yaml").read_bytes()
    rover = DATA / "breezy-exp2.dat"
    if not rover.exists():
        raise FileNotFoundError(f"{rover}: the fuzz suite seeds its rover case from the shared data")
    out["rover"] = b"\n".join(rover.read_bytes().split(b"\n")[:6]) + b"\n"
    from slam2d.io.tabular import write_tabular
    from slam2d.sim.multisensor import simulate_multisensor

    ms = simulate_multisensor(build_config(None, ["sim.steps=10", "sim.beams=31", "fusion_sim.camera_hz=0"]))
    write_tabular(d / "log.npz", ms.log)
    out["tabular"] = (d / "log.npz").read_bytes()
    write_tum(d / "t.tum", sim.truth)
    out["tum"] = (d / "t.tum").read_bytes()
    st_ = sim.truth.stamps
    out["relations"] = "".join(
        f"{st_[i]:.6f} {st_[i + 2]:.6f} 0.1 0.0 0.0 0.0 0.0 0.01\n" for i in range(0, 8)
    ).encode()
    out["config"] = b"grid:\n  resolution: 0.05\npf:\n  n_particles: 30\nestimator: graph\n"
    spec = GridSpec(0.05, -1.0, -1.0, 20, 16)
    state = np.where(np.arange(320).reshape(16, 20) % 7 == 0, 1, 0).astype(np.int8)
    write_ros_map(d / "map", state, spec)
    out["map_yaml"] = (d / "map.yaml").read_bytes()
    out["map_pgm"] = (d / "map.pgm").read_bytes()
    return out


def _fuzz_file(
    seeds: dict[str, bytes], key: str, name: str, read: Callable[[Path], Any], tmp: Path
) -> Callable[[bytes], None]:
    def case(data: bytes) -> None:
        p = tmp / name
        p.write_bytes(data)
        _check(read, p)

    return case


@pytest.mark.parametrize(
    ("key", "name", "reader"),
    [
        ("carmen", "log.clf", read_log),
        ("gzip", "log.gz", read_log),
        ("rosbag", "log.bag", read_log),
        ("rover", "log.dat", read_log),
        ("tabular", "log.npz", read_log),
        ("tum", "traj.tum", read_tum),
        ("relations", "ref.relations", read_relations),
        ("config", "cfg.yaml", lambda p: load_config(p)),
    ],
)
def test_a_mutated_file_is_read_or_refused_in_one_line(
    seeds: dict[str, bytes], tmp_path_factory: pytest.TempPathFactory, key: str, name: str, reader: Any
) -> None:
    tmp = tmp_path_factory.mktemp(f"fuzz-{key}")
    case = _fuzz_file(seeds, key, name, reader, tmp)
    given(mutated(seeds[key]))(FUZZ(case))()


def test_a_mutated_ros2_bag_is_read_or_refused_in_one_line(
    seeds: dict[str, bytes], tmp_path_factory: pytest.TempPathFactory
) -> None:
    tmp = tmp_path_factory.mktemp("fuzz-ros2")

    def case(meta: bytes, db: bytes) -> None:
        d = tmp / "bag"
        d.mkdir(exist_ok=True)
        for old in d.iterdir():
            old.unlink()
        (d / "metadata.yaml").write_bytes(meta)
        (d / "bag_0.db3").write_bytes(db)
        _check(read_log, d)

    given(mutated(seeds["ros2_meta"]), st.just(seeds["ros2_db3"]) | mutated(seeds["ros2_db3"][:4096]))(
        FUZZ(case)
    )()


def test_a_mutated_ros_map_is_read_or_refused_in_one_line(
    seeds: dict[str, bytes], tmp_path_factory: pytest.TempPathFactory
) -> None:
    tmp = tmp_path_factory.mktemp("fuzz-map")

    def case(yml: bytes, pgm: bytes) -> None:
        (tmp / "map.yaml").write_bytes(yml)
        (tmp / "map.pgm").write_bytes(pgm)
        _check(read_ros_map, tmp / "map.yaml")

    given(mutated(seeds["map_yaml"]), st.just(seeds["map_pgm"]) | mutated(seeds["map_pgm"]))(FUZZ(case))()


@pytest.mark.parametrize("estimator", ["graph", "pf", "rbpf", "multiscan"])
def test_slam2d_run_on_a_mutated_log_exits_cleanly(
    seeds: dict[str, bytes], tmp_path_factory: pytest.TempPathFactory, estimator: str
) -> None:
    """The whole command on a mutated CARMEN log: exit 0 with a complete run folder, or exit 2
    with one line; never a traceback."""
    import json

    from typer.testing import CliRunner

    from slam2d.cli import app

    runner = CliRunner()
    tmp = tmp_path_factory.mktemp(f"fuzz-run-{estimator}")

    def case(data: bytes) -> None:
        log = tmp / "log.clf"
        log.write_bytes(data)
        out = tmp / "out"
        args = ["run", str(log), "--out", str(out), "--estimator", estimator]
        with _alarm(60):
            res = runner.invoke(app, [*args, *(["--beams", "5"] if estimator == "multiscan" else [])])
        assert "Traceback" not in res.output, res.output
        if res.exit_code == 0:
            report = json.loads((out / "report.json").read_text())
            assert report["status"] == "complete" and (out / "trajectory.tum").is_file()
        else:
            assert res.exit_code == 2, res.output
            lines = [ln for ln in res.output.splitlines() if ln.strip() and "━" not in ln]
            assert len(lines) == 1 and lines[0].startswith("error:"), res.output

    given(mutated(seeds["carmen"]))(settings(FUZZ, max_examples=25)(case))()
