"""`bag_rebuild BAG`: complete a bag whose recorder was killed.

Rewrites the .mcap up to its last complete chunk with a summary and writes metadata.yaml.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from ..errors import BagError
from ..rebuild import rebuild_bag


def main(argv: Sequence[str] | None = None) -> int:
    """`bag_rebuild BAG [--force]`."""
    parser = argparse.ArgumentParser(
        prog='bag_rebuild',
        description='Complete a bag whose recorder was killed: rewrite its .mcap up to the last '
                    'complete chunk and write metadata.yaml.')
    parser.add_argument('bag', help='bag directory (or its .mcap file)')
    parser.add_argument('--force', action='store_true', help='rebuild even if metadata.yaml exists')
    args = parser.parse_args(argv)
    try:
        result = rebuild_bag(args.bag, force=args.force)
    except BagError as exc:
        print(f'bag_rebuild: {exc}', file=sys.stderr)
        return 2
    print(result.message)
    return 0


if __name__ == '__main__':
    sys.exit(main())
