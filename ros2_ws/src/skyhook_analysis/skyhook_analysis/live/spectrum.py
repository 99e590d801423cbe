"""What a dwell's response is, from its spectrum: periodic, subharmonic, quasi-periodic, growing (no rclpy).

The sampled loop is never exactly periodic at the excitation period (its switching
instants fall on the control grid), so 'periodic' means: what is left after removing the
excitation's harmonics is below PERIODIC_TOLERANCE of the first harmonic and does not grow.

A dwell that is "not steady" may still be a clean periodic response that needs longer,
a response locked to a fraction of the excitation (subharmonic), one with a component
unrelated to it (quasi-periodic: the sampled on-off law can sustain a slow oscillation
near the body mode), or one that grows. `classify_response` tells them apart: it removes
the excitation frequency and its harmonics by least squares over whole cycles, finds
the strongest remaining component in a Hann-windowed spectrum, and follows the size of
what is left from the first to the last third of the window: it grows when both that
and the whole response grow (a slow beat of a transient makes only the first grow).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

RESPONSE_CLASSES = ('periodic', 'subharmonic', 'quasi_periodic', 'growing', 'settling')
PERIODIC_TOLERANCE = 0.05   # off-harmonic amplitude / first harmonic below which a response counts as periodic
GROWTH_FACTOR = 1.2         # residual rms, last third over first third, above which it grows (below 1/x: settles)
TOTAL_GROWTH_FACTOR = 1.1   # and the whole response's rms must grow by this much (a beat is not growth)
HARMONICS = 10              # harmonics of the excitation removed before the search (below Nyquist)
SUBHARMONIC_ORDERS = (2, 3, 4)


@dataclass(frozen=True)
class ResponseClass:
    """A response's class and its strongest component away from the excitation's harmonics.

    Attributes:
        kind: one of RESPONSE_CLASSES ('settling': the off-harmonic part decays: a transient
            that a longer dwell would outlast).
        off_freq_hz: frequency of the strongest component away from f and its harmonics, Hz.
        off_amplitude_ratio: its amplitude over the body's first-harmonic amplitude.
        stroke_off_amplitude_ratio: the same for the suspension stroke x2 - x1.
        residual_growth: rms of the body's off-harmonic part, last third of the window
            over the first third (1 for a steady mix).
        subharmonic_order: n where off_freq_hz is a multiple of f / n (0 otherwise).
        window_s: the analysed window (whole cycles), s.
    """

    kind: str
    off_freq_hz: float
    off_amplitude_ratio: float
    stroke_off_amplitude_ratio: float
    residual_growth: float
    subharmonic_order: int
    window_s: float

    def describe(self) -> str:
        """Short text for a table cell."""
        if self.kind == 'periodic':
            return f'periodic (rest {100 * self.off_amplitude_ratio:.2g} %)'
        extra = f'{self.off_freq_hz:.2f} Hz at {100 * self.off_amplitude_ratio:.2g} %'
        if self.kind == 'subharmonic':
            return f'subharmonic f/{self.subharmonic_order} ({extra})'
        return f'{self.kind.replace("_", "-")} ({extra})'

    def as_dict(self) -> dict:
        return {'class': self.kind, 'off_freq_hz': self.off_freq_hz, 'off_amplitude_ratio': self.off_amplitude_ratio,
                'stroke_off_amplitude_ratio': self.stroke_off_amplitude_ratio,
                'residual_growth': self.residual_growth, 'subharmonic_order': self.subharmonic_order,
                'spectrum_window_s': self.window_s}


def spectrum_start_s(dwell_start_s: float, dwell_end_s: float, spectrum_window_s: float) -> float:
    """Start of a dwell's classified window: its last spectrum_window_s, at most its second half."""
    return max(dwell_end_s - spectrum_window_s, 0.5 * (dwell_start_s + dwell_end_s))


def _harmonic_basis(t_s: np.ndarray, freq_hz: float, dt_s: float) -> np.ndarray:
    n_max = max(1, min(HARMONICS, math.floor(0.5 / (dt_s * freq_hz)) - 1))
    w = 2.0 * math.pi * freq_hz * (t_s - t_s[0])
    columns = [np.ones_like(t_s)]
    for n in range(1, n_max + 1):
        columns += [np.cos(n * w), np.sin(n * w)]
    return np.column_stack(columns)


def _off_harmonic(basis: np.ndarray, x: np.ndarray):
    """(residual after the harmonic fit, first-harmonic amplitude)."""
    coeffs, *_ = np.linalg.lstsq(basis, x, rcond=None)
    return x - basis @ coeffs, math.hypot(coeffs[1], coeffs[2])


def _strongest(residual: np.ndarray, dt_s: float, span_s: float):
    """(frequency Hz, amplitude) of the largest peak of the residual's Hann spectrum above 1 / span."""
    window = np.hanning(residual.size)
    n_fft = 1 << max(12, math.ceil(math.log2(8 * residual.size)))
    spectrum = np.abs(np.fft.rfft(residual * window, n_fft)) * 2.0 / window.sum()
    freqs = np.fft.rfftfreq(n_fft, dt_s)
    usable = freqs >= 1.0 / span_s
    if not np.any(usable):
        return math.nan, 0.0
    i = int(np.argmax(np.where(usable, spectrum, -1.0)))
    return float(freqs[i]), float(spectrum[i])


def classify_response(t_s, body_m, stroke_m, freq_hz: float) -> ResponseClass:
    """Class of the response sampled at t_s (uniform), over its whole excitation cycles.

    Args:
        t_s: sample times, s (uniform spacing, at least a few cycles).
        body_m, stroke_m: body displacement and suspension stroke, m, same length.
        freq_hz: the excitation frequency, Hz.
    Raises:
        ValueError: fewer than two whole cycles or too few samples.
    """
    t_s = np.asarray(t_s, dtype=float)
    body = np.asarray(body_m, dtype=float)
    stroke = np.asarray(stroke_m, dtype=float)
    if t_s.size < 16:
        raise ValueError(f'{t_s.size} samples are too few to classify a response')
    dt = float(np.median(np.diff(t_s)))
    cycles = math.floor((t_s[-1] - t_s[0] + dt) * freq_hz + 1e-6)
    if cycles < 2:
        raise ValueError(f'{t_s[-1] - t_s[0] + dt:.3g} s holds fewer than two cycles of {freq_hz:g} Hz')
    keep = t_s >= t_s[-1] + dt - cycles / freq_hz - 1e-9
    t, body, stroke = t_s[keep], body[keep], stroke[keep]
    span = t[-1] - t[0] + dt
    basis = _harmonic_basis(t, freq_hz, dt)
    residual, h1 = _off_harmonic(basis, body)
    stroke_residual, stroke_h1 = _off_harmonic(basis, stroke)
    off_f, off_a = _strongest(residual, dt, span)
    _, stroke_off_a = _strongest(stroke_residual, dt, span)
    ratio = off_a / h1 if h1 > 0 else math.inf
    stroke_ratio = stroke_off_a / stroke_h1 if stroke_h1 > 0 else math.inf
    third = max(1, residual.size // 3)
    first, last = (float(np.sqrt(np.mean(residual[s] ** 2))) for s in (slice(0, third), slice(-third, None)))
    growth = last / first if first > 0 else (1.0 if last == 0 else math.inf)
    total_first, total_last = (float(np.sqrt(np.mean(body[s] ** 2))) for s in (slice(0, third), slice(-third, None)))
    order = 0
    if growth > GROWTH_FACTOR and total_last > TOTAL_GROWTH_FACTOR * total_first:
        kind = 'growing'
    elif ratio < PERIODIC_TOLERANCE:
        kind = 'periodic'
    elif growth < 1.0 / GROWTH_FACTOR:
        kind = 'settling'
    else:
        order = next((n for n in SUBHARMONIC_ORDERS
                      if any(abs(off_f - m * freq_hz / n) <= 1.5 / span for m in range(1, n))), 0)
        kind = 'subharmonic' if order else 'quasi_periodic'
    return ResponseClass(kind=kind, off_freq_hz=off_f, off_amplitude_ratio=float(ratio),
                         stroke_off_amplitude_ratio=float(stroke_ratio), residual_growth=float(growth),
                         subharmonic_order=order, window_s=float(span))
