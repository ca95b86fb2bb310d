"""Injected odometry faults (``sim.odom_fault``): off by default, and each fault is what it says."""

from __future__ import annotations

import numpy as np
import pytest

from slam2d import geometry
from slam2d.config import SimConfig
from slam2d.errors import SimulationError
from slam2d.sim.simulate import SimResult, inject_odometry_fault, simulate


def _cfg(**kw: object) -> SimConfig:
    return SimConfig.model_validate({"steps": 500, **kw})


@pytest.fixture(scope="module")
def clean() -> dict[str, SimResult]:
    return {w: simulate(_cfg(world=w)) for w in ("office", "corridor", "random")}


@pytest.mark.parametrize("world", ["office", "corridor", "random"])
def test_no_fault_changes_nothing(clean: dict[str, SimResult], world: str) -> None:
    """The fault parameters alone change nothing; odom_fault=none returns the odometry as is."""
    ref = clean[world]
    assert ref.fault is None
    other = simulate(_cfg(world=world, odom_fault_start=10, odom_fault_duration=5, odom_fault_jump=3.0))
    np.testing.assert_array_equal(other.truth.poses, ref.truth.poses)
    np.testing.assert_array_equal(other.odometry.poses, ref.odometry.poses)
    np.testing.assert_array_equal(other.frames[-1].scan.ranges, ref.frames[-1].scan.ranges)
    out, fault = inject_odometry_fault(ref.odometry.poses, ref.truth.poses, _cfg(world=world))
    assert fault is None
    np.testing.assert_array_equal(out, ref.odometry.poses)


@pytest.mark.parametrize("world", ["office", "corridor"])
def test_frozen_turn(clean: dict[str, SimResult], world: str) -> None:
    ref = clean[world]
    sim = simulate(_cfg(world=world, odom_fault="freeze_turn", odom_fault_start=200, odom_fault_duration=30))
    f = sim.fault
    assert f is not None and f.kind == "freeze_turn"
    assert 200 < f.start and f.end == f.start + 30
    np.testing.assert_array_equal(sim.truth.poses, ref.truth.poses)  # only the odometry changes
    np.testing.assert_array_equal(sim.frames[-1].scan.ranges, ref.frames[-1].scan.ranges)
    o, r = sim.odometry.poses, ref.odometry.poses
    np.testing.assert_array_equal(o[: f.start], r[: f.start])
    # it holds scan start - 1's value ...
    np.testing.assert_array_equal(o[f.start : f.end], np.repeat(o[f.start - 1 : f.start], 30, axis=0))
    # ... while the robot turns by at least 20 deg ...
    yaw = np.unwrap(sim.truth.poses[:, 2])
    assert abs(yaw[f.end - 1] - yaw[f.start - 1]) >= np.deg2rad(20.0)
    assert f.size == pytest.approx(np.rad2deg(abs(yaw[f.end - 1] - yaw[f.start - 1])))
    # ... and then goes on with its own increments
    inc = geometry.between(o[f.end - 1 : -1], o[f.end :])
    np.testing.assert_allclose(inc, geometry.between(r[f.end - 1 : -1], r[f.end :]), atol=1e-9)


def test_frozen_turn_needs_a_turn() -> None:
    with pytest.raises(SimulationError, match="no turn"):
        simulate(_cfg(odom_fault="freeze_turn", odom_fault_turn_deg=180.0, odom_fault_duration=5))


@pytest.mark.parametrize("world", ["office", "corridor"])
def test_jump(clean: dict[str, SimResult], world: str) -> None:
    ref = clean[world]
    sim = simulate(_cfg(world=world, odom_fault="jump", odom_fault_start=250, odom_fault_jump_deg=90.0))
    f = sim.fault
    assert f is not None and (f.start, f.end, f.size) == (250, 251, 1.0)
    o, r = sim.odometry.poses, ref.odometry.poses
    np.testing.assert_array_equal(o[:250], r[:250])
    np.testing.assert_allclose(o[250:] - r[250:], np.tile([0.0, 1.0, 0.0], (250, 1)), atol=1e-12)


@pytest.mark.parametrize("wheel", ["left", "right"])
def test_wheel_scale(clean: dict[str, SimResult], wheel: str) -> None:
    """Differential drive: ``ds = (r + l) / 2``, ``dth = (r - l) / b``; one wheel's travel x 1.1."""
    ref = clean["office"]
    sim = simulate(
        _cfg(odom_fault="wheel_scale", odom_fault_start=100, odom_fault_duration=0, odom_fault_wheel=wheel)
    )
    f = sim.fault
    assert f is not None and (f.start, f.end, f.size) == (100, 500, 1.1)
    o, r, t = sim.odometry.poses, ref.odometry.poses, ref.truth.poses
    np.testing.assert_array_equal(o[:100], r[:100])
    inc_f = geometry.between(o[99:-1], o[100:])
    inc_r = geometry.between(r[99:-1], r[100:])
    true = geometry.between(t[99:-1], t[100:])
    ds = np.sign(true[:, 0]) * np.hypot(true[:, 0], true[:, 1])
    sign = 1.0 if wheel == "right" else -1.0
    dth_wheel = sign * 0.1 * (ds + sign * 0.25 * true[:, 2]) / 0.5  # (scaled - true wheel travel) / b
    np.testing.assert_allclose(geometry.wrap_angle(inc_f[:, 2] - inc_r[:, 2]), dth_wheel, atol=1e-9)
    # driving straight, the faulty wheel turns the odometry 0.1 * ds / b rad per step
    straight = (np.abs(true[:, 2]) < 2e-3) & (ds > 0.04)
    assert straight.sum() > 20
    np.testing.assert_allclose(inc_f[straight, 2] - inc_r[straight, 2], sign * 0.2 * ds[straight], atol=2e-4)
