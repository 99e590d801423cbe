"""The user's-mistake error of every rig package and the range checks that raise it."""

from __future__ import annotations

import math

#: exit codes of every rig node and tool: 0 done, 2 a user's mistake (bad parameter), 3 a runtime failure,
#: 4 the run completed but a second publisher sent on a rig topic the node reads (skyhook_common.publishers)
EXIT_BAD_PARAMETER = 2
EXIT_RUNTIME_FAILURE = 3
EXIT_SECOND_PUBLISHER = 4


class ParameterError(ValueError):
    """A model, road, law, delay or node parameter is outside its allowed range.

    Its message is the one line a node prints before it exits with code 2.
    """

    def __init__(self, name: str, value, allowed: str):
        self.name = name
        self.value = value
        self.allowed = allowed
        super().__init__(f"parameter '{name}' = {value!r} is invalid: {allowed}")


def require_positive(name: str, value: float) -> float:
    """Return value as float if it is finite and > 0, else raise ParameterError."""
    value = _as_float(name, value)
    if not value > 0.0:
        raise ParameterError(name, value, 'must be a finite number > 0')
    return value


def require_non_negative(name: str, value: float) -> float:
    """Return value as float if it is finite and >= 0, else raise ParameterError."""
    value = _as_float(name, value)
    if not value >= 0.0:
        raise ParameterError(name, value, 'must be a finite number >= 0')
    return value


def _as_float(name: str, value) -> float:
    if isinstance(value, bool):
        raise ParameterError(name, value, 'must be a number')
    try:
        result = float(value)
    except (TypeError, ValueError):
        raise ParameterError(name, value, 'must be a number') from None
    if not math.isfinite(result):
        raise ParameterError(name, value, 'must be a finite number')
    return result
