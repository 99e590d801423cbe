"""The replay's `rate`: each message goes out at its log time divided by `rate` of wall time.

The bag is sparse (about 190 /plant/state messages over 2.5 s of log time, irregular gaps,
bursts sharing one log time and a 0.4 s pause), so the Python probe keeps up at every
rate and what it measures is the replay's pacing, not its own lag. The probe notes the
monotonic time each message arrives. The replay never sends a message early, while a
loaded machine (the probe's or the replay's thread descheduled) only makes some late;
so the line is fitted under the points (their lower envelope), which such a stall does
not bend, and its slope against the log times must be 1/rate. Most messages, and the
first one (the replay once counted its start-up work as lag, sending the first tenth
of a second in a burst), lie on that line. At rate 0 the whole bag arrives in a small
part of its length. Every run delivers every message once, in order, and one /clock
per distinct log time.

Each run ends with the replay's exit flush, which returns once the probe has
acknowledged everything; with Fast DDS that comes at the writer's 3 s heartbeat, so a
run costs its start-up plus a multiple of 3 s, and the bag fits in one period at rate 1.
"""

from __future__ import annotations

import random
import time

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from scipy.optimize import linprog
from sensor_msgs.msg import JointState
from std_msgs.msg import Header
from topic_probe import TopicProbe

from skyhook_bringup.node_processes import NodeProcess
from skyhook_common.stamps import NS_PER_S
from skyhook_common.topics import CLOCK, PLANT_STATE
from skyhook_recording import BagReader, BagWriter, OfferedQos

pytestmark = [pytest.mark.integration, pytest.mark.slow]

START_NS = 10 * NS_PER_S          # the bag's first log time
SPAN_NS = 2_500_000_000           # and its length
GAPS_MS = (0, 0, 5, 10, 20, 30)   # 0: a burst of messages logged together
PAUSE_AT_NS, PAUSE_NS = START_NS + 1_200_000_000, 400_000_000
# Measured on the 2-core machine at load 2-5 (18 runs at rates 0.5, 1, 4): slope within
# 0.06 %, median lateness below 1.5 ms, first message below 5 ms late, the latest 170 ms.
SLOPE_TOLERANCE = 0.01            # relative
MEDIAN_LATE_S = 0.01
FIRST_LATE_S = 0.05               # the start-up burst made it 50-200 ms
RATE0_SHARE = 0.2                 # rate 0 delivers the bag within this share of its length (measured 2 %)


def stamp_ns(stamp) -> int:
    return stamp.sec * NS_PER_S + stamp.nanosec


def sparse_log_times() -> list[int]:
    rng = random.Random(20261212)
    times, t, paused = [], START_NS, False
    while t <= START_NS + SPAN_NS:
        times.append(t)
        t += rng.choice(GAPS_MS) * 1_000_000
        if not paused and t >= PAUSE_AT_NS:
            t, paused = t + PAUSE_NS, True
    return times


@pytest.fixture(scope='module')
def sparse_bag(tmp_path_factory):
    """(bag path, log times): message k is stamped with its log time and carries k as its position."""
    path = tmp_path_factory.mktemp('pacing') / 'sparse'
    times = sparse_log_times()
    qos = OfferedQos(history='unknown', depth=0, reliability='reliable', durability='volatile')
    with BagWriter(path) as writer:
        topic = writer.add_topic(PLANT_STATE, 'sensor_msgs/msg/JointState', [qos])
        for k, t in enumerate(times):
            sec, nanosec = divmod(t, NS_PER_S)
            msg = JointState(header=Header(stamp=Time(sec=sec, nanosec=nanosec)), name=['index'],
                             position=[float(k)])
            writer.write(topic, t, serialize_message(msg), sequence=k + 1)
    with BagReader(path) as reader:
        assert reader.topics[PLANT_STATE].message_count == len(times)
        assert (reader.start_time_ns, reader.end_time_ns) == (times[0], times[-1])
    return path, times


def play(bag, times, rate: float, log_path):
    """Play the bag at `rate` into a probe; (log times in ns, wall receive times in s) of the states."""
    states, clocks = [], []

    def on_message(topic, msg):
        now = time.monotonic()
        if topic == PLANT_STATE:
            states.append((round(msg.position[0]), stamp_ns(msg.header.stamp), now))
        else:
            clocks.append(stamp_ns(msg.clock))

    with TopicProbe({PLANT_STATE: JointState, CLOCK: Clock}, name='pacing_probe', on_message=on_message) as probe:
        # the replay starts playing once it has matched the probe (both topics), never without it
        replay = NodeProcess('skyhook_recording', 'replay_node', log_path, {
            'bag': str(bag), 'rate': rate, 'min_subscribers': 1, 'wait_for_subscribers_s': 60.0})
        assert replay.wait(60.0 + SPAN_NS / NS_PER_S / max(rate, 0.1)) == 0, replay.log_text()[-2000:]
        # the replay's exit flush waited for the probe's acknowledgements: all is there to take
        assert probe.wait_for(lambda: len(states) >= len(times) and len(clocks) >= len(set(times)), 10.0), \
            f'{len(states)} of {len(times)} states received'
    log = replay.log_text()
    assert 'playing anyway' not in log and f'replay done: {PLANT_STATE} {len(times)}' in log, log
    assert [k for k, _, _ in states] == list(range(len(times))), 'states lost, repeated or out of order'
    assert [t for _, t, _ in states] == times
    assert clocks == sorted(set(times)), 'not one /clock per distinct log time, in order'
    return np.array([t for _, t, _ in states]), np.array([w for _, _, w in states])


def lower_envelope(x, y):
    """(slope, lateness): the line under every point (x, y) closest to them in sum, and each point's height above it."""
    fit = linprog(c=[-len(x), -x.sum()], A_ub=np.column_stack([np.ones_like(x), x]), b_ub=y,
                  bounds=[(None, None)] * 2)
    assert fit.success, fit.message
    intercept, slope = fit.x
    return slope, y - (intercept + slope * x)


@pytest.mark.parametrize('rate', [1.0, 4.0])
def test_messages_arrive_at_their_log_times_scaled_by_the_rate(sparse_bag, tmp_path, rate, record_property):
    bag, times = sparse_bag
    log_ns, wall_s = play(bag, times, rate, tmp_path / 'replay.log')
    slope, late_s = lower_envelope((log_ns - log_ns[0]) / NS_PER_S, wall_s - wall_s[0])
    record_property('slope_times_rate', slope * rate)
    record_property('median_late_s', np.median(late_s))
    record_property('first_late_s', late_s[0])
    record_property('max_late_s', late_s.max())
    assert abs(slope * rate - 1.0) < SLOPE_TOLERANCE, f'slope {slope:.5f}, expected {1 / rate:.5f}'
    assert np.median(late_s) < MEDIAN_LATE_S, f'half the messages {np.median(late_s) * 1e3:.1f} ms late or more'
    assert late_s[0] < FIRST_LATE_S, f'the first message {late_s[0] * 1e3:.1f} ms late'


def test_rate_0_delivers_the_whole_bag_much_faster_than_real_time(sparse_bag, tmp_path, record_property):
    bag, times = sparse_bag
    _, wall_s = play(bag, times, 0.0, tmp_path / 'replay.log')
    span_s = wall_s[-1] - wall_s[0]
    record_property('wall_span_s', span_s)
    assert span_s < RATE0_SHARE * (times[-1] - times[0]) / NS_PER_S, f'rate 0 took {span_s:.3f} s'
