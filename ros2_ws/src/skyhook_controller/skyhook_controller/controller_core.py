"""The controller's per-step logic: law + transport delay + initial command (no rclpy).

`ControllerCore.step(stamp_ns, x1, v1, x2, v2)` is what the controller node does with
each /plant/state message, and what the offline discretized rig does at each step:
one state in, one command (F in N, vr in m/s) out.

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


class ControllerCore:
    """One state in, one damper command out, with the configured law and delay.

    Args:
        law: the control law (see laws.py).
        vehicle: vehicle parameters (c_min, c_max for the initial command).
        delay: the transport delay configuration.
    Raises:
        ParameterError: delay_applies_to = relative_velocity with a law whose output is a
            force (the paper's model needs a coefficient to multiply the delayed vr).
    """

    def __init__(self, law: Law, vehicle: QuarterCarParams, delay: DelayConfig):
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
        self.steps = 0
        self.initial_commands = 0

    @property
    def last_stamp_ns(self) -> int | None:
        return self._last_stamp_ns

    def reset(self) -> None:
        """Start afresh (a new run): empty queue (jitter and drop draws from the seed
        again), the law's history forgotten, any stamp accepted next."""
        self.law.reset()
        self.queue = DelayQueue.from_config(self.delay)
        self._last_stamp_ns = None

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
