"""The live view's server (live_server.LiveServer) against a minimal client of the Foxglove WebSocket protocol.

The client below speaks just what these checks need (RFC 6455 frames; the protocol's
serverInfo, advertise, subscribe, message data and time): what the server sends for
offered messages, decimated, at their log times; a latched topic's message to a client
that subscribes after it was sent; the sim time; one line for a port already taken.
"""

from __future__ import annotations

import base64
import json
import os
import socket
import struct
import time

import pytest

from skyhook_common import topics
from skyhook_recording.config import RIG_TOPIC_TYPES
from skyhook_recording.live_server import LiveServer, LiveServerError
from skyhook_recording.live_view import PER_STEP_TOPICS

SUBPROTOCOL = 'foxglove.sdk.v1'
MESSAGE_DATA, TIME = 0x01, 0x02     # the protocol's binary opcodes (server to client)


class Client:
    """Connects, reads frames; `messages` {topic: [(log time, bytes)]}, `times`, `channels` {topic: advertisement}."""

    def __init__(self, port: int):
        self.sock = socket.create_connection(('127.0.0.1', port), timeout=5.0)
        key = base64.b64encode(os.urandom(16)).decode()
        self.sock.sendall((f'GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n'
                           f'Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n'
                           f'Sec-WebSocket-Protocol: {SUBPROTOCOL}\r\n\r\n').encode())
        self.buffer = b''
        while b'\r\n\r\n' not in self.buffer:
            self.buffer += self._recv()
        head, self.buffer = self.buffer.split(b'\r\n\r\n', 1)
        assert head.startswith(b'HTTP/1.1 101'), head
        self.server_info: dict | None = None
        self.channels: dict[str, dict] = {}
        self.messages: dict[str, list[tuple[int, bytes]]] = {}
        self.times: list[int] = []
        self._subscribed: dict[int, str] = {}

    def _recv(self) -> bytes:
        data = self.sock.recv(65536)
        assert data, 'the server closed the connection'
        return data

    def _frame(self, timeout_s: float):
        """(opcode, payload) of the next frame, or None after timeout_s."""
        self.sock.settimeout(timeout_s)
        try:
            while True:
                frame = self._split()
                if frame is not None:
                    return frame
                self.buffer += self._recv()
        except TimeoutError:
            return None

    def _split(self):
        """(opcode, payload) of the frame at the start of the buffer (removed), None if incomplete."""
        if len(self.buffer) < 2:
            return None
        opcode, length, offset = self.buffer[0] & 0x0F, self.buffer[1] & 0x7F, 2
        extended = {126: ('>H', 2), 127: ('>Q', 8)}.get(length)
        if extended is not None:
            if len(self.buffer) < 2 + extended[1]:
                return None
            length, offset = struct.unpack_from(extended[0], self.buffer, 2)[0], 2 + extended[1]
        if len(self.buffer) < offset + length:
            return None
        payload, self.buffer = self.buffer[offset:offset + length], self.buffer[offset + length:]
        return opcode, payload

    def send_json(self, document: dict) -> None:
        payload, mask = json.dumps(document).encode(), os.urandom(4)
        header = bytes([0x81, 0x80 | 126]) + struct.pack('>H', len(payload)) if len(payload) >= 126 \
            else bytes([0x81, 0x80 | len(payload)])
        self.sock.sendall(header + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(payload)))

    def read_until(self, condition, timeout_s: float = 5.0) -> None:
        """Read frames until condition() holds; fails after timeout_s."""
        deadline = time.monotonic() + timeout_s
        while not condition():
            assert time.monotonic() < deadline, 'timed out waiting for the server'
            self.read_for(0.05)

    def read_for(self, seconds: float) -> None:
        """Read the frames that come within `seconds`."""
        deadline = time.monotonic() + seconds
        while (left := deadline - time.monotonic()) > 0:
            frame = self._frame(left)
            if frame is None:
                return
            opcode, payload = frame
            if opcode == 0x1:
                document = json.loads(payload)
                if document['op'] == 'serverInfo':
                    self.server_info = document
                elif document['op'] == 'advertise':
                    self.channels.update({c['topic']: c for c in document['channels']})
            elif opcode == 0x2 and payload[0] == MESSAGE_DATA:
                subscription, log_time = struct.unpack_from('<IQ', payload, 1)
                self.messages.setdefault(self._subscribed[subscription], []).append((log_time, payload[13:]))
            elif opcode == 0x2 and payload[0] == TIME:
                self.times.append(struct.unpack_from('<Q', payload, 1)[0])

    def subscribe(self, server: LiveServer, *topic_names: str) -> None:
        """Subscribe to the topics; returns once the server has seen the subscriptions."""
        self.read_until(lambda: all(t in self.channels for t in topic_names))
        before = server.clients
        subscriptions = []
        for topic in topic_names:
            self._subscribed[len(self._subscribed) + 1] = topic
            subscriptions.append({'id': len(self._subscribed), 'channelId': self.channels[topic]['id']})
        self.send_json({'op': 'subscribe', 'subscriptions': subscriptions})
        deadline = time.monotonic() + 5.0
        while server.clients == before:
            assert time.monotonic() < deadline, 'the server did not see the subscription'
            time.sleep(0.01)

    def close(self) -> None:
        self.sock.close()


@pytest.fixture()
def serve():
    servers, clients = [], []

    def start(decimate_per_step=10, sim_time=True, topic_types=None):
        server = LiveServer(0, decimate_per_step, sim_time, topic_types)
        servers.append(server)
        client = Client(server.port)
        clients.append(client)
        return server, client

    yield start
    for client in clients:
        client.close()
    for server in servers:
        server.stop()


def test_every_rig_topic_is_advertised_as_cdr_with_its_ros2msg_schema(serve):
    server, client = serve()
    client.read_until(lambda: client.server_info is not None and len(client.channels) == len(RIG_TOPIC_TYPES))
    assert client.server_info['name'] == 'skyhook rig' and 'time' in client.server_info['capabilities']
    for topic, msgtype in RIG_TOPIC_TYPES.items():
        channel = client.channels[topic]
        assert (channel['encoding'], channel['schemaName'], channel['schemaEncoding']) == (
            'cdr', msgtype, 'ros2msg'), topic
    assert 'float64[] position' in client.channels[topics.PLANT_STATE]['schema']
    assert server.port > 0 and f'on ws://127.0.0.1:{server.port} ' in server.describe()


def test_offered_messages_go_out_decimated_at_their_log_times(serve):
    server, client = serve(decimate_per_step=10)
    client.subscribe(server, topics.PLANT_STATE, topics.DIAGNOSTICS)
    sent = [server.offer(topics.PLANT_STATE, b'state %d' % k, 1000 * k, k) for k in range(1, 26)]
    assert [k for k, s in zip(range(1, 26), sent) if s] == [1, 11, 21]
    assert all(server.offer(topics.DIAGNOSTICS, b'status %d' % k, 1000 * k, k) for k in range(1, 4))
    assert not server.offer('/not/served', b'x', 0, 1)
    client.read_until(lambda: len(client.messages.get(topics.PLANT_STATE, [])) == 3
                      and len(client.messages.get(topics.DIAGNOSTICS, [])) == 3)
    assert client.messages[topics.PLANT_STATE] == [(1000, b'state 1'), (11000, b'state 11'), (21000, b'state 21')]
    assert client.messages[topics.DIAGNOSTICS] == [(1000, b'status 1'), (2000, b'status 2'), (3000, b'status 3')]
    assert server.sent[topics.PLANT_STATE] == 3 and server.clients == 1
    assert server.sent_summary() == f'{topics.PLANT_STATE} 3, {topics.DIAGNOSTICS} 3'


def test_a_latched_topic_reaches_a_client_that_subscribes_after_it_was_sent(serve):
    server, client = serve()
    assert server.offer(topics.RIG_CONFIGURATION, b'configuration', 5_000, 1)
    client.subscribe(server, topics.RIG_CONFIGURATION)
    server.tick(0)
    client.read_until(lambda: topics.RIG_CONFIGURATION in client.messages)
    assert client.messages[topics.RIG_CONFIGURATION] == [(5_000, b'configuration')]


def test_the_sim_time_goes_out_when_it_advances_and_never_back(serve):
    server, client = serve(sim_time=True)
    client.read_until(lambda: client.server_info is not None)
    # the server may count a client among the receivers of its broadcasts only after its
    # first messages: send times until one arrives, then test above the last one sent
    last_ns, deadline = 0, time.monotonic() + 5.0
    while not client.times:
        assert time.monotonic() < deadline, 'no time from the server'
        last_ns += 1
        server.tick(last_ns)
        client.read_for(0.05)
    for sim_time_ns in (2_000_000, 2_000_000, 1_000_000, 3_000_000):
        server.tick(sim_time_ns)
    client.read_until(lambda: 3_000_000 in client.times)
    assert [t for t in client.times if t > last_ns] == [2_000_000, 3_000_000]


def test_without_sim_time_no_time_capability(serve):
    server, client = serve(sim_time=False)
    client.read_until(lambda: client.server_info is not None)
    assert 'time' not in client.server_info['capabilities']
    assert 'wall time of receipt' in server.describe()


def test_only_the_topics_given_are_served(serve):
    served = {topics.PLANT_STATE: RIG_TOPIC_TYPES[topics.PLANT_STATE], topics.CLOCK: RIG_TOPIC_TYPES[topics.CLOCK]}
    server, client = serve(topic_types=served)
    client.read_until(lambda: len(client.channels) == 2)
    assert set(client.channels) == set(served) == set(server.topics)
    assert not server.offer(topics.DIAGNOSTICS, b'status', 0, 1)


def test_the_decimation_is_the_live_views():
    server = LiveServer(0, 4, True)
    try:
        assert set(PER_STEP_TOPICS) < set(server.topics)
        assert [k for k in range(1, 10) if server.keep(topics.CLOCK, k)] == [1, 5, 9]
        assert [k for k in range(1, 4) if server.keep(topics.DIAGNOSTICS, k)] == [1, 2, 3]
    finally:
        server.stop()
        server.stop()     # again: nothing


def test_a_taken_port_or_an_unknown_type_is_a_live_server_error():
    with socket.socket() as taken:
        taken.bind(('127.0.0.1', 0))
        taken.listen()
        port = taken.getsockname()[1]
        with pytest.raises(LiveServerError, match=f'^cannot serve on 127.0.0.1:{port}: '):
            LiveServer(port, 10, True)
    with pytest.raises(LiveServerError, match='nope_msgs/msg/Thing'):
        LiveServer(0, 10, True, {'/odd': 'nope_msgs/msg/Thing'})
