"""Recorder/replay configuration, log-time rules, loss counting and the command comparison."""

from __future__ import annotations

import math
import struct

import pytest

from skyhook_common.errors import ParameterError
from skyhook_recording import Command, compare_commands, has_header
from skyhook_recording.config import (
    AT_RECEIPT,
    CLOCK_VALUE,
    RIG_TOPIC_TYPES,
    STAMP,
    STAMP_OR_ZERO,
    LogClock,
    Received,
    RecorderConfig,
    ReplayConfig,
    SequenceGaps,
    parse_remap,
    parse_topic_spec,
    time_rule,
)


def stamped(t_ns: int) -> bytes:
    return b'\x00\x01\x00\x00' + struct.pack('<iI', *divmod(t_ns, 10**9))


def clock(t_ns: int, received_ns: int) -> Received:
    return Received('/clock', stamped(t_ns), received_ns, received_ns - 5, 0, CLOCK_VALUE)


def state(stamp_ns: int, received_ns: int) -> Received:
    return Received('/plant/state', stamped(stamp_ns), received_ns, received_ns - 5, 0, STAMP_OR_ZERO)


def diagnostics(stamp_ns: int, received_ns: int) -> Received:
    return Received('/diagnostics', stamped(stamp_ns), received_ns, received_ns - 5, 0, STAMP)


def text(received_ns: int) -> Received:
    return Received('/analysis/rig_configuration', b'\x00\x01\x00\x00\x03\x00\x00\x00{}\x00', received_ns,
                    received_ns - 5, 0, AT_RECEIPT)


def test_log_time_is_the_stamp_the_clock_value_or_the_sim_time_of_receipt():
    rc = LogClock(use_sim_time=True)
    # taken out of order (the others first, clocks last), as the recorder takes them;
    # state 3_000 is received before its clock (a road sample, sent ahead, would be too)
    batch = [state(1_000, 15), text(16), state(3_000, 25), diagnostics(0, 26), state(0, 5), diagnostics(2_500, 27),
             clock(1_000, 10), clock(2_000, 20), clock(3_000, 30)]
    ordered = [(t, m.topic, m.received_ns) for t, m in rc.order(batch)]
    assert ordered == [(0, '/plant/state', 5), (1_000, '/clock', 10), (1_000, '/plant/state', 15),
                       (1_000, '/analysis/rig_configuration', 16), (2_000, '/clock', 20),
                       (3_000, '/plant/state', 25),
                       (2_000, '/diagnostics', 26),      # stamp 0 on /diagnostics: unset, at receipt
                       (2_500, '/diagnostics', 27), (3_000, '/clock', 30)]
    assert [t for t, _ in rc.order([text(40), diagnostics(0, 41)])] == [3_000, 3_000]   # carried over


def test_stamp_zero_is_t0_on_the_rig_streams_and_unset_elsewhere():
    rc = LogClock(use_sim_time=True)
    rc.order([clock(5_000, 1)])
    assert [t for t, _ in rc.order([state(0, 2), diagnostics(0, 3)])] == [0, 5_000]


def test_time_rules_follow_the_type_and_the_topic():
    assert time_rule('/clock', 'rosgraph_msgs/msg/Clock') == CLOCK_VALUE
    assert time_rule('/plant/signals', 'sensor_msgs/msg/JointState') == STAMP_OR_ZERO
    assert time_rule('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray') == STAMP
    assert time_rule('/my/pose', 'geometry_msgs/msg/PoseStamped') == STAMP
    assert time_rule('/analysis/rig_configuration', 'std_msgs/msg/String') == AT_RECEIPT
    assert time_rule('/parameter_events', 'rcl_interfaces/msg/ParameterEvent') == AT_RECEIPT   # wall-time stamp
    assert has_header('# a comment\n\nstd_msgs/Header header\nfloat64 x\n')
    assert not has_header('builtin_interfaces/Time stamp\n')


def test_wall_log_time_without_sim_time():
    rc = LogClock(use_sim_time=False)
    assert [t for t, _ in rc.order([state(9_000, 7), clock(1_000, 3)])] == [3, 7]


def test_sim_time_never_goes_back_and_bad_times_are_counted():
    rc = LogClock(use_sim_time=True)
    rc.order([clock(5_000, 1)])
    # a clock that goes back is logged at its value; the sim time of receipt stays
    assert [t for t, _ in rc.order([clock(4_000, 2), text(3)])] == [4_000, 5_000]
    assert [t for t, _ in rc.order([Received('/clock', b'\x00', 4, 0, 0, CLOCK_VALUE)])] == [5_000]
    assert rc.bad_clocks == 1
    bad = [Received('/plant/state', b'\x00', 5, 0, 0, STAMP_OR_ZERO), state(-1_000_000_000, 6)]
    assert [t for t, _ in rc.order(bad)] == [5_000, 5_000] and rc.bad_stamps == 2


def test_sequence_gaps_count_lost_messages_of_one_publisher():
    gaps = SequenceGaps()
    for seq in (1, 2, 3, 7, 8, 10):
        gaps.see('/a', seq)
    assert gaps.lost == {'/a': 4} and gaps.total == 4
    gaps.see('/b', 5, single_publisher=False)
    gaps.see('/b', 9, single_publisher=False)
    assert gaps.total == 4
    assert gaps.before_first == {}, 'both topics were held from their first message or have several publishers'


def test_a_topic_joined_late_is_counted_apart_from_the_gaps():
    gaps = SequenceGaps()
    for seq in (6955, 6956, 6958):
        gaps.see('/damper/command', seq)
    assert gaps.before_first == {'/damper/command': 6954} and gaps.lost == {'/damper/command': 1}


def test_topic_specs():
    assert parse_topic_spec('/plant/state') == ('/plant/state', 'sensor_msgs/msg/JointState')
    assert parse_topic_spec('/x:std_msgs/msg/String') == parse_topic_spec('/x=std_msgs/msg/String') \
        == ('/x', 'std_msgs/msg/String')
    with pytest.raises(ParameterError, match='not a rig topic'):
        parse_topic_spec('/x')
    with pytest.raises(ParameterError, match='absolute'):
        parse_topic_spec('x')


def test_recorder_config_defaults_and_refusals():
    config = RecorderConfig.from_specs('out', [])
    assert dict(config.topics) == RIG_TOPIC_TYPES
    for kwargs, name in [({'chunk_size_bytes': 10}, 'chunk_size_bytes'), ({'compression': 'gzip'}, 'compression'),
                         ({'qos_depth': 0}, 'qos_depth')]:
        with pytest.raises(ParameterError, match=name):
            RecorderConfig('out', **kwargs)
    with pytest.raises(ParameterError, match='output'):
        RecorderConfig('')
    with pytest.raises(ParameterError, match='repeat'):
        RecorderConfig.from_specs('out', ['/clock', '/clock'])
    with pytest.raises(ParameterError, match='ready_topics'):
        RecorderConfig.from_specs('out', ['/clock'], ready_topics=('/damper/command',))


def test_replay_config_refusals():
    assert ReplayConfig('b', remap=(('/a', '/b'),)).published_name('/a') == '/b'
    assert ReplayConfig('b', stop_offset_s=2.5).stop_offset_ns == 2_500_000_000
    for kwargs, name in [({'rate': -1.0}, 'rate'), ({'rate': math.nan}, 'rate'),
                         ({'start_offset_s': 2.0, 'stop_offset_s': 1.0}, 'stop_offset_s'),
                         ({'lockstep_topic': '/plant/state'}, 'lockstep_reply_topic'),
                         ({'topics': ('/clock',)}, 'topics'), ({'reply_timeout_s': 0.0}, 'reply_timeout_s'),
                         ({'clock_silent_timeout_s': -1.0}, 'clock_silent_timeout_s'),
                         ({'topics': ('/road/profile',), 'lockstep_topic': '/plant/state',
                           'lockstep_reply_topic': '/damper/command'}, 'lockstep_topic')]:
        with pytest.raises(ParameterError, match=name):
            ReplayConfig('b', **kwargs)
    with pytest.raises(ParameterError, match='bag'):
        ReplayConfig('')


def test_remap_entries():
    assert parse_remap(['/a:=/b', '/c=/d']) == {'/a': '/b', '/c': '/d'}
    with pytest.raises(ParameterError, match='remap'):
        parse_remap(['/a'])


def commands(values_by_step, start=0):
    return [Command((start + k) * 1_000_000, v) for k, v in enumerate(values_by_step)]


def test_identical_commands_compare_equal():
    run = commands([(1.0, 0.1), (2.0, 0.2), (-3.5, 0.3)])
    result = compare_commands(run, list(run))
    assert result.ok and result.compared == 3 and result.max_difference == 0.0


def test_mismatches_are_counted_and_the_first_reported():
    expected = commands([(1.0, 0.1), (2.0, 0.2), (3.0, 0.3), (4.0, 0.4)])
    actual = commands([(1.0, 0.1), (2.5, 0.2), (3.0, 0.3), (4.0, 0.1)])
    result = compare_commands(expected, actual)
    assert not result.ok
    assert [m.stamp_ns for m in result.mismatches] == [1_000_000, 3_000_000]
    assert result.max_difference == pytest.approx(0.5)
    text = result.summary()
    assert '2 mismatched' in text and 'first mismatch at stamp 0.001000000 s' in text
    assert compare_commands(expected, actual, tolerance=0.6).ok


def test_missing_step_inside_the_common_range_is_a_mismatch_outside_is_not():
    expected = commands([(float(k), 0.0) for k in range(10)])
    actual = [c for c in commands([(float(k), 0.0) for k in range(10)]) if c.stamp_ns != 4_000_000][2:8]
    result = compare_commands(expected, actual)
    assert [m.stamp_ns for m in result.mismatches] == [4_000_000]
    assert result.mismatches[0].actual is None and math.isinf(result.max_difference)
    assert (result.only_expected, result.only_actual) == (3, 0)   # steps 0, 1 and 9


def test_a_command_repeated_unchanged_is_listed_one_changed_fails():
    run = commands([(1.0, 0.1), (2.0, 0.2), (3.0, 0.3)])
    repeated = compare_commands(run, [run[0], run[0], *run[1:]])
    assert repeated.ok and (repeated.repeats, repeated.duplicates) == (1, 0)
    assert '1 commands repeated unchanged' in repeated.summary()
    changed = compare_commands(run, [run[0], Command(run[0].stamp_ns, (1.5, 0.1)), *run[1:]])
    assert not changed.ok and changed.duplicates == 1
    assert 'more than once with different values' in changed.summary()


def test_nothing_in_common_is_not_ok():
    result = compare_commands(commands([(1.0, 0.0)]), commands([(1.0, 0.0)], start=5))
    assert not result.ok and result.compared == 0
    assert not compare_commands([], []).ok
    with pytest.raises(ValueError):
        compare_commands([], [], tolerance=-1.0)
