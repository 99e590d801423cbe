"""Lockstep determinism, floods of bad input and a second clock: the plant stays exact."""

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.duration import Duration
from rig_fixture import Rig
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from topic_probe import TopicProbe, last_status

from skyhook_common.errors import EXIT_SECOND_PUBLISHER
from skyhook_common.stamps import set_stamp
from skyhook_common.topics import CLOCK, DIAGNOSTICS, PLANT_SIGNALS, PLANT_STATE, ROAD_PROFILE

pytestmark = pytest.mark.integration

ROAD = {'profile': 'stepped_sine', 'stepped_sine.freqs_hz': [1.3, 10.6], 'stepped_sine.dwell_s': [1.5]}
STEPS = 3000


def run_rig(tmp_path, tag, during=None, state_subscribers=1, read_road=False, plant_exit=0):
    """Road + passive plant in lockstep; `during(probe)` runs once the nodes are started.

    The plant waits for `state_subscribers` subscribers of /plant/state before step 0, so a
    `during` that adds the last one decides when the run starts. With `read_road` the probe
    reads /road/profile from the road's first sample; `plant_exit`: the plant's exit code.
    """
    topics = {PLANT_STATE: JointState, PLANT_SIGNALS: JointState, DIAGNOSTICS: DiagnosticArray}
    with TopicProbe({**topics, **({ROAD_PROFILE: JointState} if read_road else {})}) as probe:
        rig = Rig(tmp_path / tag, {'road': ROAD, 'plant': {'damper_mode': 'passive', 'duration_s': STEPS * 1e-3}},
                  extra_readers={PLANT_STATE: state_subscribers, PLANT_SIGNALS: 1,
                                 **({ROAD_PROFILE: 1} if read_road else {})}).start()
        if during is not None:
            during(probe)
        assert rig.wait_for_plant() == plant_exit, rig.tail()
        assert rig.stop() == {'plant': plant_exit, 'road': 0}, rig.tail()
        assert probe.wait_for(lambda: len(probe.messages[PLANT_STATE]) >= STEPS + 1, 10.0), 'states missing'
        states = np.array([[*m.position, *m.velocity] for m in probe.messages[PLANT_STATE]])
        signals = np.array([m.position for m in probe.messages[PLANT_SIGNALS]])
        return states, signals, probe.messages


@pytest.fixture(scope='module')
def clean_run(tmp_path_factory):
    return run_rig(tmp_path_factory.mktemp('clean'), 'clean')


def test_two_lockstep_runs_are_bit_identical(clean_run, tmp_path):
    states, signals, _ = run_rig(tmp_path, 'again')
    assert states.shape == (STEPS + 1, 4)
    assert np.array_equal(states, clean_run[0]) and np.array_equal(signals, clean_run[1])


# A subscription holds at most 5,000 samples not yet taken (Fast DDS's default max_samples;
# the keep-last depth of 100,000 does not raise it), the rest of a backlog stays with the
# publisher until the subscriber takes. The flood and the road's 501-sample preview fit, so
# the whole flood is in the plant before its first step.
FLOOD = 4000


def test_a_flood_of_bad_road_messages_is_rejected_and_changes_nothing(clean_run, tmp_path):
    """The flood comes from a second publisher once the road has begun: the plant also reports
    that (skyhook_common.publishers; a flood before the road's first sample would look like a
    road that was restarted) and exits 4 at the end of its run."""
    def flood(probe):
        pub = probe.publisher(JointState, ROAD_PROFILE)
        # the probe's own /road/profile reader is one of them: the plant's is the second
        assert probe.wait_for(lambda: pub.get_subscription_count() >= 2, 30.0), 'the plant subscribes to the road'
        assert probe.wait_for(lambda: probe.messages.raw[ROAD_PROFILE], 30.0), 'the road has begun'
        for i in range(FLOOD):
            msg = JointState(name=['road'], position=[float('nan')], velocity=[0.0])
            set_stamp(msg.header.stamp, i)
            pub.publish(msg)
        # publish() returns before the plant has the messages (a loaded machine once delivered
        # 2,120 of 10,000 before the run was over): wait for the plant's acknowledgement.
        assert pub.wait_for_all_acked(Duration(seconds=60.0)), 'the plant received the whole flood'
        # The flood is in: a second state subscriber lets the plant start stepping.
        probe.node.create_subscription(JointState, PLANT_STATE, lambda _msg: None, 10)
    states, signals, messages = run_rig(tmp_path, 'flood', flood, state_subscribers=2, read_road=True,
                                        plant_exit=EXIT_SECOND_PUBLISHER)
    assert np.array_equal(states, clean_run[0]) and np.array_equal(signals, clean_run[1])
    status, values = last_status(messages[DIAGNOSTICS])
    assert status.message == 'second publisher on /road/profile' and values['second_publishers'] == '/road/profile'
    assert values['rejected /road/profile not_finite:position'] == str(FLOOD)
    assert values['road_spacing_changes'] == '0', 'no genuine road sample was pushed out by the flood'


def test_a_second_clock_is_reported(tmp_path):
    long_road = dict(ROAD, **{'stepped_sine.dwell_s': [10.0]})
    with TopicProbe({PLANT_STATE: JointState, DIAGNOSTICS: DiagnosticArray}) as probe:
        pub = probe.publisher(Clock, CLOCK)
        rig = Rig(tmp_path, {'road': long_road, 'plant': {'damper_mode': 'passive'}}, readers=[PLANT_STATE]).start()
        seen = probe.wait_for(lambda: any(s.message.endswith('two sim clocks') for a in probe.messages[DIAGNOSTICS]
                                          for s in a.status), 60.0)
        pub.publish(Clock())
        rig.stop()
    assert seen, 'plant diagnostics never reported the second /clock publisher'
