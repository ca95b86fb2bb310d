"""The analytic bound on the expected error of an occupancy map built with a given sensor (Beevers and Huang).

Beevers and Huang ("Mapping with limited sensing", slides "Model" to "Application: comparing real
sensors") fixes the mapping algorithm and bounds the expected number of wrongly mapped cells for
any sensor of its model (:class:`slam2d.sensors.specs.SensorSpec`). The slides print the
formulas without numbers; this module numbers them in the order they appear there:

- (1) ``E_E = (1 - d)(1 - eps_E) + d eps_F``: probability that some cell in a beam registers
  as empty;
- (2) ``E_F = d (1 - eps_F) + (1 - d) eps_E``: probability that it registers as occupied;
- (3) ``E[o_ab] >= 2 T F rho (Delta_beta + sigma_beta) / M^2 * sum_{tau=0}^{K} tau p_obs``,
  ``K = ceil((r+ + sigma_r) / delta)``: expected number of updates of any cell;
- (4) ``p_obs >= E_E^(Delta_beta tau^2)`` if ``tau delta > sigma_r``, else 1;
- (5) ``p_f = min{1, Delta_beta E_F / delta^2 * ((tau delta + sigma_r)^2 - max{0, tau delta - sigma_r}^2)}``;
- (6) ``p(inc | E) <= sum_tau p_obs p_f ((tau delta + sigma_r)^2 - max{0, tau delta - sigma_r}^2)
  / (tau delta + sigma_r)^2``;
- (7) ``p(inc | F) <= sum_tau p_obs p_f max{0, tau delta - sigma_r}^2 / (tau delta + sigma_r)^2``;
- (8) the map converges if ``p_inc < 1/2``;
- (9) if so, ``E[nu] <= M^2 exp{-2 E[o_ab] (1/2 - p_inc)^2}`` (Chernoff bound), ``nu`` the number
  of cells whose maximum-likelihood estimate is wrong.

``d`` is the density of occupied cells, ``M`` the side of the square grid (cells), ``delta`` the
cell size (m), ``T`` the mapping time (s); ``tau`` counts cells of distance from the sensor.
``p_inc`` in (8) and (9) is the larger of (6) and (7), so that the bound covers both kinds of
cell. A ``tau`` term whose denominator ``(tau delta + sigma_r)^2`` is 0 (``tau = 0`` with
``sigma_r = 0``) covers no area and contributes 0.

Beevers and Huang's "laser-normalized running time" of a sensor is the time it needs, relative to the
scanning laser, to reach the same bound (9): ``E[o_ab]`` grows linearly in ``T``, so equal
bounds need ``T_s / T_laser = k_laser (1/2 - p_laser)^2 / (k_s (1/2 - p_s)^2)`` with
``k = E[o_ab] / T``; it depends only on the sensors, the density and the cell size, not on ``M``
or ``T`` (infinite if the sensor does not converge).

Everything is vectorised over the density (and time) with numpy broadcasting; the sum over
``tau`` runs along a trailing axis.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from slam2d.errors import ConfigError
from slam2d.sensors.specs import LASER_REFERENCE, SensorSpec, sensor_spec

FloatArray = NDArray[np.float64]

__all__ = [
    "DEFAULT_CELL",
    "MapErrorBound",
    "beam_register_rates",
    "incorrect_update_probabilities",
    "laser_normalized_time",
    "map_error_bound",
    "observation_rate",
]

DEFAULT_CELL = 0.1
"""Default cell size delta (m) of the bound and its Monte Carlo check."""


def _check_density(density: ArrayLike) -> FloatArray:
    d = np.asarray(density, dtype=np.float64)
    if not np.all(np.isfinite(d)) or np.any(d <= 0.0) or np.any(d >= 1.0):
        raise ConfigError("density", "must be inside (0, 1)")
    return d


def _check_cell(cell: float) -> float:
    if not (math.isfinite(cell) and cell > 0.0):
        raise ConfigError("cell", "must be a positive cell size in metres")
    return float(cell)


def _check_size(size: int) -> int:
    if int(size) != size or size < 1:
        raise ConfigError("size", "must be a positive whole number of cells")
    return int(size)


def beam_register_rates(spec: SensorSpec, density: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """``(E_E, E_F)`` of equations (1) and (2): a beam cell registers as empty / occupied."""
    d = _check_density(density)
    e_e = (1.0 - d) * (1.0 - spec.eps_empty) + d * spec.eps_full
    e_f = d * (1.0 - spec.eps_full) + (1.0 - d) * spec.eps_empty
    return e_e, e_f


def _tau_terms(spec: SensorSpec, cell: float) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """``tau`` (K+1,), the outer radius^2, the uncertain-ring area term and the inner radius^2 (m^2)."""
    k = math.ceil((spec.max_range + spec.range_noise) / cell)
    tau = np.arange(k + 1, dtype=np.float64)
    outer = (tau * cell + spec.range_noise) ** 2
    inner = np.maximum(0.0, tau * cell - spec.range_noise) ** 2
    return tau, outer, outer - inner, inner


def _p_obs(spec: SensorSpec, e_e: FloatArray, tau: FloatArray, cell: float) -> FloatArray:
    """Equation (4): ``(..., K+1)`` lower bound on the probability that the beam reaches ``tau``."""
    far = tau * cell > spec.range_noise
    p = e_e[..., None] ** (spec.beam_width * tau**2)
    return np.asarray(np.where(far, p, 1.0), dtype=np.float64)


def observation_rate(
    spec: SensorSpec, density: ArrayLike, size: int, cell: float = DEFAULT_CELL
) -> FloatArray:
    """``E[o_ab] / T`` (updates per second) of equation (3), for densities of any shape."""
    cell = _check_cell(cell)
    size = _check_size(size)
    e_e, _ = beam_register_rates(spec, density)
    tau, _, _, _ = _tau_terms(spec, cell)
    s = np.sum(tau * _p_obs(spec, e_e, tau, cell), axis=-1)
    rate = 2.0 * spec.rate_hz * spec.beams * (spec.beam_width + spec.angle_noise) / size**2
    return np.asarray(rate * s, dtype=np.float64)


def incorrect_update_probabilities(
    spec: SensorSpec, density: ArrayLike, cell: float = DEFAULT_CELL
) -> tuple[FloatArray, FloatArray]:
    """``(p(inc | E), p(inc | F))``: the upper bounds (6) and (7), with ``p_f`` of equation (5)."""
    cell = _check_cell(cell)
    e_e, e_f = beam_register_rates(spec, density)
    tau, outer, ring, inner = _tau_terms(spec, cell)
    p_obs = _p_obs(spec, e_e, tau, cell)
    p_f = np.minimum(1.0, spec.beam_width * e_f[..., None] / cell**2 * ring)
    safe = np.where(outer > 0.0, outer, 1.0)
    frac_e = np.where(outer > 0.0, ring / safe, 0.0)
    frac_f = np.where(outer > 0.0, inner / safe, 0.0)
    p_inc_e = np.sum(p_obs * p_f * frac_e, axis=-1)
    p_inc_f = np.sum(p_obs * p_f * frac_f, axis=-1)
    return np.asarray(p_inc_e, dtype=np.float64), np.asarray(p_inc_f, dtype=np.float64)


@dataclass(frozen=True)
class MapErrorBound:
    """Beevers and Huang's bound for one sensor, broadcast over densities and times.

    Attributes:
        e_empty: E_E, equation (1).
        e_full: E_F, equation (2).
        expected_obs: lower bound on E[o_ab], equation (3) (updates of any one cell).
        p_inc_empty: upper bound on p(inc | E), equation (6).
        p_inc_full: upper bound on p(inc | F), equation (7).
        p_inc: ``max(p_inc_empty, p_inc_full)``.
        converges: ``p_inc < 1/2``, condition (8).
        expected_errors: upper bound on E[nu] (cells), equation (9); ``M^2`` where (8) fails.
        size: M, cells per side.
    """

    e_empty: FloatArray
    e_full: FloatArray
    expected_obs: FloatArray
    p_inc_empty: FloatArray
    p_inc_full: FloatArray
    p_inc: FloatArray
    converges: NDArray[np.bool_]
    expected_errors: FloatArray
    size: int

    @property
    def error_fraction(self) -> FloatArray:
        """``expected_errors / M^2``: the bound as a fraction of the map's cells."""
        return np.asarray(self.expected_errors / self.size**2, dtype=np.float64)


def map_error_bound(
    spec: SensorSpec, density: ArrayLike, size: int, time: ArrayLike, cell: float = DEFAULT_CELL
) -> MapErrorBound:
    """The bound (1)-(9) for ``spec`` on an ``size x size`` grid of ``cell`` m cells after ``time`` s.

    ``density`` and ``time`` broadcast against each other (for example densities ``(D, 1)`` and
    times ``(T,)`` give ``(D, T)`` arrays).
    """
    t = np.asarray(time, dtype=np.float64)
    if not np.all(np.isfinite(t)) or np.any(t < 0.0):
        raise ConfigError("time", "must be a finite number of seconds >= 0")
    d = _check_density(density)
    e_e, e_f = beam_register_rates(spec, d)
    rate = observation_rate(spec, d, size, cell)
    p_e, p_f = incorrect_update_probabilities(spec, d, cell)
    p_inc = np.maximum(p_e, p_f)
    conv = p_inc < 0.5
    obs = rate * t
    m2 = float(size) ** 2
    chernoff = m2 * np.exp(-2.0 * obs * (0.5 - p_inc) ** 2)
    errors = np.where(conv, chernoff, m2)
    full = np.broadcast_shapes(d.shape, t.shape)

    def b(x: ArrayLike) -> FloatArray:
        return np.asarray(np.broadcast_to(x, full), dtype=np.float64)

    return MapErrorBound(
        e_empty=b(e_e),
        e_full=b(e_f),
        expected_obs=b(obs),
        p_inc_empty=b(p_e),
        p_inc_full=b(p_f),
        p_inc=b(p_inc),
        converges=np.asarray(np.broadcast_to(conv, full), dtype=np.bool_),
        expected_errors=b(errors),
        size=int(size),
    )


def laser_normalized_time(
    spec: SensorSpec,
    density: ArrayLike,
    cell: float = DEFAULT_CELL,
    reference: SensorSpec | None = None,
) -> FloatArray:
    """Beevers and Huang's laser-normalized running time: ``T_sensor / T_laser`` for equal bounds (9).

    ``reference`` defaults to the SICK LMS 200 of the catalogue. ``inf`` where ``spec`` does not
    converge; ``nan`` where the reference itself does not.
    """
    ref = sensor_spec(LASER_REFERENCE) if reference is None else reference
    d = _check_density(density)
    size = 1  # E[o_ab] / T scales as 1 / M^2 for both sensors: M cancels

    def strength(s: SensorSpec) -> FloatArray:
        p_e, p_f = incorrect_update_probabilities(s, d, cell)
        p = np.maximum(p_e, p_f)
        k = observation_rate(s, d, size, cell)
        return np.asarray(np.where(p < 0.5, k * (0.5 - p) ** 2, 0.0), dtype=np.float64)

    ks, kr = strength(spec), strength(ref)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(kr > 0.0, np.where(ks > 0.0, kr / np.where(ks > 0.0, ks, 1.0), np.inf), np.nan)
    return np.asarray(ratio, dtype=np.float64)
