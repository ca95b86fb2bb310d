"""Encoder + gyro odometry on simulated multi-rate logs, against the truth."""

from __future__ import annotations

import numpy as np
import pytest

from slam2d import geometry
from slam2d.config import build_config
from slam2d.io.tabular import tabular_odometry
from slam2d.motion.differential import (
    WheelGeometry,
    dead_reckon,
    differential_odometry,
    fog_heading,
    gyro_heading,
    standstill_spans,
)
from slam2d.sim.multisensor import MultiSensorSim, simulate_multisensor


def _errors(ms: MultiSensorSim, poses: np.ndarray, stamps: np.ndarray) -> tuple[float, float]:
    """Largest position error (m) over the run and the path length (m), odom frame put on the truth start."""
    truth = ms.truth_at(stamps)
    est = geometry.compose(truth[0], poses)
    err = np.hypot(*(est[:, :2] - truth[:, :2]).T)
    length = float(np.sum(np.hypot(*np.diff(truth[:, :2], axis=0).T)))
    return float(err.max()), length


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_encoder_gyro_within_one_percent(seed: int) -> None:
    cfg = build_config(overrides=[f"sim.seed={seed}", "sim.steps=900", "fusion_sim.camera_hz=0"])
    ms = simulate_multisensor(cfg)
    log = ms.log
    # really multi-rate: 50 Hz encoders, 200 Hz gyro, 10 Hz lidar, jittered stamps
    assert abs(np.median(np.diff(log.encoder_t)) - 0.02) < 1e-3
    assert log.gyro_t is not None and abs(np.median(np.diff(log.gyro_t)) - 0.005) < 1e-3
    notes: list[str] = []
    track = tabular_odometry(log, notes)
    assert any("gyro bias from 1 wheel standstills" in n for n in notes)
    worst, length = _errors(ms, track.poses, track.stamps)
    print(f"seed {seed}: path {length:.1f} m, max error {worst:.3f} m = {100 * worst / length:.2f} %")
    assert length > 25.0
    assert worst <= 0.01 * length
    # the wheels alone drift (unequal true radii): the gyro is what keeps the heading
    wheels = differential_odometry(log.encoder_t, log.encoder_left, log.encoder_right, log.wheels)
    assert _errors(ms, wheels.poses, wheels.stamps)[0] > 2.0 * worst


def test_gyro_bias_needs_a_standstill() -> None:
    """Without a standstill the 0.01 rad/s turn-on bias is not removed and the bar is missed."""
    cfg = build_config(overrides=["sim.steps=600", "fusion_sim.camera_hz=0", "fusion_sim.still_s=0"])
    ms = simulate_multisensor(cfg)
    notes: list[str] = []
    track = tabular_odometry(ms.log, notes)
    assert any("no wheel standstill" in n for n in notes)
    worst, length = _errors(ms, track.poses, track.stamps)
    assert worst > 0.02 * length


def test_dead_reckon_exact_on_arcs() -> None:
    """Midpoint integration is exact on constant-curvature steps: a full circle closes."""
    n = 36
    radius = 2.0
    ds = np.full(n, 2 * np.pi * radius / n)
    dth = np.full(n, 2 * np.pi / n)
    p = dead_reckon(ds, dth)
    assert np.allclose(p[-1], [0.0, 0.0, 0.0], atol=1e-9)
    # a regular polygon with sides ds: its vertices lie on one circle of radius R (pi/n) / sin(pi/n)
    centre = p[:-1, :2].mean(axis=0)
    r = np.hypot(*(p[:, :2] - centre).T)
    assert np.allclose(r, radius * (np.pi / n) / np.sin(np.pi / n), rtol=1e-9)
    assert np.allclose(centre, [0.0, radius], atol=0.01)


def test_wheel_geometry_and_headings() -> None:
    w = WheelGeometry(ticks_per_rev=1000, left_radius=0.1, right_radius=0.1, wheel_base=0.5)
    t = np.linspace(0.0, 10.0, 101)
    # left wheel still, right wheel one revolution per second: turning about the left wheel
    left = np.zeros(101, dtype=np.int64)
    right = np.rint(t * 1000).astype(np.int64)
    tr = differential_odometry(t, left, right, w)
    rate = 2 * np.pi * 0.1 / 0.5  # rad/s
    assert np.isclose(np.unwrap(tr.poses[:, 2])[-1], rate * 10.0, rtol=1e-9)
    # gyro at another rate with a constant bias that a standstill reveals
    gt = np.linspace(-2.0, 10.0, 2401)
    wz = np.where(gt < 0.0, 0.0, rate) + 0.02
    h = gyro_heading(gt, wz, t, bias_t=[-1.0], bias=[0.02])
    assert np.allclose(h - h[0], rate * t, atol=1e-3)
    # FOG increments
    ft = np.linspace(0.0, 10.0, 1001)
    fh = fog_heading(ft, np.full(1001, rate * 0.01), t)
    assert np.allclose(fh, rate * t, atol=1e-9)
    spans = standstill_spans(np.arange(10.0), [0, 0, 0, 0, 1, 2, 2, 2, 2, 2], [0] * 10, min_s=2.0)
    assert spans == [(0.0, 3.0), (5.0, 9.0)]


def test_multisensor_simulation_is_deterministic() -> None:
    cfg = build_config(
        overrides=["sim.steps=100", "fusion_sim.camera_hz=1", "camera.width=40", "camera.height=30"]
    )
    a, b = simulate_multisensor(cfg), simulate_multisensor(cfg)
    for key in ("encoder_t", "encoder_left", "gyro_wz", "lidar_ranges", "camera_rgb", "camera_depth"):
        np.testing.assert_array_equal(getattr(a.log, key), getattr(b.log, key))
    c = simulate_multisensor(
        build_config(overrides=["sim.steps=100", "sim.seed=1", "fusion_sim.camera_hz=0"])
    )
    assert not np.array_equal(a.log.gyro_wz, c.log.gyro_wz)
