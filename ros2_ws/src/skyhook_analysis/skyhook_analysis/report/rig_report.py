"""The analysis node's report: per-dwell table, plots, ride metrics and the run's configuration.

Every measured dwell is set against four references: the offline replica of the same
discretized loop (replica.simulate on the road node's profile, measured over the same
window: a lockstep run must match it exactly), the first-order averaging prediction for
the delay model that ran (with its stability), the offline numerics of the
continuous-time delayed system (dde.simulate_dde_batch, the role dde23 plays in the
paper) at the same frequencies, and the exact response of the passive car with the
plant's passive_zeta. The gap between live and averaging is split into transport,
sampling and method; the control-rate study re-runs the loop at shorter periods.
Written as report.md with transmissibility.png, gaps.png, control_rate.png,
transmissibility.csv and analysis.json.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np

from skyhook_analysis.report import realized_delay
from skyhook_analysis.report.control_rate import control_rate_study, gap_columns, rate_label
from skyhook_analysis.report.rig_configuration import (
    Predictions,
    RigConfiguration,
    configuration_problem,
    dwell_comparison,
    relative_difference,
    theory_problem,
)
from skyhook_analysis.report.run_extent import RunExtent
from skyhook_common.errors import ParameterError
from skyhook_common.topics import TRANSMISSIBILITY_FIELDS
from skyhook_plant.quarter_car import passive_transmissibility


def offline_numerics(config: RigConfiguration, freqs_hz, road_amplitude_m: float):
    """DDE transmissibilities (max measure, first harmonic) at freqs_hz, or None if not applicable."""
    if not freqs_hz or theory_problem(config) or config.law not in ('skyhook_on_off', 'passive'):
        return None
    from skyhook_analysis.numerics.dde import DdeOptions, simulate_dde_batch
    result = simulate_dde_batch(config.vehicle, config.damper_law, list(freqs_hz), road_amplitude_m,
                                DdeOptions(protocol='steady', initial='passive'))
    return result


def _replica_inputs(config: RigConfiguration):
    """(RigSetup, road profile, initial state, road sample period s) of the run, or None without the road."""
    road = config.parameters.get('road')
    if not road or configuration_problem(config):
        return None
    from skyhook_analysis.numerics.replica import setup_from_parameters
    setup = setup_from_parameters({**config.plant, **(config.controller or {})})
    return (setup, config.road_profile(), tuple(config.plant.get('initial_state', (0.0,) * 4)),
            float(road.get('sample_period_s', setup.plant.period_s)))


def offline_replica(config: RigConfiguration, results):
    """Replica measurements [(peak, first harmonic)] of each dwell, or None without the road's parameters.

    Runs the replica (the live plant's and controller's own code) on the road node's
    profile up to the last measured window and measures each dwell's window there.
    """
    inputs = _replica_inputs(config)
    if not results or inputs is None:
        return None
    from skyhook_analysis.live.transmissibility import measure_dwell
    setup, profile, initial_state, sample_period_s = inputs
    end_s = min(max(d.measurement.window_end_s for d, _ in results) + setup.plant.period_s, profile.duration_s)
    sim = setup.simulate(profile, end_s, initial_state=initial_state, road_sample_period_s=sample_period_s)
    road_x, _ = profile.sample(sim.t_s)
    out = []
    for dwell, _ in results:
        m = dwell.measurement
        r = measure_dwell(sim.t_s, road_x, sim.states[:, 2], m.freq_hz, m.window_start_s, m.window_end_s,
                          m.window_end_s - m.window_start_s)
        out.append((r.peak_ratio, r.harmonic_ratio))
    return out


def offline_control_rates(config: RigConfiguration, results, divisors, spectrum_window_s: float):
    """The control-rate study (control_rate.control_rate_study) of the run, or None without the road."""
    inputs = _replica_inputs(config)
    if not results or inputs is None or config.passive:
        return None
    setup, profile, initial_state, sample_period_s = inputs
    return control_rate_study(setup, profile, [d for d, _ in results], divisors, spectrum_window_s,
                              initial_state, sample_period_s)


def _reference(what: str, compute, notes: list, *args):
    """compute(*args), or None with a note: a reference that cannot be run must not cost the report."""
    try:
        return compute(*args)
    except (ParameterError, ValueError) as err:
        notes.append(f'{what} not run: {err}')
        return None


#: the CSV's columns when no dwell was measured (a measured dwell adds the gap and study columns)
CSV_COLUMNS = [*TRANSMISSIBILITY_FIELDS, 'replica_peak_ratio', 'replica_harmonic_ratio', 'peak_vs_replica',
               'harmonic_vs_replica', 'offline_max_ratio', 'offline_harmonic_ratio', 'peak_vs_offline',
               'harmonic_vs_offline', 'response_class', 'live_changes_in_force', 'cut_short']


#: the loop's nodes and the names of their diagnostics statuses
LOOP_STATUS = {'plant': 'skyhook_plant: plant', 'controller': 'skyhook_controller: controller',
               'road': 'skyhook_plant: road'}
ANALYSIS_STATUS = 'skyhook_analysis: analysis'


def run_warnings(node_status: dict) -> list[str]:
    """What made the run differ from the configured loop, from the nodes' last diagnostics."""
    plant = node_status.get('skyhook_plant: plant', {})
    warnings = []
    seen: dict[str, list[str]] = {}     # topic -> the nodes that saw a second publisher on it
    for node, status_name in {**LOOP_STATUS, 'analysis': ANALYSIS_STATUS}.items():
        for topic in node_status.get(status_name, {}).get('second_publishers', 'none').split():
            if topic != 'none':
                seen.setdefault(topic, []).append(node)
    warnings += [f'a second publisher sent on {topic} (the messages of two publishers interleaved, seen by the '
                 f'{", ".join(nodes)}): the run was not the rig\'s own loop alone' for topic, nodes in seen.items()]
    fallback = int(plant.get('fallback_steps', 0) or 0)
    if fallback:
        warnings.append(f'the plant ran {fallback} steps on its fail-safe damper ({plant.get("command_timeouts", "?")} '
                        'command timeouts): there the run is not the configured loop, and differs from the replica')
    for key in ('stale_commands', 'late_commands', 'missing_commands'):
        if int(plant.get(key, 0) or 0):
            warnings.append(f'plant {key.replace("_", " ")}: {plant[key]}')
    rejected = sum(int(v) for k, v in plant.items() if k.startswith('rejected '))
    if rejected:
        warnings.append(f'the plant rejected {rejected} input messages')
    refused: dict[str, list[str]] = {}     # one warning for the nodes that were refused alike
    for node, status_name in LOOP_STATUS.items():
        text = node_status.get(status_name, {}).get('rt_warning', 'none')
        if text != 'none':
            refused.setdefault(text, []).append(node)
    warnings += [f'{", ".join(nodes)}: {text}' for text, nodes in refused.items()]
    changes = node_status.get(LOOP_STATUS['plant'], {}).get('live_changes', 'none')
    if changes != 'none':
        warnings.append(f'the plant\'s parameters were changed during the run ({changes}): the offline '
                        'references (replica, DDE, averaging) use the start-up values')
    changes = node_status.get(LOOP_STATUS['controller'], {}).get('live_changes', 'none')
    if changes != 'none':
        warnings.append(f'the controller\'s parameters were changed during the run ({changes}): no dwell spans a '
                        'change, each dwell\'s averaging is that of the values it ran with, and the replica, DDE and '
                        'control-rate study cover the dwells before the first change')
    return warnings


def scheduling_line(node_status: dict) -> str:
    """How the loop's nodes were scheduled, from their diagnostics ('' if none said)."""
    parts = [f'{node} {node_status[name]["scheduling"]}' for node, name in LOOP_STATUS.items()
             if 'scheduling' in node_status.get(name, {})]
    return ('Scheduling of the loop: ' + '; '.join(parts) + '; recorder and analysis at normal priority.'
            if parts else '')


def write_report(out: Path, config: RigConfiguration, results, ride, delay, settings, offline_reference=True,
                 received=None, rejected: int = 0, node_status: dict | None = None, repeated=None,
                 control_rate_divisors=(), extent: RunExtent | None = None, applied=None,
                 failsafe_events=()) -> Path:
    """Write report.md, transmissibility.csv, the plots and analysis.json into `out`.

    Args:
        out: output folder (created).
        config: the rig's configuration as the analysis read it.
        results: [(DwellResult, Prediction or None)] in the order measured.
        ride: RideSummary over the whole run.
        delay: DelayMeter (realized delay).
        settings: the AnalysisSettings used.
        offline_reference: also run the offline references (replica, DDE, control rates).
        received, rejected: message counts per topic, rejected messages.
        repeated: messages per topic that came again unchanged (same stamp and values) and were skipped.
        node_status: the loop nodes' (plant, controller, road) last diagnostics {status name: {key: value}},
            and the analysis' own `second_publishers`.
        control_rate_divisors: the control-rate study's divisors of h (empty: no study).
        extent: the planned run against the one that took place (a run cut short is
            reported at the top, a dwell it ended inside is not steady, dwells never run
            are listed).
        applied: AppliedDelayMeter (the delay each applied command realized), or None.
        failsafe_events: [(sim s, fail-safe active)] as the plant's diagnostics said.
    Returns:
        The report's path.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    label = config.label()
    freqs = [d.freq_hz for d, _ in results]
    b = float(np.median([d.road_amplitude_m for d, _ in results])) if results else 0.01
    notes = []
    warnings = (extent.warnings() if extent else []) + run_warnings(node_status or {})
    # The offline references run the start-up rig: only the dwells before a live change.
    first_change_ns = min((c['from_ns'] for c in config.live_changes), default=math.inf)
    referenced = [r for r in results if r[0].end_s * 1e9 <= first_change_ns]
    n_ref = len(referenced)
    dde = (_reference('offline numerics (DDE)', offline_numerics, notes, config, freqs[:n_ref], b)
           if offline_reference else None)
    replica = _reference('offline replica', offline_replica, notes, config, referenced) if offline_reference else None
    study = (_reference('control-rate study', offline_control_rates, notes, config, referenced, control_rate_divisors,
                        settings.spectrum_window_s) if offline_reference and control_rate_divisors else None)
    rows = []
    for i, (dwell, prediction) in enumerate(results):
        m = dwell.measurement
        referenced_here = i < n_ref
        dde_max = float(dde.transmissibility_max[i]) if dde is not None and referenced_here else math.nan
        dde_h1 = float(dde.transmissibility_h1[i]) if dde is not None and referenced_here else math.nan
        replica_peak, replica_h1 = replica[i] if replica is not None and referenced_here else (math.nan, math.nan)
        response = dwell.response.as_dict() if dwell.response else {'class': ''}
        row = dwell_comparison(dwell, prediction) | {
            'replica_peak_ratio': replica_peak, 'replica_harmonic_ratio': replica_h1,
            'peak_vs_replica': relative_difference(m.peak_ratio, replica_peak),
            'harmonic_vs_replica': relative_difference(m.harmonic_ratio, replica_h1),
            'offline_max_ratio': dde_max, 'offline_harmonic_ratio': dde_h1,
            'peak_vs_offline': relative_difference(m.peak_ratio, dde_max),
            'harmonic_vs_offline': relative_difference(m.harmonic_ratio, dde_h1),
        } | {f'response_{k}' if k != 'class' else 'response_class': v for k, v in response.items()}
        cut_short = extent is not None and extent.cut_short(m.freq_hz)
        if cut_short:
            row['steady'] = False
        row['live_changes_in_force'] = config.changes_before(dwell.start_s * 1e9)
        rows.append(row | {'cut_short': cut_short} | gap_columns(row)
                    | (study.columns(i) if study and referenced_here else {}))
    # The header also when nothing was measured: a script reading the CSV finds no rows, not no file.
    with open(out / 'transmissibility.csv', 'w', newline='', encoding='utf-8') as handle:
        writer = csv.DictWriter(handle, fieldnames=(list(rows[0]) if rows else CSV_COLUMNS) + ['delay_model'],
                                restval='')
        writer.writeheader()
        for row in rows:
            writer.writerow({k: (f'{v:.12g}' if isinstance(v, float) else v) for k, v in row.items()}
                            | {'delay_model': label})
    _plot(out / 'transmissibility.png', config, rows, label)
    applied_summary = applied.summary() if applied is not None else None
    measured = None
    if applied_summary is not None:
        realized_delay.plot_histogram(out / 'realized_delay.png', config, applied_summary)
        if realized_delay.differs_from_tau(config, applied_summary):
            measured = _reference('predictions with the measured delay', realized_delay.measured_delay_predictions,
                                  notes, config, freqs, b, applied_summary, offline_reference)
    if rows:
        _plot_gaps(out / 'gaps.png', config, rows, label)
    if study:
        _plot_control_rates(out / 'control_rate.png', config, rows, study, label)
    (out / 'analysis.json').write_text(json.dumps({
        'configuration': json.loads(config.to_json()), 'label': label, 'dwells': rows,
        'control_rate': ({'divisors': [r.divisor for r in study.runs], 'periods_s': [r.period_s for r in study.runs]}
                         if study else None),
        'ride': dict(zip(ride.FIELDS, ride.as_tuple())),
        'delay': {'configured_s': config.tau_s, 'effective_s': config.effective_tau_s,
                  'realized_s': delay.realized_delay_s, 'spread_s': delay.spread_s,
                  'matched_commands': len(delay.lags_ns), 'applied': applied_summary,
                  'measured_delay_predictions': measured,
                  'failsafe_events': [{'sim_s': t, 'active': on} for t, on in failsafe_events]},
        'received': received or {}, 'repeated': repeated or {}, 'rejected': rejected, 'node_status': node_status or {},
        'run': ({'planned_s': extent.planned_s, 'ended_s': extent.ended_s, 'ended_early': extent.ended_early,
                 'end_reason': extent.end_reason, 'not_run_hz': extent.not_run_hz} if extent else None),
        'dwell_verdicts_ns': list(config.dwell_verdicts_ns),
        'warnings': warnings}, indent=1, default=_json_value), encoding='utf-8')

    lines = ['# skyhook rig: live analysis', '', f'**{label}**', '']
    lines += [f'**Warning:** {w}.' for w in warnings] + ([''] if warnings else [])
    lines += _configuration_lines(config, delay)
    scheduling = scheduling_line(node_status or {})
    lines += ['', scheduling] if scheduling else []
    lines += ['', '![transmissibility](transmissibility.png)', '',
              f'Transmissibility |x2| / b of each dwell the analysis found in the road signal, measured over its '
              f'last {settings.window_s:g} s of whole cycles once steady (body amplitude changing by less than '
              f'{settings.settle_tolerance:g} from cycle to cycle, {settings.settle_cycles} cycles in a row): '
              'the paper\'s peak measure ((max - min) / 2 of x2 over that of the road) and the first harmonic. '
              'Replica: the same discretized loop simulated offline (the live plant\'s and controller\'s code), '
              'measured over the same window; DDE: the continuous-time delayed system integrated offline to its '
              'periodic steady state at the same frequency; averaging: the first-order averaging prediction for the '
              'model that ran, with the stability of its slow flow. Response: what the body does over the dwell\'s '
              f'last {settings.spectrum_window_s:g} s once the excitation\'s harmonics are removed (the strongest '
              'remaining component and its size against the first harmonic).', '',
              '| f (Hz) | peak | first harmonic | steady (cycle-to-cycle) | response | replica peak | DDE max '
              '| DDE first harmonic | averaging | averaging stability (max Re, 1/s) | passive exact | Wk rms (m/s2) |',
              '|---:|---:|---:|:---:|:---|---:|---:|---:|---:|:---|---:|---:|']
    for r, (dwell, _) in zip(rows, results):
        stability = ('n/a' if r['averaging_stable'] is None else
                     f'{"stable" if r["averaging_stable"] else "UNSTABLE"} ({r["averaging_max_real_per_s"]:.3g})')
        lines.append(
            f'| {r["freq_hz"]:.4f} | {r["peak_ratio"]:.5f} | {r["harmonic_ratio"]:.5f} | '
            f'{"cut short" if r["cut_short"] else "yes" if r["steady"] else "no"} ({_pct(r["cycle_variation"], 2)}) | '
            f'{dwell.response.describe() if dwell.response else "n/a"} | {r["replica_peak_ratio"]:.5f} | '
            f'{r["offline_max_ratio"]:.5f} | {r["offline_harmonic_ratio"]:.5f} | {r["averaging_ratio"]:.5f} | '
            f'{stability} | {r["passive_exact_ratio"]:.5f} | {r["weighted_body_accel_rms_mps2"]:.4g} |')
    if not rows:
        lines.append('\nNo stationary harmonic dwell was found in the road signal.')
    if extent is not None and extent.not_run_hz:
        lines += ['', f'Never ran (the run ended at {extent.ended_s:.3f} s): '
                      + ', '.join(f'{f:g}' for f in extent.not_run_hz) + ' Hz.']
    lines += [''] + notes if notes else []
    if any(not r['steady'] for r in rows):
        lines += ['', 'Not steady: the body\'s first-harmonic amplitude still changed by more than '
                      f'{settings.settle_tolerance:g} from one cycle to the next (largest change in the window in '
                      'brackets); the dwell was measured over its last cycles anyway. The response column says '
                      'why: a transient still settling, or a response that is not periodic at the excitation '
                      'period (the sampled on-off law can sustain a slow oscillation near the body mode).']
    if rows:
        lines += _gap_lines(rows)
    if study:
        lines += _control_rate_lines(rows, study)
    if applied_summary is not None:
        lines += realized_delay.section_lines(config, applied_summary, node_status or {}, rows, measured,
                                              failsafe_events)
    lines += ['', '## Ride metrics over the whole run', '',
              '| duration (s) | Wk-weighted rms body acceleration (m/s2) | rms body acceleration (m/s2) '
              '| rms suspension stroke (m) | rms dynamic tyre load / static load |',
              '|---:|---:|---:|---:|---:|',
              f'| {ride.duration_s:.3f} | {ride.weighted_body_accel_rms_mps2:.5g} | {ride.body_accel_rms_mps2:.5g} | '
              f'{ride.stroke_rms_m:.5g} | {ride.dynamic_tyre_load_rms_ratio:.5g} |', '',
              'Wk: ISO 2631-1 vertical weighting; stroke from the static equilibrium; static load (m1 + m2) g.', '',
              '## Messages', '', '| topic | received |', '|---|---:|']
    lines += [f'| `{topic}` | {count} |' for topic, count in (received or {}).items()]
    lines += ['', f'Rejected input messages: {rejected}.']
    if repeated:
        lines += ['', 'Repeated unchanged and skipped (a re-sent first state and its second answer): '
                  + ', '.join(f'`{topic}` {count}' for topic, count in repeated.items()) + '.']
    report = out / 'report.md'
    report.write_text('\n'.join(lines) + '\n', encoding='utf-8')
    return report


def _gap_lines(rows) -> list[str]:
    lines = ['', '## The gap to averaging, decomposed', '', '![gaps](gaps.png)', '',
             'Live against averaging in three factors, each a relative difference: transport (live against the '
             'replica of the same discretized loop: what ROS did; 0 in lockstep), sampling (the replica at the '
             'rig\'s control period against the continuous-time DDE: what the controller\'s sampling did) and '
             'method (the DDE against first-order averaging: what averaging leaves out). (1 + each) multiply to '
             'live / averaging.', '',
             '| f (Hz) | live vs averaging (first harmonic) | transport peak | transport first harmonic '
             '| sampling peak | sampling first harmonic | method peak | method first harmonic |',
             '|---:|---:|---:|---:|---:|---:|---:|---:|']
    for r in rows:
        lines.append(f'| {r["freq_hz"]:.4f} | {_pct(r["harmonic_vs_averaging"])} | {_diff(r["gap_transport_peak"])} | '
                     f'{_diff(r["gap_transport_h1"])} | {_pct(r["gap_sampling_peak"])} | '
                     f'{_pct(r["gap_sampling_h1"])} | {_pct(r["gap_method_peak"])} | {_pct(r["gap_method_h1"])} |')
    return lines


def _control_rate_lines(rows, study) -> list[str]:
    runs = study.runs
    lines = ['', '## Control-rate study', '', '![control rate](control_rate.png)', '',
             'The same run (road, vehicle, law, delay model, tau) re-run offline with the plant and the controller '
             'at shorter control periods (the compiled loop, equal to the replica at h); first harmonic and response '
             'class of each dwell over the same windows, against the continuous-time DDE.', '',
             '| f (Hz) | ' + ' | '.join(rate_label(r.period_s, r.divisor) for r in runs)
             + ' | DDE | periodic from h = |',
             '|---:|' + '---:|' * len(runs) + '---:|---:|']
    for r in rows:
        cells = [f'{r[f"rate_h{run.divisor}_harmonic_ratio"]:.5f} {_class_mark(r[f"rate_h{run.divisor}_class"])}'
                 for run in runs]
        slowest = r['slowest_periodic_period_s']
        lines.append(f'| {r["freq_hz"]:.4f} | ' + ' | '.join(cells) + f' | {r["offline_harmonic_ratio"]:.5f} | '
                     + (f'{slowest * 1e3:g} ms' if math.isfinite(slowest) else 'none tried') + ' |')
    lines += ['', 'Classes: P periodic, S subharmonic, Q quasi-periodic, G growing, T settling (a transient); '
                  '"periodic from h =": the longest control period tried at which the dwell is periodic.']
    return lines


_CLASS_MARKS = {'periodic': 'P', 'subharmonic': 'S', 'quasi_periodic': 'Q', 'growing': 'G', 'settling': 'T'}


def _class_mark(kind: str) -> str:
    return _CLASS_MARKS.get(kind, '?')


def _json_value(value):
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    return str(value)


def _diff(value: float) -> str:
    """A relative difference that is expected to be 0 (replica): exact zero shown as 0."""
    return 'n/a' if not math.isfinite(value) else ('0' if value == 0.0 else f'{value:+.1e}')


def _pct(value: float, digits: int = 2) -> str:
    return 'n/a' if not math.isfinite(value) else f'{100 * value:+.{digits}f} %'


def _configuration_lines(config: RigConfiguration, delay) -> list[str]:
    if not config.known:
        return ['The rig\'s parameters were not available (no plant node answered, no configuration in the bag): '
                'measurements only.']
    v = config.vehicle
    lines = [f'Parameters read from the {"running nodes" if config.source == "nodes" else "recorded configuration"}.',
             '',
             f'Vehicle: m1 = {v.m1:g} kg, m2 = {v.m2:g} kg, k1 = {v.k1:g} N/m, k2 = {v.k2:g} N/m, '
             f'zeta1 = {v.zeta1:g}, zeta_min = {v.zeta_min:g}, zeta_max = {v.zeta_max:g} '
             f'(c_min = {v.c_min:.3f}, c_max = {v.c_max:.3f} N s/m).', '',
             f'Plant: mode `{config.plant.get("mode", "lockstep")}`, damper_mode `{config.damper_mode}`, '
             f'h = {config.period_s:g} s, {config.plant.get("substeps", 2)} RK4 sub-steps, '
             f'passive reference zeta = {config.passive_zeta:g}.']
    if not config.passive:
        c = config.controller
        compensation = config.compensation_config
        unmatched = ('n/a (a compensated command carries the predicted or led relative velocity, which no '
                     'measured state has).' if compensation.enabled else 'n/a (no commands matched).')
        lines += ['', f'Controller: law `{config.law}`, delay_applies_to `{c.get("delay_applies_to")}`, '
                      f'initial_command `{c.get("initial_command", "c_min")}`, delay compensation '
                      f'`{compensation.describe()}`.', '',
                  f'Delay: configured tau = {config.tau_s:g} s, effective (whole control periods) '
                  f'{config.effective_tau_s:g} s, realized (measured from the commands against the states) '
                  + (f'{delay.realized_delay_s:.6f} s (spread {delay.spread_s:.2g} s over '
                     f'{len(delay.lags_ns)} sampled commands).' if delay.lags_ns else unmatched)]
    road = config.parameters.get('road')
    if road:
        shown = {k: road[k] for k in sorted(road) if k.startswith(('profile', 'stepped_sine', 'harmonic', 'sample'))}
        lines += ['', 'Road: ' + ', '.join(f'{k} = {shown[k]}' for k in shown) + '.']
        lines += _dwells_ran(config)
    return lines


def _dwells_ran(config: RigConfiguration) -> list[str]:
    """For a stepped sine whose dwells end when measured: how long each one ran."""
    from skyhook_plant.road import SteppedSineRoad
    try:
        profile = config.road_profile()
    except ParameterError:
        return []
    if not isinstance(profile, SteppedSineRoad) or not profile.end_when_measured:
        return []
    ran = ', '.join(f'{f:g} Hz {d:.3f} s' for f, d in zip(profile.freqs_hz, profile.dwell_s))
    return ['', f'Dwells ended when measured (the analysis\' verdicts, then {profile.measured_lead_s:g} s more; '
                f'at most the dwell_s above): {ran}; {profile.duration_s:.3f} s in all.']


def _figure():
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def _plot(path: Path, config: RigConfiguration, rows, label: str) -> None:
    plt = _figure()
    fig, ax_t = plt.subplots(figsize=(9, 6.5))
    freqs = np.array([r['freq_hz'] for r in rows]) if rows else np.array([0.5, 20.0])
    f_line = np.geomspace(max(0.2, freqs.min() / 1.5), freqs.max() * 1.3, 160)
    if config.known and not configuration_problem(config):
        vehicle = config.vehicle
        ax_t.loglog(f_line, passive_transmissibility(vehicle, f_line, vehicle.damping_from_ratio(config.passive_zeta)),
                    'k-', lw=1, label=f'passive, exact (zeta = {config.passive_zeta:g})')
        predictions = None if theory_problem(config) else Predictions(config)
        if predictions is not None and predictions.averaged:
            ax_t.loglog(f_line, predictions.curve(f_line), '--', color='tab:green', lw=1.2,
                        label='averaging method (first order)')
    if rows:
        ax_t.loglog(freqs, [r['offline_harmonic_ratio'] for r in rows], 's', mfc='none', color='tab:gray', ms=7,
                    label='continuous-time delayed system (DDE), first harmonic')
        if any(math.isfinite(r['replica_harmonic_ratio']) for r in rows):
            ax_t.loglog(freqs, [r['replica_harmonic_ratio'] for r in rows], '-', color='tab:red', lw=0.8, alpha=0.5,
                        label='offline replica of the discretized loop, first harmonic')
        ax_t.loglog(freqs, [r['peak_ratio'] for r in rows], 'o', mfc='none', color='tab:red',
                    label='live rig: peak (paper measure)')
        ax_t.loglog(freqs, [r['harmonic_ratio'] for r in rows], 'x', color='tab:blue', label='live rig: first harmonic')
        unstable = [r for r in rows if r['averaging_stable'] is False]
        if unstable:
            ax_t.loglog([r['freq_hz'] for r in unstable], [r['averaging_ratio'] for r in unstable], 'v', color='m',
                        label='averaging: unstable steady state')
    ax_t.set_xlabel('excitation frequency (found from the road), Hz')
    ax_t.set_ylabel('body transmissibility |x2| / b')
    ax_t.set_title(f'skyhook rig, live analysis: {label}\nh = {config.period_s:g} s', fontsize=10)
    ax_t.grid(True, which='both', alpha=0.3)
    if ax_t.get_legend_handles_labels()[0]:
        ax_t.legend(fontsize=8)
    else:                                   # nothing measured and no configuration to draw
        ax_t.text(0.5, 0.5, 'nothing measured', transform=ax_t.transAxes, ha='center', color='gray')
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _plot_gaps(path: Path, config: RigConfiguration, rows, label: str) -> None:
    plt = _figure()
    fig, ax = plt.subplots(figsize=(9, 4.8))
    freqs = [r['freq_hz'] for r in rows]
    for key, colour, name in (('transport', 'tab:blue', 'transport: live vs replica'),
                              ('sampling', 'tab:red', f'sampling: replica (h = {config.period_s:g} s) vs DDE'),
                              ('method', 'tab:green', 'method: DDE vs averaging')):
        ax.semilogx(freqs, [100 * r[f'gap_{key}_h1'] for r in rows], 'x-', color=colour,
                    label=f'{name}, first harmonic')
        ax.semilogx(freqs, [100 * r[f'gap_{key}_peak'] for r in rows], 'o--', mfc='none', color=colour, lw=0.8,
                    label=f'{name}, peak')
    ax.axhline(0.0, color='k', lw=0.6)
    ax.set_xlabel('excitation frequency, Hz')
    ax.set_ylabel('relative difference, %')
    ax.set_title(f'live against averaging, decomposed: {label}', fontsize=10)
    ax.grid(True, which='both', alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _plot_control_rates(path: Path, config: RigConfiguration, rows, study, label: str) -> None:
    plt = _figure()
    fig, (ax_t, ax_d) = plt.subplots(2, 1, figsize=(9, 8.5), gridspec_kw={'height_ratios': [1.4, 1]}, sharex=True)
    freqs = np.array([r['freq_hz'] for r in rows])
    dde = np.array([r['offline_harmonic_ratio'] for r in rows])
    colours = plt.cm.viridis(np.linspace(0.0, 0.85, len(study.runs)))
    for run, colour in zip(study.runs, colours):
        values = np.array([r[f'rate_h{run.divisor}_harmonic_ratio'] for r in rows])
        periodic = np.array([r[f'rate_h{run.divisor}_class'] == 'periodic' for r in rows], dtype=bool)
        name = f'discretized loop, {rate_label(run.period_s, run.divisor)}'
        ax_t.loglog(freqs, values, '.-', color=colour, lw=1, label=name)
        gap = 100.0 * (values / dde - 1.0)
        ax_d.semilogx(freqs, gap, '.-', color=colour, lw=1, label=name)
        ax_d.semilogx(freqs[periodic], gap[periodic], 'o', mfc='none', color=colour, ms=7)
    ax_t.loglog(freqs, dde, 's', mfc='none', color='k', ms=8, label='continuous-time delayed system (DDE)')
    ax_d.axhline(0.0, color='k', lw=0.6)
    ax_t.set_ylabel('body transmissibility, first harmonic')
    ax_t.set_title(f'control-rate study: {label}', fontsize=10)
    ax_d.set_xlabel('excitation frequency, Hz')
    ax_d.set_ylabel('against the DDE, % (circles: periodic)')
    for ax in (ax_t, ax_d):
        ax.grid(True, which='both', alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
