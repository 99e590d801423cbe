"""Delay compensation, offline: peaks and ride metrics with and without it, and its cost per step.

The grid of issue #21 on the offline replica (the live rig's own plant and controller
code; a lockstep run gives the same floats): the on-off skyhook at tau = 5, 10, 20 and
50 ms, the command delay model `force` without compensation, with the state predictor
(road `zero` and `held`) and with the phase lead (g = 0.1), and the paper model without
and with the phase lead (the predictor does not apply to it); the passive car
(zeta_max) and the undelayed skyhook for reference. For each: the body
transmissibility |X2 / X_in| at the body-mode and wheel-hop peaks (the largest steady
first harmonic over a grid of frequencies around each, road amplitude 1 cm, 15 s
dwells from rest, the last 4 s measured, steady if the 4 s before agree within 1 %),
the wheel's |X1 / X_in| at its peak, and on an ISO 8608 class C road at 20 m/s (60 s,
seed 0) the Wk-weighted RMS body acceleration and the RMS dynamic tyre load, the
signals the plant publishes (body acceleration with the damper force that acts).
Runs without compensation use the compiled loop (the replica's floats, 50 times
faster) for the harmonic dwells. Then (`--cost`) the controller core's cost per step,
plain against compensated, interleaved rounds on the same states.

Then (`--limits`) the first loss of boundedness along tau of each variant: the delays
LIMIT_TAUS_S scanned up to the first at which a dwell from rest of either band grows
beyond 1 m, then bisected LIMIT_BISECTIONS times between the last bounded and that one.

The semi-active `coefficient` model (a valve acting on the current stroke) has its own
rows: `--models coefficient`, the predictor there with the semi-active plant model.

Run: source scripts/env.sh && python benchmarks/compensation_grid.py [--workers 2] [--json out.json] [--cost]
     [--no-grid --limits] [--models force paper coefficient]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

BODY_FREQS_HZ = (1.0, 1.1, 1.15, 1.2, 1.25, 1.3, 1.4, 1.5, 1.6)
WHEEL_FREQS_HZ = (9.0, 9.5, 10.0, 10.5, 11.0, 11.5, 12.0, 12.5, 13.0)
TAUS_S = (0.005, 0.01, 0.02, 0.05)
AMPLITUDE_M = 0.01
DWELL_S = 15.0
WINDOW_S = 4.0
STEADY_TOLERANCE = 0.01
ISO = {'road_class': 'C', 'speed_mps': 20.0, 'duration_s': 60.0, 'seed': 0}

#: (label, delay model, compensation parameters)
VARIANTS = [
    ('none', 'force', {}),
    ('predictor, zero road', 'force', {'compensation': 'predictor', 'compensation_road': 'zero'}),
    ('predictor, held road', 'force', {'compensation': 'predictor', 'compensation_road': 'held'}),
    ('phase lead g = 0.1', 'force', {'compensation': 'phase_lead', 'phase_lead_pole_ratio': 0.1}),
    ('none', 'paper', {}),
    ('phase lead g = 0.1', 'paper', {'compensation': 'phase_lead', 'phase_lead_pole_ratio': 0.1}),
    ('none', 'coefficient', {}),
    ('predictor, zero road', 'coefficient', {'compensation': 'predictor', 'compensation_road': 'zero',
                                             'compensation_damper_mode': 'semi_active'}),
    ('predictor, held road', 'coefficient', {'compensation': 'predictor', 'compensation_road': 'held',
                                             'compensation_damper_mode': 'semi_active'}),
    ('phase lead g = 0.1', 'coefficient', {'compensation': 'phase_lead', 'phase_lead_pole_ratio': 0.1}),
]
MODELS = {'force': {'damper_mode': 'force', 'delay_applies_to': 'command'},
          'paper': {'damper_mode': 'force', 'delay_applies_to': 'relative_velocity'},
          'coefficient': {'damper_mode': 'semi_active', 'delay_applies_to': 'command'}}
#: the models of a run without --models (the coefficient model's rows are a run of their own)
DEFAULT_MODELS = ('force', 'paper')


def configurations(models=DEFAULT_MODELS):
    """(row key, node parameters) of every row of the table, references first."""
    rows = [(('passive (zeta_max)', '-', '-', 0.0), {'damper_mode': 'passive'}),
            (('skyhook, undelayed', '-', 'none', 0.0), {'damper_mode': 'force', 'tau_s': 0.0})]
    for model in models:
        base = MODELS[model]
        for label, variant_model, values in VARIANTS:
            if variant_model != model:
                continue
            for tau in TAUS_S:
                rows.append(((f'skyhook, {model}', model, label, tau), {**base, 'tau_s': tau, **values}))
    return rows


def _unbounded(states) -> bool:
    """The response grew without bound: a displacement beyond 1 m (100 road amplitudes) or not finite."""
    displacements = states[:, [0, 2]]
    return not np.all(np.isfinite(displacements)) or np.abs(displacements).max() > 100 * AMPLITUDE_M


def harmonic_dwell(params: dict, freq_hz: float) -> dict:
    """Steady first-harmonic body and wheel amplitudes / road amplitude at one frequency."""
    from skyhook_analysis.numerics.discrete_loop import simulate_compiled, unsupported
    from skyhook_analysis.numerics.replica import setup_from_parameters, steady_amplitude
    from skyhook_plant.road import HarmonicRoad

    setup = setup_from_parameters(params)
    road = HarmonicRoad(amplitude_m=AMPLITUDE_M, freq_hz=freq_hz)
    start = DWELL_S - 2 * WINDOW_S
    if unsupported(setup) is None:
        window = simulate_compiled(setup, road, DWELL_S, [(start, DWELL_S)]).window(0)
        t, x = window.t_s, window.states
    else:
        result = setup.simulate(road, DWELL_S)
        keep = result.t_s >= start - 1e-9
        t, x = result.t_s[keep], result.states[keep]
    if _unbounded(x):
        return {'freq_hz': freq_hz, 'body': math.inf, 'wheel': math.inf, 'steady': False}
    out = {'freq_hz': freq_hz}
    changes = []
    for name, column in (('body', 2), ('wheel', 0)):
        last = steady_amplitude(t, x[:, column], freq_hz, DWELL_S, WINDOW_S).first_harmonic
        before = steady_amplitude(t, x[:, column], freq_hz, DWELL_S - WINDOW_S, WINDOW_S).first_harmonic
        out[name] = last / AMPLITUDE_M
        changes.append(abs(last - before) / last)
    out['steady'] = bool(max(changes) <= STEADY_TOLERANCE)
    return out


def iso_ride(params: dict) -> dict:
    """Wk-weighted RMS body acceleration (m/s^2) and RMS dynamic tyre load (N) on the ISO road."""
    from skyhook_analysis.live.analyzer import RideMetrics
    from skyhook_analysis.numerics.replica import road_sample_arrays, setup_from_parameters
    from skyhook_plant.quarter_car import accelerations
    from skyhook_plant.road import Iso8608Road

    setup = setup_from_parameters(params)
    road = Iso8608Road(**ISO)
    result = setup.simulate(road, road.duration_s)
    p, h = setup.vehicle, setup.plant.period_s
    x = result.states[:-1]
    _, x_in, v_in = road_sample_arrays(road, result.stamps_ns[-2], setup.plant.period_ns)
    if _unbounded(x):
        return {'wk_rms_mps2': math.inf, 'tyre_rms_n': math.inf, 'tyre_rms_ratio': math.inf}
    _, body_accel = accelerations(p, x[:, 0], x[:, 1], x[:, 2], x[:, 3], x_in, v_in, result.damper_force_n)
    tyre = p.k1 * (x_in - x[:, 0]) + p.c1 * (v_in - x[:, 1])
    metrics = RideMetrics(h, p.static_tyre_load_n)
    metrics.add(result.t_s[:-1], metrics.weight(body_accel), body_accel, x[:, 2] - x[:, 0], tyre)
    summary = metrics.summary(h)
    return {'wk_rms_mps2': summary.weighted_body_accel_rms_mps2,
            'tyre_rms_n': summary.dynamic_tyre_load_rms_ratio * p.static_tyre_load_n,
            'tyre_rms_ratio': summary.dynamic_tyre_load_rms_ratio}


def _task(args):
    index, kind, params, freq_hz = args
    return index, kind, (iso_ride(params) if kind == 'iso' else harmonic_dwell(params, freq_hz))


def run_grid(workers: int, models=DEFAULT_MODELS) -> list[dict]:
    rows = configurations(models)
    tasks = []
    for i, (_, params) in enumerate(rows):
        tasks.append((i, 'iso', params, None))
        tasks.extend((i, 'harmonic', params, f) for f in BODY_FREQS_HZ + WHEEL_FREQS_HZ)
    from skyhook_analysis.numerics.discrete_loop import precompile
    precompile()
    results = [{'dwells': []} for _ in rows]
    with ProcessPoolExecutor(max_workers=workers) as pool:
        for index, kind, value in pool.map(_task, tasks, chunksize=1):
            if kind == 'iso':
                results[index].update(value)
            else:
                results[index]['dwells'].append(value)
    table = []
    for (key, params), result in zip(rows, results):
        dwells = sorted(result['dwells'], key=lambda d: d['freq_hz'])
        row = {'configuration': key[0], 'model': key[1], 'compensation': key[2], 'tau_s': key[3],
               'parameters': params, **{k: v for k, v in result.items() if k != 'dwells'}, 'dwells': dwells}
        for band, freqs in (('body_peak', BODY_FREQS_HZ), ('wheel_hop_peak', WHEEL_FREQS_HZ)):
            in_band = [d for d in dwells if d['freq_hz'] in freqs]
            best = max(in_band, key=lambda d: d['body'])
            row[band] = {'value': best['body'], 'freq_hz': best['freq_hz'],
                         'all_steady': all(d['steady'] for d in in_band)}
        wheel = [d for d in dwells if d['freq_hz'] in WHEEL_FREQS_HZ]
        best = max(wheel, key=lambda d: d['wheel'])
        row['wheel_peak'] = {'value': best['wheel'], 'freq_hz': best['freq_hz'],
                             'all_steady': all(d['steady'] for d in wheel)}
        table.append(row)
    return table


def _peak(cell: dict) -> str:
    if math.isinf(cell['value']):
        return 'unbounded'
    return f"{cell['value']:.3f} ({cell['freq_hz']:g})" + ('' if cell['all_steady'] else ' *')


def markdown(table: list[dict]) -> str:
    lines = ['| configuration | compensation | tau (ms) | body peak \\|X2/X_in\\| (Hz) | wheel-hop band '
             '\\|X2/X_in\\| (Hz) | wheel peak \\|X1/X_in\\| (Hz) | RMS Wk body accel. (m/s^2) | '
             'RMS dyn. tyre load (N) |',
             '|---|---|---|---|---|---|---|---|']
    for row in table:
        tau = '-' if row['configuration'].startswith('passive') else f"{1e3 * row['tau_s']:g}"
        ride = ('unbounded | unbounded' if math.isinf(row['wk_rms_mps2'])
                else f"{row['wk_rms_mps2']:.4f} | {row['tyre_rms_n']:.1f}")
        lines.append(f"| {row['configuration']} | {row['compensation']} | {tau} | {_peak(row['body_peak'])} | "
                     f"{_peak(row['wheel_hop_peak'])} | {_peak(row['wheel_peak'])} | {ride} |")
    return '\n'.join(lines)


#: delays scanned for the first loss of boundedness (then bisected), s
LIMIT_TAUS_S = (0.02, 0.03, 0.04, 0.05, 0.07, 0.1, 0.15, 0.2, 0.3)
LIMIT_BISECTIONS = 3


def unbounded_at(params: dict) -> float | None:
    """The first frequency of the bands (wheel-hop band first, where the loop goes first)
    at which a dwell from rest grows without bound; None if every dwell stays bounded."""
    for freq_hz in WHEEL_FREQS_HZ + BODY_FREQS_HZ:
        if math.isinf(harmonic_dwell(params, freq_hz)['body']):
            return freq_hz
    return None


def stability_limit(variant) -> dict:
    """Along tau: the largest scanned delay with every dwell of both bands bounded, and
    the smallest at which one grows without bound (bisected between the two)."""
    label, model, values = variant
    base = {**MODELS[model], **values}
    bounded, unbounded, where = 0.0, None, None
    for tau in LIMIT_TAUS_S:
        freq = unbounded_at({**base, 'tau_s': tau})
        if freq is not None:
            unbounded, where = tau, freq
            break
        bounded = tau
    if unbounded is not None:
        for _ in range(LIMIT_BISECTIONS):
            tau = round(0.5 * (bounded + unbounded), 4)
            freq = unbounded_at({**base, 'tau_s': tau})
            if freq is None:
                bounded = tau
            else:
                unbounded, where = tau, freq
    return {'compensation': label, 'model': model, 'bounded_up_to_s': bounded, 'unbounded_from_s': unbounded,
            'unbounded_freq_hz': where}


def stability_limits(workers: int, models=DEFAULT_MODELS) -> list[dict]:
    from skyhook_analysis.numerics.discrete_loop import precompile
    precompile()
    with ProcessPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(stability_limit, [v for v in VARIANTS if v[1] in models]))


def step_costs(repeats: int, steps: int) -> list[tuple[str, float, list[float]]]:
    """Per-step cost of ControllerCore.step (us), plain and compensated, interleaved rounds."""
    from skyhook_analysis.numerics.replica import simulate
    from skyhook_common.vehicle import QuarterCarParams
    from skyhook_controller.compensation import CompensationConfig
    from skyhook_controller.controller_core import ControllerCore
    from skyhook_controller.delay_queue import DelayConfig
    from skyhook_controller.laws import make_law
    from skyhook_plant.plant_core import PlantConfig
    from skyhook_plant.road import HarmonicRoad

    car = QuarterCarParams()
    run = simulate(car, PlantConfig(), HarmonicRoad(amplitude_m=0.01, freq_hz=3.0), steps * 1e-3,
                   law=make_law('skyhook_on_off', car), delay=DelayConfig(tau_s=0.01, applies_to='command'))
    states = [tuple(s) for s in run.states[:-1].tolist()]
    stamps = run.stamps_ns[:-1].tolist()
    variants = [('plain, command', 'command', None)]
    for tau in TAUS_S:
        variants += [(f'predictor zero, force, tau {1e3 * tau:g} ms', 'command',
                      (tau, CompensationConfig('predictor'))),
                     (f'predictor held, force, tau {1e3 * tau:g} ms', 'command',
                      (tau, CompensationConfig('predictor', road='held'))),
                     (f'predictor zero, semi_active, tau {1e3 * tau:g} ms', 'command',
                      (tau, CompensationConfig('predictor', damper_mode='semi_active'))),
                     (f'predictor zero, semi_active, rk4 every period, tau {1e3 * tau:g} ms', 'command',
                      (tau, CompensationConfig('predictor', damper_mode='semi_active')))]
    variants += [('phase lead, command', 'command', (0.01, CompensationConfig('phase_lead'))),
                 ('plain, relative_velocity', 'relative_velocity', None),
                 ('phase lead, relative_velocity', 'relative_velocity', (0.01, CompensationConfig('phase_lead')))]
    times = {name: [] for name, _, _ in variants}
    for _ in range(repeats):
        for name, applies_to, spec in variants:
            tau, compensation = spec if spec else (0.01, None)
            core = ControllerCore(make_law('skyhook_on_off', car), car, DelayConfig(tau_s=tau, applies_to=applies_to),
                                  compensation=compensation)
            if 'rk4 every period' in name:
                core.predictor.use_coeff_maps = False
            step = core.step
            t0 = time.perf_counter()
            for stamp, state in zip(stamps, states):
                step(stamp, *state)
            times[name].append(1e6 * (time.perf_counter() - t0) / len(stamps))
    return [(name, statistics.median(values), values) for name, values in times.items()]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--workers', type=int, default=os.cpu_count() or 1, help='processes for the grid')
    parser.add_argument('--json', help='write the table (with every dwell) to this file')
    parser.add_argument('--cost', action='store_true', help='measure the per-step cost too')
    parser.add_argument('--no-grid', action='store_true', help='not the grid (only --cost and --limits)')
    parser.add_argument('--limits', action='store_true', help='the first loss of boundedness along tau of each '
                        'variant (dwells from rest in both bands)')
    parser.add_argument('--models', nargs='+', choices=list(MODELS), default=list(DEFAULT_MODELS),
                        help='delay models of the grid and the limits (default: force paper)')
    parser.add_argument('--repeats', type=int, default=5, help='interleaved rounds of the cost measurement')
    parser.add_argument('--steps', type=int, default=4000, help='states per round of the cost measurement')
    args = parser.parse_args()
    print(f'machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, '
          f'Python {platform.python_version()}')
    if not args.no_grid:
        t0 = time.perf_counter()
        table = run_grid(args.workers, args.models)
        print(markdown(table))
        print(f'(* = a dwell in the band not steady within {100 * STEADY_TOLERANCE:g} % between the last two '
              f'{WINDOW_S:g} s windows; grid computed in {time.perf_counter() - t0:.0f} s)')
        if args.json:
            with open(args.json, 'w', encoding='utf-8') as out:
                json.dump(table, out, indent=1)
    if args.limits:
        t0 = time.perf_counter()
        print('\n| model | compensation | every dwell bounded up to | a dwell unbounded from (Hz) |\n|---|---|---|---|')
        for row in stability_limits(args.workers, args.models):
            unbounded = (f"{1e3 * row['unbounded_from_s']:g} ms ({row['unbounded_freq_hz']:g})"
                         if row['unbounded_from_s'] is not None else f'beyond {1e3 * LIMIT_TAUS_S[-1]:g} ms')
            print(f"| {row['model']} | {row['compensation']} | {1e3 * row['bounded_up_to_s']:g} ms | {unbounded} |")
        print(f'(limits computed in {time.perf_counter() - t0:.0f} s)')
    if args.cost or (args.no_grid and not args.limits):
        print('\n| ControllerCore.step | us per step (median) | rounds |\n|---|---|---|')
        for name, median, values in step_costs(args.repeats, args.steps):
            print(f"| {name} | {median:.1f} | {' / '.join(f'{v:.1f}' for v in values)} |")


if __name__ == '__main__':
    main()
