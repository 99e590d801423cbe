"""Low-overhead rclpy I/O of the rig's nodes, and the one module that uses rclpy's private API.

The rig's loop costs one plant-controller round trip per control step, so the nodes
take messages straight from their subscriptions and block on a wait set instead of
going through an executor (about 1.5x the round-trip rate of `spin_once` here).
"""

from __future__ import annotations

import math
import time
import warnings

from rclpy import _rclpy_pybind11 as _rclpy
from rclpy.exceptions import InvalidHandle
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

from skyhook_common.errors import EXIT_SECOND_PUBLISHER
from skyhook_common.messages import joint_state_problem
from skyhook_common.publishers import PublisherRuns
from skyhook_common.stamps import stamp_to_ns
from skyhook_common.topics import JOINT_STATE_LAYOUTS, RIG_QOS_DEPTH
from skyhook_common.wire import JointStateWire, joint_state_template


def rig_qos(depth: int = RIG_QOS_DEPTH) -> QoSProfile:
    """QoS of every rig data topic: reliable, volatile, keep-last `depth`."""
    return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE,
                      history=HistoryPolicy.KEEP_LAST, durability=DurabilityPolicy.VOLATILE)


def topic_wire(topic: str) -> JointStateWire:
    """Byte template of `topic`'s canonical JointState layout (topics.JOINT_STATE_LAYOUTS)."""
    names, fields, counts = JOINT_STATE_LAYOUTS[topic]
    return joint_state_template(JointState, names, fields, counts, serialize_message)


class PublisherCheck:
    """The second-publisher rule (skyhook_common.publishers) on a node's rig subscriptions.

    `watch(subscription)` before a DirectReader is built on it with this check; the reader
    then offers each taken message's publication sequence number. The first message that
    shows a second publisher on a topic is one error line naming the (resolved) topic;
    the node reports `topics` in its diagnostics and closing line and exits with
    `exit_code(...)` at the end of its run (it does not stop early).
    """

    def __init__(self, node):
        self._logger = node.get_logger()
        self.runs: dict = {}            # subscription -> PublisherRuns
        self.topics: list[str] = []     # resolved names where a second publisher was seen, in order

    def watch(self, *subscriptions) -> None:
        for subscription in subscriptions:
            self.runs[subscription] = PublisherRuns()

    def shown(self, topic: str, number: int) -> None:
        """A second publisher seen on `topic` for the first time (message number `number`)."""
        self.topics.append(topic)
        self._logger.error(f'second publisher on {topic}: the messages of two publishers interleave (publication '
                           f'sequence number {number} continues a run other than the last message\'s); the node '
                           f'exits with code {EXIT_SECOND_PUBLISHER} at the end of its run')

    @property
    def message(self) -> str:
        """'second publisher on <topics>' (a diagnostics message), or '' if none was seen."""
        return f'second publisher on {", ".join(self.topics)}' if self.topics else ''

    @property
    def status_value(self) -> str:
        """The topics with a second publisher, space-separated, or 'none' (a diagnostics value)."""
        return ' '.join(self.topics) or 'none'

    def closing_note(self, status: int) -> str:
        """'; second publisher on <topics> (exit <status>)' for the node's closing line, or ''."""
        return f'; {self.message} (exit {status})' if self.topics else ''

    def exit_code(self, status: int) -> int:
        """The node's exit code: its run's, else EXIT_SECOND_PUBLISHER if a second publisher was seen."""
        return status or (EXIT_SECOND_PUBLISHER if self.topics else 0)


class DirectReader:
    """Takes messages from a set of subscriptions without an executor.

    Subscriptions are created with a no-op callback and must not also be spun by an
    executor. `take(sub)` returns the next message or None; `wait(timeout_s)` blocks
    until one of the subscriptions (or the node's guard condition) is ready. With a
    PublisherCheck, the messages of the subscriptions it watches are checked for a
    second publisher (one comparison per message while there is one publisher).
    """

    def __init__(self, node, subscriptions, publishers: PublisherCheck | None = None):
        self._subscriptions = list(subscriptions)
        self._wait_set = _rclpy.WaitSet(len(self._subscriptions), 0, 0, 0, 0, 0, node.context.handle)
        self._publishers = publishers
        self._runs = publishers.runs if publishers is not None else {}

    @property
    def size(self) -> int:
        """How many subscriptions the reader waits on."""
        return len(self._subscriptions)

    def take(self, subscription):
        """Next message of `subscription`, or None if it has none waiting."""
        with subscription.handle:
            taken = subscription.handle.take_message(subscription.msg_type, subscription.raw)
        if taken is None:
            return None
        runs = self._runs.get(subscription)
        if runs is not None:
            number = taken[1]['publication_sequence_number']
            if number == runs.expected:
                runs.expected = number + 1
            elif runs.see(number):
                self._publishers.shown(subscription.topic_name, number)
        return taken[0]

    def wait(self, timeout_s: float | None) -> None:
        """Block until a subscription has data or timeout_s passes (None: forever)."""
        self._wait_set.clear_entities()
        for sub in self._subscriptions:
            self._wait_set.add_subscription(sub.handle)
        self._wait_set.wait(-1 if timeout_s is None else max(0, int(timeout_s * 1e9)))


def drop_time_source_subscription(node) -> None:
    """Remove the /clock subscription rclpy makes for use_sim_time; for nodes that never spin.

    The rig's nodes run their own wait-set loops and take their time base from the
    message stamps (or, the road and the recorder, from their own /clock subscription),
    so rclpy's subscription would never be read: it would only cost one more delivery of
    every /clock message, inside the plant's loop step. use_sim_time keeps its meaning for
    the node's parameters and for tools that read it.
    """
    time_source = node._time_source
    if time_source._clock_sub is not None:
        node.destroy_subscription(time_source._clock_sub)
        time_source._clock_sub = None


def given_parameters(node) -> dict:
    """{name: value} of the parameter overrides rcl matched to `node` (files and `-p`), declared or not."""
    return {name: parameter.value for name, parameter in node._parameter_overrides.items()}


def decode_joint_state(wire, raw: bytes):
    """(values, problem) of a serialized JointState carrying `wire`'s fields for its names.

    values is (stamp_ns, *values in the wire's slot order); problem is None, or why the
    message is unusable ('undecodable', 'wrong_names', 'wrong_length:<field>',
    'not_finite:<field>'), values then holding at least the stamp when it could be read.
    The canonical layout is read straight from the bytes; anything else is deserialized
    and checked field by field, so no message is rejected for its layout alone.
    """
    values = wire.parse(raw)
    if values is None:
        try:
            msg = deserialize_message(raw, JointState)
        except Exception:   # noqa: BLE001 - any undecodable payload is one rejection
            return (-1,), 'undecodable'
        stamp_ns = stamp_to_ns(msg.header.stamp)
        problem = joint_state_problem(msg, wire.names, wire.fields)
        if problem is not None:
            return (stamp_ns,), problem
        return (stamp_ns, *[v for field in wire.fields for v in getattr(msg, field)]), None
    i = 1
    for field, count in zip(wire.fields, wire.counts):
        for value in values[i:i + count]:
            if not math.isfinite(value):
                return values, f'not_finite:{field}'
        i += count
    return values, None


def ignore(_msg) -> None:
    """Callback for subscriptions read through DirectReader."""


class ServiceResponder:
    """Answers a node's pending service requests (its parameter services) without an executor.

    The rig's nodes block on wait sets instead of spinning, so nothing would answer
    `ros2 param get` or the analysis node's parameter queries. `poll()` is cheap enough to
    call every step: it serves at most every `interval_s` of wall time.
    """

    def __init__(self, node, interval_s: float = 0.05):
        self._node = node
        self._interval_s = interval_s
        self._next_s = 0.0
        self.undelivered = 0    # responses to a client whose response reader had not matched yet

    def poll(self) -> int:
        """Serve what is pending if `interval_s` has passed; returns the requests answered."""
        now = time.monotonic()
        if now < self._next_s:
            return 0
        self._next_s = now + self._interval_s
        return self.serve()

    def serve(self) -> int:
        """Answer every pending request of every service of the node now."""
        answered = 0
        for service in list(self._node.services):
            while True:
                try:
                    with service.handle:
                        request, header = service.handle.service_take_request(service.srv_type.Request)
                except (InvalidHandle, TypeError):
                    break
                if header is None:
                    break
                response = service.callback(request, service.srv_type.Response())
                # A client that asks at once after discovering the service may not be matched
                # for the reply yet: rclpy then warns "failed to send response (timeout)" on the
                # node's terminal. The analysis node, the usual asker, has the values from their
                # re-announcement on /parameter_events either way (ParameterAnnouncer), so the
                # lost reply is counted here instead of warned about.
                with warnings.catch_warnings(record=True) as caught:
                    warnings.simplefilter('always', RuntimeWarning)
                    service.send_response(response, header)
                for warning in caught:
                    if 'failed to send response' in str(warning.message):
                        self.undelivered += 1
                    else:
                        warnings.warn_explicit(warning.message, warning.category, warning.filename, warning.lineno)
                answered += 1
        return answered
