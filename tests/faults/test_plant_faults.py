"""The plant under bad input and a silent controller: reject, count, report, carry on."""

import json
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rig_fixture import Rig
from sensor_msgs.msg import JointState
from topic_probe import TopicProbe, last_status

from skyhook_bringup.node_processes import wait_all
from skyhook_common.errors import EXIT_SECOND_PUBLISHER
from skyhook_common.stamps import set_stamp, stamp_to_ns
from skyhook_common.topics import DAMPER_COMMAND, DIAGNOSTICS, PLANT_STATE, ROAD_PROFILE

pytestmark = pytest.mark.integration


def joint_state(names, stamp_ns, **fields):
    msg = JointState(name=list(names), **fields)
    set_stamp(msg.header.stamp, stamp_ns)
    return msg


class FakeController:
    """Answers the newest state with a constant force, silent for states in [silent_from_s,
    silent_until_s); sends malformed commands first (beside its answer to the first state from 5 ms)."""

    def __init__(self, silent_from_s: float, silent_until_s: float):
        self.silent = (round(silent_from_s * 1e9), round(silent_until_s * 1e9))
        self.publisher = None
        self.sent_malformed = False

    def __call__(self, topic, msg):
        if topic != PLANT_STATE or self.publisher is None:
            return
        stamp = stamp_to_ns(msg.header.stamp)
        if self.silent[0] <= stamp < self.silent[1]:
            return
        if stamp >= 5_000_000 and not self.sent_malformed:
            self.sent_malformed = True
            for bad in (joint_state(['wrong'], stamp, effort=[1.0], velocity=[0.0]),
                        joint_state(['suspension_damper'], stamp, effort=[float('nan')], velocity=[0.0]),
                        joint_state(['suspension_damper'], stamp, effort=[1.0, 2.0], velocity=[0.0]),
                        joint_state(['suspension_damper'], stamp + 10**9, effort=[1.0], velocity=[0.0])):
                self.publisher.publish(bad)
        self.publisher.publish(joint_state(['suspension_damper'], stamp, effort=[50.0], velocity=[0.0]))


def test_bad_commands_are_rejected_and_a_silent_controller_triggers_the_fail_safe(tmp_path):
    controller = FakeController(silent_from_s=0.5, silent_until_s=1.5)
    with TopicProbe({PLANT_STATE: JointState, DIAGNOSTICS: DiagnosticArray}, on_message=controller,
                    newest_only=True) as probe:
        controller.publisher = probe.publisher(JointState, DAMPER_COMMAND)
        rig = Rig(tmp_path, {'road': {'profile': 'harmonic', 'harmonic.freq_hz': 2.0, 'harmonic.duration_s': 3.0},
                             'plant': {'damper_mode': 'force', 'command_timeout_s': 1.0,
                                       'on_command_timeout': 'fallback'}},
                  readers=[PLANT_STATE], only=('road', 'plant')).start()   # the probe is the controller
        plant = rig['plant']
        assert rig.wait_for_plant(90.0) == 0 and wait_all([rig['road']], timeout_s=30.0), rig.tail()
        rig.assert_clean_stop()
        assert probe.wait_for(lambda: len(probe.messages[PLANT_STATE]) >= 3001, 5.0), 'states missing'
        log = plant.log_text()
        status, values = last_status(probe.messages[DIAGNOSTICS])
    stamps = np.array([stamp_to_ns(m.header.stamp) for m in probe.messages[PLANT_STATE]])
    assert np.array_equal(stamps, np.arange(3001) * 1_000_000), 'the plant kept its grid to the end'
    assert values['rejected /damper/command wrong_names'] == '1'
    assert values['rejected /damper/command not_finite:effort'] == '1'
    assert values['rejected /damper/command wrong_length:effort'] == '1'
    assert values['rejected /damper/command stamp_in_future'] == '1'
    assert int(values['command_timeouts']) >= 1
    assert int(values['fallback_steps']) > 0
    assert values['fallback_active'] == 'False', 'control resumed when commands came back'
    assert 'fail-safe damping' in log and 'control resumed' in log


def test_bad_road_samples_are_rejected_and_the_run_is_not_disturbed(tmp_path):
    """Sent beside the road's own, by a second publisher: the plant says so too, and exits 4 at the end."""
    with TopicProbe({PLANT_STATE: JointState, DIAGNOSTICS: DiagnosticArray}) as probe:
        road_pub = probe.publisher(JointState, ROAD_PROFILE)
        rig = Rig(tmp_path, {'road': {'profile': 'harmonic', 'harmonic.freq_hz': 2.0, 'harmonic.duration_s': 4.0},
                             'plant': {'damper_mode': 'passive'}}, readers=[PLANT_STATE]).start()
        assert probe.wait_for(lambda: len(probe.messages[PLANT_STATE]) > 10, 30.0), 'states missing'
        assert probe.wait_for(lambda: road_pub.get_subscription_count() >= 1, 30.0), 'the plant never matched'
        for bad in (joint_state(['road'], 0, position=[float('nan')], velocity=[0.0]),
                    joint_state(['road'], 0, position=[0.0, 1.0], velocity=[0.0]),
                    joint_state(['body'], 0, position=[0.0], velocity=[0.0]),
                    joint_state(['road'], 1_000_000, position=[0.5], velocity=[0.0])):
            road_pub.publish(bad)
        assert rig.wait_for_plant(60.0) == EXIT_SECOND_PUBLISHER and wait_all([rig['road']], timeout_s=30.0), \
            rig.tail()
        assert rig.stop() == {'plant': EXIT_SECOND_PUBLISHER, 'road': 0}, rig.tail()
        assert probe.wait_for(lambda: len(probe.messages[PLANT_STATE]) >= 4001, 5.0), 'states missing'
        status, values = last_status(probe.messages[DIAGNOSTICS])
    assert (status.level, status.message) == (DiagnosticStatus.ERROR, 'second publisher on /road/profile')
    assert values['second_publishers'] == '/road/profile'
    assert rig['plant'].log_text().count('second publisher on /road/profile: ') == 1
    assert values['rejected /road/profile not_finite:position'] == '1'
    assert values['rejected /road/profile wrong_length:position'] == '1'
    assert values['rejected /road/profile wrong_names'] == '1'
    assert values['rejected /road/profile stamp_not_increasing'] == '1'
    assert len(probe.messages[PLANT_STATE]) == 4001


class LateMatchingController:
    """Loses its answer to the first state, as a command writer not yet matched to the plant
    would; answers the re-sent state twice (its first answer arriving late as well)."""

    def __init__(self):
        self.publisher = None
        self.seen_first = False

    def __call__(self, topic, msg):
        if topic != PLANT_STATE or self.publisher is None:
            return
        stamp = stamp_to_ns(msg.header.stamp)
        if stamp == 0 and not self.seen_first:
            self.seen_first = True
            return
        while self.publisher.get_subscription_count() < 1:   # this writer matched to the plant now
            time.sleep(0.01)
        answer = joint_state(['suspension_damper'], stamp, effort=[20.0], velocity=[0.0])
        for _ in range(2 if stamp == 0 else 1):
            self.publisher.publish(answer)


def test_a_lost_first_answer_gets_the_state_re_sent_not_the_fail_safe(tmp_path):
    controller = LateMatchingController()
    with TopicProbe({PLANT_STATE: JointState}, on_message=controller) as probe:
        controller.publisher = probe.publisher(JointState, DAMPER_COMMAND)
        rig = Rig(tmp_path, {'road': {'profile': 'harmonic', 'harmonic.freq_hz': 2.0, 'harmonic.duration_s': 0.5},
                             'plant': {'damper_mode': 'force', 'command_timeout_s': 5.0, 'command_resend_s': 0.3,
                                       'summary_file': str(tmp_path / 'summary.json')}},
                  readers=[PLANT_STATE], only=('road', 'plant')).start()   # the probe is the controller
        plant = rig['plant']
        assert rig.wait_for_plant(90.0) == 0 and wait_all([rig['road']], timeout_s=30.0), rig.tail()
        rig.assert_clean_stop()
        assert probe.wait_for(lambda: len(probe.messages[PLANT_STATE]) >= 502, 5.0), 'states missing'
    summary = json.loads((tmp_path / 'summary.json').read_text())
    assert summary['state_resends'] >= 1 and summary['repeated_commands'] >= 1, summary
    assert (summary['command_timeouts'], summary['fallback_steps'], summary['stale_commands']) == (0, 0, 0)
    assert summary['steps'] == 500
    states = probe.messages[PLANT_STATE]
    resends = summary['state_resends']
    assert all(m == states[0] for m in states[:1 + resends]), 'the re-sent state is the first one, unchanged'
    stamps = [stamp_to_ns(m.header.stamp) for m in states[resends:]]
    assert stamps == [k * 1_000_000 for k in range(501)]
    assert 'sent it again' in plant.log_text()


def test_a_start_up_that_times_out_names_the_remapped_topics(tmp_path):
    """-r /plant/state:=/rig7/state: the line says what the user must look for, not the default name."""
    from skyhook_bringup.node_processes import NodeProcess
    plant = NodeProcess('skyhook_plant', 'plant_node', tmp_path / 'plant.log',
                        {'damper_mode': 'passive', 'startup_timeout_s': 1.0, 'min_state_subscribers': 1},
                        remappings={'/plant/state': '/rig7/state', '/road/profile': '/rig7/road'})
    assert plant.wait(60.0) == 3, plant.log_text()[-2000:]
    error = [line for line in plant.log_text().splitlines() if 'start-up: still no' in line]
    assert error and 'a publisher on /rig7/road' in error[0] and 'subscriber(s) of /rig7/state' in error[0], error
    assert '/plant/state' not in error[0] and '/road/profile' not in error[0]
