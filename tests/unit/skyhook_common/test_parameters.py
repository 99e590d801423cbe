"""Parameter specs: checks against their declared ranges, one-line errors, the rendered table."""

from __future__ import annotations

import math
from dataclasses import dataclass

import pytest

from skyhook_common.errors import ParameterError
from skyhook_common.parameters import Parameter, ParameterSpec, dataclass_parameters


@dataclass(frozen=True)
class Road:
    freq_hz: float = 1.0
    duration_s: float = math.inf


SPEC = ParameterSpec('node', [
    Parameter('period_s', 0.001, 'control period', 's', minimum=0.0, exclusive_minimum=True),
    Parameter('steps', 2, 'sub-steps', minimum=1),
    Parameter('mode', 'a', 'mode', choices=('a', 'b')),
    Parameter('fraction', 0.5, 'share', minimum=0.0, maximum=1.0, exclusive_maximum=True),
    Parameter('on', True, 'switch'),
    Parameter('freqs_hz', (1.0,), 'frequencies', 'Hz', minimum=0.0, exclusive_minimum=True),
])


def test_defaults_pass_and_integers_are_accepted_for_floats():
    values = SPEC.check({'period_s': 1, 'freqs_hz': [1, 2]})
    assert values['period_s'] == 1.0 and isinstance(values['period_s'], float)
    assert values['freqs_hz'] == (1.0, 2.0) and values['steps'] == 2 and values['on'] is True


@pytest.mark.parametrize('name, value, allowed', [
    ('period_s', 0.0, '> 0'), ('period_s', -1.0, '> 0'), ('period_s', math.nan, 'finite'),
    ('steps', 0, '>= 1'), ('steps', 2.5, 'whole number'), ('mode', 'c', 'one of a, b'),
    ('fraction', 1.0, '[0, 1)'), ('fraction', -0.1, '[0, 1)'), ('on', 1, 'true or false'),
    ('freqs_hz', [1.0, 0.0], '> 0'), ('freqs_hz', 3.0, 'list'), ('period_s', 'fast', 'number'),
    ('period_s', True, 'number')])
def test_a_bad_value_is_one_line_naming_the_parameter_and_what_is_allowed(name, value, allowed):
    with pytest.raises(ParameterError) as info:
        SPEC.check({name: value})
    message = str(info.value)
    assert f"'{name}'" in message and allowed in message and '\n' not in message


def test_an_unknown_name_is_refused():
    with pytest.raises(ParameterError, match="'stpes'.*not a parameter of node"):
        SPEC.check({'stpes': 3})


def test_duplicate_names_are_a_bug_of_the_spec():
    with pytest.raises(ValueError, match='declared twice: a'):
        ParameterSpec('n', [Parameter('a', 1, ''), Parameter('a', 2, '')])


def test_dataclass_fields_become_parameters_with_infinity_as_zero():
    params = {p.name: p for p in dataclass_parameters(Road, {}, prefix='harmonic.')}
    assert params['harmonic.duration_s'].default == 0.0
    assert params['harmonic.duration_s'].check(0.0) == math.inf
    assert params['harmonic.duration_s'].check(5.0) == 5.0
    assert params['harmonic.freq_hz'].default == 1.0


def test_the_table_has_one_row_per_parameter_with_its_range_and_unit():
    rows = SPEC.markdown().splitlines()
    assert len(rows) == 2 + len(SPEC.parameters)
    assert '| `period_s` | float | `0.001` | s | > 0 | control period |' in rows
    assert '| `fraction` | float | `0.5` |  | [0, 1) | share |' in rows
    assert '| `freqs_hz` | float[] | `[1.0]` | Hz | > 0 | frequencies |' in rows
