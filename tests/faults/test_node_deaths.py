"""A node that dies does not hang the others: controller killed and restarted, plant killed."""

import signal
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rig_fixture import Rig, plant_summary
from sensor_msgs.msg import JointState
from topic_probe import TopicProbe

from skyhook_bringup.node_processes import NodeProcess, wait_all
from skyhook_common.errors import EXIT_SECOND_PUBLISHER
from skyhook_common.stamps import stamp_to_ns
from skyhook_common.topics import DAMPER_COMMAND, DIAGNOSTICS, PLANT_SIGNALS, PLANT_STATE, SIGNAL_NAMES

pytestmark = pytest.mark.integration

ROAD = {'profile': 'harmonic', 'harmonic.freq_hz': 1.3, 'harmonic.duration_s': 0.0}


def controller(tmp_path, tag, tau_s=0.01, command_readers=1):
    """A controller started by the test (more than the rig plan's one, or restarted)."""
    return NodeProcess('skyhook_controller', 'controller_node', tmp_path / f'{tag}.log',
                       {'tau_s': tau_s, 'delay_applies_to': 'relative_velocity',
                        'min_command_subscribers': command_readers})


def test_controller_killed_falls_back_and_a_restarted_controller_resumes_control(tmp_path):
    with TopicProbe({PLANT_STATE: JointState, DAMPER_COMMAND: JointState, DIAGNOSTICS: DiagnosticArray}) as probe:
        rig = Rig(tmp_path, {'road': ROAD, 'plant': {'damper_mode': 'force', 'command_timeout_s': 0.5}},
                  extra_readers={PLANT_STATE: 2}, only=('road', 'plant')).start()   # the probe, controller-1
        plant = rig['plant']
        first = controller(tmp_path, 'controller-1')
        assert probe.wait_for(lambda: len(probe.messages[DAMPER_COMMAND]) > 2000, 60.0), plant.log_text()
        first.send(signal.SIGKILL)
        assert first.wait(10.0) == -signal.SIGKILL
        assert probe.wait_for(lambda: 'fail-safe damping' in plant.log_text(), 20.0), plant.log_text()[-2000:]
        commands_before = len(probe.messages[DAMPER_COMMAND])
        second = controller(tmp_path, 'controller-2')
        assert probe.wait_for(lambda: 'control resumed' in plant.log_text(), 60.0), plant.log_text()[-2000:]
        assert probe.wait_for(lambda: len(probe.messages[DAMPER_COMMAND]) > commands_before + 2000, 60.0)
        # The road is endless: the run ends when the plant is stopped, under control.
        assert plant.stop() == 0, plant.log_text()[-2000:]
        steps = plant_summary(plant.log_text())['steps']
        assert (second.stop(), rig['road'].stop()) == (0, 0)
        assert probe.wait_for(lambda: len(probe.messages[PLANT_STATE]) >= steps, 10.0), 'states missing'
    stamps = np.array([stamp_to_ns(m.header.stamp) for m in probe.messages[PLANT_STATE]])
    # Stopped between steps: the state of the last step is published or not, never skipped.
    assert len(stamps) in (steps, steps + 1)
    assert np.array_equal(stamps, np.arange(len(stamps)) * 1_000_000), 'the plant never stopped or skipped a step'
    summary = plant_summary(plant.log_text())
    # A restarted controller first works through the states published meanwhile, so the
    # plant may time out once more before the controller has caught up.
    assert summary['command_timeouts'] >= 1 and summary['fallback_steps'] > 0
    assert summary['fallback_active'] is False, 'the run ended under control'


def test_plant_killed_the_controller_notices_and_exits_cleanly(tmp_path):
    rig = Rig(tmp_path, {'road': ROAD, 'plant': {'damper_mode': 'force'}}).start()
    road, plant, ctrl = rig['road'], rig['plant'], rig['controller']
    with TopicProbe({DAMPER_COMMAND: JointState}) as probe:
        assert probe.wait_for(lambda: len(probe.messages[DAMPER_COMMAND]) > 1000, 60.0), plant.log_text()
    plant.send(signal.SIGKILL)
    assert plant.wait(10.0) == -signal.SIGKILL
    assert ctrl.wait(30.0) == 0, ctrl.log_text()[-2000:]
    assert 'no plant on /plant/state' in ctrl.log_text()
    assert road.wait(20.0) == 0, road.log_text()[-2000:]
    ctrl.stop()
    road.stop()


def test_two_controllers_at_once_are_reported_not_mixed(tmp_path):
    """A second controller on /damper/command: the plant uses one answer per state, reports a
    second publisher (diagnostics ERROR, its closing line) and exits 4 at the end of its run.

    The two run different delays (10 and 20 ms), so their answers to a state differ: the
    force the plant applied at each step must be exactly one of them.
    """
    with TopicProbe({DIAGNOSTICS: DiagnosticArray, PLANT_STATE: JointState, PLANT_SIGNALS: JointState,
                     DAMPER_COMMAND: JointState}) as probe:
        # each answers once the plant and the probe are matched: the probe sees every answer
        first = controller(tmp_path, 'controller-1', tau_s=0.01, command_readers=2)
        second = controller(tmp_path, 'controller-2', tau_s=0.02, command_readers=2)
        rig = Rig(tmp_path, {'road': ROAD, 'plant': {'damper_mode': 'force', 'duration_s': 8.0}},
                  extra_readers={PLANT_STATE: 3, PLANT_SIGNALS: 1}, only=('road', 'plant')).start()
        plant = rig['plant']

        def reported():
            return any(status.level == DiagnosticStatus.ERROR and status.message == 'second publisher on '
                       '/damper/command' and {kv.key: kv.value for kv in status.values}['command_publishers'] == '2'
                       for array in probe.messages[DIAGNOSTICS] for status in array.status)
        assert probe.wait_for(reported, 60.0), plant.log_text()[-2000:]
        assert wait_all([plant], timeout_s=120.0), plant.log_text()[-2000:]
        assert plant.stop() == EXIT_SECOND_PUBLISHER, plant.log_text()[-2000:]
        assert probe.wait_for(lambda: len(probe.messages[PLANT_STATE]) >= 8001
                              and len(probe.messages[PLANT_SIGNALS]) >= 8000, 10.0), 'states missing'
    summary = plant_summary(plant.log_text())
    assert summary['steps'] == 8000 and summary['command_timeouts'] == 0
    assert summary['second_publishers'] == ['/damper/command'] and summary['status'] == EXIT_SECOND_PUBLISHER
    assert summary['stale_commands'] > 0, 'the second answer to each state is counted, not applied'
    answers = {}
    for m in probe.messages[DAMPER_COMMAND]:
        answers.setdefault(stamp_to_ns(m.header.stamp), set()).add(m.effort[0])
    force = SIGNAL_NAMES.index('damper_force')
    applied = [(stamp_to_ns(m.header.stamp), m.position[force]) for m in probe.messages[PLANT_SIGNALS]]
    assert all(f in answers.get(stamp, ()) for stamp, f in applied), 'a force that neither controller sent'
    differing = sum(1 for stamp, _ in applied if len(answers.get(stamp, ())) == 2)
    # A controller that falls behind answers only the newest state, so not every step has
    # both answers; where it has, a mixed (e.g. averaged) force would fail the check above.
    assert differing > 1000, f'the two controllers answered differently at only {differing} of 8000 steps'
    first.stop()
    second.stop()
    rig.stop()


def test_plant_stopped_while_waiting_for_a_command_says_so(tmp_path):
    """Ctrl-C of a whole rig can reach the plant while it waits for the command that a
    controller stopped by the same Ctrl-C will never send: a clean stop, reported as one."""
    with TopicProbe({PLANT_STATE: JointState}) as probe:
        probe.publisher(JointState, DAMPER_COMMAND)      # a controller that never answers
        rig = Rig(tmp_path, {'road': ROAD, 'plant': {'damper_mode': 'force', 'command_timeout_s': 60.0}},
                  readers=probe.messages, only=('road', 'plant')).start()
        plant = rig['plant']
        assert probe.wait_for(lambda: len(probe.messages[PLANT_STATE]) >= 1, 60.0), plant.log_text()
        rig.assert_clean_stop()
    summary = plant_summary(plant.log_text())
    assert summary['end_reason'] == 'stopped by SIGINT' and summary['steps'] == 0, summary


def test_plant_stopped_during_start_up_exits_cleanly(tmp_path):
    """A Ctrl-C before the road and the controller have come is a stop, not a failure."""
    plant = NodeProcess('skyhook_plant', 'plant_node', tmp_path / 'plant.log', {'damper_mode': 'force'})
    deadline = time.monotonic() + 60.0
    while 'plant ready' not in plant.log_text() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert plant.stop() == 0, plant.log_text()[-2000:]
    summary = plant_summary(plant.log_text())
    assert summary['end_reason'] == 'stopped by SIGINT during start-up' and summary['steps'] == 0, summary


def test_a_silent_controller_with_on_command_timeout_stop_ends_the_plant_with_exit_3(tmp_path):
    """The strict alternative to the fail-safe damper: no command within command_timeout_s is a failure."""
    with TopicProbe({PLANT_STATE: JointState}) as probe:
        probe.publisher(JointState, DAMPER_COMMAND)      # a controller that never answers
        rig = Rig(tmp_path, {'road': ROAD, 'plant': {'damper_mode': 'force', 'first_command_timeout_s': 0.5,
                                                     'on_command_timeout': 'stop'}},
                  readers=probe.messages, only=('road', 'plant')).start()
        plant = rig['plant']
        assert plant.wait(60.0) == 3, plant.log_text()[-2000:]
        assert rig['road'].stop() == 0, rig.tail()
    errors = [line for line in plant.log_text().splitlines() if 'ERROR' in line or line.startswith('error:')]
    assert errors and any('first_command_timeout_s = 0.5' in line for line in errors), plant.log_text()[-2000:]
    assert len(probe.messages[PLANT_STATE]) >= 1
