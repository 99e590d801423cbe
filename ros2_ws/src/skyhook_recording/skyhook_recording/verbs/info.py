"""`bag_info BAG`: a bag's topics, types, counts and duration (like `ros2 bag info`)."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field

from skyhook_common.stamps import NS_PER_S

from ..errors import BagError
from ..metadata import read_metadata_file
from ..reader import BagReader


@dataclass(frozen=True)
class BagSummary:
    """What bag_info prints."""

    path: str
    duration_s: float
    start_s: float
    message_count: int
    topics: list[tuple[str, str, int]] = field(default_factory=list)
    complete: bool = True
    rig_namespace: str | None = ''    # the namespace of the bag's rig ('' the root; None: several)


def bag_summary(path: str) -> BagSummary:
    """Topics, types and counts of a bag.

    Raises:
        BagError: unreadable bag.
    """
    with BagReader(path, rig_names=False) as reader:
        topics = [(t.name, t.msgtype, t.message_count) for t in reader.topics.values()]
        try:
            read_metadata_file(path)
            complete = True
        except BagError:
            complete = False
        return BagSummary(path, (reader.end_time_ns - reader.start_time_ns) / NS_PER_S,
                          reader.start_time_ns / NS_PER_S, reader.message_count, topics, complete,
                          reader.rig_namespace)


def main(argv: Sequence[str] | None = None) -> int:
    """`bag_info BAG`."""
    parser = argparse.ArgumentParser(prog='bag_info', description='Show a bag\'s topics and counts.')
    parser.add_argument('bag')
    args = parser.parse_args(argv)
    try:
        s = bag_summary(args.bag)
    except BagError as exc:
        print(f'bag_info: {exc}', file=sys.stderr)
        return 2
    print(f'bag:        {s.path}{"" if s.complete else "  (no metadata.yaml)"}')
    print(f'duration:   {s.duration_s:.9f} s')
    print(f'start:      {s.start_s:.9f} s')
    print(f'messages:   {s.message_count}')
    if s.rig_namespace != '':
        print(f'rig:        {s.rig_namespace or "several namespaces"}')
    width = max((len(t[0]) for t in s.topics), default=5)
    for name, msgtype, count in s.topics:
        print(f'  {name:<{width}}  {msgtype:<36} {count}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
