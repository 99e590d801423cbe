"""Response classes from the spectrum, on signals whose class is known by construction."""

import math

import numpy as np
import pytest

from skyhook_analysis.live.spectrum import classify_response, spectrum_start_s
from skyhook_analysis.report.control_rate import gap_columns

F_HZ = 10.6
T_S = np.arange(0.0, 10.0, 1e-3)
W = 2 * math.pi * F_HZ


def _forced(t=T_S):
    """A periodic response at the excitation period: first harmonic 1, second and third harmonics."""
    return np.cos(W * t + 0.3) + 0.2 * np.cos(2 * W * t) + 0.05 * np.sin(3 * W * t + 1.0) + 0.01


@pytest.mark.parametrize('extra, kind, off_hz', [
    (0.0 * T_S, 'periodic', None),
    (0.02 * np.cos(2 * math.pi * 1.3 * T_S), 'periodic', 1.3),                      # below 5 %: periodic
    (0.3 * np.cos(W / 3 * T_S + 0.2), 'subharmonic', F_HZ / 3),
    (0.2 * np.cos(2 * W / 3 * T_S), 'subharmonic', 2 * F_HZ / 3),
    (0.3 * np.cos(2 * math.pi * 1.27 * T_S), 'quasi_periodic', 1.27),
    (0.05 * np.exp(0.5 * T_S) * np.cos(2 * math.pi * 1.27 * T_S), 'growing', 1.27),
    (0.5 * np.exp(-0.3 * T_S) * np.cos(2 * math.pi * 1.27 * T_S), 'settling', 1.27),
])
def test_classes_of_constructed_responses(extra, kind, off_hz):
    body = _forced() + extra
    result = classify_response(T_S, body, 0.5 * body, F_HZ)
    assert result.kind == kind, result
    if off_hz is not None:
        assert result.off_freq_hz == pytest.approx(off_hz, abs=0.1)
    if kind == 'subharmonic':
        assert result.subharmonic_order == 3
    assert result.stroke_off_amplitude_ratio == pytest.approx(result.off_amplitude_ratio, rel=1e-6)


def test_a_pure_forced_response_leaves_nothing():
    result = classify_response(T_S, _forced(), _forced(), F_HZ)
    assert result.off_amplitude_ratio < 1e-9 and result.window_s == pytest.approx(math.floor(10 * F_HZ) / F_HZ)


def test_a_beating_transient_is_not_called_growing():
    """A small slow component that rises over the window while the response as a whole does not grow."""
    beat = 0.1 * np.sin(math.pi * T_S / 20.0) * np.cos(2 * math.pi * 1.27 * T_S)
    assert classify_response(T_S, _forced() + beat, _forced(), F_HZ).kind == 'quasi_periodic'


def test_too_short_a_window_is_a_value_error():
    with pytest.raises(ValueError):
        classify_response(T_S[:100], _forced(T_S[:100]), _forced(T_S[:100]), F_HZ)


def test_the_spectrum_window_keeps_out_the_dwells_first_half():
    assert spectrum_start_s(100.0, 120.0, 10.0) == 110.0
    assert spectrum_start_s(100.0, 110.0, 10.0) == 105.0


def test_the_three_gaps_multiply_to_live_over_averaging():
    row = {'peak_ratio': 0.14, 'harmonic_ratio': 0.122, 'replica_peak_ratio': 0.14, 'replica_harmonic_ratio': 0.1221,
           'offline_max_ratio': 0.1156, 'offline_harmonic_ratio': 0.1207, 'averaging_ratio': 0.125}
    gaps = gap_columns(row)
    for measure, live in (('peak', 0.14), ('h1', 0.122)):
        product = math.prod(1.0 + gaps[f'gap_{part}_{measure}'] for part in ('transport', 'sampling', 'method'))
        assert product == pytest.approx(live / 0.125, rel=1e-12)
    assert gaps['gap_transport_peak'] == 0.0
    assert math.isnan(gap_columns(row | {'replica_peak_ratio': math.nan})['gap_sampling_peak'])
