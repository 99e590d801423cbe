"""The compiled discretized loop against the replica (bit for bit) and the control-rate study's physics."""

import math

import numpy as np
import pytest

from skyhook_analysis.live.spectrum import classify_response
from skyhook_analysis.live.transmissibility import first_harmonic
from skyhook_analysis.numerics.dde import DdeOptions, simulate_dde_batch
from skyhook_analysis.numerics.discrete_loop import simulate_compiled, unsupported
from skyhook_analysis.numerics.models import DamperLaw
from skyhook_analysis.numerics.replica import RigSetup
from skyhook_common.errors import ParameterError
from skyhook_common.vehicle import QuarterCarParams
from skyhook_controller.delay_queue import DelayConfig
from skyhook_controller.laws import make_law
from skyhook_plant.plant_core import PlantConfig
from skyhook_plant.road import HarmonicRoad, SteppedSineRoad

PAPER = QuarterCarParams()


def _setup(law='skyhook_on_off', mode='force', applies_to='relative_velocity', tau_s=0.01, initial='c_min',
           period_s=0.001, substeps=2, **law_values):
    return RigSetup(PAPER, PlantConfig(period_s=period_s, substeps=substeps, damper_mode=mode),
                    make_law(law, PAPER, **law_values),
                    DelayConfig(tau_s=tau_s, period_s=period_s, applies_to=applies_to, initial_command=initial))


@pytest.mark.parametrize('setup', [
    _setup(),
    _setup(applies_to='command', initial='c_max'),
    _setup(mode='semi_active', applies_to='command', initial='zero'),
    _setup(law='skyhook_continuous', mode='semi_active', applies_to='command', sky_zeta=0.4),
    _setup(law='groundhook_on_off', applies_to='command', tau_s=0.0),
    _setup(law='passive', mode='semi_active', applies_to='command', passive_zeta=0.3),
    _setup(tau_s=0.0005, period_s=0.0005, substeps=3),
    _setup(mode='passive'),
], ids=['paper', 'force', 'coefficient', 'continuous', 'groundhook-tau0', 'passive-law', 'h0.5ms', 'plant-passive'])
def test_the_compiled_loop_gives_the_replicas_floats(setup):
    road = SteppedSineRoad(freqs_hz=[2.0, 11.5], dwell_s=[1.5], amplitude_m=0.01)
    replica = setup.simulate(road, 3.0, initial_state=(0.001, 0.0, -0.002, 0.01))
    run = simulate_compiled(setup, road, 3.0, [(0.0, 1.2), (1.4, 3.0)], initial_state=(0.001, 0.0, -0.002, 0.01))
    t = np.concatenate([w.t_s for w in run.windows])
    states = np.concatenate([w.states for w in run.windows])
    keep = np.isin(replica.stamps_ns, np.round(t * 1e9).astype(np.int64))
    assert states.shape[0] == keep.sum() > 2500
    np.testing.assert_array_equal(t, replica.t_s[keep])
    np.testing.assert_array_equal(states, replica.states[keep])


def test_unsupported_set_ups_are_named():
    jitter = RigSetup(PAPER, PlantConfig(), make_law('skyhook_on_off', PAPER), DelayConfig(jitter_s=0.002))
    assert 'jitter' in unsupported(jitter)
    with pytest.raises(ParameterError, match='law'):
        simulate_compiled(jitter, HarmonicRoad(freq_hz=2.0), 1.0, [(0.0, 1.0)])
    with pytest.raises(ParameterError, match='period_divisor'):
        simulate_compiled(_setup(), HarmonicRoad(freq_hz=2.0), 1.0, [(0.0, 1.0)], period_divisor=3)
    with pytest.raises(ParameterError, match='windows_s'):
        simulate_compiled(_setup(), HarmonicRoad(freq_hz=2.0), 1.0, [(0.5, 1.0), (0.0, 0.4)])


def test_a_shorter_period_with_the_same_tau_converges_to_the_continuous_time_response():
    """At 11.5 Hz (the paper model, tau 10 ms) the sampled on-off law's excess over the DDE
    shrinks with the control period, and from 0.2 ms on the response is periodic."""
    f, b = 11.5, 0.01
    setup = _setup()
    dde = simulate_dde_batch(PAPER, DamperLaw('paper', 0.01), [f], b, DdeOptions(protocol='steady', initial='passive'))
    continuous = float(dde.transmissibility_h1[0])
    gaps, classes = [], []
    for divisor in (1, 2, 5, 10):
        run = simulate_compiled(setup, HarmonicRoad(freq_hz=f, amplitude_m=b), 40.0, [(30.0, 40.0)],
                                period_divisor=divisor)
        w = run.window(0)
        tail = w.t_s >= 35.0
        h1 = abs(first_harmonic(w.t_s[tail], w.states[tail, 2], f)) / b
        gaps.append(abs(h1 / continuous - 1.0))
        classes.append(classify_response(w.t_s, w.states[:, 2], w.states[:, 2] - w.states[:, 0], f).kind)
    assert all(a > b for a, b in zip(gaps, gaps[1:])), gaps
    assert gaps[-1] < 0.2 * gaps[0] and gaps[-1] < 0.005
    assert classes[0] != 'periodic' and classes[2:] == ['periodic', 'periodic'], classes
    assert math.isfinite(continuous)


def test_on_a_sliding_orbit_the_sampled_law_converges_to_filippov_sliding_at_first_order():
    """At 14 Hz, tau = 0, the continuous system slides on x2' = 0 for 14 % of each period; the
    sampled on-off law chatters across it instead, an error that halves with the period."""
    f, b = 14.0, 0.01
    dde = simulate_dde_batch(PAPER, DamperLaw('paper', 0.0), [f], b, DdeOptions(protocol='steady', initial='passive'))
    assert float(dde.sliding_fraction[0]) > 0.1
    continuous = float(dde.transmissibility_h1[0])
    gaps = []
    for divisor in (1, 2, 5, 10, 20):
        run = simulate_compiled(_setup(tau_s=0.0), HarmonicRoad(freq_hz=f, amplitude_m=b), 40.0, [(35.0, 40.0)],
                                period_divisor=divisor)
        w = run.window(0)
        gaps.append(abs(first_harmonic(w.t_s, w.states[:, 2], f)) / b / continuous - 1.0)
    assert all(a > b > 0 for a, b in zip(gaps, gaps[1:])), gaps
    assert 0.35 < gaps[-1] / gaps[-2] < 0.7 and gaps[-1] < 0.1 * gaps[0], gaps
