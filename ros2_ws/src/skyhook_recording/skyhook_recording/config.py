"""Recorder and replay configuration and per-message logic (no rclpy; the nodes use it).

The recorder's time rules live here so they can be tested without a ROS graph: a
stamped message's log time is its header stamp, /clock's its clock value, any other
message's the sim time of its receipt (LogClock); its publish time is the publisher's
source timestamp; sequence gaps of a topic's single publisher count as lost messages.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field

from skyhook_common import topics as rig
from skyhook_common.errors import ParameterError
from skyhook_common.stamps import NS_PER_S
from skyhook_recording import BagError, has_header, leading_time_ns, message_type
from skyhook_recording.metadata import COMPRESSIONS, MIN_CHUNK_SIZE_BYTES

# The rig's topics and their types (the topic contract, docs/design.md "Topics").
RIG_TOPIC_TYPES = {
    rig.CLOCK: 'rosgraph_msgs/msg/Clock',
    rig.ROAD_PROFILE: 'sensor_msgs/msg/JointState',
    rig.PLANT_STATE: 'sensor_msgs/msg/JointState',
    rig.PLANT_SIGNALS: 'sensor_msgs/msg/JointState',
    rig.DAMPER_COMMAND: 'sensor_msgs/msg/JointState',
    rig.DIAGNOSTICS: 'diagnostic_msgs/msg/DiagnosticArray',
    rig.ANALYSIS_TRANSMISSIBILITY: 'sensor_msgs/msg/JointState',
    rig.ANALYSIS_RIDE: 'sensor_msgs/msg/JointState',
    rig.RIG_CONFIGURATION: 'std_msgs/msg/String',
    rig.DWELL_VERDICT: 'sensor_msgs/msg/TimeReference',
}
# Rig topics published latched (transient local): recorded with a transient-local
# subscription, so the message is in the bag even if it was sent before the match.
LATCHED_TOPICS = (rig.RIG_CONFIGURATION,)
# Rig topics every message of which carries its sim time in header.stamp (design.md's
# stamp table): a stamp of 0 there is t = 0, not an unset stamp.
TIMED_TOPICS = (rig.ROAD_PROFILE, rig.PLANT_STATE, rig.PLANT_SIGNALS, rig.DAMPER_COMMAND,
                rig.ANALYSIS_TRANSMISSIBILITY, rig.ANALYSIS_RIDE, rig.DWELL_VERDICT)
# Graph topics never recorded by discovery (ROS infrastructure).
IGNORED_TOPICS = ('/rosout', '/parameter_events', rig.OBSERVER_PROGRESS)
# Follow mode: the followed /clock has gone once it has had no publisher for this long.
CLOCK_GONE_TIMEOUT_S = 2.0


def parse_topic_spec(spec: str) -> tuple[str, str]:
    """'name' (a rig topic) or 'name=pkg/msg/Type' (or 'name:pkg/msg/Type') -> (name, type).

    The '=' form needs no quoting inside a `-p topics:=[...]` list.

    Raises:
        ParameterError: not a topic name, or a non-rig topic without a type.
    """
    spec = spec.strip()
    name, _, msgtype = spec.partition('=') if '=' in spec else spec.partition(':')
    if not name.startswith('/') or len(name) < 2 or ' ' in name:
        raise ParameterError('topics', spec, 'entries must be absolute topic names, "/name" or '
                             '"/name=pkg/msg/Type"')
    if not msgtype:
        msgtype = RIG_TOPIC_TYPES.get(name, '')
        if not msgtype:
            raise ParameterError('topics', spec, f'{name} is not a rig topic ({", ".join(RIG_TOPIC_TYPES)});'
                                 f' give its type as "{name}=pkg/msg/Type"')
    return name, msgtype


@dataclass(frozen=True)
class RecorderConfig:
    """The recorder's parameters, validated.

    Attributes:
        output: bag directory to create (must not exist).
        topics: (name, type) pairs to record; default every rig topic.
        chunk_size_bytes: MCAP chunk size (>= 1024); at most this much is lost on SIGKILL.
        compression: chunk compression: zstd, lz4 or none.
        qos_depth: keep-last depth of the subscriptions (>= 1), as the rig's QoS.
        discover: also record every other topic that appears on the graph.
        ready_file: file written once the subscriptions exist ('' for none) and, if
            ready_topics are given, each of them has a matched publisher.
        ready_topics: recorded topics whose publishers must be matched before the
            ready file is written (e.g. a controller's /damper/command).
    """

    output: str
    topics: tuple[tuple[str, str], ...] = tuple(RIG_TOPIC_TYPES.items())
    chunk_size_bytes: int = 256 * 1024
    compression: str = 'zstd'
    qos_depth: int = rig.RIG_QOS_DEPTH
    discover: bool = False
    ready_file: str = ''
    ready_topics: tuple[str, ...] = ()

    def __post_init__(self):
        if not self.output:
            raise ParameterError('output', self.output, 'must name the bag directory to create')
        if not self.topics and not self.discover:
            raise ParameterError('topics', [], 'must name at least one topic (or set discover)')
        names = [name for name, _ in self.topics]
        if len(set(names)) != len(names):
            raise ParameterError('topics', names, 'must not repeat a topic')
        if int(self.chunk_size_bytes) != self.chunk_size_bytes or self.chunk_size_bytes < MIN_CHUNK_SIZE_BYTES:
            raise ParameterError('chunk_size_bytes', self.chunk_size_bytes, f'>= {MIN_CHUNK_SIZE_BYTES}')
        if self.compression not in COMPRESSIONS:
            raise ParameterError('compression', self.compression, ', '.join(COMPRESSIONS))
        if int(self.qos_depth) != self.qos_depth or self.qos_depth < 1:
            raise ParameterError('qos_depth', self.qos_depth, '>= 1')
        unknown = [t for t in self.ready_topics if t not in names]
        if unknown:
            raise ParameterError('ready_topics', list(self.ready_topics), f'recorded topics ({", ".join(names)})')

    @classmethod
    def from_specs(cls, output: str, specs, **kwargs) -> RecorderConfig:
        """Build from the `topics` parameter's strings (empty: every rig topic)."""
        topics = tuple(parse_topic_spec(s) for s in specs) if specs else tuple(RIG_TOPIC_TYPES.items())
        return cls(output, topics, **kwargs)


# Where a message's log time comes from (Received.time_rule; LogClock).
AT_RECEIPT = 0      # no time of its own: the sim time of its receipt (the newest /clock received)
CLOCK_VALUE = 1     # rosgraph_msgs/Clock: its clock value
STAMP = 2           # header.stamp; 0 means unset (then: at receipt)
STAMP_OR_ZERO = 3   # header.stamp, 0 included (TIMED_TOPICS: the streams start at t = 0)


def time_rule(topic: str, msgtype: str) -> int:
    """The log-time rule of a topic of type `msgtype` (LogClock).

    Raises:
        BagError: the type is unknown.
    """
    if msgtype == 'rosgraph_msgs/msg/Clock':
        return CLOCK_VALUE
    if not has_header(message_type(msgtype).definition):
        return AT_RECEIPT
    return STAMP_OR_ZERO if topic in TIMED_TOPICS else STAMP


@dataclass(slots=True)
class Received:
    """One message taken from a subscription, before it is written."""

    topic: str
    data: bytes
    received_ns: int
    source_ns: int
    sequence: int
    time_rule: int = AT_RECEIPT


_CDR_LE = b'\x00\x01'                                  # little-endian CDR encapsulation
_unpack_time_le = struct.Struct('<iI').unpack_from     # builtin_interfaces/Time after the 4-byte header


def _received_ns(m: Received) -> int:
    return m.received_ns


class LogClock:
    """Assigns log times (docs/recording.md#the-bag).

    Feed it each batch of taken messages, the /clock ones taken last (so that every
    clock received before any message of the batch is in it); it orders the batch by
    reception time and gives each message its log time:

    - a stamped message (its type starts with a std_msgs/Header) its header.stamp; a
      stamp of 0 is unset (logged at receipt) except on TIMED_TOPICS, whose streams begin
      at t = 0; a negative or unreadable stamp is logged at receipt (`bad_stamps`);
    - a /clock message its clock value (a negative or unreadable one at receipt, `bad_clocks`);
    - any other message the sim time of its receipt: the newest /clock value received
      before it (by DDS reception timestamps), which never goes back; 0 before the first.

    With use_sim_time false every log time is the wall time of reception instead.
    """

    def __init__(self, use_sim_time: bool):
        self.use_sim_time = use_sim_time
        self.sim_time_ns = 0
        self.bad_clocks = 0
        self.bad_stamps = 0

    def order(self, batch: list[Received]) -> list[tuple[int, Received]]:
        """(log time ns, message) in reception order."""
        batch.sort(key=_received_ns)
        if not self.use_sim_time:
            return [(m.received_ns, m) for m in batch]
        out = []
        append = out.append
        for m in batch:
            rule = m.time_rule
            if rule == AT_RECEIPT:
                append((self.sim_time_ns, m))
                continue
            data = m.data
            if data[:2] == _CDR_LE and len(data) >= 12:    # what DDS sends here: read inline
                sec, nanosec = _unpack_time_le(data, 4)
                t = sec * NS_PER_S + nanosec
            else:
                try:
                    t = leading_time_ns(data)
                except BagError:
                    t = -1
            if rule == CLOCK_VALUE:
                if t < 0:
                    self.bad_clocks += 1
                    t = self.sim_time_ns
                elif t > self.sim_time_ns:
                    self.sim_time_ns = t
            elif t <= 0 and not (t == 0 and rule == STAMP_OR_ZERO):
                if t < 0:
                    self.bad_stamps += 1
                t = self.sim_time_ns
            append((t, m))
        return out


@dataclass
class SequenceGaps:
    """Counts messages missing between consecutive sequence numbers of one publisher.

    `before_first` holds, per topic, how many its publisher had sent before the first
    one recorded (its first sequence number minus one): 0 when the recording holds the
    topic from its start, more when the recorder joined late or its subscription was
    matched after the publisher had begun. Not a gap: counted apart from `lost`.
    """

    last: dict[str, int] = field(default_factory=dict)
    lost: dict[str, int] = field(default_factory=dict)
    before_first: dict[str, int] = field(default_factory=dict)

    def see(self, topic: str, sequence: int, single_publisher: bool = True) -> int:
        """Record a sequence number; returns how many were skipped before it (0 if none)."""
        last = self.last.get(topic)
        self.last[topic] = sequence
        if last is None:
            if single_publisher and sequence > 1:
                self.before_first[topic] = sequence - 1
            return 0
        if not single_publisher or sequence <= last:
            return 0
        skipped = sequence - last - 1
        if skipped:
            self.lost[topic] = self.lost.get(topic, 0) + skipped
        return skipped

    @property
    def total(self) -> int:
        return sum(self.lost.values())


def parse_remap(entries) -> dict[str, str]:
    """['/a:=/b', ...] (or '/a=/b', no quoting needed on a command line) -> {'/a': '/b'}.

    Raises:
        ParameterError: an entry is not 'from:=to' with absolute names.
    """
    remap = {}
    for entry in entries:
        src, sep, dst = entry.partition(':=')
        if not sep:
            src, sep, dst = entry.partition('=')
        if not sep or not src.startswith('/') or not dst.startswith('/'):
            raise ParameterError('remap', entry, 'entries must be "/from:=/to"')
        remap[src] = dst
    return remap


@dataclass(frozen=True)
class ReplayConfig:
    """The replay's parameters, validated.

    Attributes:
        bag: bag directory or bare .mcap file.
        topics: topics to play (empty: every topic of the bag except /clock).
        remap: played topic -> published topic.
        rate: playback speed factor (> 0), or 0 for as fast as the consumers allow.
        start_offset_s: skip the first start_offset_s of the bag (>= 0).
        stop_offset_s: stop at this offset from the bag's start (< 0: play to the end).
        publish_clock: publish /clock from the bag's time; false: follow another
            node's /clock (e.g. a fresh plant) and publish each message once that clock
            has reached its time - preview_s, its time being header.stamp for messages
            with a header (road samples: exactly as the road node sends them) and the
            log time otherwise.
        preview_s: follow mode: how far ahead of the followed clock messages go out
            (>= 0; the road node's default preview, 0.5 s).
        clock_period_s: minimum sim time between published /clock messages (>= 0; 0:
            one per distinct log time).
        lockstep_topic: a played topic each of whose messages is answered (e.g.
            /plant/state answered by a controller's /damper/command) ('' for none).
        lockstep_reply_topic: the answers' topic; the replay waits for the answer
            with the same header.stamp before going on.
        reply_timeout_s: how long to wait for an answer (> 0) before failing.
        wait_for_subscribers_s: wait up to this long for each played topic to have
            min_subscribers subscribers before starting (>= 0).
        min_subscribers: subscribers each played topic (and /clock) must have (>= 0),
            e.g. 2 for a fresh plant plus a recorder.
        clock_silent_timeout_s: follow mode: stop once the followed clock, after it
            started, has not advanced for this long (a killed plant stays discovered
            until its DDS lease runs out), s (>= 0, 0 = never); a clock without a
            publisher stops the replay after CLOCK_GONE_TIMEOUT_S already.
    """

    bag: str
    topics: tuple[str, ...] = ()
    remap: tuple[tuple[str, str], ...] = ()
    rate: float = 1.0
    start_offset_s: float = 0.0
    stop_offset_s: float = -1.0
    publish_clock: bool = True
    preview_s: float = 0.5
    clock_period_s: float = 0.0
    lockstep_topic: str = ''
    lockstep_reply_topic: str = ''
    reply_timeout_s: float = 5.0
    wait_for_subscribers_s: float = 5.0
    min_subscribers: int = 1
    clock_silent_timeout_s: float = 10.0

    def __post_init__(self):
        if not self.bag:
            raise ParameterError('bag', self.bag, 'must name a bag directory or .mcap file')
        for name, value in (('rate', self.rate), ('start_offset_s', self.start_offset_s),
                            ('preview_s', self.preview_s), ('clock_period_s', self.clock_period_s),
                            ('wait_for_subscribers_s', self.wait_for_subscribers_s),
                            ('clock_silent_timeout_s', self.clock_silent_timeout_s)):
            if not (math.isfinite(value) and value >= 0):
                raise ParameterError(name, value, '>= 0 (finite)')
        if isinstance(self.min_subscribers, bool) or int(self.min_subscribers) != self.min_subscribers \
                or self.min_subscribers < 0:
            raise ParameterError('min_subscribers', self.min_subscribers, 'a whole number >= 0')
        if not math.isfinite(self.stop_offset_s):
            raise ParameterError('stop_offset_s', self.stop_offset_s, 'finite (< 0: to the end)')
        if 0 <= self.stop_offset_s < self.start_offset_s:
            raise ParameterError('stop_offset_s', self.stop_offset_s, f'>= start_offset_s '
                                 f'({self.start_offset_s}) or < 0')
        if not (math.isfinite(self.reply_timeout_s) and self.reply_timeout_s > 0):
            raise ParameterError('reply_timeout_s', self.reply_timeout_s, '> 0')
        if bool(self.lockstep_topic) != bool(self.lockstep_reply_topic):
            raise ParameterError('lockstep_reply_topic', self.lockstep_reply_topic,
                                 'set together with lockstep_topic')
        if self.lockstep_topic and self.topics and self.lockstep_topic not in self.topics:
            raise ParameterError('lockstep_topic', self.lockstep_topic, f'one of the played topics '
                                 f'({", ".join(self.topics)})')
        if rig.CLOCK in self.topics:
            raise ParameterError('topics', list(self.topics), f'must not contain {rig.CLOCK}: the replay '
                                 f'publishes its own clock (publish_clock) or follows another node\'s')

    @property
    def start_offset_ns(self) -> int:
        return round(self.start_offset_s * NS_PER_S)

    @property
    def stop_offset_ns(self) -> int | None:
        return None if self.stop_offset_s < 0 else round(self.stop_offset_s * NS_PER_S)

    def published_name(self, topic: str) -> str:
        return dict(self.remap).get(topic, topic)
