#!/usr/bin/env python3
"""Benchmark of what one more subscriber process costs a publisher (the full rig's bottleneck).

Every rig message that another process subscribes to is delivered inside the
publisher's publish() call (Fast DDS synchronous publication, shared-memory
transport). The full rig adds the recorder and the analysis as subscribers of the
per-step topics, so the plant's and the controller's loop threads make more
deliveries per step than in the closed loop alone. This script measures the cost of
one publish() of a plant-state-sized JointState with 0, 1, 2 and 3 subscriber
processes that drain their queue every 20 ms (as the recorder and the analysis do),
at one message per --period-us (as a lockstep loop does), interleaved --repeats
times; it prints the median duration of publish() per subscriber count.

    source scripts/env.sh && python benchmarks/bench_fanout.py [--messages 20000] [--repeats 3]
"""

from __future__ import annotations

import argparse
import os
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_loop import machine, use_private_domain  # noqa: E402

TOPIC = '/bench/fanout'
DRAIN_PERIOD_S = 0.02
SUBSCRIBER_COUNTS = (0, 1, 2, 3)


def _subscriber() -> None:
    """Child: subscribe raw to TOPIC and drain every DRAIN_PERIOD_S, until SIGINT/SIGTERM."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    from sensor_msgs.msg import JointState

    from skyhook_common.ros import DirectReader, ignore, rig_qos

    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    node = rclpy.create_node('bench_fanout_subscriber')
    sub = node.create_subscription(JointState, TOPIC, ignore, rig_qos(), raw=True)
    reader = DirectReader(node, [sub])
    while not stop:
        while reader.take(sub) is not None:
            pass
        time.sleep(DRAIN_PERIOD_S)
    node.destroy_node()
    rclpy.shutdown()


def publish_cost_us(subscribers: int, messages: int, period_us: float) -> float:
    """Median publish() duration, us, with `subscribers` subscriber processes."""
    import rclpy
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from skyhook_common.ros import rig_qos

    children = [subprocess.Popen([sys.executable, __file__, '--subscriber']) for _ in range(subscribers)]
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('bench_fanout_publisher', context=context)
    try:
        pub = node.create_publisher(JointState, TOPIC, rig_qos())
        deadline = time.monotonic() + 30.0
        while pub.get_subscription_count() < subscribers:
            if time.monotonic() > deadline:
                raise RuntimeError(f'fan-out: {pub.get_subscription_count()} of {subscribers} subscribers connected')
            time.sleep(0.02)
        time.sleep(0.5)
        raw = serialize_message(JointState(name=['wheel', 'body'], position=[0.0, 0.0], velocity=[0.0, 0.0]))
        clock = time.perf_counter
        period_s = period_us * 1e-6
        durations = []
        for _ in range(messages):
            start = clock()
            pub.publish(raw)
            end = clock()
            durations.append(end - start)
            while clock() < start + period_s:     # the rest of a loop step (busy, as a stepping plant is)
                pass
        return statistics.median(durations) * 1e6
    finally:
        node.destroy_node()
        rclpy.shutdown(context=context)
        for child in children:
            child.terminate()
        for child in children:
            child.wait(10)


def main() -> int:
    if '--subscriber' in sys.argv:
        _subscriber()
        return 0
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--messages', type=int, default=20000, help='publishes per measurement (default 20000)')
    parser.add_argument('--period-us', type=float, default=400.0, help='time between publishes, us (default 400)')
    parser.add_argument('--repeats', type=int, default=3, help='interleaved rounds over the subscriber counts')
    args = parser.parse_args()
    _domain_lock = use_private_domain()  # noqa: F841 - held while the benchmark runs
    print(f'machine: {machine()}; load average before: {os.getloadavg()[0]:.2f}')
    costs = {n: [] for n in SUBSCRIBER_COUNTS}
    for repeat in range(args.repeats):
        for n in SUBSCRIBER_COUNTS:
            costs[n].append(publish_cost_us(n, args.messages, args.period_us))
        print(f'round {repeat + 1}: ' + ', '.join(f'{n} subscribers {costs[n][-1]:.1f} us' for n in SUBSCRIBER_COUNTS),
              flush=True)
    base = statistics.median(costs[0])
    print('median publish() duration per subscriber processes:')
    for n in SUBSCRIBER_COUNTS:
        cost = statistics.median(costs[n])
        extra = f', {(cost - base) / n:.1f} us per subscriber process' if n else ''
        print(f'  {n}: {cost:6.1f} us{extra}')
    print(f'load average after: {os.getloadavg()[0]:.2f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
