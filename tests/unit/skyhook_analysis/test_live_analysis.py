"""The live analysis estimators on signals with known answers and on the offline replica."""

import math

import numpy as np
import pytest

from skyhook_analysis.live.analyzer import AnalysisSettings, DelayMeter, LiveAnalyzer
from skyhook_analysis.live.iso2631 import WkFilter, wk_response
from skyhook_analysis.live.transmissibility import measure_dwell
from skyhook_analysis.numerics.replica import setup_from_parameters
from skyhook_common.errors import ParameterError
from skyhook_common.vehicle import QuarterCarParams
from skyhook_plant.quarter_car import passive_transmissibility
from skyhook_plant.road import profile_from_parameters

STATIC_LOAD_N = QuarterCarParams().static_tyre_load_n
PAPER_LOOP = {'tau_s': 0.01, 'delay_applies_to': 'relative_velocity', 'damper_mode': 'force'}

# ISO 2631-1:1997 Table 3, Wk weighting factors x 1000 at the one-third-octave frequencies.
ISO_WK_TABLE = {0.1: 31.2, 0.2: 121, 0.315: 263, 0.5: 418, 0.8: 477, 1.0: 482, 1.6: 494, 2.0: 531, 2.5: 631,
                3.15: 804, 4.0: 967, 5.0: 1039, 6.3: 1054, 8.0: 1036, 10.0: 988, 12.5: 902, 16.0: 768, 20.0: 636,
                31.5: 405, 50.0: 246, 80.0: 132}


def _feed(analyzer, t, road_x, road_v, states, chunk=337):
    """Road, state and signals in uneven chunks, the road ahead of the states as on the rig."""
    found = []
    lead = 500
    for i in range(0, len(t) + lead, chunk):
        r = slice(i, i + chunk)
        s = slice(max(0, i - lead), max(0, i - lead + chunk))
        analyzer.add_road(np.column_stack([t[r], road_x[r], road_v[r]]))
        if s.stop > s.start:
            analyzer.add_state(np.column_stack([t[s], states[s, 0], states[s, 2], states[s, 1], states[s, 3]]))
        found += analyzer.poll()
    return found + analyzer.finish()


def _stepped_run(freqs, dwell_s, loop=PAPER_LOOP, amplitude_m=0.01):
    road = {'profile': 'stepped_sine', 'stepped_sine.freqs_hz': list(freqs), 'stepped_sine.dwell_s': [dwell_s],
            'stepped_sine.amplitude_m': amplitude_m, 'sample_period_s': 0.001}
    profile = profile_from_parameters(road)
    sim = setup_from_parameters(loop).simulate(profile, profile.duration_s)
    x, v = profile.sample(sim.t_s)
    return profile, sim, x, v


def test_stepped_sine_dwells_are_found_and_measured_like_the_offline_estimator():
    freqs = (0.8, 1.25, 3.0, 9.0, 14.0)
    profile, sim, x, v = _stepped_run(freqs, 8.0)
    analyzer = LiveAnalyzer(AnalysisSettings(), STATIC_LOAD_N)
    dwells = _feed(analyzer, sim.t_s, x, v, sim.states)
    assert [d.freq_hz for d in dwells] == pytest.approx(freqs, rel=1e-7)
    for i, d in enumerate(dwells):
        assert profile.starts_s[i] - 1e-9 <= d.start_s < d.end_s <= profile.starts_s[i + 1] + 1e-9
        assert abs(d.road_amplitude_m - 0.01) < 1e-8
        # The window: the last whole cycles before the dwell ends, 3 s of them.
        m = d.measurement
        assert profile.starts_s[i + 1] - 1 / freqs[i] - 1e-9 <= m.window_end_s <= profile.starts_s[i + 1] + 1e-9
        assert m.window_end_s - m.window_start_s == pytest.approx(math.floor(3.0 * freqs[i] + 1e-6) / freqs[i])
        # Measured there with the nominal frequency, the offline estimator gives the same.
        offline = measure_dwell(sim.t_s, x, sim.states[:, 2], freqs[i], m.window_start_s, m.window_end_s,
                                m.window_end_s - m.window_start_s)
        assert m.harmonic_ratio == pytest.approx(offline.harmonic_ratio, rel=1e-6)
        assert m.peak_ratio == pytest.approx(offline.peak_ratio, rel=1e-6)
    assert analyzer.buffered_samples < 20_000      # bounded: only what the current dwell needs


def test_passive_car_settles_and_matches_the_exact_transmissibility():
    passive = {'damper_mode': 'passive', 'passive_zeta': 0.3}
    freqs = (1.0, 4.0, 11.0)
    _, sim, x, v = _stepped_run(freqs, 12.0, passive)
    dwells = _feed(LiveAnalyzer(AnalysisSettings(), STATIC_LOAD_N), sim.t_s, x, v, sim.states)
    vehicle = QuarterCarParams()
    for d, f in zip(dwells, freqs):
        assert d.steady and d.steady_after_s < 12.0
        exact = passive_transmissibility(vehicle, f, vehicle.damping_from_ratio(0.3))
        assert d.measurement.harmonic_ratio == pytest.approx(exact, rel=2e-3)
        assert d.cycle_variation < 1e-3


def test_transmissibility_does_not_depend_on_the_road_amplitude():
    small = _stepped_run((1.3, 6.0), 8.0, amplitude_m=0.002)
    large = _stepped_run((1.3, 6.0), 8.0, amplitude_m=0.02)
    a = _feed(LiveAnalyzer(AnalysisSettings(), STATIC_LOAD_N), small[1].t_s, small[2], small[3], small[1].states)
    b = _feed(LiveAnalyzer(AnalysisSettings(), STATIC_LOAD_N), large[1].t_s, large[2], large[3], large[1].states)
    for da, db in zip(a, b):
        assert da.measurement.harmonic_ratio == pytest.approx(db.measurement.harmonic_ratio, rel=1e-9)


def test_a_random_road_gives_no_dwell_and_an_offset_road_is_still_found():
    t = np.arange(0, 20.0, 1e-3)
    rng = np.random.default_rng(1)
    noise = np.cumsum(rng.normal(size=t.size)) * 1e-4
    analyzer = LiveAnalyzer(AnalysisSettings(), STATIC_LOAD_N)
    analyzer.add_road(np.column_stack([t, noise, np.gradient(noise, t)]))
    analyzer.add_state(np.column_stack([t, np.zeros((t.size, 4))]))
    assert analyzer.poll() + analyzer.finish() == []
    w = 2 * math.pi * 2.5
    x = 0.05 + 0.01 * np.sin(w * t)
    analyzer = LiveAnalyzer(AnalysisSettings(), STATIC_LOAD_N)
    analyzer.add_road(np.column_stack([t, x, 0.01 * w * np.cos(w * t)]))
    analyzer.add_state(np.column_stack([t, x, 2 * x, np.zeros(t.size), np.zeros(t.size)]))
    (dwell,) = analyzer.finish()
    assert dwell.freq_hz == pytest.approx(2.5, rel=1e-9)
    assert dwell.measurement.harmonic_ratio == pytest.approx(2.0, rel=1e-9)


def test_ride_metrics_of_a_pure_tone_match_the_weighting_at_that_frequency():
    f = 4.0
    t = np.arange(0, 30.0, 1e-3)
    accel = np.sin(2 * math.pi * f * t)
    analyzer = LiveAnalyzer(AnalysisSettings(), STATIC_LOAD_N)
    analyzer.add_signals(np.column_stack([t, accel, 0.002 * accel, STATIC_LOAD_N * 0.1 * accel]))
    ride = analyzer.ride_summary()
    assert ride.body_accel_rms_mps2 == pytest.approx(1 / math.sqrt(2), rel=1e-4)
    # The weighted rms includes the filter's start-up; over 30 s its share is small.
    assert ride.weighted_body_accel_rms_mps2 == pytest.approx(wk_response(f) / math.sqrt(2), rel=2e-3)
    assert ride.stroke_rms_m == pytest.approx(0.002 / math.sqrt(2), rel=1e-4)
    assert ride.dynamic_tyre_load_rms_ratio == pytest.approx(0.1 / math.sqrt(2), rel=1e-4)


def test_wk_weighting_matches_the_iso_table_and_its_digital_form_the_analog_one():
    freqs = np.array(list(ISO_WK_TABLE))
    table = np.array(list(ISO_WK_TABLE.values())) / 1000.0
    np.testing.assert_allclose(wk_response(freqs), table, rtol=5e-3)
    digital = WkFilter(1000.0)
    band = freqs[freqs <= 20.0]
    np.testing.assert_allclose(digital.response(band), wk_response(band), rtol=1e-3)
    with pytest.raises(ParameterError, match='sample_rate_hz'):
        WkFilter(100.0)


def test_delay_meter_finds_the_transport_delay_from_matching_relative_velocities():
    stamps = np.arange(0, 3000) * 1_000_000
    vr = np.sin(np.arange(3000) * 0.01) + 1e-3 * np.arange(3000)
    meter = DelayMeter(every=7)
    for i in range(len(stamps)):
        meter.add_states([int(stamps[i])], [float(vr[i])])
        if i >= 10:
            meter.add_command(int(stamps[i]), float(vr[i - 10]))
    assert meter.realized_delay_s == pytest.approx(0.010, abs=1e-12)
    assert meter.spread_s == 0.0


@pytest.mark.parametrize('name, value', [('freq_tolerance', 0.0), ('min_cycles', 1), ('settle_cycles', 0),
                                         ('window_s', -1.0), ('settle_tolerance', 'x')])
def test_invalid_settings_name_the_parameter(name, value):
    with pytest.raises(ParameterError, match=name):
        AnalysisSettings(**{name: value})


def test_ride_metrics_do_not_depend_on_how_the_samples_were_batched():
    t = np.arange(0, 20.0, 1e-3)
    rng = np.random.default_rng(3)
    rows = np.column_stack([t, rng.normal(size=(t.size, 3))])
    whole = LiveAnalyzer(AnalysisSettings(), STATIC_LOAD_N)
    whole.add_signals(rows)
    pieces = LiveAnalyzer(AnalysisSettings(), STATIC_LOAD_N)
    cuts = np.sort(rng.choice(t.size, 40, replace=False))
    for part in np.split(rows, cuts):
        pieces.add_signals(part)
    assert pieces.ride_summary() == whole.ride_summary()


def test_dwell_ride_figures_do_not_depend_on_batching_when_signals_trail_the_states():
    """On the rig a step's signals come after the next state, on another topic: a dwell waits for both."""
    profile, sim, x, v = _stepped_run((1.25, 9.0), 6.0)
    t, states = sim.t_s, sim.states
    signals = np.column_stack([t, states[:, 3] * 40.0, states[:, 2] - states[:, 0], states[:, 0] * 1e5])

    def run(chunk, lag, lead=500):
        """Road `lead` steps ahead of the states (the road node's preview), signals `lag` behind."""
        analyzer = LiveAnalyzer(AnalysisSettings(), STATIC_LOAD_N)
        found = []
        n = len(t)
        for i in range(0, n + lead + lag, chunk):
            r, s, g = (slice(min(n, max(0, i + d)), min(n, max(0, i + d + chunk))) for d in (0, -lead, -lead - lag))
            analyzer.add_road(np.column_stack([t[r], x[r], v[r]]))
            analyzer.add_state(np.column_stack([t[s], states[s, 0], states[s, 2], states[s, 1], states[s, 3]]))
            analyzer.add_signals(signals[g])
            found += analyzer.poll()
        return found + analyzer.finish()

    reference = run(1000, 1)
    assert len(reference) == 2
    for chunk, lag in ((97, 1), (97, 150), (50, 300)):    # another topic: it can trail by more than a step
        assert [d.ride for d in run(chunk, lag)] == [d.ride for d in reference], (chunk, lag)


def test_a_dwell_comparison_carries_exactly_the_published_fields_in_their_order():
    from skyhook_analysis.report.rig_configuration import Prediction, dwell_comparison
    from skyhook_common.topics import TRANSMISSIBILITY_FIELDS
    _, sim, x, v = _stepped_run((2.0,), 8.0)
    (dwell,) = _feed(LiveAnalyzer(AnalysisSettings(), STATIC_LOAD_N), sim.t_s, x, v, sim.states)
    values = dwell_comparison(dwell, Prediction(0.5, True, -1.0, 0.25))
    assert tuple(values) == TRANSMISSIBILITY_FIELDS
    assert values['harmonic_vs_averaging'] == pytest.approx(dwell.measurement.harmonic_ratio / 0.5 - 1)
    assert math.isnan(dwell_comparison(dwell, None)['averaging_ratio'])
