"""Transmissibility estimators on sampled signals (no rclpy).

Two measures of the steady body response to a harmonic road, both divided by the road
amplitude measured the same way: the paper's (half the peak-to-peak over the window)
and the first harmonic at the excitation frequency (least squares over whole cycles,
free of peak-sampling error and of slow transients' offsets).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class DwellMeasurement:
    """Transmissibility measured over one dwell of a stepped sine.

    Attributes:
        freq_hz: excitation frequency, Hz.
        window_start_s, window_end_s: the measured window, s.
        peak_ratio: (max - min)/2 of the body over (max - min)/2 of the road (paper's measure).
        harmonic_ratio: first-harmonic amplitude of body over road.
        harmonic_phase_rad: phase of the body's first harmonic relative to the road's.
        settled: whether the body's first-harmonic amplitude changed by less than
            `settle_tolerance` between the window's two halves.
        settle_change: that relative change.
    """

    freq_hz: float
    window_start_s: float
    window_end_s: float
    peak_ratio: float
    harmonic_ratio: float
    harmonic_phase_rad: float
    settled: bool
    settle_change: float


def first_harmonic(t_s: np.ndarray, x: np.ndarray, freq_hz: float) -> complex:
    """Complex amplitude A of x ~ Re(A e^{i w t}) + offset, by least squares."""
    w = 2.0 * math.pi * freq_hz
    basis = np.column_stack([np.cos(w * t_s), np.sin(w * t_s), np.ones_like(t_s)])
    (a, b, _), *_ = np.linalg.lstsq(basis, x, rcond=None)
    return complex(a, -b)


def measure_dwell(t_s, road_m, body_m, freq_hz: float, start_s: float, end_s: float, window_s: float,
                  settle_tolerance: float = 1e-3) -> DwellMeasurement:
    """Measure the transmissibility over the last `window_s` (whole cycles) of [start_s, end_s).

    Args:
        t_s, road_m, body_m: sample times (s), road and body displacement (m), same length.
        freq_hz: the dwell's excitation frequency, Hz.
        start_s, end_s: the dwell, s.
        window_s: length of the measured window at the dwell's end, s (rounded down to
            whole cycles, at least one).
        settle_tolerance: relative change of the body amplitude between the window's
            halves below which the response counts as steady.
    """
    t_s = np.asarray(t_s, dtype=float)
    cycles = max(1, math.floor(min(window_s, end_s - start_s) * freq_hz + 1e-6))  # whole cycles, robust to rounding
    lo = end_s - cycles / freq_hz
    sel = (t_s >= lo - 1e-12) & (t_s < end_s - 1e-12)
    t, road, body = t_s[sel], np.asarray(road_m)[sel], np.asarray(body_m)[sel]
    road_h = first_harmonic(t, road, freq_hz)
    body_h = first_harmonic(t, body, freq_hz)
    half = t < lo + 0.5 * (end_s - lo)
    if cycles >= 2:
        first = abs(first_harmonic(t[half], body[half], freq_hz))
        second = abs(first_harmonic(t[~half], body[~half], freq_hz))
        change = abs(second - first) / max(second, 1e-300)
    else:
        change = math.nan
    return DwellMeasurement(
        freq_hz=freq_hz, window_start_s=float(lo), window_end_s=float(end_s),
        peak_ratio=float(np.ptp(body) / np.ptp(road)),
        harmonic_ratio=abs(body_h) / abs(road_h),
        harmonic_phase_rad=float(np.angle(body_h / road_h)),
        settled=bool(change < settle_tolerance), settle_change=float(change))
