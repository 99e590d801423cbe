"""The replay when the node it feeds goes away, and with a bag it cannot read.

Following a plant's /clock (a recorded road into a fresh plant), the replay stops once
that plant has ended or was killed, instead of waiting for its clock forever; in
lockstep with a controller under test, a killed controller is a failure (exit 3). A
missing bag is refused at start-up (exit 2), a chunk found corrupt while playing ends
the replay with exit 3.
"""

import signal
from pathlib import Path

import pytest
from sensor_msgs.msg import JointState
from topic_probe import TopicProbe

from skyhook_bringup.node_processes import NodeProcess
from skyhook_common.topics import DAMPER_COMMAND, PLANT_STATE, ROAD_PROFILE

pytestmark = pytest.mark.integration

SAMPLE_BAG = Path(__file__).resolve().parents[2] / 'bags' / 'paper_sample'   # 8 s, 8001 steps
BAG_ROAD_SAMPLES = 8501


def road_replay(tmp_path, **parameters):
    return NodeProcess('skyhook_recording', 'replay_node', tmp_path / 'replay.log', {
        'bag': str(SAMPLE_BAG), 'topics': [ROAD_PROFILE], 'publish_clock': False, **parameters})


def played_samples(replay) -> int:
    line = [ln for ln in replay.log_text().splitlines() if 'replay done: ' in ln][-1]
    return int(line.rsplit(' ', 1)[1])


def test_replay_following_a_plant_stops_when_the_plant_has_ended(tmp_path):
    plant = NodeProcess('skyhook_plant', 'plant_node', tmp_path / 'plant.log', {
        'damper_mode': 'passive', 'duration_s': 2.0, 'min_state_subscribers': 1})
    replay = road_replay(tmp_path)
    with TopicProbe({PLANT_STATE: JointState}) as probe:   # the plant starts once the probe is there
        assert plant.wait(120.0) == 0, plant.log_text()[-2000:]
        assert replay.wait(60.0) == 0, replay.log_text()[-2000:]
        assert probe.wait_for(lambda: len(probe.messages[PLANT_STATE]) >= 2001, 10.0), 'states missing'
    assert 'plant done (duration reached)' in plant.log_text()
    assert 'its owner has gone' in replay.log_text()
    assert 2001 <= played_samples(replay) < BAG_ROAD_SAMPLES, 'stopped before the end of the bag'
    assert len(probe.messages[PLANT_STATE]) == 2001


def test_replay_following_a_plant_stops_when_the_plant_is_killed(tmp_path):
    # realtime: the 8 s road takes 8 s of wall time, so the kill comes in the middle
    plant = NodeProcess('skyhook_plant', 'plant_node', tmp_path / 'plant.log', {
        'damper_mode': 'passive', 'mode': 'realtime', 'min_state_subscribers': 1})
    replay = road_replay(tmp_path, clock_silent_timeout_s=3.0)
    with TopicProbe({PLANT_STATE: JointState}) as probe:
        assert probe.wait_for(lambda: len(probe.messages[PLANT_STATE]) >= 2000, 120.0), plant.log_text()[-2000:]
        plant.send(signal.SIGKILL)
        assert plant.wait(10.0) == -signal.SIGKILL
        assert replay.wait(60.0) == 0, replay.log_text()[-2000:]
    assert 'its owner has gone' in replay.log_text()
    assert 2000 < played_samples(replay) < BAG_ROAD_SAMPLES


def test_lockstep_replay_fails_when_the_controller_it_feeds_is_killed(tmp_path):
    controller = NodeProcess('skyhook_controller', 'controller_node', tmp_path / 'controller.log',
                             {'use_sim_time': True, 'tau_s': 0.01})
    with TopicProbe({DAMPER_COMMAND: JointState}) as probe:
        assert probe.wait_for(lambda: probe.publisher_count(DAMPER_COMMAND) >= 1, 60.0)
        # rate 1: paced at real time as well as by the answers, 8 s for the bag
        replay = NodeProcess('skyhook_recording', 'replay_node', tmp_path / 'replay.log', {
            'bag': str(SAMPLE_BAG), 'topics': [PLANT_STATE], 'rate': 1.0, 'lockstep_topic': PLANT_STATE,
            'lockstep_reply_topic': DAMPER_COMMAND, 'reply_timeout_s': 2.0})
        assert probe.wait_for(lambda: len(probe.messages[DAMPER_COMMAND]) >= 2000, 120.0), replay.log_text()
        controller.send(signal.SIGKILL)
        assert controller.wait(10.0) == -signal.SIGKILL
        assert replay.wait(60.0) == 3, replay.log_text()[-2000:]
    assert f'error: no answer on {DAMPER_COMMAND} to the {PLANT_STATE} message stamped' in replay.log_text()


def test_replay_refuses_a_missing_bag_and_stops_at_a_corrupt_chunk(tmp_path):
    replay = NodeProcess('skyhook_recording', 'replay_node', tmp_path / 'missing.log', {'bag': str(tmp_path / 'nope')})
    assert replay.wait(60.0) == 2
    assert 'no such bag' in replay.log_text()
    corrupt = tmp_path / 'corrupt'
    corrupt.mkdir()
    data = bytearray((SAMPLE_BAG / 'paper_sample_0.mcap').read_bytes())
    middle = len(data) // 2
    data[middle:middle + 64] = bytes(b ^ 0xFF for b in data[middle:middle + 64])   # inside a chunk
    (corrupt / 'corrupt_0.mcap').write_bytes(bytes(data))
    replay = NodeProcess('skyhook_recording', 'replay_node', tmp_path / 'corrupt.log', {
        'bag': str(corrupt), 'rate': 0.0, 'min_subscribers': 0})
    assert replay.wait(60.0) == 3, replay.log_text()
    assert 'playing' in replay.log_text() and f'error: {corrupt} is corrupt' in replay.log_text()
