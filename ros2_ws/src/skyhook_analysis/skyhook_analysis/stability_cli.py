"""skyhook-stability: averaging, Floquet and from-rest verdicts at one (tau, f) or over a map.

    skyhook-stability --model paper --tau-s 0.075 --freq-hz 10.6 [--json]
    skyhook-stability --map --tau-s-range 0 0.2 9 --freq-hz-range 1 20 12 --out out/stability
    skyhook-stability --model force --compensation predictor --compensation-road held --tau-s 0.05 --freq-hz 11

One point prints a short table (or, with --json, one JSON object: averaging, floquet,
from_rest, see numerics/stability.py). --map writes stability_map.csv and
stability_map.png (three panels: averaging, Floquet, from rest; crosses where averaging's
verdict contradicts the full system's), with progress on stderr. A bad argument is one
line on stderr naming it and what is allowed, exit code 2.
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from skyhook_analysis.numerics.dde import DdeOptions
from skyhook_analysis.numerics.stability import (
    OUTCOMES,
    StabilityOptions,
    require_delay_model,
    stability_map,
    stability_point,
)
from skyhook_common.command_line import OneLineParser
from skyhook_common.errors import EXIT_BAD_PARAMETER, ParameterError, require_non_negative, require_positive
from skyhook_common.vehicle import QuarterCarParams
from skyhook_controller.compensation import CompensationConfig

PROG = 'skyhook-stability'


def build_parser() -> OneLineParser:
    parser = OneLineParser(prog=PROG, description=__doc__.split('\n\n')[0])
    parser.add_argument('--model', default='paper', help='delay model: paper, force or coefficient (default paper)')
    parser.add_argument('--tau-s', type=float, default=0.075, help='transport delay, s (>= 0; default 0.075)')
    parser.add_argument('--freq-hz', type=float, default=10.6, help='excitation frequency, Hz (> 0; default 10.6)')
    parser.add_argument('--road-amplitude-m', type=float, default=0.01, help='road amplitude b, m (> 0; default 0.01)')
    parser.add_argument('--max-step-s', type=float, default=DdeOptions.max_step_s,
                        help='largest step h of the delayed numerics, s (default 1e-3; Floquet also at h/2)')
    parser.add_argument('--from-rest-duration-s', type=float, default=StabilityOptions.from_rest_duration_s,
                        help='longest simulation from rest, s (default 300)')
    parser.add_argument('--compensation', default='none',
                        help="the controller's delay compensation: none, predictor (model force) or phase_lead")
    parser.add_argument('--compensation-road', default='zero', help="the predictor's road: zero or held")
    parser.add_argument('--phase-lead-pole-ratio', type=float, default=0.1, help="the phase lead's g, in (0, 1]")
    parser.add_argument('--json', action='store_true', help='one point: print one JSON object')
    parser.add_argument('--map', action='store_true', help='a (tau, f) map instead of one point')
    parser.add_argument('--tau-s-range', nargs=3, metavar=('START', 'STOP', 'N'), default=['0', '0.2', '9'],
                        help='--map: N delays from START to STOP, s (default 0 0.2 9)')
    parser.add_argument('--freq-hz-range', nargs=3, metavar=('START', 'STOP', 'N'), default=['1', '20', '12'],
                        help='--map: N frequencies from START to STOP, Hz (default 1 20 12)')
    parser.add_argument('--out', default='out/stability', help='--map: output folder (default out/stability)')
    return parser


def _grid(name, text, lower_ok):
    """N values from START to STOP (inclusive); lower_ok: START may be 0."""
    start_text, stop_text, n_text = text
    try:
        start, stop = float(start_text), float(stop_text)
    except ValueError:
        raise ParameterError(name, ' '.join(text), 'START and STOP must be numbers') from None
    try:
        n = int(n_text)
    except ValueError:
        raise ParameterError(name, ' '.join(text), 'N must be a whole number >= 1') from None
    check = require_non_negative if lower_ok else require_positive
    check(name, start)
    check(name, stop)
    if n < 1 or stop < start or (n > 1 and stop == start):
        raise ParameterError(name, ' '.join(text), 'must be START <= STOP and N >= 1 (START < STOP when N > 1)')
    return np.linspace(start, stop, n)


def _options(args) -> StabilityOptions:
    dde = DdeOptions(max_step_s=require_positive('max_step_s', args.max_step_s))
    return StabilityOptions(dde=dde, from_rest_duration_s=args.from_rest_duration_s)


def _compensation(args) -> CompensationConfig | None:
    """The compensation the arguments ask for (None: none), checked as the controller checks it."""
    config = CompensationConfig(kind=args.compensation, road=args.compensation_road,
                                lead_pole_ratio=args.phase_lead_pole_ratio)
    return config if config.enabled else None


def _fmt(x, spec='.4g'):
    return 'n/a' if x is None else format(x, spec)


def _table(v) -> str:
    a, f, r = v['averaging'], v['floquet'], v['from_rest']
    lines = [
        f"{v['model']} model, tau = {v['tau_s']:g} s, f = {v['freq_hz']:g} Hz, b = {v['road_amplitude_m']:g} m"
        + (f", compensation {v['compensation']}" if 'compensation' in v else ''),
        f"  averaging   largest real part {_fmt(a['max_real_eig_per_s'])} 1/s: "
        f"{'stable' if a['stable'] else 'unstable'}{'' if a['converged'] else ' (not converged)'}",
        f"  Floquet     max |mu| {_fmt(f['max_modulus'])} at h, {_fmt(f['max_modulus_half_step'])} at h/2: "
        + ('no periodic orbit found' if f['orbit'] == 'none' else
           f"{'stable' if f['stable'] else 'unstable'} orbit (of the {f['orbit']} start)"
           f"{'' if f['converged'] else ', NOT converged in the step'}"),
        f"  from rest   {r['outcome']}, first-harmonic transmissibility {_fmt(r['transmissibility_h1'])}",
    ]
    if v['averaging_wrong']:
        lines.append('  averaging is wrong here')
    if not v['consistent']:
        lines.append('  INCONSISTENT: the rest start settles onto an orbit Floquet calls unstable')
    return '\n'.join(lines)


def _progress(start):
    def report(done, total, tau_s):
        print(f'{PROG}: tau {done}/{total} ({tau_s:g} s) done, {time.perf_counter() - start:.1f} s',
              file=sys.stderr, flush=True)
    return report


def plot_map(params, verdicts, path):
    """The three-panel map (averaging, Floquet, from rest) of (n_tau, n_freq) verdicts, as a PNG."""
    from skyhook_analysis.report import plots
    plt = plots.plt
    taus_ms = verdicts.tau_s[:, 0] * 1e3
    freqs = verdicts.freq_hz[0]
    fig, axes = plt.subplots(1, 3, figsize=(16, 5), sharey=True)
    avg = verdicts.averaging_max_real_eig_per_s.T
    lim = float(np.nanpercentile(np.abs(avg), 90)) if np.any(np.isfinite(avg)) else 1.0
    mesh = axes[0].pcolormesh(taus_ms, freqs, avg, cmap='RdBu_r', vmin=-lim, vmax=lim, shading='auto')
    fig.colorbar(mesh, ax=axes[0], extend='both', label='largest real part (1/s)')
    axes[0].set_title('averaging (paper Figs. 5, 6)')
    expo = (np.log(verdicts.floquet_max_modulus) * verdicts.freq_hz).T
    lim = float(np.nanpercentile(np.abs(expo), 90)) if np.any(np.isfinite(expo)) else 1.0
    mesh = axes[1].pcolormesh(taus_ms, freqs, np.ma.masked_invalid(expo), cmap='RdBu_r', vmin=-lim, vmax=lim,
                              shading='auto')
    fig.colorbar(mesh, ax=axes[1], extend='both', label='Floquet exponent ln(max |mu|) f (1/s)')
    axes[1].set_title('Floquet: local stability of the orbit (grey: no orbit)')
    axes[1].set_facecolor('0.8')
    loose = ~verdicts.floquet_converged & verdicts.orbit_found
    if np.any(loose):
        axes[1].plot(verdicts.tau_s[loose] * 1e3, verdicts.freq_hz[loose], 'o', mfc='none', color='k',
                     label='not converged (h vs h/2)')
    codes = np.vectorize(OUTCOMES.index)(verdicts.from_rest_outcome).T.astype(float)
    cmap = plt.get_cmap('viridis', len(OUTCOMES))
    mesh = axes[2].pcolormesh(taus_ms, freqs, codes, cmap=cmap, vmin=-0.5, vmax=len(OUTCOMES) - 0.5, shading='auto')
    bar = fig.colorbar(mesh, ax=axes[2], ticks=range(len(OUTCOMES)))
    bar.ax.set_yticklabels(OUTCOMES)
    axes[2].set_title('from rest (simulation)')
    wrong = verdicts.averaging_wrong
    for ax in axes:
        if np.any(wrong):
            ax.plot(verdicts.tau_s[wrong] * 1e3, verdicts.freq_hz[wrong], 'x', color='m', ms=8, mew=2,
                    label='averaging wrong')
        ax.set_xlabel('tau (ms)')
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8, loc='upper right')
    axes[0].set_ylabel('excitation frequency (Hz)')
    compensated = f', compensation {verdicts.compensation}' if verdicts.compensation != 'none' else ''
    fig.suptitle(f'Stability, delay model {verdicts.model}{compensated}, b = {verdicts.road_amplitude_m:g} m',
                 fontsize=10)
    fig.text(0.5, 0.01, plots.params_text(params), ha='center', fontsize=7, color='0.3')
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    plots.save(fig, path)


def _run_map(params, args, options):
    from skyhook_analysis.report.paper_figures import write_csv
    taus = _grid('tau_s_range', args.tau_s_range, lower_ok=True)
    freqs = _grid('freq_hz_range', args.freq_hz_range, lower_ok=False)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    compensation = _compensation(args)
    print(f'{PROG}: {taus.size} x {freqs.size} points, {args.model} model'
          + (f', compensation {compensation.describe()}' if compensation else ''), file=sys.stderr, flush=True)
    verdicts = stability_map(params, args.model, taus, freqs, args.road_amplitude_m, options,
                             progress=_progress(start), compensation=compensation)
    write_csv(out / 'stability_map.csv', verdicts.as_columns())
    plot_map(params, verdicts, out / 'stability_map.png')
    n_wrong = int(np.sum(verdicts.averaging_wrong))
    n_loose = int(np.sum(~verdicts.floquet_converged & verdicts.orbit_found))
    n_bad = int(np.sum(~verdicts.consistent))
    print(f'{PROG}: wrote stability_map.csv and stability_map.png to {out} '
          f'({taus.size * freqs.size} points, averaging wrong at {n_wrong}, Floquet not converged at {n_loose}, '
          f'inconsistent at {n_bad}; {time.perf_counter() - start:.1f} s)')


def main(argv=None) -> int:
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    args = build_parser().parse_or_report(argv)
    if args is None:
        return EXIT_BAD_PARAMETER
    params = QuarterCarParams()
    try:
        require_delay_model('model', args.model)
        require_non_negative('tau_s', args.tau_s)
        require_positive('freq_hz', args.freq_hz)
        require_positive('road_amplitude_m', args.road_amplitude_m)
        options = _options(args)
        if args.map:
            _run_map(params, args, options)
            return 0
        verdict = stability_point(params, args.model, args.tau_s, args.freq_hz, args.road_amplitude_m, options,
                                  compensation=_compensation(args))
    except ParameterError as err:
        print(f'{PROG}: error: {err}', file=sys.stderr)
        return EXIT_BAD_PARAMETER
    if args.json:
        print(json.dumps(verdict))
    else:
        print(_table(verdict))
        for m in verdict['messages']:
            print(f'  note: {m}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
