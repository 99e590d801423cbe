"""Offline delayed-system numerics: exact passive response, convergence, invariants, traps."""

import math
import subprocess
import sys

import numba
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from skyhook_analysis.numerics.averaging import solve_steady_state
from skyhook_analysis.numerics.dde import (
    DdeOptions,
    _lanes,
    floquet_multipliers,
    simulate_dde_batch,
)
from skyhook_analysis.numerics.models import DamperLaw
from skyhook_common.errors import ParameterError
from skyhook_common.vehicle import QuarterCarParams
from skyhook_controller.laws import skyhook_on_off_coefficient
from skyhook_plant.quarter_car import accelerations, passive_frequency_response, state_matrices

PAPER = QuarterCarParams()
STEADY = DdeOptions(protocol='steady', initial='passive')


def test_passive_steady_response_is_the_exact_frequency_response():
    freqs = np.array([0.5, 1.24, 3.0, 11.1, 20.0])
    res = simulate_dde_batch(PAPER, DamperLaw('passive'), freqs, 0.01, STEADY)
    exact = np.abs(passive_frequency_response(PAPER, freqs, PAPER.c_max)[1])
    assert np.all(res.periodic)
    np.testing.assert_allclose(res.transmissibility_h1, exact, rtol=1e-6)
    np.testing.assert_allclose(res.transmissibility_max, exact, rtol=1e-6)


def test_light_damping_is_not_settled_after_the_papers_window_and_says_so():
    law = DamperLaw('passive', passive_zeta=PAPER.zeta_min)
    res = simulate_dde_batch(PAPER, law, [3.0], 0.01, DdeOptions(initial='rest'))
    assert not res.periodic[0]
    assert math.isnan(res.transmissibility_max[0]) and math.isnan(res.transmissibility_h1[0])
    assert 'not periodic' in res.messages[0]
    # The paper's max-of-window measure overstates the steady amplitude.
    exact = abs(passive_frequency_response(PAPER, 3.0, PAPER.c_min)[1])
    assert res.transmissibility_max_raw[0] > 1.1 * exact


def test_light_damping_settles_with_the_steady_protocol():
    law = DamperLaw('passive', passive_zeta=PAPER.zeta_min)
    res = simulate_dde_batch(PAPER, law, [3.0], 0.01, STEADY)
    exact = abs(passive_frequency_response(PAPER, 3.0, PAPER.c_min)[1])
    assert res.periodic[0] and res.simulated_s[0] > 1000.0
    assert res.transmissibility_h1[0] == pytest.approx(exact, rel=1e-5)


@pytest.mark.parametrize('model', ['paper', 'force', 'coefficient'])
def test_step_halving_changes_transmissibility_by_less_than_1e3(model):
    freqs = np.array([1.24, 4.0, 11.0, 16.0])
    law = DamperLaw(model, 0.01)
    coarse = simulate_dde_batch(PAPER, law, freqs, 0.01, STEADY)
    fine = simulate_dde_batch(PAPER, law, freqs, 0.01,
                              DdeOptions(protocol='steady', initial='passive', max_step_s=5e-4,
                                         min_steps_per_period=128))
    assert np.all(coarse.periodic) and np.all(fine.periodic)
    assert np.max(np.abs(coarse.transmissibility_h1 / fine.transmissibility_h1 - 1.0)) < 1e-4
    assert np.max(np.abs(coarse.transmissibility_max / fine.transmissibility_max - 1.0)) < 1e-4


def test_undelayed_law_slides_above_10_hz_and_still_converges():
    freqs = np.array([3.0, 15.0, 20.0])
    law = DamperLaw('paper', 0.0)
    coarse = simulate_dde_batch(PAPER, law, freqs, 0.01, STEADY)
    fine = simulate_dde_batch(PAPER, law, freqs, 0.01,
                              DdeOptions(protocol='steady', initial='passive', max_step_s=5e-4,
                                         min_steps_per_period=128))
    assert coarse.sliding_fraction[0] == 0.0
    assert np.all(coarse.sliding_fraction[1:] > 0.05)
    np.testing.assert_allclose(coarse.transmissibility_h1, fine.transmissibility_h1, rtol=1e-3)


def test_transmissibility_does_not_depend_on_road_amplitude():
    freqs = np.array([1.0, 6.0, 14.0])
    law = DamperLaw('paper', 0.01)
    opts = DdeOptions(duration_s=20.0, measure_s=5.0)
    small = simulate_dde_batch(PAPER, law, freqs, 2.0**-10, opts)
    large = simulate_dde_batch(PAPER, law, freqs, 2.0**-2, opts)  # exact scaling in binary
    np.testing.assert_allclose(small.transmissibility_max_raw, large.transmissibility_max_raw, rtol=1e-9)
    np.testing.assert_allclose(small.transmissibility_h1_raw, large.transmissibility_h1_raw, rtol=1e-9)


_EXACT_FIELDS = ('periods_run', 'period_residual', 'transmissibility_max_raw',
                 'transmissibility_h1_raw', 'stroke_h1_raw_m', 'phase_h1_rad',
                 'sliding_fraction', 'switches_per_period', 'final_state')


@pytest.mark.parametrize('model', ['paper', 'force'])
def test_a_batch_gives_each_frequency_exactly_what_it_gives_alone(model):
    # The frequencies run in parallel lanes, each with its own buffers.
    freqs = np.array([20.0, 0.7, 9.5, 3.0, 17.0, 12.0])
    law = DamperLaw(model, 0.01)
    opts = DdeOptions(duration_s=6.0, measure_s=2.0)
    batch = simulate_dde_batch(PAPER, law, freqs, 0.01, opts)
    for i, f in enumerate(freqs):
        alone = simulate_dde_batch(PAPER, law, [f], 0.01, opts)
        for name in _EXACT_FIELDS:
            assert np.array_equal(getattr(batch, name)[i], getattr(alone, name)[0]), (f, name)


def test_the_thread_count_does_not_change_the_results():
    freqs = np.linspace(1.0, 19.0, 7)
    law = DamperLaw('paper', 0.01)
    opts = DdeOptions(duration_s=4.0, measure_s=1.0)
    threads = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = simulate_dde_batch(PAPER, law, freqs, 0.01, opts)
    finally:
        numba.set_num_threads(threads)
    many = simulate_dde_batch(PAPER, law, freqs, 0.01, opts)
    for name in _EXACT_FIELDS:
        assert np.array_equal(getattr(one, name), getattr(many, name)), name


def test_lanes_take_every_run_once_and_balance_the_estimated_work():
    cost = np.array([5.0, 1.0, 3.0, 3.0, 2.0, 2.0, 8.0, 1.0])
    order, starts = _lanes(cost, 3)
    assert sorted(order) == list(range(cost.size))
    assert starts[0] == 0 and starts[-1] == cost.size and np.all(np.diff(starts) >= 0)
    loads = [cost[order[starts[t]:starts[t + 1]]].sum() for t in range(3)]
    assert max(loads) - min(loads) <= cost.max() - cost.min()
    assert _lanes(cost[:2], 4)[1].size == 3  # no more lanes than runs


def _reference_undelayed(freq_hz, b, t_end):
    """Independent reference: scipy's RK45 between located switching events, tau = 0.

    Starts from the passive (c_max) steady state at t = 0, as DdeOptions(initial='passive').
    """
    w = 2 * math.pi * freq_hz
    h1, h2 = passive_frequency_response(PAPER, freq_hz, PAPER.c_max)
    y0 = np.array([(b * h1).real, (1j * w * b * h1).real, (b * h2).real, (1j * w * b * h2).real])

    def rhs_for(coeff):
        def rhs(t, y):
            x1, v1, x2, v2 = y
            a1, a2 = accelerations(PAPER, x1, v1, x2, v2, b * math.cos(w * t), -b * w * math.sin(w * t),
                                   coeff * (v2 - v1))
            return [v1, a1, v2, a2]
        return rhs

    t, y = 0.0, y0
    while t < t_end:
        # The side just after t (nudged along the flow: an event leaves y on a surface).
        probe = y + 1e-6 * np.array(rhs_for(PAPER.c_max)(t, y))
        coeff = float(skyhook_on_off_coefficient(probe[3], probe[3] - probe[1], PAPER.c_min, PAPER.c_max))

        def gated(index, t_start=t, side=probe):
            # Sign changes only after the start, where the surface value may be zero.
            def event(tt, yy):
                value = yy[3] - (yy[1] if index else 0.0)
                ref = side[3] - (side[1] if index else 0.0)
                return value if tt > t_start + 1e-9 else math.copysign(1.0, ref)
            event.terminal = True
            return event

        sol = solve_ivp(rhs_for(coeff), (t, t_end), y, rtol=1e-11, atol=1e-14 * b,
                        events=(gated(0), gated(1)))
        t, y = sol.t[-1], sol.y[:, -1]
    return y


def test_undelayed_trajectory_matches_an_independent_event_located_integration():
    freq, b, t_end = 2.0, 0.01, 4.0
    res = simulate_dde_batch(PAPER, DamperLaw('paper', 0.0), [freq], b,
                             DdeOptions(duration_s=t_end, measure_s=1.0, max_step_s=2.5e-4,
                                        initial='passive'))
    ref = _reference_undelayed(freq, b, t_end)
    scale = np.array([b, b * 2 * math.pi * freq] * 2)
    assert np.max(np.abs(res.final_state[0] - ref) / scale) < 1e-6


def test_delayed_numerics_agree_with_averaging_at_low_frequency():
    freqs = np.array([0.8, 1.24, 2.0])
    for model in ('paper', 'force', 'coefficient'):
        law = DamperLaw(model, 0.01)
        num = simulate_dde_batch(PAPER, law, freqs, 0.01, STEADY)
        avg = solve_steady_state(PAPER, law, freqs)
        np.testing.assert_allclose(num.transmissibility_h1, avg.transmissibility, rtol=0.02)


def test_floquet_multipliers_of_the_passive_car_are_exp_of_its_eigenvalues():
    freqs = np.array([1.5, 9.0])
    res = floquet_multipliers(PAPER, DamperLaw('passive'), freqs, 0.01, STEADY)
    a, _ = state_matrices(PAPER, PAPER.c_max)
    lam = np.linalg.eigvals(a)
    for i, f in enumerate(freqs):
        expected = np.sort(np.abs(np.exp(lam / f)))[::-1]
        np.testing.assert_allclose(np.abs(res.multipliers[i, :4]), expected, rtol=1e-5)
    assert np.all(res.stable)
    np.testing.assert_allclose(res.max_modulus_half_step, res.max_modulus, rtol=1e-5)
    assert np.all(res.converged) and list(res.orbit_source) == ['passive', 'passive']


def test_a_shooting_result_does_not_depend_on_the_rest_of_the_batch():
    """10.6 Hz, tau = 0.2 s is found by shooting; its start run once took its length from the
    batch's lowest frequency (|mu| 1.1233 alone, 1.1157 beside 3 Hz)."""
    options = DdeOptions(max_duration_s=20.0)
    law = DamperLaw('paper', 0.2)
    alone = floquet_multipliers(PAPER, law, [10.6], 0.01, options, half_step=False)
    batch = floquet_multipliers(PAPER, law, [3.0, 10.6], 0.01, options, half_step=False)
    assert alone.orbit_source[0] == batch.orbit_source[1] == 'shooting'
    # to the Newton tolerance (the averaging start is solved for the batch at once): 2e-9
    assert batch.max_modulus[1] == pytest.approx(alone.max_modulus[0], rel=1e-7)


def test_floquet_of_the_skyhook_response_is_stable_where_it_settles():
    res = floquet_multipliers(PAPER, DamperLaw('paper', 0.01), [1.24, 6.0], 0.01, STEADY)
    assert np.all(res.periodic) and np.all(res.max_modulus < 1.0)


@pytest.mark.parametrize('kwargs, name', [
    ({'max_step_s': 0.0}, 'max_step_s'),
    ({'protocol': 'forever'}, 'protocol'),
    ({'measure_s': 400.0}, 'measure_s'),
    ({'initial': 'random'}, 'initial'),
])
def test_bad_options_are_parameter_errors(kwargs, name):
    with pytest.raises(ParameterError) as info:
        DdeOptions(**kwargs)
    assert info.value.name == name


def test_bad_frequencies_are_parameter_errors():
    with pytest.raises(ParameterError):
        simulate_dde_batch(PAPER, DamperLaw(), [])
    with pytest.raises(ParameterError):
        simulate_dde_batch(PAPER, DamperLaw(), [2.0, -1.0])


def test_step_halving_check_reports_the_change_of_both_measures():
    from skyhook_analysis.numerics.dde import step_halving_check
    check = step_halving_check(PAPER, DamperLaw('force', 0.01), [2.0, 9.0], 0.01, STEADY)
    assert check.fine.step_s[0] == pytest.approx(check.coarse.step_s[0] / 2, rel=0.05)
    assert 0.0 < check.worst < 1e-4


def test_the_precompile_command_runs():
    """The analysis node starts it with its output discarded: a broken one would go unseen."""
    from skyhook_analysis.numerics.compiled import PRECOMPILE_COMMAND
    proc = subprocess.run([sys.executable, *PRECOMPILE_COMMAND], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
