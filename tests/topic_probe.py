"""A test-side ROS node that collects what crosses the rig's topics."""

from __future__ import annotations

import threading
import time
from collections.abc import Mapping

import rclpy
from rclpy.node import Node
from rclpy.serialization import deserialize_message

from skyhook_common.ros import DirectReader, ignore, rig_qos


class _Decoded(Mapping):
    """topic -> the messages received so far, deserialized when they are looked at."""

    def __init__(self, topics: dict):
        self._types = dict(topics)
        self.raw = {topic: [] for topic in topics}
        self._decoded = {topic: [] for topic in topics}

    def __getitem__(self, topic):
        decoded, raw = self._decoded[topic], self.raw[topic]
        decoded.extend(deserialize_message(data, self._types[topic]) for data in raw[len(decoded):len(raw)])
        return decoded

    def __iter__(self):
        return iter(self._types)

    def __len__(self):
        return len(self._types)


class TopicProbe:
    """Subscribes to topics and stores every message, read in a background thread.

    Use as a context manager; `messages[topic]` lists the received messages in order.
    The thread only takes the serialized messages (they are deserialized when looked
    at), so it keeps up with the rig's full rate and acknowledges what it received; a
    probe slower than the plant would make the plant's exit flush run out.
    `on_message(topic, msg)`, if given, runs in the reader thread for every message
    (a test-side controller answers states there), and then messages are deserialized
    as they arrive. With `newest_only`, on_message sees only the newest of the messages
    waiting on a topic, as the rig's controller answers only the newest state: a slow
    test process then does not fall further behind a plant that runs free.
    """

    def __init__(self, topics: dict, name: str = 'test_probe', on_message=None, newest_only: bool = False):
        self._context = rclpy.Context()
        rclpy.init(context=self._context)
        self.node = Node(name, context=self._context)
        raw = on_message is None
        self._subs = {topic: self.node.create_subscription(msg_type, topic, ignore, rig_qos(), raw=raw)
                      for topic, msg_type in topics.items()}
        self.messages = _Decoded(topics) if raw else {topic: [] for topic in topics}
        self._reader = DirectReader(self.node, self._subs.values())
        self._on_message = on_message
        self._newest_only = newest_only
        self._running = True
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self._thread.start()

    def _loop(self):
        while self._running:
            self._reader.wait(0.05)
            for topic, sub in self._subs.items():
                if self._on_message is None:
                    store = self.messages.raw[topic]
                    while (data := self._reader.take(sub)) is not None:
                        store.append(data)
                    continue
                store, newest = self.messages[topic], None
                while (msg := self._reader.take(sub)) is not None:
                    store.append(msg)
                    if not self._newest_only:
                        self._on_message(topic, msg)
                    newest = msg
                if self._newest_only and newest is not None:
                    self._on_message(topic, newest)

    def publisher_count(self, topic: str) -> int:
        """Publishers matched by the probe's subscription of `topic`."""
        return self._subs[topic].get_publisher_count()

    def publisher(self, msg_type, topic: str):
        return self.node.create_publisher(msg_type, topic, rig_qos())

    def wait_for(self, predicate, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if predicate():
                return True
            time.sleep(0.02)
        return predicate()

    def close(self):
        self._running = False
        self._thread.join(timeout=2.0)
        self.node.destroy_node()
        rclpy.shutdown(context=self._context)

    def __enter__(self):
        return self

    def __exit__(self, *_exc):
        self.close()


def has_taken(diagnostics, name: str, *keys: str) -> bool:
    """The newest diagnostics of node status `name` count more than 0 at each of `keys`: the
    node has taken messages there (its readers have matched their writers, not only the
    writers the readers)."""
    try:
        _, values = last_status(diagnostics, name)
    except AssertionError:
        return False
    return all(int(values.get(key, 0)) > 0 for key in keys)


def last_status(diagnostics, name: str = 'skyhook_plant: plant'):
    """(status, {key: value}) of the newest DiagnosticStatus called `name` in received arrays."""
    for array in reversed(diagnostics):
        for status in array.status:
            if status.name == name:
                return status, {kv.key: kv.value for kv in status.values}
    raise AssertionError(f'no {name} diagnostics received')
