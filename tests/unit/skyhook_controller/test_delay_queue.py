"""Transport-delay queue and the controller core: release times, rounding, fill-up, order."""

import numpy as np
import pytest

from skyhook_common.delay_models import delay_model_name
from skyhook_common.errors import ParameterError
from skyhook_common.vehicle import QuarterCarParams
from skyhook_controller.controller_core import OUT_OF_ORDER, REPEATED, RESTARTED, ControllerCore
from skyhook_controller.delay_queue import DelayConfig, DelayQueue, StampOrderError
from skyhook_controller.laws import Law, make_law

PAPER = QuarterCarParams()
H = 1_000_000


def test_entries_are_released_exactly_tau_after_their_stamp():
    q = DelayQueue(3 * H)
    released = []
    for k in range(8):
        q.push(k * H, k)
        released.append(q.release(k * H))
    assert released == [None, None, None, 0, 1, 2, 3, 4]
    assert len(q) == 3


def test_a_gap_in_the_stamps_holds_the_newest_due_entry():
    q = DelayQueue(2 * H)
    for k in (0, 1, 2, 3):
        q.push(k * H, k)
        q.release(k * H)
    q.push(9 * H, 9)                 # states 4..8 never came: 3 is due at 5 ms, 9 at 11 ms
    assert q.release(9 * H) == 3 and len(q) == 1
    q.push(10 * H, 10)
    assert q.release(10 * H) == 3
    q.push(11 * H, 11)
    assert q.release(11 * H) == 9


def test_zero_delay_passes_straight_through():
    q = DelayQueue(0)
    for k in range(5):
        q.push(k * H, -k)
        assert q.release(k * H) == -k and len(q) == 0


def test_out_of_order_and_duplicated_stamps_are_refused_without_effect():
    q = DelayQueue(H)
    q.push(5 * H, 'a')
    with pytest.raises(StampOrderError):
        q.push(5 * H, 'dup')
    with pytest.raises(StampOrderError):
        q.push(4 * H, 'old')
    assert len(q) == 1
    q.push(6 * H, 'b')
    assert q.release(6 * H) == 'a'


def test_release_is_driven_by_state_stamps_not_calls():
    q = DelayQueue(10 * H)
    q.push(0, 'x')
    for _ in range(100):
        assert q.release(9 * H) is None
    assert q.release(10 * H) == 'x'


@pytest.mark.parametrize('tau_s, periods, warns', [
    (0.01, 10, False), (0.0, 0, False), (0.0104, 10, True), (0.0105, 11, True), (0.0004, 0, True),
    (0.003, 3, False),
])
def test_tau_is_rounded_to_whole_periods_with_a_warning(tau_s, periods, warns):
    cfg = DelayConfig(tau_s=tau_s, period_s=0.001)
    assert cfg.delay_periods == periods and cfg.effective_tau_ns == periods * H
    warning = cfg.rounding_warning
    assert (warning is not None) == warns
    if warns:
        assert f'effective delay {cfg.effective_tau_s!r} s' in warning and f'{periods} periods' in warning


@pytest.mark.parametrize('kwargs, name', [
    ({'tau_s': -0.001}, 'tau_s'), ({'tau_s': float('inf')}, 'tau_s'), ({'period_s': 0.0}, 'period_s'),
    ({'applies_to': 'force'}, 'delay_applies_to'), ({'initial_command': 'passive'}, 'initial_command'),
    ({'drop_probability': 1.0}, 'drop_probability'), ({'jitter_s': -1.0}, 'jitter_s'),
    ({'seed': 1.5}, 'seed'),
])
def test_invalid_delay_config_is_named(kwargs, name):
    with pytest.raises(ParameterError) as err:
        DelayConfig(**kwargs)
    assert err.value.name == name


def test_jitter_keeps_fifo_order_and_bounds_and_is_seeded():
    def run(seed):
        q = DelayQueue.from_config(DelayConfig(tau_s=0.002, jitter_s=0.003, seed=seed))
        out = []
        for k in range(400):
            q.push(k * H, k)
            out.append(q.release(k * H))
        return out
    out = run(1)
    assert out == run(1) and out != run(2)
    ages = [k - v for k, v in enumerate(out) if v is not None]
    assert min(ages) >= 2 and max(ages) <= 5 + 3   # tau + jitter, plus FIFO hold-up
    assert all(a <= b for a, b in zip([v for v in out if v is not None], [v for v in out if v is not None][1:]))


def test_drops_hold_the_previous_value():
    q = DelayQueue.from_config(DelayConfig(tau_s=0.001, drop_probability=0.3, seed=4))
    out = []
    for k in range(1000):
        q.push(k * H, k)
        out.append(q.release(k * H))
    assert 200 < q.dropped < 400
    kept = sorted({v for v in out if v is not None})
    assert len(kept) == 999 - q.dropped       # entry 999 is not due yet
    for k in range(1, 1000):                  # each step holds the newest kept entry due by then
        due = [j for j in kept if j <= k - 1]
        assert out[k] == (due[-1] if due else None)


# The controller core: the three delay models, stamped states in, commands out.

def random_states(n, seed=0):
    rng = np.random.default_rng(seed)
    return [(k * H, *map(float, rng.normal(scale=0.1, size=4))) for k in range(n)]


def skyhook_c(v1, v2):
    return PAPER.c_max if v2 * (v2 - v1) >= 0.0 else PAPER.c_min


@pytest.mark.parametrize('applies_to', ['relative_velocity', 'command'])
@pytest.mark.parametrize('n_delay', [0, 1, 10])
def test_core_gives_the_delay_model_exactly(applies_to, n_delay):
    cfg = DelayConfig(tau_s=n_delay * 1e-3, applies_to=applies_to)
    core = ControllerCore(make_law('skyhook_on_off', PAPER), PAPER, cfg)
    states = random_states(60)
    for k, (t, x1, v1, x2, v2) in enumerate(states):
        force, vr_sent = core.step(t, x1, v1, x2, v2)
        vr = v2 - v1
        if k < n_delay:                              # fill-up: passive at c_min, current vr
            assert (force, vr_sent) == (PAPER.c_min * vr, vr)
            continue
        _, _, v1d, _, v2d = states[k - n_delay]
        vrd = v2d - v1d
        c = skyhook_c(v1, v2) if applies_to == 'relative_velocity' else skyhook_c(v1d, v2d)
        assert force == c * vrd and vr_sent == vrd  # same floats, not approx
    assert core.initial_commands == n_delay


def test_core_initial_command_options():
    for initial, coeff in (('c_max', PAPER.c_max), ('zero', 0.0)):
        core = ControllerCore(make_law('skyhook_on_off', PAPER), PAPER, DelayConfig(initial_command=initial))
        force, vr = core.step(0, 0.0, 0.1, 0.0, 0.3)
        assert force == coeff * (0.3 - 0.1) and vr == 0.3 - 0.1


def test_core_refuses_out_of_order_states_without_feeding_the_law():
    core = ControllerCore(make_law('add', PAPER), PAPER, DelayConfig(tau_s=0.0, applies_to='command'))
    core.step(2 * H, 0.0, 0.0, 0.0, 0.1)
    with pytest.raises(StampOrderError):
        core.step(2 * H, 0.0, 0.0, 0.0, 5.0)
    with pytest.raises(StampOrderError):
        core.step(H, 0.0, 0.0, 0.0, 5.0)
    # the ADD estimate still uses the state at 2 ms: (0.09 - 0.1) / 1 ms < 0 with vr > 0
    force, vr = core.step(3 * H, 0.0, 0.0, 0.0, 0.09)
    assert force == PAPER.c_min * 0.09 and core.steps == 2


def test_delay_model_names_and_the_refused_combinations():
    assert delay_model_name('relative_velocity', 'force') == 'paper'
    assert delay_model_name('command', 'force') == 'force'
    assert delay_model_name('command', 'semi_active') == 'coefficient'
    with pytest.raises(ParameterError):
        delay_model_name('relative_velocity', 'semi_active')


def test_core_reset_starts_a_new_run():
    core = ControllerCore(make_law('add', PAPER), PAPER, DelayConfig(tau_s=0.002, applies_to='command'))
    first = [core.step(k * H, 0.0, 0.01 * k, 0.0, 0.1 - 0.03 * k) for k in range(6)]
    core.reset()
    again = [core.step(k * H, 0.0, 0.01 * k, 0.0, 0.1 - 0.03 * k) for k in range(6)]
    assert again == first and core.initial_commands == 4


class ConstantForce(Law):
    """A force-output law: F = force_n whatever the state."""

    name = 'test_constant_force'
    output = 'force'
    parameters = {'force_n': 10.0}

    def command(self, t_ns, x1, v1, x2, v2):
        return self.values['force_n'] + t_ns * 1e-6       # 10 N plus the stamp in ms, to see the delay


def test_force_laws_run_with_command_delay_only():
    law = ConstantForce(PAPER)
    with pytest.raises(ParameterError) as err:
        ControllerCore(law, PAPER, DelayConfig(applies_to='relative_velocity'))
    assert err.value.name == 'delay_applies_to'
    core = ControllerCore(law, PAPER, DelayConfig(tau_s=0.002, applies_to='command', initial_command='zero'))
    out = [core.step(k * H, 0.0, 0.1 * k, 0.0, 0.05) for k in range(5)]
    assert [f for f, _ in out] == [0.0, 0.0, 10.0, 11.0, 12.0]
    assert [vr for _, vr in out] == [0.05 - 0.1 * k for k in (0, 1, 0, 1, 2)]


def test_respond_repeats_restarts_and_rejects_as_a_live_controller_must():
    vehicle = QuarterCarParams()

    def controller(**kwargs):
        return ControllerCore(make_law('skyhook_on_off', vehicle), vehicle,
                              DelayConfig(tau_s=0.002, applies_to='command'), **kwargs)
    core, twin = controller(restart_jump_back_s=0.5), controller()
    states = [(k * 1_000_000, 0.001 * k, 0.1, -0.002 * k, 0.3 - 0.1 * k) for k in range(6)]
    answers = []
    for state in states:
        command, event = core.respond(*state)
        assert (command, event) == (twin.step(*state), None)
        answers.append(command)
    command, event = core.respond(*states[-1])                   # the plant re-sent the last state
    assert event == REPEATED and command is answers[-1]
    assert core.respond(states[-1][0], 0.5, 0.1, 0.0, 0.0) == (None, OUT_OF_ORDER)   # same stamp, other values
    assert core.respond(*states[2]) == (None, OUT_OF_ORDER)     # back by less than restart_jump_back_s
    late_ns = 5_000_000_000
    assert core.respond(late_ns, 0.0, 0.0, 0.0, 0.0)[1] is None
    fresh = controller()
    for state in states[:3]:                                     # back by 5 s: a new run, law and queue anew
        command, event = core.respond(*state)
        assert command == fresh.step(*state) and event == (RESTARTED if state is states[0] else None)
    assert core.restarted_from_ns == late_ns
