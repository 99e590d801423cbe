"""Road + plant + a compensating controller as processes in lockstep: the live rig is the replica.

The controller node runs the same ControllerCore (with its state predictor or phase
lead) as the offline replica, so a lockstep run must give the replica's states and
commands float for float, as for the plain laws (test_closed_loop.py).
"""

from __future__ import annotations

import numpy as np
import pytest
from test_closed_loop import VEHICLE, as_arrays, first_mismatch, run_rig

from skyhook_analysis.numerics.replica import setup_from_parameters
from skyhook_plant.road import HarmonicRoad

pytestmark = pytest.mark.integration

CASES = [  # plant, controller
    ({'damper_mode': 'force'}, {'law': 'skyhook_on_off', 'tau_s': 0.02, 'delay_applies_to': 'command',
                                'compensation': 'predictor', 'compensation_road': 'held'}),
    ({'damper_mode': 'semi_active'}, {'law': 'hybrid', 'hybrid_alpha': 0.3, 'tau_s': 0.01,
                                      'delay_applies_to': 'command', 'compensation': 'predictor',
                                      'compensation_damper_mode': 'semi_active'}),
    ({'damper_mode': 'force'}, {'law': 'skyhook_on_off', 'tau_s': 0.02, 'delay_applies_to': 'relative_velocity',
                                'compensation': 'phase_lead', 'phase_lead_pole_ratio': 0.2}),
]


@pytest.mark.parametrize('plant, controller', CASES, ids=['predictor-force-held', 'predictor-semi_active',
                                                         'phase_lead-paper'])
def test_a_compensating_controller_node_is_the_replica_to_the_last_bit(tmp_path, plant, controller):
    duration_s = 1.0
    road = {'profile': 'harmonic', 'harmonic.freq_hz': 4.0, 'harmonic.amplitude_m': 0.01}
    states, commands, signals = run_rig(tmp_path, duration_s, road, plant, controller)
    _, x, cmd, _ = as_arrays(states, commands, signals)
    setup = setup_from_parameters({**plant, **controller})
    assert setup.compensation.enabled and setup.vehicle == VEHICLE
    sim = setup.simulate(HarmonicRoad(amplitude_m=0.01, freq_hz=4.0), duration_s)
    assert np.array_equal(x, sim.states), first_mismatch(x, sim.states)
    assert np.array_equal(cmd, sim.commands), first_mismatch(cmd, sim.commands)
    plain = setup_from_parameters({**plant, **controller, 'compensation': 'none'}).simulate(
        HarmonicRoad(amplitude_m=0.01, freq_hz=4.0), duration_s)
    assert not np.allclose(plain.commands, cmd, rtol=1e-3), 'the compensation changed the commands'
