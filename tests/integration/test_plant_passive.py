"""Road and plant nodes as processes: the passive rig against the exact linear response."""

import math

import numpy as np
import pytest
from rig_fixture import Rig
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from topic_probe import TopicProbe

from skyhook_bringup.node_processes import NodeProcess, find_executable, wait_all
from skyhook_common.topics import CLOCK, PLANT_SIGNALS, PLANT_STATE, ROAD_PROFILE, SIGNAL_NAMES
from skyhook_common.vehicle import QuarterCarParams
from skyhook_plant.quarter_car import passive_transmissibility

pytestmark = pytest.mark.integration

FREQS_HZ = (1.3, 10.6)
DWELL_S = 12.0
AMPLITUDE_M = 0.01


def test_every_node_resolves_like_ros2_run():
    for package, executable in [('skyhook_plant', 'plant_node'), ('skyhook_plant', 'road_node')]:
        path = find_executable(package, executable)
        assert path.parts[-3:] == ('lib', package, executable)
        assert path.parents[2].name == package and path.parents[3].name == 'install'


@pytest.fixture(scope='module')
def passive_run(tmp_path_factory):
    logs = tmp_path_factory.mktemp('passive')
    with TopicProbe({PLANT_STATE: JointState, PLANT_SIGNALS: JointState, ROAD_PROFILE: JointState,
                     CLOCK: Clock}) as probe:
        rig = Rig(logs, {'road': {'profile': 'stepped_sine', 'stepped_sine.freqs_hz': list(FREQS_HZ),
                                  'stepped_sine.dwell_s': [DWELL_S], 'stepped_sine.amplitude_m': AMPLITUDE_M},
                         'plant': {'damper_mode': 'passive', 'passive_zeta': 0.15}}, readers=probe.messages).start()
        assert rig.wait_for_plant() == 0, rig.tail()
        assert wait_all([rig['road']], timeout_s=30.0), rig.tail()
        rig.assert_clean_stop()
        plant = rig['plant']
        expected = round(len(FREQS_HZ) * DWELL_S * 1000) + 1
        assert probe.wait_for(lambda: len(probe.messages[PLANT_STATE]) >= expected
                              and len(probe.messages[CLOCK]) >= expected, 30.0), 'the probe missed states'
    return probe.messages, plant.log_text()


def test_stamps_form_the_control_grid(passive_run):
    messages, plant_log = passive_run
    stamps = np.array([m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in messages[PLANT_STATE]])
    assert len(stamps) == round(len(FREQS_HZ) * DWELL_S * 1000) + 1, plant_log[-1500:]
    assert np.array_equal(stamps, np.arange(len(stamps)) * 1_000_000)
    clock = [m.clock.sec * 10**9 + m.clock.nanosec for m in messages[CLOCK]]
    assert clock == list(stamps)
    assert tuple(messages[PLANT_SIGNALS][0].name) == SIGNAL_NAMES


@pytest.mark.parametrize('index', range(len(FREQS_HZ)))
def test_steady_amplitude_matches_exact_transmissibility(passive_run, index):
    messages, _ = passive_run
    x2 = np.array([m.position[1] for m in messages[PLANT_STATE]])
    t = np.arange(len(x2)) * 1e-3
    end = (index + 1) * DWELL_S
    window = (t >= end - 2.0) & (t < end)
    measured = 0.5 * (x2[window].max() - x2[window].min()) / AMPLITUDE_M
    exact = float(passive_transmissibility(QuarterCarParams(), FREQS_HZ[index], QuarterCarParams().c_max))
    assert measured == pytest.approx(exact, rel=0.005)
    # The first harmonic (least squares over whole cycles) is free of peak-sampling error:
    # the discretized plant is within 1e-4 of the exact response.
    w = 2 * math.pi * FREQS_HZ[index]
    cycles = math.floor(2.0 * FREQS_HZ[index])
    fit = (t >= end - cycles / FREQS_HZ[index]) & (t < end)
    basis = np.column_stack([np.cos(w * t[fit]), np.sin(w * t[fit]), np.ones(fit.sum())])
    coeffs, *_ = np.linalg.lstsq(basis, x2[fit], rcond=None)
    assert math.hypot(coeffs[0], coeffs[1]) / AMPLITUDE_M == pytest.approx(exact, rel=1e-4)


def test_signals_are_consistent_with_state(passive_run):
    messages, _ = passive_run
    states = messages[PLANT_STATE]
    signals = messages[PLANT_SIGNALS]
    assert len(signals) == len(states) - 1
    i_stroke = SIGNAL_NAMES.index('suspension_stroke')
    i_accel = SIGNAL_NAMES.index('body_acceleration')
    for k in (100, 5000, 20000):
        x1, x2 = states[k].position
        assert signals[k].position[i_stroke] == pytest.approx(x2 - x1, abs=1e-15)
        v = [states[k + j].velocity[1] for j in (-2, -1, 1, 2)]
        dv = (v[0] - 8 * v[1] + 8 * v[2] - v[3]) / 12e-3  # fourth-order central difference
        assert signals[k].position[i_accel] == pytest.approx(dv, rel=1e-4, abs=1e-6)


def test_bad_parameter_is_refused_with_its_name(tmp_path):
    for params, name in [({'period_s': -0.001}, 'period_s'), ({'m1': 0.0}, 'm1'), ({'mode': 'turbo'}, 'mode'),
                         ({'zeta_min': 0.5}, 'zeta_min'), ({'damper_mode': 'magic'}, 'damper_mode'),
                         ({'m2': 'heavy'}, 'm2'), ({'min_clock_subscribers': -1}, 'min_clock_subscribers'),
                         ({'min_signals_subscribers': -1}, 'min_signals_subscribers')]:
        plant = NodeProcess('skyhook_plant', 'plant_node', tmp_path / f'{name}.log', params)
        code = plant.wait(30.0)
        plant.stop()
        assert code == 2, plant.log_text()
        assert f"parameter '{name}'" in plant.log_text()
    road = NodeProcess('skyhook_plant', 'road_node', tmp_path / 'road.log', {'harmonic.freq_hz': -1.0})
    assert road.wait(30.0) == 2
    road.stop()
    assert "parameter 'harmonic.freq_hz'" in road.log_text()


def test_realtime_mode_keeps_the_grid_and_reports_its_timing(tmp_path):
    """Paced by the wall clock: same stamps, same physics; timing figures land in the summary."""
    summary = tmp_path / 'summary.json'
    with TopicProbe({PLANT_STATE: JointState}) as probe:
        rig = Rig(tmp_path, {'road': {'profile': 'harmonic', 'harmonic.freq_hz': 1.3, 'harmonic.duration_s': 2.5},
                             'plant': {'damper_mode': 'passive', 'mode': 'realtime', 'rate_factor': 1.0,
                                       'duration_s': 2.0, 'summary_file': str(summary)}},
                  readers=probe.messages).start()
        assert rig.wait_for_plant(60.0) == 0, rig.tail()
        rig.assert_clean_stop()
        assert probe.wait_for(lambda: len(probe.messages[PLANT_STATE]) >= 2001, 5.0), 'states missing'
    import json
    result = json.loads(summary.read_text())
    assert result['mode'] == 'realtime' and result['steps'] == 2000
    assert {'jitter_p50_s', 'jitter_p99_s', 'jitter_max_s', 'overruns'} <= set(result)
    stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in probe.messages[PLANT_STATE]]
    assert stamps == [k * 1_000_000 for k in range(2001)]


def test_plant_announces_its_parameters_again_at_the_end_of_a_run(tmp_path):
    """A run shorter than service discovery still leaves the analysis the plant's parameters."""
    from rcl_interfaces.msg import ParameterEvent
    from rclpy.parameter import parameter_value_to_python
    with TopicProbe({PLANT_STATE: JointState, '/parameter_events': ParameterEvent}) as probe:
        rig = Rig(tmp_path, {'road': {'profile': 'harmonic', 'harmonic.freq_hz': 1.3, 'harmonic.duration_s': 0.5},
                             'plant': {'damper_mode': 'passive', 'passive_zeta': 0.2}},
                  readers=[PLANT_STATE]).start()
        assert rig.wait_for_plant(60.0) == 0, rig.tail()
        rig.assert_clean_stop()
        assert probe.wait_for(lambda: len(probe.messages[PLANT_STATE]) >= 501, 5.0), 'states missing'
        events = [e for e in probe.messages['/parameter_events'] if e.node == '/plant' and e.changed_parameters]
    assert events, 'no re-announcement from /plant'
    values = {p.name: parameter_value_to_python(p.value) for p in events[-1].changed_parameters}
    assert values['damper_mode'] == 'passive' and values['passive_zeta'] == 0.2 and values['m2'] == 240.0
    assert {'period_s', 'substeps', 'zeta_max', 'use_sim_time'} <= set(values)


ROADS = [
    {'profile': 'chirp', 'chirp.f0_hz': 0.5, 'chirp.f1_hz': 15.0, 'chirp.sweep_s': 2.0, 'chirp.method': 'linear'},
    {'profile': 'iso8608', 'iso8608.road_class': 'D', 'iso8608.speed_mps': 15.0, 'iso8608.duration_s': 3.0,
     'iso8608.seed': 7, 'iso8608.n_waves': 300},
    {'profile': 'bump', 'bump.height_m': 0.04, 'bump.length_m': 0.4, 'bump.speed_mps': 5.0, 'bump.start_s': 0.5,
     'bump.duration_s': 3.0},
]


@pytest.mark.parametrize('road', ROADS, ids=[r['profile'] for r in ROADS])
def test_each_road_through_the_road_node_is_its_profile_and_the_plant_the_replica(tmp_path, road):
    from skyhook_analysis.numerics.replica import road_sample_arrays, setup_from_parameters
    from skyhook_common.stamps import stamp_to_ns
    from skyhook_plant.road import profile_from_parameters
    duration_s = 2.0
    with TopicProbe({PLANT_STATE: JointState, ROAD_PROFILE: JointState}) as probe:
        rig = Rig(tmp_path, {'road': road, 'plant': {'damper_mode': 'passive', 'duration_s': duration_s}},
                  readers=probe.messages).start()
        plant = rig['plant']
        steps = round(duration_s * 1000)
        # The data is what this test checks (clean exits are checked elsewhere): wait for it,
        # not for the processes to end.
        assert probe.wait_for(lambda: len(probe.messages[PLANT_STATE]) >= steps + 1
                              and stamp_to_ns(probe.messages[ROAD_PROFILE][-1].header.stamp) >= steps * 1_000_000
                              and 'plant done (duration reached)' in plant.log_text(), 60.0), plant.log_text()[-2000:]
        rig.stop()
    profile = profile_from_parameters(road)
    stamps = np.array([stamp_to_ns(m.header.stamp) for m in probe.messages[ROAD_PROFILE]])
    published = np.array([[m.position[0], m.velocity[0]] for m in probe.messages[ROAD_PROFILE]])
    expected_stamps, x, v = road_sample_arrays(profile, int(stamps[-1]), 1_000_000)
    assert np.array_equal(stamps, expected_stamps) and stamps[-1] >= steps * 1_000_000
    assert np.array_equal(published, np.column_stack([x, v])), 'the samples are the profile at the stamps'
    assert np.ptp(x) > 1e-3, 'the road moved'
    states = np.array([[m.position[0], m.velocity[0], m.position[1], m.velocity[1]]
                       for m in probe.messages[PLANT_STATE]])
    sim = setup_from_parameters({'damper_mode': 'passive'}).simulate(profile, duration_s)
    assert np.array_equal(states, sim.states)
