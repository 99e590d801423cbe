"""The plant's stepping logic against a scripted transport (no ROS graph)."""

from __future__ import annotations

from skyhook_common.vehicle import QuarterCarParams
from skyhook_plant.plant_core import PlantConfig, PlantCore
from skyhook_plant.plant_loop import PlantLoop

H_NS = 1_000_000


class NoStop:
    signal_name = ''

    def __bool__(self):
        return False


class ScriptedRig:
    """A transport whose controller answers the states it is told to, with what it is told."""

    def __init__(self, answer=lambda t_ns, state: (t_ns, 10.0, 0.1)):
        self.answer = answer
        self.pending = []
        self.states = []
        self.events = []
        self.rejected = []
        self.resends = 0
        self.clocks = []      # clock-only messages

    def publish_state(self, t_ns, state, with_clock):
        self.states.append((t_ns, state, with_clock))
        reply = self.answer(t_ns, state)
        if reply is not None:
            self.pending.extend(reply if isinstance(reply, list) else [reply])

    def resend_state(self, t_ns):
        self.resends += 1

    def publish_clock(self, t_ns):
        self.clocks.append(t_ns)

    def take_command(self):
        return self.pending.pop(0) if self.pending else None

    def take_road(self, road):
        pass

    def road_source_gone(self):
        return False

    def wait_road(self, timeout_s):
        pass

    def wait_command(self, timeout_s):
        pass

    def publish_signals(self, t_ns, signals):
        pass

    def reject(self, topic, reason, stamp_ns):
        self.rejected.append((topic, reason, stamp_ns))

    def report(self, event, t_ns):
        self.events.append((event, t_ns))

    def housekeeping(self):
        pass


def make_loop(rig, steps=20, **options):
    core = PlantCore(QuarterCarParams(), PlantConfig(period_s=0.001, damper_mode='force'))
    loop = PlantLoop(core, rig, NoStop(), **options)
    for k in range(steps + 2):
        loop.road.append(k * H_NS, 0.0, 0.0)
    return loop


def test_lockstep_takes_the_command_answering_each_state_and_applies_it():
    rig = ScriptedRig()
    loop = make_loop(rig, clock_every_n=3)
    assert loop.run(20 * H_NS) == 0 and loop.end_reason == 'duration reached'
    assert [t for t, _, _ in rig.states] == [k * H_NS for k in range(21)]
    assert [clock for _, _, clock in rig.states] == [k % 3 == 0 for k in range(21)]
    assert loop.core.applied_force_n == 10.0 and loop.counts['command_timeouts'] == 0


class EndingRoadRig(ScriptedRig):
    """A road node that exits once the clock has reached its last sample, as the road node does."""

    def __init__(self, last_ns):
        super().__init__()
        self.last_ns = last_ns

    def road_source_gone(self):
        seen = [t for t, _, clock in self.states if clock] + self.clocks
        return max(seen, default=-1) >= self.last_ns


def test_a_decimated_clock_tells_the_road_where_the_plant_waits_so_the_road_can_end():
    rig = EndingRoadRig(last_ns=7 * H_NS)           # the road's last sample: not a clock step of every 3rd
    loop = make_loop(rig, steps=6, clock_every_n=3)   # road samples at 0..7 ms
    assert loop.run(20 * H_NS) == 0 and loop.end_reason == 'road ended'
    assert rig.clocks == [7 * H_NS] and loop.counts['road_underruns'] == 1


class RoadAfterServiceRig(ScriptedRig):
    """A road that sends its next samples only once the plant has answered a service request
    (the analysis asks for the plant's parameters before it lets the road go on)."""

    def __init__(self, loop_road, more_ns):
        super().__init__()
        self.road, self.more_ns, self.answered = loop_road, more_ns, 0

    def housekeeping(self):
        self.answered += 1
        if self.answered == 3:
            for t_ns in self.more_ns:
                self.road.append(t_ns, 0.0, 0.0)


def test_a_plant_waiting_for_the_road_still_answers_its_services():
    loop = make_loop(ScriptedRig(), steps=4, road_timeout_s=2.0)
    rig = RoadAfterServiceRig(loop.road, [k * H_NS for k in range(7, 12)])
    loop._transport = rig
    assert loop.run(10 * H_NS) == 0 and loop.end_reason == 'duration reached', loop.end_reason
    assert rig.answered >= 3 and loop.counts['road_underruns'] == 1


def test_stale_repeated_and_future_commands_are_told_apart():
    def answer(t_ns, state):
        replies = [(t_ns + H_NS, 1.0, 0.1)]            # from the future: rejected
        if t_ns:
            replies += [(t_ns - H_NS, 1.0, 0.1)]       # the last answer again: a repeat
        if t_ns >= 2 * H_NS:
            replies += [(t_ns - 2 * H_NS, 1.0, 0.1)]   # older: stale
        return [*replies, (t_ns, 2.0, 0.1)]
    rig = ScriptedRig(answer)
    loop = make_loop(rig, steps=5)
    assert loop.run(5 * H_NS) == 0
    assert loop.counts['repeated_commands'] == 4 and loop.counts['stale_commands'] == 3
    assert [reason for _, reason, _ in rig.rejected] == ['stamp_in_future'] * 5


def test_no_command_falls_back_after_the_timeout_and_resumes_when_commands_return():
    silent = {3 * H_NS, 4 * H_NS}
    rig = ScriptedRig(lambda t_ns, state: None if t_ns in silent else (t_ns, 5.0, 0.1))
    loop = make_loop(rig, steps=8, command_timeout_s=0.02)
    assert loop.run(8 * H_NS) == 0
    assert rig.events == [('fallback', 3 * H_NS), ('resumed', 5 * H_NS)]
    assert loop.counts['command_timeouts'] == 1 and loop.counts['fallback_steps'] == 2 and not loop.fallback


def test_stop_on_command_timeout_ends_with_code_3():
    rig = ScriptedRig(lambda t_ns, state: None if t_ns >= 2 * H_NS else (t_ns, 5.0, 0.1))
    loop = make_loop(rig, command_timeout_s=0.02, stop_on_command_timeout=True)
    assert loop.run(20 * H_NS) == 3 and loop.end_reason == 'command timeout'
    assert loop.core.time_ns == 2 * H_NS


def test_the_first_state_is_re_sent_until_it_is_answered():
    answered = []

    def answer(t_ns, state):
        return (t_ns, 1.0, 0.1) if answered else None
    rig = ScriptedRig(answer)
    loop = make_loop(rig, steps=2, command_timeout_s=1.0, command_resend_s=0.01)
    original_resend = rig.resend_state

    def resend(t_ns):
        original_resend(t_ns)
        if rig.resends == 2:
            answered.append(True)
            rig.pending.append((t_ns, 1.0, 0.1))
    rig.resend_state = resend
    assert loop.run(2 * H_NS) == 0
    assert rig.resends == 2 and loop.counts['state_resends'] == 2
    assert rig.events == [('resend', 0), ('resend', 0)] and loop.counts['command_timeouts'] == 0


def test_the_first_answer_may_take_longer_than_command_timeout_s():
    """Step 0's answer waits first_command_timeout_s (discovery), every later one command_timeout_s."""
    import time
    started = time.monotonic()
    answer_after_s = 0.15

    def answer(t_ns, state):
        if t_ns == 0:
            return None
        return None if t_ns == 3 * H_NS else (t_ns, 1.0, 0.1)
    rig = ScriptedRig(answer)
    original_wait = rig.wait_command

    def wait_command(timeout_s):
        original_wait(timeout_s)
        if not rig.pending and len(rig.states) == 1 and time.monotonic() - started > answer_after_s:
            rig.pending.append((0, 1.0, 0.1))
    rig.wait_command = wait_command
    loop = make_loop(rig, steps=5, command_timeout_s=0.05, first_command_timeout_s=5.0)
    assert loop.run(5 * H_NS) == 0
    assert rig.events[0] == ('fallback', 3 * H_NS), 'step 0 was answered late, not timed out'
    assert loop.counts['command_timeouts'] == 1


def test_no_first_answer_within_first_command_timeout_s_is_reported_as_such():
    rig = ScriptedRig(lambda t_ns, state: None)
    loop = make_loop(rig, steps=2, command_timeout_s=5.0, first_command_timeout_s=0.02, stop_on_command_timeout=True)
    assert loop.run(2 * H_NS) == 3
    assert rig.events == [('first_fallback', 0)]


class LaggingObserver:
    """An observer (ObserverWatch) that reports progress only while the plant waits for it."""

    def __init__(self, rig):
        self.rig = rig
        self.progress_ns = 0
        self.waits = 0

    def refresh(self):
        pass

    def slowest(self, t_ns):
        return 'recorder', t_ns - self.progress_ns

    def wait(self, timeout_s):
        self.waits += 1
        self.progress_ns = self.rig.states[-1][0]     # catches up with the newest state sent


def test_lockstep_holds_every_look_at_which_the_slowest_observer_is_beyond_the_bound():
    rig = ScriptedRig()
    observer = LaggingObserver(rig)
    loop = make_loop(rig, steps=1000, observers=observer, observer_max_lag_s=0.1)
    assert loop.run(1000 * H_NS) == 0
    # it looks every 256 steps: at 0 the observer is not behind; at 256, 512 and 768 it is 256 steps behind
    assert loop.counts['observer_holds'] == 3 and observer.waits == 3
    assert [t for event, t in rig.events if event == 'observer_hold'] == [256 * H_NS, 512 * H_NS, 768 * H_NS]
    assert [t for t, _, _ in rig.states] == [k * H_NS for k in range(1001)]     # nothing skipped or repeated
    assert loop.observer_lag == ('recorder', H_NS)


def test_lockstep_does_not_hold_within_the_bound_or_with_back_pressure_off():
    for bound_s in (0.3, 0.0):
        rig = ScriptedRig()
        observer = LaggingObserver(rig)
        loop = make_loop(rig, steps=500, observers=observer, observer_max_lag_s=bound_s)
        assert loop.run(500 * H_NS) == 0     # looks at steps 0 and 256: at most 0.256 s behind
        assert loop.counts['observer_holds'] == 0 and observer.waits == 0, bound_s


class CatchingUpObserver(LaggingObserver):
    """Reports no progress until the plant has sent `from_step` states, then keeps up."""

    def __init__(self, rig, from_step):
        super().__init__(rig)
        self.from_step = from_step

    def refresh(self):
        if len(self.rig.states) > self.from_step:
            self.progress_ns = self.rig.states[-1][0]


def test_realtime_reports_a_lagging_observer_once_and_when_it_is_back_without_waiting():
    rig = ScriptedRig()
    observer = CatchingUpObserver(rig, from_step=600)
    loop = make_loop(rig, steps=1000, observers=observer, observer_max_lag_s=0.1, rate_factor=50.0)
    assert loop.run(1000 * H_NS, realtime=True) == 0
    events = [(event, t // H_NS) for event, t in rig.events if event.startswith('observer')]
    assert events == [('observer_lagging', 255), ('observer_caught_up', 767)]     # after steps 256 and 768
    assert loop.counts['observer_lagging'] == 1 and observer.waits == 0 and not loop.observer_lagging
