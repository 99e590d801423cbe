"""A recorded rig's bag, read with rosbags, is logged at the stamps, and every node's
/diagnostics carry the sim time of their publication (issue #17)."""

from __future__ import annotations

import pytest
from bag_log_times import log_time_problems, publisher_key, read_bag, stamp_ns
from rig_fixture import Rig

from skyhook_common.topics import CLOCK, DIAGNOSTICS, PLANT_STATE

pytestmark = pytest.mark.integration

DURATION_S = 5.0   # long enough for each node's 1 s (wall) diagnostics to come during the run
ROAD = {'profile': 'harmonic', 'harmonic.freq_hz': 2.0, 'harmonic.amplitude_m': 0.01,
        'harmonic.duration_s': DURATION_S}
NODES = {'road': 'skyhook_plant: road', 'plant': 'skyhook_plant: plant',
         'controller': 'skyhook_controller: controller', 'analysis': 'skyhook_analysis: analysis'}


@pytest.fixture(scope='module')
def recorded_rig(tmp_path_factory):
    root = tmp_path_factory.mktemp('log_times')
    rig = Rig(root, {'road': ROAD, 'plant': {'damper_mode': 'force'},
                     'analysis': {'report_dir': str(root / 'report'), 'control_rate_divisors': [1]}},
              record=True, with_analysis=True)
    with rig:
        rig.start()
        assert rig.wait_for_plant() == 0, rig.tail()
        # road, controller and analysis end by themselves once the plant has gone (the
        # analysis with its closing diagnostics); the recorder last
        others = [rig[n] for n in rig.node_names if n != 'recorder']
        assert all(p.wait(120.0) == 0 for p in others), rig.tail()
        rig.assert_clean_stop()
    return rig.bag


def test_every_stamped_message_is_logged_at_its_stamp_and_per_topic_in_order(recorded_rig):
    assert log_time_problems(recorded_rig) == []


def test_diagnostics_carry_the_sim_time_of_their_publication(recorded_rig):
    messages = read_bag(recorded_rig)
    clocks = {stamp_ns(m) for _, m in messages[CLOCK]}
    states = {stamp_ns(m) for _, m in messages[PLANT_STATE]}
    assert len(states) == round(DURATION_S * 1000) + 1
    stamps, unset = {}, {}
    for _, msg in messages[DIAGNOSTICS]:
        key = publisher_key(DIAGNOSTICS, msg)
        stamps.setdefault(key, []).append(stamp_ns(msg))
        if stamp_ns(msg) == 0:
            unset.setdefault(key, []).append({kv.key: kv.value for kv in msg.status[0].values})
    for node, status in NODES.items():
        seen = stamps.get(f'{DIAGNOSTICS} {status}', [])
        assert seen and seen == sorted(seen) and seen[-1] > 0, (node, seen)
    # stamp 0 only before the node had seen the run go on: the road no /clock, the analysis
    # no state or only the first one (stamped 0)
    assert all(v['clock_s'] == '0.000000' for v in unset.get(f'{DIAGNOSTICS} {NODES["road"]}', []))
    assert all(v[f'received {PLANT_STATE}'] in ('0', '1') for v in unset.get(f'{DIAGNOSTICS} {NODES["analysis"]}', []))
    # the road stamps its newest /clock, the analysis its newest state
    assert set(stamps[f'{DIAGNOSTICS} {NODES["road"]}']) <= clocks
    assert set(stamps[f'{DIAGNOSTICS} {NODES["analysis"]}']) <= states
