"""One message stamped where its stream cannot be changes nothing: the run stays the replica.

A road sample 2 s ahead, a state 1 s ahead and a command at 100 s, each valid in every
other respect, are sent once into a running rig. Checked against the previous stamp
only, each would be accepted and then push out the genuine messages behind it. Checked
against the stream's grid (skyhook_common.sequence), each is rejected, alone, by the
plant, the controller and the analysis, and the run's states equal the offline replica's
to the last bit. Each came from a second publisher on its topic, so each of these nodes
also reports that and exits with code 4 at the end of its run (skyhook_common.publishers).
"""

import json

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rig_fixture import Rig
from sensor_msgs.msg import JointState
from topic_probe import TopicProbe, has_taken

from skyhook_analysis.numerics.replica import setup_from_parameters
from skyhook_common.errors import EXIT_SECOND_PUBLISHER
from skyhook_common.stamps import set_stamp, stamp_to_ns
from skyhook_common.topics import DAMPER_COMMAND, DIAGNOSTICS, PLANT_STATE, ROAD_PROFILE
from skyhook_plant.road import profile_from_parameters

pytestmark = pytest.mark.integration

H_NS = 1_000_000
DURATION_S = 6.0
ROAD = {'profile': 'harmonic', 'harmonic.freq_hz': 2.0, 'harmonic.amplitude_m': 0.01,
        'harmonic.duration_s': DURATION_S}
CONTROLLER = {'tau_s': 0.01, 'delay_applies_to': 'relative_velocity'}


def message(names, stamp_ns, **fields) -> JointState:
    msg = JointState(name=list(names), **fields)
    set_stamp(msg.header.stamp, stamp_ns)
    return msg


def test_one_stray_sample_state_and_command_are_rejected_and_the_run_is_the_replica(tmp_path):
    profile = profile_from_parameters(ROAD)
    with TopicProbe({PLANT_STATE: JointState, DIAGNOSTICS: DiagnosticArray}) as probe:
        strays = {ROAD_PROFILE: probe.publisher(JointState, ROAD_PROFILE),
                  PLANT_STATE: probe.publisher(JointState, PLANT_STATE),
                  DAMPER_COMMAND: probe.publisher(JointState, DAMPER_COMMAND)}
        rig = Rig(tmp_path, {'road': ROAD, 'plant': {'damper_mode': 'force'}, 'controller': CONTROLLER,
                             'analysis': {'report_dir': str(tmp_path / 'report'), 'control_rate_divisors': [1]}},
                  readers=[PLANT_STATE], with_analysis=True)
        rig.start()
        # every stray's readers (plant, controller, analysis; the probe's own of the states) matched, and each
        # has taken its topic's own messages: a reader that matched the stray before the topic's own publisher
        # would take the stray first (and its stream would begin there)
        readers = {ROAD_PROFILE: 2, PLANT_STATE: 3, DAMPER_COMMAND: 2}
        assert probe.wait_for(lambda: all(strays[t].get_subscription_count() >= n for t, n in readers.items())
                              and len(probe.messages[PLANT_STATE]) >= 500
                              and has_taken(probe.messages[DIAGNOSTICS], 'skyhook_controller: controller',
                                            'states_received')
                              and has_taken(probe.messages[DIAGNOSTICS], 'skyhook_analysis: analysis',
                                            *(f'received {t}' for t in readers)), 60.0), rig.tail()
        now_ns = stamp_to_ns(probe.messages[PLANT_STATE][-1].header.stamp)
        road_ns = now_ns + 2_000_000_000
        x, v = (float(value) for value in profile.sample(road_ns * 1e-9))
        strays[ROAD_PROFILE].publish(message(['road'], road_ns, position=[x + 0.001], velocity=[v]))
        strays[PLANT_STATE].publish(message(['body', 'wheel'], now_ns + 1_000_000_000,
                                            position=[0.0, 0.0], velocity=[0.1, -0.1]))
        strays[DAMPER_COMMAND].publish(message(['suspension_damper'], 100_000_000_000, effort=[500.0],
                                               velocity=[0.1]))
        assert rig.wait_for_plant() == EXIT_SECOND_PUBLISHER, rig.tail()
        steps = round(DURATION_S * 1000)
        assert probe.wait_for(lambda: len(probe.messages[PLANT_STATE]) >= steps + 1, 20.0), 'states missing'
        for stray in strays.values():     # gone, so the controller and the analysis see the plant go
            probe.node.destroy_publisher(stray)
        codes = {name: p.wait(60.0) for name, p in rig.processes.items()}
        assert codes == {'road': 0, 'plant': EXIT_SECOND_PUBLISHER, 'controller': EXIT_SECOND_PUBLISHER,
                         'analysis': EXIT_SECOND_PUBLISHER}, (codes, rig.tail())
    states = {stamp_to_ns(m.header.stamp): (m.position[0], m.velocity[0], m.position[1], m.velocity[1])
              for m in probe.messages[PLANT_STATE]}
    assert sorted(states) == [k * H_NS for k in range(steps + 1)]
    sim = setup_from_parameters({'damper_mode': 'force', **CONTROLLER}).simulate(profile, DURATION_S)
    assert np.array_equal(np.array([states[k * H_NS] for k in range(steps + 1)]), sim.states)

    summary = rig.summary()
    assert summary['rejected'] == 2 and summary['road_spacing_changes'] == 0, summary
    plant_log = rig['plant'].log_text()
    assert 'stamp_out_of_sequence' in plant_log and 'stamp_in_future' in plant_log
    assert '1 rejected' in rig['controller'].log_text().splitlines()[-1]
    for node, seen in (('plant', (ROAD_PROFILE, DAMPER_COMMAND)), ('controller', (PLANT_STATE,)),
                       ('analysis', (ROAD_PROFILE, PLANT_STATE, DAMPER_COMMAND))):
        said = [line.split('second publisher on ')[1].split(':')[0] for line in rig[node].log_text().splitlines()
                if '[ERROR]' in line and 'second publisher on ' in line]
        assert sorted(said) == sorted(seen), (node, said)
    analysis = json.loads((tmp_path / 'report' / 'analysis.json').read_text())
    assert analysis['rejected'] == 3, analysis['rejected']
    assert sum(w.startswith('a second publisher sent on ') for w in analysis['warnings']) == 3, analysis['warnings']
    # every genuine state and command (the controller answers the final state too), nothing else
    assert analysis['received'][PLANT_STATE] == steps + 1 and analysis['received'][DAMPER_COMMAND] == steps + 1
