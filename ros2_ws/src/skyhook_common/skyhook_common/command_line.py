"""The rig's command-line tools' argument parser: a bad argument is one line, exit 2 (no rclpy)."""

from __future__ import annotations

import argparse


class UsageError(Exception):
    """An argument argparse itself rejects (unknown option, not a number)."""


class OneLineParser(argparse.ArgumentParser):
    """argparse that raises UsageError instead of printing its usage and exiting, so the tool
    prints the one line `PROG: error: ...` and exits with EXIT_BAD_PARAMETER itself."""

    def error(self, message):
        raise UsageError(message)
