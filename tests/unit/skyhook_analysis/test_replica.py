"""The offline discretized rig: exact passive case, homogeneity, delay models, bad input."""

import math

import numpy as np
import pytest

from skyhook_analysis.numerics.replica import setup_from_parameters, simulate, steady_amplitude
from skyhook_common.errors import ParameterError
from skyhook_common.vehicle import QuarterCarParams
from skyhook_controller.delay_queue import DelayConfig
from skyhook_controller.laws import make_law, skyhook_on_off_coefficient
from skyhook_plant.plant_core import PlantConfig
from skyhook_plant.quarter_car import passive_transmissibility
from skyhook_plant.road import HarmonicRoad

PAPER = QuarterCarParams()
SKYHOOK = make_law('skyhook_on_off', PAPER)


def test_steady_amplitude_of_a_pure_sine():
    t = np.arange(0, 3.0, 1e-3)
    x = 0.3 * np.cos(2 * math.pi * 2.0 * t + 0.4) + 0.1
    a = steady_amplitude(t, x, 2.0, 3.0, 1.0)
    assert a.first_harmonic == pytest.approx(0.3, rel=1e-12) and a.cycles == 2
    assert a.half_peak_to_peak == pytest.approx(0.3, rel=1e-4) and a.residual_rms < 1e-12
    with pytest.raises(ParameterError):
        steady_amplitude(t, x, 2.0, 3.0, 0.2)


def test_passive_law_on_a_semi_active_plant_matches_the_exact_response():
    law = make_law('passive', PAPER, passive_zeta=0.15)
    result = simulate(PAPER, PlantConfig(damper_mode='semi_active'), HarmonicRoad(amplitude_m=0.01, freq_hz=3.0),
                      8.0, law=law, delay=DelayConfig(tau_s=0.0, applies_to='command'))
    exact = float(passive_transmissibility(PAPER, 3.0, PAPER.c_max))
    assert result.body_transmissibility(3.0, 0.01, 8.0, 2.0).first_harmonic == pytest.approx(exact, rel=1e-4)
    assert result.delay_model == 'coefficient' and result.initial_commands == 0


def test_a_held_force_is_a_sampled_damper_not_a_continuous_one():
    """In force mode the passive law's F = c vr_k is held over the period: an O(h) lag."""
    law = make_law('passive', PAPER, passive_zeta=0.15)
    result = simulate(PAPER, PlantConfig(), HarmonicRoad(amplitude_m=0.01, freq_hz=3.0), 8.0, law=law,
                      delay=DelayConfig(tau_s=0.0))
    exact = float(passive_transmissibility(PAPER, 3.0, PAPER.c_max))
    error = result.body_transmissibility(3.0, 0.01, 8.0, 2.0).first_harmonic / exact - 1.0
    assert 1e-5 < abs(error) < 1e-2


def test_the_plant_passive_mode_gives_the_same_as_a_passive_law_without_delay():
    road = HarmonicRoad(amplitude_m=0.01, freq_hz=1.7)
    start = (0.0, 0.0, 0.0, 0.1)     # vr(0) != 0, so the plant can read c = F / vr from step 0
    by_plant = simulate(PAPER, PlantConfig(damper_mode='passive', passive_zeta=0.15), road, 2.0, initial_state=start)
    by_law = simulate(PAPER, PlantConfig(damper_mode='semi_active'), road, 2.0,
                      law=make_law('passive', PAPER, passive_zeta=0.15),
                      delay=DelayConfig(tau_s=0.0, applies_to='command'), initial_state=start)
    assert by_plant.delay_model == 'passive'
    # same coefficient on the same stroke velocity, except F / vr may differ from c in the last bit
    np.testing.assert_allclose(by_law.states, by_plant.states, rtol=1e-9, atol=1e-15)


def test_response_is_positively_homogeneous_to_the_last_bit():
    """Piecewise linear law, linear plant: doubling the road doubles every float exactly."""
    for applies_to, mode in (('relative_velocity', 'force'), ('command', 'force'), ('command', 'semi_active')):
        runs = [simulate(PAPER, PlantConfig(damper_mode=mode), HarmonicRoad(amplitude_m=b, freq_hz=6.0), 1.0,
                         law=SKYHOOK, delay=DelayConfig(tau_s=0.01, applies_to=applies_to)) for b in (0.01, 0.02)]
        assert np.array_equal(runs[1].states, 2.0 * runs[0].states)


def test_offline_commands_follow_the_paper_delay_model():
    result = simulate(PAPER, PlantConfig(), HarmonicRoad(amplitude_m=0.01, freq_hz=2.0), 1.0, law=SKYHOOK,
                      delay=DelayConfig(tau_s=0.01))
    x = result.states[:-1]
    vr = x[:, 3] - x[:, 1]
    c = skyhook_on_off_coefficient(x[:, 3], vr, PAPER.c_min, PAPER.c_max)
    np.testing.assert_array_equal(result.commands[10:, 0], c[10:] * vr[:-10])
    np.testing.assert_array_equal(result.commands[:10, 0], PAPER.c_min * vr[:10])
    np.testing.assert_array_equal(result.damper_force_n, result.commands[:, 0])
    assert result.initial_commands == 10 and result.tau_effective_s == 0.01


def test_the_three_delay_models_differ_and_tau_zero_makes_two_identical():
    road = HarmonicRoad(amplitude_m=0.01, freq_hz=12.0)
    runs = {}
    for tau in (0.0, 0.01):
        for applies_to, mode in (('relative_velocity', 'force'), ('command', 'force'), ('command', 'semi_active')):
            runs[tau, applies_to, mode] = simulate(PAPER, PlantConfig(damper_mode=mode), road, 1.0, law=SKYHOOK,
                                                   delay=DelayConfig(tau_s=tau, applies_to=applies_to)).states
    assert np.array_equal(runs[0.0, 'relative_velocity', 'force'], runs[0.0, 'command', 'force'])
    paper, force, coeff = (runs[0.01, a, m][:, 2] for a, m in (('relative_velocity', 'force'), ('command', 'force'),
                                                             ('command', 'semi_active')))
    assert not np.allclose(paper, force, rtol=1e-3) and not np.allclose(force, coeff, rtol=1e-3)


@pytest.mark.parametrize('kwargs, name', [
    ({'law': None}, 'law'),
    ({'delay': DelayConfig(period_s=0.002)}, 'period_s'),
    ({'duration_s': 3.0, 'profile': HarmonicRoad(duration_s=2.0)}, 'duration_s'),
])
def test_bad_offline_set_ups_are_named(kwargs, name):
    args = {'law': SKYHOOK, 'profile': HarmonicRoad(), 'duration_s': 1.0, **kwargs}
    with pytest.raises(ParameterError) as err:
        simulate(PAPER, PlantConfig(), args.pop('profile'), args.pop('duration_s'), **args)
    assert err.value.name == name


def test_set_up_from_node_parameters_is_the_same_rig():
    params = {'m2': 250.0, 'zeta_max': 0.2, 'period_s': 0.001, 'damper_mode': 'semi_active', 'law': 'hybrid',
              'hybrid_alpha': 0.7, 'tau_s': 0.005, 'delay_applies_to': 'command', 'mode': 'lockstep',
              'sky_zeta': 0.3, 'preview_s': 0.5}
    setup = setup_from_parameters(params)
    vehicle = QuarterCarParams(m2=250.0, zeta_max=0.2)
    assert setup.vehicle == vehicle and setup.plant == PlantConfig(damper_mode='semi_active')
    assert setup.law.values == {'hybrid_alpha': 0.7, 'sky_zeta': 0.3, 'ground_zeta': 0.15}
    road = HarmonicRoad(amplitude_m=0.01, freq_hz=4.0)
    by_setup = setup.simulate(road, 0.5)
    direct = simulate(vehicle, PlantConfig(damper_mode='semi_active'), road, 0.5,
                      law=make_law('hybrid', vehicle, hybrid_alpha=0.7, sky_zeta=0.3),
                      delay=DelayConfig(tau_s=0.005, applies_to='command'))
    assert by_setup.delay_model == 'coefficient' and np.array_equal(by_setup.states, direct.states)
    assert setup_from_parameters({'damper_mode': 'passive'}).law is None
    with pytest.raises(ParameterError) as err:
        setup_from_parameters({'tau_s': -1})
    assert err.value.name == 'tau_s'
