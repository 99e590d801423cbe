"""Node start-up and exit helpers shared by the rig's nodes (no ROS graph needed)."""

from skyhook_common import node_support


class NeverAcked:
    """A publisher whose subscriber died unseen: every wait for acknowledgements runs out."""

    def __init__(self, clock, topic_name='/x'):
        self.clock = clock
        self.topic_name = topic_name
        self.waits_s = []

    def wait_for_all_acked(self, timeout):
        self.waits_s.append(timeout.nanoseconds * 1e-9)
        self.clock.now_s += timeout.nanoseconds * 1e-9
        return False


class FakeClock:
    def __init__(self):
        self.now_s = 100.0

    def monotonic(self):
        return self.now_s


def test_flushing_several_publishers_waits_the_timeout_once_in_all(monkeypatch):
    clock = FakeClock()
    monkeypatch.setattr(node_support.time, 'monotonic', clock.monotonic)
    publishers = [NeverAcked(clock, f'/t{i}') for i in range(4)]
    unacknowledged = node_support.flush_publishers(publishers, timeout_s=5.0)
    assert clock.now_s - 100.0 == 5.0, 'one deadline for all, not 5 s per publisher'
    assert [p.waits_s for p in publishers] == [[5.0], [0.0], [0.0], [0.0]]
    assert unacknowledged == ['/t0', '/t1', '/t2', '/t3']


def test_a_flush_that_runs_out_says_so_in_one_warning(monkeypatch):
    clock = FakeClock()
    monkeypatch.setattr(node_support.time, 'monotonic', clock.monotonic)
    warnings = []

    class Logger:
        def warning(self, text):
            warnings.append(text)

    node_support.flush_publishers([NeverAcked(clock, '/plant/state')], timeout_s=5.0, logger=Logger())
    assert len(warnings) == 1 and '/plant/state' in warnings[0] and '5 s' in warnings[0]
