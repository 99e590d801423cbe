"""The continuous-time compensators (numerics.compensation) against independent numerics."""

import numpy as np
import pytest
from scipy import signal
from scipy.integrate import solve_ivp

from skyhook_analysis.numerics.averaging import averaged_rates, passive_guess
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


def _brute_force_rates(law, freq_hz, y, b, n=400_000):
    """The averaged rates by a plain midpoint sum over the period, the law applied pointwise in time:
    an independent reading of the compensated laws (no phasors, no switching breaks)."""
    w = 2 * np.pi * freq_hz
    t = (np.arange(n) + 0.5) * (2 * np.pi / n) / w
    x2 = y[0] * np.cos(w * t) - y[1] * np.sin(w * t)
    xr = y[2] * np.cos(w * t) - y[3] * np.sin(w * t)

    def velocities(time):
        v2 = w * (-y[0] * np.sin(w * time) - y[1] * np.cos(w * time))
        vr = w * (-y[2] * np.sin(w * time) - y[3] * np.cos(w * time))
        return v2, vr

    v2, vr = velocities(t)
    comp = law.compensated
    if comp.kind == 'predictor':
        error = predictor_error_phasor(PARAMS, freq_hz, law.tau_s, comp.road, b)
        e1, e2 = ((error[i] * np.exp(1j * w * t)).real for i in (1, 3))
        seen2, seenr, force_vr = v2 - e2, vr - (e2 - e1), vr - (e2 - e1)
    else:
        # the lead's steady state, by running the filter in time (bilinear at T / n) over two periods (the
        # lag's time constant g tau is a few ms) and keeping the second one
        g, tau = comp.lead_pole_ratio, law.tau_s
        numerator, denominator, _ = signal.cont2discrete(([tau, 1.0], [g * tau, 1.0]), 2 * np.pi / w / n,
                                                         method='bilinear')
        span = np.concatenate([t - 2 * np.pi / w, t])

        def led(which):
            delayed = velocities(span - tau)[which]
            return signal.lfilter(numerator.ravel(), denominator, delayed)[n:]

        led2, ledr = led(0), led(1)
        if law.model == 'paper':
            seen2, seenr, force_vr = v2, vr, ledr
        else:
            seen2, seenr, force_vr = led2, ledr, ledr
    coeff = np.where(seen2 * seenr >= 0.0, PARAMS.c_max, PARAMS.c_min)
    a1, a2 = accelerations(PARAMS, x2 - xr, v2 - vr, x2, v2, b * np.cos(w * t), -b * w * np.sin(w * t),
                           coeff * force_vr)
    g2, gr = a2 / w**2 + x2, (a2 - a1) / w**2 + xr
    s, c = np.sin(w * t), np.cos(w * t)
    return -np.array([np.mean(g2 * s), np.mean(g2 * c), np.mean(gr * s), np.mean(gr * c)])


@pytest.mark.parametrize('model, compensation, freq_hz, tau_s', [
    ('force', CompensationConfig('predictor', road='zero'), 1.2, 0.05),
    ('force', CompensationConfig('predictor', road='held'), 11.0, 0.02),
    ('paper', CompensationConfig('phase_lead'), 1.2, 0.02),
    ('force', CompensationConfig('phase_lead', lead_pole_ratio=0.2), 10.0, 0.01),
])
def test_averaged_rates_of_a_compensated_law_match_a_plain_average_over_time(model, compensation, freq_hz, tau_s):
    law = DamperLaw(model, tau_s, compensation=compensation)
    b = 0.01
    y = passive_guess(PARAMS, freq_hz, PARAMS.c_max, b) * np.array([1.3, 0.7, 0.9, 1.1])
    rates = averaged_rates(PARAMS, law, freq_hz, y, b)
    independent = _brute_force_rates(law, freq_hz, y, b)
    assert np.max(np.abs(rates - independent)) <= 2e-4 * np.max(np.abs(rates))
    plain = averaged_rates(PARAMS, DamperLaw(model, tau_s), freq_hz, y, b)
    assert np.max(np.abs(rates - plain)) > 5e-3 * np.max(np.abs(rates))    # well beyond the agreement above


def test_a_lead_with_its_pole_on_its_zero_is_the_plain_law():
    y = passive_guess(PARAMS, 3.0, PARAMS.c_max, 0.01)
    for model in ('paper', 'force', 'coefficient'):
        plain = averaged_rates(PARAMS, DamperLaw(model, 0.02), 3.0, y, 0.01)
        unity = averaged_rates(PARAMS, DamperLaw(model, 0.02, compensation=CompensationConfig(
            'phase_lead', lead_pole_ratio=1.0)), 3.0, y, 0.01)
        assert np.max(np.abs(unity - plain)) <= 1e-15 * np.max(np.abs(plain)) + 1e-18


@pytest.mark.parametrize('params', [
    {'delay_applies_to': 'command', 'tau_s': 0.05, 'compensation': 'predictor', 'compensation_road': 'held'},
    {'delay_applies_to': 'command', 'tau_s': 0.05, 'compensation': 'predictor', 'compensation_road': 'zero'},
    {'delay_applies_to': 'relative_velocity', 'tau_s': 0.02, 'compensation': 'phase_lead'},
], ids=['predictor-held', 'predictor-zero', 'lead-paper'])
def test_the_compensated_averaging_predicts_the_replica_at_the_body_mode(params):
    """The rig's own code (the replica, at h = 1 ms) settles where the averaging says, at the body peak;
    without the compensation in the averaging it would be 1.9 % (the lead) to 10 % off."""
    from skyhook_analysis.numerics.averaging import predict_transmissibility
    from skyhook_analysis.numerics.replica import setup_from_parameters, steady_amplitude
    from skyhook_plant.road import HarmonicRoad
    freq_hz, b, end_s = 1.2, 0.01, 12.0
    run = setup_from_parameters(params).simulate(HarmonicRoad(amplitude_m=b, freq_hz=freq_hz), end_s)
    replica = steady_amplitude(run.t_s, run.states[:, 2], freq_hz, end_s, 4.0).first_harmonic / b
    model = 'force' if params['delay_applies_to'] == 'command' else 'paper'
    compensated = predict_transmissibility(PARAMS, model, params['tau_s'], [freq_hz], b,
                                           compensation=CompensationConfig.from_parameters(params))
    plain = predict_transmissibility(PARAMS, model, params['tau_s'], [freq_hz], b)
    assert replica == pytest.approx(compensated.transmissibility[0], rel=3e-3)
    assert abs(replica / plain.transmissibility[0] - 1.0) > 0.015
