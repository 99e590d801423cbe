"""skyhook_common.ros, the one user of rclpy's private API, pinned against the installed rclpy.

If an rclpy update changes what these rely on (the wait set, raw takes on the
subscription handle, the service handles, the time source's /clock subscription), these
tests say so before the rig's loop breaks.
"""

from __future__ import annotations

import time

import pytest
import rclpy
from rcl_interfaces.srv import GetParameters
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from skyhook_common import topics
from skyhook_common.errors import EXIT_SECOND_PUBLISHER
from skyhook_common.ros import (
    DirectReader,
    PublisherCheck,
    ServiceResponder,
    decode_joint_state,
    drop_time_source_subscription,
    ignore,
    rig_qos,
    topic_wire,
)
from skyhook_common.stamps import set_stamp

pytestmark = pytest.mark.integration


@pytest.fixture
def context():
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.shutdown(context=ctx)


def test_the_time_source_subscription_is_dropped(context):
    node = rclpy.create_node('adapter_clock', context=context,
                             parameter_overrides=[Parameter('use_sim_time', value=True)])
    clock_subs = [s for s in node.subscriptions if s.topic_name == topics.CLOCK]
    assert len(clock_subs) == 1, 'rclpy subscribes /clock for use_sim_time'
    drop_time_source_subscription(node)
    assert [s for s in node.subscriptions if s.topic_name == topics.CLOCK] == []
    drop_time_source_subscription(node)          # a second call finds nothing to drop
    node.destroy_node()


def test_direct_reader_waits_for_and_takes_raw_and_typed_messages(context):
    node = rclpy.create_node('adapter_reader', context=context)
    pub = node.create_publisher(JointState, topics.PLANT_STATE, rig_qos())
    raw_sub = node.create_subscription(JointState, topics.PLANT_STATE, ignore, rig_qos(), raw=True)
    typed_sub = node.create_subscription(JointState, topics.PLANT_STATE, ignore, rig_qos())
    reader = DirectReader(node, [raw_sub, typed_sub])
    assert reader.size == 2 and reader.take(raw_sub) is None
    deadline = time.monotonic() + 10.0
    while pub.get_subscription_count() < 2 and time.monotonic() < deadline:
        time.sleep(0.01)
    msg = JointState(name=['wheel', 'body'], position=[0.1, 0.2], velocity=[0.3, 0.4])
    set_stamp(msg.header.stamp, 7_000_001)
    pub.publish(msg)
    raw = typed = None
    while (raw is None or typed is None) and time.monotonic() < deadline:
        reader.wait(0.5)
        raw = raw if raw is not None else reader.take(raw_sub)
        typed = typed if typed is not None else reader.take(typed_sub)
    assert isinstance(raw, bytes) and typed.position.tolist() == [0.1, 0.2]
    assert decode_joint_state(topic_wire(topics.PLANT_STATE), raw) == ((7_000_001, 0.1, 0.2, 0.3, 0.4), None)
    assert reader.take(raw_sub) is None and reader.take(typed_sub) is None
    node.destroy_node()


class Lines:
    """A logger that keeps the error lines."""

    def __init__(self):
        self.errors = []

    def error(self, text):
        self.errors.append(text)


def test_sequence_numbers_restart_with_a_new_publisher_and_interleave_with_a_second(context):
    """What the second-publisher check relies on (skyhook_common.publishers): Fast DDS numbers each
    writer's messages 1, 2, ...; a restarted writer begins at 1 again, and is no second publisher;
    two writers at once interleave, and the check says so once, naming the resolved topic."""
    reader_node = rclpy.create_node('adapter_runs', namespace='/rig9', context=context)
    lines = Lines()
    reader_node.get_logger = lambda: lines
    name = topics.relative(topics.PLANT_STATE)
    watched = reader_node.create_subscription(JointState, name, ignore, rig_qos(), raw=True)
    plain = reader_node.create_subscription(JointState, name, ignore, rig_qos(), raw=True)   # the numbers
    check = PublisherCheck(reader_node)
    check.watch(watched)
    reader = DirectReader(reader_node, [watched, plain], check)
    numbers = []

    def send(pub, count):
        deadline = time.monotonic() + 10.0
        while pub.get_subscription_count() < 2 and time.monotonic() < deadline:
            time.sleep(0.01)
        for _ in range(count):
            pub.publish(JointState())
        taken = [0, 0]
        while taken != [count, count] and time.monotonic() < deadline:
            reader.wait(0.1)
            while reader.take(watched) is not None:
                taken[0] += 1
            while True:
                with plain.handle:
                    message = plain.handle.take_message(plain.msg_type, plain.raw)
                if message is None:
                    break
                numbers.append(message[1]['publication_sequence_number'])
                taken[1] += 1
        assert taken == [count, count]

    writers = [rclpy.create_node(f'adapter_writer{i}', namespace='/rig9', context=context) for i in range(3)]
    first = writers[0].create_publisher(JointState, name, rig_qos())
    send(first, 5)
    writers[0].destroy_publisher(first)
    restarted = writers[1].create_publisher(JointState, name, rig_qos())
    send(restarted, 8)
    assert numbers == [1, 2, 3, 4, 5, *range(1, 9)] and check.topics == [] and check.exit_code(0) == 0
    second = writers[2].create_publisher(JointState, name, rig_qos())
    send(second, 1)
    send(restarted, 2)
    assert numbers[-3:] == [1, 9, 10]
    assert check.topics == ['/rig9/plant/state'] and check.exit_code(0) == EXIT_SECOND_PUBLISHER
    assert len(lines.errors) == 1 and lines.errors[0].startswith('second publisher on /rig9/plant/state: ')
    for node in [*writers, reader_node]:
        node.destroy_node()


def test_service_responder_answers_parameter_requests_without_an_executor(context):
    server = rclpy.create_node('adapter_server', context=context,
                               parameter_overrides=[Parameter('tau_s', value=0.02)])
    server.declare_parameter('tau_s', 0.01)
    client_node = rclpy.create_node('adapter_client', context=context)
    client = client_node.create_client(GetParameters, '/adapter_server/get_parameters')
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(client_node)
    responder = ServiceResponder(server, interval_s=0.0)
    deadline = time.monotonic() + 20.0
    while not client.service_is_ready() and time.monotonic() < deadline:
        time.sleep(0.05)
    future = client.call_async(GetParameters.Request(names=['tau_s']))
    answered = 0
    while not future.done() and time.monotonic() < deadline:
        answered += responder.poll()
        executor.spin_once(timeout_sec=0.05)
    assert future.done() and answered >= 1
    assert future.result().values[0].double_value == 0.02
    executor.shutdown()
    client_node.destroy_node()
    server.destroy_node()
