"""The rig plan: one merged ROS parameter file, the road's length, the node list and reader counts."""

import math

import pytest
import yaml

from skyhook_bringup.rig_plan import (
    LaunchError,
    declared_only,
    delay_model_overrides,
    load_parameters,
    plan_rig,
    reader_counts,
    road_duration_s,
    write_parameters,
)

PARAMS = """
/**:
  ros__parameters:
    m1: 36.0
    period_s: 0.001
road:
  ros__parameters:
    profile: stepped_sine
    stepped_sine:
      freqs_hz: [1.0, 2.0]
      dwell_s: [5.0]
plant:
  ros__parameters:
    m1: 40.0
    damper_mode: passive
"""


def test_shared_section_is_merged_and_node_sections_win(tmp_path):
    path = tmp_path / 'p.yaml'
    path.write_text(PARAMS)
    params = load_parameters(path)
    assert params['road']['stepped_sine.freqs_hz'] == [1.0, 2.0]
    assert params['road']['m1'] == 36.0 and params['plant']['m1'] == 40.0
    assert params['**'] == {'m1': 36.0, 'period_s': 0.001}


def test_written_file_round_trips_with_nested_sections(tmp_path):
    source = tmp_path / 'p.yaml'
    source.write_text(PARAMS)
    params = load_parameters(source)
    params['road'] = declared_only('road', params['road'])   # /** m1 is the plant's, not the road's
    params['road']['stepped_sine.dwell_s'] = (7.0,)
    out = write_parameters(tmp_path / 'out.yaml', {'road': params['road'], 'plant': params['plant']})
    document = yaml.safe_load(out.read_text())
    assert document['road']['ros__parameters']['stepped_sine'] == {'dwell_s': [7.0], 'freqs_hz': [1.0, 2.0]}
    again = load_parameters(out)
    assert again['road'] == {**params['road'], 'stepped_sine.dwell_s': [7.0]}


def test_road_duration_comes_from_the_profile():
    assert road_duration_s({'profile': 'stepped_sine', 'stepped_sine.freqs_hz': [1.0, 2.0],
                            'stepped_sine.dwell_s': [5.0]}) == 10.0
    assert road_duration_s({'profile': 'harmonic', 'harmonic.duration_s': 0.0}) == math.inf
    assert road_duration_s({'profile': 'chirp', 'chirp.sweep_s': 12.0}) == 12.0


@pytest.mark.parametrize('text', ['- 1\n- 2\n', 'road: {profile: harmonic}\n', 'road: [\n'])
def test_a_file_that_is_not_a_parameter_file_is_refused(tmp_path, text):
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    with pytest.raises(LaunchError):
        load_parameters(path)


def test_missing_file_is_named(tmp_path):
    with pytest.raises(LaunchError, match='nope.yaml'):
        load_parameters(tmp_path / 'nope.yaml')


def test_reader_counts_are_the_readers_of_each_topic_in_the_rig():
    full = reader_counts(['recorder', 'controller', 'analysis', 'road', 'plant'])
    assert full == {'plant': {'min_state_subscribers': 3, 'min_signals_subscribers': 2, 'min_clock_subscribers': 2},
                    'road': {'min_subscribers': 3}, 'controller': {'min_command_subscribers': 3}}
    passive = reader_counts(['analysis', 'road', 'plant'])
    assert passive == {'plant': {'min_state_subscribers': 1, 'min_signals_subscribers': 1,
                                 'min_clock_subscribers': 1}, 'road': {'min_subscribers': 2}}
    probed = reader_counts(['controller', 'road', 'plant'], extra_readers={'/plant/state': 1})
    assert probed['plant']['min_state_subscribers'] == 2 and probed['controller']['min_command_subscribers'] == 1


def test_plan_orders_the_nodes_and_selects_the_delay_model(tmp_path):
    path = tmp_path / 'p.yaml'
    path.write_text(PARAMS)
    passive = plan_rig(load_parameters(path))
    assert [spec.name for spec in passive.nodes] == ['recorder', 'analysis', 'road', 'plant']
    assert passive.params['plant']['duration_s'] == 10.0 and not passive.with_controller
    coefficient = plan_rig(load_parameters(path), delay_model_overrides('coefficient'), record=False)
    assert [spec.name for spec in coefficient.nodes] == ['controller', 'analysis', 'road', 'plant']
    assert coefficient.params['plant']['damper_mode'] == 'semi_active'
    assert coefficient.params['controller']['delay_applies_to'] == 'command'
    assert coefficient.params['controller']['m1'] == 36.0      # /** reaches a node the file has no section for
    given = plan_rig(load_parameters(path), {'road': {'min_subscribers': 7}})
    assert given.params['road']['min_subscribers'] == 7        # a count the user gave stays


def test_an_endless_road_is_refused_unless_the_plan_is_unbounded(tmp_path):
    path = tmp_path / 'p.yaml'
    path.write_text(PARAMS)
    endless = {'road': {'profile': 'harmonic', 'harmonic.duration_s': 0.0}}
    with pytest.raises(LaunchError, match='no end'):
        plan_rig(load_parameters(path), endless)
    assert 'duration_s' not in plan_rig(load_parameters(path), endless, bounded=False).params['plant']


def test_the_predictor_takes_the_plants_damper_mode_and_substeps_and_a_mismatch_is_refused(tmp_path):
    path = tmp_path / 'p.yaml'
    path.write_text(PARAMS)
    predictor = {**delay_model_overrides('coefficient')}
    predictor['controller'] = {**predictor['controller'], 'compensation': 'predictor'}
    predictor['plant'] = {**predictor['plant'], 'substeps': 4}
    controller = plan_rig(load_parameters(path), predictor).params['controller']
    assert (controller['compensation_damper_mode'], controller['compensation_substeps']) == ('semi_active', 4)
    plain = plan_rig(load_parameters(path), delay_model_overrides('coefficient')).params['controller']
    assert 'compensation_damper_mode' not in plain     # without the predictor nothing is set
    predictor['controller']['compensation_damper_mode'] = 'force'
    with pytest.raises(LaunchError, match=r"controller: compensation_damper_mode = 'force' but the plant's "
                                          r"damper_mode is 'semi_active'"):
        plan_rig(load_parameters(path), predictor)


def test_dwells_that_end_when_measured_need_the_analysis_and_a_lockstep_plant(tmp_path):
    path = tmp_path / 'p.yaml'
    path.write_text(PARAMS)
    measured = {'road': {'stepped_sine.end_when_measured': True}}
    lockstep = plan_rig(load_parameters(path), measured)
    assert lockstep.params['road']['stepped_sine.end_when_measured'] is True and lockstep.notes == []
    assert lockstep.params['plant']['duration_s'] == 10.0      # the longest road; the road ends it sooner
    assert lockstep.params['plant']['road_timeout_s'] == 45.0   # the first verdict waits for the parameters
    assert lockstep.params['road']['clock_silent_timeout_s'] == 45.0   # the clock stands still meanwhile
    with pytest.raises(LaunchError, match='end_when_measured needs the live analysis'):
        plan_rig(load_parameters(path), measured, with_analysis=False)
    realtime = plan_rig(load_parameters(path), {**measured, 'plant': {'mode': 'realtime'}})
    assert realtime.params['road']['stepped_sine.end_when_measured'] is False
    assert realtime.notes == ['the realtime plant runs every dwell to its stepped_sine.dwell_s (ending dwells when '
                              'measured needs the lockstep plant)']


def test_the_launchers_live_view_option_and_its_parameters():
    from skyhook_bringup.launcher import _live_view_note, parse_args
    from skyhook_bringup.rig_plan import default_config_path, live_view_parameters, recorder_live_view
    assert parse_args([]).live_view is None
    assert parse_args(['--live-view']).live_view == 8765
    assert parse_args(['--live-view', '9001']).live_view == 9001
    with pytest.raises(SystemExit):
        parse_args(['--live-view', '70000'])
    params = load_parameters(default_config_path())
    plan = plan_rig(params, {'live_view': {'decimate_per_step': 5}})
    assert 'live_view' not in [spec.name for spec in plan.nodes], 'beside the rig: no reader counts'
    assert plan.params['plant']['min_state_subscribers'] == plan_rig(params).params['plant']['min_state_subscribers']
    assert live_view_parameters(plan.params, 9001) == {'decimate_per_step': 5, 'port': 9001, 'use_sim_time': True}
    assert live_view_parameters(plan_rig(params).params, 8765) == {'port': 8765, 'use_sim_time': True}
    with pytest.raises(LaunchError, match='decimate_per_stepp'):
        live_view_parameters(plan_rig(params, {'live_view': {'decimate_per_stepp': 5}}).params, 8765)
    # a rig that records: the recorder serves it, with the live view's port and decimation
    assert recorder_live_view(live_view_parameters(plan.params, 9001)) == {'live_view_port': 9001,
                                                                           'live_view_decimate_per_step': 5}
    assert recorder_live_view(live_view_parameters(plan_rig(params).params, 0)) == {'live_view_port': 0}
    assert _live_view_note(9001, True) == 'served by the recorder on ws://127.0.0.1:9001 (logs/recorder.log)'
    assert _live_view_note(0, False) == ('served by live_view_node beside the rig on a free port of 127.0.0.1 '
                                         '(logs/live_view.log)')


def test_config_takes_a_path_or_a_shipped_preset_and_every_preset_plans():
    from skyhook_bringup.rig_plan import PRESETS, config_path, default_config_path
    assert config_path('paper') == default_config_path()
    assert config_path('some/where.yaml').as_posix() == 'some/where.yaml'
    with pytest.raises(LaunchError, match="--config 'bogus': no such file or preset .*compensation"):
        config_path('bogus')
    for name in PRESETS:
        assert config_path(name).exists(), name
        plan_rig(load_parameters(config_path(name)))
    compensated = plan_rig(load_parameters(config_path('compensation'))).params['controller']
    assert (compensated['compensation'], compensated['delay_applies_to'], compensated['tau_s']) == \
        ('predictor', 'command', 0.02)
    assert compensated['compensation_damper_mode'] == 'force'      # from the plant, by the plan


def test_a_namespaced_rigs_file_has_sections_by_full_node_names_and_its_nodes_remap_the_clock(tmp_path):
    from skyhook_bringup.rig_plan import namespace_remappings
    plan = plan_rig({}, {'road': {'profile': 'harmonic', 'harmonic.duration_s': 1.0}})
    document = yaml.safe_load(plan.write(tmp_path / 'p.yaml', 'rig1/').read_text())
    assert set(document) == {'/rig1/controller', '/rig1/analysis', '/rig1/recorder', '/rig1/road', '/rig1/plant'}
    assert set(yaml.safe_load(plan.write(tmp_path / 'root.yaml').read_text())) == \
        {'controller', 'analysis', 'recorder', 'road', 'plant'}
    assert namespace_remappings('/rig1') == {'__ns': '/rig1', '/clock': '/rig1/clock'}
    assert namespace_remappings('') == namespace_remappings('/') == {}


def test_the_launchers_namespace_is_a_ros_namespace():
    from skyhook_bringup.launcher import parse_args
    assert parse_args([]).namespace == ''
    assert parse_args(['--namespace', 'rig1']).namespace == '/rig1'
    assert parse_args(['--namespace', '/lab/rig_2/']).namespace == '/lab/rig_2'
    for bad in ('/rig 1', '/1rig', '/rig-1'):
        with pytest.raises(SystemExit):
            parse_args(['--namespace', bad])


def test_a_file_with_sections_by_full_node_names_loads_as_its_nodes(tmp_path):
    plan = plan_rig({}, {'road': {'profile': 'harmonic', 'harmonic.duration_s': 1.0}, 'controller': {'tau_s': 0.02}})
    again = load_parameters(plan.write(tmp_path / 'rig1.yaml', '/rig1'))   # the launcher's file of a rig in /rig1
    assert again['controller']['tau_s'] == 0.02 and again['road']['profile'] == 'harmonic'
    (tmp_path / 'any.yaml').write_text('/**/plant:\n  ros__parameters:\n    passive_zeta: 0.3\n')
    assert load_parameters(tmp_path / 'any.yaml')['plant'] == {'passive_zeta': 0.3}
    (tmp_path / 'two.yaml').write_text('/rig1/plant:\n  ros__parameters: {}\n/rig2/plant:\n  ros__parameters: {}\n')
    with pytest.raises(LaunchError, match="both name node 'plant'"):
        load_parameters(tmp_path / 'two.yaml')
