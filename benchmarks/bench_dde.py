#!/usr/bin/env python3
"""Benchmark of the offline delayed numerics against JiTCDDE, side by side, in one run.

The paper's protocol (300 s per frequency, maximum of x2 over the last 100 s) over 200
frequencies (0.5-20 Hz) with skyhook_analysis.numerics.dde.simulate_dde_batch, then JiTCDDE
(pinned in requirements-bench.txt, installed into .venv by this script) on a subset of
frequencies with the on-off switch smoothed by a steep tanh, as its documentation
recommends for discontinuities. Prints wall times and the agreement of the two.

Usage: python benchmarks/bench_dde.py [--model paper] [--tau-s 0.01] [--n-freqs 200]
       [--jit-freqs 1.24,3,8,11,16] [--no-jitcdde]
Run after `source scripts/env.sh`.
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
ROOT = Path(__file__).resolve().parent.parent


def ensure_jitcdde() -> str | None:
    """Install the pinned benchmark requirements into this venv; None if it worked."""
    try:
        import jitcdde  # noqa: F401
        return None
    except ImportError:
        pass
    cmd = [sys.executable, '-m', 'pip', 'install', '--quiet', '--disable-pip-version-check',
           '-r', str(ROOT / 'requirements-bench.txt'), '-c', str(ROOT / 'constraints.txt')]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        return f'pip install of requirements-bench.txt failed: {proc.stderr.strip().splitlines()[-1:]}'
    try:
        import jitcdde  # noqa: F401
    except ImportError as err:
        return f'jitcdde does not import after install: {err}'
    return None


def jitcdde_run(params, model, tau_s, freqs_hz, b, duration_s, measure_s, sharpness):
    """The same system in JiTCDDE (smoothed switch); returns (max, first harmonic, wall per freq, compile s)."""
    import symengine
    from jitcdde import jitcdde, t, y

    from skyhook_plant.quarter_car import accelerations

    omega = symengine.Symbol('omega')
    eps = symengine.Symbol('eps')
    x1, v1, x2, v2 = y(0), y(1), y(2), y(3)
    v1d, v2d = y(1, t - tau_s), y(3, t - tau_s)
    vr, vrd = v2 - v1, v2d - v1d
    if model == 'paper':
        s, force_vel = v2 * vr, vrd
    elif model == 'force':
        s, force_vel = v2d * vrd, vrd
    else:
        s, force_vel = v2d * vrd, vr
    mid, half = 0.5 * (params.c_max + params.c_min), 0.5 * (params.c_max - params.c_min)
    coeff = mid + half * symengine.tanh(s / eps)
    x_in = b * symengine.cos(omega * t)
    v_in = -b * omega * symengine.sin(omega * t)
    a1, a2 = accelerations(params, x1, v1, x2, v2, x_in, v_in, coeff * force_vel)
    start = time.perf_counter()
    dde = jitcdde([v1, a1, v2, a2], control_pars=[omega, eps], max_delay=tau_s, verbose=False)
    dde.compile_C(simplify=False, do_cse=False, verbose=False)
    compile_s = time.perf_counter() - start
    out_max, out_h1, walls = [], [], []
    for f in freqs_hz:
        w = 2 * math.pi * f
        start = time.perf_counter()
        dde.purge_past()
        dde.constant_past([0.0, 0.0, 0.0, 0.0], time=0.0)
        # The switching variable's scale is (b w)^2: a steep tanh relative to it.
        dde.set_parameters(w, (b * w) ** 2 / sharpness)
        dde.set_integration_parameters(atol=1e-12, rtol=1e-8, max_step=1e-3)
        dde.adjust_diff()
        t_start = duration_s - measure_s
        dt = 1.0 / (f * 200)
        n_periods = int(round(measure_s * f))
        t_start = duration_s - n_periods / f
        times = t_start + dt * np.arange(n_periods * 200)
        x2s = np.array([dde.integrate(tt)[2] for tt in times])
        walls.append(time.perf_counter() - start)
        out_max.append(x2s.max() / b)
        ph = w * times
        out_h1.append(2 * math.hypot(np.mean(x2s * np.cos(ph)), np.mean(x2s * np.sin(ph))) / b)
    return np.array(out_max), np.array(out_h1), np.array(walls), compile_s


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--model', default='paper', choices=('paper', 'force', 'coefficient'))
    parser.add_argument('--tau-s', type=float, default=0.01)
    parser.add_argument('--n-freqs', type=int, default=200)
    parser.add_argument('--jit-freqs', default='1.24,3,8,11,16')
    parser.add_argument('--jit-duration-s', type=float, default=300.0)
    parser.add_argument('--sharpness', type=float, default=1e4,
                        help='tanh steepness: (b w)^2 / eps (default 1e4)')
    parser.add_argument('--no-jitcdde', action='store_true')
    args = parser.parse_args(argv)

    from skyhook_analysis.numerics.dde import DdeOptions, simulate_dde_batch
    from skyhook_analysis.numerics.models import DamperLaw
    from skyhook_common.vehicle import QuarterCarParams

    params = QuarterCarParams()
    law = DamperLaw(args.model, args.tau_s)
    b = 0.01
    opts = DdeOptions()  # paper protocol: 300 s, last 100 s measured, h <= 1 ms, M >= 64
    freqs = np.linspace(0.5, 20.0, args.n_freqs)
    print(f'machine: {os.cpu_count()} cores; model {law.label()}; b = {b} m')

    start = time.perf_counter()
    simulate_dde_batch(params, law, [2.0, 5.0], b, DdeOptions(duration_s=2.0, measure_s=1.0))
    warm = time.perf_counter() - start
    coarse_opts = DdeOptions(max_step_s=2.5e-3, min_steps_per_period=32)
    wall = None
    for label, o in (('default h <= 1 ms, M >= 64', opts), ('coarse h <= 2.5 ms, M >= 32', coarse_opts)):
        start = time.perf_counter()
        res = simulate_dde_batch(params, law, freqs, b, o)
        elapsed = time.perf_counter() - start
        wall = elapsed if wall is None else wall
        steps = float(np.sum(res.periods_run * res.steps_per_period))
        print(f'skyhook_analysis.numerics.dde ({label}): {freqs.size} frequencies x {o.duration_s:g} s, '
              f'wall {elapsed:.2f} s (first call incl. compile/cache load {warm:.2f} s), '
              f'{steps / 1e6:.1f} M steps, {res.wall_s / steps * 1e9:.0f} ns/step/frequency (wall), '
              f'{np.sum(res.periodic)}/{freqs.size} periodic')
        if o is opts:
            default_res = res
        else:
            dev = np.abs(res.transmissibility_max_raw / default_res.transmissibility_max_raw - 1)
            dev1 = np.abs(res.transmissibility_h1_raw / default_res.transmissibility_h1_raw - 1)
            print(f'  coarse vs default over the 200 frequencies: max {dev.max():.1e} (max measure), '
                  f'{dev1.max():.1e} (first harmonic)')

    jit_freqs = np.array([float(s) for s in args.jit_freqs.split(',') if s.strip()])
    if args.no_jitcdde or jit_freqs.size == 0:
        return 0
    problem = ensure_jitcdde()
    if problem:
        print(f'JiTCDDE: not run ({problem}); figures above are ours only')
        return 0
    ours = simulate_dde_batch(params, law, jit_freqs, b, opts)
    ours_fine = simulate_dde_batch(params, law, jit_freqs, b,
                                   DdeOptions(max_step_s=2.5e-4, min_steps_per_period=256))
    try:
        jmax, jh1, jwall, jcompile = jitcdde_run(params, args.model, args.tau_s, jit_freqs, b,
                                                 args.jit_duration_s, min(100.0, args.jit_duration_s / 3),
                                                 args.sharpness)
    except Exception as err:  # a build failure of the generated C code, e.g.
        print(f'JiTCDDE: could not be built or run here ({type(err).__name__}: {err}); '
              f'figures above are ours only')
        return 0
    print(f'JiTCDDE {"(" + str(args.jit_duration_s) + " s runs)"}: compile {jcompile:.1f} s, '
          f'wall {jwall.sum():.1f} s for {jit_freqs.size} frequencies '
          f'({jwall.mean():.1f} s per frequency; ours: {wall / freqs.size * 1e3:.1f} ms per frequency '
          f'in the batch)')
    print(f'{"f (Hz)":>7} {"ours max":>10} {"ours h/4":>10} {"JiTCDDE max":>12} {"rel diff":>9} '
          f'{"ours h1":>10} {"JiT h1":>10} {"rel diff":>9} {"JiT s":>7}')
    for i, f in enumerate(jit_freqs):
        print(f'{f:7.2f} {ours.transmissibility_max_raw[i]:10.6f} {ours_fine.transmissibility_max_raw[i]:10.6f} '
              f'{jmax[i]:12.6f} {jmax[i] / ours_fine.transmissibility_max_raw[i] - 1:9.1e} '
              f'{ours.transmissibility_h1_raw[i]:10.6f} {jh1[i]:10.6f} '
              f'{jh1[i] / ours_fine.transmissibility_h1_raw[i] - 1:9.1e} {jwall[i]:7.1f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
