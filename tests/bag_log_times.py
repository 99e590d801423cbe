"""Checks of a bag's log times against docs/recording.md's rules, read with rosbags (and mcap for the order).

- A message with a header (its type's first field a std_msgs/Header) is logged at its
  header.stamp; a stamp of 0 is t = 0 on the rig's streams and unset on /diagnostics and
  non-rig topics, where it is logged at the sim time of its receipt (a /clock value).
- /clock is logged at its clock value.
- Per topic, in the order the messages were received (the file order), log times never go
  back; on /diagnostics, which several nodes publish on their own sim time, per node.
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

from mcap.reader import NonSeekingReader
from rosbags.rosbag2 import Reader as RosbagsReader
from rosbags.typesys import Stores, get_typestore

from skyhook_common import topics as rig

STORE = get_typestore(Stores.ROS2_JAZZY)
# Rig topics every message of which is stamped at its sim time (design.md's stamp table).
TIMED_TOPICS = {rig.ROAD_PROFILE, rig.PLANT_STATE, rig.PLANT_SIGNALS, rig.DAMPER_COMMAND,
                rig.ANALYSIS_TRANSMISSIBILITY, rig.ANALYSIS_RIDE, rig.DWELL_VERDICT}


def has_header(msgtype: str) -> bool:
    fields = STORE.fielddefs[msgtype][1]
    return bool(fields) and fields[0][1][0] == 2 and fields[0][1][1] == 'std_msgs/msg/Header'


def stamp_ns(msg) -> int:
    stamp = msg.clock if hasattr(msg, 'clock') else msg.header.stamp
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def read_bag(bag: Path) -> dict[str, list[tuple[int, object]]]:
    """{topic: [(log time ns, decoded message), ...]} in log-time order, read with rosbags."""
    out = defaultdict(list)
    with RosbagsReader(bag) as reader:
        for connection, log_time_ns, raw in reader.messages():
            out[connection.topic].append((log_time_ns, STORE.deserialize_cdr(raw, connection.msgtype)))
    return dict(out)


def publisher_key(topic: str, msg) -> str:
    """Who sent it: the topic, and for /diagnostics the node's status name."""
    return f'{topic} {msg.status[0].name}' if topic == rig.DIAGNOSTICS and msg.status else topic


def log_time_problems(bag: Path, limit: int = 10) -> list[str]:
    """What breaks the rules above (at most `limit` lines per rule); [] for a bag that keeps them."""
    problems: dict[str, list[str]] = defaultdict(list)

    def problem(rule: str, text: str) -> None:
        if len(problems[rule]) < limit:
            problems[rule].append(text)

    messages = read_bag(bag)
    clocks = {stamp_ns(msg) for _, msg in messages.get(rig.CLOCK, [])} | {0}
    with RosbagsReader(bag) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
    for topic, logged in messages.items():
        if topic == rig.CLOCK:
            for t, msg in logged:
                if t != stamp_ns(msg):
                    problem('clock', f'/clock {stamp_ns(msg)} logged at {t}')
        elif has_header(types[topic]):
            for t, msg in logged:
                s = stamp_ns(msg)
                if s == 0 and topic not in TIMED_TOPICS:
                    if t not in clocks:
                        problem('unset stamp', f'{topic}: stamp 0 logged at {t}, not at a /clock value')
                elif t != s:
                    problem('stamp', f'{topic}: stamped {s} logged at {t}')
    last: dict[str, tuple[int, int]] = {}
    mcap_file = next(Path(bag).glob('*.mcap'))
    with open(mcap_file, 'rb') as handle:
        for _, channel, message in NonSeekingReader(handle).iter_messages(log_time_order=False):
            key = channel.topic
            if key == rig.DIAGNOSTICS:
                key = publisher_key(key, STORE.deserialize_cdr(message.data, types[key]))
            previous = last.get(key)
            if previous is not None and message.log_time < previous[0]:
                problem('order', f'{key}: message {previous[1] + 1} logged at {message.log_time}, '
                                 f'before the one received before it ({previous[0]})')
            last[key] = (message.log_time, previous[1] + 1 if previous else 0)
    return [line for lines in problems.values() for line in lines]
