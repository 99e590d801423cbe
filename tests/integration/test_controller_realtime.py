"""The controller with a realtime plant: every state it gets is answered or superseded, age reported."""

from __future__ import annotations

import json
import math

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rig_fixture import Rig
from topic_probe import TopicProbe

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
        rig = Rig(tmp_path, {'controller': {'use_sim_time': True, 'tau_s': 0.01, 'diagnostics_period_s': 0.2,
                                            'measure_state_age': True},
                             'road': {'profile': 'harmonic', 'harmonic.freq_hz': 1.3},
                             'plant': {'mode': 'realtime', 'duration_s': duration_s,
                                       'summary_file': str(tmp_path / 'summary.json')}}).start()
        with rig:
            assert rig.wait_for_plant(60.0) == 0, rig.tail()
            summary = json.loads((tmp_path / 'summary.json').read_text())
            assert summary['steps'] == round(duration_s * 1000)
            states = summary['steps'] + 1
            assert probe.wait_for(lambda: any(v['states_received'] == str(states) for v in controller_values(probe)),
                                  10.0), controller_values(probe)[-1:]
            rig.assert_clean_stop()
    final = [v for v in controller_values(probe) if v['states_received'] == str(states)][-1]
    sent, superseded = int(final['commands_sent']), int(final['states_superseded'])
    assert final['states_rejected'] == '0' and sent + superseded == states
    # how many answers arrive in time depends on the machine (the plant counts late and
    # missing ones); here only that the loop was closed at all
    assert sent > 0 and summary['missing_commands'] < summary['steps']
    age = float(final['state_age_max_s'])
    assert math.isfinite(age) and age >= 0.0 and math.isfinite(float(final['state_age_last_s']))
