"""Declarative node parameters: one spec per node, from which declaration, validation and docs come.

A `Parameter` says what a ROS parameter is (name, default, unit, allowed range or
choices, description, read-only); a node's `ParameterSpec` declares them all on the
node in one loop and checks each value, so a bad value is one line naming the parameter
and what is allowed (ParameterError, exit code 2). `ParameterSpec.markdown()` renders the
table that docs/nodes/<node>.md shows (scripts/render_docs.py writes it). No rclpy import:
`declare` takes the node and builds descriptors through it.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable
from dataclasses import dataclass

from .errors import ParameterError


@dataclass(frozen=True)
class Parameter:
    """One ROS parameter of a node.

    Attributes:
        name: the parameter's name (dotted for a group, e.g. stepped_sine.freqs_hz).
        default: its default (bool, int, float, str or a list of them).
        description: what it is, for `ros2 param describe` and the docs.
        unit: SI unit of the value ('' if none).
        choices: the allowed strings, if it is a choice.
        minimum, maximum: bounds of a number (or of each element of a list); None = open.
        exclusive_minimum, exclusive_maximum: the bound itself is not allowed.
        infinite_as_zero: the library's value for 0 is infinity (e.g. "0 = no end").
        read_only: read at start-up only: `ros2 param set` is refused (rclpy's read-only
            descriptor). False: settable at run time, checked as at start-up and applied by
            the node (node_support.LiveParameters).
        checked_by: where a rule the spec cannot express is checked (shown in the docs).
    """

    name: str
    default: object
    description: str
    unit: str = ''
    choices: tuple[str, ...] = ()
    minimum: float | None = None
    maximum: float | None = None
    exclusive_minimum: bool = False
    exclusive_maximum: bool = False
    infinite_as_zero: bool = False
    read_only: bool = True
    checked_by: str = ''

    @property
    def type_name(self) -> str:
        default = self.default
        if isinstance(default, (list, tuple)):
            inner = type(default[0]).__name__ if default else 'str'
            return f'{inner}[]'
        return type(default).__name__

    def allowed(self) -> str:
        """The allowed values in words ('' when anything of the type goes)."""
        if self.choices:
            return 'one of ' + ', '.join(self.choices)
        low = None if self.minimum is None else f'{">" if self.exclusive_minimum else ">="} {self.minimum:g}'
        high = None if self.maximum is None else f'{"<" if self.exclusive_maximum else "<="} {self.maximum:g}'
        if low and high:
            return (f'{"(" if self.exclusive_minimum else "["}{self.minimum:g}, {self.maximum:g}'
                    f'{")" if self.exclusive_maximum else "]"}')
        return low or high or self.checked_by

    def check(self, value):
        """The value, converted to the default's type, if it is allowed; else ParameterError."""
        if isinstance(self.default, (list, tuple)):
            if not isinstance(value, (list, tuple)):
                raise ParameterError(self.name, value, f'must be a list ({self.type_name})')
            return tuple(self._check_scalar(v, self.default[0] if self.default else '') for v in value)
        value = self._check_scalar(value, self.default)
        if self.infinite_as_zero and value == 0.0:
            return math.inf
        return value

    def _check_scalar(self, value, like):
        if isinstance(like, bool):
            if not isinstance(value, bool):
                raise ParameterError(self.name, value, 'must be true or false')
            return value
        if isinstance(like, str):
            if not isinstance(value, str):
                raise ParameterError(self.name, value, 'must be a string')
            if self.choices and value not in self.choices:
                raise ParameterError(self.name, value, f'must be {self.allowed()}')
            return value
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParameterError(self.name, value, 'must be a number')
        if isinstance(like, int):
            if isinstance(value, float) and not value.is_integer():
                raise ParameterError(self.name, value, 'must be a whole number')
            value = int(value)
        else:
            value = float(value)
            if not math.isfinite(value):
                raise ParameterError(self.name, value, 'must be a finite number')
        if not self._in_range(value):
            raise ParameterError(self.name, value, f'must be {self.allowed()}')
        return value

    def _in_range(self, value) -> bool:
        if self.minimum is not None and (value < self.minimum or (self.exclusive_minimum and value == self.minimum)):
            return False
        return not (self.maximum is not None
                    and (value > self.maximum or (self.exclusive_maximum and value == self.maximum)))


class ParameterSpec:
    """The parameters of one node, declared, checked and documented from one list.

    Args:
        node_name: the node's default name (its section in a parameter file).
        parameters: its parameters (names must be unique).
    """

    def __init__(self, node_name: str, parameters: Iterable[Parameter]):
        self.node_name = node_name
        self.parameters = tuple(parameters)
        names = [p.name for p in self.parameters]
        duplicates = sorted({n for n in names if names.count(n) > 1})
        if duplicates:
            raise ValueError(f'{node_name}: parameters declared twice: {", ".join(duplicates)}')
        self._by_name = dict(zip(names, self.parameters))

    @property
    def names(self) -> tuple[str, ...]:
        """The parameters' names, in declaration order."""
        return tuple(self._by_name)

    def get(self, name: str) -> Parameter | None:
        """The parameter of that name, or None."""
        return self._by_name.get(name)

    def declare(self, node) -> dict:
        """Declare every parameter on `node` (an rclpy Node) and return {name: checked value}.

        Typing is dynamic, so `-p freq_hz:=2` (an integer) is accepted for a float; the check
        converts it. The first invalid value raises ParameterError.
        """
        from rcl_interfaces.msg import ParameterDescriptor

        values = {}
        for parameter in self.parameters:
            descriptor = ParameterDescriptor(description=_description_line(parameter), dynamic_typing=True,
                                             read_only=parameter.read_only)
            default = parameter.default
            if isinstance(default, tuple):
                default = list(default)
            value = node.declare_parameter(parameter.name, default, descriptor).value
            values[parameter.name] = parameter.check(value)
        return values

    def check(self, values: dict) -> dict:
        """{name: checked value} of the given values, defaults for the others (no ROS node)."""
        unknown = sorted(set(values) - set(self._by_name))
        if unknown:
            raise ParameterError(unknown[0], values[unknown[0]], f'is not a parameter of {self.node_name}')
        return {p.name: p.check(values.get(p.name, p.default)) for p in self.parameters}

    def markdown(self) -> str:
        """The parameter table of the docs, one row per parameter."""
        rows = ['| parameter | type | default | unit | allowed | description |', '|---|---|---|---|---|---|']
        for p in self.parameters:
            default = p.default
            if isinstance(default, bool):
                default = str(default).lower()
            elif isinstance(default, (list, tuple)):
                default = '[' + ', '.join(_scalar_text(v) for v in default) + ']'
            else:
                default = _scalar_text(default)
            text = (p.description + (' (0 = no end)' if p.infinite_as_zero else '')
                    + ('; settable at run time' if not p.read_only else ''))
            rows.append(f'| `{p.name}` | {p.type_name} | `{default}` | {p.unit} | {p.allowed()} | '
                        f'{text.replace("|", "/")} |')
        return '\n'.join(rows) + '\n'


def _scalar_text(value) -> str:
    return repr(value) if isinstance(value, (str, float)) else str(value)


def _description_line(parameter: Parameter) -> str:
    parts = [parameter.description]
    if parameter.unit:
        parts.append(f'unit {parameter.unit}')
    if parameter.allowed():
        parts.append(parameter.allowed())
    return '; '.join(parts)


def dataclass_parameters(cls, describe: dict[str, Parameter | str], prefix: str = '',
                         checked_by: str = '') -> list[Parameter]:
    """Parameters for the init fields of a parameter dataclass (its defaults), under `prefix`.

    `describe` maps a field to its description, or to a Parameter whose unit, range and
    choices are used (its name and default come from the dataclass). An infinite float
    default is declared as 0.0 meaning none. The dataclass itself still validates the
    whole (the `checked_by` note in the docs).
    """
    out = []
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        default = f.default
        if isinstance(default, tuple):
            default = tuple(float(v) if isinstance(v, int) else v for v in default)
        template = describe.get(f.name, '')
        if not isinstance(template, Parameter):
            template = Parameter(f.name, default, template)
        infinite = isinstance(default, float) and math.isinf(default)
        out.append(dataclasses.replace(template, name=prefix + f.name, default=0.0 if infinite else default,
                                       infinite_as_zero=infinite or template.infinite_as_zero,
                                       checked_by=template.checked_by or checked_by))
    return out
