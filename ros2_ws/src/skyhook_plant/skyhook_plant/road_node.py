"""Road node: publishes /road/profile ahead of the plant's clock (a preview window).

Samples are taken on a fixed grid (sample_period_s) from the configured profile
(road.make_profile) and published up to /clock + preview_s, so the plant never waits
for the road in lockstep. The node ends once the plant's clock has passed the road's end.
"""

from __future__ import annotations

import math
import time

import numpy as np
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from skyhook_common.errors import EXIT_RUNTIME_FAILURE, ParameterError
from skyhook_common.node_support import (
    OK,
    DiagnosticsPublisher,
    ParameterAnnouncer,
    PeerWatch,
    enter_realtime,
    flush_publishers,
    refuse_unknown_parameters,
    run_node,
)
from skyhook_common.realtime import RealtimeRequest
from skyhook_common.ros import (
    DirectReader,
    ServiceResponder,
    drop_time_source_subscription,
    ignore,
    rig_qos,
    topic_wire,
)
from skyhook_common.stamps import NS_PER_S, stamp_to_ns
from skyhook_common.topics import CLOCK, ROAD_PROFILE
from skyhook_plant.parameters import ROAD as PARAMETERS
from skyhook_plant.road import make_profile

CHUNK = 1000  # samples computed per numpy call
CLOCK_POLL_S = 0.002  # wall time between looks at /clock: far inside the preview window at any rig speed

class RoadNode(Node):
    """Publishes the configured road profile ahead of the sim clock."""

    def __init__(self, stop):
        super().__init__('road')
        drop_time_source_subscription(self)
        self._stop = stop
        p = PARAMETERS.declare(self)
        refuse_unknown_parameters(self)
        kind = p['profile']
        prefix = f'{kind}.'
        try:
            self._profile = make_profile(kind, **{name[len(prefix):]: value for name, value in p.items()
                                                 if name.startswith(prefix)})
        except ParameterError as err:
            raise ParameterError(f'{prefix}{err.name}', err.value, err.allowed) from None
        period_s = p['sample_period_s']
        self._period_ns = round(period_s * NS_PER_S)
        if abs(period_s * NS_PER_S - self._period_ns) > 1e-6:
            raise ParameterError('sample_period_s', period_s, 'must be a whole number of nanoseconds')
        self._preview_ns = round(p['preview_s'] * NS_PER_S)
        self._min_subscribers = p['min_subscribers']
        self._startup_timeout_s = p['startup_timeout_s']
        self._realtime_request = RealtimeRequest.from_parameters(p)
        self._clock_watch = PeerWatch(2.0, p['clock_silent_timeout_s'])
        duration_s = self._profile.duration_s
        self._last_index = math.floor(duration_s * NS_PER_S / self._period_ns) if math.isfinite(duration_s) else None

        qos = rig_qos()
        self._pub = self.create_publisher(JointState, ROAD_PROFILE, qos)
        self._clock_sub = self.create_subscription(Clock, CLOCK, ignore, QoSProfile(
            depth=1, reliability=ReliabilityPolicy.BEST_EFFORT, history=HistoryPolicy.KEEP_LAST))
        self._reader = DirectReader(self, [self._clock_sub])
        self._diagnostics = DiagnosticsPublisher(self, 'skyhook_plant: road')
        self._service_responder = ServiceResponder(self)
        self._parameter_announcer = ParameterAnnouncer(self)
        # Samples go out as bytes in the canonical layout (no message objects per sample).
        self._wire = topic_wire(ROAD_PROFILE)
        self._next_index = 0
        self._clock_ns = 0
        self.get_logger().info(f'road ready: {self._profile!r}, duration {duration_s} s, '
                               f'samples every {period_s} s, preview {self._preview_ns * 1e-9} s')

    @property
    def done_publishing(self) -> bool:
        return self._last_index is not None and self._next_index > self._last_index

    def run(self) -> int:
        started = time.monotonic()
        while self._pub.get_subscription_count() < self._min_subscribers:
            if self._stop:
                return 0
            if time.monotonic() - started > self._startup_timeout_s:
                self.get_logger().error(f'no subscriber on {self._pub.topic_name} after startup_timeout_s = '
                                        f'{self._startup_timeout_s} s')
                return EXIT_RUNTIME_FAILURE
            self._service_responder.poll()
            time.sleep(0.02)
        # For the analysis, which reads the road's parameters when its service reply is lost
        # (see ParameterAnnouncer): announced before the first sample, so they come first.
        self._parameter_announcer.announce()
        realtime = enter_realtime(self, self._realtime_request)
        self._publish_until(self._preview_ns)
        end_ns = None if self._last_index is None else self._last_index * self._period_ns
        clock = self._clock_watch
        while not self._stop:
            # The reader keeps only the newest /clock: one take per poll, not one per step.
            time.sleep(CLOCK_POLL_S)
            self._service_responder.poll()
            msg = self._reader.take(self._clock_sub)
            advanced = msg is not None and stamp_to_ns(msg.clock) > self._clock_ns
            if advanced:
                self._clock_ns = stamp_to_ns(msg.clock)
                clock.seen()
                self._publish_until(self._clock_ns + self._preview_ns)
            if self.done_publishing and self._clock_ns >= end_ns:
                break
            if clock.gone(self._clock_sub.get_publisher_count()):
                self.get_logger().info(f'{self._clock_sub.topic_name} stopped at {self._clock_ns * 1e-9:.6f} s: '
                                       'the plant has gone')
                break
            if self._diagnostics.due():
                self._diagnostics.publish(OK, 'publishing', [
                    ('samples_published', self._next_index), ('clock_s', f'{self._clock_ns * 1e-9:.6f}'),
                    ('profile', type(self._profile).__name__), *realtime.status_values()], stamp=self._clock_ns)
        self._parameter_announcer.announce()
        flush_publishers([self._pub, self._parameter_announcer.publisher], logger=self.get_logger())
        self.get_logger().info(f'road done: {self._next_index} samples published')
        return 0

    def _publish_until(self, until_ns: int) -> None:
        last = until_ns // self._period_ns
        if self._last_index is not None:
            last = min(last, self._last_index)
        encode, publish = self._wire.encode, self._pub.publish
        while self._next_index <= last:
            indices = np.arange(self._next_index, min(last, self._next_index + CHUNK - 1) + 1)
            stamps = indices * self._period_ns
            x, v = self._profile.sample(stamps * 1e-9)
            for stamp, xi, vi in zip(stamps.tolist(), np.atleast_1d(x).tolist(), np.atleast_1d(v).tolist()):
                publish(encode(stamp, xi, vi))
            self._next_index = int(indices[-1]) + 1


def main(args=None):
    raise SystemExit(run_node(RoadNode, args))


if __name__ == '__main__':
    main()
