"""Road profiles: vertical road displacement x_in(t) (m) and velocity x_in'(t) (m/s).

Every profile is a small immutable object with `sample(t_s)` returning (x_in, v_in)
for a float or an array of times, and `duration_s` (math.inf when it never ends).
`make_profile(kind, **kwargs)` builds one from plain parameters (ROS parameters, YAML).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from skyhook_common.errors import ParameterError, require_non_negative, require_positive

TWO_PI = 2.0 * math.pi

# ISO 8608 road classes: geometric-mean displacement PSD G_d(n0) at n0 = 0.1 cycles/m, m^3.
ISO8608_CLASS_GD_N0_M3 = {
    'A': 16e-6, 'B': 64e-6, 'C': 256e-6, 'D': 1024e-6,
    'E': 4096e-6, 'F': 16384e-6, 'G': 65536e-6, 'H': 262144e-6,
}
ISO8608_N0_CYCLES_PER_M = 0.1


@dataclass(frozen=True)
class HarmonicRoad:
    """The paper's road x_in = b cos(w t).

    Attributes:
        amplitude_m: b, m (> 0).
        freq_hz: excitation frequency w / (2 pi), Hz (> 0).
        duration_s: how long the road lasts, s (inf = forever).
    """

    amplitude_m: float = 0.01
    freq_hz: float = 1.0
    duration_s: float = math.inf

    def __post_init__(self):
        require_positive('amplitude_m', self.amplitude_m)
        require_positive('freq_hz', self.freq_hz)
        _require_duration(self.duration_s)

    def sample(self, t_s):
        w = TWO_PI * self.freq_hz
        phase = w * np.asarray(t_s, dtype=float)
        return self.amplitude_m * np.cos(phase), -self.amplitude_m * w * np.sin(phase)

    def frequency_hz(self, t_s):
        """Excitation frequency at t_s, Hz."""
        return np.full_like(np.asarray(t_s, dtype=float), self.freq_hz)


@dataclass(frozen=True)
class SteppedSineRoad:
    """Harmonic road that dwells on each frequency in turn, with continuous phase.

    Segment i runs for dwell_s[i] at freqs_hz[i]; the phase carries over between
    segments so the displacement has no jump. After the last segment the road stops
    (duration_s is the sum of the dwells).

    With end_when_measured, dwell_s are the longest dwells: the live analysis says when
    the dwell in progress is measured (its verdict, /analysis/dwell_verdict) and
    `end_dwell` gives the road on which that dwell ends measured_lead_s later. The road
    node and the offline references apply the same verdicts with it, so they sample the
    same road.

    Attributes:
        freqs_hz: excitation frequencies, Hz (each > 0, at least one).
        dwell_s: dwell per frequency, s (one value for all, or one per frequency).
        amplitude_m: road amplitude b, m.
        end_when_measured: end each dwell once the analysis has measured it.
        measured_lead_s: how long a dwell goes on after the road cycle at which it was
            measured, s (> 0); the road node publishes at most this far beyond the
            analysis' verdicts, so a verdict never comes too late to act.
    """

    freqs_hz: tuple = (1.0,)
    dwell_s: tuple = (10.0,)
    amplitude_m: float = 0.01
    end_when_measured: bool = False
    measured_lead_s: float = 1.0
    starts_s: np.ndarray = field(init=False, repr=False, compare=False)
    phases_rad: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        freqs = tuple(float(f) for f in np.atleast_1d(self.freqs_hz))
        if not freqs:
            raise ParameterError('freqs_hz', list(freqs), 'must list at least one frequency')
        for f in freqs:
            require_positive('freqs_hz', f)
        dwell = tuple(float(d) for d in np.atleast_1d(self.dwell_s))
        if len(dwell) == 1:
            dwell = dwell * len(freqs)
        if len(dwell) != len(freqs):
            raise ParameterError('dwell_s', list(dwell),
                                 f'must have one value or one per frequency ({len(freqs)})')
        for d in dwell:
            require_positive('dwell_s', d)
        require_positive('amplitude_m', self.amplitude_m)
        if not isinstance(self.end_when_measured, bool):
            raise ParameterError('end_when_measured', self.end_when_measured, 'must be true or false')
        require_positive('measured_lead_s', self.measured_lead_s)
        object.__setattr__(self, 'freqs_hz', freqs)
        object.__setattr__(self, 'dwell_s', dwell)
        starts = np.concatenate(([0.0], np.cumsum(dwell)))
        phases = np.concatenate(([0.0], np.cumsum(TWO_PI * np.array(freqs) * np.array(dwell))))
        object.__setattr__(self, 'starts_s', starts)
        object.__setattr__(self, 'phases_rad', phases)

    @property
    def duration_s(self) -> float:
        return float(self.starts_s[-1])

    def segment_index(self, t_s):
        """Index of the dwell segment containing t_s (clipped to the first/last)."""
        idx = np.searchsorted(self.starts_s, np.asarray(t_s, dtype=float), side='right') - 1
        return np.clip(idx, 0, len(self.freqs_hz) - 1)

    def frequency_hz(self, t_s):
        return np.asarray(self.freqs_hz)[self.segment_index(t_s)]

    def end_dwell(self, measured_at_ns: int) -> SteppedSineRoad:
        """The road on which the dwell measured at measured_at_ns ends measured_lead_s later.

        The dwell is the one containing measured_at_ns (a road cycle's end, after the
        dwell's start). It ends at measured_at_ns + measured_lead_s if that is before its
        planned end; otherwise, or if it already ends there, the road is unchanged.
        Applying the same verdicts in the same order gives the same road to the last bit.
        """
        measured_at_s = measured_at_ns * 1e-9
        end_s = (measured_at_ns + round(self.measured_lead_s * 1e9)) * 1e-9
        i = int(self.segment_index(measured_at_s))
        if not self.starts_s[i] < measured_at_s or not end_s < self.starts_s[i + 1]:
            return self
        dwell = list(self.dwell_s)
        dwell[i] = end_s - float(self.starts_s[i])
        return replace(self, dwell_s=tuple(dwell))

    def sample(self, t_s):
        t = np.asarray(t_s, dtype=float)
        idx = self.segment_index(t)
        w = TWO_PI * np.asarray(self.freqs_hz)[idx]
        phase = self.phases_rad[idx] + w * (t - self.starts_s[idx])
        return self.amplitude_m * np.cos(phase), -self.amplitude_m * w * np.sin(phase)


@dataclass(frozen=True)
class ChirpRoad:
    """Swept sine whose phase is the integral of the instantaneous frequency.

    Linear: f(t) = f0 + (f1 - f0) t / T. Logarithmic: f(t) = f0 (f1/f0)^(t/T).
    After T the road stops (duration_s = T).

    Attributes:
        f0_hz, f1_hz: start and end frequency, Hz (> 0).
        sweep_s: sweep time T, s.
        amplitude_m: road amplitude b, m.
        method: 'linear' or 'log'.
    """

    f0_hz: float = 0.5
    f1_hz: float = 20.0
    sweep_s: float = 60.0
    amplitude_m: float = 0.01
    method: str = 'log'

    def __post_init__(self):
        require_positive('f0_hz', self.f0_hz)
        require_positive('f1_hz', self.f1_hz)
        require_positive('sweep_s', self.sweep_s)
        require_positive('amplitude_m', self.amplitude_m)
        if self.method not in ('linear', 'log'):
            raise ParameterError('method', self.method, "must be 'linear' or 'log'")

    @property
    def duration_s(self) -> float:
        return float(self.sweep_s)

    def frequency_hz(self, t_s):
        t = np.clip(np.asarray(t_s, dtype=float), 0.0, self.sweep_s)
        if self.method == 'linear' or self.f0_hz == self.f1_hz:
            return self.f0_hz + (self.f1_hz - self.f0_hz) * t / self.sweep_s
        return self.f0_hz * (self.f1_hz / self.f0_hz) ** (t / self.sweep_s)

    def phase_rad(self, t_s):
        t = np.clip(np.asarray(t_s, dtype=float), 0.0, self.sweep_s)
        if self.method == 'linear' or self.f0_hz == self.f1_hz:
            cycles = self.f0_hz * t + 0.5 * (self.f1_hz - self.f0_hz) * t**2 / self.sweep_s
        else:
            ratio_log = math.log(self.f1_hz / self.f0_hz)
            cycles = self.f0_hz * self.sweep_s / ratio_log * np.expm1(ratio_log * t / self.sweep_s)
        return TWO_PI * cycles

    def sample(self, t_s):
        phase = self.phase_rad(t_s)
        w = TWO_PI * self.frequency_hz(t_s)
        return self.amplitude_m * np.cos(phase), -self.amplitude_m * w * np.sin(phase)


@dataclass(frozen=True)
class Iso8608Road:
    """Random road of an ISO 8608 class, driven at constant speed (sum of cosines).

    Displacement PSD G_d(n) = G_d(n0) (n / n0)^-2, n0 = 0.1 cycles/m, with G_d(n0) the
    class's geometric-mean value. The profile is sum_i A_i cos(2 pi n_i s + phi_i) over
    `n_waves` equally spaced spatial frequencies in [n_min, n_max], A_i = sqrt(2 G_d(n_i) dn),
    random phases from `seed`; it repeats every 1/dn metres.

    Attributes:
        road_class: 'A' (very good) ... 'H' (very poor).
        speed_mps: vehicle speed, m/s.
        duration_s: length of the drive, s.
        seed: random seed of the phases (same seed, same road).
        n_min_cycles_per_m, n_max_cycles_per_m: spatial frequency band, cycles/m.
        n_waves: number of cosines.
    """

    road_class: str = 'C'
    speed_mps: float = 20.0
    duration_s: float = 60.0
    seed: int = 0
    n_min_cycles_per_m: float = 0.011
    n_max_cycles_per_m: float = 2.83
    n_waves: int = 2000
    spatial_freqs: np.ndarray = field(init=False, repr=False, compare=False)
    amplitudes_m: np.ndarray = field(init=False, repr=False, compare=False)
    phases_rad: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        if self.road_class not in ISO8608_CLASS_GD_N0_M3:
            raise ParameterError('road_class', self.road_class,
                                 f'must be one of {"".join(ISO8608_CLASS_GD_N0_M3)}')
        require_positive('speed_mps', self.speed_mps)
        require_positive('duration_s', self.duration_s)
        require_positive('n_min_cycles_per_m', self.n_min_cycles_per_m)
        if not self.n_max_cycles_per_m > self.n_min_cycles_per_m:
            raise ParameterError('n_max_cycles_per_m', self.n_max_cycles_per_m,
                                 f'must be > n_min_cycles_per_m = {self.n_min_cycles_per_m}')
        if int(self.n_waves) != self.n_waves or self.n_waves < 1:
            raise ParameterError('n_waves', self.n_waves, 'must be a whole number >= 1')
        dn = (self.n_max_cycles_per_m - self.n_min_cycles_per_m) / self.n_waves
        n = self.n_min_cycles_per_m + dn * (np.arange(self.n_waves) + 0.5)
        amplitudes = np.sqrt(2.0 * self.displacement_psd(n) * dn)
        phases = np.random.default_rng(int(self.seed)).uniform(0.0, TWO_PI, self.n_waves)
        object.__setattr__(self, 'spatial_freqs', n)
        object.__setattr__(self, 'amplitudes_m', amplitudes)
        object.__setattr__(self, 'phases_rad', phases)

    def displacement_psd(self, n_cycles_per_m):
        """Target one-sided displacement PSD G_d(n), m^3, of the class."""
        n = np.asarray(n_cycles_per_m, dtype=float)
        return ISO8608_CLASS_GD_N0_M3[self.road_class] * (n / ISO8608_N0_CYCLES_PER_M) ** -2.0

    def sample(self, t_s):
        t = np.asarray(t_s, dtype=float)
        flat = t.reshape(-1)
        x = np.empty_like(flat)
        v = np.empty_like(flat)
        k = TWO_PI * self.spatial_freqs
        for start in range(0, flat.size, 256):
            s = self.speed_mps * flat[start:start + 256, None]
            phase = k * s + self.phases_rad
            # a row-wise sum, not a BLAS product: its floats must not depend on how the
            # samples were batched (the road node samples in its own batches, the replica at once)
            x[start:start + 256] = (np.cos(phase) * self.amplitudes_m).sum(axis=1)
            v[start:start + 256] = -(np.sin(phase) * (self.amplitudes_m * k * self.speed_mps)).sum(axis=1)
        return x.reshape(t.shape), v.reshape(t.shape)


@dataclass(frozen=True)
class BumpRoad:
    """A single (1 - cos) bump crossed at constant speed: the transient test.

    x_in = h/2 (1 - cos(2 pi s / L)) for the bump's length, zero elsewhere, where
    s = speed (t - start) is the distance into the bump.

    Attributes:
        height_m: bump height h, m (negative for a pothole).
        length_m: bump length L along the road, m.
        speed_mps: vehicle speed, m/s.
        start_s: time the wheel reaches the bump, s.
        duration_s: length of the run, s.
    """

    height_m: float = 0.05
    length_m: float = 0.5
    speed_mps: float = 10.0
    start_s: float = 1.0
    duration_s: float = 5.0

    def __post_init__(self):
        if not math.isfinite(self.height_m) or self.height_m == 0.0:
            raise ParameterError('height_m', self.height_m, 'must be a finite non-zero number')
        require_positive('length_m', self.length_m)
        require_positive('speed_mps', self.speed_mps)
        require_non_negative('start_s', self.start_s)
        require_positive('duration_s', self.duration_s)

    def sample(self, t_s):
        t = np.asarray(t_s, dtype=float)
        s = self.speed_mps * (t - self.start_s)
        inside = (s >= 0.0) & (s <= self.length_m)
        k = TWO_PI / self.length_m
        x = np.where(inside, 0.5 * self.height_m * (1.0 - np.cos(k * s)), 0.0)
        v = np.where(inside, 0.5 * self.height_m * k * self.speed_mps * np.sin(k * s), 0.0)
        return x, v


PROFILE_KINDS = {
    'harmonic': HarmonicRoad,
    'stepped_sine': SteppedSineRoad,
    'chirp': ChirpRoad,
    'iso8608': Iso8608Road,
    'bump': BumpRoad,
}


def make_profile(kind: str, **kwargs):
    """Build a road profile of `kind` (one of PROFILE_KINDS) from keyword parameters.

    Raises:
        ParameterError: unknown kind, unknown parameter name, or a value out of range.
    """
    try:
        cls = PROFILE_KINDS[kind]
    except KeyError:
        raise ParameterError('profile', kind, f'must be one of {", ".join(PROFILE_KINDS)}') from None
    allowed = {f for f in cls.__dataclass_fields__ if cls.__dataclass_fields__[f].init}
    unknown = sorted(set(kwargs) - allowed)
    if unknown:
        raise ParameterError(unknown[0], kwargs[unknown[0]],
                             f'is not a parameter of the {kind} road (allowed: {", ".join(sorted(allowed))})')
    return cls(**kwargs)


def profile_from_parameters(road_params: dict, dwell_verdicts_ns=()):
    """The road node's profile from its ROS parameter names ('profile', '<kind>.<name>').

    A `duration_s` of 0 means no end (as the road node declares it). Other names are ignored.
    dwell_verdicts_ns: the analysis' measured-at stamps, in order, applied as the road
    node applied them (a stepped sine with end_when_measured; ignored otherwise).
    """
    kind = road_params.get('profile', 'harmonic')
    prefix = f'{kind}.'
    kwargs = {k[len(prefix):]: (tuple(v) if isinstance(v, list) else v)
              for k, v in road_params.items() if k.startswith(prefix)}
    if kwargs.get('duration_s') == 0.0:
        kwargs['duration_s'] = math.inf
    profile = make_profile(kind, **kwargs)
    if isinstance(profile, SteppedSineRoad) and profile.end_when_measured:
        for measured_at_ns in dwell_verdicts_ns:
            profile = profile.end_dwell(measured_at_ns)
    return profile


def _require_duration(value: float) -> None:
    if not (value > 0.0):
        raise ParameterError('duration_s', value, 'must be > 0 (inf for a road without end)')
