"""The report writer on dwells measured from the replica: tables, warnings, files and the gap's factors."""

import csv
import json
import math

import numpy as np
import pytest

from skyhook_analysis.live.analyzer import AnalysisSettings, DelayMeter, LiveAnalyzer
from skyhook_analysis.report.rig_configuration import Predictions, RigConfiguration
from skyhook_analysis.report.rig_report import run_warnings, write_report
from skyhook_common.vehicle import QuarterCarParams
from skyhook_plant.road import profile_from_parameters

FREQS_HZ = (1.25, 11.0)
DWELL_S = 12.0
PLANT = {'damper_mode': 'force', 'period_s': 0.001, 'substeps': 2, 'passive_zeta': 0.15}
CONTROLLER = {'law': 'skyhook_on_off', 'tau_s': 0.01, 'delay_applies_to': 'relative_velocity'}
ROAD = {'profile': 'stepped_sine', 'stepped_sine.freqs_hz': list(FREQS_HZ), 'stepped_sine.dwell_s': [DWELL_S],
        'stepped_sine.amplitude_m': 0.01, 'sample_period_s': 0.001}


def measure(plant: dict, road: dict, duration_s: float | None = None):
    """The live estimators fed the replica's run, as the analysis node would be fed the rig's:
    (configuration, [(dwell, prediction)], analyzer, last state time s)."""
    from skyhook_analysis.numerics.replica import setup_from_parameters
    config = RigConfiguration({'plant': plant, 'controller': CONTROLLER, 'road': road})
    profile = profile_from_parameters(road)
    sim = setup_from_parameters({**plant, **CONTROLLER}).simulate(profile, duration_s or profile.duration_s)
    x, v = profile.sample(sim.t_s)
    analyzer = LiveAnalyzer(AnalysisSettings(spectrum_window_s=6.0), QuarterCarParams().static_tyre_load_n)
    analyzer.add_road(np.column_stack([sim.t_s, x, v]))
    s = sim.states
    analyzer.add_state(np.column_stack([sim.t_s, s[:, 0], s[:, 2], s[:, 1], s[:, 3]]))
    dwells = analyzer.finish()
    predictions = Predictions(config)
    return config, [(d, predictions.at(d.freq_hz)) for d in dwells], analyzer, float(sim.t_s[-1])


@pytest.fixture(scope='module')
def measured():
    return measure(PLANT, ROAD)[:3]


def test_the_report_has_every_table_file_and_the_gap_in_three_factors(measured, tmp_path):
    config, results, analyzer = measured
    report = write_report(tmp_path, config, results, analyzer.ride_summary(), DelayMeter(), AnalysisSettings(),
                          control_rate_divisors=(2, 10), received={'/plant/state': 24001})
    text = report.read_text()
    for name in ('transmissibility.png', 'gaps.png', 'control_rate.png'):
        assert (tmp_path / name).stat().st_size > 10_000, name
    assert 'paper delay model, tau = 0.01 s' in text and '| `/plant/state` | 24001 |' in text
    rows = json.loads((tmp_path / 'analysis.json').read_text())['dwells']
    with open(tmp_path / 'transmissibility.csv', newline='') as handle:
        assert [float(r['freq_hz']) for r in csv.DictReader(handle)] == pytest.approx(FREQS_HZ, rel=1e-7)
    for f, r in zip(FREQS_HZ, rows):
        # the replica is the very run measured: no transport gap
        assert r['gap_transport_peak'] == 0.0 and r['gap_transport_h1'] == 0.0
        assert r['rate_h1_harmonic_ratio'] == r['harmonic_ratio']
        product = math.prod(1.0 + r[f'gap_{part}_h1'] for part in ('transport', 'sampling', 'method'))
        assert product == pytest.approx(r['harmonic_ratio'] / r['averaging_ratio'], rel=1e-12)
        lines = [line for line in text.splitlines() if line.startswith(f'| {f:.4f} |')]
        assert len(lines) == 3, lines                     # dwell table, gap table, control-rate table
        assert r['response_class'].replace('_', '-') in lines[0]
    body, wheel = rows
    assert body['response_class'] == 'periodic' and abs(body['gap_sampling_h1']) < 0.005
    rates = [abs(wheel[f'rate_h{d}_harmonic_ratio'] / wheel['offline_harmonic_ratio'] - 1.0) for d in (1, 2, 10)]
    assert rates[0] > rates[1] > rates[2], rates         # the sampling factor shrinks with the period
    assert '**Warning:**' not in text


def test_warnings_name_what_made_the_run_differ_from_the_configured_loop(measured, tmp_path):
    config, results, analysis = measured
    status = {'skyhook_plant: plant': {'fallback_steps': '120', 'command_timeouts': '2', 'late_commands': '3',
                                       'rejected /road/profile stamp_not_increasing': '1520'}}
    warnings = run_warnings(status)
    assert warnings[0] == ('the plant ran 120 steps on its fail-safe damper (2 command timeouts): there the run '
                           'is not the configured loop, and differs from the replica')
    assert 'plant late commands: 3' in warnings and 'the plant rejected 1520 input messages' in warnings
    text = write_report(tmp_path, config, results, analysis.ride_summary(), DelayMeter(), AnalysisSettings(),
                        offline_reference=False, node_status=status).read_text()
    assert text.count('**Warning:**') == 3
    assert run_warnings({'skyhook_plant: plant': {'fallback_steps': '0', 'late_commands': '0'}}) == []
    live = {'skyhook_controller: controller': {'live_changes': 'tau_s = 0.02 from the state after t = 3.0 s'}}
    assert run_warnings(live) == ["the controller's parameters were changed during the run (tau_s = 0.02 from the "
                                  "state after t = 3.0 s): no dwell spans a change, each dwell's averaging is that "
                                  'of the values it ran with, and the replica, DDE and control-rate study cover the '
                                  'dwells before the first change']
    plant = {'skyhook_plant: plant': {'live_changes': 'fallback_zeta = 0.3 at t = 2.000000 s'}}
    assert run_warnings(plant) == ["the plant's parameters were changed during the run (fallback_zeta = 0.3 at "
                                   't = 2.000000 s): the offline references (replica, DDE, averaging) use the '
                                   'start-up values']


def test_the_report_says_how_the_loop_was_scheduled_and_warns_once_of_a_refused_priority(measured, tmp_path):
    config, results, analysis = measured
    refused = 'real-time scheduling not fully granted (X): running with normal scheduling; to grant it: Y'
    status = {'skyhook_plant: plant': {'scheduling': 'SCHED_FIFO 50 (loop thread)', 'rt_warning': 'none'},
              'skyhook_controller: controller': {'scheduling': 'normal scheduling', 'rt_warning': refused},
              'skyhook_plant: road': {'scheduling': 'normal scheduling', 'rt_warning': refused}}
    assert run_warnings(status) == [f'controller, road: {refused}']
    text = write_report(tmp_path, config, results, analysis.ride_summary(), DelayMeter(), AnalysisSettings(),
                        offline_reference=False, node_status=status).read_text()
    assert ('Scheduling of the loop: plant SCHED_FIFO 50 (loop thread); controller normal scheduling; road normal '
            'scheduling; recorder and analysis at normal priority.') in text
    assert text.count('**Warning:**') == 1
    bare = write_report(tmp_path / 'bare', config, results, analysis.ride_summary(), DelayMeter(),
                        AnalysisSettings(), offline_reference=False, node_status={}).read_text()
    assert 'Scheduling of the loop' not in bare


def test_a_reference_that_cannot_run_costs_the_report_only_a_note(measured, tmp_path):
    config, results, analysis = measured
    no_road = RigConfiguration({'plant': PLANT, 'controller': CONTROLLER})
    text = write_report(tmp_path, no_road, results, analysis.ride_summary(), DelayMeter(), AnalysisSettings(),
                        control_rate_divisors=(2,)).read_text()
    assert '## Control-rate study' not in text and not (tmp_path / 'control_rate.png').exists()
    rows = json.loads((tmp_path / 'analysis.json').read_text())['dwells']
    assert all(math.isnan(r['replica_peak_ratio']) and math.isfinite(r['offline_harmonic_ratio']) for r in rows)


def test_a_run_cut_short_says_so_marks_its_last_dwell_and_lists_those_never_run(tmp_path):
    """Planned: 1.25, 11 and 14 Hz, 12 s each; the plant's states stop at 18 s (killed)."""
    from skyhook_analysis.report.run_extent import run_extent
    config, results, analyzer, ended_s = measure({**PLANT, 'duration_s': 36.0},
                                                 {**ROAD, 'stepped_sine.freqs_hz': [1.25, 11.0, 14.0]}, 18.0)
    assert [round(d.freq_hz, 3) for d, _ in results] == [1.25, 11.0]
    extent = run_extent(config.parameters, ended_s, 'analysis: no plant on /plant/state for 2.0 s')
    text = write_report(tmp_path, config, results, analyzer.ride_summary(),
                        DelayMeter(), AnalysisSettings(), offline_reference=False, extent=extent).read_text()
    document = json.loads((tmp_path / 'analysis.json').read_text())
    assert document['warnings'][0] == ('the run ended early: the plant\'s last state is at 18.000 s of the 36.000 s '
                                       'planned (analysis: no plant on /plant/state for 2.0 s)')
    assert text.index('the run ended early') < text.index('| f (Hz) |'), 'said at the top'
    first, last = document['dwells']
    assert not first['cut_short'] and last['cut_short'] and not last['steady']
    assert [line for line in text.splitlines() if line.startswith('| 11.0000 |')][0].split(' | ')[3].startswith('cut')
    assert document['run']['not_run_hz'] == [14.0] and 'Never ran (the run ended at 18.000 s): 14 Hz.' in text


def test_a_complete_run_has_no_extent_warning():
    from skyhook_analysis.report.run_extent import run_extent
    extent = run_extent({'plant': {**PLANT, 'duration_s': 24.0}, 'road': ROAD}, 24.0)
    assert not extent.ended_early and extent.warnings() == [] and extent.not_run_hz == []
    assert not extent.cut_short(11.0)
    unknown = run_extent({'plant': PLANT}, 3.0)        # no road node, no duration: nothing to compare with
    assert not unknown.ended_early and unknown.warnings() == []


def test_a_run_with_nothing_measured_says_so_and_still_writes_the_csv_header(tmp_path, recwarn):
    """Ctrl-C before the first dwell: the report, an empty table with its header, a plot without a legend warning."""
    ride = LiveAnalyzer(AnalysisSettings(), QuarterCarParams().static_tyre_load_n).ride_summary()
    text = write_report(tmp_path, RigConfiguration({}, 'none'), [], ride, DelayMeter(), AnalysisSettings(),
                        offline_reference=False).read_text()
    assert 'No stationary harmonic dwell was found' in text
    with open(tmp_path / 'transmissibility.csv', newline='') as handle:
        reader = csv.DictReader(handle)
        assert list(reader) == [] and 'harmonic_ratio' in reader.fieldnames
    assert not [w for w in recwarn.list if 'No artists with labels' in str(w.message)]
    assert (tmp_path / 'transmissibility.png').stat().st_size > 5_000


def test_a_compensated_run_is_predicted_with_its_compensation_or_not_at_all():
    """The averaging models the compensator the controller runs; what it does not model gets no
    prediction: against the plain law's, the compensation would look like a gap to theory."""
    from skyhook_analysis.numerics.averaging import predict_transmissibility
    from skyhook_analysis.report.rig_configuration import Predictions, configuration_problem, theory_problem
    from skyhook_analysis.report.rig_report import offline_numerics
    from skyhook_controller.compensation import CompensationConfig
    controller = {**CONTROLLER, 'delay_applies_to': 'command', 'tau_s': 0.02, 'compensation': 'predictor',
                  'compensation_road': 'held'}
    config = RigConfiguration({'plant': PLANT, 'road': ROAD, 'controller': controller})
    assert 'compensation predictor(road=held' in config.label()
    assert configuration_problem(config) is None and theory_problem(config) is None
    predicted = Predictions(config).at(12.5).averaging_ratio
    compensated = predict_transmissibility(config.vehicle, 'force', 0.02, [12.5],
                                           compensation=CompensationConfig('predictor', road='held'))
    plain = predict_transmissibility(config.vehicle, 'force', 0.02, [12.5])
    assert predicted == compensated.transmissibility[0]
    assert abs(predicted / plain.transmissibility[0] - 1.0) > 0.5     # 20 ms: the plain law hops at 12.5 Hz
    dde = offline_numerics(config, [1.2], 0.01)
    assert dde.transmissibility_h1[0] == pytest.approx(4.084, rel=2e-3)     # the replica's 4.087 at 1.2 Hz
    semi_active = RigConfiguration({'plant': {**PLANT, 'damper_mode': 'semi_active'}, 'road': ROAD,
                                    'controller': controller})
    assert configuration_problem(semi_active) is None
    assert "'compensation' = 'predictor'" in theory_problem(semi_active)
    plain_config = RigConfiguration({'plant': PLANT, 'road': ROAD, 'controller': CONTROLLER})
    assert theory_problem(plain_config) is None and 'compensation' not in plain_config.label()


def test_a_second_publisher_is_one_warning_per_topic_naming_the_nodes_that_saw_it(measured, tmp_path):
    config, results, analysis = measured
    status = {'skyhook_plant: plant': {'second_publishers': '/rig/damper/command'},
              'skyhook_controller: controller': {'second_publishers': 'none'},
              'skyhook_analysis: analysis': {'second_publishers': '/rig/plant/state /rig/damper/command'}}
    assert run_warnings(status) == [
        'a second publisher sent on /rig/damper/command (the messages of two publishers interleaved, seen by the '
        "plant, analysis): the run was not the rig's own loop alone",
        'a second publisher sent on /rig/plant/state (the messages of two publishers interleaved, seen by the '
        "analysis): the run was not the rig's own loop alone"]
    text = write_report(tmp_path, config, results, analysis.ride_summary(), DelayMeter(), AnalysisSettings(),
                        offline_reference=False, node_status=status).read_text()
    assert text.count('**Warning:** a second publisher sent on') == 2
    assert run_warnings({'skyhook_analysis: analysis': {'second_publishers': 'none'}}) == []
