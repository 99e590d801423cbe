"""A second publisher on a rig topic is reported as such by every node that reads the topic.

A second "plant" sends states on the rig's /plant/state (in a namespace: /rig7/plant/state)
during a run, stamped off the plant's grid, so each is rejected alone. Besides the rejections, every reader of the
topic (controller, analysis, recorder) says once that a second publisher sent there
(the messages of two publishers interleave: skyhook_common.publishers), with a
diagnostics ERROR, in its closing line and by its exit code 4 at the end of a run it
finishes. The plant, which does not read the topic, exits 0. Under the launcher, each
such node is named on the terminal and the launch exits 1, with a complete report.
"""

import json
import time

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from launcher_process import LauncherProcess
from rclpy.duration import Duration
from rig_fixture import Rig
from sensor_msgs.msg import JointState, TimeReference
from topic_probe import TopicProbe, has_taken

from skyhook_common.errors import EXIT_SECOND_PUBLISHER
from skyhook_common.stamps import set_stamp, stamp_to_ns
from skyhook_common.topics import DAMPER_COMMAND, DIAGNOSTICS, OBSERVER_PROGRESS, PLANT_STATE, in_namespace
from skyhook_recording import read_metadata_file

pytestmark = pytest.mark.integration

NAMESPACE = '/rig7'
DURATION_S = 3.0
STEPS = round(DURATION_S * 1000)
ROAD = {'profile': 'harmonic', 'harmonic.freq_hz': 2.0, 'harmonic.amplitude_m': 0.01,
        'harmonic.duration_s': DURATION_S}
STRAYS = 20


def stray_state(stamp_ns: int) -> JointState:
    msg = JointState(name=['wheel', 'body'], position=[0.0, 0.0], velocity=[0.0, 0.0])
    set_stamp(msg.header.stamp, stamp_ns)
    return msg


def errors_of(diagnostics, name: str) -> list[str]:
    return [status.message for array in diagnostics for status in array.status
            if status.name == name and status.level == DiagnosticStatus.ERROR]


def test_a_second_plant_on_the_state_topic_is_reported_by_each_reader_which_exits_4(tmp_path):
    state, diagnostics = in_namespace(PLANT_STATE, NAMESPACE), in_namespace(DIAGNOSTICS, NAMESPACE)
    progress = in_namespace(OBSERVER_PROGRESS, NAMESPACE)
    with TopicProbe({state: JointState, diagnostics: DiagnosticArray, progress: TimeReference}) as probe:
        stray = probe.publisher(JointState, state)
        rig = Rig(tmp_path, {'road': ROAD, 'plant': {'damper_mode': 'force'},
                             'controller': {'tau_s': 0.01, 'delay_applies_to': 'relative_velocity'},
                             'analysis': {'report_dir': str(tmp_path / 'report'), 'offline_reference': False}},
                  readers=[PLANT_STATE], record=True, with_analysis=True, namespace=NAMESPACE).start()
        # its readers (controller, analysis, recorder; the probe's own) matched, and each has taken the plant's
        # states: one that took a stray first would see the plant's begin after it, as after a restart
        assert probe.wait_for(lambda: stray.get_subscription_count() >= 4 and len(probe.messages[state]) >= 300
                              and has_taken(probe.messages[diagnostics], 'skyhook_controller: controller',
                                            'states_received')
                              and {m.source for m in probe.messages[progress]} >= {'analysis', 'recorder'},
                              60.0), rig.tail()
        for _ in range(STRAYS):      # ahead of the plant's newest state and 1 ns off its grid: rejected alone
            stray.publish(stray_state(stamp_to_ns(probe.messages[state][-1].header.stamp) + 500_000_001))
            time.sleep(0.01)
        assert stray.wait_for_all_acked(Duration(seconds=30.0))
        probe.node.destroy_publisher(stray)     # gone, so its readers see the plant go at its end
        assert rig.wait_for_plant() == 0, rig.tail()
        assert rig['analysis'].wait(120.0) == EXIT_SECOND_PUBLISHER, rig.tail()
        assert rig['controller'].wait(60.0) == EXIT_SECOND_PUBLISHER, rig.tail()
        codes = rig.stop()
    assert codes == {'recorder': EXIT_SECOND_PUBLISHER, 'analysis': EXIT_SECOND_PUBLISHER,
                     'controller': EXIT_SECOND_PUBLISHER, 'plant': 0, 'road': 0}, rig.tail()
    said = f'second publisher on {state}'
    for node in ('controller', 'analysis', 'recorder'):
        log = rig[node].log_text()
        assert log.count(f'{said}: ') == 1, f'{node} says it once, not per message:\n{log[-2000:]}'
        closing = next(line for line in reversed(log.splitlines()) if ' done (' in line or ' closed: ' in line)
        assert f'{said} (exit {EXIT_SECOND_PUBLISHER})' in closing, closing
    assert 'second publisher' not in rig['plant'].log_text()
    assert errors_of(probe.messages[diagnostics], 'skyhook_controller: controller')[-1].endswith(said)
    assert errors_of(probe.messages[diagnostics], 'skyhook_analysis: analysis')[-1] == said
    # each stray was delivered and rejected; the plant's own states all measured
    assert f'{STRAYS} rejected' in rig['controller'].log_text().splitlines()[-1]
    analysis = json.loads((tmp_path / 'report' / 'analysis.json').read_text())
    assert analysis['rejected'] == STRAYS and analysis['received'][PLANT_STATE] == STEPS + 1
    assert any(w.startswith(f'a second publisher sent on {state} (') and 'analysis' in w
               for w in analysis['warnings']), analysis['warnings']
    metadata = read_metadata_file(rig.bag)
    assert metadata['custom_data']['second_publishers'] == state
    assert [t for t in metadata['topics_with_message_count'] if t['topic_metadata']['name'] == state][0][
        'message_count'] == STEPS + 1 + STRAYS


@pytest.mark.slow
def test_the_launcher_names_each_node_that_saw_a_second_publisher_and_exits_1(tmp_path):
    """A stray command mid-run: the run completes, its report says so, and the launch fails."""
    out = tmp_path / 'run'
    with TopicProbe({PLANT_STATE: JointState, DIAGNOSTICS: DiagnosticArray}) as probe:
        launcher = LauncherProcess(out, '--freqs-hz', '2.0', '--dwell-s', '6')
        stray = probe.publisher(JointState, DAMPER_COMMAND)
        launcher.wait_for(lambda: stray.get_subscription_count() >= 3 and len(probe.messages[PLANT_STATE]) > 500
                          and has_taken(probe.messages[DIAGNOSTICS], 'skyhook_analysis: analysis',
                                        f'received {DAMPER_COMMAND}'),
                          120.0, 'the rig stepping, the stray matched to the plant, analysis and recorder')
        command = JointState(name=['suspension_damper'], effort=[500.0], velocity=[0.1])
        set_stamp(command.header.stamp, 100_000_000_000)
        stray.publish(command)
        code = launcher.finish(300.0)
    assert code == 1, launcher.stderr[-3000:]
    for node in ('skyhook_plant/plant_node', 'skyhook_analysis/analysis_node', 'skyhook_recording/recorder_node'):
        assert f'error: {node}: second publisher on {DAMPER_COMMAND} (exit {EXIT_SECOND_PUBLISHER}; see ' \
               in launcher.stderr, launcher.stderr[-3000:]
    assert 'error: skyhook_controller' not in launcher.stderr
    document = json.loads((out / 'analysis.json').read_text())
    assert not document['run']['ended_early'] and len(document['dwells']) == 1, document['run']
    assert any(w.startswith(f'a second publisher sent on {DAMPER_COMMAND} (') for w in document['warnings'])
    assert f'warning: a second publisher sent on {DAMPER_COMMAND}' in launcher.stderr
    assert launcher.nodes_left() == []
