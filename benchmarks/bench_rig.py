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

    source scripts/env.sh && python benchmarks/bench_rig.py [--steps 20000] [--repeats 3] [--split] [--udp] [--cpu]
        [--clock-every-n N [--road-sample-period-s S]] [--observer-nice N] [--no-signals] [--live-view]

--split adds, in each round, the loop with the recorder alone and with the analysis alone;
--udp the full rig with the recorder and the analysis on UDPv4 (the launcher's
--observer-transport udp); --clock-every-n the full rig with /clock decimated (and the road
sampled coarser, --road-sample-period-s); --observer-nice the full rig with the observers'
threads at that nice value (they yield the cores to the loop); --no-signals the full rig
with the plant sending no /plant/signals (the most that taking it off the per-step path
could gain); --live-view the closed loop and the full rig each
with the Foxglove live view node beside them, and the full rig with its recorder serving the
live view (live_view_port), each with a WebSocket client (tests/live_view_client) subscribed
to every rig topic and against the same rig without a live view in its round; --cpu
samples every node's threads and prints, per variant, the CPU time each process spends per
step (its Python thread, Fast DDS's receive and event threads) over the middle of the run.
Each run line gives the hypervisor's steal time during the run: on a shared VM, rounds with
a high steal share are not comparable.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import re
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_loop import machine, use_private_domain  # noqa: E402
from thread_cpu import ThreadCpuSampler, machine_cpu_ticks, steal_share  # noqa: E402

FREQS_HZ = [1.3, 5.0, 11.0]


OBSERVERS = ('recorder', 'analysis')


CPU_WINDOW = (0.4, 0.9)   # the part of the plant's life whose CPU use --cpu reports (after start-up)
LIVE_VIEW_CLIENT = Path(__file__).resolve().parents[1] / 'tests' / 'live_view_client'


def live_view_client() -> Path:
    """tests/live_view_client/client.js with its pinned packages (`npm ci` once per package-lock.json)."""
    if shutil.which('npm') is None or shutil.which('node') is None:
        raise SystemExit('--live-view needs Node.js and npm on PATH (the WebSocket client is a Node program)')
    lock = hashlib.sha256((LIVE_VIEW_CLIENT / 'package-lock.json').read_bytes()).hexdigest()
    stamp = LIVE_VIEW_CLIENT / 'node_modules' / '.skyhook-lock'
    if not stamp.exists() or stamp.read_text().strip() != lock:
        subprocess.run(['npm', 'ci', '--no-audit', '--no-fund', '--silent'], cwd=LIVE_VIEW_CLIENT, check=True)
        stamp.write_text(lock + '\n')
    return LIVE_VIEW_CLIENT / 'client.js'


def served_port(log_text: str) -> int | None:
    """The port of a live view's `serving ... on ws://127.0.0.1:PORT` log line (None before it)."""
    match = re.search(r'on ws://127\.0\.0\.1:(\d+) ', log_text)
    return int(match[1]) if match else None


class LiveView:
    """A client of a live view, subscribed to every rig topic (counting what it decodes), and
    the live view node it watches (`node`) unless the recorder serves it."""

    def __init__(self, logs: Path, env=None, server=None):
        from skyhook_bringup.node_processes import NodeProcess
        from skyhook_recording.config import RIG_TOPIC_TYPES
        self.node = None
        if server is None:
            server = self.node = NodeProcess('skyhook_recording', 'live_view_node', logs / 'live_view.log',
                                             {'port': 0, 'use_sim_time': True}, node_name='live_view', env=env)
        deadline = time.monotonic() + 60.0
        while (port := served_port(server.log_text())) is None:
            if time.monotonic() > deadline or server.returncode is not None:
                if self.node is not None:
                    self.node.stop()
                raise RuntimeError('the live view did not serve:\n' + server.log_text()[-2000:])
            time.sleep(0.05)
        self._out = logs / 'client.jsonl'
        with open(self._out, 'wb') as out:
            self.client = subprocess.Popen(['node', str(live_view_client()), '--count', f'ws://127.0.0.1:{port}',
                                            *RIG_TOPIC_TYPES], stdout=out, stderr=subprocess.STDOUT,
                                           stdin=subprocess.DEVNULL)
        time.sleep(1.0)      # connected and subscribed (the live view node joins the run only once it has started)

    def stop(self) -> str:
        """Stop the client (and the node); what the client decoded of the per-step topics."""
        self.client.send_signal(signal.SIGTERM)
        self.client.wait(10.0)
        if self.node is not None:
            self.node.stop()
        counts = {}
        for line in self._out.read_text(encoding='utf-8').splitlines():
            if line.startswith('{') and '"counts"' in line:
                counts = json.loads(line)['counts']
        return ', '.join(f'{t} {counts.get(t, 0)}' for t in PER_STEP_TOPICS)


#: --live-view variants: the live view node beside the rig, or the recorder serving it
LIVE_VIEW_NODE, LIVE_VIEW_RECORDER = 'node', 'recorder'


def run_rig(steps: int, logs: Path, observers=(), observer_transport: str = 'default',
            sampler: ThreadCpuSampler | None = None, clock_every_n: int = 1,
            road_sample_period_s: float = 0.001, rt_priority: int = 0, rt_threads: str = 'loop',
            live_view: str = '', observer_nice: int = 0, publish_signals: bool = True) -> dict:
    """Run the loop with the given observers for `steps` steps; the plant's summary plus counts.

    `rt_priority`, `rt_threads`: the loop nodes' (road, plant, controller) SCHED_FIFO
    priority and which of their threads get it; the observers stay at normal priority.
    With the recorder, 'bag' says whether the bag holds every message of every per-step
    topic. With `live_view` 'node', the live view node (not counted among the readers) and a
    client of it run beside the rig; with 'recorder', the recorder serves the live view to
    the client; 'live_view' says what the client decoded.
    `observer_nice`: the recorder's and the analysis' nice value (every thread; 0 = as started).
    `publish_signals` False: the plant sends no /plant/signals (what taking it off the per-step
    path could gain at most; the analysis then measures no ride metrics).

    With a sampler, every node process is watched and the result has 'cpu_us_per_step':
    {process: {thread class: CPU us per step}} over CPU_WINDOW of the plant's life.
    """
    ticks_before = machine_cpu_ticks()
    rt = {'rt_priority': rt_priority, 'rt_threads': rt_threads}
    from skyhook_bringup.node_processes import NodeProcess, wait_all
    from skyhook_bringup.rig_plan import OBSERVER_TRANSPORT_ENV, reader_counts

    env = OBSERVER_TRANSPORT_ENV[observer_transport]
    observer_env = {**os.environ, **env} if env else None

    summary = logs / 'plant_summary.json'
    duration_s = steps / 1000.0
    readers = reader_counts(['controller', 'road', 'plant', *observers])
    # The launcher's start order: observers and controller; once the recorder's subscription
    # has matched the controller's writer (its ready file), road and plant.
    recorder = analysis = None
    procs = []
    view = LiveView(logs, observer_env) if live_view == LIVE_VIEW_NODE else None
    if 'recorder' in observers:
        ready = logs / 'recorder.ready'
        served = {'live_view_port': 0} if live_view == LIVE_VIEW_RECORDER else {}
        recorder = NodeProcess('skyhook_recording', 'recorder_node', logs / 'recorder.log',
                               {'output': str(logs / 'bag'), 'use_sim_time': True, 'ready_file': str(ready),
                                'ready_topics': ['/damper/command'], **served}, env=observer_env)
        procs.append(recorder)
        if served:
            view = LiveView(logs, server=recorder)
    if 'analysis' in observers:
        analysis = NodeProcess('skyhook_analysis', 'analysis_node', logs / 'analysis.log',
                               {'use_sim_time': True, 'report_dir': ''}, env=observer_env)
        procs.append(analysis)
    procs.append(NodeProcess('skyhook_controller', 'controller_node', logs / 'controller.log',
                             {'law': 'skyhook_on_off', 'tau_s': 0.01, 'delay_applies_to': 'relative_velocity',
                              'use_sim_time': True, **rt, **readers['controller']}))
    if recorder is not None:
        deadline = time.monotonic() + 60.0
        while not ready.exists():
            if time.monotonic() > deadline or recorder.returncode is not None:
                for proc in procs:
                    proc.stop()
                raise RuntimeError('recorder did not get ready:\n' + recorder.log_text()[-2000:])
            time.sleep(0.05)
    procs += [
        NodeProcess('skyhook_plant', 'road_node', logs / 'road.log',
                    {'profile': 'stepped_sine', 'stepped_sine.freqs_hz': FREQS_HZ,
                     'stepped_sine.dwell_s': [duration_s / len(FREQS_HZ)], 'sample_period_s': road_sample_period_s,
                     **rt, **readers['road']}),
        NodeProcess('skyhook_plant', 'plant_node', logs / 'plant.log',
                    {'duration_s': duration_s, 'damper_mode': 'force', 'summary_file': str(summary),
                     'clock_every_n': clock_every_n, **rt, **readers['plant'],
                     **({} if publish_signals else {'publish_signals': False, 'min_signals_subscribers': 0})}),
    ]
    plant = procs[-1]
    for proc in (recorder, analysis) if observer_nice else ():
        if proc is not None:
            for tid in os.listdir(f'/proc/{proc.process.pid}/task'):
                os.setpriority(os.PRIO_PROCESS, int(tid), observer_nice)
    for proc in procs if sampler is not None else ():
        sampler.watch(proc.executable, proc.process.pid)
    if view is not None and sampler is not None:
        if view.node is not None:
            sampler.watch('live_view_node', view.node.process.pid)
        sampler.watch('client (node)', view.client.pid)
    try:
        if not wait_all([plant], timeout_s=60.0 + steps / 100.0):
            raise RuntimeError('rig did not finish:\n' + plant.log_text()[-2000:])
        if analysis is not None:
            analysis.wait(60.0)        # the analysis finishes by itself once the plant has gone
    finally:
        try:        # the client first: the recorder may be its server
            client_counts = view.stop() if view is not None else None
        finally:
            codes = [p.stop() for p in reversed(procs)][::-1]
    if codes[-1] != 0 or not summary.exists():
        raise RuntimeError(f'plant exited with {codes[-1]}:\n' + plant.log_text()[-2000:])
    result = json.loads(summary.read_text())
    result['steal'] = steal_share(ticks_before, machine_cpu_ticks())
    if client_counts is not None:
        result['live_view'] = client_counts
    if sampler is not None:
        result['cpu_us_per_step'] = _cpu_per_step(sampler, result['steps_per_s'])
    if recorder is not None:
        closed = [line for line in recorder.log_text().splitlines() if 'closed:' in line]
        result['recorder'] = _per_step_counts(closed[-1]) if closed else 'no close line'
        road_done = re.search(r'road done: (\d+) samples published', procs[-2].log_text())
        result['bag'] = _bag_completeness(closed[-1] if closed else '', result['steps'], clock_every_n,
                                          int(road_done.group(1)) if road_done else -1)
    if analysis is not None:
        done = [line for line in analysis.log_text().splitlines() if 'analysis done' in line]
        result['analysis'] = done[-1].split('analysis done', 1)[1].strip() if done else 'no done line'
    return result


def _cpu_per_step(sampler: ThreadCpuSampler, steps_per_s: float) -> dict[str, dict[str, float]]:
    """{process: {thread class: CPU us per step}} over CPU_WINDOW of the plant's life."""
    first, last = sampler.alive_span('plant_node')
    start, end = (first + share * (last - first) for share in CPU_WINDOW)
    seconds, usage = sampler.window(start, end)
    steps = steps_per_s * seconds
    return {process: {kind: cpu_s / steps * 1e6 for kind, cpu_s in kinds.items()}
            for process, kinds in usage.items()}


def print_cpu_table(name: str, runs: list[dict]) -> None:
    """Median CPU us per step of each process and thread class over `runs` of one variant."""
    kinds = ('main', 'DDS receive', 'DDS events', 'other')
    processes = sorted({p for run in runs for p in run})
    print(f'CPU per step, {name} (median of {len(runs)}; us):')
    print(f'  {"process":16s} {"all":>6s} ' + ' '.join(f'{k:>11s}' for k in kinds))
    total = 0.0
    for process in processes:
        values = {k: statistics.median(run.get(process, {}).get(k, 0.0) for run in runs) for k in kinds}
        whole = statistics.median(sum(run.get(process, {}).values()) for run in runs)
        total += whole
        print(f'  {process:16s} {whole:6.0f} ' + ' '.join(f'{values[k]:11.0f}' for k in kinds))
    print(f'  {"all processes":16s} {total:6.0f}')


PER_STEP_TOPICS = ('/clock', '/plant/state', '/plant/signals', '/road/profile', '/damper/command')


def _per_step_counts(closed_line: str) -> str:
    """'/clock 20001, ...; 0 lost' of the per-step topics, from the recorder's closing log line."""
    counts = dict(re.findall(r'(/[\w/]+) (\d+)', closed_line))
    lost = re.search(r'; (\d+) lost', closed_line)
    return (', '.join(f'{t} {counts.get(t, 0)}' for t in PER_STEP_TOPICS)
            + f'; {lost.group(1) if lost else "?"} lost')


def _bag_completeness(closed_line: str, steps: int, clock_every_n: int, road_samples: int) -> str:
    """'complete' if the bag has every message of every per-step topic, else what is missing."""
    counts = {t: int(n) for t, n in re.findall(r'(/[\w/]+) (\d+)', closed_line)}
    lost = re.search(r'; (\d+) lost', closed_line)
    expected = {'/plant/state': steps + 1, '/plant/signals': steps, '/clock': steps // clock_every_n + 1,
                '/road/profile': road_samples, '/damper/command': steps + 1}
    short = [f'{t} {counts.get(t, 0)} of {n}' for t, n in expected.items() if counts.get(t, 0) != n]
    if not lost or lost.group(1) != '0':
        short.append(f'{lost.group(1) if lost else "?"} lost')
    return 'complete' if not short else 'INCOMPLETE: ' + ', '.join(short)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--steps', type=int, default=20000, help='lockstep steps per run (default 20000)')
    parser.add_argument('--repeats', type=int, default=3, help='interleaved loop/full-rig runs (default 3)')
    parser.add_argument('--split', action='store_true',
                        help='also run the loop with the recorder alone and with the analysis alone')
    parser.add_argument('--udp', action='store_true',
                        help='also run the full rig with the observers on UDP (--observer-transport udp)')
    parser.add_argument('--clock-every-n', type=int, default=0, metavar='N',
                        help='also run the full rig with /clock every N-th step (the main job\'s setting)')
    parser.add_argument('--road-sample-period-s', type=float, default=0.001, metavar='S',
                        help='with --clock-every-n: that variant\'s road sample spacing too (default 0.001)')
    parser.add_argument('--rt-priority', type=int, default=0, metavar='P',
                        help='also run the loop and the full rig with the loop nodes at SCHED_FIFO P (observers '
                             'at normal priority)')
    parser.add_argument('--rt-threads', choices=('loop', 'process'), default='loop',
                        help='with --rt-priority: the loop threads only, or every thread of the loop nodes')
    parser.add_argument('--observer-nice', type=int, default=0, metavar='N',
                        help='also run the full rig with the recorder and the analysis at nice N')
    parser.add_argument('--no-signals', action='store_true',
                        help='also run the full rig with the plant sending no /plant/signals')
    parser.add_argument('--live-view', action='store_true',
                        help='also run the closed loop and the full rig with the Foxglove live view and a client')
    parser.add_argument('--cpu', action='store_true',
                        help='print the CPU time per step of each node process and thread class')
    args = parser.parse_args()
    _domain_lock = use_private_domain()  # noqa: F841 - held while the benchmark runs
    print(f'machine: {machine()}; load average before: {os.getloadavg()[0]:.2f}')
    variants = {'closed loop': ((), 'default', {}), 'full rig': (OBSERVERS, 'default', {})}
    if args.split:
        variants = {'closed loop': ((), 'default', {}), '+ recorder': (('recorder',), 'default', {}),
                    '+ analysis': (('analysis',), 'default', {}), 'full rig': (OBSERVERS, 'default', {})}
    if args.udp:
        variants['full rig, observers on UDP'] = (OBSERVERS, 'udp', {})
    if args.clock_every_n:
        name = f'full rig, /clock every {args.clock_every_n}' + (
            f', road every {args.road_sample_period_s * 1e3:g} ms' if args.road_sample_period_s != 0.001 else '')
        variants[name] = (OBSERVERS, 'default', {'clock_every_n': args.clock_every_n,
                                                 'road_sample_period_s': args.road_sample_period_s})
    if args.observer_nice:
        variants[f'full rig, observers at nice {args.observer_nice}'] = (OBSERVERS, 'default',
                                                                        {'observer_nice': args.observer_nice})
    if args.no_signals:
        variants['full rig, no /plant/signals'] = (OBSERVERS, 'default', {'publish_signals': False})
    live_views = {}     # variant with a live view -> the same rig without one
    if args.live_view:
        live_view_client()
        variants['closed loop + live view node'] = ((), 'default', {'live_view': LIVE_VIEW_NODE})
        variants['full rig + live view node'] = (OBSERVERS, 'default', {'live_view': LIVE_VIEW_NODE})
        variants['full rig, recorder serving the live view'] = (OBSERVERS, 'default',
                                                                 {'live_view': LIVE_VIEW_RECORDER})
        live_views = {'closed loop + live view node': 'closed loop', 'full rig + live view node': 'full rig',
                      'full rig, recorder serving the live view': 'full rig'}
    if args.rt_priority:
        rt = {'rt_priority': args.rt_priority, 'rt_threads': args.rt_threads}
        variants[f'closed loop, FIFO {args.rt_priority}'] = ((), 'default', rt)
        variants[f'full rig, loop at FIFO {args.rt_priority}'] = (OBSERVERS, 'default', rt)
    rates = {name: [] for name in variants}
    cpu = {name: [] for name in variants}
    for repeat in range(args.repeats):      # interleaved: the machine's load changes between runs
        notes = ''
        steals = []
        for name, (observers, transport, settings) in variants.items():
            with tempfile.TemporaryDirectory(prefix='skyhook-bench-') as logs:
                if args.cpu:
                    with ThreadCpuSampler() as sampler:
                        result = run_rig(args.steps, Path(logs), observers, transport, sampler, **settings)
                    cpu[name].append(result['cpu_us_per_step'])
                else:
                    result = run_rig(args.steps, Path(logs), observers, transport, **settings)
            rates[name].append(result['steps_per_s'])
            steals.append(f'{result["steal"]:.0%}')
            if name == 'full rig':
                notes = f'; recorder: {result["recorder"]}; analysis: {result["analysis"]}'
            if 'bag' in result:
                notes += f'; {name}: bag {result["bag"]}'
            if 'live_view' in result:
                notes += f'; {name}: the client decoded {result["live_view"]}'
        loop = rates['closed loop'][-1]
        print(f'run {repeat + 1}: ' + ', '.join(f'{name} {r[-1]:6.0f} steps/s ({r[-1] / loop:.0%})'
                                                for name, r in rates.items())
              + f'; steal {" / ".join(steals)}' + notes)
    for name, values in rates.items():
        if name.startswith('closed loop'):
            continue
        # each full rig against the closed loop of its own scheduling
        reference = f'closed loop, FIFO {args.rt_priority}' if 'FIFO' in name else 'closed loop'
        loops = rates[reference]
        loop = statistics.median(loops)
        paired = statistics.median(v / ref for v, ref in zip(values, loops))
        print(f'median of {args.repeats}: {name} {statistics.median(values):.0f} steps/s against the {reference}\'s '
              f'{loop:.0f}: {statistics.median(values) / loop:.0%}; median of the runs\' ratios {paired:.0%}'
              + (' (target >= 80 %)' if name.startswith('full rig') else ''))
    for name, reference in live_views.items():
        # the live view's own cost: each run against the same rig without it, in the same round
        values, without = rates[name], rates[reference]
        paired = [v / ref for v, ref in zip(values, without)]
        print(f'median of {args.repeats}: {name} against the {reference} without a live view: '
              f'{statistics.median(values) / statistics.median(without):.0%}; median of the runs\' ratios '
              f'{statistics.median(paired):.0%} (rounds: {" / ".join(f"{r:.0%}" for r in paired)})')
    if args.rt_priority:
        fifo = statistics.median(rates[f'closed loop, FIFO {args.rt_priority}'])
        normal = statistics.median(rates['closed loop'])
        print(f'median of {args.repeats}: closed loop at FIFO {args.rt_priority} {fifo:.0f} steps/s, '
              f'{fifo / normal:.2f}x the closed loop at normal scheduling')
    for name, runs in cpu.items():
        if runs:
            print_cpu_table(name, runs)
    print(f'load average after: {os.getloadavg()[0]:.2f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
