#!/usr/bin/env python3
"""Benchmark of the full rig against the closed loop alone (lockstep steps/s).

In one run, on a private ROS domain, interleaved --repeats times (medians reported,
because other load on the machine changes between runs):
  1. the closed loop: road, plant (lockstep, 2 RK4 sub-steps, /clock and /plant/signals
     every step) and controller (on-off skyhook, tau = 0.01 s, the paper's delay model);
  2. the full rig: the same plus the recorder (every rig topic into a bag) and the
     analysis node (dwell detection, averaging predictions, ride metrics; no report).
Both run the same stepped-sine road; the plant's run summary gives its steps/s. Prints
both rates, their ratio (target: the full rig keeps >= 80 % of the loop's rate; as the
ratio of the medians and as the median of each interleaved pair's ratio, which cancels
the slow drifts of a shared machine) and what the recorder and the analysis counted.

    source scripts/env.sh && python scripts/bench_rig.py [--steps 20000] [--repeats 3]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_loop import machine, use_private_domain  # noqa: E402

FREQS_HZ = [1.3, 5.0, 11.0]


def run_rig(steps: int, logs: Path, full: bool) -> dict:
    """Run the loop (full: with recorder and analysis) for `steps` steps; the plant's summary plus counts."""
    from skyhook_analysis.node_processes import NodeProcess, wait_all

    summary = logs / 'plant_summary.json'
    duration_s = steps / 1000.0
    procs = []
    if full:
        ready = logs / 'recorder.ready'
        procs.append(NodeProcess('skyhook_analysis', 'recorder', logs / 'recorder.log',
                                 {'output': str(logs / 'bag'), 'use_sim_time': True, 'ready_file': str(ready)}))
        deadline = time.monotonic() + 60.0
        while not ready.exists():
            if time.monotonic() > deadline or procs[0].returncode is not None:
                raise RuntimeError('recorder did not get ready:\n' + procs[0].log_text()[-2000:])
            time.sleep(0.05)
        procs.append(NodeProcess('skyhook_analysis', 'analysis_node', logs / 'analysis.log',
                                 {'use_sim_time': True, 'report_dir': ''}))
    procs += [
        NodeProcess('skyhook_controller', 'controller_node', logs / 'controller.log',
                    {'law': 'skyhook_on_off', 'tau_s': 0.01, 'delay_applies_to': 'relative_velocity',
                     'use_sim_time': True}),
        NodeProcess('skyhook_plant', 'road_node', logs / 'road.log',
                    {'profile': 'stepped_sine', 'stepped_sine.freqs_hz': FREQS_HZ,
                     'stepped_sine.dwell_s': [duration_s / len(FREQS_HZ)], 'min_subscribers': 3 if full else 1}),
        NodeProcess('skyhook_plant', 'plant_node', logs / 'plant.log',
                    {'duration_s': duration_s, 'damper_mode': 'force', 'summary_file': str(summary),
                     'min_state_subscribers': 3 if full else 1}),
    ]
    plant = procs[-1]
    try:
        if not wait_all([plant], timeout_s=60.0 + steps / 100.0):
            raise RuntimeError('rig did not finish:\n' + plant.log_text()[-2000:])
        if full:
            procs[1].wait(60.0)        # the analysis finishes by itself once the plant has gone
    finally:
        codes = [p.stop() for p in reversed(procs)][::-1]
    if codes[-1] != 0 or not summary.exists():
        raise RuntimeError(f'plant exited with {codes[-1]}:\n' + plant.log_text()[-2000:])
    result = json.loads(summary.read_text())
    if full:
        recorder_log = procs[0].log_text()
        closed = [line for line in recorder_log.splitlines() if 'closed:' in line]
        result['recorder'] = closed[-1].split('closed:', 1)[1].strip()[:120] if closed else 'no close line'
        done = [line for line in procs[1].log_text().splitlines() if 'analysis done' in line]
        result['analysis'] = done[-1].split('analysis done', 1)[1].strip() if done else 'no done line'
    return result


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--steps', type=int, default=20000, help='lockstep steps per run (default 20000)')
    parser.add_argument('--repeats', type=int, default=3, help='interleaved loop/full-rig runs (default 3)')
    args = parser.parse_args()
    _domain_lock = use_private_domain()  # noqa: F841 - held while the benchmark runs
    print(f'machine: {machine()}; load average before: {os.getloadavg()[0]:.2f}')
    loops, fulls = [], []
    for repeat in range(args.repeats):      # interleaved: the machine's load changes between runs
        with tempfile.TemporaryDirectory(prefix='skyhook-bench-') as logs:
            loops.append(run_rig(args.steps, Path(logs), full=False)['steps_per_s'])
        with tempfile.TemporaryDirectory(prefix='skyhook-bench-') as logs:
            full = run_rig(args.steps, Path(logs), full=True)
            fulls.append(full['steps_per_s'])
        print(f'run {repeat + 1}: closed loop {loops[-1]:6.0f} steps/s, full rig {fulls[-1]:6.0f} steps/s, '
              f'ratio {fulls[-1] / loops[-1]:.0%}; recorder: {full["recorder"]}; analysis: {full["analysis"]}')
    loop, rig = statistics.median(loops), statistics.median(fulls)
    paired = statistics.median(f / l for f, l in zip(fulls, loops))
    print(f'median of {args.repeats}: closed loop {loop:.0f} steps/s, full rig {rig:.0f} steps/s, '
          f'full / loop {rig / loop:.0%}; median of the runs\' ratios {paired:.0%} (target >= 80 %)')
    print(f'load average after: {os.getloadavg()[0]:.2f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
