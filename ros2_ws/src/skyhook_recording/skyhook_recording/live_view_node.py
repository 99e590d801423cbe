"""Live view node: serves the running rig to the Foxglove app over the Foxglove WebSocket protocol.

Subscribes to the rig's topics raw (serialized, no re-encoding) as the recorder does and
hands each message's CDR bytes to the live view's server (live_server.LiveServer: a
foxglove-sdk WebSocket server on 127.0.0.1, one channel per topic with the type's
ros2msg definition as schema), stamped with the log time the recorder would give it
(config.LogClock): the app decodes and shows them as it does a bag. Every
`decimate_per_step`-th message of the per-step topics goes out, every message of the
others (live_view.Decimator), decided as each is taken.

For a rig without a recorder, or a viewer beside a running rig: a recorder serves the
same view itself (its live_view_port) without this node's extra reader of every
per-step writer.

An observer that takes no part in the rig: it is not among the readers the plant and
the road wait for before step 0 (it subscribes to the per-step topics once the rig's run
has started: live_view.rig_running), its per-step subscriptions are best effort
(a writer neither keeps a message for it nor waits for it at exit) and it sends no
/rig/observer_progress, so the plant never holds for it.
"""

from __future__ import annotations

import sys
import time

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from skyhook_common.node_support import refuse_unknown_parameters, run_node
from skyhook_common.ros import DirectReader, ServiceResponder, drop_time_source_subscription, ignore
from skyhook_common.topics import DIAGNOSTICS, relative
from skyhook_recording import BagError
from skyhook_recording.config import LATCHED_TOPICS, LogClock, Received, time_rule
from skyhook_recording.live_server import LiveServer, LiveServerError
from skyhook_recording.live_view import channel_specs, rig_running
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
    def __init__(self, name: str, msgtype: str):
        self.name = name
        self.msgtype = msgtype
        self.time_rule = time_rule(name, msgtype)
        self.subscription = None


class LiveView(Node):
    """Serves the rig's topics over the Foxglove WebSocket protocol (live_server.LiveServer)."""

    def __init__(self, stop):
        super().__init__('live_view')
        drop_time_source_subscription(self)
        self._stop = stop
        p = PARAMETERS.declare(self)
        refuse_unknown_parameters(self)
        sim_time = bool(self.get_parameter('use_sim_time').value)
        self.clock = LogClock(sim_time)
        try:
            self.topics = {spec.topic: _Topic(spec.topic, spec.msgtype) for spec in channel_specs()}
            for topic in self.topics.values():
                message_class(topic.msgtype)
            self.server = LiveServer(p['port'], p['decimate_per_step'], sim_time)
        except (BagError, RecorderError, LiveServerError) as exc:
            raise LiveViewError(str(exc)) from None
        self.joined = False      # subscribed to the per-step topics (once the rig's run has started)
        for topic in self.topics.values():
            if not self.server.decimator.is_per_step(topic.name):
                self._subscribe(topic)
        self.taken = 0
        self._last_status = time.monotonic()
        self.get_logger().info(self.server.describe())

    def _subscribe(self, topic: _Topic) -> None:
        if topic.name in LATCHED_TOPICS:
            qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        elif self.server.decimator.is_per_step(topic.name):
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
                self.server.tick(self.clock.sim_time_ns)
                self._status()
                if taken:
                    time.sleep(BATCH_PERIOD_S)
        finally:
            self.server.stop()
        self.get_logger().info(f'live view done: {self.taken} messages taken, sent {self.server.sent_summary()}')
        return 0

    def _take(self, topic: _Topic, out: list[Received]) -> int:
        """Take what waits on one subscription; keep (as Received) what the decimation sends."""
        subscription = topic.subscription
        handle, msg_type = subscription.handle, subscription.msg_type
        name, rule, keep = topic.name, topic.time_rule, self.server.keep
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
            self.server.send(message.topic, message.data, log_time_ns)
            if not self.joined and message.topic == DIAGNOSTICS and rig_running(message.data):
                self._join()
        return taken

    def _status(self) -> None:
        now = time.monotonic()
        if now - self._last_status < STATUS_PERIOD_S:
            return
        self._last_status = now
        self.get_logger().info(f'{self.taken} messages taken, {sum(self.server.sent.values())} sent; '
                               f'{self.server.clients} client(s) so far')


def main(args=None) -> int:
    return run_node(LiveView, args, startup_errors=(LiveViewError,))


if __name__ == '__main__':
    sys.exit(main())
