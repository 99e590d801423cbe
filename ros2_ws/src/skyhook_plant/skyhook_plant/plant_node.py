"""Plant node: integrates the quarter car from /road/profile and owns sim time (/clock).

A thin shell around plant_core.PlantCore: it moves road samples into the road buffer,
publishes the state, waits for (lockstep) or picks up (realtime) the damper command,
and steps the core. docs/nodes/plant_node.md lists every parameter and topic.
"""

from __future__ import annotations

import json
import time

from rclpy.node import Node
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from skyhook_common.errors import ParameterError
from skyhook_common.messages import RejectCounter
from skyhook_common.node_support import (
    ERROR,
    EXIT_RUNTIME_FAILURE,
    OK,
    WARN,
    DiagnosticsPublisher,
    ParameterAnnouncer,
    flush_publishers,
    run_node,
)
from skyhook_common.ros import DirectReader, ServiceResponder, decode_joint_state, ignore, rig_qos, topic_wire
from skyhook_common.topics import CLOCK, DAMPER_COMMAND, PLANT_SIGNALS, PLANT_STATE, ROAD_PROFILE
from skyhook_common.vehicle import vehicle_from
from skyhook_common.wire import ClockWire
from skyhook_plant.parameters import PLANT as PARAMETERS
from skyhook_plant.plant_core import PlantConfig, PlantCore, RoadSampleBuffer
from skyhook_plant.timing import LatenessHistogram

POLL_S = 0.05  # longest blocking wait, so a stop signal is seen promptly


class PlantNode(Node):
    """The rig's plant: quarter car, road buffer, damper hold, sim clock."""

    def __init__(self, stop):
        super().__init__('plant')
        self._stop = stop
        if self.get_parameter('use_sim_time').value:
            raise ParameterError('use_sim_time', True, 'must be false for the plant: it publishes /clock')
        p = PARAMETERS.declare(self)
        vehicle = vehicle_from(p)
        config = PlantConfig(period_s=p['period_s'], substeps=p['substeps'], damper_mode=p['damper_mode'],
                             passive_zeta=p['passive_zeta'], fallback_zeta=p['fallback_zeta'])
        self._mode = p['mode']
        self._rate_factor = p['rate_factor']
        self._duration_s = p['duration_s']
        self._clock_every_n = p['clock_every_n']
        self._publish_signals = p['publish_signals']
        self._command_timeout_s = p['command_timeout_s']
        self._command_resend_s = p['command_resend_s']
        self._on_command_timeout = p['on_command_timeout']
        self._road_timeout_s = p['road_timeout_s']
        self._startup_timeout_s = p['startup_timeout_s']
        self._min_state_subscribers = p['min_state_subscribers']
        if self._min_state_subscribers < 0:
            self._min_state_subscribers = 0 if config.damper_mode == 'passive' else 1
        self._min_clock_subscribers = p['min_clock_subscribers']
        self._min_signals_subscribers = p['min_signals_subscribers']
        self._realtime_wait_fraction = p['realtime_command_wait']
        initial = list(p['initial_state'])
        if len(initial) != 4:
            raise ParameterError('initial_state', initial, 'must be 4 finite numbers [x1, v1, x2, v2]')
        self._summary_file = p['summary_file']

        self._core = PlantCore(vehicle, config, initial)
        self._road = RoadSampleBuffer()
        self._rejects = RejectCounter()
        self._needs_command = config.damper_mode != 'passive'
        qos = rig_qos()
        self._clock_pub = self.create_publisher(Clock, CLOCK, qos)
        self._state_pub = self.create_publisher(JointState, PLANT_STATE, qos)
        self._signals_pub = self.create_publisher(JointState, PLANT_SIGNALS, qos)
        self._road_sub = self.create_subscription(JointState, ROAD_PROFILE, ignore, qos, raw=True)
        self._command_sub = self.create_subscription(JointState, DAMPER_COMMAND, ignore, qos, raw=True)
        self._road_reader = DirectReader(self, [self._road_sub])
        self._command_reader = DirectReader(self, [self._command_sub])
        self._diagnostics = DiagnosticsPublisher(self, 'skyhook_plant: plant')
        self._service_responder = ServiceResponder(self)
        self._parameter_announcer = ParameterAnnouncer(self)

        # Per-step messages go in and out as bytes (wire.py): no message objects per step.
        self._clock_wire = ClockWire(serialize_message(Clock()))
        self._state_wire = topic_wire(PLANT_STATE)
        self._pending_signals = None     # the last step's /plant/signals, sent after the next state
        self._signals_wire = topic_wire(PLANT_SIGNALS)
        self._road_wire = topic_wire(ROAD_PROFILE)
        self._command_wire = topic_wire(DAMPER_COMMAND)
        self._clock_ns = 0
        self._fallback = False
        self._controller_seen_in_fallback = False
        self._counts = {'command_timeouts': 0, 'stale_commands': 0, 'fallback_steps': 0, 'late_commands': 0,
                        'missing_commands': 0, 'overruns': 0, 'road_underruns': 0, 'state_resends': 0,
                        'repeated_commands': 0}
        self._state_bytes = b''          # the last /plant/state sent, for a re-send
        self._answered_ns = None         # stamp of the last command taken, None before the first
        self._jitter = LatenessHistogram()
        self._end_reason = ''
        self.get_logger().info(
            f'plant ready: mode={self._mode} damper_mode={config.damper_mode} h={config.period_s} s '
            f'substeps={config.substeps} c_min={vehicle.c_min:.3f} c_max={vehicle.c_max:.3f} N s/m')

    # ---- the loop ---------------------------------------------------------------

    def run(self) -> int:
        """Run until the duration, the end of the road, a stop signal or a failure."""
        if not self._wait_for_graph():
            if not self._stop:
                return EXIT_RUNTIME_FAILURE
            self._end_reason = f'stopped by {self._stop.signal_name} during start-up'
            self._finish(0, 0.0)
            return 0
        self._parameter_announcer.announce()      # for the analysis (see ParameterAnnouncer)
        wall_start = time.monotonic()
        end_ns = round(self._duration_s * 1e9) if self._duration_s > 0 else None
        status = self._run_realtime(end_ns) if self._mode == 'realtime' else self._run_lockstep(end_ns)
        self._finish(status, time.monotonic() - wall_start)
        return status

    def _run_lockstep(self, end_ns) -> int:
        core = self._core
        while not self._stop:
            t_ns = core.time_ns
            if end_ns is not None and t_ns >= end_ns:
                self._publish_state(t_ns)
                self._end_reason = 'duration reached'
                return 0
            self._publish_state(t_ns)
            road_status = self._await_road(core.next_time_ns)
            if road_status is not None:
                return road_status
            hold = self._await_command(t_ns) if self._needs_command else core.damper_hold(None, None)
            if hold is None:
                if not self._stop:
                    return EXIT_RUNTIME_FAILURE
                break
            self._step(t_ns, hold)
        self._end_reason = f'stopped by {self._stop.signal_name}'
        return 0

    def _run_realtime(self, end_ns) -> int:
        core = self._core
        wall_period_s = core.config.period_s / self._rate_factor
        # Start the wall clock once the road's first samples are in and the diagnostics
        # path has run once (its first call imports and allocates), not before.
        road_status = self._await_road(core.next_time_ns)
        if road_status is not None:
            return road_status
        self._counts['road_underruns'] = 0
        self._publish_diagnostics()
        start = time.monotonic() + 0.01
        last_command = None
        last_command_wall = time.monotonic()
        while not self._stop:
            t_ns = core.time_ns
            deadline = start + core.step_index * wall_period_s
            self._jitter.add(_sleep_until(deadline))
            if end_ns is not None and t_ns >= end_ns:
                self._publish_state(t_ns)
                self._end_reason = 'duration reached'
                return 0
            self._drain_road()
            if not self._road.covers(core.next_time_ns):
                if self._road_source_gone():
                    self._publish_state(t_ns)
                    self._end_reason = 'road ended'
                    return 0
                self._counts['road_underruns'] += 1
            self._publish_state(t_ns)
            if self._needs_command:
                answer, newest = self._collect_commands(t_ns, deadline + self._realtime_wait_fraction * wall_period_s)
                if answer is None and newest is not None:
                    self._counts['late_commands'] += 1
                    answer = newest
                if answer is not None:
                    last_command = answer
                    last_command_wall = time.monotonic()
                elif last_command is not None:
                    self._counts['missing_commands'] += 1
                if time.monotonic() - last_command_wall > self._command_timeout_s:
                    if not self._fallback:
                        self._enter_fallback(t_ns)
                        if self._on_command_timeout == 'stop':
                            return EXIT_RUNTIME_FAILURE
                    last_command = None
                elif self._fallback and answer is not None:
                    self._leave_fallback(t_ns)
                hold = core.damper_hold(*(last_command or (None, None)), fallback=self._fallback)
            else:
                hold = core.damper_hold(None, None)
            self._step(t_ns, hold, realtime=True)
            if time.monotonic() > deadline + wall_period_s:
                self._counts['overruns'] += 1
        self._end_reason = f'stopped by {self._stop.signal_name}'
        return 0

    def _step(self, t_ns: int, hold, realtime: bool = False) -> None:
        core = self._core
        force, coeff = hold
        if self._publish_signals:
            road_x, road_v = self._road_at(t_ns * 1e-9, realtime)
            self._pending_signals = self._signals_wire.encode(t_ns, *core.signals(road_x, road_v, force,
                                                                                coeff).as_tuple())
        if self._fallback:
            self._counts['fallback_steps'] += 1
        road = self._road.evaluate if not realtime else self._road_clamped
        core.step(road, force, coeff)
        self._road.discard_before(core.time_ns)
        if core.step_index & 255 == 0:        # housekeeping, not every step
            self._service_responder.poll()
            if self._diagnostics.due():
                self._publish_diagnostics()

    # ---- road -------------------------------------------------------------------

    def _drain_road(self) -> None:
        take = self._road_reader.take
        sub = self._road_sub
        wire = self._road_wire
        while (raw := take(sub)) is not None:
            sample, problem = decode_joint_state(wire, raw)
            if problem is None:
                try:
                    self._road.append(*sample)
                    continue
                except ValueError:
                    problem = 'stamp_not_increasing'
            self._reject(ROAD_PROFILE, problem, sample[0])

    def _await_road(self, need_ns: int):
        """Wait until the road covers need_ns. None when it does, else the exit status."""
        self._drain_road()
        if self._road.last_stamp_ns is not None and self._road.last_stamp_ns >= need_ns:
            return None
        self._counts['road_underruns'] += 1
        started = time.monotonic()
        while not self._stop:
            self._road_reader.wait(POLL_S)
            self._drain_road()
            if self._road.last_stamp_ns is not None and self._road.last_stamp_ns >= need_ns:
                return None
            waited = time.monotonic() - started
            if self._road_source_gone() and waited > 0.5:
                self._end_reason = 'road ended'
                return 0
            if waited > self._road_timeout_s:
                self.get_logger().error(
                    f'no road sample for t >= {need_ns * 1e-9:.6f} s within road_timeout_s = '
                    f'{self._road_timeout_s} s; stopping')
                self._end_reason = 'road timeout'
                return EXIT_RUNTIME_FAILURE
        self._end_reason = f'stopped by {self._stop.signal_name}'
        return 0

    def _road_source_gone(self) -> bool:
        return self._road_sub.get_publisher_count() == 0

    def _road_at(self, t_s: float, realtime: bool):
        return self._road_clamped(t_s) if realtime else self._road.evaluate(t_s)

    def _road_clamped(self, t_s: float):
        """Realtime: the road, held at its last sample if the source fell behind."""
        road = self._road
        if road.last_stamp_ns is None:
            return 0.0, 0.0
        if t_s * 1e9 >= road.last_stamp_ns:
            return road.evaluate(road.last_stamp_ns * 1e-9)[0], 0.0
        return road.evaluate(max(t_s, road.first_stamp_ns * 1e-9))

    # ---- commands ---------------------------------------------------------------

    def _await_command(self, t_ns: int):
        """Lockstep: the damper hold answering state t_ns (or the fallback hold).

        Until the first command has come, the state is re-sent every command_resend_s:
        DDS matches each writer with each reader on its own, so the plant can see the
        controller's command writer before that writer sees the plant's reader, and a
        command written in between never arrives. The controller answers a re-sent
        (identical) state again; an answer that comes twice is counted and dropped.
        """
        core = self._core
        deadline = resend_at = None
        while True:
            msg = self._command_reader.take(self._command_sub)
            if msg is None:
                if self._fallback:
                    if self._controller_seen_in_fallback:
                        self._leave_fallback(t_ns)
                    return core.damper_hold(None, None, fallback=True)
                now = time.monotonic()
                if deadline is None:
                    deadline = now + self._command_timeout_s
                    if self._answered_ns is None and self._command_resend_s > 0:
                        resend_at = now + self._command_resend_s
                elif resend_at is not None and now >= resend_at and now < deadline:
                    self._resend_state(t_ns)
                    resend_at = now + self._command_resend_s
                if now >= deadline:
                    self._enter_fallback(t_ns)
                    if self._on_command_timeout == 'stop':
                        self._end_reason = 'command timeout'
                        return None
                    return core.damper_hold(None, None, fallback=True)
                if self._stop:
                    return None
                self._command_reader.wait(max(0.0, min(POLL_S, deadline - now,
                                                       (resend_at or deadline) - now)))
                continue
            command = self._check_command(msg)
            if command is None:
                continue
            stamp, force, vr = command
            if stamp == t_ns:
                if self._fallback:
                    self._leave_fallback(t_ns)
                self._answered_ns = t_ns
                return core.damper_hold(force, vr)
            if stamp == self._answered_ns:
                self._counts['repeated_commands'] += 1
            elif stamp < t_ns:
                self._counts['stale_commands'] += 1
                self._controller_seen_in_fallback = self._fallback
            else:
                self._reject(DAMPER_COMMAND, 'stamp_in_future', stamp)

    def _collect_commands(self, t_ns: int, until_wall_s: float):
        """Realtime: (command answering t_ns or None, newest other command or None)."""
        newest = None
        newest_stamp = -1
        while True:
            msg = self._command_reader.take(self._command_sub)
            if msg is None:
                remaining = until_wall_s - time.monotonic()
                if remaining <= 0:
                    return None, newest
                self._command_reader.wait(remaining)
                continue
            command = self._check_command(msg)
            if command is None:
                continue
            stamp, force, vr = command
            if stamp == t_ns:
                return (force, vr), None
            if stamp > t_ns:
                self._reject(DAMPER_COMMAND, 'stamp_in_future', stamp)
            elif stamp > newest_stamp:
                newest, newest_stamp = (force, vr), stamp

    def _check_command(self, raw: bytes):
        """(stamp ns, F, vr) of a serialized command, or None (rejected, counted)."""
        command, problem = decode_joint_state(self._command_wire, raw)
        if problem is None:
            return command
        self._reject(DAMPER_COMMAND, problem, command[0])
        return None

    def _resend_state(self, t_ns: int) -> None:
        self._state_pub.publish(self._state_bytes)
        self._counts['state_resends'] += 1
        self.get_logger().warn(
            f'no answer to the state at t = {t_ns * 1e-9:.6f} s after command_resend_s = {self._command_resend_s} s: '
            f'sent it again (the controller\'s command writer may not have matched this plant yet)')

    def _enter_fallback(self, t_ns: int) -> None:
        self._fallback = True
        self._controller_seen_in_fallback = False
        self._counts['command_timeouts'] += 1
        self.get_logger().error(
            f'no damper command for t = {t_ns * 1e-9:.6f} s within command_timeout_s = {self._command_timeout_s} s: '
            f'fail-safe damping zeta = {self._core.config.fallback_zeta} '
            f'({"carrying on" if self._on_command_timeout == "fallback" else "stopping"})')
        self._publish_diagnostics()

    def _leave_fallback(self, t_ns: int) -> None:
        self._fallback = False
        self._controller_seen_in_fallback = False
        self.get_logger().warn(f'damper commands are back at t = {t_ns * 1e-9:.6f} s: control resumed')

    # ---- output -----------------------------------------------------------------

    def _publish_state(self, t_ns: int) -> None:
        core = self._core
        if core.step_index % self._clock_every_n == 0:
            self._clock_ns = t_ns
            self._clock_pub.publish(self._clock_wire.encode(t_ns))
        x1, v1, x2, v2 = core.state
        self._state_bytes = self._state_wire.encode(t_ns, x1, x2, v1, v2)
        self._state_pub.publish(self._state_bytes)
        self._publish_pending_signals()

    def _publish_pending_signals(self) -> None:
        """Publish the previous step's signals, now that the controller has the new state.

        Only observers (recorder, analysis) read /plant/signals; sent here, their delivery
        overlaps the controller's answer instead of lengthening the lockstep round trip.
        """
        if self._pending_signals is not None:
            self._signals_pub.publish(self._pending_signals)
            self._pending_signals = None

    def _reject(self, topic: str, reason: str, stamp_ns: int) -> None:
        if self._rejects.reject(topic, reason, time.monotonic()):
            self.get_logger().warn(f'rejected a {topic} message ({reason}, stamp {stamp_ns} ns); '
                                   f'{self._rejects.total} rejected so far')

    def _status_values(self):
        core = self._core
        values = [('step', core.step_index), ('sim_time_s', f'{core.time_ns * 1e-9:.6f}'), ('mode', self._mode),
                  ('damper_mode', core.config.damper_mode), ('fallback_active', self._fallback)]
        values += sorted(self._counts.items()) + [('road_spacing_changes', self._road.spacing_changes)]
        if self._jitter.count:
            values += [('jitter_p50_s', f'{self._jitter.percentile_s(50):.6f}'),
                       ('jitter_p99_s', f'{self._jitter.percentile_s(99):.6f}'),
                       ('jitter_max_s', f'{self._jitter.max_s:.6f}')]
        values += [('clock_publishers', self.count_publishers(CLOCK)),
                   ('command_publishers', self._command_sub.get_publisher_count())]
        return values + self._rejects.as_key_values()

    def _publish_diagnostics(self) -> None:
        level, message = OK, 'running'
        if self._rejects.total or self._counts['stale_commands'] or self._counts['late_commands'] \
                or self._road.spacing_changes:
            level, message = WARN, 'running; some input rejected or late'
        if self._command_sub.get_publisher_count() > 1:
            level, message = WARN, f'{self._command_sub.get_publisher_count()} publishers on {DAMPER_COMMAND}'
        if self.count_publishers(CLOCK) > 1:
            level, message = ERROR, f'another node publishes {CLOCK}: two sim clocks'
        if self._fallback:
            level, message = ERROR, 'no damper commands: fail-safe damping active'
        stamp = Clock().clock
        stamp.sec, stamp.nanosec = divmod(self._clock_ns, 1_000_000_000)
        self._diagnostics.publish(level, message, self._status_values(), stamp)

    def _finish(self, status: int, wall_s: float) -> None:
        core = self._core
        sim_s = core.time_ns * 1e-9
        summary = {'status': status, 'end_reason': self._end_reason, 'steps': core.step_index, 'sim_time_s': sim_s,
                   'wall_time_s': wall_s, 'steps_per_s': core.step_index / wall_s if wall_s > 0 else 0.0,
                   'mode': self._mode, 'damper_mode': core.config.damper_mode, **self._counts,
                   'rejected': self._rejects.total, 'road_spacing_changes': self._road.spacing_changes,
                   'fallback_active': self._fallback}
        if self._jitter.count:
            summary.update(jitter_p50_s=self._jitter.percentile_s(50), jitter_p99_s=self._jitter.percentile_s(99),
                           jitter_max_s=self._jitter.max_s)
        self._publish_pending_signals()
        self._publish_diagnostics()
        self._parameter_announcer.announce()
        flush_publishers([self._clock_pub, self._state_pub, self._signals_pub, self._diagnostics.publisher,
                          self._parameter_announcer.publisher], logger=self.get_logger())
        self.get_logger().info(f'plant done ({self._end_reason}): {core.step_index} steps, {sim_s:.3f} s sim in '
                               f'{wall_s:.2f} s wall; summary {json.dumps(summary)}')
        if self._summary_file:
            with open(self._summary_file, 'w', encoding='utf-8') as handle:
                json.dump(summary, handle, indent=2)

    def _wait_for_graph(self) -> bool:
        """Wait for the road, the controller and the state, clock and signals subscribers before step 0."""
        started = time.monotonic()
        while not self._stop:
            missing = []
            if self._road_sub.get_publisher_count() < 1:
                missing.append(f'a publisher on {ROAD_PROFILE}')
            if self._needs_command and self._command_sub.get_publisher_count() < 1:
                missing.append(f'a controller publishing {DAMPER_COMMAND}')
            if self._state_pub.get_subscription_count() < self._min_state_subscribers:
                missing.append(f'{self._min_state_subscribers} subscriber(s) of {PLANT_STATE}')
            if self._clock_pub.get_subscription_count() < self._min_clock_subscribers:
                missing.append(f'{self._min_clock_subscribers} subscriber(s) of {CLOCK}')
            if self._publish_signals and self._signals_pub.get_subscription_count() < self._min_signals_subscribers:
                missing.append(f'{self._min_signals_subscribers} subscriber(s) of {PLANT_SIGNALS}')
            if not missing:
                return True
            self._service_responder.poll()
            if time.monotonic() - started > self._startup_timeout_s:
                self.get_logger().error(f'start-up: still no {", ".join(missing)} after startup_timeout_s = '
                                        f'{self._startup_timeout_s} s')
                return False
            time.sleep(0.02)
        return False


def _sleep_until(deadline_s: float) -> float:
    """Sleep, then spin for the last 0.3 ms; returns how late we woke up, s."""
    remaining = deadline_s - time.monotonic()
    if remaining > 0.0003:
        time.sleep(remaining - 0.0003)
    while (now := time.monotonic()) < deadline_s:
        pass
    return now - deadline_s


def main(args=None):
    raise SystemExit(run_node(PlantNode, args))


if __name__ == '__main__':
    main()
