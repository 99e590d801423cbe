"""Delay compensation (skyhook_controller.compensation): the state predictor and the phase lead.

The predictor is checked against the replica (the live rig's own plant and loop): the
replica runs the compensated controller, its states are replayed through a fresh
ControllerCore with the same configuration (which must give the replica's commands bit
for bit), and each prediction made at t_k is compared with the replica's state at
t_k + tau.

Exactness. On a road that is what the predictor assumes (constant for `zero`, a ramp
for `held`) the prediction equals the true state to rounding (measured: <= 2.3e-15 of
each component's range for `zero`, <= 1.9e-14 for `held`, whose velocity estimate
divides by h), for the force and the semi-active plant and three laws, from the second
state of a run on (the first has no previous period to estimate the road from; `held`
needs two periods for its velocity). So the command that acts is the undelayed law's on
the true state.

Harmonic road r(t) = b cos(w t): the bound. The error e = (predicted - true state) at
t_k + s obeys the quarter car's equations with the known commands cancelled, driven
only by the road error d(s) = r(t_k + s) - r_assumed(s) (and its velocity dv) through the
tyre: m1 e1'' = ... + k1 d + c1 dv, e(0) = 0. The car with a given damper force (or a
given coefficient >= 0, or the initial command's c_init >= 0) is dissipative in the
energy norm |e|_E = sqrt(m1 e1'^2 + m2 e2'^2 + k1 e1^2 + k2 (e2 - e1)^2), so

    |e(tau)|_E <= (1 / sqrt(m1)) int_0^tau |k1 d(s) + c1 dv(s)| ds.

The road estimate q_k of one period is, through the plant's Hermite road, a combination
a0 r(t_(k-1)) + b0 r'(t_(k-1)) + a1 r(t_k) + b1 r'(t_k) with a0 + a1 = 1 (`hermite_weights`:
a0 = -0.4007, a1 = 1.4007, b0 = 8.28e-5 s, b1 = -8.29e-5 s for the paper's car at
h = 1 ms; lambda = b0 + b1 + a1 h = 1.40 ms). Then:

- zero: |d(s)| <= b w (s + eps0), |dv| <= b w, eps0 = |a0| h + |b0| + |b1| (0.57 ms), so
  |e(tau)|_E <= (b w / sqrt(m1)) [k1 (tau^2 / 2 + eps0 tau) + c1 tau];
- held: by Taylor's remainder (the estimates are exact for ramps),
  |d(s)| <= b w^2 (s^2 / 2 + eps1 s + eps2), |dv(s)| <= b w^2 (s + eps1), with
  A0 = |a0| h^2 / 2 + |b0| h, A1 = 2 |a0| h^2 + |a1| h^2 / 2 + 2 |b0| h + |b1| h,
  c0 = (h - lambda) / h, eps1 = (A0 + A1) / h (2.0 ms), eps2 = (1 + |c0|) A0 + |c0| A1
  (1.1e-6 s^2), so
  |e(tau)|_E <= (b w^2 / sqrt(m1)) [k1 (tau^3 / 6 + eps1 tau^2 / 2 + eps2 tau) + c1 (tau^2 / 2 + eps1 tau)].

`zero` is first order (b w tau^2 k1/sqrt(m1) leading), `held` second order (b w^2 tau^3).
Measured (b = 1 cm, max over 1.5 s from the third state, force plant), bound / measured
error at tau = 5, 10, 20, 50 ms: zero 1.34, 1.21, 1.19, 1.55 (1.25 Hz), 1.34, 1.23, 1.25,
2.12 (11 Hz); held 2.08, 1.59, 1.36, 1.47 (1.25 Hz), 2.08, 1.61, 1.42, 1.85 (11 Hz). The
test asserts measured <= bound and bound <= 5 x measured (the bound means something).
"""

import math
from dataclasses import dataclass

import numpy as np
import pytest
from scipy import signal

from skyhook_analysis.numerics.replica import simulate
from skyhook_common.errors import ParameterError
from skyhook_common.quarter_car_model import rk4_period
from skyhook_common.vehicle import QuarterCarParams
from skyhook_controller.compensation import CompensationConfig, PhaseLead, StatePredictor
from skyhook_controller.controller_core import RESTARTED, ControllerCore
from skyhook_controller.delay_queue import DelayConfig
from skyhook_controller.laws import make_law, skyhook_on_off_coefficient
from skyhook_controller.parameters import CONTROLLER
from skyhook_plant.plant_core import PlantConfig, RoadSampleBuffer
from skyhook_plant.road import HarmonicRoad

PAPER = QuarterCarParams()
H_S = 0.001
START = (0.0, 0.3, 0.0, -0.2)       # a moving car: the law switches from the start


@dataclass(frozen=True)
class LinearRoad:
    """x_in = x0 + v t: constant for v = 0 (what `zero` assumes), a ramp (what `held` assumes)."""

    x0_m: float
    v_mps: float = 0.0
    duration_s: float = math.inf

    def sample(self, t_s):
        t = np.asarray(t_s, dtype=float)
        return self.x0_m + self.v_mps * t, np.full_like(t, self.v_mps)


def run_predicted(profile, tau_s=0.01, road='zero', mode='force', law='skyhook_on_off', law_values=None,
                  duration_s=1.5, initial_state=START, initial_command='c_min'):
    """The replica's compensated run, and the predictions (and road estimates) replayed from it.

    Returns (result, n, predicted[k] for the state at k + n, road estimates (r_k, v_k)).
    """
    law_values = law_values or {}
    delay = DelayConfig(tau_s=tau_s, applies_to='command', initial_command=initial_command)
    compensation = CompensationConfig('predictor', road=road, damper_mode=mode)
    result = simulate(PAPER, PlantConfig(damper_mode=mode), profile, duration_s,
                      law=make_law(law, PAPER, **law_values), delay=delay, initial_state=initial_state,
                      compensation=compensation)
    core = ControllerCore(make_law(law, PAPER, **law_values), PAPER, delay, compensation=compensation)
    n = delay.delay_periods
    predicted, roads = [], []
    for k in range(len(result.commands) - n):
        command = core.step(int(result.stamps_ns[k]), *result.states[k])
        assert command == tuple(result.commands[k]), f'replay differs from the replica at step {k}'
        predicted.append(core.predictor.last_prediction)
        roads.append((core.predictor.road_m, core.predictor.road_velocity_mps))
    return result, n, np.array(predicted), np.array(roads)


def energy_norm(e):
    e = np.atleast_2d(e)
    return np.sqrt(PAPER.m1 * e[:, 1] ** 2 + PAPER.m2 * e[:, 3] ** 2 + PAPER.k1 * e[:, 0] ** 2
                   + PAPER.k2 * (e[:, 2] - e[:, 0]) ** 2)


def hermite_weights(substeps=2):
    """(a0, b0, a1, b1, lambda): the road estimate of one period as weights of the plant's
    four Hermite road values r(t_(k-1)), r'(t_(k-1)), r(t_k), r'(t_k) (plant buffer + rk4_period)."""
    unit = rk4_period(PAPER, (0.0,) * 4, 0.0, H_S, substeps, lambda t: (1.0, 0.0), 0.0, 0.0)[1]
    weights = []
    for values in ((1.0, 0.0, 0.0, 0.0), (0.0, 1.0, 0.0, 0.0), (0.0, 0.0, 1.0, 0.0), (0.0, 0.0, 0.0, 1.0)):
        road = RoadSampleBuffer()
        road.append(0, values[0], values[1])
        road.append(round(H_S * 1e9), values[2], values[3])
        weights.append(rk4_period(PAPER, (0.0,) * 4, 0.0, H_S, substeps, road.evaluate, 0.0, 0.0)[1] / unit)
    a0, b0, a1, b1 = weights
    return a0, b0, a1, b1, b0 + b1 + a1 * H_S


def error_bound(road, tau_s, amplitude_m, freq_hz):
    """The bound of |predicted - true|_E at t_k + tau on a harmonic road (module docstring)."""
    a0, b0, a1, b1, lam = hermite_weights()
    w, h, tau = 2 * math.pi * freq_hz, H_S, tau_s
    k1, c1 = PAPER.k1, PAPER.c1
    if road == 'zero':
        eps0 = abs(a0) * h + abs(b0) + abs(b1)
        return amplitude_m * w / math.sqrt(PAPER.m1) * (k1 * (tau ** 2 / 2 + eps0 * tau) + c1 * tau)
    a_now = abs(a0) * h ** 2 / 2 + abs(b0) * h
    a_before = 2 * abs(a0) * h ** 2 + abs(a1) * h ** 2 / 2 + 2 * abs(b0) * h + abs(b1) * h
    c0 = abs(h - lam) / h
    eps1 = (a_now + a_before) / h
    eps2 = (1 + c0) * a_now + c0 * a_before
    return amplitude_m * w ** 2 / math.sqrt(PAPER.m1) * (
        k1 * (tau ** 3 / 6 + eps1 * tau ** 2 / 2 + eps2 * tau) + c1 * (tau ** 2 / 2 + eps1 * tau))


# -- exactness on the road the predictor assumes -------------------------------------------

EXACT_CASES = [  # road assumption, road, states to skip, tolerance (of each component's range)
    ('zero', LinearRoad(0.02), 1, 1e-13),
    ('held', LinearRoad(0.02, 0.05), 2, 1e-11),
    ('held', LinearRoad(0.02), 2, 1e-11),
]


@pytest.mark.parametrize('mode', ['force', 'semi_active'])
@pytest.mark.parametrize('law, values', [('skyhook_on_off', {}), ('hybrid', {'hybrid_alpha': 0.3}), ('add', {})])
@pytest.mark.parametrize('road, profile, skip, tol', EXACT_CASES, ids=['zero-constant', 'held-ramp', 'held-constant'])
def test_the_prediction_is_the_true_state_at_the_acting_time_on_the_road_it_assumes(mode, law, values, road, profile,
                                                                                     skip, tol):
    result, n, predicted, _ = run_predicted(profile, road=road, mode=mode, law=law, law_values=values)
    truth = result.states[n:n + len(predicted)]
    scale = np.ptp(result.states, axis=0)
    error = np.abs(predicted[skip:] - truth[skip:]) / scale
    assert error.max() <= tol, f'worst relative error {error.max():.3g} at step {error.max(axis=1).argmax() + skip}'
    # the test can tell: the state moves by far more than the tolerance over tau, and the
    # first state's prediction (road not yet estimated) is visibly off
    assert (np.abs(result.states[n:] - result.states[:-n]) / scale).max() > 1e6 * tol
    assert (np.abs(predicted[0] - truth[0]) / scale).max() > 1e3 * tol


@pytest.mark.parametrize('road, profile', [('held', LinearRoad(0.02, 0.05)),
                                           ('zero', HarmonicRoad(amplitude_m=0.01, freq_hz=5.0))])
def test_the_fast_linear_map_and_the_step_by_step_prediction_agree_to_rounding(road, profile):
    delay = DelayConfig(tau_s=0.02, applies_to='command')
    compensation = CompensationConfig('predictor', road=road)
    result = simulate(PAPER, PlantConfig(), profile, 1.0, law=make_law('skyhook_on_off', PAPER), delay=delay,
                      initial_state=START, compensation=compensation)
    core = ControllerCore(make_law('skyhook_on_off', PAPER), PAPER, delay, compensation=compensation)
    predictor = core.predictor
    fast_predict, differences = predictor.predict, []

    def both(stamp_ns, state, released, pending):
        fast_before = predictor.fast_predictions
        prediction = fast_predict(stamp_ns, state, released, pending)
        if predictor.fast_predictions > fast_before:
            stepped = predictor._predict_stepwise(stamp_ns, state, released, pending)
            differences.append(np.abs(np.subtract(prediction, stepped)))
        return prediction

    predictor.predict = both
    for k in range(len(result.commands)):
        assert core.step(int(result.stamps_ns[k]), *result.states[k]) == tuple(result.commands[k])
    assert len(differences) == len(result.commands) - delay.delay_periods
    assert predictor.stepped_predictions == delay.delay_periods      # while the queue filled
    assert (np.max(differences, axis=0) / np.ptp(result.states, axis=0)).max() < 1e-13


@pytest.mark.parametrize('road, law', [('held', 'skyhook_on_off'), ('zero', 'skyhook_continuous')])
def test_the_semi_active_periods_by_map_and_by_rk4_agree_to_rounding(road, law):
    """semi_active: one period's map per held coefficient (as many as an on-off law holds) is
    rk4_period to rounding; a continuous law, whose coefficients repeat only where clipped to c_min or
    c_max, falls back to rk4 for the others."""
    delay = DelayConfig(tau_s=0.02, applies_to='command')
    compensation = CompensationConfig('predictor', road=road, damper_mode='semi_active')
    plant = PlantConfig(damper_mode='semi_active')
    result = simulate(PAPER, plant, HarmonicRoad(amplitude_m=0.01, freq_hz=5.0), 1.0, law=make_law(law, PAPER),
                      delay=delay, initial_state=START, compensation=compensation)
    mapped, stepped = (ControllerCore(make_law(law, PAPER), PAPER, delay, compensation=compensation)
                       for _ in range(2))
    stepped.predictor.use_coeff_maps = False
    differences = []
    for k in range(len(result.commands)):
        answers = [core.step(int(result.stamps_ns[k]), *result.states[k]) for core in (mapped, stepped)]
        assert answers[0] == tuple(result.commands[k])
        differences.append(np.abs(np.subtract(mapped.predictor.last_prediction, stepped.predictor.last_prediction)))
    assert (np.max(differences, axis=0) / np.ptp(result.states, axis=0)).max() < 1e-13
    assert stepped.predictor.mapped_periods == 0
    periods = len(result.commands) * delay.delay_periods
    if law == 'skyhook_on_off':
        assert mapped.predictor.mapped_periods == periods and len(mapped.predictor._coeff_maps) <= 8
    else:
        assert 0 < mapped.predictor.mapped_periods < periods


def test_the_compensated_law_gives_the_commands_of_the_undelayed_law():
    """Acting command at t_j = the undelayed law on the true state at t_j (to rounding)."""
    tau = 0.02
    result, n, _, _ = run_predicted(LinearRoad(0.02), tau_s=tau, duration_s=3.0)
    x = result.states[:-1]
    vr = x[:, 3] - x[:, 1]
    undelayed = skyhook_on_off_coefficient(x[:, 3], vr, PAPER.c_min, PAPER.c_max) * vr
    acting = result.commands[:, 0]
    j = np.arange(n + 1, len(acting))      # from the command of the second state on
    assert np.allclose(acting[j], undelayed[j], rtol=1e-9, atol=1e-9 * np.abs(undelayed).max())
    switches = np.count_nonzero(np.diff(undelayed[j] / np.where(vr[j] == 0, 1, vr[j])) != 0)
    assert switches > 10, 'the law must switch for this test to mean something'
    # the uncompensated law with the same delay gives other commands
    plain = simulate(PAPER, PlantConfig(), LinearRoad(0.02), 3.0, law=make_law('skyhook_on_off', PAPER),
                     delay=DelayConfig(tau_s=tau, applies_to='command'), initial_state=START)
    xp = plain.states[:-1]
    vrp = xp[:, 3] - xp[:, 1]
    plain_undelayed = skyhook_on_off_coefficient(xp[:, 3], vrp, PAPER.c_min, PAPER.c_max) * vrp
    assert not np.allclose(plain.commands[j, 0], plain_undelayed[j], rtol=1e-3)


def test_a_compensated_passive_damper_with_delay_runs_the_undelayed_trajectory():
    """Level road (what `zero` assumes from the first state on), passive law, initial
    command c_max (= the law): the delayed, compensated loop is the undelayed one."""
    law = make_law('passive', PAPER, passive_zeta=PAPER.zeta_max)
    road = LinearRoad(0.0)
    undelayed = simulate(PAPER, PlantConfig(), road, 2.0, law=law, delay=DelayConfig(tau_s=0.0, applies_to='command'),
                         initial_state=START)
    delay = DelayConfig(tau_s=0.05, applies_to='command', initial_command='c_max')
    compensated = simulate(PAPER, PlantConfig(), road, 2.0, law=law, delay=delay, initial_state=START,
                           compensation=CompensationConfig('predictor'))
    plain = simulate(PAPER, PlantConfig(), road, 2.0, law=law, delay=delay, initial_state=START)
    scale = np.ptp(undelayed.states, axis=0)
    assert (np.abs(compensated.states - undelayed.states) / scale).max() < 1e-12
    assert (np.abs(plain.states - undelayed.states) / scale).max() > 1e-2


# -- harmonic road: the bound ------------------------------------------------------------------

@pytest.mark.parametrize('road', ['zero', 'held'])
@pytest.mark.parametrize('freq_hz', [1.25, 5.0, 11.0])
@pytest.mark.parametrize('tau_s', [0.005, 0.01, 0.02, 0.05])
def test_on_a_harmonic_road_the_prediction_error_is_within_the_stated_bound(road, freq_hz, tau_s):
    amplitude = 0.01
    profile = HarmonicRoad(amplitude_m=amplitude, freq_hz=freq_hz)
    result, n, predicted, roads = run_predicted(profile, tau_s=tau_s, road=road, duration_s=1.5)
    skip = 2
    measured = energy_norm(predicted[skip:] - result.states[n + skip:n + len(predicted)]).max()
    bound = error_bound(road, tau_s, amplitude, freq_hz)
    assert measured <= bound, f'{measured:.4g} > bound {bound:.4g}'
    assert bound <= 5.0 * measured, f'bound {bound:.4g} is loose against {measured:.4g}'
    # the road estimates behind it, against the road the plant interpolated
    w = 2 * math.pi * freq_hz
    a0, b0, a1, b1, lam = hermite_weights()
    x_in, v_in = profile.sample(result.t_s[:len(roads)])
    height_error = np.abs(roads[skip:, 0] - x_in[skip:]).max()
    if road == 'zero':
        assert height_error <= amplitude * w * (abs(a0) * H_S + abs(b0) + abs(b1))
        assert np.all(roads[:, 1] == 0.0)
    else:
        a_now = abs(a0) * H_S ** 2 / 2 + abs(b0) * H_S
        a_before = 2 * abs(a0) * H_S ** 2 + abs(a1) * H_S ** 2 / 2 + 2 * abs(b0) * H_S + abs(b1) * H_S
        c0 = abs(H_S - lam) / H_S
        assert np.abs(roads[skip:, 1] - v_in[skip:]).max() <= amplitude * w ** 2 * (a_now + a_before) / H_S
        assert height_error <= amplitude * w ** 2 * ((1 + c0) * a_now + c0 * a_before)


def test_the_bound_holds_on_the_semi_active_plant_too():
    profile = HarmonicRoad(amplitude_m=0.01, freq_hz=5.0)
    for road in ('zero', 'held'):
        result, n, predicted, _ = run_predicted(profile, tau_s=0.02, road=road, mode='semi_active', duration_s=1.0)
        measured = energy_norm(predicted[2:] - result.states[n + 2:n + len(predicted)]).max()
        assert measured <= error_bound(road, 0.02, 0.01, 5.0)


# -- phase lead -----------------------------------------------------------------------------------

@pytest.mark.parametrize('tau_s, g', [(0.01, 0.1), (0.05, 0.2), (0.005, 1.0)])
def test_the_phase_lead_is_the_bilinear_lead_tuned_from_tau(tau_s, g):
    lead = PhaseLead(tau_s, H_S, g)
    f = 2.0
    w = 2 * math.pi * f
    t = np.arange(0, 6.0, H_S)
    y = np.array([lead(u) for u in np.sin(w * t)])
    keep = t >= 3.0                  # the pole 1/(g tau) has long settled
    fit, *_ = np.linalg.lstsq(np.column_stack([np.sin(w * t[keep]), np.cos(w * t[keep])]), y[keep], rcond=None)
    measured = complex(fit[0], fit[1])
    z = np.exp(1j * w * H_S)
    s = 2 / H_S * (z - 1) / (z + 1)
    expected = (1 + tau_s * s) / (1 + g * tau_s * s)
    assert abs(measured - expected) < 1e-9
    continuous = (1 + 1j * w * tau_s) / (1 + 1j * g * w * tau_s)
    assert abs(np.angle(measured) - np.angle(continuous)) < 1e-3      # warping at 2 Hz, h = 1 ms
    assert np.angle(measured) == pytest.approx(math.atan(w * tau_s) - math.atan(g * w * tau_s), abs=1e-3)
    if g == 1.0:
        assert abs(measured - 1.0) < 1e-12


def lead_filter(u, tau_s, g):
    """The same lead by scipy, started at rest on its first input."""
    lead = PhaseLead(tau_s, H_S, g)
    b, a = [lead.b0, lead.b1], [1.0, lead.a1]
    return signal.lfilter(b, a, u, zi=signal.lfilter_zi(b, a) * u[0])[0]


def test_the_phase_lead_on_the_paper_model_leads_the_delayed_relative_velocity():
    tau, g, n = 0.02, 0.1, 20
    compensation = CompensationConfig('phase_lead', lead_pole_ratio=g)
    result = simulate(PAPER, PlantConfig(), HarmonicRoad(amplitude_m=0.01, freq_hz=3.0), 1.0,
                      law=make_law('skyhook_on_off', PAPER), delay=DelayConfig(tau_s=tau), compensation=compensation)
    x = result.states[:-1]
    vr = x[:, 3] - x[:, 1]
    c = skyhook_on_off_coefficient(x[:, 3], vr, PAPER.c_min, PAPER.c_max)
    led = lead_filter(vr[:-n], tau, g)
    np.testing.assert_allclose(result.commands[n:, 1], led, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(result.commands[n:, 0], c[n:] * led, rtol=1e-9, atol=1e-9)
    np.testing.assert_array_equal(result.commands[:n, 0], PAPER.c_min * vr[:n])
    assert np.abs(led - vr[:-n]).max() > 0.05 * np.abs(vr).max()      # it does lead


def test_the_phase_lead_on_the_command_model_runs_the_law_on_led_velocities():
    tau, g, n = 0.01, 0.2, 10
    compensation = CompensationConfig('phase_lead', lead_pole_ratio=g)
    result = simulate(PAPER, PlantConfig(damper_mode='semi_active'), HarmonicRoad(amplitude_m=0.01, freq_hz=3.0),
                      1.0, law=make_law('skyhook_on_off', PAPER), delay=DelayConfig(tau_s=tau, applies_to='command'),
                      compensation=compensation)
    x = result.states[:-1]
    w1, w2 = lead_filter(x[:, 1], tau, g), lead_filter(x[:, 3], tau, g)
    c = skyhook_on_off_coefficient(w2, w2 - w1, PAPER.c_min, PAPER.c_max)
    np.testing.assert_allclose(result.commands[n:, 1], (w2 - w1)[:-n], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(result.commands[n:, 0], (c * (w2 - w1))[:-n], rtol=1e-9, atol=1e-9)
    assert result.delay_model == 'coefficient'


# -- configuration, refusals, reporting, restart ----------------------------------------------

def test_the_predictor_refuses_the_paper_model_and_jitter_or_drops():
    law = make_law('skyhook_on_off', PAPER)
    predictor = CompensationConfig('predictor')
    for delay, words in ((DelayConfig(applies_to='relative_velocity'), "needs delay_applies_to 'command'"),
                         (DelayConfig(applies_to='command', jitter_s=0.002), 'delay_jitter_s'),
                         (DelayConfig(applies_to='command', drop_probability=0.1), 'delay_drop_probability')):
        with pytest.raises(ParameterError) as err:
            ControllerCore(law, PAPER, delay, compensation=predictor)
        assert err.value.name == 'compensation' and words in str(err.value)
    # the phase lead runs with either model, and with jitter
    ControllerCore(law, PAPER, DelayConfig(), compensation=CompensationConfig('phase_lead'))
    ControllerCore(law, PAPER, DelayConfig(applies_to='command', jitter_s=0.002),
                   compensation=CompensationConfig('phase_lead'))


@pytest.mark.parametrize('values, name', [
    ({'compensation': 'smith'}, 'compensation'), ({'compensation_road': 'preview'}, 'compensation_road'),
    ({'compensation_damper_mode': 'passive'}, 'compensation_damper_mode'),
    ({'compensation_substeps': 0}, 'compensation_substeps'), ({'phase_lead_pole_ratio': 0.0}, 'phase_lead_pole_ratio'),
    ({'phase_lead_pole_ratio': 1.5}, 'phase_lead_pole_ratio'),
])
def test_bad_compensation_values_are_named_by_the_spec_and_the_config(values, name):
    with pytest.raises(ParameterError) as err:
        CONTROLLER.check(values)
    assert err.value.name == name
    with pytest.raises(ParameterError) as err:
        CompensationConfig.from_parameters(values)
    assert err.value.name == name


def test_compensation_is_off_by_default_and_the_plain_path_is_untouched():
    defaults = CONTROLLER.check({})
    config = CompensationConfig.from_parameters(defaults)
    assert config == CompensationConfig() and not config.enabled
    core = ControllerCore(make_law('skyhook_on_off', PAPER), PAPER, DelayConfig(applies_to='command'))
    assert 'step' not in vars(core) and core.predictor is None
    assert core.describe().endswith('compensation none')


def test_the_compensation_is_described_and_inactive_at_tau_zero():
    law = make_law('skyhook_on_off', PAPER)
    core = ControllerCore(law, PAPER, DelayConfig(tau_s=0.01, applies_to='command'),
                          compensation=CompensationConfig('predictor', road='held'))
    assert core.compensation_description() == 'predictor(road=held, damper_mode=force, substeps=2)'
    assert 'tau 0.01 s (10 periods)' in core.describe()
    lead = ControllerCore(law, PAPER, DelayConfig(tau_s=0.0), compensation=CompensationConfig('phase_lead'))
    assert lead.compensation_description() == 'phase_lead(g=0.1) (inactive: tau = 0)'
    plain = ControllerCore(make_law('skyhook_on_off', PAPER), PAPER, DelayConfig(tau_s=0.0))
    for k in range(50):
        state = (0.001 * k, 0.1 * math.sin(k / 5), 0.0, 0.05 * math.cos(k / 7))
        assert lead.step(k * 1_000_000, *state) == plain.step(k * 1_000_000, *state)


def test_a_new_run_restarts_the_predictor_and_the_lead():
    profile = HarmonicRoad(amplitude_m=0.01, freq_hz=4.0)
    for compensation, applies_to in ((CompensationConfig('predictor', road='held'), 'command'),
                                     (CompensationConfig('phase_lead'), 'relative_velocity')):
        delay = DelayConfig(tau_s=0.01, applies_to=applies_to)
        result = simulate(PAPER, PlantConfig(), profile, 0.5, law=make_law('skyhook_on_off', PAPER), delay=delay,
                          compensation=compensation)
        core = ControllerCore(make_law('skyhook_on_off', PAPER), PAPER, delay, restart_jump_back_s=0.1,
                              compensation=compensation)
        for k in range(len(result.commands)):            # a first run, then sim time jumps back to 0
            core.respond(int(result.stamps_ns[k]), *result.states[k])
        again = []
        for k in range(len(result.commands)):
            command, event = core.respond(int(result.stamps_ns[k]), *result.states[k])
            assert event == (RESTARTED if k == 0 else None)
            again.append(command)
        np.testing.assert_array_equal(np.array(again), result.commands)


def test_the_predictor_needs_a_delay_of_at_least_one_period():
    with pytest.raises(ValueError):
        StatePredictor(PAPER, 1_000_000, 0, CompensationConfig('predictor'), PAPER.c_min)
