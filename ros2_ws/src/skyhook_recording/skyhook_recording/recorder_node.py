"""Recorder node: writes the rig's topics, as serialized messages, into a rosbag2 bag.

Subscribes (raw, no re-encoding) with the rig's QoS, takes messages straight from the
subscriptions through a wait set (no executor), gives each its log time (its header
stamp, /clock its value, an unstamped message the sim time of its receipt:
config.LogClock) and the publisher's send time (publish time) and hands it to
bag.BagWriter. SIGINT/SIGTERM finish the bag (summary + metadata.yaml); a write error
(disk full) stops the recording and leaves the bag marked incomplete.

Convention "wait for recorder": start the recorder first and start the rig once the
recorder is ready: its `ready_file` exists (written after its subscriptions are
created, removed when it stops) and the rig's publishers see its subscriptions
(`get_subscription_count()`); see docs/recording.md.

With `live_view_port` it also serves the rig topics it records to the Foxglove app, as
live_view_node does (live_server.LiveServer: same channels, decimation and log times),
from the messages it takes anyway: no extra reader of the rig's writers.
"""

from __future__ import annotations

import importlib
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from skyhook_common import topics as rig
from skyhook_common.errors import EXIT_BAD_PARAMETER, EXIT_RUNTIME_FAILURE, ParameterError
from skyhook_common.node_support import ProgressReporter, refuse_unknown_parameters, run_node
from skyhook_common.publishers import PublisherRuns
from skyhook_common.ros import DirectReader, PublisherCheck, ServiceResponder, drop_time_source_subscription
from skyhook_common.topics import PLANT_STATE
from skyhook_recording import BagError, BagWriter, OfferedQos, leading_time_ns, message_type
from skyhook_recording.config import (
    IGNORED_TOPICS,
    LATCHED_TOPICS,
    RIG_TOPIC_TYPES,
    LogClock,
    Received,
    RecorderConfig,
    SequenceGaps,
    time_rule,
)
from skyhook_recording.parameters import RECORDER as PARAMETERS

if TYPE_CHECKING:
    from skyhook_recording.live_server import LiveServer

TAKE_BATCH = 2000          # messages taken from one subscription per round (bounds memory)
WAIT_TIMEOUT_S = 0.1       # how often the loop checks for a stop request
BATCH_PERIOD_S = 0.02      # after a round, let messages gather this long: ~50 wake-ups/s, not one per message
GRAPH_POLL_S = 1.0
STATUS_PERIOD_S = 5.0
LOG_TIME_NOTE = {True: 'header stamps, sim time', False: 'wall time of receipt'}


class RecorderError(Exception):
    """The recorder cannot start or continue (the message says which topic/file and why)."""


def message_class(msgtype: str):
    """The Python class of 'pkg/msg/Type'.

    Raises:
        RecorderError: the package or type is not importable.
    """
    pkg, _, name = msgtype.partition('/msg/')
    try:
        return getattr(importlib.import_module(f'{pkg}.msg'), name)
    except (ImportError, AttributeError):
        raise RecorderError(f'message type {msgtype} has no Python module ({pkg}.msg.{name}); '
                            f'is its package installed and sourced?') from None


#: topics whose writers keep the last RIG_QOS_DEPTH messages (the topic contract): the bag says so
KEEP_LAST_RIG_DEPTH = (*rig.JOINT_STATE_LAYOUTS, rig.CLOCK)


def offered_qos(profile, topic: str = '') -> OfferedQos:
    """rclpy QoSProfile (as the graph reports a publisher's) -> bag OfferedQos.

    Discovery does not carry a writer's history (it reports 'unknown', depth 0); on the
    rig's per-step topics the history is the contract's, keep-last RIG_QOS_DEPTH, and the
    bag records that, so a player that takes the offer publishes with a burst's depth.
    """
    history, depth = profile.history.name.lower(), int(profile.depth)
    if topic in KEEP_LAST_RIG_DEPTH and history == 'unknown':
        history, depth = 'keep_last', rig.RIG_QOS_DEPTH
    return OfferedQos(history=history, depth=depth,
                      reliability=profile.reliability.name.lower(),
                      durability=profile.durability.name.lower(),
                      deadline_ns=profile.deadline.nanoseconds, lifespan_ns=profile.lifespan.nanoseconds,
                      liveliness=profile.liveliness.name.lower(),
                      liveliness_lease_duration_ns=profile.liveliness_lease_duration.nanoseconds,
                      avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions))


class _Topic:
    def __init__(self, name: str, msgtype: str, subscription):
        self.name = name                               # as configured (a rig topic: its rig name)
        self.bag_name = subscription.topic_name        # as resolved (namespace, remaps): the bag's name
        self.msgtype = msgtype
        self.subscription = subscription
        self.bag_id: int | None = None
        self.single_publisher = True
        self.time_rule = time_rule(name, msgtype)
        # the per-step topics have one publisher each (a restarted one aside): a second is reported
        self.runs = PublisherRuns() if name in rig.JOINT_STATE_LAYOUTS else None


class Recorder(Node):
    """Records serialized messages of the chosen topics into one bag."""

    def __init__(self, stop):
        super().__init__('recorder')
        drop_time_source_subscription(self)
        self._stop = stop
        p = PARAMETERS.declare(self)
        refuse_unknown_parameters(self)
        self.config = RecorderConfig.from_specs(
            p['output'], [s for s in p['topics'] if s], chunk_size_bytes=p['chunk_size_bytes'],
            compression=p['compression'], qos_depth=p['qos_depth'], discover=p['discover'],
            ready_file=p['ready_file'], ready_topics=tuple(t for t in p['ready_topics'] if t))
        if self.config.ready_file:   # a stale file from an earlier run must not announce this one
            Path(self.config.ready_file).unlink(missing_ok=True)
        self.qos = QoSProfile(depth=self.config.qos_depth, reliability=ReliabilityPolicy.RELIABLE,
                              history=HistoryPolicy.KEEP_LAST, durability=DurabilityPolicy.VOLATILE)
        for name, msgtype in self.config.topics:   # unknown types fail before the bag exists
            try:
                message_type(msgtype)
            except BagError as exc:
                raise RecorderError(f'topic {name}: {exc}') from None
            message_class(msgtype)
        self.clock = LogClock(self.get_parameter('use_sim_time').value)
        self.gaps = SequenceGaps()
        self.live = self._live_view(p['live_view_port'], p['live_view_decimate_per_step'])
        try:
            self.writer = BagWriter(self.config.output, chunk_size_bytes=self.config.chunk_size_bytes,
                                    compression=self.config.compression)
            self.writer.open()
        except BaseException:
            if self.live is not None:
                self.live.stop()
            raise
        self.topics: dict[str, _Topic] = {}
        for name, msgtype in self.config.topics:
            self._subscribe(name, msgtype)
        self._last_graph_poll = 0.0
        self.progress = ProgressReporter(self)
        self.newest_state_ns: int | None = None    # the newest /plant/state written (for the plant's back-pressure)
        self._last_status = time.monotonic()
        self._last_status_count = 0
        self.failed: str | None = None
        self.publisher_check = PublisherCheck(self)     # reporting only: each per-step _Topic keeps its runs
        self.get_logger().info(f'recording {len(self.topics)} topics into {self.writer.path} '
                               f'(log time: {LOG_TIME_NOTE[self.clock.use_sim_time]})')
        if self.live is not None:
            self.get_logger().info(f'live view: {self.live.describe()}')
        self._ready = False
        self._check_ready()

    def _live_view(self, port: int, decimate_per_step: int) -> LiveServer | None:
        """The live view's server (port -1: none), serving the recorded rig topics of the rig's types.

        Imported here: a recorder without it does not load the Foxglove SDK (its memory).

        Raises:
            RecorderError: the port cannot be bound (before the bag exists).
        """
        if port < 0:
            return None
        from skyhook_recording.live_server import LiveServer, LiveServerError
        served = {name: msgtype for name, msgtype in self.config.topics if RIG_TOPIC_TYPES.get(name) == msgtype}
        try:
            return LiveServer(port, decimate_per_step, self.clock.use_sim_time, served)
        except LiveServerError as exc:
            raise RecorderError(f'live view: {exc}') from None

    def _check_ready(self) -> None:
        """Write the ready file once every ready_topics topic has a matched publisher."""
        if self._ready or any(self.topics[t].subscription.get_publisher_count() < 1
                              for t in self.config.ready_topics):
            return
        self._ready = True
        if self.config.ready_file:
            Path(self.config.ready_file).write_text('\n'.join(self.topics) + '\n', encoding='utf-8')
        matched = ', '.join(self.topics[t].bag_name for t in self.config.ready_topics)
        self.get_logger().info('ready' + (f' ({matched} matched)' if matched else ''))

    def _unready(self) -> None:
        if self.config.ready_file:
            Path(self.config.ready_file).unlink(missing_ok=True)

    def _subscribe(self, name: str, msgtype: str) -> None:
        qos = self.qos
        if name in LATCHED_TOPICS:
            qos = QoSProfile(depth=self.config.qos_depth, reliability=ReliabilityPolicy.RELIABLE,
                             history=HistoryPolicy.KEEP_LAST, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        # a rig topic relative to the recorder's namespace (its rig's), so the bag holds the resolved names
        sub = self.create_subscription(message_class(msgtype), rig.relative(name), lambda _m: None, qos, raw=True)
        self.topics[name] = _Topic(name, msgtype, sub)

    def run(self) -> int:
        """Record until a stop request; returns the process exit code."""
        reader = None
        try:
            services = ServiceResponder(self)
            while not self._stop:
                services.poll()
                if reader is None or reader.size != len(self.topics):
                    reader = DirectReader(self, [topic.subscription for topic in self.topics.values()])
                reader.wait(WAIT_TIMEOUT_S if self._ready else 0.01)
                self._check_ready()
                taken = self._record_round()
                self.progress.report(self.newest_state_ns)
                self._housekeeping()
                if taken and self._ready:
                    time.sleep(BATCH_PERIOD_S)
            while self._record_round():   # drain what arrived before the stop request
                pass
        except BagError as exc:
            self.failed = str(exc)
            self.get_logger().error(f'recording stopped: {exc}')
            self.writer.abort()
            return EXIT_RUNTIME_FAILURE
        finally:
            self._unready()
            if self.live is not None:
                self.live.stop()
        self._finish()
        return self.publisher_check.exit_code(0)

    def _take(self, topic: _Topic, out: list[Received]) -> None:
        handle = topic.subscription.handle
        msg_type = topic.subscription.msg_type
        name, rule, runs = topic.name, topic.time_rule, topic.runs
        for _ in range(TAKE_BATCH):
            with handle:
                taken = handle.take_message(msg_type, True)
            if taken is None:
                return
            data, info = taken
            sequence = info.get('publication_sequence_number') or 0
            out.append(Received(name, data, info.get('received_timestamp') or time.time_ns(),
                                info.get('source_timestamp') or 0, sequence, rule))
            if runs is not None and runs.offer(sequence):
                self._second_publisher(topic, sequence)

    def _second_publisher(self, topic: _Topic, sequence: int) -> None:
        """Two publishers' messages interleave on a per-step topic (skyhook_common.publishers): said once,
        recorded as they came, counted in the bag, exit 4 at the end; sequence gaps no longer mean loss."""
        self.publisher_check.shown(topic.bag_name, sequence)
        topic.single_publisher = False
        self.gaps.lost.pop(topic.name, None)
        self.gaps.before_first.pop(topic.name, None)

    def _record_round(self) -> int:
        """Take what is waiting (clock last), write it in reception order; returns the count."""
        batch: list[Received] = []
        clock = self.topics.get('/clock')
        for topic in self.topics.values():
            if topic is not clock:
                self._take(topic, batch)
        if clock is not None:
            self._take(clock, batch)
        for name in {m.topic for m in batch}:   # gaps only mean loss with a single publisher
            topic = self.topics[name]
            if topic.single_publisher and topic.subscription.get_publisher_count() > 1:
                topic.single_publisher = False   # for good: drop what interleaving made look lost
                self.gaps.lost.pop(name, None)
                self.gaps.before_first.pop(name, None)
        newest_state = None
        live = self.live
        offer = live.offer if live is not None else None    # it decimates before it touches the server
        for log_time_ns, message in self.clock.order(batch):
            topic = self.topics[message.topic]
            if topic.bag_id is None:
                topic.bag_id = self._add_to_bag(topic)
            self.gaps.see(topic.name, message.sequence, topic.single_publisher)
            self.writer.write(topic.bag_id, log_time_ns, message.data, message.source_ns, message.sequence)
            if offer is not None:
                offer(message.topic, message.data, log_time_ns, message.sequence)
            if message.topic == PLANT_STATE:
                newest_state = message.data
        if live is not None:
            live.tick(self.clock.sim_time_ns)
        if newest_state is not None:     # the progress report needs the round's newest state only
            self._note_state(newest_state)
        return len(batch)

    def _note_state(self, data: bytes) -> None:
        try:
            self.newest_state_ns = leading_time_ns(data)
        except BagError:     # not a state: recorded as it came, no progress
            pass

    def _add_to_bag(self, topic: _Topic) -> int:
        """Register the topic in the bag at its first message, with its publishers' QoS."""
        infos = self.get_publishers_info_by_topic(topic.bag_name)
        profiles = [offered_qos(i.qos_profile, topic.name) for i in infos if i.topic_type == topic.msgtype]
        return self.writer.add_topic(topic.bag_name, message_type(topic.msgtype), profiles)

    def _housekeeping(self) -> None:
        now = time.monotonic()
        if now - self._last_graph_poll >= GRAPH_POLL_S:
            self._last_graph_poll = now
            self._poll_graph()
        if now - self._last_status >= STATUS_PERIOD_S:
            count = self.writer.message_count
            rate = (count - self._last_status_count) / (now - self._last_status)
            self.get_logger().info(f'{count} messages recorded ({rate:.0f}/s), '
                                   f'{self.gaps.total} lost (sequence gaps)')
            self._last_status, self._last_status_count = now, count

    def _poll_graph(self) -> None:
        """Warn about topics published with another type; subscribe to new ones (discover)."""
        recorded = {topic.bag_name: topic for topic in self.topics.values()}
        for name, types in self.get_topic_names_and_types():
            topic = recorded.get(name)
            if topic is not None:
                if any(t != topic.msgtype for t in types):
                    self.get_logger().warning(f'topic {name} is also published as {", ".join(types)}; '
                                           f'recording {topic.msgtype} only', once=True)
                continue
            if not self.config.discover or name in IGNORED_TOPICS or name.endswith(rig.OBSERVER_PROGRESS) \
                    or len(types) != 1:
                continue
            try:
                message_type(types[0])
                self._subscribe(name, types[0])
                self.get_logger().info(f'discovered {name} ({types[0]}), recording it')
            except (BagError, RecorderError) as exc:
                self.get_logger().error(f'not recording {name}: {exc}', once=True)

    def _finish(self) -> None:
        self.writer.set_custom_data('lost_messages', str(self.gaps.total))
        late = self.gaps.before_first
        self.writer.set_custom_data('missed_before_first', str(sum(late.values())))
        self.writer.set_custom_data('recorder', 'skyhook_analysis recorder')
        self.writer.set_custom_data('second_publishers', self.publisher_check.status_value)
        self.writer.close()
        counts = ', '.join(f'{k} {v}' for k, v in self.writer.topic_counts().items())
        second = self.publisher_check.closing_note(self.publisher_check.exit_code(0))
        self.get_logger().info(f'bag {self.writer.path} closed: {self.writer.message_count} messages '
                               f'({counts}); {self.gaps.total} lost{second}')
        if self.live is not None:
            self.get_logger().info(f'live view done: sent {self.live.sent_summary()}; '
                                   f'{self.live.clients} client(s)')
        if self.clock.bad_stamps or self.clock.bad_clocks:
            self.get_logger().warning(f'{self.clock.bad_stamps} stamped messages with a negative or unreadable '
                                      f'stamp and {self.clock.bad_clocks} such /clock messages were logged '
                                      f'at the sim time of their receipt')
        if late:
            missed = ', '.join(f'{self.topics[topic].bag_name} {n}' for topic, n in sorted(late.items()))
            self.get_logger().warning(f'published before the first message recorded (the subscription was matched '
                                      f'late): {missed}')


def main(args=None) -> int:
    return run_node(Recorder, args, startup_errors=(BagError, RecorderError),
                    runtime_errors=(ParameterError, BagError, RecorderError), runtime_exit=EXIT_BAD_PARAMETER)


if __name__ == '__main__':
    sys.exit(main())
