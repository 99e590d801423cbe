"""Delay compensation in continuous time: the Floquet stability limit along tau of each variant.

The variants of benchmarks/compensation_grid.py's default models (the command delay model `force` without
compensation, with the state predictor, road `zero` and `held`, and with the phase lead
g = 0.1; the paper model without and with the phase lead) on the paper's car at a road
amplitude of 1 cm, in the DDE numerics (numerics/stability.stability_row: the Floquet
multipliers of the delayed system's periodic response and the response from rest, at
the body band and the wheel-hop band of compensation_grid). Along tau, the delays
LIMIT_TAUS_S are scanned up to the first at which, at some frequency of either band, a
Floquet multiplier is outside the unit circle or no periodic orbit is found; that delay
is then bisected LIMIT_BISECTIONS times against the last one with every orbit stable.
Also listed: the first evaluated delay at which a response from rest grows
(`growing`: beyond 1e3 b within --rest-s), against the replica's from-rest limits of
compensation_grid.py --limits (sampled at the control period, 15 s dwells).

Run: source scripts/env.sh && python benchmarks/dde_stability_limits.py [--workers 2] [--rest-s 30]
     [--half-step] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing
import os
import platform
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np
from compensation_grid import (
    AMPLITUDE_M,
    BODY_FREQS_HZ,
    DEFAULT_MODELS,
    LIMIT_BISECTIONS,
    LIMIT_TAUS_S,
    VARIANTS,
    WHEEL_FREQS_HZ,
)

FREQS_HZ = BODY_FREQS_HZ + WHEEL_FREQS_HZ


def _law(variant, tau_s):
    from skyhook_analysis.numerics.models import DamperLaw
    from skyhook_controller.compensation import CompensationConfig

    _, model, values = variant
    return DamperLaw(model, tau_s, compensation=CompensationConfig.from_parameters(values) if values else None)


def evaluate(variant, tau_s, rest_s, half_step) -> dict:
    """The verdicts at one delay over both bands: the worst orbit, and whether a rest start grows."""
    from skyhook_analysis.numerics.stability import StabilityOptions, stability_row
    from skyhook_common.vehicle import QuarterCarParams

    options = StabilityOptions(from_rest_duration_s=rest_s, half_step=half_step)
    freqs = np.asarray(FREQS_HZ)
    row, _ = stability_row(QuarterCarParams(), _law(variant, tau_s), freqs, AMPLITUDE_M, options)
    mod = np.where(np.isfinite(row['floquet_max_modulus']), row['floquet_max_modulus'], np.inf)
    worst = int(np.argmax(mod))
    growing = [float(f) for f, o in zip(freqs, row['from_rest_outcome']) if o == 'growing']
    return {'tau_s': tau_s, 'stable': bool(np.all(mod < 1.0)), 'worst_freq_hz': float(freqs[worst]),
            'worst_modulus': float(mod[worst]), 'unconverged': int(np.sum(~row['floquet_converged'])) if half_step
            else None, 'growing_freqs_hz': growing}


def stability_limit(job) -> dict:
    """Along tau: the last delay with every orbit stable and the first without (bisected)."""
    variant, rest_s, half_step = job
    import numba
    numba.set_num_threads(1)
    t0 = time.perf_counter()
    seen = []
    stable, unstable = 0.0, None
    for tau in LIMIT_TAUS_S:
        seen.append(evaluate(variant, tau, rest_s, half_step))
        if not seen[-1]['stable']:
            unstable = tau
            break
        stable = tau
    if unstable is not None:
        for _ in range(LIMIT_BISECTIONS):
            tau = round(0.5 * (stable + unstable), 4)
            seen.append(evaluate(variant, tau, rest_s, half_step))
            if seen[-1]['stable']:
                stable = tau
            else:
                unstable = tau
    first_lost = next((s for s in sorted(seen, key=lambda s: s['tau_s']) if not s['stable']), None)
    growing = sorted((s for s in seen if s['growing_freqs_hz']), key=lambda s: s['tau_s'])
    return {'model': variant[1], 'compensation': variant[0], 'stable_up_to_s': stable, 'unstable_from_s': unstable,
            'unstable_at': first_lost, 'first_growing_from_rest': growing[0] if growing else None,
            'evaluated': seen, 'wall_s': time.perf_counter() - t0}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--workers', type=int, default=os.cpu_count() or 1, help='processes (one variant each)')
    parser.add_argument('--rest-s', type=float, default=30.0, help='longest simulation from rest, s')
    parser.add_argument('--half-step', action='store_true', help='also the multipliers at h/2 (convergence)')
    parser.add_argument('--json', help='write every evaluated delay to this file')
    args = parser.parse_args()
    print(f'machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, '
          f'Python {platform.python_version()}')
    from skyhook_analysis.numerics.dde import precompile
    precompile()
    t0 = time.perf_counter()
    jobs = [(v, args.rest_s, args.half_step) for v in VARIANTS if v[1] in DEFAULT_MODELS]
    # Spawned workers: forking after numba's OpenMP threads have run is unsafe.
    with ProcessPoolExecutor(max_workers=args.workers, mp_context=multiprocessing.get_context('spawn')) as pool:
        rows = list(pool.map(stability_limit, jobs))
    print('\n| model | compensation | every orbit stable up to | unstable from (Hz, max abs mu) '
          '| a rest start grows from (Hz) |\n|---|---|---|---|---|')
    last = 1e3 * LIMIT_TAUS_S[-1]
    for row in rows:
        at = row['unstable_at']
        lost = (f"{1e3 * at['tau_s']:g} ms ({at['worst_freq_hz']:g}, "
                f"{'no orbit' if math.isinf(at['worst_modulus']) else format(at['worst_modulus'], '.3f')})"
                if at else f'beyond {last:g} ms')
        grow = row['first_growing_from_rest']
        grows = (f"{1e3 * grow['tau_s']:g} ms ({', '.join(f'{f:g}' for f in grow['growing_freqs_hz'][:3])})"
                 if grow else f'not up to {1e3 * max(s["tau_s"] for s in row["evaluated"]):g} ms')
        print(f"| {row['model']} | {row['compensation']} | {1e3 * row['stable_up_to_s']:g} ms | {lost} | {grows} |")
    print(f'(limits computed in {time.perf_counter() - t0:.0f} s with {args.workers} workers; per variant: '
          + ', '.join(f"{r['wall_s']:.0f} s" for r in rows) + ')')
    if args.json:
        with open(args.json, 'w', encoding='utf-8') as out:
            json.dump(rows, out, indent=1)


if __name__ == '__main__':
    main()
