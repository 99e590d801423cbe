"""Recording the real rig and replaying it: lossless recording, road replay into a fresh
plant (use 1) and the controller regression workflow (use 2)."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from recording_helpers import start_recorder, tool
from rig_fixture import Rig
from rosbags.rosbag2 import Reader as RosbagsReader

from skyhook_bringup.node_processes import NodeProcess, NodeProcessError, find_executable
from skyhook_common.topics import CLOCK, DAMPER_COMMAND, DIAGNOSTICS, PLANT_SIGNALS, PLANT_STATE, ROAD_PROFILE
from skyhook_recording import BagReader, leading_time_ns

pytestmark = pytest.mark.integration

ROAD = {'profile': 'stepped_sine', 'stepped_sine.freqs_hz': [1.5, 9.0], 'stepped_sine.dwell_s': [1.0],
        'stepped_sine.amplitude_m': 0.01}
ROAD_SAMPLES = 2001   # 2 s at 1 ms, both ends


def controller_available() -> bool:
    try:
        find_executable('skyhook_controller', 'controller_node')
        return True
    except NodeProcessError:
        return False


def run_rig(root, name, plant_params, with_controller=None, replay_params=None, road=True):
    """The recorded rig (a replay in place of the road, if given); returns (bag, plant summary, logs)."""
    summary_file = root / f'{name}.plant.json'
    overrides = {'plant': {'summary_file': str(summary_file), **plant_params}, 'road': {**ROAD, 'use_sim_time': True},
                 'controller': {'use_sim_time': True, **(with_controller or {})}}
    nodes = [n for n in ('recorder', 'controller', 'road', 'plant') if n != 'road' or road]
    with Rig(root / name, overrides, record=True, only=nodes) as rig:
        rig.start()
        replay = None
        if replay_params is not None:
            replay = NodeProcess('skyhook_recording', 'replay_node', root / f'{name}.replay.log', replay_params)
        assert rig.wait_for_plant(90.0) == 0, rig.tail()
        codes = {'replay': replay.stop()} if replay is not None else {}
        codes.update(rig.stop())
        assert set(codes.values()) == {0}, (codes, rig.tail())
        logs = {rig[n].executable: rig[n].log_text() for n in rig.node_names if n != 'recorder'}
        logs['recorder'] = rig['recorder'].log_text()
        if replay is not None:
            logs['replay_node'] = replay.log_text()
    return rig.bag, json.loads(summary_file.read_text()), logs


def states_by_stamp(bag):
    with BagReader(bag) as reader:
        out = {}
        for m in reader.messages([PLANT_STATE]):
            msg = reader.decode(m)
            out[leading_time_ns(m.data)] = np.array([*msg.position, *msg.velocity])
        return out


@pytest.fixture(scope='module')
def passive_run(tmp_path_factory):
    root = tmp_path_factory.mktemp('rig')
    return root, *run_rig(root, 'passive', {'damper_mode': 'passive'})


def test_recorded_rig_has_every_message_its_publishers_sent(passive_run):
    _, bag, summary, logs = passive_run
    steps = summary['steps']
    road_published = int(re.search(r'road done: (\d+) samples published', logs['road_node']).group(1))
    with BagReader(bag) as reader:
        counts = {name: t.message_count for name, t in reader.topics.items()}
        context = (counts, steps, road_published, logs['recorder'][-600:], logs['road_node'][-600:])
        assert counts[CLOCK] == steps + 1, context    # one per step, and one for the final state
        assert counts[PLANT_STATE] == steps + 1, context
        assert counts[PLANT_SIGNALS] == steps, context
        assert counts[ROAD_PROFILE] == road_published == ROAD_SAMPLES, context
        assert counts[DIAGNOSTICS] >= 1
        for topic in (CLOCK, PLANT_STATE, PLANT_SIGNALS, ROAD_PROFILE):
            assert [m.sequence for m in reader.messages([topic])] == list(range(1, counts[topic] + 1))
        assert reader.end_time_ns == steps * 1_000_000
    with RosbagsReader(bag) as reader:
        assert {c.topic: c.msgcount for c in reader.connections} == counts
    assert '0 lost' in logs['recorder']


def test_replayed_road_drives_a_fresh_plant_to_the_same_states(passive_run):
    root, bag, summary, _ = passive_run
    replay = {'bag': str(bag), 'topics': [ROAD_PROFILE], 'publish_clock': False, 'min_subscribers': 2,
              'preview_s': 0.5}
    bag2, summary2, logs2 = run_rig(root, 'replayed', {'damper_mode': 'passive'}, replay_params=replay,
                                    road=False)
    assert summary2['steps'] == summary['steps']
    original, replayed = states_by_stamp(bag), states_by_stamp(bag2)
    assert sorted(replayed) == sorted(original)
    worst = max(np.max(np.abs(original[t] - replayed[t])) for t in original)
    assert worst <= 1e-9
    assert max(np.max(np.abs(original[t])) for t in original) > 1e-3   # the road did move the car
    with BagReader(bag2) as reader:
        assert reader.topics[ROAD_PROFILE].message_count == ROAD_SAMPLES
    assert 'replay done: /road/profile 2001' in logs2['replay_node']


def test_replay_refuses_a_bag_without_the_topic_and_a_truncated_bag(passive_run, tmp_path):
    _, bag, _, _ = passive_run
    replay = NodeProcess('skyhook_recording', 'replay_node', tmp_path / 'missing.log',
                         {'bag': str(bag), 'topics': [DAMPER_COMMAND]})
    assert replay.wait(30.0) == 2
    replay.stop()
    assert f'has no topic {DAMPER_COMMAND}' in replay.log_text()
    cut = tmp_path / 'cut'
    cut.mkdir()
    data = next(bag.glob('*.mcap')).read_bytes()
    (cut / 'cut_0.mcap').write_bytes(data[: len(data) // 3])
    replay = NodeProcess('skyhook_recording', 'replay_node', tmp_path / 'cut.log', {'bag': str(cut)})
    assert replay.wait(30.0) == 2
    replay.stop()
    assert 'truncated' in replay.log_text() and 'bag_rebuild' in replay.log_text()
    replay = NodeProcess('skyhook_recording', 'replay_node', tmp_path / 'lockstep.log',
                         {'bag': str(bag), 'topics': [ROAD_PROFILE], 'lockstep_topic': CLOCK,
                          'lockstep_reply_topic': DAMPER_COMMAND})
    assert replay.wait(30.0) == 2
    replay.stop()
    assert "parameter 'lockstep_topic'" in replay.log_text()


CONTROLLER = {'tau_s': 0.01}


@pytest.fixture(scope='module')
def controlled_run(tmp_path_factory):
    if not controller_available():
        pytest.skip('the controller node (skyhook_controller/controller_node) is not built in this tree')
    root = tmp_path_factory.mktemp('hil')
    bag, summary, logs = run_rig(root, 'controlled', {}, with_controller=CONTROLLER)
    return root, bag, summary


def replay_into_controller(root, name, bag, controller_params):
    """Recorded /plant/state (lockstep) into a controller under test; its commands recorded."""
    out = root / name
    controller = NodeProcess('skyhook_controller', 'controller_node', root / f'{name}.controller.log',
                             {'use_sim_time': True, **controller_params})
    # ready once the controller's command publisher is matched: no command goes unrecorded
    try:
        recorder = start_recorder(out, root, topics=[DAMPER_COMMAND, PLANT_STATE], ready_topics=[DAMPER_COMMAND])
    except AssertionError:
        controller.stop()
        raise
    replay = NodeProcess('skyhook_recording', 'replay_node', root / f'{name}.replay.log',
                         {'bag': str(bag), 'topics': [PLANT_STATE], 'rate': 0.0, 'min_subscribers': 2,
                          'lockstep_topic': PLANT_STATE, 'lockstep_reply_topic': DAMPER_COMMAND})
    try:
        assert replay.wait(90.0) == 0, replay.log_text()[-2000:]
    finally:
        replay.stop()
        controller.stop()
        assert recorder.stop() == 0, recorder.log_text()
    return out


def test_same_controller_on_recorded_states_gives_the_recorded_commands(controlled_run):
    root, bag, summary = controlled_run
    new = replay_into_controller(root, 'same', bag, CONTROLLER)
    with BagReader(new) as reader:   # one answer per replayed state
        assert reader.topics[DAMPER_COMMAND].message_count == summary['steps'] + 1
    done = tool('bag_compare', str(bag), str(new))
    assert done.returncode == 0, done.stdout + done.stderr
    assert ' 0 mismatched' in done.stdout


def test_changed_tau_is_reported_as_mismatches(controlled_run):
    root, bag, _ = controlled_run
    new = replay_into_controller(root, 'tau', bag, {'tau_s': 0.02})
    done = tool('bag_compare', str(bag), str(new))
    assert done.returncode == 1, done.stdout + done.stderr
    assert 'first mismatch at stamp' in done.stdout
    count = int(re.search(r'(\d+) mismatched', done.stdout).group(1))
    assert count > 100
