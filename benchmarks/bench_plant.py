"""Benchmark: the plant's lockstep step rate and its realtime period jitter.

Starts the road and plant nodes (passive damper, no controller) as processes on a
private ROS domain and prints the figures from the plant's run summary.
Run: bash scripts/setup.sh && source scripts/env.sh && python benchmarks/bench_plant.py
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_loop import use_private_domain  # noqa: E402

from skyhook_bringup.node_processes import NodeProcess, wait_all  # noqa: E402


def run_plant(work: Path, tag: str, sim_s: float, plant_params: dict) -> dict:
    summary = work / f'{tag}.json'
    road = NodeProcess('skyhook_plant', 'road_node', work / f'{tag}-road.log', {
        'profile': 'harmonic', 'harmonic.freq_hz': 1.3, 'harmonic.duration_s': sim_s + 1.0})
    plant = NodeProcess('skyhook_plant', 'plant_node', work / f'{tag}-plant.log', {
        'damper_mode': 'passive', 'duration_s': sim_s, 'summary_file': str(summary), **plant_params})
    if not wait_all([plant], timeout_s=sim_s * 10 + 60):
        raise SystemExit(f'{tag}: plant did not finish; log: {plant.log_path}')
    plant.stop()
    road.stop()
    return json.loads(summary.read_text())


def bare_sleep_jitter(steps: int = 10_000, period_s: float = 0.001):
    """The machine's own floor: a plain Python loop sleeping to 1 ms deadlines (as the plant does)."""
    import time
    late = []
    start = time.monotonic() + 0.01
    for k in range(steps):
        deadline = start + k * period_s
        remaining = deadline - time.monotonic()
        if remaining > 0.0003:
            time.sleep(remaining - 0.0003)
        while (now := time.monotonic()) < deadline:
            pass
        late.append(now - deadline)
    late.sort()
    return late[steps // 2], late[steps * 99 // 100], late[-1], sum(1 for x in late if x > period_s)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--sim-s', type=float, default=20.0, help='sim seconds per run')
    args = parser.parse_args()
    _domain_lock = use_private_domain()  # noqa: F841 - held while the benchmark runs
    print(f'machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, '
          f'Python {platform.python_version()}, ROS_DOMAIN_ID {os.environ["ROS_DOMAIN_ID"]}')
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        lockstep = run_plant(work, 'lockstep', args.sim_s, {'mode': 'lockstep'})
        realtime = run_plant(work, 'realtime', args.sim_s / 2, {'mode': 'realtime', 'rate_factor': 1.0})
    print(f"lockstep (road + plant, passive, h = 1 ms, 2 RK4 sub-steps): {lockstep['steps_per_s']:.0f} steps/s "
          f"({lockstep['steps']} steps)")
    p50, p99, worst, over = bare_sleep_jitter()
    print(f"bare Python sleep loop at 1 kHz (the machine's floor): p50 {p50 * 1e6:.0f} us, p99 {p99 * 1e6:.0f} us, "
          f"max {worst * 1e6:.0f} us; {over} of 10000 wake-ups more than a period late")
    print(f"realtime at 1 kHz: jitter p50 {realtime['jitter_p50_s'] * 1e6:.0f} us, "
          f"p99 {realtime['jitter_p99_s'] * 1e6:.0f} us, max {realtime['jitter_max_s'] * 1e6:.0f} us; "
          f"overruns {realtime['overruns']} of {realtime['steps']} steps")


if __name__ == '__main__':
    main()
