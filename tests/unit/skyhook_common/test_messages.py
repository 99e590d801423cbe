"""Rules for incoming messages and the rejection counters."""

from types import SimpleNamespace

from skyhook_common.messages import RejectCounter, joint_state_problem


def js(names, **fields):
    return SimpleNamespace(name=names, position=fields.get('position', []), velocity=fields.get('velocity', []),
                           effort=fields.get('effort', []))


def test_joint_state_rules():
    ok = js(['road'], position=[0.1], velocity=[0.0])
    assert joint_state_problem(ok, ('road',), ('position', 'velocity')) is None
    assert joint_state_problem(js(['wheel'], position=[0.1], velocity=[0.0]), ('road',), ('position',)) == 'wrong_names'
    assert joint_state_problem(js(['road'], position=[], velocity=[0.0]), ('road',),
                               ('position', 'velocity')) == 'wrong_length:position'
    assert joint_state_problem(js(['road'], position=[0.0], velocity=[float('inf')]), ('road',),
                               ('position', 'velocity')) == 'not_finite:velocity'
    assert joint_state_problem(js(['road'], position=[float('nan')]), ('road',), ('position',)) == 'not_finite:position'


def test_reject_counter_counts_everything_and_throttles_logging():
    counter = RejectCounter(log_interval_s=2.0)
    assert counter.reject('/a', 'wrong_names', 0.0) is True
    assert counter.reject('/a', 'wrong_names', 1.0) is False
    assert counter.reject('/a', 'not_finite:position', 1.0) is True
    assert counter.reject('/a', 'wrong_names', 2.5) is True
    assert counter.total == 4
    assert counter.as_key_values() == [('rejected /a not_finite:position', '1'), ('rejected /a wrong_names', '3')]


def test_lateness_histogram_percentiles():
    from skyhook_plant.timing import LatenessHistogram
    hist = LatenessHistogram(range_s=0.01)
    for k in range(1000):
        hist.add(k * 1e-6)            # 0 .. 999 us, uniform
    hist.add(0.5)                     # beyond the range: last bin, and the max
    assert abs(hist.percentile_s(50) - 500e-6) <= 2e-6
    assert abs(hist.percentile_s(99) - 990e-6) <= 2e-6
    assert hist.max_s == 0.5 and hist.count == 1001
