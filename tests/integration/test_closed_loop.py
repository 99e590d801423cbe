"""Road + plant + controller as processes in lockstep: the delay is exactly tau.

From what crossed the topics, the command every state should have received is
recomputed independently (vectorized law, index arithmetic for the delay) and must
match to the last bit, for all three delay models; the plant's applied damper force
must be that command held over the period; the whole state trajectory must equal the
offline discretized rig (discrete_rig.simulate) float for float; and the steady body
transmissibility from the live rig must agree with discrete_rig.
"""

from __future__ import annotations

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rig_fixture import Rig
from sensor_msgs.msg import JointState
from topic_probe import TopicProbe

from skyhook_analysis.numerics.replica import simulate, steady_amplitude
from skyhook_common.stamps import stamp_to_ns
from skyhook_common.topics import DAMPER_COMMAND, DIAGNOSTICS, PLANT_SIGNALS, PLANT_STATE, SIGNAL_NAMES
from skyhook_common.vehicle import QuarterCarParams
from skyhook_controller.delay_queue import DelayConfig
from skyhook_controller.laws import make_law, skyhook_on_off_coefficient
from skyhook_plant.plant_core import PlantConfig
from skyhook_plant.road import HarmonicRoad, SteppedSineRoad

pytestmark = pytest.mark.integration

H_NS = 1_000_000
VEHICLE = QuarterCarParams()
TOPICS = (PLANT_STATE, DAMPER_COMMAND, PLANT_SIGNALS)


def run_rig(logs, duration_s: float, road: dict, plant: dict, controller: dict):
    """Run the lockstep rig for duration_s; (states, commands, signals) as lists of messages."""
    with TopicProbe({**{topic: JointState for topic in TOPICS}, DIAGNOSTICS: DiagnosticArray},
                    name='closed_loop_probe') as probe, \
            Rig(logs, {'road': road, 'plant': {'duration_s': duration_s, 'publish_signals': True, **plant},
                       'controller': controller}, readers=TOPICS).start() as rig:
        assert rig.wait_for_plant() == 0, rig.tail()
        steps = round(duration_s * 1000)
        counts = lambda: {t: len(m) for t, m in probe.messages.items()}  # noqa: E731
        assert probe.wait_for(lambda: len(probe.messages[PLANT_STATE]) >= steps + 1
                              and len(probe.messages[DAMPER_COMMAND]) >= steps
                              and len(probe.messages[PLANT_SIGNALS]) >= steps, 20.0), (counts(), rig.tail())
        rig.assert_clean_stop()
        return (list(probe.messages[PLANT_STATE]), list(probe.messages[DAMPER_COMMAND]),
                list(probe.messages[PLANT_SIGNALS]))


def unique_by_stamp(messages, values) -> dict:
    """{stamp: values(message)}; a message sent twice (the plant re-sends its first state
    until the controller's writer has matched it, which answers it again) must repeat itself."""
    out = {}
    for m in messages:
        stamp, value = stamp_to_ns(m.header.stamp), values(m)
        assert out.setdefault(stamp, value) == value, f'two different messages stamped {stamp} ns'
    return out


def as_arrays(states, commands, signals):
    by_state = unique_by_stamp(states, lambda m: (m.position[0], m.velocity[0], m.position[1], m.velocity[1]))
    stamps = np.array(sorted(by_state))
    x = np.array([by_state[s] for s in stamps])
    by_stamp = unique_by_stamp(commands, lambda m: (m.effort[0], m.velocity[0]))
    cmd = np.array([by_stamp[s] for s in stamps[:-1]])
    i_force = SIGNAL_NAMES.index('damper_force')
    applied = {stamp_to_ns(m.header.stamp): m.position[i_force] for m in signals}
    return stamps, x, cmd, applied


def first_mismatch(a, b) -> str:
    bad = np.flatnonzero(np.any(a != b, axis=-1) if a.ndim > 1 else a != b)
    return f'first mismatch at step {bad[0]} of {len(a)}: {a[bad[0]]} != {b[bad[0]]}' if len(bad) else ''


def expected_commands(x, n_delay, applies_to, initial_coeff):
    """The command each state should get, recomputed with arrays (not ControllerCore)."""
    v1, v2 = x[:-1, 1], x[:-1, 3]
    vr = v2 - v1
    c_now = skyhook_on_off_coefficient(v2, vr, VEHICLE.c_min, VEHICLE.c_max)
    k = np.arange(len(vr))
    d = np.maximum(k - n_delay, 0)
    vr_sent = np.where(k < n_delay, vr, vr[d])
    c_used = c_now if applies_to == 'relative_velocity' else c_now[d]
    force = np.where(k < n_delay, initial_coeff * vr, c_used * vr_sent)
    return np.column_stack([force, vr_sent])


def expected_applied_force(x, cmd, damper_mode):
    """Damper force the plant applies over period k for command k (plant_core's hold rules)."""
    vr_now = x[:-1, 3] - x[:-1, 1]
    if damper_mode == 'force':
        return cmd[:, 0] + 0.0 * vr_now
    coeff = np.empty(len(cmd))
    held = VEHICLE.c_min
    for k, (force, vr) in enumerate(cmd):
        if vr:
            held = min(max(force / vr, VEHICLE.c_min), VEHICLE.c_max)
        coeff[k] = held
    return coeff * vr_now


DELAY_MODELS = [  # name, delay_applies_to, damper_mode, tau_s, effective periods, clock_every_n
    ('paper', 'relative_velocity', 'force', 0.01, 10, 1),
    ('force', 'command', 'force', 0.01, 10, 7),              # decimated /clock: same delay
    ('coefficient', 'command', 'semi_active', 0.0104, 10, 1),   # rounded to 10 periods
]


@pytest.mark.parametrize('model, applies_to, damper_mode, tau_s, n_delay, clock_every_n', DELAY_MODELS,
                         ids=[m[0] for m in DELAY_MODELS])
def test_commands_are_the_law_delayed_by_exactly_tau(tmp_path, model, applies_to, damper_mode, tau_s, n_delay,
                                                    clock_every_n):
    duration_s = 1.5
    road = {'profile': 'harmonic', 'harmonic.freq_hz': 2.5, 'harmonic.amplitude_m': 0.01}
    states, commands, signals = run_rig(
        tmp_path, duration_s, road, {'damper_mode': damper_mode, 'clock_every_n': clock_every_n},
        {'law': 'skyhook_on_off', 'tau_s': tau_s, 'delay_applies_to': applies_to, 'use_sim_time': True})
    stamps, x, cmd, applied = as_arrays(states, commands, signals)
    steps = round(duration_s * 1000)
    assert np.array_equal(stamps, np.arange(steps + 1) * H_NS)
    expected = expected_commands(x, n_delay, applies_to, VEHICLE.c_min)
    assert np.array_equal(cmd, expected), f'first mismatch at step {np.argmax(np.any(cmd != expected, axis=1))}'
    # a delay of one period more or less would not match: the test can tell
    assert not np.array_equal(cmd, expected_commands(x, n_delay + 1, applies_to, VEHICLE.c_min))
    assert not np.array_equal(cmd, expected_commands(x, n_delay - 1, applies_to, VEHICLE.c_min))
    switches = np.count_nonzero(np.diff(cmd[n_delay:, 0] / np.where(cmd[n_delay:, 1] == 0, 1, cmd[n_delay:, 1]) > 100))
    assert switches > 10, 'the law must switch often for this test to mean something'
    expected_force = expected_applied_force(x, cmd, damper_mode)
    # The plant waits for the probe's /plant/signals reader too: every step's force is seen.
    assert sorted(applied) == [k * H_NS for k in range(steps)]
    assert np.array_equal([applied[k * H_NS] for k in range(steps)], expected_force)
    sim = simulate(VEHICLE, PlantConfig(damper_mode=damper_mode), HarmonicRoad(amplitude_m=0.01, freq_hz=2.5),
                   duration_s, law=make_law('skyhook_on_off', VEHICLE),
                   delay=DelayConfig(tau_s=tau_s, applies_to=applies_to))
    assert sim.delay_model == model
    assert np.array_equal(x, sim.states), first_mismatch(x, sim.states)
    assert np.array_equal(cmd, sim.commands)


FREQS_HZ = (1.3, 10.6)
DWELL_S = 6.0
AMPLITUDE_M = 0.01


@pytest.mark.parametrize('tau_s', [0.0, 0.01])
def test_live_transmissibility_agrees_with_the_discretized_rig(tmp_path, tau_s):
    road = {'profile': 'stepped_sine', 'stepped_sine.freqs_hz': list(FREQS_HZ),
            'stepped_sine.dwell_s': [DWELL_S], 'stepped_sine.amplitude_m': AMPLITUDE_M}
    duration_s = DWELL_S * len(FREQS_HZ)
    states, commands, signals = run_rig(tmp_path, duration_s, road, {'damper_mode': 'force'},
                                        {'law': 'skyhook_on_off', 'tau_s': tau_s,
                                         'delay_applies_to': 'relative_velocity'})
    stamps, x, cmd, _ = as_arrays(states, commands, signals)
    sim = simulate(VEHICLE, PlantConfig(), SteppedSineRoad(freqs_hz=FREQS_HZ, dwell_s=(DWELL_S,),
                                                           amplitude_m=AMPLITUDE_M),
                   duration_s, law=make_law('skyhook_on_off', VEHICLE), delay=DelayConfig(tau_s=tau_s))
    t = stamps * 1e-9
    for i, freq in enumerate(FREQS_HZ):
        end = (i + 1) * DWELL_S
        live = steady_amplitude(t, x[:, 2], freq, end, 2.0).first_harmonic / AMPLITUDE_M
        offline = sim.body_transmissibility(freq, AMPLITUDE_M, end, 2.0).first_harmonic
        assert live == pytest.approx(offline, rel=0.005)
        assert 0.05 < live < 5.0
    assert np.array_equal(x, sim.states), first_mismatch(x, sim.states)


OTHER_LAWS = [  # law, its parameters, delay_applies_to, damper_mode
    ('passive', {'passive_zeta': 0.3}, 'command', 'semi_active'),
    ('skyhook_continuous', {'sky_zeta': 0.4}, 'command', 'semi_active'),
    ('groundhook_on_off', {}, 'relative_velocity', 'force'),
    ('hybrid', {'hybrid_alpha': 0.3}, 'command', 'semi_active'),
    ('add', {}, 'command', 'force'),
]


@pytest.mark.parametrize('law, values, applies_to, damper_mode', OTHER_LAWS, ids=[w[0] for w in OTHER_LAWS])
def test_every_law_through_the_controller_node_is_the_replica_to_the_last_bit(tmp_path, law, values, applies_to,
                                                                             damper_mode):
    duration_s = 1.0
    road = {'profile': 'harmonic', 'harmonic.freq_hz': 7.0, 'harmonic.amplitude_m': 0.01}
    states, commands, signals = run_rig(tmp_path, duration_s, road, {'damper_mode': damper_mode},
                                        {'law': law, **values, 'tau_s': 0.005, 'delay_applies_to': applies_to})
    _, x, cmd, _ = as_arrays(states, commands, signals)
    sim = simulate(VEHICLE, PlantConfig(damper_mode=damper_mode), HarmonicRoad(amplitude_m=0.01, freq_hz=7.0),
                   duration_s, law=make_law(law, VEHICLE, **values),
                   delay=DelayConfig(tau_s=0.005, applies_to=applies_to))
    assert np.array_equal(x, sim.states), first_mismatch(x, sim.states)
    assert np.array_equal(cmd, sim.commands), first_mismatch(cmd, sim.commands)
    assert len(np.unique(np.round(cmd[10:, 0], 12))) > 100, 'the law acted: commands vary'
