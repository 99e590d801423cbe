"""Publishers' offered QoS as rosbag2 version 9 stores it in metadata.yaml and the MCAP channels."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import yaml

from skyhook_common.stamps import NS_PER_S

from .errors import BagError
from .metadata import INFINITE_NS


@dataclass(frozen=True)
class OfferedQos:
    """A publisher's offered QoS, as rosbag2 version 9 stores it.

    Policies are rosbag2's lower-case names ('reliable', 'keep_last', 'unknown', ...);
    durations are ns, INFINITE_NS for infinite.
    """

    history: str = 'unknown'
    depth: int = 0
    reliability: str = 'reliable'
    durability: str = 'volatile'
    deadline_ns: int = INFINITE_NS
    lifespan_ns: int = INFINITE_NS
    liveliness: str = 'automatic'
    liveliness_lease_duration_ns: int = INFINITE_NS
    avoid_ros_namespace_conventions: bool = False

    def to_dict(self) -> dict:
        """The rosbag2 version 9 mapping (durations as sec/nsec)."""
        def duration(ns: int) -> dict:
            sec, nsec = divmod(int(ns), NS_PER_S)
            return {'sec': sec, 'nsec': nsec}
        return {'history': self.history, 'depth': int(self.depth), 'reliability': self.reliability,
                'durability': self.durability, 'deadline': duration(self.deadline_ns),
                'lifespan': duration(self.lifespan_ns), 'liveliness': self.liveliness,
                'liveliness_lease_duration': duration(self.liveliness_lease_duration_ns),
                'avoid_ros_namespace_conventions': bool(self.avoid_ros_namespace_conventions)}

    @classmethod
    def from_dict(cls, item: Mapping) -> OfferedQos:
        """Inverse of to_dict."""
        def ns(d: Mapping) -> int:
            return int(d['sec']) * NS_PER_S + int(d['nsec'])
        return cls(str(item['history']), int(item['depth']), str(item['reliability']),
                   str(item['durability']), ns(item['deadline']), ns(item['lifespan']),
                   str(item['liveliness']), ns(item['liveliness_lease_duration']),
                   bool(item['avoid_ros_namespace_conventions']))


def qos_yaml(profiles: Sequence[OfferedQos]) -> str:
    """The offered_qos_profiles string of an MCAP channel's metadata (rosbag2's form)."""
    if not profiles:
        return ''
    return yaml.safe_dump([p.to_dict() for p in profiles], sort_keys=False).strip()


def parse_qos_yaml(text: str) -> tuple[OfferedQos, ...]:
    """Inverse of qos_yaml; rosbag2's older integer policies are left as their numbers."""
    if not text:
        return ()
    try:
        return tuple(OfferedQos.from_dict(item) for item in yaml.safe_load(text) or ())
    except (yaml.YAMLError, KeyError, TypeError, ValueError) as exc:
        raise BagError(f'offered_qos_profiles do not parse: {exc}') from None
