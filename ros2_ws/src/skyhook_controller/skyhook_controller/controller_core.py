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
"""

from __future__ import annotations

from skyhook_common.errors import ParameterError
from skyhook_common.vehicle import QuarterCarParams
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
    Raises:
        ParameterError: delay_applies_to = relative_velocity with a law whose output is a
            force (the paper's model needs a coefficient to multiply the delayed vr).
    """

    def __init__(self, law: Law, vehicle: QuarterCarParams, delay: DelayConfig, restart_jump_back_s: float = 1.0):
        if delay.applies_to == 'relative_velocity' and law.output != 'coefficient':
            raise ParameterError('delay_applies_to', delay.applies_to,
                                 f"needs a law with coefficient output ('{law.name}' gives a force); use 'command'")
        self.law = law
        self.vehicle = vehicle
        self.delay = delay
        self.queue = DelayQueue.from_config(delay)
        self._law_command = law.command
        self._coefficient_law = law.output == 'coefficient'
        self._delay_command = delay.applies_to == 'command'
        self._passthrough = delay.effective_tau_ns == 0 and not delay.jitter_periods and not delay.drop_probability
        self._initial_coeff = {'c_min': vehicle.c_min, 'c_max': vehicle.c_max, 'zero': 0.0}[delay.initial_command]
        self._last_stamp_ns: int | None = None
        self._restart_jump_ns = round(restart_jump_back_s * 1e9)
        self._last_state = None          # the last state answered, and its answer (for a re-send)
        self._last_answer = None
        self.steps = 0
        self.initial_commands = 0
        self.restarted_from_ns: int | None = None   # the stamp sim time jumped back from, at the last restart

    @property
    def last_stamp_ns(self) -> int | None:
        return self._last_stamp_ns

    def reset(self) -> None:
        """Start afresh (a new run): empty queue (jitter and drop draws from the seed
        again), the law's history forgotten, any stamp accepted next."""
        self.law.reset()
        self.queue = DelayQueue.from_config(self.delay)
        self._last_stamp_ns = None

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
