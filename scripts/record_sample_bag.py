"""Record the sample bag bags/paper_sample: the paper's rig (config/paper.yaml), closed loop.

Road (stepped sine at the body and wheel-hop modes), plant (lockstep, force mode),
controller (on-off skyhook, the paper's delay model, tau 0.01 s) and the recorder, all
as processes; the recorder starts first and the rig waits for it. A short run keeps the
bag small (about 2 MB). Needs the controller node (skyhook_controller/controller_node).

Usage (after scripts/setup.sh and source scripts/env.sh):
    python scripts/record_sample_bag.py [--output bags/paper_sample] [--dwell-s 4]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

import yaml  # noqa: E402
from ament_index_python.packages import get_package_share_directory  # noqa: E402

from skyhook_bringup.node_processes import NodeProcess, find_executable, wait_all  # noqa: E402
from skyhook_bringup.rig_plan import reader_counts  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--output', type=Path, default=ROOT / 'bags' / 'paper_sample')
    parser.add_argument('--freqs-hz', type=float, nargs='+', default=[1.3, 10.6])
    parser.add_argument('--dwell-s', type=float, default=4.0)
    args = parser.parse_args()
    if args.output.exists():
        print(f'error: {args.output} exists already, not overwriting', file=sys.stderr)
        return 2
    find_executable('skyhook_controller', 'controller_node')
    params_file = Path(get_package_share_directory('skyhook_bringup')) / 'config' / 'paper.yaml'
    logs = Path(tempfile.mkdtemp(prefix='sample_bag_'))
    ready = logs / 'recorder.ready'
    # node sections override paper.yaml's (a plain -p only overrides its /** section)
    overrides = logs / 'sample_overrides.yaml'
    readers = reader_counts(['controller', 'recorder', 'road', 'plant'])
    overrides.write_text(yaml.safe_dump({
        # every step's /clock, and dwells of their full length (no analysis runs here)
        'plant': {'ros__parameters': {'damper_mode': 'force', 'clock_every_n': 1, **readers['plant']}},
        'road': {'ros__parameters': {**readers['road'], 'stepped_sine': {
            'freqs_hz': [float(f) for f in args.freqs_hz], 'dwell_s': [float(args.dwell_s)],
            'end_when_measured': False}}},
        'controller': {'ros__parameters': {'use_sim_time': True, **readers['controller']}}}))
    files = [params_file, overrides]
    # the controller answers whoever asks: start it first, the recorder is ready once it matched
    # the controller's commands; plant and road wait for their subscribers (recorder included)
    controller = NodeProcess('skyhook_controller', 'controller_node', logs / 'controller.log', params_files=files,
                             node_name='controller')
    recorder = NodeProcess('skyhook_recording', 'recorder_node', logs / 'recorder.log',
                           {'output': str(args.output), 'use_sim_time': True, 'ready_file': str(ready),
                            'ready_topics': ['/damper/command']})
    while not ready.exists():
        if recorder.returncode is not None or controller.returncode is not None:
            print(recorder.log_text(), controller.log_text(), file=sys.stderr)
            return 3
        time.sleep(0.05)
    nodes = [
        controller,
        NodeProcess('skyhook_plant', 'plant_node', logs / 'plant.log', params_files=files, node_name='plant'),
        NodeProcess('skyhook_plant', 'road_node', logs / 'road.log', params_files=files, node_name='road'),
    ]
    finished = wait_all([nodes[1]], timeout_s=600.0)
    codes = [n.stop() for n in nodes]
    code = recorder.stop()
    if not finished or any(codes) or code:
        for n in [*nodes, recorder]:
            print(f'--- {n.name}\n{n.log_text()[-2000:]}', file=sys.stderr)
        return 3
    print(recorder.log_text().strip().splitlines()[-1])
    return 0


if __name__ == '__main__':
    sys.exit(main())
