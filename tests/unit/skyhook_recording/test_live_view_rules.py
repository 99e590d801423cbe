"""The live view's rules: decimation, channels (CDR with the full ros2msg schema), joining a running rig."""

from __future__ import annotations

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.serialization import serialize_message

from skyhook_common import topics
from skyhook_common.errors import ParameterError
from skyhook_recording import message_type
from skyhook_recording.config import RIG_TOPIC_TYPES
from skyhook_recording.live_view import PER_STEP_TOPICS, Decimator, channel_specs, rig_running
from skyhook_recording.parameters import LIVE_VIEW


def kept(decimator: Decimator, topic: str, sequences) -> list[int]:
    return [s for s in sequences if decimator.keep(topic, s)]


def test_every_nth_message_of_the_per_step_topics_by_the_publishers_sequence_number():
    decimator = Decimator(10)
    for topic in PER_STEP_TOPICS:
        assert kept(decimator, topic, range(1, 32)) == [1, 11, 21, 31], topic
    # a message the middleware dropped does not shift the ones shown
    assert kept(decimator, topics.PLANT_STATE, [1, 2, 3, 5, 6, 7, 8, 9, 10, 12, 13, 21]) == [1, 21]


def test_the_other_topics_go_out_whole_and_one_keeps_every_message():
    decimator = Decimator(10)
    others = [t for t in RIG_TOPIC_TYPES if t not in PER_STEP_TOPICS]
    assert topics.DIAGNOSTICS in others and topics.RIG_CONFIGURATION in others
    for topic in others:
        assert kept(decimator, topic, range(1, 13)) == list(range(1, 13)), topic
    assert kept(Decimator(1), topics.PLANT_STATE, range(1, 6)) == [1, 2, 3, 4, 5]


def test_without_sequence_numbers_the_messages_taken_are_counted():
    decimator = Decimator(3)
    assert [decimator.keep(topics.CLOCK, 0) for _ in range(7)] == [True, False, False, True, False, False, True]


@pytest.mark.parametrize('every', [0, -1, 2.5, True])
def test_a_decimation_below_one_is_refused(every):
    with pytest.raises(ValueError):
        Decimator(every)


def test_one_channel_per_rig_topic_with_the_types_full_definition():
    specs = {spec.topic: spec for spec in channel_specs()}
    assert set(specs) == set(RIG_TOPIC_TYPES)
    for topic, msgtype in RIG_TOPIC_TYPES.items():
        spec = specs[topic]
        assert spec.msgtype == msgtype
        assert spec.schema_data.decode() == message_type(msgtype).definition
    joint_state = specs[topics.PLANT_STATE].definition
    assert 'MSG: std_msgs/Header' in joint_state and 'float64[] position' in joint_state


def diagnostics(stamp_ns: int) -> bytes:
    array = DiagnosticArray(status=[DiagnosticStatus(name='skyhook_plant: plant', message='running')])
    array.header.stamp.sec, array.header.stamp.nanosec = divmod(stamp_ns, 10**9)
    return serialize_message(array)


def test_the_rig_counts_as_running_once_a_status_is_stamped_after_t0():
    assert not rig_running(diagnostics(0))          # before step 0 every rig node's sim time is 0
    assert rig_running(diagnostics(255_000_000))    # the plant's first status, from its loop
    assert not rig_running(b'\x00\x01\x00')


def test_the_parameters_port_and_decimation():
    assert LIVE_VIEW.check({}) == {'port': 8765, 'decimate_per_step': 10}
    assert LIVE_VIEW.check({'port': 0})['port'] == 0
    for name, value in (('port', 65536), ('port', -1), ('decimate_per_step', 0), ('decimate_per_step', 1.5)):
        with pytest.raises(ParameterError, match=name):
            LIVE_VIEW.check({name: value})
