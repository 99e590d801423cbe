"""The launcher's small readers: a `-p NODE:NAME=VALUE` override, and the plant's summary for the progress bar."""

import json

import pytest

from skyhook_bringup.launcher import LaunchError, _parse_override, _summary_sim_time_s


def test_an_override_value_is_yaml_and_an_empty_one_the_empty_string():
    assert _parse_override('plant:duration_s=5') == ('plant', 'duration_s', 5)
    assert _parse_override('controller:law=skyhook_on_off') == ('controller', 'law', 'skyhook_on_off')
    assert _parse_override('road:stepped_sine.freqs_hz=[1.0, 2.5]') == ('road', 'stepped_sine.freqs_hz', [1.0, 2.5])
    assert _parse_override('plant:summary_file=') == ('plant', 'summary_file', '')    # not YAML's null
    with pytest.raises(LaunchError, match='is not NODE:NAME=VALUE'):
        _parse_override('plant.duration_s=5')


def test_the_last_progress_line_takes_the_plants_own_sim_time(tmp_path):
    summary = tmp_path / 'plant-summary.json'
    assert _summary_sim_time_s(summary) == 0.0 and _summary_sim_time_s(None) == 0.0
    summary.write_text(json.dumps({'status': 0, 'steps': 16000, 'sim_time_s': 16.0}))
    assert _summary_sim_time_s(summary) == 16.0
    summary.write_text('{"status": 0, "ste')     # cut short
    assert _summary_sim_time_s(summary) == 0.0
