"""Controller regression: the damper commands of two bags, aligned on their stamps (no rclpy).

The check behind `bag_compare`: a controller under test answers the states of a recorded
bag, and its commands must equal the recorded ones, step for step (bitwise by default).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

from skyhook_common import topics as rig
from skyhook_common.stamps import NS_PER_S

from .errors import BagError
from .message_types import leading_time_ns
from .reader import BagReader


@dataclass(frozen=True)
class Command:
    """One damper command: its stamp (ns) and values (effort then velocity)."""

    stamp_ns: int
    values: tuple[float, ...]


@dataclass(frozen=True)
class Mismatch:
    """A step where the two runs differ: values None where one run has no command."""

    stamp_ns: int
    expected: tuple[float, ...] | None
    actual: tuple[float, ...] | None
    difference: float


@dataclass(frozen=True)
class ComparisonResult:
    """Outcome of compare_commands.

    Attributes:
        compared: stamps present in both runs, within their common stamp range.
        mismatches: steps that differ (value beyond tolerance, or a command missing
            from one run inside the common range), in stamp order.
        max_difference: largest |expected - actual| over the compared steps (inf if a
            command is missing or the value vectors differ in length).
        only_expected, only_actual: commands outside the common stamp range (not
            compared, e.g. a replay with start/stop offsets).
        duplicates: stamps that occur again in a run with different values.
        repeats: commands that come again with the same stamp and values (a controller
            answering a re-sent state): listed, not a failure.
    """

    compared: int
    mismatches: tuple[Mismatch, ...]
    max_difference: float
    only_expected: int = 0
    only_actual: int = 0
    duplicates: int = 0
    repeats: int = 0

    @property
    def ok(self) -> bool:
        return not self.mismatches and self.duplicates == 0 and self.compared > 0

    def summary(self) -> str:
        """The lines the command prints."""
        lines = [f'compared {self.compared} steps: {len(self.mismatches)} mismatched, '
                 f'max difference {self.max_difference:.6g}']
        if self.mismatches:
            m = self.mismatches[0]
            lines.append(f'first mismatch at stamp {m.stamp_ns / NS_PER_S:.9f} s ({m.stamp_ns} ns): '
                         f'expected {_fmt(m.expected)}, actual {_fmt(m.actual)}')
        if self.duplicates:
            lines.append(f'{self.duplicates} stamps occur more than once with different values')
        if self.repeats:
            lines.append(f'{self.repeats} commands repeated unchanged (answers to a re-sent state)')
        if self.only_expected or self.only_actual:
            lines.append(f'outside the common stamp range (not compared): {self.only_expected} expected, '
                         f'{self.only_actual} actual')
        if self.compared == 0:
            lines.append('no common stamps: nothing compared')
        return '\n'.join(lines)


def _fmt(values) -> str:
    return 'missing' if values is None else '[' + ', '.join(f'{v:.17g}' for v in values) + ']'


def compare_commands(expected: Iterable[Command], actual: Iterable[Command],
                     tolerance: float = 0.0) -> ComparisonResult:
    """Compare two command sequences aligned on their stamps.

    Args:
        expected, actual: the recorded and the new commands.
        tolerance: largest |difference| still counted as equal (>= 0; 0: bitwise).

    Raises:
        ValueError: tolerance is negative or not a number.
    """
    if not (tolerance >= 0):
        raise ValueError(f'tolerance {tolerance} must be >= 0')
    exp, dup_e, rep_e = _by_stamp(expected)
    act, dup_a, rep_a = _by_stamp(actual)
    if not exp or not act:
        return ComparisonResult(0, (), 0.0, len(exp), len(act), dup_e + dup_a, rep_e + rep_a)
    lo = max(min(exp), min(act))
    hi = min(max(exp), max(act))
    mismatches = []
    max_diff = 0.0
    compared = 0
    for stamp in sorted(set(exp) | set(act)):
        if not lo <= stamp <= hi:
            continue
        e, a = exp.get(stamp), act.get(stamp)
        if e is None or a is None or len(e) != len(a):
            diff = math.inf
        else:
            compared += 1
            diff = max((abs(x - y) if not (math.isnan(x) and math.isnan(y)) else 0.0
                        for x, y in zip(e, a)), default=0.0)
            if math.isnan(diff):
                diff = math.inf
        max_diff = max(max_diff, diff)
        if diff > tolerance:
            mismatches.append(Mismatch(stamp, e, a, diff))
    only_e = sum(1 for s in exp if not lo <= s <= hi)
    only_a = sum(1 for s in act if not lo <= s <= hi)
    return ComparisonResult(compared, tuple(mismatches), max_diff, only_e, only_a, dup_e + dup_a, rep_e + rep_a)


def _by_stamp(commands: Iterable[Command]) -> tuple[dict[int, tuple[float, ...]], int, int]:
    """Commands by stamp, the stamps that came again changed, and those repeated unchanged."""
    out: dict[int, tuple[float, ...]] = {}
    duplicates = repeats = 0
    for c in commands:
        if c.stamp_ns in out:
            if out[c.stamp_ns] == c.values:
                repeats += 1
                continue
            duplicates += 1
        out[c.stamp_ns] = c.values
    return out, duplicates, repeats


def read_commands(bag_path: str, topic: str = rig.DAMPER_COMMAND, namespace: str | None = None) -> list[Command]:
    """The commands of a bag: JointState effort then velocity, keyed by header.stamp.

    `topic` is a rig name in the bag's rig (of `namespace`; None: the one rig the bag holds).

    Raises:
        BagError: the bag cannot be read, lacks the topic or it is not a JointState.
    """
    with BagReader(bag_path, namespace) as reader:
        info = reader.topics.get(topic)
        if info is None:
            raise BagError(f'bag {bag_path} has no topic {topic} '
                           f'(it has: {", ".join(sorted(reader.topics)) or "none"})')
        if info.msgtype != 'sensor_msgs/msg/JointState':
            raise BagError(f'type mismatch: {topic} in {bag_path} is {info.msgtype}, '
                           f'expected sensor_msgs/msg/JointState')
        out = []
        for message in reader.messages([topic]):
            msg = reader.decode(message)
            out.append(Command(leading_time_ns(message.data),
                               tuple(float(v) for v in (*msg.effort, *msg.velocity))))
        return out
