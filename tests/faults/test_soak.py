"""A short soak (benchmarks/soak.py, 60 s of sim time) and the soak's checks failing when they should.

The long run (an hour of sim time) is not for CI; its figures are in the README.
"""

import csv

import pytest
import soak

pytestmark = pytest.mark.integration

SIM_S = 60.0
STEPS = 60_000


@pytest.fixture(scope='module')
def short_soak(tmp_path_factory):
    out = tmp_path_factory.mktemp('soak') / 'out'
    lines = []
    code, checks = soak.run_soak(out, SIM_S, sample_s=2.0, warmup_s=15.0, bound_mib=soak.RSS_BOUND_MIB,
                                 timeout_s=900.0, keep_bag=True, progress=lines.append)
    return out, code, checks, '\n'.join(lines)


def test_a_short_soak_passes_every_check(short_soak):
    out, code, checks, text = short_soak
    assert code == 0, text[-4000:]
    names = {c.name for c in checks}
    assert {f'RSS growth {node}' for node in soak.NODES} <= names
    assert {'messages /plant/state', 'messages /damper/command', 'messages /road/profile', 'messages /clock',
            'messages /plant/signals', 'recorder sequence gaps', 'plant steps vs /plant/state',
            'plant steps vs /damper/command'} <= names
    assert all(c.ok for c in checks)
    assert f'{STEPS} steps (summary), {STEPS + 1} in the bag' in text
    with open(out / 'rss.csv', newline='') as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) >= 5 and float(rows[-1]['sim_s']) > SIM_S / 2   # the progress monitor follows /clock
    assert all(int(rows[-2][f'{node}_rss_kib']) > 10_000 for node in soak.NODES)


def test_memory_growth_beyond_the_bound_fails():
    samples = [soak.RssSample(w, s, {'plant': kib, 'road': 60_000})
               for w, s, kib in ((0, 0, 40_000), (5, 10, 60_000), (10, 20, 61_000), (15, 30, 100_000),
                                 (20, 40, 95_000))]
    figures = soak.memory_figures(samples, warmup_s=10.0)
    plant, road = soak.check_memory(figures, bound_mib=32.0)
    assert not plant.ok and 'growth after warm-up +39.1 MiB' in plant.detail
    assert road.ok
    assert figures[0].start_mib == 40_000 / 1024 and figures[0].end_mib == 95_000 / 1024
    with pytest.raises(ValueError, match='no RSS sample after the warm-up'):
        soak.memory_figures(samples, warmup_s=50.0)


def test_a_lost_message_and_a_step_count_off_by_one_fail(short_soak):
    out, code, _, _ = short_soak
    assert code == 0
    bag = out / 'bag'
    published = {'/plant/state': STEPS + 1, '/damper/command': STEPS + 2}
    checks = {c.name: c for c in soak.check_messages(bag, published, STEPS)}
    assert checks['messages /plant/state'].ok
    assert not checks['messages /damper/command'].ok and 'lost 1' in checks['messages /damper/command'].detail
    checks = {c.name: c for c in soak.check_messages(bag, published, STEPS - 1)}
    assert not checks['plant steps vs /plant/state'].ok and not checks['plant steps vs /damper/command'].ok


def _stamped_bag(path, state_stamps_and_x):
    """A bag of /plant/state and /damper/command messages with the given (stamp ns, value) pairs."""
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from skyhook_recording import BagWriter
    with BagWriter(path) as writer:
        ids = {topic: writer.add_topic(topic, 'sensor_msgs/msg/JointState') for topic in ('/plant/state',
                                                                                         '/damper/command')}
        for i, (stamp, x) in enumerate(state_stamps_and_x):
            msg = JointState(name=['wheel', 'body'], position=[x, x], velocity=[0.0, 0.0])
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
            command = JointState(name=['suspension_damper'], effort=[x], velocity=[0.0])
            command.header.stamp = msg.header.stamp
            for topic, m in (('/plant/state', msg), ('/damper/command', command)):
                writer.write(ids[topic], stamp + i, serialize_message(m))
    return path


def test_a_repeated_first_state_is_not_a_gap_but_a_changed_one_is(tmp_path):
    h = soak.PERIOD_NS
    repeated = _stamped_bag(tmp_path / 'repeated', [(0, 0.5), (0, 0.5), (h, 0.6), (2 * h, 0.7)])
    checks = {c.name: c for c in soak.check_messages(repeated, {}, 2)}
    assert checks['plant steps vs /plant/state'].ok, checks['plant steps vs /plant/state'].detail
    assert '(+1 repeated unchanged)' in checks['plant steps vs /damper/command'].detail
    changed = _stamped_bag(tmp_path / 'changed', [(0, 0.5), (0, 0.9), (h, 0.6), (2 * h, 0.7)])
    checks = {c.name: c for c in soak.check_messages(changed, {}, 2)}
    assert not checks['plant steps vs /plant/state'].ok
