"""A live tau change splits the analysis' dwells (issue #18): no dwell spans the change,
each dwell is compared with the averaging of the tau it ran with, and a replay of the
bag splits at the same stamp."""

from __future__ import annotations

import json
import math

import pytest
import rclpy
from rclpy.serialization import deserialize_message
from recording_helpers import analyse_replayed_bag
from rig_fixture import Rig
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String
from test_live_parameters import set_parameter
from topic_probe import TopicProbe

from skyhook_analysis.report.rig_configuration import Predictions, RigConfiguration
from skyhook_common import topics
from skyhook_common.stamps import stamp_to_ns
from skyhook_recording import BagReader

pytestmark = pytest.mark.integration

DURATION_S = 24.0
CHANGE_AFTER_S = 10.0        # sim time past which the test sets the new tau
NEW_TAU_S = 0.03
ROAD = {'profile': 'harmonic', 'harmonic.freq_hz': 2.0, 'harmonic.amplitude_m': 0.01,
        'harmonic.duration_s': DURATION_S}


@pytest.fixture(scope='module')
def changed_run(tmp_path_factory):
    root = tmp_path_factory.mktemp('live_tau')
    rclpy.init()
    client_node = rclpy.create_node('live_tau_client')
    try:
        with TopicProbe({topics.CLOCK: Clock}) as probe, Rig(root, {
                'road': ROAD, 'plant': {'damper_mode': 'force'},
                'controller': {'tau_s': 0.01, 'delay_applies_to': 'relative_velocity'},
                'analysis': {'report_dir': str(root / 'report'), 'control_rate_divisors': [1]}},
                record=True, with_analysis=True) as rig:
            rig.start()
            assert probe.wait_for(lambda: probe.messages[topics.CLOCK] and stamp_to_ns(
                probe.messages[topics.CLOCK][-1].clock) > CHANGE_AFTER_S * 1e9, 120.0), rig.tail()
            assert set_parameter(client_node, 'controller', 'tau_s', NEW_TAU_S) == (True, '')
            assert rig.wait_for_plant() == 0, rig.tail()
            others = [rig[n] for n in rig.node_names if n != 'recorder']
            assert all(p.wait(180.0) == 0 for p in others), rig.tail()
            rig.assert_clean_stop()
    finally:
        client_node.destroy_node()
        rclpy.shutdown()
    return root, json.loads((root / 'report' / 'analysis.json').read_text())


def test_no_dwell_spans_the_change_and_each_has_the_averaging_of_its_tau(changed_run):
    _, analysis = changed_run
    (change,) = analysis['configuration']['live_changes']
    assert change['node'] == 'controller' and change['values'] == {'tau_s': NEW_TAU_S}
    change_s = change['from_ns'] * 1e-9
    assert CHANGE_AFTER_S < change_s < DURATION_S - 5.0
    before, after = analysis['dwells']
    assert before['freq_hz'] == pytest.approx(2.0, rel=1e-7) and after['freq_hz'] == pytest.approx(2.0, rel=1e-7)
    assert (before['live_changes_in_force'], after['live_changes_in_force']) == (0, 1)
    # Each window lies on its own side of the change.
    assert before['window_s'] > 0 and after['window_s'] > 0
    start_up = RigConfiguration.from_json(json.dumps(analysis['configuration']))
    for dwell, count in ((before, 0), (after, 1)):
        expected = Predictions(start_up.after_changes(count)).at(2.0).averaging_ratio
        assert dwell['averaging_ratio'] == pytest.approx(expected, rel=1e-9), count
    assert abs(before['averaging_ratio'] - after['averaging_ratio']) > 1e-4     # the new tau shows
    # The offline references run the start-up rig: the dwell before the change only.
    assert before['gap_transport_h1'] == 0.0
    assert math.isnan(after['replica_harmonic_ratio']) and math.isnan(after['offline_harmonic_ratio'])
    assert any('no dwell spans a change' in w for w in analysis['warnings'])


def test_the_bag_holds_the_change_and_its_replay_splits_the_dwells_at_the_same_stamp(changed_run, tmp_path):
    root, live = changed_run
    with BagReader(root / 'bag') as reader:
        configs = [json.loads(deserialize_message(bytes(m.data), String).data)
                   for m in reader.messages([topics.RIG_CONFIGURATION])]
    assert configs[-1]['live_changes'] == live['configuration']['live_changes']
    replayed = analyse_replayed_bag(root / 'bag', tmp_path, control_rate_divisors=[1])
    keys = ('freq_hz', 'peak_ratio', 'harmonic_ratio', 'averaging_ratio', 'live_changes_in_force', 'window_s')
    assert [{k: d[k] for k in keys} for d in replayed['dwells']] == [{k: d[k] for k in keys} for d in live['dwells']]
