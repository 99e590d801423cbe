"""The bag format module: what it writes is a rosbag2 v9 bag every reader opens."""

from __future__ import annotations

import errno
import os
import shutil

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap.records import Chunk, Message
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap_ros2.decoder import DecoderFactory
from rosbags.rosbag2 import Reader as RosbagsReader
from rosbags.typesys import Stores, get_typestore

from skyhook_recording import BagError, BagReader, BagWriter, OfferedQos, leading_time_ns, message_type, rebuild_bag
from skyhook_recording import writer as bag_writer

STORE = get_typestore(Stores.ROS2_JAZZY)
JOINT_STATE = 'sensor_msgs/msg/JointState'
CLOCK = 'rosgraph_msgs/msg/Clock'

# Every key rosbag2 (Jazzy) reads from metadata.yaml version 9 (rosbag2_storage/yaml.hpp decode).
ROSBAG2_V9_KEYS = {'version', 'storage_identifier', 'duration', 'starting_time', 'message_count',
                   'topics_with_message_count', 'relative_file_paths', 'compression_format',
                   'compression_mode', 'files', 'custom_data', 'ros_distro'}
ROSBAG2_TOPIC_KEYS = {'name', 'type', 'serialization_format', 'offered_qos_profiles', 'type_description_hash'}
ROSBAG2_QOS_KEYS = {'history', 'depth', 'reliability', 'durability', 'deadline', 'lifespan', 'liveliness',
                    'liveliness_lease_duration', 'avoid_ros_namespace_conventions'}


def joint_state_cdr(k: int) -> bytes:
    msg = STORE.types[JOINT_STATE](
        header=STORE.types['std_msgs/msg/Header'](
            stamp=STORE.types['builtin_interfaces/msg/Time'](sec=k // 1000, nanosec=(k % 1000) * 1_000_000),
            frame_id=''),
        name=['wheel', 'body'], position=np.array([1e-3 * k, -2e-3 * k]), velocity=np.array([float(k), 0.5]),
        effort=np.array([], dtype=np.float64))
    return bytes(STORE.serialize_cdr(msg, JOINT_STATE))


def clock_cdr(t_ns: int) -> bytes:
    msg = STORE.types[CLOCK](clock=STORE.types['builtin_interfaces/msg/Time'](sec=t_ns // 10**9,
                                                                               nanosec=t_ns % 10**9))
    return bytes(STORE.serialize_cdr(msg, CLOCK))


def write_bag(path, steps=500, chunk_size_bytes=4096):
    qos = OfferedQos(history='unknown', depth=0, reliability='reliable', durability='volatile')
    with BagWriter(path, chunk_size_bytes=chunk_size_bytes) as writer:
        clock = writer.add_topic('/clock', CLOCK, [qos])
        state = writer.add_topic('/plant/state', JOINT_STATE, [qos])
        for k in range(steps):
            t = k * 1_000_000
            writer.write(clock, t, clock_cdr(t), publish_time_ns=10**18 + 2 * k, sequence=k + 1)
            writer.write(state, t, joint_state_cdr(k), publish_time_ns=10**18 + 2 * k + 1, sequence=k + 1)
    return path


@pytest.fixture
def small_bag(tmp_path):
    return write_bag(tmp_path / 'run')


def test_metadata_has_every_rosbag2_v9_key_and_right_counts(small_bag):
    info = yaml.safe_load((small_bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert ROSBAG2_V9_KEYS <= set(info)
    assert info['version'] == 9 and info['storage_identifier'] == 'mcap'
    assert info['message_count'] == 1000
    assert info['duration']['nanoseconds'] == 499 * 1_000_000
    assert info['starting_time']['nanoseconds_since_epoch'] == 0
    assert info['relative_file_paths'] == ['run_0.mcap'] and (small_bag / 'run_0.mcap').is_file()
    assert info['files'][0]['message_count'] == 1000 and set(info['files'][0]) == {
        'path', 'starting_time', 'duration', 'message_count'}
    for entry in info['topics_with_message_count']:
        assert entry['message_count'] == 500
        assert ROSBAG2_TOPIC_KEYS <= set(entry['topic_metadata'])
        qos = entry['topic_metadata']['offered_qos_profiles']
        assert isinstance(qos, list) and ROSBAG2_QOS_KEYS <= set(qos[0])
        assert qos[0]['reliability'] == 'reliable'
        assert entry['topic_metadata']['type_description_hash'].startswith('RIHS01_')


def test_rosbags_reads_topics_counts_and_values(small_bag):
    with RosbagsReader(small_bag) as reader:
        counts = {c.topic: (c.msgtype, c.msgcount) for c in reader.connections}
        assert counts == {'/clock': (CLOCK, 500), '/plant/state': (JOINT_STATE, 500)}
        states = [(t, STORE.deserialize_cdr(raw, c.msgtype)) for c, t, raw in reader.messages()
                  if c.topic == '/plant/state']
    assert [t for t, _ in states] == [k * 1_000_000 for k in range(500)]
    assert states[123][1].position.tolist() == [0.123, -0.246]


def test_mcap_reader_with_ros2_decoder_sees_profile_schema_qos_summary(small_bag):
    with open(small_bag / 'run_0.mcap', 'rb') as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
        assert summary.statistics.message_count == 1000
        assert set(summary.statistics.channel_message_counts.values()) == {500}
        assert len(summary.chunk_indexes) > 5
        assert all(ci.message_index_offsets for ci in summary.chunk_indexes)
        schemas = {s.name: s for s in summary.schemas.values()}
        assert schemas[JOINT_STATE].encoding == 'ros2msg'
        assert 'MSG: std_msgs/Header' in schemas[JOINT_STATE].data.decode()
        for channel in summary.channels.values():
            assert channel.message_encoding == 'cdr'
            assert 'reliability: reliable' in channel.metadata['offered_qos_profiles']
        assert [m.name for m in reader.iter_metadata()] == ['rosbag2']
        decoded = [(m.log_time, m.publish_time, m.sequence, d) for _, c, m, d in reader.iter_decoded_messages()
                   if c.topic == '/plant/state']
    log_time, publish_time, sequence, msg = decoded[42]
    assert (log_time, publish_time, sequence) == (42_000_000, 10**18 + 85, 43)
    assert list(msg.velocity) == [42.0, 0.5] and list(msg.name) == ['wheel', 'body']


def test_message_type_gives_full_definition_and_ros_hash():
    js = message_type(JOINT_STATE)
    assert js.definition.startswith('std_msgs/Header header\n')
    assert 'MSG: builtin_interfaces/Time' in js.definition
    # the hash the ROS graph reports for sensor_msgs/msg/JointState (Jazzy)
    assert js.type_hash == 'RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e'
    with pytest.raises(BagError, match='unknown'):
        message_type('nope_msgs/msg/Nothing')
    with pytest.raises(BagError, match='pkg/msg/Type'):
        message_type('JointState')


def test_leading_time_reads_header_stamp_and_clock():
    assert leading_time_ns(joint_state_cdr(1234)) == 1_234_000_000
    assert leading_time_ns(clock_cdr(987_654_321_012)) == 987_654_321_012
    with pytest.raises(BagError):
        leading_time_ns(b'\x00\x01\x00')


def test_writer_refuses_misuse(tmp_path):
    (tmp_path / 'exists').mkdir()
    with pytest.raises(BagError, match='exists already'):
        BagWriter(tmp_path / 'exists')
    with pytest.raises(BagError, match='chunk_size_bytes'):
        BagWriter(tmp_path / 'a', chunk_size_bytes=10)
    with pytest.raises(BagError, match='compression'):
        BagWriter(tmp_path / 'a', compression='gzip')
    writer = BagWriter(tmp_path / 'b')
    with pytest.raises(BagError, match='not open'):
        writer.add_topic('/x', JOINT_STATE)
    writer.open()
    topic = writer.add_topic('/x', JOINT_STATE)
    with pytest.raises(BagError, match='already added'):
        writer.add_topic('/x', JOINT_STATE)
    with pytest.raises(BagError, match='was not added'):
        writer.write(topic + 7, 0, b'')
    writer.close()
    with pytest.raises(BagError, match='not open'):
        writer.write(topic, 0, joint_state_cdr(0))
    with pytest.raises(BagError, match='already opened'):
        writer.open()


def test_error_inside_context_leaves_an_incomplete_bag(tmp_path):
    with pytest.raises(RuntimeError):
        with BagWriter(tmp_path / 'x') as writer:
            writer.add_topic('/x', JOINT_STATE)
            raise RuntimeError('boom')
    assert not (tmp_path / 'x' / 'metadata.yaml').exists()


def test_disk_full_is_a_clear_error_and_no_complete_bag(tmp_path, monkeypatch):
    writer = BagWriter(tmp_path / 'full', chunk_size_bytes=1024)
    writer.open()
    topic = writer.add_topic('/plant/state', JOINT_STATE)
    real_write = os.write

    def full(fd, data):
        if len(data) > 200:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real_write(fd, data)

    monkeypatch.setattr(bag_writer.os, 'write', full)
    with pytest.raises(BagError, match='No space left on device.*incomplete'):
        for k in range(1000):
            writer.write(topic, k, joint_state_cdr(k))
    assert not writer.is_open
    with pytest.raises(BagError, match='not open'):
        writer.close()
    assert not (tmp_path / 'full' / 'metadata.yaml').exists()


def test_reader_refuses_truncated_corrupt_and_missing(small_bag, tmp_path):
    data = (small_bag / 'run_0.mcap').read_bytes()
    cut = tmp_path / 'cut'
    cut.mkdir()
    (cut / 'cut_0.mcap').write_bytes(data[: len(data) // 2])
    with pytest.raises(BagError, match='truncated.*bag_rebuild'):
        BagReader(cut).open()
    with open(small_bag / 'run_0.mcap', 'rb') as handle:
        chunk_offset = make_reader(handle).get_summary().chunk_indexes[3].chunk_start_offset
    bad = bytearray(data)
    bad[chunk_offset + 80: chunk_offset + 100] = b'\xff' * 20
    corrupt = tmp_path / 'corrupt.mcap'
    corrupt.write_bytes(bytes(bad))
    with BagReader(corrupt) as reader:   # a bare .mcap file opens too
        with pytest.raises(BagError, match='corrupt'):
            list(reader.messages())
    (tmp_path / 'junk.mcap').write_bytes(b'not a bag at all')
    with pytest.raises(BagError, match='not an MCAP file'):
        BagReader(tmp_path / 'junk.mcap').open()
    with pytest.raises(BagError, match='no such bag'):
        BagReader(tmp_path / 'nothing').open()
    with BagReader(small_bag) as reader:
        with pytest.raises(BagError, match='has no topic /road/profile'):
            list(reader.messages(['/road/profile']))


def complete_chunk_messages(path) -> int:
    """Messages in the chunks that are complete in a cut-off file (independent scan)."""
    count = 0
    with open(path, 'rb') as handle:
        try:
            for record in StreamReader(handle, emit_chunks=True).records:
                if isinstance(record, Chunk):
                    count += sum(isinstance(r, Message) for r in breakup_chunk(record))
        except Exception:  # the cut-off record
            pass
    return count


@pytest.mark.parametrize('fraction', [0.3, 0.77, 0.999])
def test_rebuild_recovers_every_message_of_the_complete_chunks(small_bag, tmp_path, fraction):
    data = (small_bag / 'run_0.mcap').read_bytes()
    cut = tmp_path / 'killed'
    cut.mkdir()
    (cut / 'killed_0.mcap').write_bytes(data[: int(len(data) * fraction)])
    expected = complete_chunk_messages(cut / 'killed_0.mcap')
    assert expected > 0
    result = rebuild_bag(cut)
    assert result.truncated and result.message_count == expected
    with BagReader(cut) as reader:
        messages = list(reader.messages())
    assert len(messages) == expected
    for topic in ('/clock', '/plant/state'):
        seqs = [m.sequence for m in messages if m.topic == topic]
        assert seqs == list(range(1, len(seqs) + 1))   # a gap-free prefix of the run
    with RosbagsReader(cut) as reader:
        assert sum(c.msgcount for c in reader.connections) == expected
        qos = reader.connections[0].ext.offered_qos_profiles
    assert qos and qos[0].depth == 0
    with pytest.raises(BagError, match='exists'):
        rebuild_bag(cut)


def test_rebuild_of_a_complete_file_keeps_everything(small_bag, tmp_path):
    copy = tmp_path / 'copy'
    shutil.copytree(small_bag, copy)
    (copy / 'metadata.yaml').unlink()
    result = rebuild_bag(copy)
    assert not result.truncated and result.message_count == 1000
    assert result.topic_counts == {'/clock': 500, '/plant/state': 500}


def test_rebuild_refuses_what_is_not_mcap(tmp_path):
    junk = tmp_path / 'junk'
    junk.mkdir()
    (junk / 'junk_0.mcap').write_bytes(b'\x00' * 5)
    with pytest.raises(BagError, match='not a readable MCAP'):
        rebuild_bag(junk)


def test_message_type_of_a_workspace_package_from_its_msg_files(tmp_path, monkeypatch):
    share = tmp_path / 'share' / 'rigtest_msgs' / 'msg'
    share.mkdir(parents=True)
    (share / 'Sample.msg').write_text('std_msgs/Header header\nrigtest_msgs/Part part\nfloat64 value_m\n')
    (share / 'Part.msg').write_text('# a nested type\nint32 index\n')
    monkeypatch.setenv('AMENT_PREFIX_PATH', f'{tmp_path}{os.pathsep}/nonexistent')
    sample = message_type('rigtest_msgs/msg/Sample')
    assert sample.definition.splitlines()[:3] == ['std_msgs/Header header', 'rigtest_msgs/Part part',
                                                  'float64 value_m']
    assert 'MSG: rigtest_msgs/Part\nint32 index' in sample.definition
    assert sample.type_hash.startswith('RIHS01_')
    with BagWriter(tmp_path / 'custom') as writer:
        writer.add_topic('/sample', sample)
    with BagReader(tmp_path / 'custom') as reader:
        assert reader.topics['/sample'].msgtype == 'rigtest_msgs/msg/Sample'


def write_namespaced_bag(path, namespaces, steps=20):
    """A bag with a clock and states under each namespace (e.g. ['/rig1'], or two rigs)."""
    with BagWriter(path) as writer:
        ids = {ns: (writer.add_topic(f'{ns}/clock', CLOCK), writer.add_topic(f'{ns}/plant/state', JOINT_STATE))
               for ns in namespaces}
        for k in range(steps):
            t = k * 1_000_000
            for n, (clock, state) in enumerate(ids.values()):
                writer.write(clock, t, clock_cdr(t), sequence=k + 1)
                writer.write(state, t, joint_state_cdr(k + n), sequence=k + 1)
    return path


def test_a_namespaced_rigs_bag_reads_by_rig_names(tmp_path):
    bag = write_namespaced_bag(tmp_path / 'rig1', ['/rig1'])
    with BagReader(bag) as reader:
        assert reader.rig_namespace == '/rig1'
        assert set(reader.topics) == {'/clock', '/plant/state'}
        assert reader.topics['/plant/state'].message_count == 20
        messages = list(reader.messages(['/plant/state', '/clock']))
        assert {m.topic for m in messages} == {'/clock', '/plant/state'} and len(messages) == 40
        state = next(m for m in messages if m.topic == '/plant/state')
        assert list(reader.decode(state).name) == ['wheel', 'body']
    with BagReader(bag, rig_names=False) as stored:
        assert set(stored.topics) == {'/rig1/clock', '/rig1/plant/state'}
    with BagReader(write_bag(tmp_path / 'root', steps=5)) as reader:   # today's bags: as stored
        assert reader.rig_namespace == '' and set(reader.topics) == {'/clock', '/plant/state'}


def test_a_bag_of_two_rigs_reads_one_rig_by_its_namespace(tmp_path):
    bag = write_namespaced_bag(tmp_path / 'two', ['/rig1', '/rig2'])
    with BagReader(bag) as reader:   # no choice made: the stored names, and a hint where a rig name is asked for
        assert reader.rig_namespace is None and '/rig2/plant/state' in reader.topics
        with pytest.raises(BagError, match='several namespaces'):
            list(reader.messages(['/plant/state']))
    with BagReader(bag, namespace='rig2') as reader:
        assert reader.rig_namespace == '/rig2'
        assert {'/clock', '/plant/state', '/rig1/plant/state'} <= set(reader.topics)
        first = next(reader.messages(['/plant/state']))
        assert first.topic == '/plant/state' and reader.decode(first).position[0] == pytest.approx(1e-3)
    with pytest.raises(BagError, match='no rig in namespace /rig3'):
        BagReader(bag, namespace='/rig3').open()
