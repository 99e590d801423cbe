"""The delay each command realized: from the state it was computed from to the sim time
at which the plant applied it (no rclpy).

A command answering the state stamped s carries the relative velocity of the state it
was computed from (s - tau in every delay model) and the force the plant is to hold.
The plant's signals of step t carry the damper force that acts from t on: with a force
damper (damper_mode force) that is the command's force exactly. So a command is applied
at the first step whose damper force equals its force, and its realized delay is that
step's time minus the stamp of the state its relative velocity came from. It splits into
the controller queue's part (stamp - source, tau) and the transport's (applied - stamp:
the network and the host's scheduling; 0 in lockstep, where the plant waits).

Counts are kept per delay value (multiples of the control period), so memory stays
bounded on long runs; pending commands and seen forces are forgotten after `memory_s`.
The commands of the run's first tau (the controller's queue still filling: they do not
come from a state tau back) are counted apart, as warm-up.
"""

from __future__ import annotations

import math
from collections import Counter


class AppliedDelayMeter:
    """Realized delay per applied command, as a histogram of sim-time delays.

    Args:
        source_stamp: relative velocity -> stamp of the state that had it (None if unknown).
        memory_s: sim time a command waits for its application (and a force for its command).
        warmup_s: the first commands' span left out (the queue's tau); settable later.
    """

    def __init__(self, source_stamp, memory_s: float = 2.0, warmup_s: float = 0.0):
        self.warmup_s = warmup_s
        self._first_ns: int | None = None
        self.warmup = 0
        self._source_stamp = source_stamp
        self._memory_ns = round(memory_s * 1e9)
        self._pending: dict[float, tuple[int, int | None]] = {}   # force -> (command stamp, source stamp)
        self._seen: dict[float, int] = {}                          # force -> first step stamp with it
        self._ambiguous: set[float] = set()
        self.realized_ns: Counter = Counter()
        self.transport_ns: Counter = Counter()
        self.queue_ns: Counter = Counter()
        self.commands = 0
        self.not_applied = 0
        self.unmatched_source = 0

    def add_command(self, stamp_ns: int, force_n: float, vr_mps: float) -> None:
        self.commands += 1
        if self._first_ns is None:
            self._first_ns = stamp_ns
        if stamp_ns < self._first_ns + round(self.warmup_s * 1e9):
            self.warmup += 1
            return
        if force_n == 0.0 or not math.isfinite(force_n) or force_n in self._ambiguous:
            return
        if force_n in self._pending:                     # two commands, one force: neither can be told apart
            self._ambiguous.add(force_n)
            del self._pending[force_n]
            return
        source = self._source_stamp(vr_mps) if vr_mps != 0.0 else None
        if source is not None and source > stamp_ns:
            source = None
        applied = self._seen.get(force_n)
        if applied is not None and applied >= stamp_ns:
            del self._seen[force_n]
            self._record(stamp_ns, source, applied)
        else:
            self._pending[force_n] = (stamp_ns, source)
            self._forget(self._pending, stamp_ns, lambda value: value[0], count=True)

    def add_signals(self, stamps_ns, damper_forces_n) -> None:
        """Each step's stamp and the damper force acting from it."""
        for stamp, force in zip(stamps_ns, damper_forces_n):
            pending = self._pending.get(force)
            if pending is not None and stamp >= pending[0]:
                del self._pending[force]
                self._record(pending[0], pending[1], stamp)
            elif pending is None:
                self._seen.setdefault(force, stamp)
        if stamps_ns:
            self._forget(self._seen, stamps_ns[-1], lambda value: value)

    def _record(self, stamp_ns: int, source_ns: int | None, applied_ns: int) -> None:
        self.transport_ns[applied_ns - stamp_ns] += 1
        if source_ns is None:
            self.unmatched_source += 1
            return
        self.queue_ns[stamp_ns - source_ns] += 1
        self.realized_ns[applied_ns - source_ns] += 1

    def _forget(self, table: dict, now_ns: int, stamp_of, count: bool = False) -> None:
        while table:
            key = next(iter(table))
            if now_ns - stamp_of(table[key]) <= self._memory_ns:
                return
            del table[key]
            if count:
                self.not_applied += 1

    @property
    def applied(self) -> int:
        return sum(self.transport_ns.values())

    def summary(self) -> dict:
        """Percentiles (s) of the realized delay, the queue's and the transport's parts."""
        return {'commands': self.commands, 'warmup': self.warmup, 'applied_matched': self.applied,
                'with_source': sum(self.realized_ns.values()), 'not_applied': self.not_applied + len(self._pending),
                'realized': distribution(self.realized_ns), 'queue': distribution(self.queue_ns),
                'transport': distribution(self.transport_ns),
                'histogram_s': {f'{k * 1e-9:.6f}': n for k, n in sorted(self.realized_ns.items())}}


PERCENTILES = (1, 5, 50, 95, 99)


def distribution(counts: Counter) -> dict:
    """count, min, mean, max and PERCENTILES (as p1, p5, ...) of a histogram of ns values, in s."""
    total = sum(counts.values())
    if not total:
        return {'count': 0, 'min': math.nan, 'mean': math.nan, 'max': math.nan,
                **{f'p{p}': math.nan for p in PERCENTILES}}
    values = sorted(counts)
    out = {'count': total, 'min': values[0] * 1e-9, 'max': values[-1] * 1e-9,
           'mean': sum(v * n for v, n in counts.items()) / total * 1e-9}
    for p in PERCENTILES:
        rank = p / 100 * (total - 1)
        cumulative = 0
        for value in values:
            cumulative += counts[value]
            if cumulative > rank:
                out[f'p{p}'] = value * 1e-9
                break
    return out
