"""Dwells that end when measured, on the road's side: SteppedSineRoad.end_dwell and DwellGate."""

import numpy as np
import pytest

from skyhook_plant.dwell_gate import DwellGate
from skyhook_plant.road import SteppedSineRoad, profile_from_parameters

S = 1_000_000_000   # ns per s
ROAD = {'profile': 'stepped_sine', 'stepped_sine.freqs_hz': [2.0, 4.0, 7.0], 'stepped_sine.dwell_s': [10.0],
        'stepped_sine.end_when_measured': True, 'stepped_sine.measured_lead_s': 0.75}


def road() -> SteppedSineRoad:
    return profile_from_parameters(ROAD)


def test_a_verdict_ends_its_dwell_lead_later_and_the_phase_runs_on():
    ended = road().end_dwell(3 * S + 250_000_000)
    assert ended.dwell_s == pytest.approx((4.0, 10.0, 10.0), abs=1e-12)
    assert ended.duration_s == pytest.approx(24.0)
    t = np.array([4.0 - 1e-9, 4.0 + 1e-9])
    x, v = ended.sample(t)
    assert ended.frequency_hz(t).tolist() == [2.0, 4.0]
    assert abs(x[1] - x[0]) < 1e-9 and abs(v[1] - v[0]) < 1e-6     # no jump at the change
    before = np.linspace(0.0, 3.999, 500)
    assert np.array_equal(ended.sample(before)[0], road().sample(before)[0])   # what was published stays


@pytest.mark.parametrize('measured_at_ns', [0, 9_500_000_000, 10 * S])
def test_a_verdict_at_a_dwell_start_or_too_close_to_its_end_changes_nothing(measured_at_ns):
    assert road().end_dwell(measured_at_ns) == road()


def test_verdicts_applied_one_by_one_or_from_the_parameters_give_the_same_road():
    verdicts = [3 * S, 3 * S, 6 * S + 1, 9 * S]       # a repeat, then the second and third dwells
    one_by_one = road()
    for v in verdicts:
        one_by_one = one_by_one.end_dwell(v)
    assert profile_from_parameters(ROAD, verdicts) == one_by_one
    assert one_by_one.starts_s[1:] == pytest.approx([3.75, 6.75, 9.75], abs=1e-8)
    t = np.linspace(0.0, one_by_one.duration_s, 7001)
    assert np.array_equal(profile_from_parameters(ROAD, verdicts).sample(t)[0], one_by_one.sample(t)[0])


def test_verdicts_are_ignored_where_the_dwells_do_not_end_when_measured():
    fixed = {**ROAD, 'stepped_sine.end_when_measured': False}
    assert profile_from_parameters(fixed, [3 * S]).dwell_s == (10.0, 10.0, 10.0)


def test_the_gate_keeps_the_road_lead_behind_the_verdicts_and_refuses_one_too_late():
    gate = DwellGate(road())
    assert gate.limit_ns == 750_000_000                   # before any verdict: the lead from 0
    assert not gate.take(2 * S, 0, 750_000_000)
    assert gate.limit_ns == 2 * S + 750_000_000
    assert gate.take(2_100_000_000, 2_050_000_000, 2_750_000_000)   # ends at 2.8 s, after what was published
    assert gate.profile.starts_s[1] == pytest.approx(2.8)
    assert not gate.take(2_200_000_000, 2_050_000_000, 2_850_000_000)   # the same verdict again
    assert gate.verdicts_ns == [2_050_000_000]
    assert not gate.take(5 * S, 4 * S, 4_750_000_000)      # would end at 4.75 s, already published
    assert gate.too_late == 1 and gate.profile.starts_s[2] == pytest.approx(12.8)
    gate.open = True
    assert gate.limit_ns is None
