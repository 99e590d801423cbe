"""Road node: publishes /road/profile ahead of the plant's clock (a preview window).

Samples are taken on a fixed grid (sample_period_s) from the configured profile
(road.make_profile) and published up to /clock + preview_s, so the plant never waits
for the road in lockstep. A stepped sine with end_when_measured also publishes no
further than its DwellGate allows, and ends each dwell by the analysis' verdicts on
/analysis/dwell_verdict. The node ends once the plant's clock has passed the road's end.
"""

from __future__ import annotations

import math
import time

import numpy as np
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState, TimeReference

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
from skyhook_common.topics import CLOCK, DWELL_VERDICT, ROAD_PROFILE, relative
from skyhook_plant.dwell_gate import DwellGate
from skyhook_plant.parameters import ROAD as PARAMETERS
from skyhook_plant.road import SteppedSineRoad, make_profile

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
        self._last_index = None
        self._set_last_index()

        qos = rig_qos()
        self._pub = self.create_publisher(JointState, relative(ROAD_PROFILE), qos)
        self._clock_sub = self.create_subscription(Clock, CLOCK, ignore, QoSProfile(
            depth=1, reliability=ReliabilityPolicy.BEST_EFFORT, history=HistoryPolicy.KEEP_LAST))
        self._gate = self._verdict_sub = None
        subscriptions = [self._clock_sub]
        if isinstance(self._profile, SteppedSineRoad) and self._profile.end_when_measured:
            self._gate = DwellGate(self._profile)
            self._verdict_sub = self.create_subscription(TimeReference, relative(DWELL_VERDICT), ignore,
                                                        rig_qos(1000))
            subscriptions.append(self._verdict_sub)
        self._reader = DirectReader(self, subscriptions)
        self._diagnostics = DiagnosticsPublisher(self, 'skyhook_plant: road')
        self._service_responder = ServiceResponder(self)
        self._parameter_announcer = ParameterAnnouncer(self)
        # Samples go out as bytes in the canonical layout (no message objects per sample).
        self._wire = topic_wire(ROAD_PROFILE)
        self._next_index = 0
        self._clock_ns = 0
        self.get_logger().info(f'road ready: {self._profile!r}, duration {duration_s} s, '
                               f'samples every {period_s} s, preview {self._preview_ns * 1e-9} s')

    def _set_last_index(self) -> None:
        duration_s = self._profile.duration_s
        self._last_index = math.floor(duration_s * NS_PER_S / self._period_ns) if math.isfinite(duration_s) else None

    @property
    def done_publishing(self) -> bool:
        return self._last_index is not None and self._next_index > self._last_index

    def _missing_peer(self) -> str:
        """What the road still waits for before its first sample ('' = nothing)."""
        if self._pub.get_subscription_count() < self._min_subscribers:
            return f'no subscriber on {self._pub.topic_name}'
        if self._verdict_sub is not None and self._verdict_sub.get_publisher_count() == 0:
            return (f'no publisher of {self._verdict_sub.topic_name} (stepped_sine.end_when_measured needs the '
                    'live analysis)')
        return ''

    def run(self) -> int:
        started = time.monotonic()
        while missing := self._missing_peer():
            if self._stop:
                return 0
            if time.monotonic() - started > self._startup_timeout_s:
                self.get_logger().error(f'{missing} after startup_timeout_s = {self._startup_timeout_s} s')
                return EXIT_RUNTIME_FAILURE
            self._service_responder.poll()
            time.sleep(0.02)
        # For the analysis, which reads the road's parameters when its service reply is lost
        # (see ParameterAnnouncer): announced before the first sample, so they come first.
        self._parameter_announcer.announce()
        realtime = enter_realtime(self, self._realtime_request)
        self._publish_until(self._preview_ns)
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
            verdicts = self._gate is not None and self._take_verdicts()
            if advanced or verdicts:
                self._publish_until(self._clock_ns + self._preview_ns)
            if self.done_publishing and self._clock_ns >= self._last_index * self._period_ns:
                break
            if clock.gone(self._clock_sub.get_publisher_count()):
                self.get_logger().info(f'{self._clock_sub.topic_name} stopped at {self._clock_ns * 1e-9:.6f} s: '
                                       'the plant has gone')
                break
            if self._diagnostics.due():
                self._diagnostics.publish(OK, 'publishing', [
                    ('samples_published', self._next_index), ('clock_s', f'{self._clock_ns * 1e-9:.6f}'),
                    ('profile', type(self._profile).__name__), *self._gate_status(), *realtime.status_values()],
                    stamp=self._clock_ns)
        self._parameter_announcer.announce()
        flush_publishers([self._pub, self._parameter_announcer.publisher], logger=self.get_logger())
        self.get_logger().info(f'road done: {self._next_index} samples published')
        if self._gate is not None:
            self.get_logger().info('dwells ran: ' + ', '.join(f'{f:g} Hz {d:.3f} s' for f, d in zip(
                self._profile.freqs_hz, self._profile.dwell_s)))
        return 0

    def _take_verdicts(self) -> bool:
        """Apply the analysis' new verdicts; True if the road may publish further."""
        gate, before = self._gate, self._gate.limit_ns
        while (msg := self._reader.take(self._verdict_sub)) is not None:
            published_ns = (self._next_index - 1) * self._period_ns
            too_late = gate.too_late
            if gate.take(stamp_to_ns(msg.header.stamp), stamp_to_ns(msg.time_ref), published_ns):
                self._profile = gate.profile
                self._set_last_index()
                i = int(self._profile.segment_index(stamp_to_ns(msg.time_ref) * 1e-9))
                self.get_logger().info(f'dwell at {self._profile.freqs_hz[i]:g} Hz ends at '
                                       f'{self._profile.starts_s[i + 1]:.3f} s ({msg.source})')
            elif gate.too_late > too_late:
                self.get_logger().error(f'verdict at {stamp_to_ns(msg.time_ref) * 1e-9:.3f} s on '
                                        f'{self._verdict_sub.topic_name} came after the road had published past '
                                        'its end: the dwell runs on')
        if not gate.open and self._verdict_sub.get_publisher_count() == 0:
            gate.open = True
            self.get_logger().warning(f'{self._verdict_sub.topic_name} has no publisher any more: the dwells from '
                                      f'{gate.judged_ns * 1e-9:.3f} s on run to their longest dwell_s')
        return gate.limit_ns != before

    def _gate_status(self) -> list:
        if self._gate is None:
            return []
        return [('dwell_verdicts', len(self._gate.verdicts_ns)), ('judged_to_s', f'{self._gate.judged_ns * 1e-9:.6f}'),
                ('verdicts_too_late', self._gate.too_late)]

    def _publish_until(self, until_ns: int) -> None:
        if self._gate is not None and self._gate.limit_ns is not None:
            until_ns = min(until_ns, self._gate.limit_ns)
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
