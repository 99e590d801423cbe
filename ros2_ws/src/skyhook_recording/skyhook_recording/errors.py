"""The one error of the bag code: a bag that cannot be written, read or repaired as asked."""

from __future__ import annotations


class BagError(Exception):
    """A bag cannot be written, read or repaired (the message names the path and why)."""
