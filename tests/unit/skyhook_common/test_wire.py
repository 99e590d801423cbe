"""Serialized rig messages read and written without message objects, against rclpy's serializer."""

import math
import struct

import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from skyhook_common.stamps import set_stamp, stamp_to_ns
from skyhook_common.topics import COMMAND_JOINTS, SIGNAL_NAMES, STATE_JOINTS
from skyhook_common.wire import ClockWire, JointStateWire, joint_state_layout, joint_state_template

STATE = joint_state_template(JointState, STATE_JOINTS, ('position', 'velocity'), (2, 2), serialize_message)
COMMAND = joint_state_template(JointState, COMMAND_JOINTS, ('effort', 'velocity'), (1, 1), serialize_message)
SIGNALS = joint_state_template(JointState, SIGNAL_NAMES, ('position',), (len(SIGNAL_NAMES),), serialize_message)


def state(stamp_ns=1_234_567_890_123, names=('wheel', 'body'), position=(0.1, -0.2), velocity=(1e-300, -3.5),
          frame_id='', effort=()):
    msg = JointState(name=list(names), position=list(position), velocity=list(velocity), effort=list(effort))
    set_stamp(msg.header.stamp, stamp_ns)
    msg.header.frame_id = frame_id
    return msg


def bits(values):
    return [struct.pack('<d', v) for v in values]


@pytest.mark.parametrize('stamp_ns', [0, 1, 999_999_999, 10**9, 7 * 10**12 + 3])
def test_canonical_states_parse_to_the_same_floats(stamp_ns):
    for values in [((0.1, -0.2), (0.3, 4e-17)), ((math.pi, -0.0), (1e300, -1e-310)), ((math.nan, 1.0), (math.inf, 0))]:
        msg = state(stamp_ns, position=values[0], velocity=values[1])
        parsed = STATE.parse(serialize_message(msg))
        assert parsed[0] == stamp_ns
        assert bits(parsed[1:]) == bits((*msg.position, *msg.velocity))


@pytest.mark.parametrize('msg', [
    state(names=('body', 'wheel')), state(names=('wheel',)), state(names=('wheel', 'body', 'x')),
    state(names=('wheels', 'body')), state(position=(0.1,)), state(velocity=(0.1, 0.2, 0.3)),
    state(frame_id='base'), state(names=('whee', 'body')), state(effort=(1.0, 2.0)),
])
def test_anything_else_goes_to_the_checked_path(msg):
    assert STATE.parse(serialize_message(msg)) is None


def test_short_or_big_endian_input_is_refused():
    raw = serialize_message(state())
    assert STATE.parse(raw[:60]) is None and STATE.parse(b'\x00\x00' + raw[2:]) is None


@pytest.mark.parametrize('wire, names, fields, counts', [
    (COMMAND, COMMAND_JOINTS, ('effort', 'velocity'), (1, 1)),
    (STATE, STATE_JOINTS, ('position', 'velocity'), (2, 2)),
    (SIGNALS, SIGNAL_NAMES, ('position',), (len(SIGNAL_NAMES),)),
])
def test_encoded_messages_are_what_rclpy_serializes(wire, names, fields, counts):
    for stamp_ns, scale in [(0, 0.0), (10**9 + 5, -123.456), (3 * 10**12, 1e-320)]:
        values = [scale * (i + 1) for i in range(sum(counts))]
        raw = wire.encode(stamp_ns, *values)
        msg = deserialize_message(raw, JointState)
        assert stamp_to_ns(msg.header.stamp) == stamp_ns and tuple(msg.name) == tuple(names)
        got = [v for field in fields for v in getattr(msg, field)]
        assert bits(got) == bits(values)
        size, padding, _ = joint_state_layout(names, dict(zip(fields, counts)))
        reference = serialize_message(msg)
        assert len(raw) == size and 0 <= len(reference) - size <= 8, 'no tail padding on the wire'
        assert wire.parse(reference) == (stamp_ns, *values), 'tail padding is accepted'
        assert [i for i in range(size) if raw[i] != reference[i] and not any(lo <= i < hi for lo, hi in padding)] \
            == [], 'byte for byte what the ordinary serializer writes, but for the padding'
        assert wire.parse(raw) == (stamp_ns, *values)


def test_clock_and_bad_templates():
    clock = ClockWire(serialize_message(Clock()))
    msg = deserialize_message(clock.encode(12 * 10**9 + 34), Clock)
    assert stamp_to_ns(msg.clock) == 12 * 10**9 + 34
    with pytest.raises(ValueError):
        JointStateWire(serialize_message(JointState(name=['a'], position=[1.0])), ['a'], ('position',), (1,))


def test_padding_bytes_do_not_matter():
    raw = bytearray(serialize_message(state()))
    _, padding, _ = joint_state_layout(STATE_JOINTS, {'position': 2, 'velocity': 2})
    assert padding, 'this layout has padding'
    for lo, hi in padding:
        raw[lo:hi] = b'\xab' * (hi - lo)
    assert STATE.parse(bytes(raw)) is not None


def test_strict_readers_decode_what_the_nodes_publish():
    """rosbags checks the CDR size exactly (as bag tools do): no tail padding allowed."""
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    msg = store.deserialize_cdr(STATE.encode(5 * 10**9 + 7, 0.1, 0.2, 0.3, 0.4), 'sensor_msgs/msg/JointState')
    assert list(msg.name) == ['wheel', 'body'] and list(msg.velocity) == [0.3, 0.4]
    assert msg.header.stamp.sec == 5 and msg.header.stamp.nanosec == 7
