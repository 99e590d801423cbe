"""Road profiles: values, velocities, frequencies and the ISO 8608 spectrum."""

import math

import numpy as np
import pytest
from scipy.signal import welch

from skyhook_common.errors import ParameterError
from skyhook_plant.road import (
    ISO8608_CLASS_GD_N0_M3,
    BumpRoad,
    ChirpRoad,
    HarmonicRoad,
    Iso8608Road,
    SteppedSineRoad,
    make_profile,
)

PROFILES = [
    HarmonicRoad(amplitude_m=0.02, freq_hz=2.0),
    SteppedSineRoad(freqs_hz=(1.0, 2.5, 7.0), dwell_s=(1.3, 1.1, 1.0), amplitude_m=0.01),
    ChirpRoad(f0_hz=0.5, f1_hz=20.0, sweep_s=3.0, method='log'),
    ChirpRoad(f0_hz=0.5, f1_hz=20.0, sweep_s=3.0, method='linear'),
    Iso8608Road(road_class='C', speed_mps=15.0, duration_s=3.0, seed=3, n_waves=300),
    BumpRoad(height_m=0.05, length_m=0.5, speed_mps=5.0, start_s=0.5, duration_s=2.0),
]


@pytest.mark.parametrize('profile', PROFILES, ids=lambda p: type(p).__name__)
def test_velocity_is_the_derivative_of_displacement(profile):
    t = np.linspace(0.013, 2.9, 701)
    eps = 1e-6
    x_plus, _ = profile.sample(t + eps)
    x_minus, _ = profile.sample(t - eps)
    _, v = profile.sample(t)
    scale = max(np.max(np.abs(v)), 1e-12)
    assert np.max(np.abs((x_plus - x_minus) / (2 * eps) - v)) < 1e-4 * scale


@pytest.mark.parametrize('profile', PROFILES, ids=lambda p: type(p).__name__)
def test_samples_do_not_depend_on_how_the_stamps_were_batched(profile):
    """The road node samples in its own batches, the replica all at once: the same floats."""
    t = np.arange(3001) * 1e-3
    x_all, v_all = profile.sample(t)
    pieces = [profile.sample(t[a:b]) for a, b in ((0, 1), (1, 300), (300, 301), (301, 1777), (1777, 3001))]
    assert np.array_equal(np.concatenate([p[0] for p in pieces]), x_all)
    assert np.array_equal(np.concatenate([p[1] for p in pieces]), v_all)


def test_harmonic_is_b_cos_wt():
    road = HarmonicRoad(amplitude_m=0.02, freq_hz=2.0)
    x, v = road.sample(0.1)
    assert x == pytest.approx(0.02 * math.cos(0.4 * math.pi))
    assert v == pytest.approx(-0.02 * 4 * math.pi * math.sin(0.4 * math.pi))


def count_upward_crossings(x):
    return int(np.sum((x[:-1] < 0) & (x[1:] >= 0)))


def test_stepped_sine_dwells_at_each_frequency_with_continuous_phase():
    road = SteppedSineRoad(freqs_hz=(1.0, 4.0, 9.0), dwell_s=10.0, amplitude_m=0.01)
    assert road.duration_s == 30.0
    t = np.arange(0, 30.0, 1e-4)
    x, _ = road.sample(t)
    assert np.max(np.abs(np.diff(x))) < 0.01 * 2 * math.pi * 9.0 * 1e-4 * 1.01
    for i, f in enumerate(road.freqs_hz):
        seg = x[(t >= 10 * i) & (t < 10 * (i + 1))]
        assert abs(count_upward_crossings(seg) - 10 * f) <= 1
    assert list(road.frequency_hz([0.5, 15.0, 29.0])) == [1.0, 4.0, 9.0]


@pytest.mark.parametrize('method', ['linear', 'log'])
def test_chirp_frequency_is_what_it_says(method):
    road = ChirpRoad(f0_hz=1.0, f1_hz=10.0, sweep_s=20.0, method=method)
    t = np.linspace(0.5, 19.5, 50)
    dt = 1e-5
    measured = (road.phase_rad(t + dt) - road.phase_rad(t - dt)) / (2 * dt) / (2 * math.pi)
    assert np.allclose(measured, road.frequency_hz(t), rtol=1e-6)
    assert road.frequency_hz(0.0) == pytest.approx(1.0) and road.frequency_hz(20.0) == pytest.approx(10.0)
    # Cycles counted in the signal match the integral of the frequency.
    ts = np.arange(0.0, 20.0, 1e-4)
    x, _ = road.sample(ts)
    expected_cycles = road.phase_rad(20.0) / (2 * math.pi)
    assert abs(count_upward_crossings(x) - expected_cycles) <= 1.0


def test_iso8608_psd_matches_the_class_value():
    road = Iso8608Road(road_class='C', speed_mps=10.0, duration_s=2000.0, seed=7, n_waves=4000)
    ds = 0.05  # m, spatial sample step
    s = np.arange(0.0, 1.0 / (road.spatial_freqs[1] - road.spatial_freqs[0]), ds)
    x, _ = road.sample(s / road.speed_mps)
    n, psd = welch(x, fs=1.0 / ds, nperseg=16384)
    band = (n > 0.05) & (n < 2.0)
    ratio = psd[band] / road.displacement_psd(n[band])
    # Octave-band averages within 10 % of the class value.
    edges = 0.05 * 2.0 ** np.arange(0, 6)
    for lo, hi in zip(edges[:-1], edges[1:]):
        sel = (n[band] >= lo) & (n[band] < hi)
        assert abs(np.mean(ratio[sel]) - 1.0) < 0.10, (lo, hi, np.mean(ratio[sel]))


def test_iso8608_classes_scale_by_four_and_seed_is_reproducible():
    values = list(ISO8608_CLASS_GD_N0_M3.values())
    assert values[0] == 16e-6 and values[-1] == 262144e-6
    assert all(b / a == 4.0 for a, b in zip(values, values[1:]))
    a = Iso8608Road(road_class='B', seed=1, n_waves=100).sample(np.linspace(0, 5, 50))[0]
    b = Iso8608Road(road_class='B', seed=1, n_waves=100).sample(np.linspace(0, 5, 50))[0]
    c = Iso8608Road(road_class='B', seed=2, n_waves=100).sample(np.linspace(0, 5, 50))[0]
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_bump_shape():
    road = BumpRoad(height_m=0.05, length_m=0.5, speed_mps=5.0, start_s=1.0)
    x, _ = road.sample(np.array([0.9, 1.0, 1.05, 1.1, 1.2]))
    assert x[0] == 0.0 and x[1] == 0.0 and x[4] == 0.0
    assert x[2] == pytest.approx(0.05)


@pytest.mark.parametrize('kind, kwargs, name', [
    ('harmonic', {'freq_hz': 0.0}, 'freq_hz'),
    ('harmonic', {'amplitude_m': -1.0}, 'amplitude_m'),
    ('stepped_sine', {'freqs_hz': []}, 'freqs_hz'),
    ('stepped_sine', {'freqs_hz': [1.0, 2.0], 'dwell_s': [1.0, 2.0, 3.0]}, 'dwell_s'),
    ('chirp', {'method': 'cubic'}, 'method'),
    ('iso8608', {'road_class': 'Z'}, 'road_class'),
    ('bump', {'length_m': 0.0}, 'length_m'),
    ('harmonic', {'frequency': 2.0}, 'frequency'),
    ('spiral', {}, 'profile'),
])
def test_bad_road_parameters_are_named(kind, kwargs, name):
    with pytest.raises(ParameterError) as err:
        make_profile(kind, **kwargs)
    assert err.value.name == name
