"""The rig plan refuses unknown parameter names before anything starts, and writes only declared ones."""

from __future__ import annotations

import pytest
import yaml

from skyhook_bringup.rig_plan import LaunchError, default_config_path, load_parameters, plan_rig
from skyhook_common.parameter_names import node_parameter_names

PAPER = default_config_path().read_text(encoding='utf-8')


def paper_with(tmp_path, old: str, new: str):
    assert old in PAPER
    path = tmp_path / 'typo.yaml'
    path.write_text(PAPER.replace(old, new, 1), encoding='utf-8')
    return path


def test_a_typo_in_the_shared_section_names_file_section_and_the_closest_name(tmp_path):
    path = paper_with(tmp_path, 'zeta_max: 0.15', 'zeta_mx: 0.3')
    with pytest.raises(LaunchError) as info:
        load_parameters(path)
    assert str(info.value) == (f"{path}: /**: unknown parameter 'zeta_mx' (no rig node declares it; "
                               "did you mean 'zeta_max'?)")


def test_a_typo_in_a_node_section_names_the_node(tmp_path):
    path = paper_with(tmp_path, 'passive_zeta: 0.15', 'passive_zta: 0.15')
    with pytest.raises(LaunchError, match=r"typo.yaml: plant: unknown parameter 'passive_zta' "
                                          r"\(did you mean 'passive_zeta'\?\)$"):
        load_parameters(path)


def test_another_nodes_parameter_in_a_node_section_is_refused(tmp_path):
    path = paper_with(tmp_path, 'preview_s: 0.5', 'preview_s: 0.5\n    m1: 36.0')
    with pytest.raises(LaunchError, match="road: unknown parameter 'm1' \\(a parameter of plant, controller\\)"):
        load_parameters(path)


def test_an_unknown_node_section_is_refused(tmp_path):
    path = paper_with(tmp_path, 'controller:\n', 'contoller:\n')
    with pytest.raises(LaunchError, match="unknown node 'contoller' \\(did you mean 'controller'\\?\\)"):
        load_parameters(path)


def test_a_shared_name_meant_for_some_nodes_is_accepted(tmp_path):
    path = paper_with(tmp_path, '    period_s: 0.001\n', '    period_s: 0.001\n    window_s: 3.0\n    output: x\n')
    params = load_parameters(path)
    assert params['road']['window_s'] == 3.0       # merged, as rcl does; the road does not run with it


@pytest.mark.parametrize('overrides, message', [
    ({'plant': {'zeta_mx': 0.3}}, "plant: unknown parameter 'zeta_mx' (did you mean 'zeta_max'?)"),
    ({'controller': {'tau_ss': 0.02}}, "controller: unknown parameter 'tau_ss' (did you mean 'tau_s'?)"),
    ({'plnt': {'mode': 'realtime'}}, "override of unknown node 'plnt' (did you mean 'plant'?)"),
    ({'controller': {'sky_zeta': 0.3}}, "controller: unknown parameter 'sky_zeta' (controller declares it only "
                                        "with other settings, e.g. another law)"),
])
def test_an_unknown_override_is_refused(overrides, message):
    with pytest.raises(LaunchError) as info:
        plan_rig(load_parameters(default_config_path()), overrides)
    assert str(info.value) == message


def test_a_law_parameter_goes_with_its_law():
    plan = plan_rig(load_parameters(default_config_path()),
                    {'controller': {'law': 'skyhook_continuous', 'sky_zeta': 0.3}})
    assert plan.params['controller']['sky_zeta'] == 0.3


def test_the_written_file_holds_only_what_each_node_declares(tmp_path):
    plan = plan_rig(load_parameters(default_config_path()), {'controller': {'law': 'hybrid', 'sky_zeta': 0.2}})
    document = yaml.safe_load(plan.write(tmp_path / 'params.yaml').read_text(encoding='utf-8'))
    written = load_parameters(tmp_path / 'params.yaml')     # refuses anything undeclared
    assert set(document) == {spec.name for spec in plan.nodes}
    for spec in plan.nodes:
        assert set(written[spec.name]) <= node_parameter_names(spec.name, written[spec.name]), spec.name
    assert 'm1' not in written['road'] and 'period_s' not in written['road'] and written['recorder'] == {}
    assert written['plant']['m1'] == 36.0 and written['controller']['zeta_max'] == 0.15
    assert written['controller']['sky_zeta'] == 0.2 and written['road']['preview_s'] == 0.5
