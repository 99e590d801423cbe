"""The controller's transport delay: a FIFO keyed by state stamps (plain module, no rclpy).

Time base: the stamps of the plant states (integer nanoseconds), never the wall clock
or /clock, so a decimated /clock cannot change the delay. An entry pushed with stamp
t_k is released once the newest state's stamp has reached t_k + tau; what the
controller uses at stamp t is the newest released entry (a sample-and-hold, so a gap in
the stamps holds the last value instead of losing the delay).

tau must be a whole number of control periods; any other tau is rounded to the nearest
period and `DelayConfig.rounding_warning` states the effective delay.
"""

from __future__ import annotations

import math
import random
from collections import deque
from dataclasses import dataclass

from skyhook_common.errors import ParameterError, require_non_negative, require_positive
from skyhook_common.stamps import NS_PER_S

DELAY_APPLIES_TO = ('relative_velocity', 'command')
INITIAL_COMMANDS = ('c_min', 'c_max', 'zero')


class StampOrderError(ValueError):
    """A state stamp is not after the previous one (out of order or duplicated)."""


@dataclass(frozen=True)
class DelayConfig:
    """Transport delay of the controller.

    Attributes:
        tau_s: transport delay, s (>= 0, default 0.01 as in the paper); rounded to a whole
            number of control periods.
        period_s: control period h, s (> 0, whole nanoseconds; default 0.001): the unit tau
            is rounded to.
        applies_to: what is delayed. 'relative_velocity' (the paper's eq. 3: switching on
            the current state, force from the relative velocity tau ago,
            F(t) = c(s(t)) vr(t - tau)) or 'command' (the law runs on state k and its
            command is released tau later, F(t) = c(s(t - tau)) vr(t - tau)).
        initial_command: what is sent until the queue has filled (the first tau of a run):
            'c_min' (default: a passive damper at c_min on the current relative velocity,
            F = c_min vr(t), i.e. the soft setting), 'c_max' (passive at c_max) or 'zero'
            (F = 0).
        jitter_s: robustness experiments only (default 0 = off): each entry is delayed by
            a further random whole number of periods, uniform in [0, jitter_s]; entries
            still leave in order (a FIFO link).
        drop_probability: robustness experiments only (default 0 = off, < 1): probability
            that an entry is lost; the previous released value is then held.
        seed: seed of the jitter and drop draws (reproducible runs).
    """

    tau_s: float = 0.01
    period_s: float = 0.001
    applies_to: str = 'relative_velocity'
    initial_command: str = 'c_min'
    jitter_s: float = 0.0
    drop_probability: float = 0.0
    seed: int = 0

    def __post_init__(self):
        object.__setattr__(self, 'tau_s', require_non_negative('tau_s', self.tau_s))
        object.__setattr__(self, 'period_s', require_positive('period_s', self.period_s))
        if abs(self.period_s * NS_PER_S - round(self.period_s * NS_PER_S)) > 1e-6:
            raise ParameterError('period_s', self.period_s, 'must be a whole number of nanoseconds')
        if self.applies_to not in DELAY_APPLIES_TO:
            raise ParameterError('delay_applies_to', self.applies_to, f"must be one of {', '.join(DELAY_APPLIES_TO)}")
        if self.initial_command not in INITIAL_COMMANDS:
            raise ParameterError('initial_command', self.initial_command,
                                 f"must be one of {', '.join(INITIAL_COMMANDS)}")
        object.__setattr__(self, 'jitter_s', require_non_negative('jitter_s', self.jitter_s))
        p = require_non_negative('drop_probability', self.drop_probability)
        if not p < 1.0:
            raise ParameterError('drop_probability', p, 'must be within [0, 1)')
        object.__setattr__(self, 'drop_probability', p)
        if isinstance(self.seed, bool) or int(self.seed) != self.seed:
            raise ParameterError('seed', self.seed, 'must be a whole number')
        object.__setattr__(self, 'seed', int(self.seed))

    @property
    def period_ns(self) -> int:
        return round(self.period_s * NS_PER_S)

    @property
    def delay_periods(self) -> int:
        """tau in control periods, rounded to the nearest (halves round up)."""
        return math.floor(self.tau_s / self.period_s + 0.5)

    @property
    def effective_tau_ns(self) -> int:
        """The delay that runs, ns: a whole number of control periods."""
        return self.delay_periods * self.period_ns

    @property
    def effective_tau_s(self) -> float:
        return self.effective_tau_ns / NS_PER_S

    @property
    def jitter_periods(self) -> int:
        return math.floor(self.jitter_s / self.period_s + 0.5)

    @property
    def rounding_warning(self) -> str | None:
        """A one-line warning if tau is not a whole number of periods, else None."""
        if abs(self.tau_s * NS_PER_S - self.effective_tau_ns) < 0.5:
            return None
        return (f'tau_s = {self.tau_s!r} is not a whole number of control periods ({self.period_s!r} s): '
                f'rounded to {self.delay_periods} periods, effective delay {self.effective_tau_s!r} s')


class DelayQueue:
    """FIFO of (release time, value), keyed by state stamps.

    Args:
        delay_ns: the delay, ns (>= 0).
        jitter_ns_choices: robustness only: extra delays (ns) drawn uniformly per entry;
            empty for none.
        drop_probability: robustness only: probability that a pushed entry is lost.
        seed: seed of those draws.
    """

    def __init__(self, delay_ns: int, jitter_ns_choices=(), drop_probability: float = 0.0, seed: int = 0):
        if delay_ns < 0:
            raise ValueError(f'delay_ns = {delay_ns} must be >= 0')
        self.delay_ns = int(delay_ns)
        self._jitter = tuple(int(j) for j in jitter_ns_choices)
        self._drop = float(drop_probability)
        self._rng = random.Random(seed)
        self._queue: deque = deque()
        self._last_stamp_ns: int | None = None
        self._last_due_ns = -1 << 62
        self._released = None
        self.has_released = False
        self.dropped = 0

    @classmethod
    def from_config(cls, config: DelayConfig) -> DelayQueue:
        """The queue a DelayConfig describes (jitter and drops included)."""
        jitter = tuple(j * config.period_ns for j in range(config.jitter_periods + 1)) if config.jitter_periods else ()
        return cls(config.effective_tau_ns, jitter, config.drop_probability, config.seed)

    def __len__(self) -> int:
        """Queue depth: entries pushed and not yet released."""
        return len(self._queue)

    def push(self, stamp_ns: int, value) -> None:
        """Add the entry of the state stamped stamp_ns.

        Raises:
            StampOrderError: stamp_ns is not after the previous pushed stamp.
        """
        last = self._last_stamp_ns
        if last is not None and stamp_ns <= last:
            raise StampOrderError(f'state stamp {stamp_ns} ns is not after the previous one ({last} ns)')
        self._last_stamp_ns = stamp_ns
        due = stamp_ns + self.delay_ns
        if self._jitter:
            due += self._rng.choice(self._jitter)
        if self._drop and self._rng.random() < self._drop:
            self.dropped += 1
            return
        if due < self._last_due_ns:
            due = self._last_due_ns
        self._last_due_ns = due
        self._queue.append((due, value))

    def pending(self):
        """The entries still to be released, oldest first: (due ns, value) pairs (read only)."""
        return self._queue

    def release(self, now_ns: int):
        """The newest entry due at or before now_ns (held after release), or None before any."""
        queue = self._queue
        while queue and queue[0][0] <= now_ns:
            self._released = queue.popleft()[1]
            self.has_released = True
        return self._released
