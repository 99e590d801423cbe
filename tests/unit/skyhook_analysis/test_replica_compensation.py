"""The offline replica with a compensated controller: deterministic, set up from node parameters, not compiled."""

import numpy as np
import pytest

from skyhook_analysis.numerics.discrete_loop import simulate_compiled, unsupported
from skyhook_analysis.numerics.replica import setup_from_parameters, simulate
from skyhook_common.errors import ParameterError
from skyhook_common.vehicle import QuarterCarParams
from skyhook_controller.compensation import CompensationConfig
from skyhook_controller.delay_queue import DelayConfig
from skyhook_controller.laws import make_law
from skyhook_plant.plant_core import PlantConfig
from skyhook_plant.road import HarmonicRoad, Iso8608Road

PAPER = QuarterCarParams()

CASES = [  # node parameters of a compensated rig
    {'damper_mode': 'force', 'delay_applies_to': 'command', 'tau_s': 0.02, 'compensation': 'predictor'},
    {'damper_mode': 'semi_active', 'delay_applies_to': 'command', 'tau_s': 0.01, 'compensation': 'predictor',
     'compensation_road': 'held', 'compensation_damper_mode': 'semi_active', 'law': 'skyhook_continuous'},
    {'damper_mode': 'force', 'delay_applies_to': 'relative_velocity', 'tau_s': 0.02, 'compensation': 'phase_lead',
     'phase_lead_pole_ratio': 0.2},
]


@pytest.mark.parametrize('params', CASES, ids=['predictor-force', 'predictor-semi_active-held', 'lead-paper'])
def test_the_compensated_replica_is_deterministic_and_is_the_one_the_parameters_describe(params):
    setup = setup_from_parameters(params)
    assert setup.compensation == CompensationConfig.from_parameters(params) and setup.compensation.enabled
    road = Iso8608Road(road_class='C', speed_mps=20.0, duration_s=2.0, seed=3)
    first, second = setup.simulate(road, 2.0), setup.simulate(road, 2.0)
    assert np.array_equal(first.states, second.states) and np.array_equal(first.commands, second.commands)
    direct = simulate(setup.vehicle, setup.plant, road, 2.0, law=setup.law, delay=setup.delay,
                      compensation=CompensationConfig.from_parameters(params))
    assert np.array_equal(direct.states, first.states)
    plain = setup_from_parameters({**params, 'compensation': 'none'}).simulate(road, 2.0)
    assert not np.allclose(plain.states, first.states, rtol=1e-3)
    assert unsupported(setup) == 'delay compensation is not compiled'
    with pytest.raises(ParameterError):
        simulate_compiled(setup, road, 0.1, [(0.0, 0.1)])


def test_without_compensation_parameters_the_replica_is_unchanged():
    setup = setup_from_parameters({'delay_applies_to': 'command', 'tau_s': 0.01})
    assert setup.compensation == CompensationConfig() and unsupported(setup) is None
    road = HarmonicRoad(amplitude_m=0.01, freq_hz=3.0)
    before = simulate(PAPER, PlantConfig(), road, 0.5, law=make_law('skyhook_on_off', PAPER),
                      delay=DelayConfig(tau_s=0.01, applies_to='command'))
    assert np.array_equal(setup.simulate(road, 0.5).states, before.states)


def test_a_refused_combination_is_refused_by_the_replica_as_by_the_node():
    with pytest.raises(ParameterError) as err:
        setup_from_parameters({'compensation': 'predictor'}).simulate(HarmonicRoad(), 0.1)   # paper model
    assert err.value.name == 'compensation'
