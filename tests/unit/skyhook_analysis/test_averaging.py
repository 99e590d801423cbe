"""Averaging method: exact on the passive case, invariants, the paper's tau periodicity."""

import math

import numpy as np
import pytest

from skyhook_analysis.numerics.averaging import (
    averaged_rates,
    passive_guess,
    slow_flow_jacobian,
    solve_steady_state,
    sweep_tau,
)
from skyhook_analysis.numerics.models import DamperLaw, validate_frequencies
from skyhook_common.errors import ParameterError
from skyhook_common.vehicle import QuarterCarParams
from skyhook_plant.quarter_car import passive_frequency_response, state_matrices

PAPER = QuarterCarParams()
FREQS = np.linspace(0.3, 25.0, 60)


@pytest.mark.parametrize('zeta', [0.001, 0.15, 0.6])
def test_passive_averaging_is_the_exact_frequency_response(zeta):
    law = DamperLaw('passive', passive_zeta=zeta)
    res = solve_steady_state(PAPER, law, FREQS, road_amplitude_m=0.02)
    h1, h2 = passive_frequency_response(PAPER, FREQS, PAPER.damping_from_ratio(zeta))
    assert res.all_converged
    np.testing.assert_allclose(res.transmissibility, np.abs(h2), rtol=1e-9, atol=0)
    np.testing.assert_allclose(res.ar / 0.02, np.abs(h2 - h1), rtol=1e-9, atol=0)
    np.testing.assert_allclose(np.cos(res.theta2), np.cos(np.angle(h2)), atol=1e-9)


def test_passive_slow_flow_eigenvalues_are_those_of_the_averaged_linear_system():
    """For M q'' + C q' + K q = f cos(w t), first-order averaging of q = Re(Z e^{iwt}) gives
    Z' = -(M^-1 D(w) / (2 i w)) Z, D = K - w^2 M + i w C: the slow flow's eigenvalues are
    those of that matrix and their conjugates, and their real parts sum to -tr(M^-1 C),
    the sum of the linear car's own decay rates."""
    law = DamperLaw('passive', passive_zeta=0.15)
    freqs = [1.0, 1.24, 5.0, 11.0]
    res = solve_steady_state(PAPER, law, freqs)
    c2 = PAPER.damping_from_ratio(0.15)
    m = np.diag([PAPER.m1, PAPER.m2])
    c = np.array([[PAPER.c1 + c2, -c2], [-c2, c2]])
    k = np.array([[PAPER.k1 + PAPER.k2, -PAPER.k2], [-PAPER.k2, PAPER.k2]])
    for i, f in enumerate(freqs):
        w = 2 * math.pi * f
        averaged = np.linalg.eigvals(-np.linalg.solve(m, k - w * w * m + 1j * w * c) / (2j * w))
        expected = np.sort_complex(np.concatenate([averaged, averaged.conj()]))
        np.testing.assert_allclose(np.sort_complex(res.eigenvalues[i]), expected, rtol=1e-6)
        assert res.eigenvalues[i].real.sum() == pytest.approx(-np.trace(np.linalg.solve(m, c)), rel=1e-6)
    assert np.all(res.stable)


def test_passive_rates_vanish_at_the_exact_response():
    for f in (0.7, 1.24, 11.1):
        y = passive_guess(PAPER, f, PAPER.c_max, 0.05)
        rates = averaged_rates(PAPER, DamperLaw('passive'), f, y, 0.05)
        assert np.max(np.abs(rates)) < 1e-15


@pytest.mark.parametrize('model', ['paper', 'force', 'coefficient'])
def test_transmissibility_does_not_depend_on_road_amplitude(model):
    law = DamperLaw(model, 0.01)
    small = solve_steady_state(PAPER, law, FREQS, road_amplitude_m=1e-3)
    large = solve_steady_state(PAPER, law, FREQS, road_amplitude_m=0.3)
    assert small.all_converged and large.all_converged
    np.testing.assert_allclose(small.transmissibility, large.transmissibility, rtol=1e-8)
    np.testing.assert_allclose(small.max_real_eigenvalue, large.max_real_eigenvalue, rtol=1e-5, atol=1e-8)


def test_three_delay_models_coincide_at_zero_delay():
    results = [solve_steady_state(PAPER, DamperLaw(m, 0.0), FREQS) for m in ('paper', 'force', 'coefficient')]
    for r in results[1:]:
        np.testing.assert_allclose(r.transmissibility, results[0].transmissibility, rtol=1e-10)


def test_models_differ_with_delay_and_say_so_in_their_label():
    a = solve_steady_state(PAPER, DamperLaw('paper', 0.01), [15.0]).transmissibility[0]
    b = solve_steady_state(PAPER, DamperLaw('force', 0.01), [15.0]).transmissibility[0]
    assert abs(a - b) / a > 0.1
    assert 'paper' in DamperLaw('paper', 0.01).label() and '10 ms' in DamperLaw('paper', 0.01).label()


def test_skyhook_peak_far_below_soft_passive_and_isolation_better_than_hard_passive():
    freqs = np.linspace(0.8, 8.0, 73)
    sky = solve_steady_state(PAPER, DamperLaw('paper', 0.0), freqs).transmissibility
    fine = np.linspace(1.0, 1.5, 20001)
    soft_peak = np.abs(passive_frequency_response(PAPER, fine, PAPER.c_min)[1]).max()
    hard = solve_steady_state(PAPER, DamperLaw('passive'), freqs).transmissibility
    assert sky.max() < 0.05 * soft_peak
    # Near the body resonance s >= 0 most of the time: the hard setting's peak.
    assert sky.max() == pytest.approx(hard.max(), rel=0.02)
    isolation = freqs >= 2.5
    assert np.all(sky[isolation] < hard[isolation])


def test_stable_at_zero_delay_for_every_frequency():
    # Paper, Fig. 5/6: at tau = 0 the largest real part is always negative.
    res = solve_steady_state(PAPER, DamperLaw('paper', 0.0), FREQS)
    assert res.all_converged and np.all(res.max_real_eigenvalue < 0.0)


@pytest.mark.parametrize('model', ['paper', 'force', 'coefficient'])
def test_averaged_stability_is_periodic_in_tau_with_the_excitation_period(model):
    f = 3.0
    taus = np.array([0.004, 0.011, 0.027])
    base = sweep_tau(PAPER, model, f, taus)
    shifted = sweep_tau(PAPER, model, f, taus + 1.0 / f)
    np.testing.assert_allclose(shifted.transmissibility, base.transmissibility, rtol=1e-8)
    np.testing.assert_allclose(shifted.max_real_eigenvalue, base.max_real_eigenvalue, rtol=1e-5, atol=1e-9)


def test_jacobian_matches_the_linear_slow_flow():
    # For a passive damper the averaged rates are linear in y: the FD Jacobian is exact,
    # and its action equals the difference of rates.
    law = DamperLaw('passive', passive_zeta=0.2)
    y0 = np.array([0.01, -0.002, 0.003, 0.004])
    dy = np.array([1e-3, 2e-3, -1e-3, 5e-4])
    jac = slow_flow_jacobian(PAPER, law, 2.0, y0)
    lhs = averaged_rates(PAPER, law, 2.0, y0 + dy) - averaged_rates(PAPER, law, 2.0, y0)
    np.testing.assert_allclose(jac @ dy, lhs, rtol=1e-6, atol=1e-14)


def test_averaged_passive_decay_rate_approaches_the_modal_damping_at_resonance():
    # At the body resonance the slow flow's slowest eigenvalue is the body mode's decay rate
    # (first-order averaging, light damping): -zeta w_n within a few percent.
    law = DamperLaw('passive', passive_zeta=0.02)
    a, _ = state_matrices(PAPER, PAPER.damping_from_ratio(0.02))
    lam = np.linalg.eigvals(a)
    body = lam[np.argmin(np.abs(lam.imag))]
    f_body = abs(body.imag) / (2 * math.pi)
    res = solve_steady_state(PAPER, law, [f_body])
    slowest = res.eigenvalues[0][np.argmax(res.eigenvalues[0].real)]
    assert slowest.real == pytest.approx(body.real, rel=0.05)


@pytest.mark.parametrize('bad, name', [
    (lambda: DamperLaw('paper', -0.01), 'tau_s'),
    (lambda: DamperLaw('late', 0.01), 'delay_model'),
    (lambda: validate_frequencies([1.0, 0.0]), 'freqs_hz'),
    (lambda: validate_frequencies([]), 'freqs_hz'),
    (lambda: QuarterCarParams(zeta_min=0.2, zeta_max=0.1), 'zeta_min'),
    (lambda: solve_steady_state(PAPER, DamperLaw(), [1.0], road_amplitude_m=0.0), 'road_amplitude_m'),
])
def test_bad_input_is_a_parameter_error_naming_the_parameter(bad, name):
    with pytest.raises(ParameterError) as info:
        bad()
    assert info.value.name == name
    assert '\n' not in str(info.value)
