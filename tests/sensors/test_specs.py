"""The sensor catalogue: every entry valid, lookups, the seed's three real sensors."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from slam2d.errors import ConfigError
from slam2d.sensors.specs import (
    LASER_REFERENCE,
    SEED_REAL_SENSORS,
    SENSOR_NAMES,
    SensorSpec,
    all_sensors,
    ring_angles,
    sensor_spec,
)

REQUIRED = {
    "sick_lms200",
    "polaroid_6500",
    "sharp_gp2d12",
    "hokuyo_urg04lx",
    "ir_ring5",
    "bearing_only",
    "range_only",
}


def test_catalogue_holds_the_issue_sensors_with_sources() -> None:
    assert REQUIRED <= set(SENSOR_NAMES)
    assert set(SEED_REAL_SENSORS) <= set(SENSOR_NAMES) and LASER_REFERENCE in SEED_REAL_SENSORS
    model_fields = ("beams", "rate_hz", "angle_noise", "beam_width", "max_range", "range_noise")
    for s in all_sensors():
        assert sensor_spec(s.name) is s
        assert s.beam_angles.shape == (s.beams,)
        assert np.all(np.abs(s.beam_angles) <= math.pi + 1e-12)
        for f in (*model_fields, "eps_empty", "eps_full"):
            assert s.source(f), f"{s.name}.{f} has no source"


def test_datasheet_values_of_the_real_sensors() -> None:
    sick = sensor_spec("sick_lms200")
    assert (sick.beams, sick.rate_hz, sick.max_range) == (181, 75.0, 8.0)
    assert sick.beam_angles[0] == pytest.approx(-math.pi / 2) and sick.beam_angles[-1] == pytest.approx(
        math.pi / 2
    )
    assert np.diff(sick.beam_angles) == pytest.approx(np.full(180, math.radians(1.0)))
    sonar = sensor_spec("polaroid_6500")
    assert sonar.max_range == pytest.approx(10.7) and sonar.beam_width > 20 * sick.beam_width
    ir = sensor_spec("sharp_gp2d12")
    assert (ir.min_range, ir.max_range) == (0.1, 0.8)
    ring = sensor_spec("ir_ring5")
    assert np.degrees(ring.beam_angles) == pytest.approx([-90.0, -45.0, 0.0, 45.0, 90.0])
    assert sensor_spec("range_only").opening == pytest.approx(2 * math.pi)
    bo = sensor_spec("bearing_only")
    assert bo.range_noise >= bo.max_range  # no range information


def test_unknown_sensor_names_the_valid_ones() -> None:
    with pytest.raises(ConfigError) as exc:
        sensor_spec("kinect")
    msg = str(exc.value)
    assert "kinect" in msg and all(n in msg for n in SENSOR_NAMES) and "\n" not in msg


def test_bad_spec_values_are_config_errors() -> None:
    good = sensor_spec("ir_ring5")
    for change in ({"eps_full": 0.7}, {"beams": 4}, {"max_range": 0.0}, {"range_noise": -1.0}):
        with pytest.raises(ConfigError):
            dataclasses.replace(good, **change)
    spec = dataclasses.replace(good, eps_empty=0.1)
    assert isinstance(spec, SensorSpec) and spec.eps_empty == 0.1


def test_ring_angles_are_the_seed_ring() -> None:
    a = ring_angles(8)
    assert np.sort(np.mod(a, 2 * math.pi)) == pytest.approx(np.arange(8) * math.pi / 4)
