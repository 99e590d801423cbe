"""launch/rig.launch.py's own Python, run without ros2 launch: its arguments, the nodes it builds, their file.

`launch`, `launch_ros` and `ament_index_python` are not on PyPI; small stand-ins that keep
what they are given take their place, so the file's argument handling and node list are
checked here and only the process handling is left to a real launch (docs/testing.md).
"""

from __future__ import annotations

import importlib.util
import sys
import types
from pathlib import Path

import pytest

from skyhook_bringup.rig_plan import LaunchError, load_parameters

LAUNCH_FILE = Path(__file__).resolve().parents[3] / 'ros2_ws' / 'src' / 'skyhook_bringup' / 'launch' / 'rig.launch.py'
CONFIG = LAUNCH_FILE.parents[1] / 'config' / 'paper.yaml'


class Kept:
    """Any launch action: keeps its arguments."""

    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


class LaunchConfiguration:
    def __init__(self, name):
        self.name = name

    def perform(self, context):
        return context.launch_configurations[self.name]


@pytest.fixture()
def launch_file(monkeypatch, tmp_path):
    stand_ins = {
        'launch': {'LaunchDescription': Kept},
        'launch.actions': {name: Kept for name in ('DeclareLaunchArgument', 'EmitEvent', 'LogInfo', 'OpaqueFunction',
                                                   'RegisterEventHandler')},
        'launch.event_handlers': {'OnProcessExit': Kept, 'OnShutdown': Kept},
        'launch.events': {'Shutdown': Kept},
        'launch.substitutions': {'LaunchConfiguration': LaunchConfiguration},
        'launch_ros': {}, 'launch_ros.actions': {'Node': Kept},
        'ament_index_python': {},
        'ament_index_python.packages': {'get_package_share_directory': lambda package: str(LAUNCH_FILE.parents[1])},
    }
    for name, attrs in stand_ins.items():
        module = types.ModuleType(name)
        module.__dict__.update(attrs)
        monkeypatch.setitem(sys.modules, name, module)
    monkeypatch.chdir(tmp_path)
    spec = importlib.util.spec_from_file_location('rig_launch', LAUNCH_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _run(module, **arguments):
    """The nodes the launch would start: (executable -> Node stand-in, merged parameters)."""
    *declared, opaque = module.generate_launch_description().args[0]
    defaults = {a.args[0]: a.kwargs['default_value'] for a in declared}
    assert set(defaults) == {name for name, _, _ in module.ARGUMENTS}
    context = types.SimpleNamespace(launch_configurations={**defaults, **arguments})
    actions = opaque.kwargs['function'](context)
    nodes = {a.kwargs['executable']: a for a in actions if 'executable' in a.kwargs}
    files = {a.kwargs['parameters'][0] for a in nodes.values()}
    assert len(files) == 1, 'one merged parameter file for every node'
    return nodes, load_parameters(Path(files.pop()))


def test_the_default_launch_is_the_main_job_rig(launch_file):
    nodes, params = _run(launch_file)
    assert set(nodes) == {'road_node', 'plant_node', 'controller_node', 'analysis_node'}
    paper = load_parameters(CONFIG)
    assert params['road']['stepped_sine.freqs_hz'] == paper['road']['stepped_sine.freqs_hz']
    controller = params['controller']
    assert (controller['tau_s'], controller['delay_applies_to']) == (0.01, 'relative_velocity')
    assert params['plant']['damper_mode'] == 'force'
    assert params['analysis']['report_dir'].endswith('skyhook_rig_report')


def test_arguments_reach_the_nodes(launch_file, tmp_path):
    nodes, params = _run(launch_file, delay_model='coefficient', tau_s='0.02', record='true',
                         bag=str(tmp_path / 'bag'), freqs_hz='[1.0, 5.0]', dwell_s='4.0', mode='realtime')
    assert 'recorder_node' in nodes
    assert params['recorder']['output'] == str(tmp_path / 'bag')
    assert params['plant']['damper_mode'] == 'semi_active'
    assert params['plant']['mode'] == 'realtime'
    assert params['controller']['tau_s'] == 0.02
    road = params['road']
    assert (road['stepped_sine.freqs_hz'], road['stepped_sine.dwell_s']) == ([1.0, 5.0], [4.0])


def test_the_predictor_gets_the_plants_damper_mode_from_the_plan(launch_file):
    _, params = _run(launch_file, delay_model='coefficient', compensation='predictor')
    controller = params['controller']
    assert (controller['compensation'], controller['compensation_damper_mode']) == ('predictor', 'semi_active')


def test_real_time_arguments_reach_the_loop_nodes_only(launch_file):
    nodes, params = _run(launch_file, rt_priority='50', rt_cpus='0', rt_threads='process', record='true')
    for node in ('road', 'plant', 'controller'):
        assert (params[node]['rt_priority'], params[node]['rt_cpus'], params[node]['rt_threads']) == \
            (50, '0', 'process'), node
    for node in ('recorder', 'analysis'):
        assert not any(name.startswith('rt_') for name in params[node]), node
    _, default = _run(launch_file)
    assert not any(name.startswith('rt_') for values in default.values() for name in values)


def test_the_passive_model_has_no_controller_and_a_harmonic_road_its_frequency(launch_file):
    nodes, params = _run(launch_file, delay_model='passive', profile='harmonic', freq_hz='2.5', duration_s='3.0')
    assert 'controller_node' not in nodes
    assert params['plant']['damper_mode'] == 'passive'
    road = params['road']
    assert (road['profile'], road['harmonic.freq_hz'], road['harmonic.duration_s']) == ('harmonic', 2.5, 3.0)
    assert params['plant']['duration_s'] == 3.0


@pytest.mark.parametrize('argument, value', [('delay_model', 'bogus'), ('observer_transport', 'carrier-pigeon')])
def test_a_bad_argument_is_refused_with_its_name(launch_file, argument, value):
    with pytest.raises(ValueError, match=argument):
        _run(launch_file, **{argument: value})


def test_an_unknown_parameter_in_the_config_is_refused_before_any_node(launch_file, tmp_path):
    config = tmp_path / 'typo.yaml'
    config.write_text(CONFIG.read_text().replace('zeta_max: 0.15', 'zeta_mx: 0.3'))
    with pytest.raises(LaunchError, match=r"typo.yaml: /\*\*: unknown parameter 'zeta_mx' .*'zeta_max'"):
        _run(launch_file, config=str(config))


def test_a_loop_node_that_fails_shuts_the_rig_down_and_says_which(launch_file):
    """OnProcessExit on road, plant and controller: exit 0 changes nothing, exit 4 (a second publisher, the
    run completed) only says so, any other code ends the launch."""
    *declared, opaque = launch_file.generate_launch_description().args[0]
    defaults = {a.args[0]: a.kwargs['default_value'] for a in declared}
    actions = opaque.kwargs['function'](types.SimpleNamespace(launch_configurations=defaults))
    handlers = {}
    for action in actions:
        if action.args and isinstance(action.args[0], Kept) and 'target_action' in action.args[0].kwargs:
            target = action.args[0].kwargs['target_action']
            handlers[target.kwargs['executable']] = action.args[0].kwargs['on_exit']
    assert set(handlers) == {'road_node', 'plant_node', 'controller_node', 'analysis_node'}
    on_exit = handlers['plant_node']
    assert on_exit(types.SimpleNamespace(returncode=0), None) is None
    log, shutdown = on_exit(types.SimpleNamespace(returncode=2), None)
    assert log.kwargs['msg'] == 'error: plant exited with code 2: stopping the rig (see its output above)'
    assert shutdown.kwargs['event'].kwargs['reason'].startswith('plant exited with code 2')
    [log] = on_exit(types.SimpleNamespace(returncode=4), None)
    assert log.kwargs['msg'].startswith('error: plant saw a second publisher on a rig topic (exit 4; '), log.kwargs


def test_live_view_starts_the_live_view_beside_the_rig_with_its_port(launch_file):
    nodes, params = _run(launch_file)
    assert 'live_view_node' not in nodes
    for argument, port in (('true', 8765), ('9000', 9000)):
        nodes, params = _run(launch_file, live_view=argument)
        live_view = nodes['live_view_node']
        assert live_view.kwargs['parameters'][1] == {'port': port, 'use_sim_time': True}
        assert 'live_view' not in params, 'not a node of the plan: no reader counts, no section'
        assert {'road_node', 'plant_node', 'controller_node', 'analysis_node'} < set(nodes)
    with pytest.raises(ValueError, match='live_view'):
        _run(launch_file, live_view='eighty')


def test_live_view_of_a_recording_rig_is_served_by_the_recorder(launch_file):
    nodes, params = _run(launch_file, record='true', bag='bag')
    assert params['recorder'].get('live_view_port', -1) == -1, 'no live view unless asked'
    nodes, params = _run(launch_file, record='true', bag='bag', live_view='9000')
    assert 'live_view_node' not in nodes and 'recorder_node' in nodes
    assert params['recorder']['live_view_port'] == 9000
    assert 'live_view' not in params


def test_a_namespace_moves_every_node_and_remaps_the_clock_inside_it(launch_file):
    import yaml
    nodes, _ = _run(launch_file)
    assert all('namespace' not in node.kwargs and 'remappings' not in node.kwargs for node in nodes.values())
    *declared, opaque = launch_file.generate_launch_description().args[0]
    defaults = {a.args[0]: a.kwargs['default_value'] for a in declared}
    context = types.SimpleNamespace(launch_configurations={**defaults, 'namespace': 'rig2', 'record': 'true'})
    actions = opaque.kwargs['function'](context)   # (_run would read the file back by bare node names)
    nodes = {a.kwargs['executable']: a for a in actions if 'executable' in a.kwargs}
    assert set(nodes) == {'recorder_node', 'road_node', 'plant_node', 'controller_node', 'analysis_node'}
    for node in nodes.values():
        assert node.kwargs['namespace'] == '/rig2'
        assert node.kwargs['remappings'] == [('/clock', '/rig2/clock')]
    document = yaml.safe_load(Path(nodes['plant_node'].kwargs['parameters'][0]).read_text())
    assert set(document) == {'/rig2/recorder', '/rig2/controller', '/rig2/analysis', '/rig2/road', '/rig2/plant'}


def test_what_is_not_given_comes_from_the_config_file_or_preset(launch_file):
    """The launch arguments left out do not shadow the file's values (a preset's delay model and tau)."""
    _, params = _run(launch_file, config='compensation')
    controller = params['controller']
    assert (controller['delay_applies_to'], controller['tau_s'], controller['compensation'],
            controller['compensation_road']) == ('command', 0.02, 'predictor', 'held')
    assert params['plant']['damper_mode'] == 'force' and params['plant']['mode'] == 'lockstep'
    _, overridden = _run(launch_file, config='compensation', tau_s='0.01', compensation='none',
                         delay_model='paper')
    controller = overridden['controller']
    assert (controller['delay_applies_to'], controller['tau_s'], controller['compensation']) == \
        ('relative_velocity', 0.01, 'none')
