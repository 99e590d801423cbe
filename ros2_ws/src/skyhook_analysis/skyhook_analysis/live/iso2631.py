"""ISO 2631-1:1997 frequency weighting Wk (vertical whole-body vibration), no rclpy.

The weighting is the product of the standard's Annex A transfer functions (s = j 2 pi f):
band limiting Hh (high pass, 2nd-order Butterworth at f1 = 0.4 Hz) and Hl (low pass at
f2 = 100 Hz), the acceleration-velocity transition
Ht = (1 + s/w3) / (1 + s/(Q4 w4) + (s/w4)^2) with f3 = f4 = 12.5 Hz, Q4 = 0.63, and the
upward step Hs = (1 + s/(Q5 w5) + (s/w5)^2) / (1 + s/(Q6 w6) + (s/w6)^2) (w5/w6)^2 with
f5 = 2.37 Hz, Q5 = 0.91, f6 = 3.35 Hz, Q6 = 0.91. `WkFilter` runs it on sampled data:
each second-order section is discretized by the bilinear transform, prewarped at its
own corner frequency, and the sections run in series with their state kept across calls.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import signal

from skyhook_common.errors import ParameterError, require_positive

F1_HZ, F2_HZ = 0.4, 100.0
F3_HZ, F4_HZ, Q4 = 12.5, 12.5, 0.63
F5_HZ, Q5, F6_HZ, Q6 = 2.37, 0.91, 3.35, 0.91


def _analog_sections():
    """The four analog sections (b, a, prewarp Hz), each b/a a ratio of quadratics in s."""
    w1, w2, w3, w4, w5, w6 = (2 * math.pi * f for f in (F1_HZ, F2_HZ, F3_HZ, F4_HZ, F5_HZ, F6_HZ))
    gain_s = (w5 / w6) ** 2
    return [
        ((1.0, 0.0, 0.0), (1.0, math.sqrt(2.0) * w1, w1 * w1), F1_HZ),
        ((0.0, 0.0, w2 * w2), (1.0, math.sqrt(2.0) * w2, w2 * w2), F2_HZ),
        ((0.0, w4 * w4 / w3, w4 * w4), (1.0, w4 / Q4, w4 * w4), F4_HZ),
        # (1 + s/(Q5 w5) + s^2/w5^2) (w5/w6)^2 / (1 + s/(Q6 w6) + s^2/w6^2), times w6^2 / w6^2:
        ((gain_s * w6 * w6 / (w5 * w5), gain_s * w6 * w6 / (Q5 * w5), gain_s * w6 * w6),
         (1.0, w6 / Q6, w6 * w6), math.sqrt(F5_HZ * F6_HZ)),
    ]


def wk_response(freq_hz):
    """|Wk| of the analog weighting at freq_hz (Hz, scalar or array)."""
    s = 2j * math.pi * np.asarray(freq_hz, dtype=float)
    h = np.ones_like(s)
    for b, a, _ in _analog_sections():
        h = h * np.polyval(b, s) / np.polyval(a, s)
    return np.abs(h)


class WkFilter:
    """Wk weighting of a signal sampled at `sample_rate_hz`, applied batch after batch.

    Raises:
        ParameterError: sample_rate_hz <= 0, or below 4 x f2 (the 100 Hz band limit must
            lie well inside the Nyquist band).
    """

    def __init__(self, sample_rate_hz: float):
        require_positive('sample_rate_hz', sample_rate_hz)
        if sample_rate_hz < 4.0 * F2_HZ:
            raise ParameterError('sample_rate_hz', sample_rate_hz, f'must be >= {4 * F2_HZ:g} Hz for the Wk weighting')
        sos = []
        for b, a, warp_hz in _analog_sections():
            # Prewarping: scale s so that the bilinear map is exact at warp_hz.
            w = 2 * math.pi * warp_hz
            k = w / math.tan(w / (2.0 * sample_rate_hz))
            bz, az = signal.bilinear(b, a, fs=k / 2.0)
            sos.append(np.concatenate([np.pad(bz, (3 - len(bz), 0)), np.pad(az, (3 - len(az), 0))]) / az[0])
        self.sos = np.array(sos)
        self.sample_rate_hz = sample_rate_hz
        self._zi = np.zeros((len(sos), 2))

    def apply(self, x) -> np.ndarray:
        """The weighted samples of x (continuing from the previous call's end)."""
        y, self._zi = signal.sosfilt(self.sos, np.asarray(x, dtype=float), zi=self._zi)
        return y

    def response(self, freq_hz) -> np.ndarray:
        """|H| of the discrete filter at freq_hz."""
        _, h = signal.sosfreqz(self.sos, worN=np.asarray(freq_hz, dtype=float), fs=self.sample_rate_hz)
        return np.abs(h)
