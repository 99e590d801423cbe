"""Plant node: integrates the quarter car from /road/profile and owns sim time (/clock).

A thin shell around plant_loop.PlantLoop, whose stepping logic (lockstep, realtime,
fail-safe, re-send) it serves as the transport: serialized road samples and commands in,
state, clock and signals out, diagnostics and logs. docs/nodes/plant_node.md lists every parameter and topic.
"""

from __future__ import annotations

import json
import time

from rclpy.node import Node
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState, TimeReference

from skyhook_common.errors import EXIT_RUNTIME_FAILURE, ParameterError
from skyhook_common.messages import RejectCounter
from skyhook_common.node_support import (
    ERROR,
    OK,
    WARN,
    DiagnosticsPublisher,
    LiveParameters,
    ParameterAnnouncer,
    enter_realtime,
    flush_publishers,
    refuse_unknown_parameters,
    run_node,
)
from skyhook_common.observer_progress import ObserverProgress
from skyhook_common.realtime import RealtimeOutcome, RealtimeRequest
from skyhook_common.ros import (
    DirectReader,
    PublisherCheck,
    ServiceResponder,
    decode_joint_state,
    ignore,
    rig_qos,
    topic_wire,
)
from skyhook_common.sequence import OUT_OF_SEQUENCE, GridSequence
from skyhook_common.stamps import set_stamp, stamp_to_ns
from skyhook_common.topics import (
    CLOCK,
    DAMPER_COMMAND,
    OBSERVER_PROGRESS,
    PLANT_SIGNALS,
    PLANT_STATE,
    ROAD_PROFILE,
    relative,
)
from skyhook_common.vehicle import vehicle_from
from skyhook_common.wire import ClockWire
from skyhook_plant.parameters import PLANT as PARAMETERS
from skyhook_plant.plant_core import PlantConfig, PlantCore, RoadSampleBuffer
from skyhook_plant.plant_loop import HOUSEKEEPING_MASK, PlantLoop


class PlantNode(Node):
    """The rig's plant: quarter car, road buffer, damper hold, sim clock."""

    def __init__(self, stop):
        super().__init__('plant')
        self._stop = stop
        if self.get_parameter('use_sim_time').value:
            raise ParameterError('use_sim_time', True, 'must be false for the plant: it publishes /clock')
        p = PARAMETERS.declare(self)
        refuse_unknown_parameters(self)
        vehicle = vehicle_from(p)
        config = PlantConfig(period_s=p['period_s'], substeps=p['substeps'], damper_mode=p['damper_mode'],
                             passive_zeta=p['passive_zeta'], fallback_zeta=p['fallback_zeta'])
        self._mode = p['mode']
        self._duration_s = p['duration_s']
        self._publish_signals = p['publish_signals']
        self._command_timeout_s = p['command_timeout_s']
        self._command_resend_s = p['command_resend_s']
        self._first_command_timeout_s = p['first_command_timeout_s']
        self._on_command_timeout = p['on_command_timeout']
        self._road_timeout_s = p['road_timeout_s']
        self._startup_timeout_s = p['startup_timeout_s']
        self._min_state_subscribers = p['min_state_subscribers']
        if self._min_state_subscribers < 0:
            self._min_state_subscribers = 0 if config.damper_mode == 'passive' else 1
        self._min_clock_subscribers = p['min_clock_subscribers']
        self._min_signals_subscribers = p['min_signals_subscribers']
        initial = list(p['initial_state'])
        if len(initial) != 4:
            raise ParameterError('initial_state', initial, 'must be 4 finite numbers [x1, v1, x2, v2]')
        self._summary_file = p['summary_file']
        self._realtime_request = RealtimeRequest.from_parameters(p)
        self._realtime = RealtimeOutcome()

        self._core = PlantCore(vehicle, config, initial)
        self._road = RoadSampleBuffer()
        self._road_sequence = GridSequence()     # the road's grid, from its first two samples
        self._rejects = RejectCounter()
        self._needs_command = config.damper_mode != 'passive'
        qos = rig_qos()
        history = rig_qos(p['history_depth'])
        self._clock_pub = self.create_publisher(Clock, CLOCK, history)
        self._state_pub = self.create_publisher(JointState, relative(PLANT_STATE), history)
        self._signals_pub = self.create_publisher(JointState, relative(PLANT_SIGNALS), history)
        # at most half the history behind, less the 256 steps between two looks at the observers
        self._observer_max_lag_s = min(p['observer_max_lag_s'],
                                       (p['history_depth'] // 2 - HOUSEKEEPING_MASK - 1) * config.period_s)
        self._observers = _ObserverWatch(self, p['observer_stall_timeout_s'])
        self._road_sub = self.create_subscription(JointState, relative(ROAD_PROFILE), ignore, qos, raw=True)
        self._command_sub = self.create_subscription(JointState, relative(DAMPER_COMMAND), ignore, qos, raw=True)
        self._publisher_check = PublisherCheck(self)      # a second road or controller: reported, exit 4 at the end
        self._publisher_check.watch(self._road_sub, self._command_sub)
        self._road_reader = DirectReader(self, [self._road_sub], self._publisher_check)
        self._command_reader = DirectReader(self, [self._command_sub], self._publisher_check)
        self._diagnostics = DiagnosticsPublisher(self, 'skyhook_plant: plant')
        self._service_responder = ServiceResponder(self)
        self._parameter_announcer = ParameterAnnouncer(self)
        self._live_changes: list[str] = []
        self._live_parameters = LiveParameters(self, (PARAMETERS,), self._apply_live)

        # Per-step messages go in and out as bytes (wire.py): no message objects per step.
        self._clock_wire = ClockWire(serialize_message(Clock()))
        self._state_wire = topic_wire(PLANT_STATE)
        self._pending_signals = None     # the last step's /plant/signals, sent after the next state
        self._signals_wire = topic_wire(PLANT_SIGNALS)
        self._road_wire = topic_wire(ROAD_PROFILE)
        self._command_wire = topic_wire(DAMPER_COMMAND)
        self._state_bytes = b''          # the last /plant/state sent, for a re-send
        self._loop = PlantLoop(
            self._core, self, stop, road=self._road, needs_command=self._needs_command,
            publish_signals=self._publish_signals, clock_every_n=p['clock_every_n'],
            command_timeout_s=self._command_timeout_s, first_command_timeout_s=self._first_command_timeout_s,
            command_resend_s=self._command_resend_s,
            road_timeout_s=self._road_timeout_s, stop_on_command_timeout=self._on_command_timeout == 'stop',
            rate_factor=p['rate_factor'], realtime_wait_fraction=p['realtime_command_wait'],
            observers=self._observers, observer_max_lag_s=max(0.0, self._observer_max_lag_s))
        self.get_logger().info(
            f'plant ready: mode={self._mode} damper_mode={config.damper_mode} h={config.period_s} s '
            f'substeps={config.substeps} c_min={vehicle.c_min:.3f} c_max={vehicle.c_max:.3f} N s/m')

    # ---- the loop (plant_loop.PlantLoop) ----------------------------------------

    def run(self) -> int:
        """Run until the duration, the end of the road, a stop signal or a failure."""
        loop = self._loop
        if not self._wait_for_graph():
            if not self._stop:
                return EXIT_RUNTIME_FAILURE
            loop.end_reason = f'stopped by {self._stop.signal_name} during start-up'
            self._finish(0, 0.0)
            return 0
        self._parameter_announcer.announce()      # for the analysis (see ParameterAnnouncer)
        self._realtime = enter_realtime(self, self._realtime_request)
        if self._realtime.fifo:
            loop.spin_s = 0.0
        wall_start = time.monotonic()
        end_ns = round(self._duration_s * 1e9) if self._duration_s > 0 else None
        status = self._publisher_check.exit_code(loop.run(end_ns, realtime=self._mode == 'realtime'))
        self._finish(status, time.monotonic() - wall_start)
        return status

    def _apply_live(self, values: dict) -> None:
        """A `ros2 param set` of fallback_zeta or command_timeout_s: from the next step on."""
        if 'fallback_zeta' in values:
            self._core.set_fallback_zeta(values['fallback_zeta'])
        if 'command_timeout_s' in values:
            self._command_timeout_s = self._loop.command_timeout_s = values['command_timeout_s']
        text = ', '.join(f'{k} = {v!r}' for k, v in values.items())
        self._live_changes.append(f'{text} at t = {self._core.time_ns * 1e-9:.6f} s')
        self.get_logger().info(f'live change: {text}, from the step at t = {self._core.time_ns * 1e-9:.6f} s on')

    # ---- PlantTransport over the ROS graph ----------------------------------------

    def publish_state(self, t_ns: int, state: tuple, with_clock: bool) -> None:
        if with_clock:
            self._clock_pub.publish(self._clock_wire.encode(t_ns))
        x1, v1, x2, v2 = state
        self._state_bytes = self._state_wire.encode(t_ns, x1, x2, v1, v2)
        self._state_pub.publish(self._state_bytes)
        self._publish_pending_signals()

    def resend_state(self, t_ns: int) -> None:
        self._state_pub.publish(self._state_bytes)

    def publish_clock(self, t_ns: int) -> None:
        self._clock_pub.publish(self._clock_wire.encode(t_ns))

    def publish_signals(self, t_ns: int, signals) -> None:
        self._pending_signals = self._signals_wire.encode(t_ns, *signals.as_tuple())

    def take_road(self, road: RoadSampleBuffer) -> None:
        take = self._road_reader.take
        sub = self._road_sub
        wire = self._road_wire
        sequence = self._road_sequence
        while (raw := take(sub)) is not None:
            sample, problem = decode_joint_state(wire, raw)
            if problem is not None:
                self.reject(ROAD_PROFILE, problem, sample[0])
                continue
            offered = sequence.offer(sample[0], sample[1:])
            for stamp_ns, (x_m, v_mps) in offered.admitted:
                road.append(stamp_ns, x_m, v_mps)
            for stamp_ns, _, reason in offered.rejected:
                self.reject(ROAD_PROFILE, reason, stamp_ns)
            if offered.repeated:
                self.reject(ROAD_PROFILE, 'stamp_not_increasing', sample[0])

    def take_command(self):
        while (raw := self._command_reader.take(self._command_sub)) is not None:
            command, problem = decode_joint_state(self._command_wire, raw)
            if problem is None:
                return command
            self.reject(DAMPER_COMMAND, problem, command[0])
        return None

    def wait_road(self, timeout_s: float) -> None:
        self._road_reader.wait(timeout_s)

    def wait_command(self, timeout_s: float) -> None:
        self._command_reader.wait(timeout_s)

    def road_source_gone(self) -> bool:
        return self._road_sub.get_publisher_count() == 0

    def report(self, event: str, t_ns: int) -> None:
        logger = self.get_logger()
        if event == 'resend':
            logger.warning(
                f'no answer to the state at t = {t_ns * 1e-9:.6f} s after command_resend_s = {self._command_resend_s} '
                "s: sent it again (the controller's command writer may not have matched this plant yet)")
        elif event in ('fallback', 'first_fallback'):
            limit = (f'first_command_timeout_s = {self._first_command_timeout_s}' if event == 'first_fallback'
                     else f'command_timeout_s = {self._command_timeout_s}')
            logger.error(
                f'no damper command for t = {t_ns * 1e-9:.6f} s within {limit} '
                f's: fail-safe damping zeta = {self._core.config.fallback_zeta} '
                f'({"carrying on" if self._on_command_timeout == "fallback" else "stopping"})')
            self._publish_diagnostics()
        elif event == 'resumed':
            logger.warning(f'damper commands are back at t = {t_ns * 1e-9:.6f} s: control resumed')
        elif event == 'observer_hold':
            name, lag_ns = self._loop.observer_lag
            logger.info(f'holding at t = {t_ns * 1e-9:.6f} s: observer {name} is {lag_ns * 1e-9:.3f} s behind '
                        f'(observer_max_lag_s = {self._observer_max_lag_s:g} s)')
        elif event == 'observer_lagging':
            name, lag_ns = self._loop.observer_lag
            logger.warning(f'observer {name} is {lag_ns * 1e-9:.3f} s behind at t = {t_ns * 1e-9:.6f} s (more than '
                           f'observer_max_lag_s = {self._observer_max_lag_s:g} s): it loses messages once '
                           f'{self._state_pub.topic_name} is history_depth messages ahead of it')
            self._publish_diagnostics()
        elif event == 'observer_caught_up':
            logger.info(f'the observers are within observer_max_lag_s again at t = {t_ns * 1e-9:.6f} s')
        elif event == 'road_timeout':
            logger.error(f'no road sample for t >= {t_ns * 1e-9:.6f} s within road_timeout_s = '
                         f'{self._road_timeout_s} s; stopping')

    def housekeeping(self) -> None:
        self._service_responder.poll()
        if self._diagnostics.due():
            self._publish_diagnostics()

    # ---- output -----------------------------------------------------------------

    def _publish_pending_signals(self) -> None:
        """Publish the previous step's signals, now that the controller has the new state.

        Only observers (recorder, analysis) read /plant/signals; sent here, their delivery
        overlaps the controller's answer instead of lengthening the lockstep round trip.
        """
        if self._pending_signals is not None:
            self._signals_pub.publish(self._pending_signals)
            self._pending_signals = None

    def reject(self, topic: str, reason: str, stamp_ns: int) -> None:
        if self._rejects.reject(topic, reason, time.monotonic()):
            resolved = {ROAD_PROFILE: self._road_sub, DAMPER_COMMAND: self._command_sub}.get(topic)
            self.get_logger().warning(f'rejected a {resolved.topic_name if resolved else topic} message ({reason}, '
                                      f'stamp {stamp_ns} ns); '
                                      f'{self._rejects.total} rejected so far')

    def _status_values(self):
        core, loop = self._core, self._loop
        values = [('step', core.step_index), ('sim_time_s', f'{core.time_ns * 1e-9:.6f}'), ('mode', self._mode),
                  ('damper_mode', core.config.damper_mode), ('fallback_active', loop.fallback)]
        values += sorted(loop.counts.items()) + [('road_spacing_changes', self._road.spacing_changes)]
        if loop.jitter.count:
            values += [('jitter_p50_s', f'{loop.jitter.percentile_s(50):.6f}'),
                       ('jitter_p99_s', f'{loop.jitter.percentile_s(99):.6f}'),
                       ('jitter_max_s', f'{loop.jitter.max_s:.6f}')]
        lag = loop.observer_lag
        values += [('slowest_observer', lag[0] if lag else 'none'),
                   ('observer_lag_s', f'{lag[1] * 1e-9:.6f}' if lag else '0'),
                   ('observer_hold_s', f'{loop.observer_hold_s:.3f}'),
                   ('observers_stalled', ' '.join(self._observers.progress.stalled) or 'none')]
        values += [('live_changes', '; '.join(self._live_changes) or 'none')]
        values += [('clock_publishers', self.count_publishers(self._clock_pub.topic_name)),
                   ('command_publishers', self._command_sub.get_publisher_count()),
                   ('second_publishers', self._publisher_check.status_value)]
        return values + self._realtime.status_values() + self._rejects.as_key_values()

    def _publish_diagnostics(self) -> None:
        loop = self._loop
        level, message = OK, 'running'
        if self._rejects.total or loop.counts['stale_commands'] or loop.counts['late_commands'] \
                or self._road.spacing_changes:
            level, message = WARN, 'running; some input rejected or late'
        if (commands := self._command_sub.get_publisher_count()) > 1:
            level, message = WARN, f'{commands} publishers on {self._command_sub.topic_name}'
        if loop.observer_lagging:
            level, message = WARN, (f'observer {loop.observer_lag[0]} {loop.observer_lag[1] * 1e-9:.3f} s behind: '
                                    'it may lose messages')
        if self.count_publishers(self._clock_pub.topic_name) > 1:
            level, message = ERROR, f'another node publishes {self._clock_pub.topic_name}: two sim clocks'
        if loop.fallback:
            level, message = ERROR, 'no damper commands: fail-safe damping active'
        if self._publisher_check.topics:
            level, message = ERROR, self._publisher_check.message
        stamp = Clock().clock
        set_stamp(stamp, loop.last_clock_ns)
        self._diagnostics.publish(level, message, self._status_values(), stamp)

    def _finish(self, status: int, wall_s: float) -> None:
        core, loop = self._core, self._loop
        for stamp_ns, _ in self._road_sequence.drop_held():     # stamped where the road never came
            self.reject(ROAD_PROFILE, OUT_OF_SEQUENCE, stamp_ns)
        sim_s = core.time_ns * 1e-9
        summary = {'status': status, 'end_reason': loop.end_reason, 'steps': core.step_index, 'sim_time_s': sim_s,
                   'wall_time_s': wall_s, 'steps_per_s': core.step_index / wall_s if wall_s > 0 else 0.0,
                   'mode': self._mode, 'damper_mode': core.config.damper_mode, **loop.counts,
                   'rejected': self._rejects.total, 'road_spacing_changes': self._road.spacing_changes,
                   'fallback_active': loop.fallback, 'scheduling': self._realtime.describe(),
                   'observer_hold_s': loop.observer_hold_s, 'observer_stalls': self._observers.progress.stalls,
                   'observers': self._observers.progress.names, 'second_publishers': self._publisher_check.topics}
        if loop.jitter.count:
            summary.update(jitter_p50_s=loop.jitter.percentile_s(50), jitter_p99_s=loop.jitter.percentile_s(99),
                           jitter_max_s=loop.jitter.max_s)
        self._publish_pending_signals()
        self._publish_diagnostics()
        self._parameter_announcer.announce()
        flush_publishers([self._clock_pub, self._state_pub, self._signals_pub, self._diagnostics.publisher,
                          self._parameter_announcer.publisher], logger=self.get_logger())
        second = self._publisher_check.closing_note(status)
        self.get_logger().info(f'plant done ({loop.end_reason}): {core.step_index} steps, {sim_s:.3f} s sim in '
                               f'{wall_s:.2f} s wall{second}; summary {json.dumps(summary)}')
        if self._summary_file:
            with open(self._summary_file, 'w', encoding='utf-8') as handle:
                json.dump(summary, handle, indent=2)

    def _wait_for_graph(self) -> bool:
        """Wait for the road, the controller and the state, clock and signals subscribers before step 0."""
        started = time.monotonic()
        while not self._stop:
            missing = []
            if self._road_sub.get_publisher_count() < 1:
                missing.append(f'a publisher on {self._road_sub.topic_name}')
            if self._needs_command and self._command_sub.get_publisher_count() < 1:
                missing.append(f'a controller publishing {self._command_sub.topic_name}')
            if self._state_pub.get_subscription_count() < self._min_state_subscribers:
                missing.append(f'{self._min_state_subscribers} subscriber(s) of {self._state_pub.topic_name}')
            if self._clock_pub.get_subscription_count() < self._min_clock_subscribers:
                missing.append(f'{self._min_clock_subscribers} subscriber(s) of {self._clock_pub.topic_name}')
            if self._publish_signals and self._signals_pub.get_subscription_count() < self._min_signals_subscribers:
                missing.append(f'{self._min_signals_subscribers} subscriber(s) of {self._signals_pub.topic_name}')
            if not missing:
                return True
            self._service_responder.poll()
            if time.monotonic() - started > self._startup_timeout_s:
                self.get_logger().error(f'start-up: still no {", ".join(missing)} after startup_timeout_s = '
                                        f'{self._startup_timeout_s} s')
                return False
            time.sleep(0.02)
        return False


class _ObserverWatch:
    """The observers' /rig/observer_progress reports, for the loop's back-pressure (ObserverWatch)."""

    def __init__(self, node: Node, stall_timeout_s: float):
        self.progress = ObserverProgress(stall_timeout_s)
        self._sub = node.create_subscription(TimeReference, relative(OBSERVER_PROGRESS), ignore, 10)
        self._reader = DirectReader(node, [self._sub])

    def refresh(self) -> None:
        now = time.monotonic()
        while (report := self._reader.take(self._sub)) is not None:
            self.progress.update(report.source, stamp_to_ns(report.header.stamp), now)

    def slowest(self, t_ns: int):
        return self.progress.slowest(t_ns, time.monotonic())

    def wait(self, timeout_s: float) -> None:
        self._reader.wait(timeout_s)


def main(args=None):
    raise SystemExit(run_node(PlantNode, args))


if __name__ == '__main__':
    main()
