"""The analysis' verdict on the dwell in progress (LiveAnalyzer.verdict), on replica runs."""

import math

import numpy as np
import pytest

from skyhook_analysis.live.analyzer import AnalysisSettings, DwellVerdict, LiveAnalyzer, first_harmonic
from skyhook_analysis.numerics.replica import setup_from_parameters
from skyhook_common.vehicle import QuarterCarParams
from skyhook_plant.quarter_car import passive_transmissibility
from skyhook_plant.road import profile_from_parameters

STATIC_LOAD_N = QuarterCarParams().static_tyre_load_n
PASSIVE = {'damper_mode': 'passive', 'passive_zeta': 0.3}
PAPER_LOOP = {'tau_s': 0.01, 'delay_applies_to': 'relative_velocity', 'damper_mode': 'force'}


def replica_run(freq_hz: float, dwell_s: float, loop: dict):
    road = {'profile': 'stepped_sine', 'stepped_sine.freqs_hz': [freq_hz], 'stepped_sine.dwell_s': [dwell_s]}
    profile = profile_from_parameters(road)
    sim = setup_from_parameters(loop).simulate(profile, profile.duration_s)
    x, v = profile.sample(sim.t_s)
    return sim.t_s, x, v, sim.states


def verdicts(settings, t, x, v, states, chunk):
    """Feed road and states in chunks (the road ahead); every verdict after each poll."""
    analyzer = LiveAnalyzer(settings, STATIC_LOAD_N)
    out = []
    lead = 400
    for i in range(0, len(t) + lead, chunk):
        r, s = slice(i, i + chunk), slice(max(0, i - lead), max(0, i - lead + chunk))
        analyzer.add_road(np.column_stack([t[r], x[r], v[r]]))
        if s.stop > s.start:
            analyzer.add_state(np.column_stack([t[s], states[s, 0], states[s, 2], states[s, 1], states[s, 3]]))
        analyzer.poll()
        out.append(analyzer.verdict())
    return out


def first_measured(found):
    return next(v for v in found if not math.isnan(v.measured_at_s))


@pytest.fixture(scope='module')
def passive_4hz():
    return replica_run(4.0, 20.0, PASSIVE)


def test_a_steady_dwell_is_measured_once_going_on_would_not_change_what_it_measures(passive_4hz):
    t, x, v, states = passive_4hz
    settings = AnalysisSettings()
    verdict = first_measured(verdicts(settings, t, x, v, states, 337))
    assert verdict.reason == 'steady' and 5.0 < verdict.measured_at_s < 15.0
    # The window ending there measures the exact passive response within settle_tolerance.
    window = math.floor(settings.window_s * 4.0 + 1e-6) / 4.0
    inside = (t >= verdict.measured_at_s - window - 1e-9) & (t < verdict.measured_at_s - 1e-9)
    measured = abs(first_harmonic(t[inside], states[inside, 2], 4.0)) / 0.01
    vehicle = QuarterCarParams()
    exact = passive_transmissibility(vehicle, 4.0, vehicle.damping_from_ratio(0.3))
    assert measured == pytest.approx(exact, rel=settings.settle_tolerance)


def test_the_verdict_does_not_depend_on_how_the_samples_were_batched(passive_4hz):
    t, x, v, states = passive_4hz
    found = [verdicts(AnalysisSettings(), t, x, v, states, chunk) for chunk in (53, 337, 1000)]
    measured = {(first_measured(f).measured_at_s, first_measured(f).reason) for f in found}
    assert len(measured) == 1
    for run in found:       # judged-to only grows, and the verdict is never older than it says
        judged = [v.judged_to_s for v in run]
        assert judged == sorted(judged)
        assert all(v.measured_at_s <= v.judged_to_s for v in run if not math.isnan(v.measured_at_s))


def test_a_dwell_that_does_not_settle_is_measured_as_not_settling_after_the_limit():
    t, x, v, states = replica_run(13.0, 12.0, PAPER_LOOP)   # the sampled on-off law's slow beat
    settings = AnalysisSettings(not_settling_after_s=6.0)
    verdict = first_measured(verdicts(settings, t, x, v, states, 337))
    assert verdict.reason == 'not settling'
    first_maximum_s = 1 / 13.0           # the dwell starts at the road's first maximum after rest
    assert 6.0 <= verdict.measured_at_s - first_maximum_s < 6.0 + 1 / 13.0 + 1e-9
    strict = AnalysisSettings(not_settling_after_s=20.0)
    assert all(math.isnan(v.measured_at_s) for v in verdicts(strict, t, x, v, states, 337))


def test_the_stamps_put_the_measured_cycle_after_any_earlier_verdict():
    earlier = DwellVerdict(judged_to_s=5.0, measured_at_s=math.nan, reason='measuring')
    later = DwellVerdict(judged_to_s=5.001, measured_at_s=5.0 + 1e-13, reason='steady')
    judged_ns, measured_ns = earlier.stamps_ns(1e-3)
    assert (judged_ns, measured_ns) == (4_999_000_000, 0)
    assert later.stamps_ns(1e-3)[1] > judged_ns


def dwells_with_a_split(t, x, v, states, split_s, learned_at_s):
    """The dwells when the analysis learns of a change at split_s once the data reach learned_at_s."""
    analyzer = LiveAnalyzer(AnalysisSettings(), STATIC_LOAD_N)
    found, told = [], False
    for i in range(0, len(t), 337):
        if not told and t[min(i, len(t) - 1)] >= learned_at_s:
            analyzer.split_at(split_s)
            told = True
        r = slice(i, i + 337)
        analyzer.add_road(np.column_stack([t[r], x[r], v[r]]))
        analyzer.add_state(np.column_stack([t[r], states[r, 0], states[r, 2], states[r, 1], states[r, 3]]))
        found += analyzer.poll()
    return found + analyzer.finish()


def test_a_live_change_splits_the_dwell_whenever_the_analysis_learns_of_it(passive_4hz):
    t, x, v, states = passive_4hz
    split_s = 9.1
    early = dwells_with_a_split(t, x, v, states, split_s, learned_at_s=0.0)
    late = dwells_with_a_split(t, x, v, states, split_s, learned_at_s=12.0)
    assert len(early) == 2
    before, after = early
    assert before.end_s <= split_s <= after.start_s and after.start_s - before.end_s < 0.26   # one cycle lost
    assert [(d.start_s, d.end_s, d.measurement.harmonic_ratio, d.steady) for d in late] == \
        [(d.start_s, d.end_s, d.measurement.harmonic_ratio, d.steady) for d in early]
