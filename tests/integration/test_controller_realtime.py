"""The controller with a realtime plant: every state it gets is answered or superseded, age reported."""

from __future__ import annotations

import json
import math

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from topic_probe import TopicProbe

from skyhook_bringup.node_processes import NodeProcess, wait_all
from skyhook_common.topics import DIAGNOSTICS

pytestmark = pytest.mark.integration


def controller_values(probe):
    out = []
    for msg in probe.messages[DIAGNOSTICS]:
        for status in msg.status:
            if status.name.startswith('skyhook_controller'):
                out.append({kv.key: kv.value for kv in status.values})
    return out


def test_realtime_plant_gets_answers_and_the_controller_reports_state_age(tmp_path):
    duration_s = 2.0
    with TopicProbe({DIAGNOSTICS: DiagnosticArray}) as probe:
        ctrl = NodeProcess('skyhook_controller', 'controller_node', tmp_path / 'controller.log',
                           {'use_sim_time': True, 'tau_s': 0.01, 'diagnostics_period_s': 0.2,
                            'measure_state_age': True})
        road = NodeProcess('skyhook_plant', 'road_node', tmp_path / 'road.log',
                           {'profile': 'harmonic', 'harmonic.freq_hz': 1.3})
        plant = NodeProcess('skyhook_plant', 'plant_node', tmp_path / 'plant.log',
                            {'mode': 'realtime', 'duration_s': duration_s,
                             'summary_file': str(tmp_path / 'summary.json')})
        try:
            assert wait_all([plant], 60.0) and plant.returncode == 0, plant.log_text()[-2000:]
            summary = json.loads((tmp_path / 'summary.json').read_text())
            assert summary['steps'] == round(duration_s * 1000)
            states = summary['steps'] + 1
            assert probe.wait_for(lambda: any(v['states_received'] == str(states) for v in controller_values(probe)),
                                  10.0), controller_values(probe)[-1:]
        finally:
            codes = [p.stop() for p in (ctrl, road, plant)]
        assert codes == [0, 0, 0]
    final = [v for v in controller_values(probe) if v['states_received'] == str(states)][-1]
    sent, superseded = int(final['commands_sent']), int(final['states_superseded'])
    assert final['states_rejected'] == '0' and sent + superseded == states
    # how many answers arrive in time depends on the machine (the plant counts late and
    # missing ones); here only that the loop was closed at all
    assert sent > 0 and summary['missing_commands'] < summary['steps']
    age = float(final['state_age_max_s'])
    assert math.isfinite(age) and age >= 0.0 and math.isfinite(float(final['state_age_last_s']))
