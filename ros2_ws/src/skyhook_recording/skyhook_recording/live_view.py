"""The live view's rules (no rclpy): which messages go to the Foxglove app, and their channels.

The live view serves the rig's topics over the Foxglove WebSocket protocol as a bag holds
them: each message's CDR bytes on a channel of encoding 'cdr' whose schema is the type's
full ros2msg definition, so the app decodes them as it decodes a bag. A display needs a
fraction of the per-step topics, so only every N-th message of each goes out (Decimator);
the other topics go out whole.

The live view joins a rig without taking part in it: the plant, the road and the
controller wait before step 0 for as many readers of each per-step topic as the rig
plan counts (docs/design.md#start-up), and a reader of the live view's matched by then
would count as one of those, letting the rig start before a reader it waits for (the
recorder, the analysis) is matched. So it subscribes to the per-step topics only once
a /diagnostics status says the run has started (rig_running).
"""

from __future__ import annotations

from dataclasses import dataclass

from skyhook_common import topics as rig
from skyhook_recording.config import RIG_TOPIC_TYPES
from skyhook_recording.errors import BagError
from skyhook_recording.message_types import leading_time_ns, message_type

#: the topics the rig publishes once per control step: decimated for display
PER_STEP_TOPICS = (rig.ROAD_PROFILE, rig.PLANT_STATE, rig.PLANT_SIGNALS, rig.DAMPER_COMMAND, rig.CLOCK)
#: the WebSocket server binds here only: the live view is for this machine (an SSH tunnel reaches it)
HOST = '127.0.0.1'
MESSAGE_ENCODING = 'cdr'
SCHEMA_ENCODING = 'ros2msg'


@dataclass(frozen=True)
class ChannelSpec:
    """One channel of the live view: a rig topic, its type and the schema the app decodes it with."""

    topic: str
    msgtype: str
    definition: str

    @property
    def schema_data(self) -> bytes:
        return self.definition.encode('utf-8')


def channel_specs(topic_types=None) -> tuple[ChannelSpec, ...]:
    """A ChannelSpec per topic of `topic_types` ({topic: 'pkg/msg/Type'}; None: every rig topic).

    Raises:
        BagError: a type is unknown.
    """
    items = (RIG_TOPIC_TYPES if topic_types is None else topic_types).items()
    return tuple(ChannelSpec(topic, msgtype, message_type(msgtype).definition) for topic, msgtype in items)


class Decimator:
    """Keeps every `every`-th message of each per-step topic, every message of the others.

    Counted by the publisher's sequence number (1, 1 + every, 1 + 2 every, ...: the first
    message and then each `every`-th one it sent), so a message the middleware dropped
    does not shift the ones shown, and two live views show the same messages. Where the
    middleware gives no sequence number (0), the messages taken are counted instead.
    """

    def __init__(self, every: int, per_step_topics=PER_STEP_TOPICS):
        if isinstance(every, bool) or int(every) != every or every < 1:
            raise ValueError(f'every must be a whole number >= 1, got {every!r}')
        self.every = int(every)
        self._per_step = frozenset(per_step_topics)
        self._counts: dict[str, int] = {}

    def is_per_step(self, topic: str) -> bool:
        """Whether `topic` is one of the per-step topics (thinned out unless every is 1)."""
        return topic in self._per_step

    def keep(self, topic: str, sequence: int) -> bool:
        """Whether the message of `topic` with publication sequence number `sequence` goes out."""
        if self.every == 1 or topic not in self._per_step:
            return True
        if sequence <= 0:
            sequence = self._counts.get(topic, 0) + 1
            self._counts[topic] = sequence
        return (sequence - 1) % self.every == 0


def rig_running(diagnostics: bytes) -> bool:
    """Whether a serialized /diagnostics message says the rig's run has started: it is stamped after t = 0.

    Every rig node stamps its status with its sim time (docs/design.md, the stamp table),
    0 until the plant's first step; the plant's first status comes from its loop.
    """
    try:
        return leading_time_ns(diagnostics) > 0
    except BagError:
        return False
