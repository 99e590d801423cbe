#!/usr/bin/env python3
"""Benchmark of a short run's wall time with the rig's Fast DDS profile against Fast DDS's stock periods.

The rig's profile (skyhook_common.dds_profile) shortens two periods of Fast DDS: the
participant announcement (3 s -> 0.5 s), after which a node started later learns of
those already running, and the reliable writer's heartbeat (3 s -> 0.1 s), after which
readers acknowledge, so a node exits once its readers have its last messages. This
script runs the launcher's short run (one 2 Hz dwell of --dwell-s, recorded, no offline
reference) --repeats times with each setting, interleaved. The stock setting is a
profile file of the user's with Fast DDS's default periods, which the nodes then leave
alone. It prints each round's wall times and their ratio, and the medians, with the
plant's lockstep rate.

    source scripts/env.sh && python benchmarks/bench_run_end.py [--repeats 5] [--dwell-s 2]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from datetime import date
from pathlib import Path

from skyhook_common import dds_profile

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_loop import machine, use_private_domain  # noqa: E402

STOCK, RIG = 'stock periods (3 s, 3 s)', "the rig's profile (0.5 s, 0.1 s)"


def _stock_profile(path: Path) -> Path:
    """The rig's profile file with Fast DDS's default periods (3 s) in place of its own."""
    namespace = 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'
    ET.register_namespace('', namespace)
    tree = ET.parse(dds_profile.PROFILE_FILE)
    periods = [*tree.iter(f'{{{namespace}}}leaseAnnouncement'), *tree.iter(f'{{{namespace}}}heartbeatPeriod')]
    assert len(periods) == 2, 'the profile file changed'
    for period in periods:
        period.find(f'{{{namespace}}}sec').text, period.find(f'{{{namespace}}}nanosec').text = '3', '0'
    tree.write(path, xml_declaration=True, encoding='UTF-8')
    return path


def _run(out: Path, dwell_s: float, profile: Path | None) -> dict:
    env = {name: value for name, value in os.environ.items() if name not in dds_profile.PROFILE_VARIABLES}
    if profile is not None:
        env['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(profile)
    started = time.monotonic()
    result = subprocess.run([sys.executable, '-m', 'skyhook_bringup.launcher', '--out', str(out), '--freqs-hz', '2.0',
                             '--dwell-s', str(dwell_s), '-p', 'analysis:offline_reference=false'],
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    wall_s = time.monotonic() - started
    if result.returncode != 0:
        raise SystemExit(f'the launcher exited {result.returncode}:\n{result.stderr[-2000:]}')
    summary = json.loads((out / 'logs' / 'plant-summary.json').read_text())
    return {'wall_s': wall_s, 'steps_per_s': summary['steps_per_s']}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--repeats', type=int, default=5)
    parser.add_argument('--dwell-s', type=float, default=2.0)
    args = parser.parse_args()
    lock = use_private_domain()   # noqa: F841 - held for the run
    runs = {STOCK: [], RIG: []}
    ratios = []
    with tempfile.TemporaryDirectory(prefix='bench_run_end') as tmp:
        stock = _stock_profile(Path(tmp) / 'stock.xml')
        for round_index in range(args.repeats):
            for setting, profile in ((STOCK, stock), (RIG, None)):
                runs[setting].append(_run(Path(tmp) / f'{round_index}-{len(runs[setting])}-{setting[:3]}', args.dwell_s,
                                          profile))
            ratios.append(runs[RIG][-1]['wall_s'] / runs[STOCK][-1]['wall_s'])
            print(f'round {round_index + 1}: stock {runs[STOCK][-1]["wall_s"]:.1f} s, rig profile '
                  f'{runs[RIG][-1]["wall_s"]:.1f} s ({ratios[-1]:.2f})', file=sys.stderr, flush=True)
    print(f'\n{date.today()}, {machine()}; {args.repeats} rounds of a {args.dwell_s:g} s dwell, medians')
    print('| setting | launcher wall time | plant lockstep rate |')
    print('|---|---|---|')
    for setting, results in runs.items():
        print(f'| {setting} | {statistics.median(r["wall_s"] for r in results):.1f} s | '
              f'{statistics.median(r["steps_per_s"] for r in results):,.0f} steps/s |')
    print(f'| the rig\'s profile / stock, per round | {" / ".join(f"{r:.2f}" for r in ratios)} '
          f'(median {statistics.median(ratios):.2f}) | |')


if __name__ == '__main__':
    main()
