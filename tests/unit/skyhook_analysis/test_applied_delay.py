"""The delay each applied command realized: matched to its source state by relative
velocity and to its step by the damper force the plant applied."""

import math

from skyhook_analysis.live.applied_delay import AppliedDelayMeter, distribution

MS = 1_000_000


class States:
    """Relative velocity -> stamp, as the DelayMeter keeps it."""

    def __init__(self):
        self.by_vr = {}

    def add(self, stamp_ns, vr):
        self.by_vr[vr] = stamp_ns


def _meter(warmup_s=0.0):
    states = States()
    return states, AppliedDelayMeter(states.by_vr.get, warmup_s=warmup_s)


def test_lockstep_commands_realize_the_queues_tau():
    states, meter = _meter()
    for k in range(100):
        states.add(k * MS, 0.001 * (k + 1))
    for k in range(10, 100):                       # answers state k with the vr of state k - 10
        meter.add_command(k * MS, 5.0 + k, 0.001 * (k - 9))
        meter.add_signals([k * MS], [5.0 + k])
    summary = meter.summary()
    assert summary['realized']['count'] == 90
    assert summary['realized']['min'] == summary['realized']['max'] == 0.010
    assert summary['transport']['max'] == 0.0


def test_a_late_command_counts_its_lateness_whichever_topic_comes_first():
    states, meter = _meter()
    states.add(0, 0.5)
    meter.add_signals([3 * MS], [42.0])            # the plant applied it at 3 ms, seen before the command
    meter.add_command(1 * MS, 42.0, 0.5)
    meter.add_command(4 * MS, 43.0, 0.5)
    meter.add_signals([4 * MS, 6 * MS, 7 * MS], [41.0, 43.0, 43.0])    # held on: counted once
    summary = meter.summary()
    assert summary['transport']['count'] == 2
    assert sorted(meter.transport_ns.elements()) == [2 * MS, 2 * MS]
    assert sorted(meter.realized_ns.elements()) == [3 * MS, 6 * MS]


def test_warm_up_zero_forces_and_ambiguous_forces_are_left_out():
    states, meter = _meter(warmup_s=0.002)
    states.add(0, 0.5)
    meter.add_command(0, 1.0, 0.5)                 # warm-up
    meter.add_command(3 * MS, 0.0, 0.5)            # zero force: no step can tell
    meter.add_command(4 * MS, 7.0, 0.5)
    meter.add_command(5 * MS, 7.0, 0.5)            # the same force twice: neither
    meter.add_signals([6 * MS], [7.0])
    assert meter.summary()['warmup'] == 1
    assert meter.applied == 0


def test_a_command_never_applied_is_forgotten_after_the_memory():
    states, meter = _meter()
    meter.add_command(0, 3.0, 0.1)
    meter.add_command(3_000 * MS, 4.0, 0.1)
    assert meter.summary()['not_applied'] == 2     # the first forgotten, the second still pending
    assert len(meter._pending) == 1


def test_distribution_percentiles_of_a_histogram():
    from collections import Counter
    d = distribution(Counter({10 * MS: 98, 12 * MS: 1, 40 * MS: 1}))
    assert d['count'] == 100 and d['p50'] == 0.010 and d['p99'] == 0.012 and d['max'] == 0.040
    assert math.isclose(d['mean'], (98 * 10 + 12 + 40) / 100 * 1e-3)
    assert math.isnan(distribution(Counter())['mean'])
