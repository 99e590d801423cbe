"""The controller's delay compensation in the continuous-time DDE numerics (issue #21).

References independent of the kernel: scipy's solve_ivp with switching events on the
predictor's ODE (x' = A x + B F(x - e(t)) + G r), a method-of-steps integration of the
phase lead's delayed system, and the replica's sampled loop converging to the DDE as
the control period shrinks.
"""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from skyhook_analysis.numerics.compensation import car_matrices, predictor_error_phasor
from skyhook_analysis.numerics.dde import DdeOptions, floquet_multipliers, simulate_dde_batch, step_halving_check
from skyhook_analysis.numerics.models import DamperLaw
from skyhook_analysis.numerics.stability import StabilityOptions, stability_map, stability_point
from skyhook_common.errors import ParameterError
from skyhook_common.vehicle import QuarterCarParams
from skyhook_controller.compensation import CompensationConfig

PAPER = QuarterCarParams()
B = 0.01
LEAD = CompensationConfig('phase_lead', lead_pole_ratio=0.1)


def predictor(road):
    return CompensationConfig('predictor', road=road)


def _coefficient(s):
    return PAPER.c_max if s >= 0.0 else PAPER.c_min


def predictor_reference(freq_hz, tau_s, road, t_end_s):
    """The undelayed law on x - e(t), integrated by solve_ivp from rest.

    The law's coefficient is evaluated from the shifted state in the right-hand side;
    the integration stops at each switching (a zero of x2' - e_v2 or of x2' - x1' - e_s)
    and starts again just past it, so no step straddles one.
    """
    a, b_f, g_x, g_v = car_matrices(PAPER)
    w = 2.0 * np.pi * freq_hz
    e_phasor = predictor_error_phasor(PAPER, freq_hz, tau_s, road, B)

    def err(t):
        return (e_phasor * np.exp(1j * w * t)).real

    def rhs(t, x):
        u = x - err(t)
        force = _coefficient(u[3] * (u[3] - u[1])) * (u[3] - u[1])
        return a @ x + b_f * force + g_x * B * np.cos(w * t) - g_v * B * w * np.sin(w * t)

    def body(t, x):
        return x[3] - err(t)[3]

    def stroke(t, x):
        e = err(t)
        return (x[3] - x[1]) - (e[3] - e[1])

    body.terminal = stroke.terminal = True
    t, x = 0.0, np.zeros(4)
    switches = 0
    while t < t_end_s:
        assert switches < 1000, 'the reference chatters (sliding): not a case for it'
        sol = solve_ivp(rhs, (t, t_end_s), x, events=(body, stroke), method='DOP853', rtol=1e-11, atol=1e-13)
        t, x = sol.t[-1], sol.y[:, -1]
        if sol.status == 1:
            switches += 1
            # Off the surface before the events are armed again (no sliding at these frequencies).
            sol = solve_ivp(rhs, (t, t + 1e-8), x, method='DOP853', rtol=1e-11, atol=1e-13)
            t, x = sol.t[-1], sol.y[:, -1]
    return x, switches


@pytest.mark.parametrize('road', ['zero', 'held'])
@pytest.mark.parametrize('freq_hz', [1.2, 2.0])
def test_predictor_is_the_undelayed_law_on_the_shifted_state(freq_hz, road):
    tau = 0.05
    t_end = round(5.0 * freq_hz) / freq_hz
    law = DamperLaw('force', tau, compensation=predictor(road))
    res = simulate_dde_batch(PAPER, law, [freq_hz], B, DdeOptions(duration_s=t_end, measure_s=1.0 / freq_hz))
    want, switches = predictor_reference(freq_hz, tau, road, t_end)
    assert switches > 10
    scale = np.array([B, B * 2 * np.pi * freq_hz] * 2)
    np.testing.assert_allclose(res.final_state[0] / scale, want / scale, atol=1e-6)
    # Not the plain delayed law, nor the undelayed one.
    for other in (DamperLaw('force', tau), DamperLaw('force', 0.0)):
        plain = simulate_dde_batch(PAPER, other, [freq_hz], B, DdeOptions(duration_s=t_end, measure_s=1.0 / freq_hz))
        assert np.max(np.abs(plain.final_state[0] - want) / scale) > 1e-3


def lead_force_reference(freq_hz, tau_s, g, t_end_s):
    """Model force with the phase lead from rest, by the method of steps with solve_ivp.

    State (x1, x1', x2, x2', z1, z2), z' = (x' - z) / (g tau); the law acts on the led
    velocities L[x'] = x' / g + (1 - 1/g) z of tau ago, known on each interval
    [n tau, (n + 1) tau) from the previous one's dense output (zero before t = 0).
    """
    a, b_f, g_x, g_v = car_matrices(PAPER)
    w = 2.0 * np.pi * freq_hz
    T = g * tau_s
    pieces = []  # (t0, t1, dense output) of the solution so far

    def led(t):
        if t <= 0.0:
            return 0.0, 0.0
        for t0, t1, sol in reversed(pieces):
            if t0 - 1e-12 <= t <= t1 + 1e-12:
                y = sol(min(max(t, t0), t1))
                return y[1] / g + (1 - 1 / g) * y[4], y[3] / g + (1 - 1 / g) * y[5]
        raise AssertionError(t)

    def rhs(t, y, c):
        v1l, v2l = led(t - tau_s)
        force = c * (v2l - v1l)
        dx = a @ y[:4] + b_f * force + g_x * B * np.cos(w * t) - g_v * B * w * np.sin(w * t)
        return np.concatenate([dx, [(y[1] - y[4]) / T, (y[3] - y[5]) / T]])

    def body(t, y, c):
        return led(t - tau_s)[1]

    def stroke(t, y, c):
        v1l, v2l = led(t - tau_s)
        return v2l - v1l

    body.terminal = stroke.terminal = True
    y = np.zeros(6)
    t = 0.0
    while t < t_end_s - 1e-12:
        end = min(t_end_s, (np.floor(t / tau_s + 1e-9) + 1) * tau_s)
        while t < end - 1e-12:
            mid = min(t + 1e-9, 0.5 * (t + end))
            v1l, v2l = led(mid - tau_s)
            c = _coefficient(v2l * (v2l - v1l))
            sol = solve_ivp(rhs, (t, end), y, args=(c,), events=(body, stroke) if t >= tau_s else None,
                            method='DOP853', rtol=1e-11, atol=1e-13, dense_output=True)
            pieces.append((t, sol.t[-1], sol.sol))
            t, y = sol.t[-1], sol.y[:, -1]
            if sol.status == 1:
                t += 1e-12
        t = end
    return y[:4]


def test_phase_lead_force_model_matches_a_method_of_steps_integration():
    freq_hz, tau = 1.2, 0.02
    t_end = round(3.0 * freq_hz) / freq_hz
    law = DamperLaw('force', tau, compensation=LEAD)
    opts = DdeOptions(duration_s=t_end, measure_s=1.0 / freq_hz, max_step_s=2.5e-4)
    res = simulate_dde_batch(PAPER, law, [freq_hz], B, opts)
    want = lead_force_reference(freq_hz, tau, LEAD.lead_pole_ratio, t_end)
    scale = np.array([B, B * 2 * np.pi * freq_hz] * 2)
    np.testing.assert_allclose(res.final_state[0] / scale, want / scale, atol=1e-5)
    plain = simulate_dde_batch(PAPER, DamperLaw('force', tau), [freq_hz], B, opts)
    assert np.max(np.abs(plain.final_state[0] - want) / scale) > 1e-3


@pytest.mark.parametrize('model', ['paper', 'force', 'coefficient'])
def test_phase_lead_converges_in_the_step(model):
    law = DamperLaw(model, 0.02, compensation=LEAD)
    check = step_halving_check(PAPER, law, [1.24, 4.0, 11.0], B,
                               DdeOptions(protocol='steady', initial='passive', max_duration_s=300.0))
    assert np.all(check.fine.periodic)
    assert check.worst < 1e-3


def test_passive_start_puts_the_lead_in_its_steady_state():
    # Light response, stable law: from the passive harmonic with the filters in their steady
    # state the response settles; the lead moves the law's answer away from the plain one.
    opts = DdeOptions(protocol='steady', initial='passive', max_duration_s=300.0)
    led = simulate_dde_batch(PAPER, DamperLaw('paper', 0.02, compensation=LEAD), [1.24, 11.0], B, opts)
    plain = simulate_dde_batch(PAPER, DamperLaw('paper', 0.02), [1.24, 11.0], B, opts)
    assert np.all(led.periodic) and np.all(plain.periodic)
    assert np.all(np.abs(led.transmissibility_h1 / plain.transmissibility_h1 - 1.0) > 1e-3)


def test_compensation_is_inactive_at_zero_delay_and_none_is_the_plain_law():
    freqs = [1.2, 11.0]
    opts = DdeOptions(duration_s=20.0, measure_s=5.0)
    plain = simulate_dde_batch(PAPER, DamperLaw('force', 0.0), freqs, B, opts)
    for comp in (LEAD, predictor('held')):
        res = simulate_dde_batch(PAPER, DamperLaw('force', 0.0, compensation=comp), freqs, B, opts)
        np.testing.assert_array_equal(res.transmissibility_max_raw, plain.transmissibility_max_raw)
    plain = simulate_dde_batch(PAPER, DamperLaw('paper', 0.02), freqs, B, opts)
    none = simulate_dde_batch(PAPER, DamperLaw('paper', 0.02, compensation=CompensationConfig()), freqs, B, opts)
    np.testing.assert_array_equal(none.transmissibility_max_raw, plain.transmissibility_max_raw)


def test_floquet_of_compensated_laws_is_confirmed_from_rest():
    opts = StabilityOptions(from_rest_duration_s=30.0, half_step=True)
    # The predictor at 50 ms: stable orbits, which the rest start settles onto.
    v = stability_map(PAPER, 'force', [0.05], [1.2, 11.0], B, opts, compensation=predictor('zero'))
    assert v.compensation == predictor('zero').describe()
    assert np.all(v.floquet_max_modulus < 1.0) and np.all(v.floquet_converged)
    assert list(v.from_rest_outcome[0]) == ['periodic', 'periodic']
    assert np.all(v.floquet_orbit == 'rest')
    # The lead at 20 ms: stable at the wheel-hop band and settled from rest; at 40 ms
    # the orbit there is unstable and the rest start grows.
    stable = stability_point(PAPER, 'force', 0.02, 11.0, B, opts, compensation=LEAD)
    assert stable['compensation'] == LEAD.describe()
    assert stable['floquet']['stable'] and stable['floquet']['converged']
    assert stable['from_rest']['outcome'] == 'periodic'
    unstable = stability_point(PAPER, 'force', 0.04, 11.0, B, opts, compensation=LEAD)
    assert unstable['from_rest']['outcome'] == 'growing'
    assert not unstable['floquet']['stable']


def test_what_is_not_modelled_is_refused_naming_compensation():
    semi = CompensationConfig('predictor', damper_mode='semi_active')
    with pytest.raises(ParameterError, match="'compensation'.*semi_active"):
        simulate_dde_batch(PAPER, DamperLaw('force', 0.02, compensation=semi), [1.2], B)
    with pytest.raises(ParameterError, match="'compensation'"):
        floquet_multipliers(PAPER, DamperLaw('force', 0.02, compensation=semi), [1.2], B)
    with pytest.raises(ParameterError, match="'compensation'"):
        stability_point(PAPER, 'paper', 0.02, 1.2, B, compensation=predictor('zero'))
