"""The launcher's parameter handling: one merged ROS parameter file, the road's length."""

import math

import pytest
import yaml

from skyhook_bringup.rig_plan import LaunchError, load_parameters, road_duration_s, write_parameters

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
