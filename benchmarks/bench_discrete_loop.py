"""Benchmark: the compiled discretized loop against the replica, and the control-rate study's cost.

Both run the main job's configuration (config/paper.yaml: paper model, tau = 0.01 s,
h = 1 ms, its stepped-sine road). Rounds interleave the replica (the live plant's and
controller's Python code) and the compiled loop on the same stretch of road, so the
ratio is measured against a baseline of the same moment; then the whole road at h, h/2,
h/4 and h/10, which is what the report's control-rate study runs.
Run: bash scripts/setup.sh && source scripts/env.sh && python benchmarks/bench_discrete_loop.py
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time

from skyhook_analysis.numerics.discrete_loop import simulate_compiled
from skyhook_analysis.numerics.replica import setup_from_parameters
from skyhook_bringup.rig_plan import default_config_path, load_parameters
from skyhook_plant.road import profile_from_parameters


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--sim-s', type=float, default=20.0, help='sim seconds of each replica/compiled round')
    parser.add_argument('--repeats', type=int, default=3, help='interleaved rounds')
    parser.add_argument('--divisors', type=int, nargs='+', default=[1, 2, 4, 10], help='the study\'s h / d')
    args = parser.parse_args()
    params = load_parameters(default_config_path())
    setup = setup_from_parameters({**params['plant'], **params['controller']})
    profile = profile_from_parameters(params['road'])
    print(f'machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, '
          f'Python {platform.python_version()}; road {profile.duration_s:g} s, h = {setup.plant.period_s:g} s')
    simulate_compiled(setup, profile, 1.0, [(0.0, 1.0)])          # compile or load from the cache
    steps = round(args.sim_s / setup.plant.period_s)
    ratios, replica_us, compiled_us = [], [], []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        setup.simulate(profile, args.sim_s)
        t1 = time.perf_counter()
        simulate_compiled(setup, profile, args.sim_s, [(0.0, args.sim_s)])
        t2 = time.perf_counter()
        replica_us.append(1e6 * (t1 - t0) / steps)
        compiled_us.append(1e6 * (t2 - t1) / steps)
        ratios.append((t1 - t0) / (t2 - t1))
    print(f'per step, replica: {statistics.median(replica_us):.1f} us; compiled: '
          f'{1e3 * statistics.median(compiled_us):.0f} ns; replica / compiled per round: '
          + ' / '.join(f'{r:.0f}x' for r in ratios))
    total = 0.0
    for d in args.divisors:
        t0 = time.perf_counter()
        simulate_compiled(setup, profile, profile.duration_s, [(profile.duration_s - 10.0, profile.duration_s)],
                          period_divisor=d)
        elapsed = time.perf_counter() - t0
        total += elapsed
        print(f'whole road at h/{d}: {round(profile.duration_s / setup.plant.period_s) * d:,} steps in '
              f'{elapsed:.2f} s')
    print(f'control-rate study, all divisors: {total:.2f} s')


if __name__ == '__main__':
    main()
