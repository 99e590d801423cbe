"""The plant's stepping logic: lockstep, realtime, fail-safe and re-send, behind a small transport.

`PlantLoop` steps a `PlantCore` over a road buffer and decides, each control period,
which damper hold acts: the command answering the state (lockstep), the newest command
by a wall-clock deadline (realtime), or the fail-safe damper when commands stop. What it
needs from the outside it asks of a `PlantTransport`: the plant node implements one over
the ROS graph, the offline replica one that answers each state with the controller core
in the same process. No rclpy import.
"""

from __future__ import annotations

import time
from typing import Protocol

from skyhook_common.errors import EXIT_RUNTIME_FAILURE
from skyhook_common.topics import DAMPER_COMMAND

from .plant_core import PlantCore, RoadSampleBuffer
from .timing import LatenessHistogram

POLL_S = 0.05  # longest blocking wait, so a stop signal is seen promptly
HOUSEKEEPING_MASK = 255  # transport housekeeping every 256 steps, not every step
SPIN_S = 0.0003  # realtime: the last part of each wait spent spinning (sleep overshoots at normal priority)


class PlantTransport(Protocol):
    """What the loop needs from the plant's surroundings."""

    def publish_state(self, t_ns: int, state: tuple, with_clock: bool) -> None:
        """Send the state at t_ns (and the clock with it when with_clock)."""

    def resend_state(self, t_ns: int) -> None:
        """Send the last state again (its answer may have been lost to a late match)."""

    def publish_clock(self, t_ns: int) -> None:
        """Send the clock alone (a decimated clock, where the loop waits for the road)."""

    def publish_signals(self, t_ns: int, signals) -> None:
        """Hand over the derived signals of the step that starts at t_ns."""

    def take_road(self, road: RoadSampleBuffer) -> None:
        """Move the road samples that have arrived into `road` (rejecting bad ones)."""

    def take_command(self):
        """The next valid command (stamp_ns, F, vr), or None if none is waiting."""

    def wait_road(self, timeout_s: float) -> None:
        """Block until road samples may have arrived, timeout_s at most."""

    def wait_command(self, timeout_s: float) -> None:
        """Block until a command may have arrived, timeout_s at most."""

    def road_source_gone(self) -> bool:
        """True when nothing publishes the road any more."""

    def reject(self, topic: str, reason: str, stamp_ns: int) -> None:
        """Count (and report) one rejected message."""

    def report(self, event: str, t_ns: int) -> None:
        """Say what happened: 'resend', 'first_fallback' (no answer to the first state),
        'fallback', 'resumed', 'road_timeout', 'observer_hold', 'observer_lagging' or
        'observer_caught_up'."""

    def housekeeping(self) -> None:
        """Periodic work of the surroundings (services, diagnostics)."""


class ObserverWatch(Protocol):
    """The observers' progress (observer_progress.py), as the plant's surroundings receive it."""

    def refresh(self) -> None:
        """Take the progress reports that have arrived."""

    def slowest(self, t_ns: int) -> tuple[str, int] | None:
        """(name, lag in ns behind t_ns) of the slowest observer waited for, or None."""

    def wait(self, timeout_s: float) -> None:
        """Block until a progress report may have arrived, timeout_s at most."""


class PlantLoop:
    """Runs the plant until the duration, the end of the road, a stop request or a failure.

    Args:
        core: the quarter car and its damper (PlantCore).
        transport: the plant's surroundings (PlantTransport).
        stop: truthy once a stop is requested; `signal_name` says which signal.
        needs_command: False for a passive plant (no controller).
        publish_signals: hand each step's derived signals to the transport.
        clock_every_n: send the clock with every n-th state.
        command_timeout_s, first_command_timeout_s, command_resend_s, road_timeout_s:
            wall-time limits (see docs/nodes/plant_node.md); resend 0 = never; the first
            command's limit defaults to command_timeout_s.
        stop_on_command_timeout: exit with code 3 instead of carrying on in fail-safe.
        rate_factor, realtime_wait_fraction: realtime pacing.
        observers, observer_max_lag_s: back-pressure (ObserverWatch; None = none). Lockstep:
            every 256 steps, hold while the slowest observer is more than the bound behind;
            realtime: report when it is ('observer_lagging', 'observer_caught_up').

    Attributes:
        command_timeout_s: settable between steps (the plant's live parameter).
        spin_s: realtime: how much of each wait for the step's deadline is spent spinning;
            0 at SCHED_FIFO priority, where the sleep itself is precise and a spinning
            loop would starve the rest of the machine.
    """

    def __init__(self, core: PlantCore, transport: PlantTransport, stop, *, needs_command: bool = True,
                 publish_signals: bool = False, clock_every_n: int = 1, command_timeout_s: float = 1.0,
                 first_command_timeout_s: float | None = None, command_resend_s: float = 0.0,
                 road_timeout_s: float = 10.0,
                 stop_on_command_timeout: bool = False, rate_factor: float = 1.0,
                 realtime_wait_fraction: float = 0.5, road: RoadSampleBuffer | None = None,
                 observers: ObserverWatch | None = None, observer_max_lag_s: float = 0.0):
        self.core = core
        self.road = road if road is not None else RoadSampleBuffer()
        self._transport = transport
        self._stop = stop
        self._needs_command = needs_command
        self._publish_signals = publish_signals
        self._clock_every_n = clock_every_n
        self.command_timeout_s = command_timeout_s
        self._first_command_timeout_s = command_timeout_s if first_command_timeout_s is None \
            else first_command_timeout_s
        self._command_resend_s = command_resend_s
        self._road_timeout_s = road_timeout_s
        self._stop_on_command_timeout = stop_on_command_timeout
        self._rate_factor = rate_factor
        self._realtime_wait_fraction = realtime_wait_fraction
        self._observers = observers if observer_max_lag_s > 0 else None
        self._observer_max_lag_ns = round(observer_max_lag_s * 1e9)
        self.observer_lag: tuple[str, int] | None = None     # the slowest observer at the last look
        self.observer_hold_s = 0.0                          # wall time held for observers
        self.observer_lagging = False
        self.fallback = False
        self._controller_seen_in_fallback = False
        self.counts = {'command_timeouts': 0, 'stale_commands': 0, 'fallback_steps': 0, 'late_commands': 0,
                       'missing_commands': 0, 'overruns': 0, 'road_underruns': 0, 'state_resends': 0,
                       'repeated_commands': 0, 'observer_holds': 0, 'observer_lagging': 0}
        self._answered_ns = None         # stamp of the last command taken, None before the first
        self.jitter = LatenessHistogram()
        self.end_reason = ''
        self.last_clock_ns = 0
        self.spin_s = SPIN_S

    # ---- the loops --------------------------------------------------------------

    def run(self, end_ns: int | None, realtime: bool = False) -> int:
        """Step until end_ns (None: the end of the road); returns the exit status."""
        return self._run_realtime(end_ns) if realtime else self._run_lockstep(end_ns)

    def _run_lockstep(self, end_ns) -> int:
        core = self.core
        while not self._stop:
            t_ns = core.time_ns
            if end_ns is not None and t_ns >= end_ns:
                self._publish_state(t_ns)
                self.end_reason = 'duration reached'
                return 0
            if self._observers is not None and core.step_index & HOUSEKEEPING_MASK == 0:
                self._hold_for_observers(t_ns)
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
        self.end_reason = f'stopped by {self._stop.signal_name}'
        return 0

    def _run_realtime(self, end_ns) -> int:
        core = self.core
        wall_period_s = core.config.period_s / self._rate_factor
        # Start the wall clock once the road's first samples are in and the surroundings'
        # periodic path has run once (its first call imports and allocates), not before.
        road_status = self._await_road(core.next_time_ns)
        if road_status is not None:
            return road_status
        self.counts['road_underruns'] = 0
        self._transport.housekeeping()
        start = time.monotonic() + 0.01
        last_command = None
        last_command_wall = time.monotonic()
        while not self._stop:
            t_ns = core.time_ns
            deadline = start + core.step_index * wall_period_s
            self.jitter.add(_sleep_until(deadline, self.spin_s))
            if end_ns is not None and t_ns >= end_ns:
                self._publish_state(t_ns)
                self.end_reason = 'duration reached'
                return 0
            self._transport.take_road(self.road)
            if not self.road.covers(core.next_time_ns):
                if self._transport.road_source_gone():
                    self._publish_state(t_ns)
                    self.end_reason = 'road ended'
                    return 0
                self.counts['road_underruns'] += 1
            self._publish_state(t_ns)
            if self._needs_command:
                answer, newest = self._collect_commands(t_ns, deadline + self._realtime_wait_fraction * wall_period_s)
                if answer is None and newest is not None:
                    self.counts['late_commands'] += 1
                    answer = newest
                if answer is not None:
                    last_command = answer
                    last_command_wall = time.monotonic()
                elif last_command is not None:
                    self.counts['missing_commands'] += 1
                if time.monotonic() - last_command_wall > self.command_timeout_s:
                    if not self.fallback:
                        self._enter_fallback(t_ns)
                        if self._stop_on_command_timeout:
                            return EXIT_RUNTIME_FAILURE
                    last_command = None
                elif self.fallback and answer is not None:
                    self._leave_fallback(t_ns)
                hold = core.damper_hold(*(last_command or (None, None)), fallback=self.fallback)
            else:
                hold = core.damper_hold(None, None)
            self._step(t_ns, hold, realtime=True)
            if self._observers is not None and core.step_index & HOUSEKEEPING_MASK == 0:
                self._watch_observers(t_ns)
            if time.monotonic() > deadline + wall_period_s:
                self.counts['overruns'] += 1
        self.end_reason = f'stopped by {self._stop.signal_name}'
        return 0

    def _step(self, t_ns: int, hold, realtime: bool = False) -> None:
        core = self.core
        force, coeff = hold
        if self._publish_signals:
            road_x, road_v = self.road_clamped(t_ns * 1e-9) if realtime else self.road.evaluate(t_ns * 1e-9)
            self._transport.publish_signals(t_ns, core.signals(road_x, road_v, force, coeff))
        if self.fallback:
            self.counts['fallback_steps'] += 1
        core.step(self.road.evaluate if not realtime else self.road_clamped, force, coeff)
        self.road.discard_before(core.time_ns)
        if core.step_index & HOUSEKEEPING_MASK == 0:
            self._transport.housekeeping()

    def _publish_state(self, t_ns: int) -> None:
        with_clock = self.core.step_index % self._clock_every_n == 0
        if with_clock:
            self.last_clock_ns = t_ns
        self._transport.publish_state(t_ns, self.core.state, with_clock)

    # ---- observers (back-pressure) ------------------------------------------------

    def _observers_behind(self, t_ns: int) -> bool:
        watch = self._observers
        watch.refresh()
        self.observer_lag = watch.slowest(t_ns)
        return self.observer_lag is not None and self.observer_lag[1] > self._observer_max_lag_ns

    def _hold_for_observers(self, t_ns: int) -> None:
        """Lockstep: wait while the slowest observer is more than the bound behind t_ns."""
        if not self._observers_behind(t_ns):
            return
        self.counts['observer_holds'] += 1
        self._transport.report('observer_hold', t_ns)
        started = time.monotonic()
        while not self._stop:
            self._observers.wait(POLL_S)
            if not self._observers_behind(t_ns):
                break
            self._transport.housekeeping()
        self.observer_hold_s += time.monotonic() - started

    def _watch_observers(self, t_ns: int) -> None:
        """Realtime: say when the slowest observer falls more than the bound behind, and when it is back."""
        behind = self._observers_behind(t_ns)
        if behind != self.observer_lagging:
            self.observer_lagging = behind
            if behind:
                self.counts['observer_lagging'] += 1
            self._transport.report('observer_lagging' if behind else 'observer_caught_up', t_ns)

    # ---- road -------------------------------------------------------------------

    def _await_road(self, need_ns: int):
        """Wait until the road covers need_ns. None when it does, else the exit status."""
        road = self.road
        transport = self._transport
        transport.take_road(road)
        if road.last_stamp_ns is not None and road.last_stamp_ns >= need_ns:
            return None
        self.counts['road_underruns'] += 1
        if self.last_clock_ns != self.core.time_ns:
            # A decimated clock: the road goes by /clock, so it must see where the plant waits
            # (at its end it waits for the clock to reach its last sample).
            self.last_clock_ns = self.core.time_ns
            transport.publish_clock(self.core.time_ns)
        started = time.monotonic()
        while not self._stop:
            transport.wait_road(POLL_S)
            transport.take_road(road)
            if road.last_stamp_ns is not None and road.last_stamp_ns >= need_ns:
                return None
            # The road may be waiting on an answer of ours: a road that ends its dwells when
            # measured waits for the analysis' verdicts, and the analysis for our parameters.
            transport.housekeeping()
            waited = time.monotonic() - started
            if transport.road_source_gone() and waited > 0.5:
                self.end_reason = 'road ended'
                return 0
            if waited > self._road_timeout_s:
                transport.report('road_timeout', need_ns)
                self.end_reason = 'road timeout'
                return EXIT_RUNTIME_FAILURE
        self.end_reason = f'stopped by {self._stop.signal_name}'
        return 0

    def road_clamped(self, t_s: float):
        """Realtime: the road, held at its last sample if the source fell behind."""
        road = self.road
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
        core = self.core
        transport = self._transport
        deadline = resend_at = None
        while True:
            command = transport.take_command()
            if command is None:
                if self.fallback:
                    if self._controller_seen_in_fallback:
                        self._leave_fallback(t_ns)
                    return core.damper_hold(None, None, fallback=True)
                now = time.monotonic()
                if deadline is None:
                    first = self._answered_ns is None
                    deadline = now + (self._first_command_timeout_s if first else self.command_timeout_s)
                    if first and self._command_resend_s > 0:
                        resend_at = now + self._command_resend_s
                elif resend_at is not None and now >= resend_at and now < deadline:
                    transport.resend_state(t_ns)
                    self.counts['state_resends'] += 1
                    transport.report('resend', t_ns)
                    resend_at = now + self._command_resend_s
                if now >= deadline:
                    self._enter_fallback(t_ns, first=self._answered_ns is None)
                    if self._stop_on_command_timeout:
                        self.end_reason = 'command timeout'
                        return None
                    return core.damper_hold(None, None, fallback=True)
                if self._stop:
                    return None
                transport.wait_command(max(0.0, min(POLL_S, deadline - now, (resend_at or deadline) - now)))
                continue
            stamp, force, vr = command
            if stamp == t_ns:
                if self.fallback:
                    self._leave_fallback(t_ns)
                self._answered_ns = t_ns
                return core.damper_hold(force, vr)
            if stamp == self._answered_ns:
                self.counts['repeated_commands'] += 1
            elif stamp < t_ns:
                self.counts['stale_commands'] += 1
                self._controller_seen_in_fallback = self.fallback
            else:
                transport.reject(DAMPER_COMMAND, 'stamp_in_future', stamp)

    def _collect_commands(self, t_ns: int, until_wall_s: float):
        """Realtime: (command answering t_ns or None, newest other command or None)."""
        transport = self._transport
        newest = None
        newest_stamp = -1
        while True:
            command = transport.take_command()
            if command is None:
                remaining = until_wall_s - time.monotonic()
                if remaining <= 0:
                    return None, newest
                transport.wait_command(remaining)
                continue
            stamp, force, vr = command
            if stamp == t_ns:
                return (force, vr), None
            if stamp > t_ns:
                transport.reject(DAMPER_COMMAND, 'stamp_in_future', stamp)
            elif stamp > newest_stamp:
                newest, newest_stamp = (force, vr), stamp

    def _enter_fallback(self, t_ns: int, first: bool = False) -> None:
        self.fallback = True
        self._controller_seen_in_fallback = False
        self.counts['command_timeouts'] += 1
        self._transport.report('first_fallback' if first else 'fallback', t_ns)

    def _leave_fallback(self, t_ns: int) -> None:
        self.fallback = False
        self._controller_seen_in_fallback = False
        self._transport.report('resumed', t_ns)


def _sleep_until(deadline_s: float, spin_s: float) -> float:
    """Sleep, then spin for the last spin_s; returns how late we woke up, s."""
    remaining = deadline_s - time.monotonic()
    if remaining > spin_s:
        time.sleep(remaining - spin_s)
    while (now := time.monotonic()) < deadline_s:
        pass
    return now - deadline_s
