"""Every declared parameter of every node, given a value its spec does not allow, is refused at start-up.

One invalid value per parameter, made from its spec (below the minimum, above the
maximum, not one of the choices, or the wrong type where anything of the type goes);
the other parameters valid. The node must exit 2 with one line naming the parameter,
no traceback. The nodes of one spec start a few at a time.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from skyhook_analysis.parameters import ANALYSIS
from skyhook_bringup.node_processes import NodeProcess
from skyhook_common.errors import EXIT_BAD_PARAMETER, ParameterError
from skyhook_controller.parameters import CONTROLLER
from skyhook_plant.parameters import PLANT, ROAD
from skyhook_recording.parameters import LIVE_VIEW, RECORDER, REPLAY

pytestmark = pytest.mark.integration

SAMPLE_BAG = 'bags/paper_sample'
NODES = {   # spec, package, executable, valid values of the parameters that have no usable default
    'plant': (PLANT, 'skyhook_plant', 'plant_node', {}),
    'road': (ROAD, 'skyhook_plant', 'road_node', {}),
    'controller': (CONTROLLER, 'skyhook_controller', 'controller_node', {}),
    'analysis': (ANALYSIS, 'skyhook_analysis', 'analysis_node', {}),
    'recorder': (RECORDER, 'skyhook_recording', 'recorder_node', {'output': '{tmp}/bag'}),
    'replay': (REPLAY, 'skyhook_recording', 'replay_node', {'bag': SAMPLE_BAG}),
    'live_view': (LIVE_VIEW, 'skyhook_recording', 'live_view_node', {'port': 0}),
}
AT_ONCE = 4


def invalid_scalar(parameter, like):
    """A value the parameter's check refuses: out of range, not a choice, or of the wrong type."""
    if isinstance(like, bool):
        return 'maybe'
    if isinstance(like, str):
        return 'bogus' if parameter.choices else 5
    if parameter.minimum is not None:
        low = parameter.minimum - 1
        return int(low) if isinstance(like, int) else float(low)
    if parameter.maximum is not None:
        high = parameter.maximum + 1
        return int(high) if isinstance(like, int) else float(high)
    return 'x'


def invalid_value(parameter):
    default = parameter.default
    if isinstance(default, (list, tuple)):
        return [invalid_scalar(parameter, default[0] if default else '')]
    return invalid_scalar(parameter, default)


def test_every_parameter_has_an_invalid_value_its_check_refuses():
    for spec, *_ in NODES.values():
        for parameter in spec.parameters:
            with pytest.raises(ParameterError, match=f"'{parameter.name}'"):
                parameter.check(invalid_value(parameter))


@pytest.mark.parametrize('node', list(NODES))
def test_each_invalid_parameter_is_refused_at_start_up_with_one_line(node, tmp_path):
    spec, package, executable, base = NODES[node]
    root = Path(__file__).resolve().parents[2]
    valid = {k: v.format(tmp=tmp_path) if k == 'output' else str(root / v) if k == 'bag' else v
             for k, v in base.items()}
    failures = []
    cases = [(p.name, invalid_value(p)) for p in spec.parameters]
    for first in range(0, len(cases), AT_ONCE):
        running = []
        for i, (name, value) in enumerate(cases[first:first + AT_ONCE], start=first):
            params = {**valid, name: value}
            running.append((name, value, NodeProcess(package, executable, tmp_path / f'{i}.log', params)))
        for name, value, proc in running:
            code = proc.wait(60.0)
            proc.stop()
            text = proc.log_text()
            errors = [line for line in text.splitlines() if line.startswith('error:')]
            if code != EXIT_BAD_PARAMETER or len(errors) != 1 or f"'{name}'" not in errors[0] or 'Traceback' in text:
                failures.append(f'{name} = {value!r}: exit {code}, {errors or text[-300:]!r}')
    assert not failures, '\n'.join(failures)
