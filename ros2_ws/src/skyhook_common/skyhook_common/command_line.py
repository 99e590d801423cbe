"""The rig's command-line tools' argument parser: a bad argument is one line, exit 2 (no rclpy)."""

from __future__ import annotations

import argparse
import sys


class UsageError(Exception):
    """An argument argparse itself rejects (unknown option, not a number)."""


class OneLineParser(argparse.ArgumentParser):
    """argparse that raises UsageError instead of printing its usage and exiting, so the tool
    prints the one line `PROG: error: ...` and exits with EXIT_BAD_PARAMETER itself."""

    def error(self, message):
        raise UsageError(message)

    def parse_or_report(self, argv=None):
        """The parsed arguments, or None after printing `PROG: error: ...` (the caller exits 2)."""
        try:
            return self.parse_args(argv)
        except UsageError as err:
            print(f'{self.prog}: error: {err}', file=sys.stderr)
            return None
