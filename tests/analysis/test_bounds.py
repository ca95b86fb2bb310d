"""The seed-000 map-error bound: the formulas, their properties, and the Monte Carlo check."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from slam2d.analysis.bound_montecarlo import check_bound, mapping_trial
from slam2d.analysis.bounds import (
    incorrect_update_probabilities,
    laser_normalized_time,
    map_error_bound,
    observation_rate,
)
from slam2d.errors import ConfigError
from slam2d.sensors.specs import SENSOR_NAMES, SensorSpec, sensor_spec


def _reference(s: SensorSpec, d: float, m: int, t: float, cell: float) -> tuple[float, ...]:
    """The seed's equations (1)-(9) term by term, in plain Python (independent of the module)."""
    e_e = (1 - d) * (1 - s.eps_empty) + d * s.eps_full
    e_f = d * (1 - s.eps_full) + (1 - d) * s.eps_empty
    k = math.ceil((s.max_range + s.range_noise) / cell)
    acc = 0.0
    p_e = 0.0
    p_f_sum = 0.0
    for tau in range(k + 1):
        p_obs = e_e ** (s.beam_width * tau**2) if tau * cell > s.range_noise else 1.0
        acc += tau * p_obs
        outer = (tau * cell + s.range_noise) ** 2
        inner = max(0.0, tau * cell - s.range_noise) ** 2
        p_f = min(1.0, s.beam_width * e_f / cell**2 * (outer - inner))
        if outer > 0:
            p_e += p_obs * p_f * (outer - inner) / outer
            p_f_sum += p_obs * p_f * inner / outer
    obs = 2 * t * s.rate_hz * s.beams * (s.beam_width + s.angle_noise) / m**2 * acc
    p_inc = max(p_e, p_f_sum)
    nu = m**2 * math.exp(-2 * obs * (0.5 - p_inc) ** 2) if p_inc < 0.5 else float(m**2)
    return e_e, e_f, obs, p_e, p_f_sum, nu


@pytest.mark.parametrize("name", SENSOR_NAMES)
def test_vectorised_bound_equals_the_seed_formulas(name: str) -> None:
    s = sensor_spec(name)
    dens = np.array([0.01, 0.07, 0.2, 0.45])
    times = np.array([0.5, 30.0])
    b = map_error_bound(s, dens[:, None], 128, times, cell=0.1)
    assert b.expected_obs.shape == (4, 2)
    for i, d in enumerate(dens):
        for j, t in enumerate(times):
            e_e, e_f, obs, p_e, p_f, nu = _reference(s, float(d), 128, float(t), 0.1)
            got = (b.e_empty[i, j], b.e_full[i, j], b.expected_obs[i, j], b.p_inc_empty[i, j])
            assert got == pytest.approx((e_e, e_f, obs, p_e), rel=1e-12, abs=1e-300)
            assert b.p_inc_full[i, j] == pytest.approx(p_f, rel=1e-12, abs=1e-300)
            assert b.expected_errors[i, j] == pytest.approx(nu, rel=1e-9)
            assert bool(b.converges[i, j]) == (max(p_e, p_f) < 0.5)


def test_bound_properties() -> None:
    s = sensor_spec("sick_lms200")
    b = map_error_bound(s, 0.1, 100, np.array([0.0, 1.0, 5.0, 20.0]))
    assert np.allclose(b.e_empty + b.e_full, 1.0)
    assert b.expected_errors[0] == 100**2 and np.all(np.diff(b.expected_errors) < 0)
    # E[o_ab] is linear in T and falls as 1 / M^2
    assert observation_rate(s, 0.1, 50) == pytest.approx(4 * observation_rate(s, 0.1, 100))
    # no range information (sigma_r = r+): cells are certainly empty only beyond r+, where beams
    # hardly get, so p(inc | F) is tiny, while empty cells get "occupied" updates all the time
    p_e, p_f = incorrect_update_probabilities(sensor_spec("bearing_only"), 0.2)
    assert p_f < 1e-3 and p_e > 0.5


def test_laser_normalized_time_equalises_the_bounds() -> None:
    laser = sensor_spec("sick_lms200")
    assert laser_normalized_time(laser, [0.05, 0.2]) == pytest.approx([1.0, 1.0])
    for name in ("sharp_gp2d12", "hokuyo_urg04lx", "ir_ring5"):
        s = sensor_spec(name)
        ratio = float(laser_normalized_time(s, 0.05))
        assert math.isfinite(ratio) and ratio > 0
        for m, t in ((64, 3.0), (200, 40.0)):
            ref = map_error_bound(laser, 0.05, m, t).expected_errors
            got = map_error_bound(s, 0.05, m, ratio * t).expected_errors
            assert got == pytest.approx(ref, rel=1e-9)
    assert math.isinf(float(laser_normalized_time(sensor_spec("range_only"), 0.05)))


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"density": 0.0}, "density"),
        ({"density": 1.0}, "density"),
        ({"density": float("nan")}, "density"),
        ({"size": 0}, "size"),
        ({"time": -1.0}, "time"),
        ({"cell": 0.0}, "cell"),
    ],
)
def test_bad_arguments_are_config_errors(kwargs: dict[str, float], field: str) -> None:
    args: dict[str, float] = {"density": 0.1, "size": 64, "time": 1.0, "cell": 0.1}
    args.update(kwargs)
    with pytest.raises(ConfigError) as exc:
        map_error_bound(
            sensor_spec("ir_ring5"), args["density"], int(args["size"]), args["time"], args["cell"]
        )
    assert exc.value.field == field


def test_mapping_trial_counts_follow_the_truth() -> None:
    rng = np.random.default_rng(0)
    occ, ce, cf = mapping_trial(sensor_spec("hokuyo_urg04lx"), 0.1, 84, 60, rng)
    assert occ.shape == ce.shape == cf.shape == (84, 84)
    assert abs(occ.mean() - 0.1) < 0.02
    # most updates of empty cells say empty, most updates of occupied cells say occupied
    assert cf[~occ].sum() < 0.05 * ce[~occ].sum()
    assert ce[occ].sum() < 0.1 * cf[occ].sum()
    a = mapping_trial(sensor_spec("ir_ring5"), 0.1, 64, 100, np.random.default_rng(3))
    b = mapping_trial(sensor_spec("ir_ring5"), 0.1, 64, 100, np.random.default_rng(3))
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))


# (sensor, density, bound fractions of M^2 at which durations are taken): a reduced grid of the
# benchmark benchmarks/bound_montecarlo.py
REDUCED = [
    ("sick_lms200", 0.05, (0.5, 0.05)),
    ("sick_lms200", 0.2, (0.5,)),
    ("sharp_gp2d12", 0.05, (0.5, 0.05)),
    ("sharp_gp2d12", 0.2, (0.5, 0.05)),
    ("hokuyo_urg04lx", 0.05, (0.5, 0.05)),
    ("ir_ring5", 0.01, (0.5, 0.05)),
    ("ir_ring5", 0.1, (0.5, 0.05)),
]


@pytest.mark.parametrize(("name", "density", "fractions"), REDUCED)
def test_monte_carlo_error_stays_under_the_bound(
    name: str, density: float, fractions: tuple[float, ...]
) -> None:
    s = sensor_spec(name)
    rng = np.random.default_rng(hash((name, density)) % 2**32)
    p = max(float(x) for x in incorrect_update_probabilities(s, density))
    assert p < 0.5  # these settings are ones where the bound claims convergence
    means = []
    for f in fractions:
        m = 64 if s.max_range < 1.0 else 84 if s.max_range < 5.0 else 164
        k = float(observation_rate(s, density, m))
        t = math.log(1.0 / f) / (2.0 * k * (0.5 - p) ** 2)
        c = check_bound(s, density, t, 12, rng)
        assert c.size == m and c.converges
        assert c.holds_fraction >= 0.99, (name, density, f, c.stats.errors, c.bound_errors)
        means.append(c.mean_errors)
    assert means[0] > 0  # the check measures real errors, not an empty map
    assert all(b < a for a, b in itertools.pairwise(means))  # more time, fewer errors


def test_sensors_without_convergence_build_wrong_maps() -> None:
    rng = np.random.default_rng(7)
    for name in ("bearing_only", "range_only"):
        c = check_bound(sensor_spec(name), 0.1, 10.0, 2, rng)
        assert not c.converges and c.bound_errors == c.size**2
        assert c.mean_errors > 0.5 * c.size**2  # most cells wrong: no range (or bearing) to place them
