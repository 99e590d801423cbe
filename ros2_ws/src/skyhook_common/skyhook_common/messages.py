"""Checks on incoming rig messages and the counters that report rejections (no rclpy).

Works on any object shaped like sensor_msgs/JointState (name, position, velocity, effort,
header.stamp), so the rules are tested without a ROS graph.
"""

from __future__ import annotations

import math
from collections import Counter


def joint_state_problem(msg, expected_names: tuple[str, ...], fields: tuple[str, ...],
                        check_finite: bool = True) -> str | None:
    """Why a JointState-shaped message is unusable, or None if it is fine.

    Args:
        msg: the message.
        expected_names: the joint names it must carry, in order.
        fields: the array fields that must hold one (finite) value per joint.
        check_finite: also require finite values (a caller that tests them itself passes False).
    Returns:
        A short reason ('wrong_names', 'wrong_length:<field>', 'not_finite:<field>') or None.
    """
    if tuple(msg.name) != expected_names:
        return 'wrong_names'
    n = len(expected_names)
    for field in fields:
        values = getattr(msg, field)
        if len(values) != n:
            return f'wrong_length:{field}'
        if check_finite:
            for value in values:
                if not math.isfinite(value):
                    return f'not_finite:{field}'
    return None


class RejectCounter:
    """Counts rejected messages by topic and reason; says when a log line is due.

    A log line is due for the first rejection of each (topic, reason) and then at most
    once per `log_interval_s` (throttled), so a burst of bad messages cannot flood the log.
    """

    def __init__(self, log_interval_s: float = 2.0):
        self.counts: Counter = Counter()
        self._log_interval_s = log_interval_s
        self._last_log_s: dict = {}

    def reject(self, topic: str, reason: str, now_s: float) -> bool:
        """Count one rejection; return True if it should be logged now."""
        key = (topic, reason)
        self.counts[key] += 1
        last = self._last_log_s.get(key)
        if last is None or now_s - last >= self._log_interval_s:
            self._last_log_s[key] = now_s
            return True
        return False

    @property
    def total(self) -> int:
        return sum(self.counts.values())

    def as_key_values(self) -> list[tuple[str, str]]:
        """('rejected <topic> <reason>', count) pairs, for diagnostics."""
        return [(f'rejected {topic} {reason}', str(count)) for (topic, reason), count in sorted(self.counts.items())]
