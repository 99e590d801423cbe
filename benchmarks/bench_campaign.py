#!/usr/bin/env python3
"""Benchmark of the campaign runner: points per second with 1 and 2 Dask workers.

Two grids, each run into a fresh folder on a LocalCluster (127.0.0.1) of 1 and then 2
single-threaded worker processes, and in this process without Dask (numba's threads
then share the batch) for reference:

- DDE grid: the paper's protocol (300 s, last 100 s measured), paper model, 2 delays x
  --dde-freqs frequencies (0.5-20 Hz), chunks of 10 frequencies;
- Floquet grid: the stability verdicts (averaging, Floquet at h and h/2, from rest over
  --from-rest-s), paper model, 5 delays (0-200 ms) x 8 frequencies, chunks of 2.

Rounds of 1 worker, 2 workers and this process are interleaved (--repeats), each into a
fresh folder; the medians and each round's 2 / 1 ratio are printed (a shared machine's
speed drifts: compare within a round). The clusters' start-up and the workers' warm-up
(imports, numba cache load: one tiny point each) are timed apart. Also checks that the
tables of all three are the same, bit for bit.

Usage: python benchmarks/bench_campaign.py [--dde-freqs 200] [--from-rest-s 300] [--repeats 3]
Run after `source scripts/env.sh`.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')


def grids(args) -> dict:
    return {
        'DDE (paper protocol, 300 s)': {
            'axes': {'delay_model': ['paper'], 'tau_s': [0.01, 0.05],
                     'freq_hz': {'start': 0.5, 'stop': 20.0, 'num': args.dde_freqs}},
            'compute': ['dde_paper'], 'settings': {'chunk_points': 10}},
        'Floquet (stability verdicts)': {
            'axes': {'delay_model': ['paper'], 'tau_s': [0.0, 0.05, 0.1, 0.15, 0.2],
                     'freq_hz': [2.0, 4.0, 6.0, 8.0, 10.0, 12.0, 14.0, 16.0]},
            'compute': ['stability'], 'settings': {'chunk_points': 2, 'from_rest_duration_s': args.from_rest_s}},
    }


def warm_up() -> None:
    """One tiny stability and DDE point in this process: imports and numba's cache loaded."""
    from skyhook_campaign import parse_campaign
    from skyhook_campaign.points import evaluate_chunk
    from skyhook_campaign.runner import _job
    campaign = parse_campaign({'axes': {'tau_s': [0.01], 'freq_hz': [5.0]}, 'compute': ['stability', 'dde_paper'],
                               'settings': {'from_rest_duration_s': 1.0, 'paper_duration_s': 1.0,
                                            'paper_measure_s': 0.5}})
    evaluate_chunk(_job(campaign), campaign.chunks()[0], numba_threads=1)


def same_bits(a: pa.Table, b: pa.Table) -> bool:
    for name in a.column_names:
        x, y = a.column(name), b.column(name)
        if pa.types.is_floating(x.type):
            if not np.array_equal(np.asarray(x.fill_null(0.0).to_numpy()).view(np.int64),
                                  np.asarray(y.fill_null(0.0).to_numpy()).view(np.int64)):
                return False
        elif x.to_pylist() != y.to_pylist():
            return False
    return True


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--dde-freqs', type=int, default=200, help='frequencies of the DDE grid (default 200)')
    parser.add_argument('--from-rest-s', type=float, default=300.0,
                        help='Floquet grid: longest simulation from rest, s (default 300)')
    parser.add_argument('--repeats', type=int, default=3, help='interleaved rounds of 1 and 2 workers (default 3)')
    args = parser.parse_args(argv)

    from distributed import Client

    from skyhook_campaign import local_cluster, parse_campaign, run_campaign

    loads = [os.getloadavg()[0]]
    clients, extra = {}, {}
    for workers in (1, 2):
        t0 = time.perf_counter()
        cluster = local_cluster(workers)
        clients[workers] = Client(cluster)
        extra[f'startup_{workers}'] = time.perf_counter() - t0
        t0 = time.perf_counter()
        clients[workers].run(warm_up)
        extra[f'warm_{workers}'] = time.perf_counter() - t0
    warm_up()
    rows = []
    try:
        with tempfile.TemporaryDirectory() as tmp:
            for label, data in grids(args).items():
                campaign = parse_campaign(data)
                n = len(campaign.points())
                rates = {1: [], 2: [], 0: []}
                same = True
                for r in range(args.repeats):
                    tables = {}
                    for workers in (1, 2, 0):
                        out = Path(tmp) / f'{label[:3]}-{workers}-{r}'
                        summary = run_campaign(campaign, out, client=clients.get(workers))
                        rates[workers].append(summary.points_per_s)
                        tables[workers] = pq.read_table(out / 'results.parquet')
                    same = same and same_bits(tables[1], tables[2]) and same_bits(tables[1], tables[0])
                    loads.append(os.getloadavg()[0])
                    print(f'{label}, round {r + 1}: 1 worker {rates[1][-1]:.2f}, 2 workers {rates[2][-1]:.2f} '
                          f'({rates[2][-1] / rates[1][-1]:.2f}x), this process {rates[0][-1]:.2f} points/s; '
                          f'load average {loads[-1]:.1f}', flush=True)
                rows.append({'label': label, 'points': n, 'chunks': len(campaign.chunks()), 'rates': rates,
                             'same': same})
    finally:
        for client in clients.values():
            cluster = client.cluster
            client.close()
            cluster.close()
    print()
    print('| grid | points (chunks) | 1 worker | 2 workers | 2 / 1 (per round) | this process, no Dask | same table |')
    print('|---|---|---|---|---|---|---|')
    for r in rows:
        rates = r['rates']
        ratios = ' / '.join(f'{b / a:.2f}' for a, b in zip(rates[1], rates[2]))
        print(f"| {r['label']} | {r['points']} ({r['chunks']}) | {np.median(rates[1]):.2f} points/s | "
              f"{np.median(rates[2]):.2f} points/s | {ratios} | {np.median(rates[0]):.2f} points/s | "
              f"{'yes' if r['same'] else 'NO'} |")
    print(f"\nmedians of {args.repeats} rounds; LocalCluster start-up {extra['startup_1']:.1f} s (1 worker), "
          f"{extra['startup_2']:.1f} s (2); workers' warm-up {extra['warm_1']:.1f} s / {extra['warm_2']:.1f} s; "
          f'load average {min(loads):.1f}-{max(loads):.1f}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
