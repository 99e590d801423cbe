"""Live view node: serves the running rig to the Foxglove app over the Foxglove WebSocket protocol.

Subscribes to the rig's topics raw (serialized, no re-encoding) as the recorder does and
hands each message's CDR bytes to a foxglove-sdk WebSocket server on 127.0.0.1, one
channel per topic with the type's ros2msg definition as schema, stamped with the log
time the recorder would give it (config.LogClock): the app decodes and shows them as it
does a bag. Every `decimate_per_step`-th message of the per-step topics goes out, every
message of the others (live_view.Decimator).

An observer that takes no part in the rig: it is not among the readers the plant and
the road wait for before step 0 (it subscribes to the per-step topics once the rig's run
has started: live_view.rig_running), its per-step subscriptions are best effort
(a writer neither keeps a message for it nor waits for it at exit) and it sends no
/rig/observer_progress, so the plant never holds for it.
"""

from __future__ import annotations

import sys
import time

import foxglove
from foxglove.websocket import Capability
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from skyhook_common.node_support import refuse_unknown_parameters, run_node
from skyhook_common.ros import DirectReader, ServiceResponder, drop_time_source_subscription, ignore
from skyhook_common.topics import DIAGNOSTICS, relative
from skyhook_recording import BagError
from skyhook_recording.config import LATCHED_TOPICS, LogClock, Received, time_rule
from skyhook_recording.live_view import (
    HOST,
    MESSAGE_ENCODING,
    SCHEMA_ENCODING,
    Decimator,
    channel_specs,
    rig_running,
)
from skyhook_recording.parameters import LIVE_VIEW as PARAMETERS
from skyhook_recording.recorder_node import RecorderError, message_class

TAKE_BATCH = 2000          # messages taken from one subscription per round (bounds a round's work)
WAIT_TIMEOUT_S = 0.1       # how often the loop checks for a stop request
BATCH_PERIOD_S = 0.02      # after a round, let messages gather this long: ~50 rounds/s, plenty for a display
PER_STEP_DEPTH = 1000      # keep-last depth of the best-effort per-step subscriptions (over 0.2 s of steps)
OTHER_DEPTH = 100
STATUS_PERIOD_S = 10.0


class LiveViewError(Exception):
    """The live view cannot start (its port is taken, a type is unknown)."""


class _Topic:
    def __init__(self, name: str, msgtype: str, channel):
        self.name = name
        self.msgtype = msgtype
        self.channel = channel
        self.time_rule = time_rule(name, msgtype)
        self.subscription = None
        self.sent = 0
        self.latest = None       # latched topics: (log time, data), sent again to each new subscriber


class _Subscriptions:
    """foxglove ServerListener: notes the channels a client subscribes to (called from the server's thread)."""

    def __init__(self):
        self.new: list[int] = []
        self.clients: set[int] = set()

    def on_subscribe(self, client, channel) -> None:
        self.clients.add(client.id)
        self.new.append(channel.id)

    def on_unsubscribe(self, client, channel) -> None:
        """Nothing to do: the server stops sending that channel to that client."""


class LiveView(Node):
    """Serves the rig's topics over the Foxglove WebSocket protocol."""

    def __init__(self, stop):
        super().__init__('live_view')
        drop_time_source_subscription(self)
        self._stop = stop
        p = PARAMETERS.declare(self)
        refuse_unknown_parameters(self)
        self.decimator = Decimator(p['decimate_per_step'])
        self.sim_time = bool(self.get_parameter('use_sim_time').value)
        self.clock = LogClock(self.sim_time)
        try:
            specs = channel_specs()
            for spec in specs:
                message_class(spec.msgtype)
        except (BagError, RecorderError) as exc:
            raise LiveViewError(str(exc)) from None
        self.foxglove_context = foxglove.Context()
        self.topics: dict[str, _Topic] = {}
        for spec in specs:
            schema = foxglove.Schema(name=spec.msgtype, encoding=SCHEMA_ENCODING, data=spec.schema_data)
            channel = foxglove.Channel(spec.topic, schema=schema, message_encoding=MESSAGE_ENCODING,
                                       context=self.foxglove_context)
            self.topics[spec.topic] = _Topic(spec.topic, spec.msgtype, channel)
        self._by_channel = {topic.channel.id(): topic for topic in self.topics.values()}
        self.listener = _Subscriptions()
        try:
            self.server = foxglove.start_server(
                name='skyhook rig', host=HOST, port=p['port'], context=self.foxglove_context,
                capabilities=[Capability.Time] if self.sim_time else [], supported_encodings=[MESSAGE_ENCODING],
                server_listener=self.listener)
        except RuntimeError as exc:
            raise LiveViewError(f'cannot serve on {HOST}:{p["port"]}: {exc}') from None
        self.joined = False      # subscribed to the per-step topics (once the rig's run has started)
        for topic in self.topics.values():
            if not self.decimator.is_per_step(topic.name):
                self._subscribe(topic)
        self.taken = 0
        self._sent_time_ns = -1
        self._last_status = time.monotonic()
        self.get_logger().info(
            f'serving {len(self.topics)} rig topics on ws://{HOST}:{self.server.port} (Foxglove WebSocket, '
            f'CDR); 1 in {self.decimator.every} messages of the per-step topics; time: '
            f'{"sim time (/clock)" if self.sim_time else "wall time of receipt"}')

    def _subscribe(self, topic: _Topic) -> None:
        if topic.name in LATCHED_TOPICS:
            qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        elif self.decimator.is_per_step(topic.name):
            qos = QoSProfile(depth=PER_STEP_DEPTH, reliability=ReliabilityPolicy.BEST_EFFORT,
                             history=HistoryPolicy.KEEP_LAST, durability=DurabilityPolicy.VOLATILE)
        else:
            qos = QoSProfile(depth=OTHER_DEPTH, reliability=ReliabilityPolicy.RELIABLE,
                             history=HistoryPolicy.KEEP_LAST, durability=DurabilityPolicy.VOLATILE)
        # the rig of this node's namespace; served by the rig names (the layout's)
        topic.subscription = self.create_subscription(message_class(topic.msgtype), relative(topic.name), ignore, qos,
                                                      raw=True)

    def _join(self) -> None:
        """Subscribe to the per-step topics: the run has started, so no start-up count sees them."""
        self.joined = True
        for topic in self.topics.values():
            if topic.subscription is None:
                self._subscribe(topic)
        self.get_logger().info('the rig is running: showing the per-step topics')

    def run(self) -> int:
        """Serve until a stop request; returns the process exit code."""
        reader = None
        services = ServiceResponder(self)
        try:
            while not self._stop:
                services.poll()
                subscribed = [t.subscription for t in self.topics.values() if t.subscription is not None]
                if reader is None or reader.size != len(subscribed):
                    reader = DirectReader(self, subscribed)
                reader.wait(WAIT_TIMEOUT_S)
                taken = self._round()
                self._resend_latched()
                self._status()
                if taken:
                    time.sleep(BATCH_PERIOD_S)
        finally:
            self.server.stop()
        sent = ', '.join(f'{t.name} {t.sent}' for t in self.topics.values() if t.sent)
        self.get_logger().info(f'live view done: {self.taken} messages taken, sent {sent or "none"}')
        return 0

    def _take(self, topic: _Topic, out: list[Received]) -> int:
        subscription = topic.subscription
        handle, msg_type = subscription.handle, subscription.msg_type
        name, rule, keep = topic.name, topic.time_rule, self.decimator.keep
        count = 0
        with handle:
            while count < TAKE_BATCH:
                taken = handle.take_message(msg_type, True)
                if taken is None:
                    break
                count += 1
                data, info = taken
                sequence = info.get('publication_sequence_number') or 0
                if keep(name, sequence):
                    out.append(Received(name, data, info.get('received_timestamp') or time.time_ns(), 0,
                                        sequence, rule))
        return count

    def _round(self) -> int:
        """Take what is waiting (clock last, as the recorder does), send what the decimation keeps."""
        batch: list[Received] = []
        taken = 0
        clock = self.topics.get('/clock')
        for topic in self.topics.values():
            if topic is not clock and topic.subscription is not None:
                taken += self._take(topic, batch)
        if clock is not None and clock.subscription is not None:
            taken += self._take(clock, batch)
        self.taken += taken
        for log_time_ns, message in self.clock.order(batch):
            topic = self.topics[message.topic]
            topic.channel.log(message.data, log_time=log_time_ns)
            topic.sent += 1
            if topic.name in LATCHED_TOPICS:
                topic.latest = (log_time_ns, message.data)
            elif not self.joined and topic.name == DIAGNOSTICS and rig_running(message.data):
                self._join()
        if self.sim_time and self.clock.sim_time_ns > self._sent_time_ns:
            self._sent_time_ns = self.clock.sim_time_ns
            self.server.broadcast_time(self._sent_time_ns)
        return taken

    def _resend_latched(self) -> None:
        """A client that subscribes to a latched topic gets its message, as a transient-local reader would."""
        while self.listener.new:
            topic = self._by_channel.get(self.listener.new.pop())
            if topic is not None and topic.latest is not None:
                log_time_ns, data = topic.latest
                topic.channel.log(data, log_time=log_time_ns)

    def _status(self) -> None:
        now = time.monotonic()
        if now - self._last_status < STATUS_PERIOD_S:
            return
        self._last_status = now
        self.get_logger().info(f'{self.taken} messages taken, {sum(t.sent for t in self.topics.values())} sent; '
                               f'{len(self.listener.clients)} client(s) so far')


def main(args=None) -> int:
    return run_node(LiveView, args, startup_errors=(LiveViewError,))


if __name__ == '__main__':
    sys.exit(main())
