"""ControllerCore.retune: a live tau, initial command or law acts from the next state on."""

from __future__ import annotations

import pytest

from skyhook_common.errors import ParameterError
from skyhook_common.vehicle import QuarterCarParams
from skyhook_controller.compensation import CompensationConfig
from skyhook_controller.controller_core import ControllerCore
from skyhook_controller.delay_queue import DelayConfig
from skyhook_controller.laws import make_law

H = 1_000_000
VEHICLE = QuarterCarParams()


def core(tau_s: float, **delay) -> ControllerCore:
    return ControllerCore(make_law('skyhook_on_off', VEHICLE), VEHICLE,
                          DelayConfig(tau_s=tau_s, applies_to='command', **delay))


def answered(controller: ControllerCore, ks) -> list[int]:
    """For each state k (relative velocity k mm/s), the state whose vr its command carries."""
    return [round(controller.step(k * H, 0.0, 0.0, 0.001, 0.001 * k)[1] * 1000) for k in ks]


def test_a_shorter_tau_releases_what_is_in_flight_at_once_and_the_newest_due_wins():
    controller = core(0.010)
    assert answered(controller, range(10, 30))[-1] == 19
    controller.retune(delay=DelayConfig(tau_s=0.004, applies_to='command'))
    # the in-flight entries 20..29 stay due at 30..39; entries from 30 on are due at k + 4 but
    # never before the last due one (a FIFO link): 30..35 come due with 29 at 39, the newest wins
    assert answered(controller, range(30, 50)) == [*range(20, 29), 35, *range(36, 46)]


def test_a_longer_tau_holds_the_last_released_value_until_the_first_new_entry_is_due():
    controller = core(0.002)
    answered(controller, range(0, 10))
    controller.retune(delay=DelayConfig(tau_s=0.005, applies_to='command'))
    assert answered(controller, range(10, 20)) == [8, 9, 9, 9, 9, 10, 11, 12, 13, 14]


def test_from_tau_zero_the_initial_command_fills_the_gap_and_a_new_law_takes_over():
    controller = core(0.0)
    assert answered(controller, range(0, 3)) == [0, 1, 2]
    controller.retune(delay=DelayConfig(tau_s=0.002, applies_to='command', initial_command='zero'))
    forces = [controller.step(k * H, 0.0, 0.0, 0.001, 0.001 * k)[0] for k in range(3, 7)]
    assert forces[:2] == [0.0, 0.0] and all(f != 0.0 for f in forces[2:])
    passive = make_law('passive', VEHICLE, passive_zeta=0.5)
    controller.retune(law=passive)
    force, vr = controller.step(7 * H, 0.0, 0.0, 0.001, 0.007)
    assert (force, vr) != (0.0, 0.0) and controller.law is passive


def test_tau_cannot_change_under_a_compensation_and_nothing_changes_then():
    controller = ControllerCore(make_law('skyhook_on_off', VEHICLE), VEHICLE,
                                DelayConfig(tau_s=0.01, applies_to='command'),
                                compensation=CompensationConfig(kind='predictor'))
    with pytest.raises(ParameterError, match="'tau_s' = 0.02 is invalid: cannot change at run time with compensation"):
        controller.retune(delay=DelayConfig(tau_s=0.02, applies_to='command'))
    assert controller.delay.tau_s == 0.01 and controller.queue.delay_ns == 10 * H
