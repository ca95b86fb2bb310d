"""``slam2d bound``: the printed figures are the bound's, bad arguments give one-line errors."""

from __future__ import annotations

import re

import pytest
from typer.testing import CliRunner

from slam2d.analysis.bounds import laser_normalized_time, map_error_bound
from slam2d.cli import app
from slam2d.sensors.specs import sensor_spec
from tests.cli_helpers import one_line_error

runner = CliRunner()


def _value(output: str, label: str) -> str:
    for line in output.splitlines():
        if label in line:
            return line.split("│")[-2].strip()
    raise AssertionError(f"{label!r} not in output:\n{output}")


def test_bound_prints_the_bound_of_the_module() -> None:
    args = ["bound", "--sensor", "sharp_gp2d12", "--density", "0.1", "--size", "100", "--time", "600"]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    b = map_error_bound(sensor_spec("sharp_gp2d12"), 0.1, 100, 600.0)
    assert float(_value(res.stdout, "E[o_ab]")) == pytest.approx(float(b.expected_obs), rel=1e-3)
    assert float(_value(res.stdout, "p(inc | F)")) == pytest.approx(float(b.p_inc_full), rel=1e-3)
    nu = re.match(r"([0-9.e+-]+) cells", _value(res.stdout, "E[nu] <="))
    assert nu is not None and float(nu.group(1)) == pytest.approx(float(b.expected_errors), rel=1e-3)
    assert _value(res.stdout, "converges") == "yes"
    lnt = float(laser_normalized_time(sensor_spec("sharp_gp2d12"), 0.1))
    assert float(_value(res.stdout, "laser-normalized")) == pytest.approx(lnt, rel=1e-3)


def test_bound_of_a_sensor_that_does_not_converge() -> None:
    res = runner.invoke(
        app, ["bound", "--sensor", "range_only", "--density", "0.1", "--size", "64", "--time", "9"]
    )
    assert res.exit_code == 0, res.output
    assert _value(res.stdout, "converges") == "no"
    assert "inf" in _value(res.stdout, "laser-normalized")


@pytest.mark.parametrize(
    ("change", "field"),
    [
        (("--sensor", "kinect"), "sensor"),
        (("--density", "0"), "density"),
        (("--density", "1.5"), "density"),
        (("--density", "nan"), "density"),
        (("--size", "0"), "size"),
        (("--time", "-3"), "time"),
        (("--cell", "0"), "cell"),
    ],
)
def test_bad_arguments_give_one_line_errors(change: tuple[str, str], field: str) -> None:
    opts = {"--sensor": "ir_ring5", "--density": "0.1", "--size": "64", "--time": "10"}
    opts[change[0]] = change[1]
    args = ["bound", *[x for kv in opts.items() for x in kv]]
    line = one_line_error(runner.invoke(app, args))
    assert f"'{field}'" in line
    if field == "sensor":
        assert "sick_lms200" in line  # names the valid sensors
