"""The Python API: the README's driver example runs and maps; bad input gives a clean error."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from slam2d import api
from slam2d.errors import ConfigError, InputError
from slam2d.io.carmen import write_carmen
from slam2d.sim.simulate import simulate

README = Path(__file__).resolve().parents[1] / "README.md"


def _readme_example() -> str:
    text = README.read_text(encoding="utf-8")
    m = re.search(r"<!-- api-example -->\s*```python\n(.*?)```\s*<!-- /api-example -->", text, re.S)
    assert m, "README.md lost its api-example block"
    return m.group(1)


def test_readme_driver_example_runs_and_maps(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    scope: dict[str, object] = {}
    exec(compile(_readme_example(), "README.md:api-example", "exec"), scope)
    result, recording = scope["result"], scope["recording"]
    err = np.hypot(*(result.trajectory.poses[:, :2] - recording.truth.poses[:, :2]).T)  # type: ignore[attr-defined]
    assert len(result.trajectory) == 300  # type: ignore[attr-defined]
    assert err.mean() < 0.05, err.mean()  # odometry drifts ~0.3 m over these 300 steps
    for name in ("map.png", "map.pgm", "map.yaml", "trajectory.tum", "config.yaml", "report.json"):
        assert (tmp_path / "api-run" / name).is_file(), name


def test_api_run_matches_the_live_session(tmp_path: Path) -> None:
    cfg = api.config(["sim.steps=150"])
    sim = simulate(cfg.sim)
    write_carmen(tmp_path / "log.clf", sim.frames)
    outcome, report = api.run(tmp_path / "log.clf", cfg, out_dir=tmp_path / "out")
    slam = api.Slam(cfg)
    for f in api.open_log(tmp_path / "log.clf").frames:
        slam.update(f)
    np.testing.assert_array_equal(outcome.result.trajectory.poses, slam.result().trajectory.poses)
    assert report["complete"] and report["processed_scans"] == 150
    assert (tmp_path / "out" / "trajectory.tum").is_file()


def test_bad_driver_input_names_the_argument() -> None:
    slam = api.Slam(api.config(["estimator=pf"]))
    a = np.linspace(-1.5, 1.5, 10)
    with pytest.raises(InputError, match=r"ranges .* and angles .* must be equal"):
        slam.add_scan(0.0, np.ones(9), a, [0, 0, 0], range_max=10.0)
    with pytest.raises(InputError, match="odom must be a finite"):
        slam.add_scan(0.0, np.ones(10), a, [0, np.nan, 0], range_max=10.0)
    with pytest.raises(InputError, match="range_min < range_max"):
        slam.add_scan(0.0, np.ones(10), a, [0, 0, 0], range_max=-1.0)
    slam.add_scan(1.0, np.full(10, 2.0), a, [0, 0, 0], range_max=10.0)
    with pytest.raises(InputError, match="is not after"):
        slam.add_scan(1.0, np.full(10, 2.0), a, [0, 0, 0], range_max=10.0)
    with pytest.raises(ConfigError, match="estimator"):
        api.Slam(api.config(["estimator=nope"]))


def test_a_saved_session_goes_on_where_it_stopped(tmp_path: Path) -> None:
    frames = simulate(api.config(["sim.steps=300"]).sim).frames
    whole = api.Slam()
    for f in frames:
        whole.update(f)
    first = api.Slam()
    for f in frames[:150]:
        first.update(f)
    first.save_state(tmp_path / "state.npz")
    later = api.Slam.from_state(tmp_path / "state.npz")
    for f in frames[150:]:
        later.update(f)
    np.testing.assert_array_equal(whole.result().trajectory.poses, later.result().trajectory.poses)
    with pytest.raises(InputError, match="is not after"):
        later.update(frames[10])
