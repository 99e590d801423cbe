"""`paper_figures`: reproduce the paper's figures (and the Floquet comparison) as files.

Computes with the averaging and offline-numerics modules, draws with plots.py, and writes
into the output folder (default out/paper):

- fig2_averaging_vs_numerics.png  averaging (line) vs delayed numerics (paper's protocol)
- fig3_skyhook_vs_passive_averaging.png, fig4_skyhook_vs_passive_numerics.png
- fig5_stability_vs_tau.png       largest real part of the slow-flow eigenvalues vs tau
- fig6_stability_map.png          (tau, frequency) map of the averaged stability
- fig7_floquet_vs_tau.png, fig7_floquet_map.png  the same axes with Floquet multipliers
  of the full delayed system (no averaging)
- one CSV per curve and summary.json (parameters, options, timings, messages).

Usage: paper_figures [--delay-model paper|force|coefficient] [--tau-s 0.01] [--out DIR] [--quick]
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import sys
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from skyhook_analysis.numerics.averaging import solve_steady_state, sweep_tau
from skyhook_analysis.numerics.dde import DdeOptions, floquet_multipliers, simulate_dde_batch, step_halving_check
from skyhook_analysis.numerics.models import DELAY_MODELS, DamperLaw, validate_frequencies
from skyhook_analysis.report import plots
from skyhook_common.errors import ParameterError
from skyhook_common.vehicle import QuarterCarParams


class Progress:
    """A one-line text progress bar on stderr."""

    def __init__(self, label: str, total: int, stream=None):
        self.label, self.total, self.done = label, max(total, 1), 0
        self.stream = stream or sys.stderr
        self.start = time.perf_counter()
        self._draw()

    def advance(self, n: int = 1):
        self.done += n
        self._draw()
        if self.done >= self.total:
            self.stream.write('\n')
            self.stream.flush()

    def _draw(self):
        if not self.stream.isatty() and self.done < self.total:
            return
        width = 30
        filled = int(width * min(self.done, self.total) / self.total)
        elapsed = time.perf_counter() - self.start
        self.stream.write(f'\r{self.label:<28} [{"#" * filled}{"." * (width - filled)}] '
                          f'{self.done}/{self.total} {elapsed:6.1f} s')
        self.stream.flush()


def write_csv(path: Path, columns: dict) -> None:
    """Write equal-length columns as CSV with a header."""
    names = list(columns)
    rows = zip(*(np.asarray(columns[n]).ravel() for n in names))
    with open(path, 'w', newline='') as handle:
        writer = csv.writer(handle)
        writer.writerow(names)
        for row in rows:
            writer.writerow([f'{v:.10g}' if isinstance(v, (float, np.floating)) else v for v in row])


def grids(quick: bool) -> dict:
    """Frequency and delay grids of a run (small ones with quick)."""
    if quick:
        return dict(freqs_avg=np.linspace(0.5, 20.0, 40), freqs_num=np.linspace(0.5, 20.0, 8),
                    numerics=DdeOptions(duration_s=30.0, measure_s=10.0),
                    stability_freqs=[5.0, 11.0], taus=np.linspace(0.0, 0.25, 26),
                    map_taus=np.linspace(0.0, 0.25, 11), map_freqs=np.linspace(1.0, 20.0, 8),
                    floquet_taus=np.array([0.0, 0.1]), floquet_map_taus=np.array([0.05]),
                    floquet_map_freqs=np.array([5.0, 15.0]))
    return dict(freqs_avg=np.linspace(0.5, 20.0, 200), freqs_num=np.linspace(0.5, 20.0, 60),
                numerics=DdeOptions(), stability_freqs=[5.0, 8.0, 11.0],
                taus=np.linspace(0.0, 0.25, 126), map_taus=np.linspace(0.0, 0.25, 51),
                map_freqs=np.linspace(0.5, 20.0, 40), floquet_taus=np.linspace(0.0, 0.25, 11),
                floquet_map_taus=np.linspace(0.0, 0.2, 6), floquet_map_freqs=np.array([2.0, 5.0, 8.0, 11.0, 15.0]))


def run(params: QuarterCarParams, law: DamperLaw, out: Path, quick: bool = False,
        freqs_hz=None, road_amplitude_m: float = 0.01) -> dict:
    """Compute every curve, write figures, CSVs and summary.json; return the summary."""
    out.mkdir(parents=True, exist_ok=True)
    g = grids(quick)
    if freqs_hz is not None:
        g['freqs_avg'] = validate_frequencies(freqs_hz)
        g['freqs_num'] = g['freqs_avg']
    b = road_amplitude_m
    timings, messages = {}, []
    model = law.model

    t0 = time.perf_counter()
    prog = Progress('averaging sweeps', 5)
    avg = solve_steady_state(params, law, g['freqs_avg'], b)
    prog.advance()
    avg0 = solve_steady_state(params, DamperLaw(model, 0.0), g['freqs_avg'], b)
    prog.advance()
    pas_hard = solve_steady_state(params, DamperLaw('passive'), g['freqs_avg'], b)
    prog.advance()
    pas_soft = solve_steady_state(params, DamperLaw('passive', passive_zeta=params.zeta_min), g['freqs_avg'], b)
    prog.advance(2)
    timings['averaging_s'] = time.perf_counter() - t0
    messages += avg.messages

    t0 = time.perf_counter()
    prog = Progress('delayed numerics', 3)
    num = simulate_dde_batch(params, law, g['freqs_num'], b, g['numerics'])
    prog.advance()
    num_hard = simulate_dde_batch(params, DamperLaw('passive'), g['freqs_num'], b, g['numerics'])
    prog.advance()
    num_soft = simulate_dde_batch(params, DamperLaw('passive', passive_zeta=params.zeta_min),
                                  g['freqs_num'], b, g['numerics'])
    prog.advance()
    timings['numerics_s'] = time.perf_counter() - t0
    messages += num.messages
    t0 = time.perf_counter()
    prog = Progress('step halving check', 1)
    check_freqs = g['freqs_num'][np.linspace(0, g['freqs_num'].size - 1, min(6, g['freqs_num'].size)).astype(int)]
    check = step_halving_check(params, law, check_freqs, b, g['numerics'])
    prog.advance()
    timings['step_halving_s'] = time.perf_counter() - t0
    write_csv(out / 'convergence_step_halving.csv', {
        'freq_hz': check_freqs, 'max_h': check.coarse.transmissibility_max,
        'max_h_half': check.fine.transmissibility_max, 'rel_change_max': check.relative_change_max,
        'h1_h': check.coarse.transmissibility_h1, 'h1_h_half': check.fine.transmissibility_h1,
        'rel_change_h1': check.relative_change_h1, 'step_s': check.coarse.step_s})

    plots.save(plots.averaging_vs_numerics(params, avg, num), out / 'fig2_averaging_vs_numerics.png')
    write_csv(out / 'fig2_averaging.csv', avg.as_columns())
    write_csv(out / 'fig2_numerics.csv', num.as_columns())

    f = g['freqs_avg']
    every = np.ones(f.size, dtype=bool)
    plots.save(plots.skyhook_vs_passive(params, [
        (f'skyhook, {model}, tau={law.tau_s * 1e3:g} ms', f, avg.transmissibility, avg.converged),
        ('skyhook, tau=0', f, avg0.transmissibility, avg0.converged),
    ], [
        (f'passive zeta_max={params.zeta_max:g}', f, pas_hard.transmissibility, every),
        (f'passive zeta_min={params.zeta_min:g}', f, pas_soft.transmissibility, every),
    ], 'averaging'), out / 'fig3_skyhook_vs_passive_averaging.png')
    write_csv(out / 'fig3_averaging.csv', {
        'freq_hz': f, 'skyhook': avg.transmissibility, 'skyhook_tau0': avg0.transmissibility,
        'passive_zeta_max': pas_hard.transmissibility, 'passive_zeta_min': pas_soft.transmissibility})

    fn = g['freqs_num']
    plots.save(plots.skyhook_vs_passive(params, [
        (f'skyhook, {model}, tau={law.tau_s * 1e3:g} ms (max of window)', fn, num.transmissibility_max,
         num.periodic, num.transmissibility_max_raw),
    ], [
        (f'passive zeta_max={params.zeta_max:g}', fn, num_hard.transmissibility_max, num_hard.periodic,
         num_hard.transmissibility_max_raw),
        (f'passive zeta_min={params.zeta_min:g}', fn, num_soft.transmissibility_max,
         num_soft.periodic, num_soft.transmissibility_max_raw),
    ], f'numerics, {g["numerics"].duration_s:g} s runs'), out / 'fig4_skyhook_vs_passive_numerics.png')
    write_csv(out / 'fig4_numerics.csv', {
        'freq_hz': fn, 'skyhook_max': num.transmissibility_max, 'skyhook_periodic': num.periodic.astype(int),
        'passive_zeta_max_max': num_hard.transmissibility_max,
        'passive_zeta_min_max': num_soft.transmissibility_max,
        'passive_zeta_min_max_raw': num_soft.transmissibility_max_raw,
        'passive_zeta_min_periodic': num_soft.periodic.astype(int)})
    messages += [f'passive zeta_min: {m}' for m in num_soft.messages]

    t0 = time.perf_counter()
    taus = g['taus']
    prog = Progress('averaging vs tau', len(g['stability_freqs']) + g['map_freqs'].size)
    curves = {}
    for fs in g['stability_freqs']:
        curves[fs] = sweep_tau(params, model, fs, taus, b)
        write_csv(out / f'fig5_averaging_{fs:g}Hz.csv', {'tau_s': taus, **curves[fs].as_columns()})
        prog.advance()
    grid = np.zeros((g['map_freqs'].size, g['map_taus'].size))
    for i, fm in enumerate(g['map_freqs']):
        grid[i] = sweep_tau(params, model, fm, g['map_taus'], b).max_real_eigenvalue
        prog.advance()
    timings['averaged_stability_s'] = time.perf_counter() - t0
    plots.save(plots.stability_vs_tau(params, model, taus, curves), out / 'fig5_stability_vs_tau.png')
    tt, ff = np.meshgrid(g['map_taus'], g['map_freqs'])
    write_csv(out / 'fig6_map.csv', {'tau_s': tt, 'freq_hz': ff, 'max_real_eig_per_s': grid})
    plots.save(plots.stability_map(params, model, g['map_taus'], g['map_freqs'], grid),
               out / 'fig6_stability_map.png')

    t0 = time.perf_counter()
    ftaus = g['floquet_taus']
    n_fl = len(g['stability_freqs']) * ftaus.size + g['floquet_map_taus'].size * g['floquet_map_freqs'].size
    prog = Progress('Floquet multipliers', n_fl)
    floq = {}
    for fs in g['stability_freqs']:
        expo, mods = [], []
        for tau in ftaus:
            r = floquet_multipliers(params, DamperLaw(model, float(tau)), [fs], b)
            expo.append(r.exponent_per_s[0])
            mods.append(r.max_modulus[0])
            messages += [f'Floquet tau={tau:g} s: {m}' for m in r.messages]
            prog.advance()
        floq[fs] = (ftaus, np.array(expo))
        write_csv(out / f'fig7_floquet_{fs:g}Hz.csv', {'tau_s': ftaus, 'exponent_per_s': expo,
                                                       'max_modulus': mods})
    pts_t, pts_f, pts_s = [], [], []
    for tau in g['floquet_map_taus']:
        for fm in g['floquet_map_freqs']:
            r = floquet_multipliers(params, DamperLaw(model, float(tau)), [fm], b)
            pts_t.append(tau)
            pts_f.append(fm)
            pts_s.append(float(r.stable[0]) if r.periodic[0] else math.nan)
            prog.advance()
    timings['floquet_s'] = time.perf_counter() - t0
    write_csv(out / 'fig7_floquet_map.csv', {'tau_s': pts_t, 'freq_hz': pts_f, 'stable': pts_s})
    plots.save(plots.stability_vs_tau(params, model, taus, curves, floquet=floq), out / 'fig7_floquet_vs_tau.png')
    plots.save(plots.stability_map(params, model, g['map_taus'], g['map_freqs'], grid,
                                   floquet_points=(pts_t, pts_f, pts_s)), out / 'fig7_floquet_map.png')

    summary = {
        'delay_model': model, 'tau_s': law.tau_s, 'road_amplitude_m': b, 'quick': quick,
        'vehicle': {k: getattr(params, k) for k in params.field_names()},
        'numerics_options': asdict(g['numerics']),
        'averaging_peak_transmissibility': float(np.nanmax(avg.transmissibility)),
        'numerics_peak_transmissibility_max': float(np.nanmax(num.transmissibility_max)),
        'averaging_all_converged': avg.all_converged,
        'numerics_step_halving_worst_relative_change': check.worst,
        'numerics_not_periodic_hz': [float(x) for x in num.freqs_hz[~num.periodic]],
        'timings_s': timings, 'messages': messages,
    }
    with open(out / 'summary.json', 'w') as handle:
        json.dump(summary, handle, indent=2, default=float)
    return summary


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='paper_figures', description=__doc__.split('\n\n')[0])
    parser.add_argument('--delay-model', default='paper', choices=DELAY_MODELS,
                        help='which delay model runs (default: paper)')
    parser.add_argument('--tau-s', type=float, default=0.01, help='transport delay, s (>= 0; default 0.01)')
    parser.add_argument('--out', default='out/paper', help='output folder (default out/paper)')
    parser.add_argument('--quick', action='store_true', help='small grids (seconds, for tests)')
    parser.add_argument('--freqs-hz', default=None,
                        help='comma-separated frequencies for Fig. 2-4 (default: 0.5..20 Hz)')
    parser.add_argument('--zeta-min', type=float, default=None, help='soft damping ratio (default 0.001)')
    parser.add_argument('--zeta-max', type=float, default=None, help='hard damping ratio (default 0.15)')
    parser.add_argument('--road-amplitude-m', type=float, default=0.01, help='road amplitude b, m (default 0.01)')
    return parser


def _parse_freqs(text):
    if text is None:
        return None
    items = [s for s in text.split(',') if s.strip()]
    try:
        values = [float(s) for s in items]
    except ValueError:
        raise ParameterError('freqs_hz', text, 'must be comma-separated numbers > 0 Hz') from None
    return validate_frequencies(values)


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        vehicle = {}
        if args.zeta_min is not None:
            vehicle['zeta_min'] = args.zeta_min
        if args.zeta_max is not None:
            vehicle['zeta_max'] = args.zeta_max
        params = QuarterCarParams(**vehicle)
        law = DamperLaw(args.delay_model, args.tau_s)
        freqs = _parse_freqs(args.freqs_hz)
        if args.road_amplitude_m <= 0 or not math.isfinite(args.road_amplitude_m):
            raise ParameterError('road_amplitude_m', args.road_amplitude_m, 'must be a finite number > 0')
    except ParameterError as err:
        print(f'paper_figures: error: {err}', file=sys.stderr)
        return 2
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    summary = run(params, law, Path(args.out), quick=args.quick, freqs_hz=freqs,
                  road_amplitude_m=args.road_amplitude_m)
    print(f"paper_figures: wrote figures, CSV and summary.json to {args.out} "
          f"({law.label()}; {sum(summary['timings_s'].values()):.1f} s)")
    for m in summary['messages'][:10]:
        print(f'  note: {m}')
    if len(summary['messages']) > 10:
        print(f"  ... {len(summary['messages']) - 10} more notes in summary.json")
    return 0


if __name__ == '__main__':
    sys.exit(main())
