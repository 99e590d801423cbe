"""The controller's per-step logic: law + transport delay + initial command (no rclpy).

`ControllerCore.step(stamp_ns, x1, v1, x2, v2)` is what the offline discretized rig does
at each step: one state in, one command (F in N, vr in m/s) out. `respond` adds the
rules for the states a live controller also gets: the plant's re-send of a state (the
same answer again), a stamp that is not newer (rejected), and sim time jumping back by
more than restart_jump_back_s (a new run: law and queue restarted).

Delay models (with the plant's damper_mode):
    paper        delay_applies_to=relative_velocity, plant force:  F(t) = c(s(t)) vr(t - tau)
    force        delay_applies_to=command,           plant force:  F(t) = c(s(t - tau)) vr(t - tau)
    coefficient  delay_applies_to=command,  plant semi_active:     F(t) = c(s(t - tau)) vr(t)

Delay compensation (compensation.py, off by default): `predictor` runs the law on the
state predicted at the time its command acts (command delay model only); `phase_lead`
leads the delayed relative velocity (paper model) or the velocities the law sees
(command model). Without compensation `step` is the plain path, unchanged; with it the
core binds `step` to the compensated one at construction.
"""

from __future__ import annotations

from skyhook_common.errors import ParameterError
from skyhook_common.vehicle import QuarterCarParams
from skyhook_controller.compensation import CompensationConfig, PhaseLead, StatePredictor
from skyhook_controller.delay_queue import DelayConfig, DelayQueue, StampOrderError
from skyhook_controller.laws import Law

REPEATED = 'repeated'
RESTARTED = 'restarted'
OUT_OF_ORDER = 'stamp_not_increasing'


class ControllerCore:
    """One state in, one damper command out, with the configured law and delay.

    Args:
        law: the control law (see laws.py).
        vehicle: vehicle parameters (c_min, c_max for the initial command).
        delay: the transport delay configuration.
        restart_jump_back_s: a state stamped more than this before the previous one
            starts a new run (respond).
        compensation: the delay compensation (default none; compensation.py).
    Raises:
        ParameterError: delay_applies_to = relative_velocity with a law whose output is a
            force (the paper's model needs a coefficient to multiply the delayed vr); a
            compensation the delay configuration cannot serve (CompensationConfig.check).
    """

    def __init__(self, law: Law, vehicle: QuarterCarParams, delay: DelayConfig, restart_jump_back_s: float = 1.0,
                 compensation: CompensationConfig | None = None):
        if delay.applies_to == 'relative_velocity' and law.output != 'coefficient':
            raise ParameterError('delay_applies_to', delay.applies_to,
                                 f"needs a law with coefficient output ('{law.name}' gives a force); use 'command'")
        compensation = compensation or CompensationConfig()
        compensation.check(delay)
        self.compensation = compensation
        self.law = law
        self.vehicle = vehicle
        self.delay = delay
        self.queue = DelayQueue.from_config(delay)
        self._law_command = law.command
        self._coefficient_law = law.output == 'coefficient'
        self._delay_command = delay.applies_to == 'command'
        self._passthrough = delay.effective_tau_ns == 0 and not delay.jitter_periods and not delay.drop_probability
        self._initial_coeff = _initial_coefficient(vehicle, delay.initial_command)
        self._last_stamp_ns: int | None = None
        self._restart_jump_ns = round(restart_jump_back_s * 1e9)
        self._last_state = None          # the last state answered, and its answer (for a re-send)
        self._last_answer = None
        self.steps = 0
        self.initial_commands = 0
        self.restarted_from_ns: int | None = None   # the stamp sim time jumped back from, at the last restart
        self.predictor: StatePredictor | None = None
        self._leads: tuple[PhaseLead, ...] = ()
        self._tau_ns = delay.effective_tau_ns
        if compensation.enabled and delay.delay_periods:     # tau = 0: nothing to compensate
            if compensation.kind == 'predictor':
                self.predictor = StatePredictor(vehicle, delay.period_ns, delay.delay_periods, compensation,
                                                self._initial_coeff)
                self.step = self._step_predicted
            else:
                lead = (delay.effective_tau_s, delay.period_s, compensation.lead_pole_ratio)
                self._leads = (PhaseLead(*lead), PhaseLead(*lead))
                self.step = self._step_lead_command if self._delay_command else self._step_lead_relative_velocity

    def compensation_description(self) -> str:
        """The compensation that runs, e.g. 'predictor(road=zero, damper_mode=force, substeps=2)'."""
        inactive = self.compensation.enabled and not self.delay.delay_periods
        return self.compensation.describe() + (' (inactive: tau = 0)' if inactive else '')

    def describe(self) -> str:
        """One line: the law, the delay that runs and the compensation."""
        delay = self.delay
        return (f'law {self.law.describe()}, tau {delay.effective_tau_s:g} s ({delay.delay_periods} periods), '
                f'delay applies to {delay.applies_to}, compensation {self.compensation_description()}')

    def retune(self, law: Law | None = None, delay: DelayConfig | None = None) -> None:
        """From the next state on, a new law (same kind, its history fresh) or a new tau or
        initial command.

        The entries already in the delay queue keep their release times, as on a real
        link: after a shorter tau what is in flight is released at once (the newest due
        wins), after a longer one the last released value is held until the first new
        entry is due (from tau = 0 on, the initial command fills that gap).

        Raises:
            ParameterError: tau changes while a compensation runs (its model is built for
                one tau); nothing changes then.
        """
        if delay is not None and self.compensation.enabled and delay.effective_tau_ns != self.delay.effective_tau_ns:
            raise ParameterError('tau_s', delay.tau_s, f'cannot change at run time with compensation '
                                 f'{self.compensation.kind} (its model is built for one tau)')
        if law is not None:
            self.law = law
            self._law_command = law.command
        if delay is not None:
            self.delay = delay
            self.queue.delay_ns = delay.effective_tau_ns
            self._tau_ns = delay.effective_tau_ns
            self._passthrough = delay.effective_tau_ns == 0 and not delay.jitter_periods and not delay.drop_probability
            self._initial_coeff = _initial_coefficient(self.vehicle, delay.initial_command)

    @property
    def last_stamp_ns(self) -> int | None:
        return self._last_stamp_ns

    def reset(self) -> None:
        """Start afresh (a new run): empty queue (jitter and drop draws from the seed
        again), the law's history forgotten, any stamp accepted next."""
        self.law.reset()
        self.queue = DelayQueue.from_config(self.delay)
        self._last_stamp_ns = None
        if self.predictor is not None:
            self.predictor.reset()
        for lead in self._leads:
            lead.reset()

    def respond(self, stamp_ns: int, x1: float, v1: float, x2: float, v2: float):
        """(command, event) for a state as a live controller gets it.

        command is (F N, vr m/s), or None when the state is rejected; event is None for an
        ordinary step, REPEATED for the last state again (its answer again), RESTARTED
        when sim time jumped back by more than restart_jump_back_s (a new run: `reset`,
        then the step), OUT_OF_ORDER for any other stamp that is not newer (no answer).
        """
        state = (stamp_ns, x1, v1, x2, v2)
        try:
            answer = self.step(stamp_ns, x1, v1, x2, v2)
            event = None
        except StampOrderError:
            if state == self._last_state:   # same stamp and values (not bytes: padding may differ)
                return self._last_answer, REPEATED
            last = self._last_stamp_ns
            if stamp_ns >= last - self._restart_jump_ns:
                return None, OUT_OF_ORDER
            self.reset()
            self.restarted_from_ns = last
            answer = self.step(stamp_ns, x1, v1, x2, v2)
            event = RESTARTED
        self._last_state = state
        self._last_answer = answer
        return answer, event

    def step(self, stamp_ns: int, x1: float, v1: float, x2: float, v2: float) -> tuple[float, float]:
        """The command (F N, vr m/s) answering the state stamped stamp_ns.

        vr is the relative velocity the force was computed with (the delayed one where
        the delay applies to it).

        Raises:
            StampOrderError: stamp_ns is not after the previous state's stamp (nothing
                changes: the law and queue did not see the state).
        """
        last = self._last_stamp_ns
        if last is not None and stamp_ns <= last:
            raise StampOrderError(f'state stamp {stamp_ns} ns is not after the previous one ({last} ns)')
        self._last_stamp_ns = stamp_ns
        self.steps += 1
        vr = v2 - v1
        out = self._law_command(stamp_ns, x1, v1, x2, v2)
        if self._delay_command:
            entry = (out * vr if self._coefficient_law else out, vr)
            if self._passthrough:
                return entry
            queue = self.queue
            queue.push(stamp_ns, entry)
            released = queue.release(stamp_ns)
            if released is None:
                self.initial_commands += 1
                return self._initial_coeff * vr, vr
            return released
        if self._passthrough:
            return out * vr, vr
        queue = self.queue
        queue.push(stamp_ns, vr)
        vr_delayed = queue.release(stamp_ns)
        if vr_delayed is None:
            self.initial_commands += 1
            return self._initial_coeff * vr, vr
        return out * vr_delayed, vr_delayed

    # -- compensated steps (bound to `step` at construction; the plain path above is untouched) --

    def _check_stamp(self, stamp_ns: int) -> None:
        last = self._last_stamp_ns
        if last is not None and stamp_ns <= last:
            raise StampOrderError(f'state stamp {stamp_ns} ns is not after the previous one ({last} ns)')
        self._last_stamp_ns = stamp_ns
        self.steps += 1

    def _step_predicted(self, stamp_ns: int, x1: float, v1: float, x2: float, v2: float) -> tuple[float, float]:
        """`step` with the state predictor (command delay model): the law runs on the state
        predicted at stamp_ns + tau, when the command it gives acts."""
        self._check_stamp(stamp_ns)
        predictor = self.predictor
        state = (x1, v1, x2, v2)
        predictor.observe(stamp_ns, state)
        queue = self.queue
        released = queue.release(stamp_ns)      # nothing pushed now is due before stamp_ns + tau
        p1, pv1, p2, pv2 = predictor.predict(stamp_ns, state, released, queue.pending())
        out = self._law_command(stamp_ns + self._tau_ns, p1, pv1, p2, pv2)
        vr_predicted = pv2 - pv1
        entry = (out * vr_predicted if self._coefficient_law else out, vr_predicted)
        queue.push(stamp_ns, entry)
        if released is None:
            self.initial_commands += 1
            vr = v2 - v1
            released = (self._initial_coeff * vr, vr)
        predictor.acted(stamp_ns, state, released, entry)
        return released

    def _step_lead_command(self, stamp_ns: int, x1: float, v1: float, x2: float, v2: float) -> tuple[float, float]:
        """`step` with the phase lead, command delay model: the law sees led velocities."""
        self._check_stamp(stamp_ns)
        lead1, lead2 = self._leads
        w1 = lead1(v1)
        w2 = lead2(v2)
        vr_led = w2 - w1
        out = self._law_command(stamp_ns, x1, w1, x2, w2)
        queue = self.queue
        queue.push(stamp_ns, (out * vr_led if self._coefficient_law else out, vr_led))
        released = queue.release(stamp_ns)
        if released is None:
            self.initial_commands += 1
            vr = v2 - v1
            return self._initial_coeff * vr, vr
        return released

    def _step_lead_relative_velocity(self, stamp_ns: int, x1: float, v1: float, x2: float,
                                     v2: float) -> tuple[float, float]:
        """`step` with the phase lead, paper delay model: F = c(s(t)) L[vr(. - tau)](t)."""
        self._check_stamp(stamp_ns)
        vr = v2 - v1
        out = self._law_command(stamp_ns, x1, v1, x2, v2)
        queue = self.queue
        queue.push(stamp_ns, vr)
        vr_delayed = queue.release(stamp_ns)
        if vr_delayed is None:
            self.initial_commands += 1
            return self._initial_coeff * vr, vr
        vr_led = self._leads[0](vr_delayed)
        return out * vr_led, vr_led


def _initial_coefficient(vehicle: QuarterCarParams, initial_command: str) -> float:
    """The damping coefficient of the initial command, N s/m."""
    return {'c_min': vehicle.c_min, 'c_max': vehicle.c_max, 'zero': 0.0}[initial_command]
