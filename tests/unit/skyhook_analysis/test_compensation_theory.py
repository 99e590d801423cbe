"""The continuous-time compensators (numerics.compensation) against independent numerics."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from skyhook_analysis.numerics.compensation import car_matrices, lead_response, predictor_error_phasor
from skyhook_analysis.numerics.models import DamperLaw
from skyhook_common.errors import ParameterError
from skyhook_common.quarter_car_model import accelerations
from skyhook_common.vehicle import QuarterCarParams
from skyhook_controller.compensation import CompensationConfig

PARAMS = QuarterCarParams()


def test_car_matrices_reproduce_the_accelerations():
    a, b, g_x, g_v = car_matrices(PARAMS)
    rng = np.random.default_rng(3)
    for _ in range(5):
        x, x_in, v_in, force = rng.normal(size=4), *rng.normal(size=3)
        a1, a2 = accelerations(PARAMS, *x, x_in, v_in, force)
        expected = np.array([x[1], a1, x[3], a2])
        assert a @ x + b * force + g_x * x_in + g_v * v_in == pytest.approx(expected, rel=1e-13, abs=1e-9)


@pytest.mark.parametrize('road', ['zero', 'held'])
@pytest.mark.parametrize('freq_hz, tau_s', [(1.2, 0.05), (11.0, 0.02), (5.0, 0.3)])
def test_predictor_error_is_the_road_error_propagated_across_tau(road, freq_hz, tau_s):
    """The closed form against the error's own ODE along the horizon, e' = A e + G (r - r^)."""
    a, _, g_x, g_v = car_matrices(PARAMS)
    w, b, t = 2 * np.pi * freq_hz, 0.01, 0.37
    start = t - tau_s
    height, velocity = b * np.cos(w * start), -b * w * np.sin(w * start)
    held = road == 'held'

    def rhs(u, e):
        assumed = height + (u * velocity if held else 0.0), velocity if held else 0.0
        return (a @ e + g_x * (b * np.cos(w * (start + u)) - assumed[0])
                + g_v * (-b * w * np.sin(w * (start + u)) - assumed[1]))

    numeric = solve_ivp(rhs, (0.0, tau_s), np.zeros(4), method='DOP853', rtol=1e-12, atol=1e-16).y[:, -1]
    closed = (predictor_error_phasor(PARAMS, freq_hz, tau_s, road, b) * np.exp(1j * w * t)).real
    assert np.max(np.abs(numeric - closed)) <= 1e-10 * np.max(np.abs(closed))


def test_predictor_error_vanishes_with_tau_and_is_smaller_with_held_road():
    assert np.abs(predictor_error_phasor(PARAMS, 2.0, 0.0, 'zero')).max() < 1e-15
    zero = np.abs(predictor_error_phasor(PARAMS, 2.0, 0.01, 'zero'))
    held = np.abs(predictor_error_phasor(PARAMS, 2.0, 0.01, 'held'))
    assert np.all(held < zero)


def test_lead_response_has_the_designed_phase_and_gain():
    tau, g, f = 0.02, 0.1, 3.0
    w = 2 * np.pi * f
    lead = lead_response(tau, g, f)
    assert np.angle(lead) == pytest.approx(np.arctan(w * tau) - np.arctan(g * w * tau), rel=1e-14)
    assert abs(lead) == pytest.approx(np.sqrt((1 + (w * tau) ** 2) / (1 + (g * w * tau) ** 2)), rel=1e-14)
    assert lead_response(0.0, g, f) == 1.0


def test_damper_law_keeps_only_a_compensation_it_models():
    assert DamperLaw('force', 0.02, compensation=CompensationConfig('none')).compensation is None
    assert DamperLaw('force', 0.0, compensation=CompensationConfig('predictor')).compensated is None
    with pytest.raises(ParameterError, match="'compensation'.*delay model force"):
        DamperLaw('paper', 0.02, compensation=CompensationConfig('predictor'))
