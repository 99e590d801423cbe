"""The live view's Foxglove WebSocket server (no rclpy), for whichever process has the messages.

The live view node (beside a rig) and the recorder (which takes every message anyway,
so serving from it adds no reader to the rig) both hand it each message they take, its
CDR bytes with the log time a bag gives it (config.LogClock) and the publisher's
sequence number. It keeps what live_view.Decimator keeps, sends that on the topic's
channel (live_view.channel_specs: encoding 'cdr', the type's ros2msg definition as
schema), sends a latched topic's last message again to each client that subscribes to
it, as a transient-local reader would get it, and, with sim time, the rig's sim time
(the protocol's time capability) so the app's clock follows the rig.
"""

from __future__ import annotations

import foxglove
from foxglove.websocket import Capability

from skyhook_recording.config import LATCHED_TOPICS
from skyhook_recording.errors import BagError
from skyhook_recording.live_view import HOST, MESSAGE_ENCODING, SCHEMA_ENCODING, Decimator, channel_specs

SERVER_NAME = 'skyhook rig'


class LiveServerError(Exception):
    """The live view cannot serve (its port is taken, a topic's type is unknown)."""


class _Subscriptions:
    """foxglove ServerListener: notes the channels clients subscribe to (called from the server's thread)."""

    def __init__(self):
        self.new: list[int] = []
        self.clients: set[int] = set()

    def on_subscribe(self, client, channel) -> None:
        self.clients.add(client.id)
        self.new.append(channel.id)

    def on_unsubscribe(self, client, channel) -> None:
        """Nothing to do: the server stops sending that channel to that client."""


class LiveServer:
    """Serves rig topics on ws://127.0.0.1:`port` (0: a free port, then `port` says which).

    offer() each message as it is taken, in log-time order; tick() after each round of
    messages; stop() at the end. Topics outside `topic_types` ({topic: 'pkg/msg/Type'};
    default every rig topic) are not served.

    Raises:
        LiveServerError: a type is unknown, or the port cannot be bound.
    """

    def __init__(self, port: int, decimate_per_step: int, sim_time: bool, topic_types=None):
        self.decimator = Decimator(decimate_per_step)
        self.sim_time = bool(sim_time)
        try:
            specs = channel_specs(topic_types)
        except BagError as exc:
            raise LiveServerError(str(exc)) from None
        self._context = foxglove.Context()
        self._channels = {}
        for spec in specs:
            schema = foxglove.Schema(name=spec.msgtype, encoding=SCHEMA_ENCODING, data=spec.schema_data)
            self._channels[spec.topic] = foxglove.Channel(spec.topic, schema=schema, message_encoding=MESSAGE_ENCODING,
                                                          context=self._context)
        self._by_id = {channel.id(): topic for topic, channel in self._channels.items()}
        self.sent = dict.fromkeys(self._channels, 0)
        self._latest: dict[str, tuple[int, bytes]] = {}
        self._sent_time_ns = -1
        self._listener = _Subscriptions()
        try:
            self._server = foxglove.start_server(
                name=SERVER_NAME, host=HOST, port=port, context=self._context,
                capabilities=[Capability.Time] if self.sim_time else [], supported_encodings=[MESSAGE_ENCODING],
                server_listener=self._listener)
        except RuntimeError as exc:
            raise LiveServerError(f'cannot serve on {HOST}:{port}: {exc}') from None
        self.port = self._server.port
        self._stopped = False

    @property
    def topics(self) -> tuple[str, ...]:
        return tuple(self._channels)

    @property
    def clients(self) -> int:
        """The clients that have subscribed to a channel so far."""
        return len(self._listener.clients)

    def describe(self) -> str:
        """One line for the serving process's log: where, what, which time."""
        return (f'serving {len(self._channels)} rig topics on ws://{HOST}:{self.port} (Foxglove WebSocket, CDR); '
                f'1 in {self.decimator.every} messages of the per-step topics; time: '
                f'{"sim time (/clock)" if self.sim_time else "wall time of receipt"}')

    def keep(self, topic: str, sequence: int) -> bool:
        """Whether the decimation sends this message (for a caller that decides before it keeps one)."""
        return self.decimator.keep(topic, sequence)

    def offer(self, topic: str, data: bytes, log_time_ns: int, sequence: int) -> bool:
        """Send the message if the topic is served and the decimation keeps it; whether it was sent."""
        if topic not in self._channels or not self.decimator.keep(topic, sequence):
            return False
        self.send(topic, data, log_time_ns)
        return True

    def send(self, topic: str, data: bytes, log_time_ns: int) -> None:
        """Send a message the decimation has kept (keep()); a topic not served is ignored."""
        channel = self._channels.get(topic)
        if channel is None:
            return
        channel.log(data, log_time=log_time_ns)
        self.sent[topic] += 1
        if topic in LATCHED_TOPICS:
            self._latest[topic] = (log_time_ns, data)

    def tick(self, sim_time_ns: int) -> None:
        """After a round: latched messages to their new subscribers, the sim time if it went on."""
        new = self._listener.new
        while new:
            topic = self._by_id.get(new.pop())
            latest = self._latest.get(topic) if topic is not None else None
            if latest is not None:
                self._channels[topic].log(latest[1], log_time=latest[0])
        if self.sim_time and sim_time_ns > self._sent_time_ns:
            self._sent_time_ns = sim_time_ns
            self._server.broadcast_time(sim_time_ns)

    def sent_summary(self) -> str:
        """'/topic N, ...' of the topics sent, or 'none'."""
        return ', '.join(f'{topic} {n}' for topic, n in self.sent.items() if n) or 'none'

    def stop(self) -> None:
        """Stop the server (the clients are disconnected); again: nothing."""
        if not self._stopped:
            self._stopped = True
            self._server.stop()
