"""The recorder as a process against a synthetic 1 kHz publisher: lossless, readable, crash-safe."""

from __future__ import annotations

import os
import signal
import subprocess
import time

import pytest
import yaml
from mcap.reader import NonSeekingReader, make_reader
from mcap_ros2.decoder import DecoderFactory
from recording_helpers import run_synthetic_rig, start_recorder, start_synthetic_rig, tool
from rosbags.rosbag2 import Reader as RosbagsReader
from rosbags.typesys import Stores, get_typestore

from skyhook_bringup.node_processes import NodeProcess, find_executable
from skyhook_common.topics import RIG_QOS_DEPTH
from skyhook_recording import BagError, BagReader, leading_time_ns

pytestmark = pytest.mark.integration

STEPS = 2000
STORE = get_typestore(Stores.ROS2_JAZZY)
ROSBAG2_V9_KEYS = {'version', 'storage_identifier', 'duration', 'starting_time', 'message_count',
                   'topics_with_message_count', 'relative_file_paths', 'compression_format',
                   'compression_mode', 'files', 'custom_data', 'ros_distro'}


@pytest.fixture(scope='module')
def synthetic_bag(tmp_path_factory):
    root = tmp_path_factory.mktemp('rec')
    bag = root / 'synthetic'
    recorder = start_recorder(bag, root, topics=['/clock', '/plant/state',
                                                 '/synthetic/extra0=sensor_msgs/msg/JointState'])
    wall_before = time.time_ns()
    published = run_synthetic_rig('--steps', str(STEPS), '--rate-hz', '1000', '--extra-topics', '1')
    wall_after = time.time_ns()
    code = recorder.stop()
    assert code == 0, recorder.log_text()
    return bag, published['counts'], (wall_before, wall_after), recorder.log_text()


def test_every_published_message_is_in_the_bag(synthetic_bag):
    bag, published, _, log = synthetic_bag
    with BagReader(bag) as reader:
        assert {name: t.message_count for name, t in reader.topics.items()} == published
        assert reader.message_count == 3 * STEPS
        for topic in published:
            seqs = [m.sequence for m in reader.messages([topic])]
            assert seqs == list(range(1, STEPS + 1))
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['custom_data']['lost_messages'] == '0'
    assert '0 lost' in log


def test_metadata_yaml_is_complete_and_consistent(synthetic_bag):
    bag, published, _, _ = synthetic_bag
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert ROSBAG2_V9_KEYS <= set(info) and info['version'] == 9
    assert info['message_count'] == sum(published.values())
    counts = {t['topic_metadata']['name']: t['message_count'] for t in info['topics_with_message_count']}
    assert counts == published
    # log times are sim times: the run spans STEPS - 1 control periods of 1 ms
    assert info['starting_time']['nanoseconds_since_epoch'] == 0
    assert info['duration']['nanoseconds'] == (STEPS - 1) * 1_000_000
    assert (bag / info['relative_file_paths'][0]).is_file()


def test_log_time_is_the_stamp_and_publish_time_is_kept(synthetic_bag):
    bag, _, (wall_before, wall_after), _ = synthetic_bag
    with BagReader(bag) as reader:
        states = list(reader.messages(['/plant/state']))
        clocks = list(reader.messages(['/clock']))
    assert [m.log_time_ns for m in states] == [leading_time_ns(m.data) for m in states]
    assert [m.log_time_ns for m in clocks] == [leading_time_ns(m.data) for m in clocks]
    assert all(wall_before <= m.publish_time_ns <= wall_after for m in states)
    publish = [m.publish_time_ns for m in sorted(states, key=lambda m: m.sequence)]
    assert publish == sorted(publish)


def test_rosbags_and_mcap_ros2_read_topics_types_counts_and_values(synthetic_bag):
    bag, published, _, _ = synthetic_bag
    with RosbagsReader(bag) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        assert types == {'/clock': 'rosgraph_msgs/msg/Clock', '/plant/state': 'sensor_msgs/msg/JointState',
                         '/synthetic/extra0': 'sensor_msgs/msg/JointState'}
        assert {c.topic: c.msgcount for c in reader.connections} == published
        qos = {c.topic: c.ext.offered_qos_profiles for c in reader.connections}
        assert all(q and q[0].reliability.name == 'RELIABLE' for q in qos.values())
        # Discovery reports no history; on the per-step topics the bag records the contract's
        histories = {topic: (q[0].history.name, q[0].depth) for topic, q in qos.items()}
        assert histories == {'/clock': ('KEEP_LAST', RIG_QOS_DEPTH), '/plant/state': ('KEEP_LAST', RIG_QOS_DEPTH),
                             '/synthetic/extra0': ('UNKNOWN', 0)}, histories
        k = 1234
        conn = [c for c in reader.connections if c.topic == '/plant/state']
        raw = [raw for _, _, raw in reader.messages(connections=conn)][k]
        msg = STORE.deserialize_cdr(raw, 'sensor_msgs/msg/JointState')
        assert msg.position.tolist() == [1e-3 * k, 2e-3 * k] and msg.velocity.tolist() == [k, -k]
        assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1, 234_000_000)
    mcap_file = next(bag.glob('*.mcap'))
    with open(mcap_file, 'rb') as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert reader.get_header().profile == 'ros2'
        assert summary.statistics.message_count == sum(published.values())
        assert all(ci.message_index_offsets for ci in summary.chunk_indexes)
        assert {s.encoding for s in summary.schemas.values()} == {'ros2msg'}
        assert {c.message_encoding for c in summary.channels.values()} == {'cdr'}
        assert all('reliability: reliable' in c.metadata['offered_qos_profiles'] for c in summary.channels.values())
        decoded = [d for _, c, _, d in reader.iter_decoded_messages(topics=['/plant/state'])]
    assert len(decoded) == STEPS and list(decoded[1234].position) == [1.234, 2.468]


def test_bag_info_tool_lists_the_topics(synthetic_bag):
    bag, published, _, _ = synthetic_bag
    done = tool('bag_info', str(bag))
    assert done.returncode == 0, done.stderr
    for topic, count in published.items():
        assert topic in done.stdout and str(count) in done.stdout


def test_sigkill_leaves_a_file_readable_to_its_last_chunk_and_rebuild_completes_it(tmp_path):
    bag = tmp_path / 'killed'
    recorder = start_recorder(bag, tmp_path, topics=['/clock', '/plant/state'], chunk_size_bytes=8192,
                              compression='none')
    rig = start_synthetic_rig('--steps', '4000', '--rate-hz', '1000')
    mcap_file = bag / 'killed_0.mcap'
    deadline = time.monotonic() + 30.0
    while mcap_file.stat().st_size < 100_000 and time.monotonic() < deadline:   # several chunks written
        time.sleep(0.05)
    recorder.send(signal.SIGKILL)
    recorder.stop()
    rig.kill()
    rig.communicate(timeout=30)
    assert mcap_file.stat().st_size >= 100_000
    assert not (bag / 'metadata.yaml').exists()
    with pytest.raises(BagError, match='bag_rebuild'):
        BagReader(bag).open()
    # readable as it is: a plain streaming read gets every complete chunk's messages
    streamed = 0
    with open(mcap_file, 'rb') as handle:
        try:
            for _ in NonSeekingReader(handle).iter_messages(log_time_order=False):
                streamed += 1
        except Exception:   # the chunk the kill cut off
            pass
    assert streamed > 0
    done = tool('bag_rebuild', str(bag))
    assert done.returncode == 0, done.stderr
    assert 'recovered' in done.stdout
    with BagReader(bag) as reader:
        messages = list(reader.messages())
    assert len(messages) == streamed
    for topic in ('/clock', '/plant/state'):
        seqs = [m.sequence for m in messages if m.topic == topic]
        assert seqs == list(range(1, len(seqs) + 1))   # every message up to the last chunk
    with RosbagsReader(bag) as reader:
        assert sum(c.msgcount for c in reader.connections) == streamed


def run_recorder(tmp_path, name, params, prefix=()):
    command = [*prefix, str(find_executable('skyhook_recording', 'recorder_node')), '--ros-args']
    for key, value in params.items():
        command += ['-p', f'{key}:={value}']
    return subprocess.run(command, capture_output=True, text=True, timeout=60, cwd=tmp_path)


def test_existing_output_unknown_type_and_bad_parameter_are_refused(tmp_path):
    (tmp_path / 'taken').mkdir()
    done = run_recorder(tmp_path, 'taken', {'output': str(tmp_path / 'taken')})
    assert done.returncode == 2 and 'exists already' in done.stderr
    done = run_recorder(tmp_path, 'unknown', {'output': str(tmp_path / 'unknown'),
                                              'topics': '[/odd=nope_msgs/msg/Thing]'})
    assert done.returncode == 2 and 'nope_msgs/msg/Thing' in done.stderr and 'unknown' in done.stderr
    assert not (tmp_path / 'unknown').exists()
    done = run_recorder(tmp_path, 'chunk', {'output': str(tmp_path / 'chunk'), 'chunk_size_bytes': 10})
    assert done.returncode == 2 and "parameter 'chunk_size_bytes'" in done.stderr
    done = run_recorder(tmp_path, 'topic', {'output': str(tmp_path / 'topic'), 'topics': '[/nowhere]'})
    assert done.returncode == 2 and 'not a rig topic' in done.stderr


def test_full_disk_stops_with_an_error_and_no_complete_bag(tmp_path):
    bag = tmp_path / 'full'
    ready = tmp_path / 'full.ready'
    exe = find_executable('skyhook_recording', 'recorder_node')
    # a 64 KiB file size limit stands in for a full disk (writes fail with EFBIG)
    command = ['bash', '-c', f'ulimit -f 64; trap "" XFSZ; exec {exe} --ros-args -p output:={bag} '
               f'-p use_sim_time:=true -p ready_file:={ready} -p "topics:=[/clock,/plant/state]" '
               f'-p chunk_size_bytes:=4096']
    recorder = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                start_new_session=True)
    try:
        deadline = time.monotonic() + 30
        while not ready.exists() and time.monotonic() < deadline:
            time.sleep(0.02)
        run_synthetic_rig('--steps', '3000', '--rate-hz', '0')
        code = recorder.wait(timeout=30)
    finally:
        if recorder.poll() is None:
            os.killpg(recorder.pid, signal.SIGKILL)
    out = recorder.stdout.read()
    assert code == 3, out
    assert 'File too large' in out and 'incomplete' in out
    assert not (bag / 'metadata.yaml').exists()
    done = tool('bag_rebuild', str(bag))   # what was written before the failure is recoverable
    assert done.returncode == 0 and 'recovered' in done.stdout, done.stderr
    with BagReader(bag) as reader:
        assert reader.message_count > 0


def test_sigterm_finishes_the_bag_like_sigint(tmp_path):
    bag = tmp_path / 'terminated'
    recorder = start_recorder(bag, tmp_path, topics=['/clock', '/plant/state'])
    published = run_synthetic_rig('--steps', '300', '--rate-hz', '0')
    recorder.send(signal.SIGTERM)
    assert recorder.wait(30.0) == 0, recorder.log_text()
    recorder.stop()
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['message_count'] == sum(published['counts'].values()) == 600, (published, recorder.log_text())
    assert not (tmp_path / 'terminated.ready').exists()


def test_discover_records_topics_that_appear_on_the_graph(tmp_path):
    bag = tmp_path / 'discovered'
    recorder = start_recorder(bag, tmp_path, topics=['/clock'], discover=True)
    published = run_synthetic_rig('--steps', '500', '--rate-hz', '0', '--extra-topics', '2')
    assert recorder.stop() == 0, recorder.log_text()
    with BagReader(bag) as reader:
        assert {name: t.message_count for name, t in reader.topics.items()} == published['counts']
    assert 'discovered /synthetic/extra1 (sensor_msgs/msg/JointState)' in recorder.log_text()


def test_replay_window_remap_and_rate_reach_a_recorder(synthetic_bag, tmp_path):
    bag, _, _, _ = synthetic_bag
    out = tmp_path / 'window'
    recorder = start_recorder(out, tmp_path, topics=['/clock', '/replayed/state=sensor_msgs/msg/JointState'])
    replay = NodeProcess('skyhook_recording', 'replay_node', tmp_path / 'window.replay.log', {
        'bag': str(next(bag.glob('*.mcap'))), 'topics': ['/plant/state'], 'remap': ['/plant/state=/replayed/state'],
        'start_offset_s': 0.5, 'stop_offset_s': 1.0, 'rate': 4.0})
    assert replay.wait(60.0) == 0, replay.log_text()
    replay.stop()
    assert recorder.stop() == 0
    with BagReader(bag) as reader:
        expected = [m.data for m in reader.messages(['/plant/state'], start_ns=500_000_000, stop_ns=1_000_000_000)]
    with BagReader(out) as reader:
        replayed = list(reader.messages(['/replayed/state']))
        clocks = [leading_time_ns(m.data) for m in reader.messages(['/clock'])]
    assert [m.data for m in replayed] == expected and len(expected) > 400
    assert clocks[0] == 500_000_000 and clocks[-1] == 1_000_000_000 and clocks == sorted(clocks)


def test_replay_refuses_a_type_mismatch_and_a_corrupt_bag(synthetic_bag, tmp_path):
    from rosgraph_msgs.msg import Clock
    from topic_probe import TopicProbe
    bag, _, _, _ = synthetic_bag
    with TopicProbe({'/typed/elsewhere': Clock}):
        replay = NodeProcess('skyhook_recording', 'replay_node', tmp_path / 'mismatch.log', {
            'bag': str(bag), 'topics': ['/plant/state'], 'remap': ['/plant/state=/typed/elsewhere'],
            'wait_for_subscribers_s': 60.0})
        assert replay.wait(90.0) == 2, replay.log_text()   # at start-up or once discovery shows the probe
        replay.stop()
    assert 'type mismatch on /typed/elsewhere' in replay.log_text()
    (tmp_path / 'junk.mcap').write_bytes(b'\x89MCAP0\r\n' + b'\x07' * 100 + b'\x89MCAP0\r\n')
    replay = NodeProcess('skyhook_recording', 'replay_node', tmp_path / 'junk.log',
                         {'bag': str(tmp_path / 'junk.mcap')})
    assert replay.wait(60.0) == 2
    replay.stop()
    assert 'error:' in replay.log_text() and 'junk.mcap' in replay.log_text()
