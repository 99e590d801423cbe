#!/usr/bin/env python3
"""Benchmark of the rig's lockstep loop against a bare rclpy ping-pong (the ceiling).

In one run, on a private ROS domain (ping-pong and loop interleaved, --repeats times,
medians reported, because other load on the machine changes between runs):
  1. bare ping-pong: two processes exchange JointState messages (the size of a state and
     a command) through raw wait sets (DirectReader), one round trip at a time;
  2. the same with rclpy's executor (spin_once) on the answering side, for reference;
  3. the closed loop: road, plant (lockstep, 2 RK4 sub-steps) and controller (on-off
     skyhook, tau = 0.01 s, the paper's delay model) as processes; the plant's run summary
     gives its steps/s.
Prints the figures and the ratio loop / ping-pong. With --rt-priority P, every round also
runs both at SCHED_FIFO P (the ping-pong's two processes, and road, plant and controller),
so normal and real-time scheduling are compared in the same run; --load N keeps N
CPU-bound processes busy beside it.

    source scripts/env.sh && python benchmarks/bench_loop.py [--repeats 3] [--plant clock_every_n=10]
    python benchmarks/bench_loop.py --rt-priority 50 --load 2
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

PING, PONG = '/bench/ping', '/bench/pong'


def _realtime(priority: int, threads: str = 'loop'):
    """This thread (or every thread of the process) at SCHED_FIFO `priority` (0: leave it); SystemExit if refused."""
    from skyhook_common.realtime import RealtimeRequest, apply_realtime
    if priority:
        outcome = apply_realtime(RealtimeRequest(priority=priority, lock_memory=False, threads=threads))
        if outcome.warning:
            raise SystemExit(outcome.warning)


def _normal_scheduling() -> None:
    """Every thread of this process back at normal scheduling."""
    for tid in os.listdir('/proc/self/task'):
        try:
            os.sched_setscheduler(int(tid), os.SCHED_OTHER, os.sched_param(0))
        except ProcessLookupError:
            pass


def _pong(mode: str, priority: int = 0, threads: str = 'loop') -> None:
    """Child: answer every ping with a pong carrying its stamp, until SIGINT/SIGTERM."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions
    from sensor_msgs.msg import JointState

    from skyhook_common.ros import DirectReader, ignore, rig_qos

    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    node = rclpy.create_node('bench_pong')
    _realtime(priority, threads)
    pub = node.create_publisher(JointState, PONG, rig_qos())
    reply = JointState(name=['suspension_damper'], effort=[0.0], velocity=[0.0])

    def answer(msg):
        reply.header.stamp = msg.header.stamp
        pub.publish(reply)

    if mode == 'wait_set':
        sub = node.create_subscription(JointState, PING, ignore, rig_qos())
        reader = DirectReader(node, [sub])
        while not stop:
            msg = reader.take(sub)
            if msg is None:
                reader.wait(0.05)
                continue
            answer(msg)
    else:
        node.create_subscription(JointState, PING, answer, rig_qos())
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while not stop:
            executor.spin_once(timeout_sec=0.05)
    node.destroy_node()
    rclpy.shutdown()


def ping_pong(mode: str, round_trips: int, priority: int = 0, threads: str = 'loop') -> float:
    """Round trips/s between this process (raw wait set) and a pong child of `mode`, both at `priority`."""
    import rclpy
    from sensor_msgs.msg import JointState

    from skyhook_common.ros import DirectReader, ignore, rig_qos
    from skyhook_common.stamps import set_stamp, stamp_to_ns

    child = subprocess.Popen([sys.executable, __file__, '--pong', mode, '--pong-priority', str(priority),
                              '--pong-threads', threads])
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('bench_ping', context=context)
    try:
        pub = node.create_publisher(JointState, PING, rig_qos())
        sub = node.create_subscription(JointState, PONG, ignore, rig_qos())
        reader = DirectReader(node, [sub])
        deadline = time.monotonic() + 30.0
        while not (pub.get_subscription_count() and sub.get_publisher_count()):
            if time.monotonic() > deadline:
                raise RuntimeError('ping-pong: the pong process did not connect')
            time.sleep(0.02)
        time.sleep(0.3)
        msg = JointState(name=['wheel', 'body'], position=[0.0, 0.0], velocity=[0.0, 0.0])
        warmup = min(500, round_trips)
        start = 0.0
        _realtime(priority, threads)
        for k in range(warmup + round_trips):
            if k == warmup:
                start = time.perf_counter()
            set_stamp(msg.header.stamp, k)
            pub.publish(msg)
            while True:
                reply = reader.take(sub)
                if reply is not None and stamp_to_ns(reply.header.stamp) == k:
                    break
                if reply is None:
                    reader.wait(1.0)
        return round_trips / (time.perf_counter() - start)
    finally:
        _normal_scheduling()
        node.destroy_node()
        rclpy.shutdown(context=context)
        child.terminate()
        child.wait(10)


def closed_loop(steps: int, logs: Path, plant_params: dict, priority: int = 0, threads: str = 'loop') -> dict:
    """Run road + plant + controller in lockstep for `steps` steps (at `priority`); the plant's summary."""
    rt = {'rt_priority': priority, 'rt_threads': threads}
    from skyhook_bringup.node_processes import NodeProcess, wait_all

    summary = logs / 'plant_summary.json'
    duration_s = steps / 1000.0
    procs = [
        NodeProcess('skyhook_controller', 'controller_node', logs / 'controller.log',
                    {'law': 'skyhook_on_off', 'tau_s': 0.01, 'delay_applies_to': 'relative_velocity',
                     'use_sim_time': True, **rt}),
        NodeProcess('skyhook_plant', 'road_node', logs / 'road.log',
                    {'profile': 'harmonic', 'harmonic.freq_hz': 1.3, 'harmonic.amplitude_m': 0.01,
                     **rt}),
        NodeProcess('skyhook_plant', 'plant_node', logs / 'plant.log',
                    {'duration_s': duration_s, 'damper_mode': 'force', 'summary_file': str(summary),
                     **rt, **plant_params}),
    ]
    try:
        if not wait_all(procs[2:], timeout_s=60.0 + steps / 200.0):
            raise RuntimeError('closed loop did not finish:\n' + procs[2].log_text()[-2000:])
    finally:
        codes = [p.stop() for p in procs]
    if codes[2] != 0 or not summary.exists():
        raise RuntimeError(f'plant exited with {codes[2]}:\n' + procs[2].log_text()[-2000:])
    return json.loads(summary.read_text())


def use_private_domain():
    """Keep discovery on this host and take a benchmark domain id of our own (unless set).

    Returns the id's lock (None if the caller set ROS_DOMAIN_ID); hold it while running.
    """
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    if 'ROS_DOMAIN_ID' in os.environ:
        return None
    from skyhook_bringup.node_processes import BENCHMARK_DOMAIN_IDS, claim_domain_id
    domain_id, lock = claim_domain_id(BENCHMARK_DOMAIN_IDS)
    os.environ['ROS_DOMAIN_ID'] = str(domain_id)
    return lock


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path('/proc/cpuinfo').read_text().splitlines():
            if line.startswith('model name'):
                cpu = line.split(':', 1)[1].strip()
                break
    except OSError:
        pass
    rmw = os.environ.get('RMW_IMPLEMENTATION', 'default rmw')
    return f'{os.cpu_count()} cores, {cpu}, Python {platform.python_version()}, {rmw}'


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--steps', type=int, default=8000, help='closed-loop steps per run (default 8000)')
    parser.add_argument('--round-trips', type=int, default=8000, help='ping-pong round trips per run (default 8000)')
    parser.add_argument('--repeats', type=int, default=3, help='interleaved ping-pong/loop runs (default 3)')
    parser.add_argument('--plant', action='append', default=[], metavar='NAME=VALUE',
                        help='extra plant parameter, e.g. clock_every_n=10 (repeatable)')
    parser.add_argument('--rt-priority', type=int, default=0, metavar='P',
                        help='also run every round at SCHED_FIFO P (default 0: normal scheduling only)')
    parser.add_argument('--load', type=int, default=0, metavar='N',
                        help='N CPU-bound processes beside the benchmark while it runs (default 0)')
    parser.add_argument('--pong', choices=('wait_set', 'executor'), help=argparse.SUPPRESS)
    parser.add_argument('--rt-threads', choices=('loop', 'process', 'both'), default='loop',
                        help='with --rt-priority: the loop threads, every thread of each process (Fast DDS\'s '
                             'included), or both variants (default loop)')
    parser.add_argument('--pong-priority', type=int, default=0, help=argparse.SUPPRESS)
    parser.add_argument('--pong-threads', default='loop', help=argparse.SUPPRESS)
    args = parser.parse_args()
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    if args.pong:
        _pong(args.pong, args.pong_priority, args.pong_threads)
        return 0
    _domain_lock = use_private_domain()  # noqa: F841 - held while the benchmark runs
    from cpu_load import CpuLoad
    with CpuLoad(args.load, max_s=3600):
        print(f'machine: {machine()}; {CpuLoad(args.load).describe()}; load average before: '
              f'{os.getloadavg()[0]:.2f}')
        return _measure(args)


def _measure(args) -> int:
    plant_params = {}
    for item in args.plant:
        name, _, value = item.partition('=')
        plant_params[name] = json.loads(value) if value[:1].isdigit() or value in ('true', 'false') else value
    extra = ' '.join(args.plant) or 'plant defaults'
    spin = ping_pong('executor', args.round_trips)
    print(f'ping-pong, executor spin_once pong: {spin:8.0f} round trips/s')
    threads = ('loop', 'process') if args.rt_threads == 'both' else (args.rt_threads,)
    priorities = [(0, 'loop')] + ([(args.rt_priority, t) for t in threads] if args.rt_priority else [])
    raws = {p: [] for p in priorities}
    loops = {p: [] for p in priorities}
    for repeat in range(args.repeats):     # interleaved: the machine's load changes between runs
        for p in priorities:
            raws[p].append(ping_pong('wait_set', args.round_trips, *p))
            with tempfile.TemporaryDirectory(prefix='skyhook-bench-') as logs:
                loops[p].append(closed_loop(args.steps, Path(logs), plant_params, *p)['steps_per_s'])
            print(f'run {repeat + 1}, {_scheduling(p)}: bare ping-pong (raw wait sets) {raws[p][-1]:6.0f} round '
                  f'trips/s, closed loop ({extra}) {loops[p][-1]:6.0f} steps/s, ratio '
                  f'{loops[p][-1] / raws[p][-1]:.0%}')
    print(f'\nmedians of {args.repeats} rounds (target: loop / ping-pong >= 70 % and >= 2000 steps/s)\n')
    print('| scheduling | bare ping-pong (round trips/s) | closed loop (steps/s) | loop / ping-pong |'
          + (' loop / normal loop |' if len(priorities) > 1 else ''))
    print('|---|---:|---:|---:|' + ('---:|' if len(priorities) > 1 else ''))
    for p in priorities:
        raw, loop = statistics.median(raws[p]), statistics.median(loops[p])
        row = f'| {_scheduling(p)} | {raw:,.0f} | {loop:,.0f} | {loop / raw:.0%} |'
        if len(priorities) > 1:
            row += f' {loop / statistics.median(loops[priorities[0]]):.2f}x |'
        print(row)
    print(f'\nload average after: {os.getloadavg()[0]:.2f}')
    return 0


def _scheduling(scheduling: tuple[int, str]) -> str:
    priority, threads = scheduling
    return (f'SCHED_FIFO {priority}, {"loop threads" if threads == "loop" else "all threads"}' if priority
            else 'normal scheduling')


if __name__ == '__main__':
    sys.exit(main())
