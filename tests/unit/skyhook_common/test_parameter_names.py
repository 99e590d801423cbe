"""The rule for parameter names a node is given but does not declare (skyhook_common.parameter_names)."""

from __future__ import annotations

import pytest
import yaml

from skyhook_analysis.parameters import ANALYSIS
from skyhook_bringup.rig_plan import default_config_path
from skyhook_common import parameter_names as names
from skyhook_common.errors import ParameterError
from skyhook_controller.parameters import CONTROLLER
from skyhook_plant.parameters import PLANT, ROAD
from skyhook_recording.parameters import LIVE_VIEW, RECORDER, REPLAY

SPECS = {'plant': PLANT, 'road': ROAD, 'controller': CONTROLLER, 'recorder': RECORDER, 'replay': REPLAY,
         'analysis': ANALYSIS, 'live_view': LIVE_VIEW}


def test_the_registry_names_every_node_and_its_spec():
    assert set(names.node_names()) == set(SPECS)
    for node, spec in SPECS.items():
        assert set(spec.names) | names.ROS_PARAMETERS <= names.node_parameter_names(node), node
        if node != 'controller':
            assert names.node_parameter_names(node) == set(spec.names) | names.ROS_PARAMETERS, node


def test_the_controller_declares_the_parameters_of_its_law():
    hybrid = names.node_parameter_names('controller', {'law': 'hybrid'})
    assert {'hybrid_alpha', 'sky_zeta', 'ground_zeta', 'tau_s'} <= hybrid and 'passive_zeta' not in hybrid
    assert 'sky_zeta' not in names.node_parameter_names('controller', {})          # the default law has none
    every_law = names.node_parameter_names('controller')
    assert {'hybrid_alpha', 'passive_zeta', 'sky_zeta'} <= every_law
    assert names.node_parameter_names('controller', {'law': 'no_such_law'}) == every_law


def test_a_typo_is_one_line_with_the_closest_declared_name():
    with pytest.raises(ParameterError) as info:
        names.check_given_parameters({'tau_ss': 0.02}, names.node_parameter_names('controller'))
    assert str(info.value) == "unknown parameter 'tau_ss' (did you mean 'tau_s'?)"
    assert isinstance(info.value, names.UnknownParameterError) and info.value.name == 'tau_ss'


def test_without_a_close_name_the_nodes_that_declare_it_are_named():
    message = names.find_unknown(['m1'], names.node_parameter_names('road'))[1]
    assert message == "unknown parameter 'm1' (a parameter of plant, controller)"
    assert names.find_unknown(['qqqq'], {'tau_s'})[1] == "unknown parameter 'qqqq' (no declared parameter is close)"


def test_rclpys_own_parameters_are_always_allowed():
    given = ['use_sim_time', 'start_type_description_service', 'qos_overrides./plant/state.publisher.depth']
    assert names.find_unknown(given, set()) is None


def test_a_shared_name_needs_only_some_rig_node_to_declare_it():
    road = names.node_parameter_names('road')
    # m1 is the plant's and the controller's, window_s the analysis node's: fine in /** for the road
    assert names.find_unknown(['m1', 'window_s', 'profile'], road, own={'profile'}) is None
    # ... but not in the road's own section
    assert names.find_unknown(['m1'], road, own={'m1'})[0] == 'm1'
    name, message = names.find_unknown(['zeta_mx'], road, own=set())
    assert (name, message) == ('zeta_mx', "unknown parameter 'zeta_mx' (no rig node declares it; "
                                          "did you mean 'zeta_max'?)")


def test_every_name_of_paper_yaml_is_declared_by_its_node():
    document = yaml.safe_load(default_config_path().read_text(encoding='utf-8'))
    for section, body in document.items():
        given = names.flat_names(body['ros__parameters'])
        if section == '/**':
            assert names.find_unknown(given, set(), own=set()) is None
        else:
            assert names.find_unknown(given, names.node_parameter_names(section)) is None, section


def test_own_names_are_the_plain_p_arguments_and_the_nodes_own_sections(tmp_path):
    path = tmp_path / 'p.yaml'
    path.write_text(yaml.safe_dump({
        '/**': {'ros__parameters': {'shared_a': 1}},
        '/*': {'ros__parameters': {'star_b': 1}},
        'plant': {'ros__parameters': {'own_c': 1, 'group': {'own_d': 2}}},
        '/road': {'ros__parameters': {'road_e': 1}},
        '/ns': {'plant': {'ros__parameters': {'nested_f': 1}}},
        '/ns/plant': {'ros__parameters': {'nested_g': 1}},
    }))
    argv = ['plant_node', '--ros-args', '-r', '__node:=plant', '--params-file', str(path), '-p', 'h:=1',
            '--param', 'plant:i:=2', '-p', 'road:j:=3', '--log-level', 'info', '--', '-p', 'k:=4']
    assert names.own_parameter_names(argv, 'plant') == {'own_c', 'group.own_d', 'h', 'i'}
    assert names.own_parameter_names(argv, 'plant', '/ns') == {'nested_f', 'nested_g', 'h'}   # rcl: full names
    assert names.own_parameter_names(argv, 'road') == {'road_e', 'h', 'j'}
    assert names.own_parameter_names(['plant_node', '-p', 'x:=1'], 'plant') == set()   # not a ROS argument
    assert names.own_parameter_names(['n', '--ros-args', '--params-file', str(tmp_path / 'gone.yaml')],
                                     'plant') == set()
