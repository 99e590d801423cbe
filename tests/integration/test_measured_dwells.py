"""Dwells that end when measured: the live rig ends each dwell by the analysis' verdict,
and a rerun of the same configuration samples the same road and gives the same states.

The road publishes no further than the verdicts allow (DwellGate), so however fast each
node runs, every dwell ends where the data say: two launches must agree to the bit on
every per-step topic, and the report's replica (on the road the verdicts gave) on the
live states.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from skyhook_common import topics
from skyhook_recording import BagReader

pytestmark = pytest.mark.integration

FREQS_HZ = ('2.0', '13.0')      # one that settles, one that does not (the sampled on-off law's beat)
LONGEST_DWELL_S = 18.0
NOT_SETTLING_AFTER_S = 10.0   # 2 Hz from rest is steady well before; 13 Hz never is
PER_STEP = (topics.ROAD_PROFILE, topics.PLANT_STATE, topics.DAMPER_COMMAND)


def launch(out):
    result = subprocess.run([sys.executable, '-m', 'skyhook_bringup.launcher', '--out', str(out),
                             '--freqs-hz', *FREQS_HZ, '--dwell-s', str(LONGEST_DWELL_S),
                             '-p', 'road:stepped_sine.end_when_measured=true',
                             '-p', f'analysis:not_settling_after_s={NOT_SETTLING_AFTER_S}'],
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-3000:]
    with BagReader(out / 'bag') as reader:
        data = {topic: [(m.log_time_ns, bytes(m.data)) for m in reader.messages([topic])] for topic in PER_STEP}
        verdicts = [m.data for m in reader.messages([topics.DWELL_VERDICT])]
    return data, verdicts, json.loads((out / 'analysis.json').read_text()), (out / 'report.md').read_text()


@pytest.fixture(scope='module')
def two_runs(tmp_path_factory):
    return launch(tmp_path_factory.mktemp('first')), launch(tmp_path_factory.mktemp('second'))


def test_each_dwell_ends_by_its_verdict_and_the_report_says_how_long_it_ran(two_runs):
    (data, verdicts, analysis, report), _ = two_runs
    road_s = (data[topics.ROAD_PROFILE][-1][0] - data[topics.ROAD_PROFILE][0][0]) * 1e-9
    assert road_s < 2 * LONGEST_DWELL_S - 5.0            # both dwells ended before their longest
    assert [round(d['freq_hz'], 4) for d in analysis['dwells']] == [2.0, 13.0]
    steady, not_settling = analysis['dwells']
    assert steady['steady'] and not not_settling['steady']
    assert analysis['run']['ended_early'] is False, analysis['warnings']
    assert 'Dwells ended when measured' in report
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import TimeReference
    reasons = {deserialize_message(raw, TimeReference).source for raw in verdicts}
    assert {'measuring', 'steady', 'not settling'} <= reasons
    # The replica, run on the road the verdicts gave, is the live loop to the bit.
    assert all(d['gap_transport_h1'] == 0.0 and d['gap_transport_peak'] == 0.0 for d in analysis['dwells'])


def test_a_rerun_of_the_same_configuration_gives_the_same_road_states_and_commands(two_runs):
    (first, _, first_analysis, _), (second, _, second_analysis, _) = two_runs
    for topic in PER_STEP:
        assert len(first[topic]) == len(second[topic]), topic
        assert first[topic] == second[topic], topic
    keys = ('freq_hz', 'peak_ratio', 'harmonic_ratio', 'steady', 'window_s', 'cycles')
    assert ([{k: d[k] for k in keys} for d in first_analysis['dwells']]
            == [{k: d[k] for k in keys} for d in second_analysis['dwells']])
