"""The sample bag in bags/: complete, readable, and the paper's closed-loop rig to the last digit."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from rosbags.rosbag2 import Reader as RosbagsReader

from skyhook_analysis.numerics.replica import setup_from_parameters
from skyhook_plant.road import make_profile
from skyhook_recording import BagReader, leading_time_ns

SAMPLE = Path(__file__).resolve().parents[3] / 'bags' / 'paper_sample'
PAPER_YAML = Path(__file__).resolve().parents[3] / 'ros2_ws' / 'src' / 'skyhook_bringup' / 'config' / 'paper.yaml'
RIG_TOPICS = {'/clock', '/road/profile', '/plant/state', '/plant/signals', '/damper/command', '/diagnostics'}

pytestmark = pytest.mark.skipif(not SAMPLE.is_dir(), reason='bags/paper_sample not present')


def test_sample_bag_is_complete_and_every_reader_agrees():
    info = yaml.safe_load((SAMPLE / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    counts = {t['topic_metadata']['name']: t['message_count'] for t in info['topics_with_message_count']}
    assert set(counts) == RIG_TOPICS and info['custom_data']['lost_messages'] == '0'
    with BagReader(SAMPLE) as reader:
        assert {n: t.message_count for n, t in reader.topics.items()} == counts
    with RosbagsReader(SAMPLE) as reader:
        assert {c.topic: c.msgcount for c in reader.connections} == counts
    assert sum(f.stat().st_size for f in SAMPLE.iterdir()) < 3 * 2**20


def test_sample_bag_is_the_paper_rig_reproduced_offline():
    with BagReader(SAMPLE) as reader:
        states = [(leading_time_ns(m.data), reader.decode(m)) for m in reader.messages(['/plant/state'])]
        commands = {leading_time_ns(m.data): reader.decode(m) for m in reader.messages(['/damper/command'])}
    parameters = yaml.safe_load(PAPER_YAML.read_text())['/**']['ros__parameters']
    setup = setup_from_parameters({**parameters, 'damper_mode': 'force', 'tau_s': 0.01})
    profile = make_profile('stepped_sine', freqs_hz=(1.3, 10.6), dwell_s=(4.0,), amplitude_m=0.01)
    offline = setup.simulate(profile, 8.0)
    assert [t for t, _ in states] == offline.stamps_ns.tolist()
    recorded = np.array([[m.position[0], m.velocity[0], m.position[1], m.velocity[1]] for _, m in states])
    np.testing.assert_array_equal(recorded, offline.states)     # the same floats, not close ones
    assert np.max(np.abs(recorded[:, 2])) > 1e-3
    sent = np.array([[commands[t].effort[0], commands[t].velocity[0]] for t in offline.stamps_ns[:-1].tolist()])
    np.testing.assert_array_equal(sent, offline.commands)
