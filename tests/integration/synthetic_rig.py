"""A stand-in rig for recorder tests: /clock and /plant/state (JointState) at a fixed rate.

Waits until every publisher sees `--subscribers` subscriptions (the "wait for recorder"
convention), publishes `--steps` steps (clock k h, then the state stamped k h), paced
at `--rate-hz` (0: as fast as possible), and prints its publishers' counters as JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

import rclpy  # noqa: E402
from rclpy.duration import Duration  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from skyhook_common.ros import rig_qos
from skyhook_common.stamps import set_stamp


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument('--steps', type=int, default=1000)
    parser.add_argument('--rate-hz', type=float, default=1000.0)
    parser.add_argument('--period-ns', type=int, default=1_000_000)
    parser.add_argument('--subscribers', type=int, default=1)
    parser.add_argument('--extra-topics', type=int, default=0, help='more JointState topics per step')
    args = parser.parse_args()
    rclpy.init()
    node = rclpy.create_node('synthetic_rig')
    clock_pub = node.create_publisher(Clock, '/clock', rig_qos())
    state_pub = node.create_publisher(JointState, '/plant/state', rig_qos())
    extra = [node.create_publisher(JointState, f'/synthetic/extra{i}', rig_qos())
             for i in range(args.extra_topics)]
    pubs = [clock_pub, state_pub, *extra]
    deadline = time.monotonic() + 20.0
    while any(p.get_subscription_count() < args.subscribers for p in pubs):
        if time.monotonic() > deadline:
            print('synthetic_rig: no subscribers', file=sys.stderr)
            return 1
        time.sleep(0.01)
    # Reliable, 100,000 deep: every message written from now on reaches the matched readers
    # (at worst at the next heartbeat), and the acknowledgement wait below covers that.
    clock = Clock()
    state = JointState(name=['wheel', 'body'])
    counts = {'/clock': 0, '/plant/state': 0}
    counts.update({p.topic_name: 0 for p in extra})
    start = time.perf_counter()
    for k in range(args.steps):
        t_ns = k * args.period_ns
        set_stamp(clock.clock, t_ns)
        clock_pub.publish(clock)
        counts['/clock'] += 1
        set_stamp(state.header.stamp, t_ns)
        state.position = [1e-3 * k, 2e-3 * k]
        state.velocity = [float(k), -float(k)]
        state_pub.publish(state)
        counts['/plant/state'] += 1
        for p in extra:
            p.publish(state)
            counts[p.topic_name] += 1
        if args.rate_hz > 0:
            ahead = start + (k + 1) / args.rate_hz - time.perf_counter()
            if ahead > 0:
                time.sleep(ahead)
    elapsed = time.perf_counter() - start
    for p in pubs:
        p.wait_for_all_acked(Duration(seconds=10.0))   # past a reliable repair (heartbeat 3 s)
    print(json.dumps({'counts': counts, 'elapsed_s': elapsed}), flush=True)
    node.destroy_node()
    rclpy.shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
