"""Controller node: answers every /plant/state with one /damper/command.

A thin shell around ControllerCore (law + transport delay): it reads the parameters,
takes states straight from the subscription through a wait set (no executor: the
rig's loop costs one round trip per control step), reads the states and writes the
commands in serialized form (wire.py: no message objects per step), and publishes
throttled /diagnostics. When several states are waiting (the plant in `realtime`
mode, controller behind), all go through the core so the delay line stays exact, and
only the newest is answered. A state that comes again unchanged (the plant re-sends its
first state when no answer came) gets the same answer again, without a second step.

    ros2 run skyhook_controller controller_node --ros-args -p law:=skyhook_on_off -p tau_s:=0.01
"""

from __future__ import annotations

import dataclasses
import json
import math
import time

from builtin_interfaces.msg import Time
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from skyhook_common import topics
from skyhook_common.messages import RejectCounter, joint_state_problem
from skyhook_common.node_support import (
    ERROR,
    OK,
    WARN,
    DiagnosticsPublisher,
    LiveParameters,
    ParameterAnnouncer,
    PeerWatch,
    enter_realtime,
    flush_publishers,
    refuse_unknown_parameters,
    run_node,
)
from skyhook_common.realtime import RealtimeOutcome, RealtimeRequest
from skyhook_common.ros import (
    DirectReader,
    PublisherCheck,
    ServiceResponder,
    drop_time_source_subscription,
    ignore,
    rig_qos,
    topic_wire,
)
from skyhook_common.sequence import OUT_OF_SEQUENCE, GridSequence
from skyhook_common.vehicle import vehicle_from
from skyhook_controller.compensation import CompensationConfig
from skyhook_controller.controller_core import OUT_OF_ORDER, REPEATED, ControllerCore
from skyhook_controller.delay_queue import DelayConfig
from skyhook_controller.laws import law_class
from skyhook_controller.parameters import CONTROLLER as PARAMETERS
from skyhook_controller.parameters import law_parameters

POLL_S = 0.05  # longest blocking wait, so a stop signal is seen promptly
#: no state for this long while one is held ahead of the stream: the gap before it was real
HELD_STATE_RELEASE_S = 0.5
AGE_SAMPLE_MASK = 63  # measure the age of every 64th answered state (one /clock take each)


class ControllerNode(Node):
    """Declares the parameters, the state subscription, command and diagnostics publishers.

    Args:
        stop: the stop flag set by SIGINT/SIGTERM (node_support.StopFlag).
    Raises:
        ParameterError: a parameter is invalid (the message names it and its range).
    """

    def __init__(self, stop):
        super().__init__('controller')
        drop_time_source_subscription(self)
        self._stop = stop
        p = PARAMETERS.declare(self)
        self.vehicle = vehicle_from(p)
        cls = law_class(p['law'])
        law_spec = law_parameters(p['law'], cls)
        self.law_values = law_spec.declare(self)
        refuse_unknown_parameters(self)
        self.law = cls(self.vehicle, **self.law_values)
        self.delay = DelayConfig(tau_s=p['tau_s'], period_s=p['period_s'], applies_to=p['delay_applies_to'],
                                 initial_command=p['initial_command'], jitter_s=p['delay_jitter_s'],
                                 drop_probability=p['delay_drop_probability'], seed=p['delay_seed'])
        self.min_command_subscribers = p['min_command_subscribers']
        self.answer_every_state = p['answer_every_state']
        self.command_match_timeout_s = p['command_match_timeout_s']
        self.first_command_of_run = True
        diagnostics_period_s = p['diagnostics_period_s']
        self.realtime_request = RealtimeRequest.from_parameters(p)
        self.realtime = RealtimeOutcome()
        self.compensation = CompensationConfig.from_parameters(p)
        self.core = ControllerCore(self.law, self.vehicle, self.delay, p['restart_jump_back_s'], self.compensation)
        # the plant's grid: a state stamped elsewhere is rejected without displacing the run's own
        self.state_sequence = GridSequence(round(p['period_s'] * 1e9))
        self.restart_jump_back_ns = round(p['restart_jump_back_s'] * 1e9)
        if self.delay.rounding_warning:
            self.get_logger().warning(self.delay.rounding_warning)

        self.state_sub = self.create_subscription(JointState, topics.relative(topics.PLANT_STATE), ignore, rig_qos(),
                                                  raw=True)
        self.command_pub = self.create_publisher(JointState, topics.relative(topics.DAMPER_COMMAND), rig_qos())
        self.diagnostics_pub = DiagnosticsPublisher(self, 'skyhook_controller: controller', diagnostics_period_s)
        self.service_responder = ServiceResponder(self)
        self.parameter_announcer = ParameterAnnouncer(self)
        self.live_changes: list[str] = []
        self.live_change_log: list[dict] = []     # {'from_ns': first state it acts on, 'values': {...}}
        self.live_parameters = LiveParameters(self, (PARAMETERS, law_spec), self.apply_live)
        measure_age = p['measure_state_age']
        self.clock_sub = (self.create_subscription(Clock, topics.CLOCK, ignore,
                                                   QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
                          if measure_age else None)
        self.publisher_check = PublisherCheck(self)      # a second plant: reported, exit 4 at the end
        self.publisher_check.watch(self.state_sub)
        self.reader = DirectReader(self, [self.state_sub], self.publisher_check)
        self.plant_watch = PeerWatch(p['plant_gone_timeout_s'], p['plant_silent_timeout_s'])

        self.state_wire = topic_wire(topics.PLANT_STATE)
        self.command_wire = topic_wire(topics.DAMPER_COMMAND)
        self.rejects = RejectCounter()
        self.received = 0
        self.sent = 0
        self.superseded = 0
        self.repeated = 0
        self.restarts = 0
        self.last_answer = None             # the last answer sent (a re-sent state gets this object again)
        self.clock_ns = None
        self.age_last_s = math.nan
        self.age_max_s = 0.0
        self.get_logger().info(
            f'controller ready: law {self.law.describe()}, tau {self.delay.tau_s:g} s (effective '
            f'{self.delay.effective_tau_s:g} s = {self.delay.delay_periods} periods of {self.delay.period_s:g} s), '
            f'delay applies to {self.delay.applies_to}, initial command {self.delay.initial_command}, '
            f'compensation {self.core.compensation_description()}')

    def run(self) -> int:
        """Answer states until SIGINT/SIGTERM or the plant has gone; exit status 0 (4: a second publisher)."""
        self.realtime = enter_realtime(self, self.realtime_request)
        take = self.reader.take
        sub = self.state_sub
        wait = self.reader.wait
        stop = self._stop
        process = self.process
        end_reason = ''
        plant = self.plant_watch
        services = self.service_responder
        while not stop:
            raw = take(sub)
            if raw is None:                 # idle (every step in lockstep): housekeeping
                if self.state_sequence.held and plant.silent_for_s() > HELD_STATE_RELEASE_S:
                    self.release_held_state()
                services.poll()
                if self.diagnostics_pub.due():
                    self.publish_diagnostics()
                if plant.gone(sub.get_publisher_count()):
                    end_reason = f'no plant on {sub.topic_name} for {plant.silent_for_s():.1f} s'
                    break
                wait(POLL_S)
                continue
            plant.seen()
            answer = process(raw)
            if self.answer_every_state:     # a bag played in bursts: every state gets its answer
                if answer is not None:
                    self.publish_command(*answer)
                continue
            raw = take(sub)
            while raw is not None:          # realtime plant, controller behind: newest wins
                newer = process(raw)
                if newer is not None:
                    if answer is not None and newer is not answer:   # a repeated state is not a newer one
                        self.superseded += 1
                    answer = newer
                raw = take(sub)
            if answer is not None:
                self.publish_command(*answer)
        for stamp_ns, state in self.state_sequence.drop_held():   # stamped where the plant never came
            self.reject(OUT_OF_SEQUENCE, stamp_ns, state)
        self.publish_diagnostics()
        # What the recorder and the analysis have not acknowledged yet must not go with this process.
        flush_publishers([self.command_pub, self.diagnostics_pub.publisher], logger=self.get_logger())
        status = self.publisher_check.exit_code(0)
        self.get_logger().info(f'controller done ({end_reason or "stopped by " + stop.signal_name}): '
                               f'{self.received} states, {self.sent} commands, {self.superseded} superseded, '
                               f'{self.rejects.total} rejected{self.publisher_check.closing_note(status)}')
        return status

    def process(self, raw: bytes):
        """Run one serialized state through the core: (stamp_ns, F, vr), or None if rejected."""
        self.received += 1
        state = self.state_wire.parse(raw)
        if state is None:                   # not the plant's canonical layout: check it field by field
            try:
                msg = deserialize_message(raw, JointState)
            except Exception:  # noqa: BLE001 - any undecodable payload is one rejection
                return self.reject('undecodable', -1, f'{len(raw)} bytes')
            state = self.check(msg)
            if state is None:
                return None
        stamp_ns, x1, x2, v1, v2 = state
        total = x1 + x2 + v1 + v2           # NaN or inf in any value makes this test fail
        if total - total != 0.0:
            return self.reject('not_finite', stamp_ns, state)
        sequence = self.state_sequence
        if sequence.last_ns is not None and stamp_ns < sequence.last_ns - self.restart_jump_back_ns:
            sequence.reset()                # a new run (the core restarts its law and queue)
        offered = sequence.offer(stamp_ns, state)
        for stamp, rejected, reason in offered.rejected:
            self.reject(reason, stamp, rejected)
        if offered.repeated:
            return self.answer(state)
        answer = None
        for _, admitted in offered.admitted:   # more than one after a gap: the newest is answered
            if answer is not None:
                self.superseded += 1
            answer = self.answer(admitted)
        return answer

    def release_held_state(self) -> None:
        """The plant's states stalled behind a held one: the gap before it was real (a state
        lost or garbled), so answer it; in lockstep the plant waits for that answer."""
        answer = None
        for _, admitted in self.state_sequence.release_next():
            answer = self.answer(admitted)
        if answer is not None:
            self.publish_command(*answer)

    def answer(self, state):
        """The core's answer to an admitted state: (stamp_ns, F, vr), or None."""
        stamp_ns, x1, x2, v1, v2 = state
        command, event = self.core.respond(stamp_ns, x1, v1, x2, v2)
        if event is not None:
            if event == OUT_OF_ORDER:
                return self.reject(OUT_OF_ORDER, stamp_ns, state)
            if event == REPEATED:
                self.repeated += 1          # the plant re-sent a state: the same answer again
                return self.last_answer
            self.restarted(stamp_ns)
        self.last_answer = answer = (stamp_ns, *command)
        return answer

    def apply_live(self, values: dict) -> None:
        """A `ros2 param set` of tau_s, initial_command or law parameters: from the next state on.

        Raises:
            ParameterError: the new values do not make a valid delay or law (nothing changes).
        """
        delay = law = None
        delay_values = {k: v for k, v in values.items() if k in ('tau_s', 'initial_command')}
        law_values = {k: v for k, v in values.items() if k not in delay_values}
        if delay_values:
            delay = dataclasses.replace(self.delay, **delay_values)
        if law_values:
            law = type(self.law)(self.vehicle, **{**self.law_values, **law_values})
        self.core.retune(law=law, delay=delay)
        if delay is not None:
            self.delay = delay
            if delay.rounding_warning:
                self.get_logger().warning(delay.rounding_warning)
        if law is not None:
            self.law = law
            self.law_values.update(law_values)
        text = ', '.join(f'{k} = {v!r}' for k, v in values.items())
        last = self.core.last_stamp_ns
        when = f'from the state after t = {last * 1e-9:.6f} s' if last is not None else 'from the first state'
        self.live_changes.append(f'{text} {when}')
        self.live_change_log.append({'from_ns': last + round(self.delay.period_s * 1e9) if last is not None else 0,
                                     'values': dict(values)})
        self.get_logger().info(f'live change: {text}, {when}: {self.core.describe()}')
        self.publish_diagnostics()     # at once: the analysis ends its dwell there

    def restarted(self, stamp_ns: int) -> None:
        """Sim time jumped back by more than restart_jump_back_s: a new run (plant restarted, replay)."""
        self.restarts += 1
        self.first_command_of_run = True
        self.get_logger().warning(
            f'state stamp jumped back from {self.core.restarted_from_ns * 1e-9:.6f} s to {stamp_ns * 1e-9:.6f} s: '
            'new run, law and delay queue restarted (initial command until the queue has filled again)')

    def check(self, msg):
        """(stamp_ns, x1, x2, v1, v2) of a deserialized state, or None (rejected)."""
        stamp = msg.header.stamp
        stamp_ns = stamp.sec * 1_000_000_000 + stamp.nanosec
        problem = joint_state_problem(msg, topics.STATE_JOINTS, ('position', 'velocity'), check_finite=False)
        if problem is not None:
            return self.reject(problem, stamp_ns, (list(msg.name), list(msg.position), list(msg.velocity)))
        (x1, x2), (v1, v2) = msg.position, msg.velocity
        return stamp_ns, x1, x2, v1, v2

    def reject(self, reason: str, stamp_ns: int, detail) -> None:
        """Count a rejected state (throttled log line); None: it gets no command."""
        if self.rejects.reject(topics.PLANT_STATE, reason, time.monotonic()):
            self.get_logger().warning(
                f'rejected a {self.state_sub.topic_name} message ({reason}, stamp {stamp_ns} ns, content {detail}); '
                f'{self.rejects.total} rejected so far')
        return None

    def publish_command(self, stamp_ns: int, force_n: float, vr_mps: float) -> None:
        """Publish (F, vr) stamped with the answered state's stamp."""
        if self.first_command_of_run:
            self.first_command_of_run = False
            self.wait_for_command_readers()
            self.parameter_announcer.announce()   # for the analysis (see ParameterAnnouncer)
        self.command_pub.publish(self.command_wire.encode(stamp_ns, force_n, vr_mps))
        self.sent += 1
        if self.clock_sub is not None and not self.sent & AGE_SAMPLE_MASK:
            self._measure_age(stamp_ns)

    def wait_for_command_readers(self) -> None:
        """Before a run's first command: wait until min_command_subscribers readers are matched.

        DDS matches each writer with each reader on its own: a reader that already sees
        this writer (the plant, a recorder) may not yet be matched by it, and what the
        writer sends before that match never reaches the reader.
        """
        deadline = time.monotonic() + self.command_match_timeout_s
        while (matched := self.command_pub.get_subscription_count()) < self.min_command_subscribers:
            if self._stop or time.monotonic() > deadline:
                self.get_logger().warning(
                    f'{matched} of min_command_subscribers = {self.min_command_subscribers} readers of '
                    f'{self.command_pub.topic_name} matched after command_match_timeout_s = '
                    f'{self.command_match_timeout_s} s: sending anyway')
                return
            time.sleep(0.005)

    def _measure_age(self, stamp_ns: int) -> None:
        """Age of the state just answered: newest /clock minus its stamp, s (realtime runs).

        In lockstep the plant waits for the answer, so the age is 0; in realtime mode it
        is how far sim time had moved on when the command went out.
        """
        clock = self.reader.take(self.clock_sub)
        if clock is not None:
            self.clock_ns = clock.clock.sec * 1_000_000_000 + clock.clock.nanosec
        if self.clock_ns is not None:
            age = max(0, self.clock_ns - stamp_ns) * 1e-9
            self.age_last_s = age
            if age > self.age_max_s:
                self.age_max_s = age

    def status_values(self) -> list[tuple[str, str]]:
        """Diagnostics key/values: law, delay (configured, effective), queue, counts."""
        delay = self.delay
        values = [
            ('law', self.law.describe()),
            ('delay_applies_to', delay.applies_to),
            ('tau_configured_s', repr(delay.tau_s)),
            ('tau_effective_s', repr(delay.effective_tau_s)),
            ('delay_periods', delay.delay_periods),
            ('period_s', repr(delay.period_s)),
            ('initial_command', delay.initial_command),
            ('compensation', self.core.compensation_description()),
            ('queue_depth', len(self.core.queue)),
            ('states_received', self.received),
            ('commands_sent', self.sent),
            ('command_subscribers', self.command_pub.get_subscription_count()),
            ('initial_commands_sent', self.core.initial_commands),
            ('states_superseded', self.superseded),
            ('states_repeated', self.repeated),
            ('restarts', self.restarts),
            ('states_rejected', self.rejects.total),
            ('second_publishers', self.publisher_check.status_value),
            ('injected_drops', self.core.queue.dropped),
            ('state_age_last_s', repr(self.age_last_s)),
            ('state_age_max_s', repr(self.age_max_s)),
            ('live_changes', '; '.join(self.live_changes) or 'none'),
            ('live_changes_json', json.dumps(self.live_change_log, default=list)),
        ]
        return values + self.realtime.status_values() + self.rejects.as_key_values()

    def publish_diagnostics(self) -> None:
        level, message = OK, f'{self.sent} commands'
        if self.rejects.total:
            level, message = WARN, f'{self.sent} commands, {self.rejects.total} states rejected'
        if self.delay.rounding_warning:
            level, message = WARN, f'{message}; {self.delay.rounding_warning}'
        if self.publisher_check.topics:
            level, message = ERROR, f'{self.sent} commands; {self.publisher_check.message}'
        stamp = None
        if self.core.last_stamp_ns is not None:
            stamp = Time()
            stamp.sec, stamp.nanosec = divmod(self.core.last_stamp_ns, 1_000_000_000)
        self.diagnostics_pub.publish(level, message, self.status_values(), stamp)


def main(args=None):
    raise SystemExit(run_node(ControllerNode, args))


if __name__ == '__main__':
    main()
