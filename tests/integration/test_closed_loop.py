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
from sensor_msgs.msg import JointState
from topic_probe import TopicProbe

from skyhook_analysis.numerics.replica import simulate, steady_amplitude
from skyhook_bringup.node_processes import NodeProcess, wait_all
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
    recorder = TopicProbe({**{topic: JointState for topic in TOPICS}, DIAGNOSTICS: DiagnosticArray},
                          name='closed_loop_probe')
    procs = []
    try:
        ctrl = NodeProcess('skyhook_controller', 'controller_node', logs / 'controller.log',
                           {'diagnostics_period_s': 0.2, **controller})
        procs.append(ctrl)
        # Both ends must have matched before the first state: the probe's reader (seen from
        # here) and the controller's command writer (its diagnostics count its subscribers).
        assert recorder.wait_for(lambda: recorder.publisher_count(DAMPER_COMMAND) >= 1 and any(
            kv.key == 'command_subscribers' and int(kv.value) >= 1
            for array in recorder.messages[DIAGNOSTICS] for status in array.status for kv in status.values), 30.0)
        road_proc = NodeProcess('skyhook_plant', 'road_node', logs / 'road.log', {'min_subscribers': 1, **road})
        procs.append(road_proc)
        plant_proc = NodeProcess('skyhook_plant', 'plant_node', logs / 'plant.log', {
            'duration_s': duration_s, 'min_state_subscribers': 2, 'publish_signals': True, **plant})
        procs.append(plant_proc)
        assert recorder.wait_for(lambda: recorder.publisher_count(PLANT_STATE) >= 1, 30.0)
        finished = wait_all([plant_proc], timeout_s=120.0)
        assert finished and plant_proc.returncode == 0, plant_proc.log_text()[-3000:]
        steps = round(duration_s * 1000)
        # /plant/signals may start a few steps late: the plant waits for its state
        # subscribers only, so the recorder's signals reader can match after step 0
        last_signal = (steps - 1) * H_NS
        counts = lambda: {t: len(m) for t, m in recorder.messages.items()}  # noqa: E731
        assert recorder.wait_for(lambda: len(recorder.messages[PLANT_STATE]) >= steps + 1
                                 and len(recorder.messages[DAMPER_COMMAND]) >= steps
                                 and recorder.messages[PLANT_SIGNALS]
                                 and stamp_to_ns(recorder.messages[PLANT_SIGNALS][-1].header.stamp) == last_signal,
                                 20.0), counts()
        codes = [p.stop() for p in procs]
        assert codes == [0, 0, 0], [p.log_text()[-2000:] for p in procs]
        return (list(recorder.messages[PLANT_STATE]), list(recorder.messages[DAMPER_COMMAND]),
                list(recorder.messages[PLANT_SIGNALS]))
    finally:
        for p in procs:
            p.stop()
        recorder.close()


def as_arrays(states, commands, signals):
    stamps = np.array([stamp_to_ns(m.header.stamp) for m in states])
    x = np.array([[m.position[0], m.velocity[0], m.position[1], m.velocity[1]] for m in states])
    by_stamp = {stamp_to_ns(m.header.stamp): (m.effort[0], m.velocity[0]) for m in commands}
    assert len(by_stamp) == len(commands), 'one command per state stamp'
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
    seen = np.array([k for k in range(steps) if k * H_NS in applied])
    assert len(seen) > steps - 100 and seen[-1] == steps - 1
    assert np.array_equal([applied[k * H_NS] for k in seen], expected_force[seen])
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
