"""Benchmark: the plant's lockstep step rate and its realtime period jitter, normal and real-time.

Starts the road and plant nodes (passive damper, no controller) as processes on a
private ROS domain and prints the figures from the plant's run summary, and the lateness
of a bare Python loop sleeping to 1 ms deadlines (the machine's floor): once at normal
scheduling and once with the plant, the road and the bare loop at SCHED_FIFO, in the
same run; `--load N` keeps N CPU-bound processes busy beside it.
Run: bash scripts/setup.sh && source scripts/env.sh && python benchmarks/bench_plant.py [--load 2]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_loop import machine, use_private_domain  # noqa: E402
from cpu_load import CpuLoad  # noqa: E402

from skyhook_bringup.node_processes import NodeProcess, wait_all  # noqa: E402
from skyhook_common.realtime import RealtimeRequest, apply_realtime, rt_throttling  # noqa: E402
from skyhook_plant.plant_loop import SPIN_S  # noqa: E402


def run_plant(work: Path, tag: str, sim_s: float, plant_params: dict) -> dict:
    summary = work / f'{tag}.json'
    road = NodeProcess('skyhook_plant', 'road_node', work / f'{tag}-road.log', {
        'profile': 'harmonic', 'harmonic.freq_hz': 1.3, 'harmonic.duration_s': sim_s + 1.0,
        'rt_priority': plant_params.get('rt_priority', 0)})
    plant = NodeProcess('skyhook_plant', 'plant_node', work / f'{tag}-plant.log', {
        'damper_mode': 'passive', 'duration_s': sim_s, 'summary_file': str(summary), **plant_params})
    if not wait_all([plant], timeout_s=sim_s * 10 + 60):
        raise SystemExit(f'{tag}: plant did not finish; log: {plant.log_path}')
    plant.stop()
    road.stop()
    return json.loads(summary.read_text())


def bare_sleep_jitter(steps: int = 10_000, period_s: float = 0.001, spin_s: float = SPIN_S):
    """The machine's own floor: a plain Python loop sleeping to 1 ms deadlines (as the plant does)."""
    import time
    late = []
    start = time.monotonic() + 0.01
    for k in range(steps):
        deadline = start + k * period_s
        remaining = deadline - time.monotonic()
        if remaining > spin_s:
            time.sleep(remaining - spin_s)
        while (now := time.monotonic()) < deadline:
            pass
        late.append(now - deadline)
    late.sort()
    return late[steps // 2], late[steps * 99 // 100], late[-1], sum(1 for x in late if x > period_s)


def bare_sleep_jitter_at(priority: int):
    """bare_sleep_jitter in this thread at SCHED_FIFO `priority` (no spinning, as the plant), then back."""
    outcome = apply_realtime(RealtimeRequest(priority=priority, lock_memory=False))
    if outcome.warning:
        raise SystemExit(f'bare loop: {outcome.warning}')
    try:
        return bare_sleep_jitter(spin_s=0.0)
    finally:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))


def measure(work: Path, tag: str, sim_s: float, priority: int) -> dict:
    """Lockstep rate, realtime jitter and the bare loop's lateness, at `priority` (0: normal)."""
    rt = {'rt_priority': priority}
    lockstep = run_plant(work, f'{tag}-lockstep', sim_s, {'mode': 'lockstep', **rt})
    realtime = run_plant(work, f'{tag}-realtime', sim_s / 2, {'mode': 'realtime', 'rate_factor': 1.0, **rt})
    bare = bare_sleep_jitter_at(priority) if priority else bare_sleep_jitter()
    return {'lockstep': lockstep, 'realtime': realtime, 'bare': bare}


def _us(seconds: float) -> str:
    return f'{seconds * 1e6:,.0f} us'


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--sim-s', type=float, default=20.0, help='sim seconds per lockstep run (realtime: half)')
    parser.add_argument('--rt-priority', type=int, default=50, metavar='P',
                        help='also run everything with the plant and road at SCHED_FIFO P (0: normal only)')
    parser.add_argument('--load', type=int, default=0, metavar='N',
                        help='N CPU-bound processes beside the benchmark while it runs (default 0)')
    args = parser.parse_args()
    _domain_lock = use_private_domain()  # noqa: F841 - held while the benchmark runs
    print(f'machine: {machine()}; {CpuLoad(args.load).describe()}; kernel RT throttling {rt_throttling()}; '
          f'ROS_DOMAIN_ID {os.environ["ROS_DOMAIN_ID"]}')
    priorities = [0] + ([args.rt_priority] if args.rt_priority else [])
    with tempfile.TemporaryDirectory() as tmp, CpuLoad(args.load, max_s=30 * args.sim_s + 300):
        runs = {p: measure(Path(tmp), f'p{p}', args.sim_s, p) for p in priorities}
    names = ['normal scheduling' if p == 0 else f'SCHED_FIFO {p}' for p in priorities]
    print(f'\n| what | {" | ".join(names)} |\n|---|{"---|" * len(names)}')
    rows = {
        'bare 1 kHz sleep loop (10,000 wake-ups): lateness p50 / p99 / max, wake-ups > 1 period late':
            lambda r: f'{_us(r["bare"][0])} / {_us(r["bare"][1])} / {_us(r["bare"][2])}, {r["bare"][3]}',
        'plant realtime at 1 kHz: jitter p50 / p99 / max, overruns':
            lambda r: (f'{_us(r["realtime"]["jitter_p50_s"])} / {_us(r["realtime"]["jitter_p99_s"])} / '
                       f'{_us(r["realtime"]["jitter_max_s"])}, {r["realtime"]["overruns"]} of '
                       f'{r["realtime"]["steps"]:,}'),
        'plant lockstep (road + plant, passive, h = 1 ms): steps/s':
            lambda r: f'{r["lockstep"]["steps_per_s"]:,.0f}',
        'scheduling the plant reported': lambda r: r['lockstep'].get('scheduling', '?'),
    }
    for label, cell in rows.items():
        print(f'| {label} | {" | ".join(cell(runs[p]) for p in priorities)} |')


if __name__ == '__main__':
    main()
