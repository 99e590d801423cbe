"""Benchmark: recorder throughput without loss, and its memory.

Starts the recorder (the installed executable) and a publisher process that sends
/clock + /plant/state + extra JointState topics at a set aggregate message rate for a
set time, then stops the recorder and checks the bag against the publisher's counters.
Prints, per rate: messages published, recorded, lost, the sustained rate, the
recorder's CPU use (share of one core) and its resident memory early in the run, at
its end and its peak.

Usage (after scripts/setup.sh and source scripts/env.sh):
    python benchmarks/bench_recorder.py                 # 5k, 10k, 20k, 40k msg/s, 8 s each
    python benchmarks/bench_recorder.py --rates 10000 --seconds 30
    python benchmarks/bench_recorder.py --live-view     # the recorder also serving the live view, with a client

--live-view: the recorder serves the Foxglove live view (live_view_port) to a client
(tests/live_view_client --count) subscribed to every rig topic; /clock and /plant/state
go out decimated, the extra topics are not rig topics and are not served.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_loop import use_private_domain  # noqa: E402

TOPICS_PER_STEP = 4   # /clock, /plant/state and two extra JointState topics


def publisher(rate_msgs: float, seconds: float) -> int:
    """Publisher process: TOPICS_PER_STEP messages per step at rate_msgs messages/s."""
    import rclpy
    from rclpy.duration import Duration
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    from skyhook_common.ros import rig_qos
    from skyhook_common.stamps import set_stamp
    rclpy.init()
    node = rclpy.create_node('bench_publisher')
    clock_pub = node.create_publisher(Clock, '/clock', rig_qos())
    pubs = [node.create_publisher(JointState, name, rig_qos())
            for name in ('/plant/state', '/bench/a', '/bench/b')]
    while any(p.get_subscription_count() < 1 for p in [clock_pub, *pubs]):
        time.sleep(0.01)
    time.sleep(0.3)
    steps_per_s = rate_msgs / TOPICS_PER_STEP
    steps = int(steps_per_s * seconds)
    clock = Clock()
    msg = JointState(name=['wheel', 'body'])
    start = time.perf_counter()
    for k in range(steps):
        t_ns = k * 1_000_000
        set_stamp(clock.clock, t_ns)
        clock_pub.publish(clock)
        set_stamp(msg.header.stamp, t_ns)
        msg.position = [1e-3 * k, 2e-3 * k]
        msg.velocity = [float(k), -float(k)]
        for p in pubs:
            p.publish(msg)
        if k % 16 == 15:
            ahead = start + (k + 1) / steps_per_s - time.perf_counter()
            if ahead > 0:
                time.sleep(ahead)
    elapsed = time.perf_counter() - start
    for p in [clock_pub, *pubs]:
        p.wait_for_all_acked(Duration(seconds=5.0))
    print(json.dumps({'published': steps * TOPICS_PER_STEP, 'elapsed_s': elapsed}), flush=True)
    node.destroy_node()
    rclpy.shutdown()
    return 0


def rss_kib(pid: int, field: str = 'VmRSS') -> int:
    for line in Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith(field + ':'):
            return int(line.split()[1])
    return 0


def cpu_s(pid: int) -> float:
    """User + system CPU time of a process, s."""
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def cpu_model() -> str:
    for line in Path('/proc/cpuinfo').read_text().splitlines():
        if line.startswith('model name'):
            return line.split(':', 1)[1].strip()
    return platform.processor() or '?'


def recorder_pid(root_pid: int) -> int:
    """The recorder's Python process (the wheels re-execute Python once: follow the child)."""
    children = Path(f'/proc/{root_pid}/task/{root_pid}/children')
    kids = children.read_text().split() if children.exists() else []
    return int(kids[0]) if kids else root_pid


def start_client(log: Path, recorder: subprocess.Popen, out: Path) -> subprocess.Popen:
    """A live view client of the recorder (once its log names the port), subscribed to every rig topic."""
    from bench_rig import live_view_client, served_port

    from skyhook_recording.config import RIG_TOPIC_TYPES
    while (port := served_port(log.read_text(encoding='utf-8'))) is None:
        if recorder.poll() is not None:
            raise SystemExit(f'recorder failed:\n{log.read_text(encoding="utf-8")}')
        time.sleep(0.02)
    with open(out, 'wb') as stdout:
        client = subprocess.Popen(['node', str(live_view_client()), '--count', f'ws://127.0.0.1:{port}',
                                   *RIG_TOPIC_TYPES], stdout=stdout, stderr=subprocess.STDOUT,
                                  stdin=subprocess.DEVNULL)
    time.sleep(1.0)      # connected and subscribed
    return client


def run_level(rate: float, seconds: float, workdir: Path, live_view: bool = False) -> dict:
    from skyhook_bringup.node_processes import find_executable
    from skyhook_recording import BagReader
    bag = workdir / f'bench_{int(rate)}'
    ready = workdir / f'bench_{int(rate)}.ready'
    log = workdir / f'bench_{int(rate)}.log'
    with open(log, 'wb') as out:
        recorder = subprocess.Popen(
            [str(find_executable('skyhook_recording', 'recorder_node')), '--ros-args', '-p', f'output:={bag}',
             '-p', 'use_sim_time:=true', '-p', f'ready_file:={ready}',
             '-p', 'topics:=[/clock,/plant/state,/bench/a=sensor_msgs/msg/JointState,'
                   '/bench/b=sensor_msgs/msg/JointState]', *(['-p', 'live_view_port:=0'] if live_view else [])],
            stdout=out, stderr=subprocess.STDOUT)
    client = start_client(log, recorder, workdir / f'client_{int(rate)}.jsonl') if live_view else None
    while not ready.exists():
        if recorder.poll() is not None:
            raise SystemExit(f'recorder failed:\n{log.read_text(encoding="utf-8")}')
        time.sleep(0.02)
    pid = recorder_pid(recorder.pid)
    pub = subprocess.Popen([sys.executable, __file__, '--publisher', str(rate), str(seconds)],
                           stdout=subprocess.PIPE, text=True)
    early = None
    cpu_before = cpu_s(pid)
    started = time.monotonic()
    while pub.poll() is None:
        if early is None and time.monotonic() - started > 2.0 + min(2.0, seconds / 4):
            early = rss_kib(pid)
        time.sleep(0.1)
    result = json.loads(pub.stdout.read().strip().splitlines()[-1])
    late = rss_kib(pid)
    peak = rss_kib(pid, 'VmHWM')
    cpu = (cpu_s(pid) - cpu_before) / (time.monotonic() - started)
    served = ''
    if client is not None:       # before its server goes with the recorder
        client.send_signal(signal.SIGTERM)
        client.wait(10.0)
        counts = [json.loads(line)['counts'] for line in
                  (workdir / f'client_{int(rate)}.jsonl').read_text(encoding='utf-8').splitlines()
                  if line.startswith('{') and '"counts"' in line]
        served = ', '.join(f'{t} {n}' for t, n in (counts[-1] if counts else {}).items()) or 'nothing'
    recorder.send_signal(2)
    recorder.wait(timeout=60)
    if recorder.returncode != 0:
        raise SystemExit(f'recorder exit {recorder.returncode}:\n{log.read_text(encoding="utf-8")}')
    with BagReader(bag) as reader:
        recorded = reader.message_count
        size = next(bag.glob('*.mcap')).stat().st_size
    return {'target_msgs_per_s': rate, 'published': result['published'], 'recorded': recorded,
            'lost': result['published'] - recorded, 'sustained_msgs_per_s': recorded / result['elapsed_s'],
            'seconds': result['elapsed_s'], 'rss_early_mib': (early or late) / 1024, 'rss_end_mib': late / 1024,
            'rss_peak_mib': peak / 1024, 'bag_mib': size / 2**20, 'cpu_core_fraction': cpu, 'client': served}


def main() -> int:
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')   # also for the publisher child
    if len(sys.argv) == 4 and sys.argv[1] == '--publisher':
        return publisher(float(sys.argv[2]), float(sys.argv[3]))
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--rates', type=float, nargs='+', default=[5000, 10000, 20000, 40000],
                        help='aggregate message rates to try, msg/s')
    parser.add_argument('--seconds', type=float, default=8.0, help='publishing time per rate, s')
    parser.add_argument('--live-view', action='store_true',
                        help='the recorder also serves the live view, to a client subscribed to every rig topic')
    args = parser.parse_args()
    _domain_lock = use_private_domain()  # noqa: F841 - held while the benchmark runs
    print(f'machine: {cpu_model()}, {os.cpu_count()} cores; '
          f'python {platform.python_version()}; RMW {os.environ.get("RMW_IMPLEMENTATION", "default")}')
    print(f'{"target/s":>9} {"published":>9} {"recorded":>9} {"lost":>5} {"sustained/s":>11} '
          f'{"CPU":>5} {"RSS early":>9} {"RSS end":>8} {"RSS peak":>8} {"bag MiB":>7}')
    with tempfile.TemporaryDirectory(prefix='bench_recorder_') as tmp:
        for rate in args.rates:
            r = run_level(rate, args.seconds, Path(tmp), args.live_view)
            print(f'{r["target_msgs_per_s"]:>9.0f} {r["published"]:>9} {r["recorded"]:>9} {r["lost"]:>5} '
                  f'{r["sustained_msgs_per_s"]:>11.0f} {100 * r["cpu_core_fraction"]:>4.0f}% '
                  f'{r["rss_early_mib"]:>7.1f}Mi {r["rss_end_mib"]:>6.1f}Mi '
                  f'{r["rss_peak_mib"]:>6.1f}Mi {r["bag_mib"]:>7.2f}'
                  + (f'  live view client decoded: {r["client"]}' if args.live_view else ''), flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
