"""`bag_compare EXPECTED ACTUAL`: the controller regression check.

Aligns the two bags' /damper/command messages on header.stamp and compares effort [F]
and velocity [vr]; prints the first mismatch, the number of mismatched steps and the
largest difference; exit 0 if they agree, 1 if not, 2 if a bag cannot be read.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from skyhook_common import topics as rig

from ..compare import compare_commands, read_commands
from ..errors import BagError


def main(argv: Sequence[str] | None = None) -> int:
    """`bag_compare EXPECTED_BAG ACTUAL_BAG [--topic T] [--tolerance X]`."""
    parser = argparse.ArgumentParser(
        prog='bag_compare',
        description='Compare the damper commands of two bags, aligned on header.stamp.')
    parser.add_argument('expected', help='bag with the recorded (reference) commands')
    parser.add_argument('actual', help='bag with the commands of the controller under test')
    parser.add_argument('--topic', default=rig.DAMPER_COMMAND, help='command topic in both bags')
    parser.add_argument('--actual-topic', default=None, help='command topic in ACTUAL if different')
    parser.add_argument('--namespace', default=None,
                        help='namespace of the rig in a bag of several namespaced rigs (default: the one each bag '
                             'holds; "/" the root)')
    parser.add_argument('--tolerance', type=float, default=0.0,
                        help='largest |difference| counted as equal (default 0: bitwise)')
    args = parser.parse_args(argv)
    try:
        expected = read_commands(args.expected, args.topic, args.namespace)
        actual = read_commands(args.actual, args.actual_topic or args.topic, args.namespace)
        result = compare_commands(expected, actual, args.tolerance)
    except (BagError, ValueError) as exc:
        print(f'bag_compare: {exc}', file=sys.stderr)
        return 2
    print(result.summary())
    return 0 if result.ok else 1


if __name__ == '__main__':
    sys.exit(main())
