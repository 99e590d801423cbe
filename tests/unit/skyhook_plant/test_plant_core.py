"""The plant's discrete core: road interpolation, damper modes, steady response."""

import math

import numpy as np
import pytest

from skyhook_common.errors import ParameterError
from skyhook_common.vehicle import QuarterCarParams
from skyhook_plant.plant_core import PlantConfig, PlantCore, RoadGapError, RoadSampleBuffer
from skyhook_plant.quarter_car import passive_transmissibility
from skyhook_plant.road import HarmonicRoad

PAPER = QuarterCarParams()


def fill(buffer, profile, t_end_s, period_ns):
    for k in range(round(t_end_s * 1e9 / period_ns) + 1):
        x, v = profile.sample(k * period_ns * 1e-9)
        buffer.append(k * period_ns, float(x), float(v))


def test_hermite_buffer_is_exact_on_cubics():
    buf = RoadSampleBuffer()
    f = lambda t: (2 * t**3 - t**2 + 0.5 * t - 1, 6 * t**2 - 2 * t + 0.5)  # noqa: E731
    for k in range(5):
        buf.append(k * 250_000_000, *f(k * 0.25))
    for t in np.linspace(0, 1, 37):
        x, v = buf.evaluate(float(t))
        assert x == pytest.approx(f(t)[0], abs=1e-12) and v == pytest.approx(f(t)[1], abs=1e-12)


def test_hermite_buffer_on_a_harmonic_road_at_the_control_period():
    road = HarmonicRoad(amplitude_m=0.01, freq_hz=20.0)
    buf = RoadSampleBuffer()
    fill(buf, road, 0.2, 1_000_000)
    t = np.linspace(0.0, 0.2, 1001)
    x = np.array([buf.evaluate(float(s))[0] for s in t])
    w_h = 2 * math.pi * 20.0 * 1e-3
    assert np.max(np.abs(x - road.sample(t)[0])) < 0.01 * w_h**4 / 384 * 1.5


def test_buffer_rejects_out_of_order_and_non_finite_and_reports_gaps():
    buf = RoadSampleBuffer()
    buf.append(0, 0.0, 0.0)
    buf.append(1000, 0.0, 0.0)
    with pytest.raises(ValueError):
        buf.append(1000, 0.0, 0.0)
    with pytest.raises(ValueError):
        buf.append(2000, float('nan'), 0.0)
    with pytest.raises(RoadGapError):
        buf.evaluate(3e-6)
    for k in range(2, 3000):
        buf.append(k * 1000, 0.0, 0.0)
    buf.discard_before(1000)
    assert buf.first_stamp_ns == 0, 'the sample before the stamp stays'
    buf.discard_before(2_000_000)
    assert buf.first_stamp_ns == 1_999_000, 'a batch gone, the sample before the stamp kept'
    assert buf.evaluate(2.5e-3) == (0.0, 0.0)


@pytest.mark.parametrize('kwargs, name', [
    ({'period_s': 0.0}, 'period_s'), ({'period_s': 1e-10}, 'period_s'), ({'substeps': 0}, 'substeps'),
    ({'damper_mode': 'magic'}, 'damper_mode'), ({'passive_zeta': -1.0}, 'passive_zeta'),
])
def test_invalid_plant_config_is_named(kwargs, name):
    with pytest.raises(ParameterError) as err:
        PlantConfig(**kwargs)
    assert err.value.name == name


def test_damper_modes():
    core = PlantCore(PAPER, PlantConfig(damper_mode='semi_active'))
    c = 0.5 * (PAPER.c_min + PAPER.c_max)
    assert core.damper_hold(c * 0.3, 0.3) == (0.0, pytest.approx(c))
    assert core.damper_hold(0.0, 0.0) == (0.0, pytest.approx(c))         # vr = 0 keeps the coefficient
    assert core.damper_hold(1e9, 0.1) == (0.0, PAPER.c_max)
    assert core.damper_hold(-5.0, 0.1) == (0.0, PAPER.c_min)
    force = PlantCore(PAPER, PlantConfig(damper_mode='force'))
    assert force.damper_hold(123.0, 0.0) == (123.0, 0.0)
    assert force.damper_hold(123.0, 0.0, fallback=True) == (0.0, force.fallback_coeff)
    passive = PlantCore(PAPER, PlantConfig(damper_mode='passive', passive_zeta=0.15))
    assert passive.damper_hold(None, None) == (0.0, pytest.approx(PAPER.c_max))


@pytest.mark.parametrize('freq_hz', [1.3, 10.6])
def test_passive_steady_amplitude_matches_exact_transmissibility(freq_hz):
    """The discretized plant (buffer + ZOH of a passive coefficient) reproduces |H2|."""
    road = HarmonicRoad(amplitude_m=0.01, freq_hz=freq_hz)
    core = PlantCore(PAPER, PlantConfig(damper_mode='passive', passive_zeta=0.15))
    buf = RoadSampleBuffer()
    fill(buf, road, 20.0, core.config.period_ns)
    x2 = []
    while core.time_ns < 20_000_000_000:
        force, coeff = core.damper_hold(None, None)
        core.step(buf.evaluate, force, coeff)
        if core.time_ns > 16_000_000_000:
            x2.append(core.state[2])
    amplitude = 0.5 * (max(x2) - min(x2)) / road.amplitude_m
    assert amplitude == pytest.approx(float(passive_transmissibility(PAPER, freq_hz, PAPER.c_max)), rel=1e-4)


def test_buffer_counts_a_missing_sample_on_the_grid():
    buf = RoadSampleBuffer()
    for k in (0, 1, 2, 4, 5, 6):
        buf.append(k * 1000, 0.0, 0.0)
    assert buf.spacing_changes == 2  # 1 -> 2 periods at k = 4, back to 1 at k = 5


def test_interpolation_does_not_depend_on_how_much_road_has_arrived():
    """A buffer that has just enough road gives the same floats as a full one."""
    road = HarmonicRoad(amplitude_m=0.01, freq_hz=7.3)
    full, lagging = RoadSampleBuffer(), RoadSampleBuffer()
    fill(full, road, 0.05, 1_000_000)
    times = [k * 1e-3 + d for k in range(1, 40) for d in (0.0, 2.5e-4, 5e-4, 1e-3 - 1e-19, 1e-3)]
    for t in times:
        while lagging.last_stamp_ns is None or lagging.last_stamp_ns < round(t * 1e9):
            k = 0 if lagging.last_stamp_ns is None else lagging.last_stamp_ns // 1_000_000 + 1
            x, v = road.sample(k * 1_000_000 * 1e-9)
            lagging.append(k * 1_000_000, float(x), float(v))
        assert full.evaluate(t) == lagging.evaluate(t), t


def test_a_live_fallback_zeta_changes_the_fail_safe_damper_and_a_bad_one_changes_nothing():
    params = QuarterCarParams()
    core = PlantCore(params, PlantConfig(damper_mode='force'))
    core.set_fallback_zeta(0.4)
    assert core.damper_hold(None, None, fallback=True) == (0.0, params.damping_from_ratio(0.4))
    with pytest.raises(ParameterError, match='fallback_zeta'):
        core.set_fallback_zeta(-0.1)
    assert core.config.fallback_zeta == 0.4
