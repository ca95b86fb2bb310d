"""Implausible numbers from a log are named in one line (or held, with a note), never a traceback
or a map that grows without bound; streams are read whole."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from slam2d.config import build_config
from slam2d.errors import InputError, MapError
from slam2d.io.carmen import write_carmen
from slam2d.io.logs import read_log
from slam2d.maps.occupancy import OccupancyGrid
from slam2d.sim.simulate import simulate
from slam2d.types import Frame


@pytest.fixture(scope="module")
def clean(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[Frame]]:
    sim = simulate(build_config(None, ["sim.steps=40"]).sim)
    p = tmp_path_factory.mktemp("bad") / "clean.clf"
    write_carmen(p, sim.frames)
    return p, sim.frames


def _with_odometry(frames: list[Frame], path: Path, shift: float, at: int = 10) -> Path:
    out = [
        Frame(f.index, f.scan, f.odom + (np.array([shift, 0.0, 0.0]) if i >= at else 0.0))
        for i, f in enumerate(frames)
    ]
    write_carmen(path, out)
    return path


@pytest.mark.parametrize("shift", [1e3, 1e6])
def test_an_odometry_jump_is_held_with_a_note(
    clean: tuple[Path, list[Frame]], tmp_path: Path, shift: float
) -> None:
    _, frames = clean
    log = read_log(_with_odometry(frames, tmp_path / "jump.clf", shift))
    notes = [n for n in log.notes if "odometry jumps" in n]
    assert len(notes) == 1 and "scan 10" in notes[0]
    steps = np.hypot(*np.diff(np.array([f.odom[:2] for f in log.frames]), axis=0).T)
    assert steps.max() < 1.0  # no kilometre left in the odometry


def test_clean_logs_have_no_jump(clean: tuple[Path, list[Frame]]) -> None:
    path, frames = clean
    log = read_log(path)
    assert not [n for n in log.notes if "odometry jumps" in n]
    np.testing.assert_allclose([f.odom for f in log.frames], [f.odom for f in frames], atol=1e-5)


def test_an_odometry_coordinate_beyond_any_building_is_refused(
    clean: tuple[Path, list[Frame]], tmp_path: Path
) -> None:
    _, frames = clean
    with pytest.raises(InputError, match="beyond any building"):
        read_log(_with_odometry(frames, tmp_path / "far.clf", 1e8, at=0))


@pytest.mark.parametrize(
    ("old", "new", "needle"),
    [
        ("PARAM robot_frontlaser_offset 0.0", "PARAM robot_frontlaser_offset nan", "robot_frontlaser_offset"),
        ("PARAM robot_frontlaser_offset 0.0", "PARAM robot_frontlaser_offset 1e9", "robot_frontlaser_offset"),
        ("ROBOTLASER1 0 -1.5707963267948966 3.14", "ROBOTLASER1 0 -1.5707963267948966 nan", "field_of_view"),
        (
            "PARAM robot_frontlaser_offset 0.0",
            "PARAM robot_front_laser_max 0\nPARAM robot_frontlaser_offset 0.0",
            "robot_front_laser_max",
        ),
        (
            "PARAM robot_frontlaser_offset 0.0",
            "PARAM robot_front_laser_max -5\nPARAM robot_frontlaser_offset 0.0",
            "robot_front_laser_max",
        ),
        (
            "PARAM robot_frontlaser_offset 0.0",
            "PARAM robot_front_laser_max nan\nPARAM robot_frontlaser_offset 0.0",
            "robot_front_laser_max",
        ),
    ],
)
def test_implausible_laser_fields_name_their_line(
    clean: tuple[Path, list[Frame]], tmp_path: Path, old: str, new: str, needle: str
) -> None:
    path, _ = clean
    text = path.read_text()
    assert old in text
    bad = tmp_path / "bad.clf"
    bad.write_text(text.replace(old, new, 1))
    with pytest.raises(InputError, match=needle) as exc:
        read_log(bad)
    assert exc.value.line is not None


def test_map_growth_is_bounded_with_a_named_cause() -> None:
    cfg = build_config(None, ["grid.max_cells=1000000"]).grid
    grid = OccupancyGrid(cfg)
    with pytest.raises(MapError, match=r"grid\.max_cells"):
        grid.integrate(np.zeros(2), np.array([[5000.0, 0.0]]), np.array([True]))


def test_a_pipe_is_read_whole(clean: tuple[Path, list[Frame]], tmp_path: Path) -> None:
    path, frames = clean
    for cat in (f"cat {path}", f"gzip -c {path}"):
        code = (
            "import sys; from slam2d.io.logs import read_log; "
            "log = read_log('/dev/stdin'); print(len(log.frames)); print(log.notes[-1])"
        )
        proc = subprocess.run(
            f'{cat} | {sys.executable} -c "{code}"', shell=True, capture_output=True, text=True, timeout=120
        )
        assert proc.returncode == 0, proc.stderr
        n, note = proc.stdout.splitlines()[:2]
        assert int(n) == len(frames) and "read from a stream" in note


def test_a_laser_pose_far_from_the_robot_names_its_line(
    clean: tuple[Path, list[Frame]], tmp_path: Path
) -> None:
    path, _ = clean
    lines = path.read_text().splitlines()
    k = next(i for i, ln in enumerate(lines) if ln.startswith("ROBOTLASER1"))
    tok = lines[k].split()
    n = int(tok[8])
    m = int(tok[9 + n])
    tok[10 + n + m] = "1e9"  # laser_pose_x
    lines[k] = " ".join(tok)
    bad = tmp_path / "far_laser.clf"
    bad.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match="laser pose") as exc:
        read_log(bad)
    assert exc.value.line == k + 1
