"""The quarter-car model against exact linear solutions, convergence order and invariants."""

import math

import numpy as np
import pytest
from scipy.linalg import expm

from skyhook_common.errors import ParameterError
from skyhook_common.vehicle import QuarterCarParams
from skyhook_plant.quarter_car import (
    accelerations,
    derived_signals,
    passive_frequency_response,
    rk4_period,
    state_matrices,
)
from skyhook_plant.road import HarmonicRoad

PAPER = QuarterCarParams()


def no_road(t):
    return 0.0, 0.0


def simulate(p, state, duration_s, period_s, substeps, road, coeff):
    steps = round(duration_s / period_s)
    for k in range(steps):
        state = rk4_period(p, state, k * period_s, period_s, substeps, road, 0.0, coeff)
    return np.array(state)


def test_paper_defaults_and_derived_damping():
    assert (PAPER.m1, PAPER.m2, PAPER.k1, PAPER.k2) == (36.0, 240.0, 160_000.0, 16_000.0)
    assert PAPER.c1 == pytest.approx(2 * 0.03 * 36 * math.sqrt(160_000 / 36))
    assert PAPER.c_max == pytest.approx(2 * 0.15 * 240 * math.sqrt(16_000 / 240))
    assert PAPER.c_min == pytest.approx(2 * 0.001 * 240 * math.sqrt(16_000 / 240))
    assert PAPER.ratio_from_damping(PAPER.c_max) == pytest.approx(0.15)


def test_coupled_modes_are_the_papers():
    body, wheel = PAPER.undamped_mode_frequencies_hz()
    assert body == pytest.approx(1.24, abs=0.01)
    assert wheel == pytest.approx(11.1, abs=0.1)


@pytest.mark.parametrize('kwargs, name', [
    ({'m1': 0.0}, 'm1'), ({'m2': -1.0}, 'm2'), ({'k1': float('nan')}, 'k1'), ({'k2': 'stiff'}, 'k2'),
    ({'zeta1': -0.1}, 'zeta1'), ({'zeta_min': 0.2}, 'zeta_min'), ({'zeta_max': float('inf')}, 'zeta_max'),
])
def test_invalid_parameters_are_named(kwargs, name):
    with pytest.raises(ParameterError) as err:
        QuarterCarParams(**kwargs)
    assert err.value.name == name
    assert name in str(err.value)


def test_frequency_response_matches_state_space_solve():
    c2 = PAPER.c_max
    a, b = state_matrices(PAPER, c2)
    freqs = np.array([0.3, 1.24, 5.0, 11.1, 30.0])
    h1, h2 = passive_frequency_response(PAPER, freqs, c2)
    for f, g1, g2 in zip(freqs, h1, h2):
        w = 2 * math.pi * f
        x = np.linalg.solve(1j * w * np.eye(4) - a, b @ np.array([1.0, 1j * w]))
        assert x[0] == pytest.approx(g1, rel=1e-12)
        assert x[2] == pytest.approx(g2, rel=1e-12)


def test_free_response_matches_matrix_exponential():
    c2 = PAPER.c_max
    x0 = np.array([0.01, 0.0, -0.02, 0.1])
    a, _ = state_matrices(PAPER, c2)
    exact = expm(a * 2.0) @ x0
    got = simulate(PAPER, tuple(x0), 2.0, 0.001, 2, no_road, c2)
    assert np.max(np.abs(got - exact)) < 1e-9 * np.max(np.abs(x0)) * 100


def test_forced_response_from_rest_matches_exact_solution():
    """Harmonic road from rest: exact = steady state + decaying homogeneous part."""
    c2 = PAPER.c_min * 20
    road = HarmonicRoad(amplitude_m=0.01, freq_hz=3.0)
    w = 2 * math.pi * road.freq_hz
    h1, h2 = passive_frequency_response(PAPER, road.freq_hz, c2)
    b = road.amplitude_m

    def steady(t):
        e = np.exp(1j * w * t) * b
        return np.real(np.array([h1 * e, 1j * w * h1 * e, h2 * e, 1j * w * h2 * e]))

    a, _ = state_matrices(PAPER, c2)
    t_end = 1.5
    exact = steady(t_end) + expm(a * t_end) @ (np.zeros(4) - steady(0.0))
    got = simulate(PAPER, (0.0, 0.0, 0.0, 0.0), t_end, 0.001, 2, road.sample, c2)
    assert np.max(np.abs(got - exact)) < 1e-8


def test_rk4_is_fourth_order():
    c2 = PAPER.c_max
    x0 = (0.01, 0.0, -0.02, 0.1)
    a, _ = state_matrices(PAPER, c2)
    exact = expm(a * 0.5) @ np.array(x0)
    errors = [np.max(np.abs(simulate(PAPER, x0, 0.5, h, 1, no_road, c2) - exact)) for h in (0.004, 0.002, 0.001)]
    ratios = [errors[i] / errors[i + 1] for i in range(2)]
    for ratio in ratios:
        assert 14.0 < ratio < 18.0, ratios


def test_undamped_car_conserves_energy():
    p = QuarterCarParams(zeta1=0.0, zeta_min=0.0, zeta_max=0.0)
    state = (0.01, 0.0, -0.02, 0.1)

    def energy(s):
        x1, v1, x2, v2 = s
        return 0.5 * (p.m1 * v1**2 + p.m2 * v2**2 + p.k1 * x1**2 + p.k2 * (x2 - x1)**2)

    e0 = energy(state)
    final = simulate(p, state, 10.0, 0.001, 2, no_road, 0.0)
    assert abs(energy(final) - e0) / e0 < 1e-6


def test_derived_signals_are_consistent_with_the_equations():
    state = (0.01, 0.2, -0.02, 0.1)
    f = 150.0
    s = derived_signals(PAPER, state, 0.005, -0.3, f)
    a1, a2 = accelerations(PAPER, *state, 0.005, -0.3, f)
    assert s.body_acceleration_mps2 == a2 and s.wheel_acceleration_mps2 == a1
    assert s.suspension_stroke_m == pytest.approx(-0.03)
    assert s.tyre_dynamic_force_n == pytest.approx(PAPER.k1 * (0.005 - 0.01) + PAPER.c1 * (-0.3 - 0.2))
    # Newton on the whole car: m1 a1 + m2 a2 equals the tyre force.
    assert PAPER.m1 * a1 + PAPER.m2 * a2 == pytest.approx(s.tyre_dynamic_force_n)


def test_equations_broadcast_over_arrays():
    x = np.linspace(-0.01, 0.01, 5)
    a1, a2 = accelerations(PAPER, x, 0.0, -x, 0.0, 0.0, 0.0, 0.0)
    for i in range(5):
        s1, s2 = accelerations(PAPER, float(x[i]), 0.0, float(-x[i]), 0.0, 0.0, 0.0, 0.0)
        assert (a1[i], a2[i]) == (s1, s2)
