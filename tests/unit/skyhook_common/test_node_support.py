"""Node start-up and exit helpers shared by the rig's nodes (no ROS graph needed)."""

from skyhook_common import node_support


class NeverAcked:
    """A publisher whose subscriber died unseen: every wait for acknowledgements runs out."""

    def __init__(self, clock):
        self.clock = clock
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
    publishers = [NeverAcked(clock) for _ in range(4)]
    node_support.flush_publishers(publishers, timeout_s=5.0)
    assert clock.now_s - 100.0 == 5.0, 'one deadline for all, not 5 s per publisher'
    assert [p.waits_s for p in publishers] == [[5.0], [0.0], [0.0], [0.0]]
