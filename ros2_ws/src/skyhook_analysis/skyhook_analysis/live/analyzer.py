"""Streaming estimators of the live analysis node (no rclpy).

Fed with the road and plant samples as they arrive (live or replayed), in any batch
sizes, `LiveAnalyzer`:

1. finds the road's maxima (downward zero crossings of the road velocity, linearly
   interpolated: free of any offset of the road);
2. groups whole road cycles into stationary harmonic segments: each cycle must be a
   clean sinusoid (least-squares residual below `harmonic_tolerance` of its amplitude)
   whose period and amplitude agree with the segment's within `freq_tolerance` and
   `amplitude_tolerance`; a segment of at least `min_cycles` cycles is a dwell, its
   frequency is cycles / (last maximum - first maximum);
3. tracks the body's first-harmonic amplitude cycle by cycle and calls the response
   steady once it changed by less than `settle_tolerance` (relative) from one cycle to
   the next, `settle_cycles` times in a row;
4. judges, road cycle by road cycle, whether the dwell in progress is measured: steady,
   with the mean body amplitude over the last `window_s` of whole cycles within
   `settle_tolerance` of that over the window before, or still not steady
   `not_settling_after_s` after its start (`verdict()`; a road with end_when_measured
   ends the dwell by it);
5. when a dwell ends (the road changed, or the data ended), measures it over its last
   `window_s` of whole cycles within the steady part (transmissibility.measure_dwell: the
   paper's peak measure and the first harmonic), plus the ride metrics over the same window.

Only the samples the current dwell can still need are kept, so memory stays bounded
on runs of any length. `RideMetrics` accumulates ISO 2631-1 Wk-weighted RMS body
acceleration, RMS suspension stroke and RMS dynamic tyre load over the whole run.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from skyhook_analysis.live.iso2631 import WkFilter
from skyhook_analysis.live.spectrum import ResponseClass, classify_response, spectrum_start_s
from skyhook_analysis.live.transmissibility import DwellMeasurement, first_harmonic, measure_dwell
from skyhook_common.errors import ParameterError, require_positive


@dataclass(frozen=True)
class AnalysisSettings:
    """Thresholds of the dwell detection and measurement (relative values are fractions).

    Attributes:
        freq_tolerance: largest relative change of the period within a dwell (> 0).
        amplitude_tolerance: largest relative change of the road amplitude within a dwell (> 0).
        harmonic_tolerance: largest rms residual of a road cycle's sinusoid fit, relative
            to its amplitude, for the cycle to count as harmonic (> 0).
        min_cycles: whole road cycles a segment needs to be a dwell (>= 2).
        settle_tolerance: cycle-to-cycle relative change of the body amplitude below which
            the response is steady (> 0).
        settle_cycles: consecutive cycles below settle_tolerance that make it steady (>= 1).
        window_s: measured window at the end of a dwell, s (> 0; whole cycles, at least one).
        spectrum_window_s: window at the end of a dwell whose spectrum classifies the
            response (spectrum.classify_response), s (> 0; whole cycles, at most the
            dwell's second half, which keeps the change of frequency out).
        not_settling_after_s: a dwell still not steady this long after its first road
            maximum is judged measured as not settling, s (> 0; the verdict only).
    """

    freq_tolerance: float = 1e-3
    amplitude_tolerance: float = 1e-2
    harmonic_tolerance: float = 1e-2
    min_cycles: int = 4
    settle_tolerance: float = 1e-3
    settle_cycles: int = 3
    window_s: float = 3.0
    spectrum_window_s: float = 10.0
    not_settling_after_s: float = 15.0

    def __post_init__(self):
        for name in ('freq_tolerance', 'amplitude_tolerance', 'harmonic_tolerance', 'settle_tolerance', 'window_s',
                     'spectrum_window_s', 'not_settling_after_s'):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or isinstance(value, bool):
                raise ParameterError(name, value, 'must be a number > 0')
            require_positive(name, value)
        for name, least in (('min_cycles', 2), ('settle_cycles', 1)):
            value = getattr(self, name)
            if isinstance(value, bool) or int(value) != value or value < least:
                raise ParameterError(name, value, f'must be an integer >= {least}')


@dataclass(frozen=True)
class DwellResult:
    """One measured dwell: where it was found, whether it settled, what was measured.

    Attributes:
        measurement: the transmissibility over the measured window (freq_hz is the
            frequency found from the road).
        start_s, end_s: first and last road maximum of the dwell, s.
        cycles: whole road cycles in the dwell.
        road_amplitude_m: the road's first-harmonic amplitude b, m.
        steady: whether the steady-state test passed before the window began.
        steady_after_s: sim time from the dwell's start to steady state, s (NaN if never).
        cycle_variation: largest cycle-to-cycle relative change of the body's first-harmonic
            amplitude within the measured window (0 for a response periodic at the excitation
            period; the sampled on-off law can sustain a slower component near the body mode).
        ride: ride metrics over the measured window (RideSummary).
        response: what the response is over the dwell's last spectrum_window_s
            (spectrum.ResponseClass; None where too few samples).
    """

    measurement: DwellMeasurement
    start_s: float
    end_s: float
    cycles: int
    road_amplitude_m: float
    steady: bool
    steady_after_s: float
    cycle_variation: float
    ride: RideSummary
    response: ResponseClass | None = None

    @property
    def freq_hz(self) -> float:
        return self.measurement.freq_hz


@dataclass(frozen=True)
class RideSummary:
    """Ride metrics over some stretch of a run (SI units, ratios dimensionless).

    Attributes:
        duration_s: sim time covered, s.
        weighted_body_accel_rms_mps2: ISO 2631-1 Wk-weighted RMS body acceleration, m/s^2.
        body_accel_rms_mps2: unweighted RMS body acceleration, m/s^2.
        stroke_rms_m: RMS suspension stroke x2 - x1 (from static equilibrium), m.
        dynamic_tyre_load_rms_ratio: RMS dynamic tyre force over the static load (m1 + m2) g.
    """

    duration_s: float
    weighted_body_accel_rms_mps2: float
    body_accel_rms_mps2: float
    stroke_rms_m: float
    dynamic_tyre_load_rms_ratio: float

    FIELDS = ('duration_s', 'weighted_body_accel_rms_mps2', 'body_accel_rms_mps2', 'stroke_rms_m',
              'dynamic_tyre_load_rms_ratio')

    def as_tuple(self) -> tuple:
        return tuple(getattr(self, name) for name in self.FIELDS)


_EMPTY_RIDE = RideSummary(0.0, math.nan, math.nan, math.nan, math.nan)


class SampleLog:
    """Time-ordered rows (t_s, values...) in a growing numpy array, trimmed from the front."""

    def __init__(self, width: int, capacity: int = 4096):
        self._data = np.empty((capacity, width))
        self._start = 0
        self._end = 0

    def __len__(self) -> int:
        return self._end - self._start

    def extend(self, rows: np.ndarray) -> None:
        rows = np.asarray(rows, dtype=float).reshape(-1, self._data.shape[1])
        if self._end + len(rows) > len(self._data):
            live = self._data[self._start:self._end]
            capacity = max(len(self._data), 2 * (len(live) + len(rows)))
            data = np.empty((capacity, self._data.shape[1]))
            data[:len(live)] = live
            self._data, self._start, self._end = data, 0, len(live)
        self._data[self._end:self._end + len(rows)] = rows
        self._end += len(rows)

    @property
    def rows(self) -> np.ndarray:
        return self._data[self._start:self._end]

    @property
    def last_time_s(self) -> float:
        return self._data[self._end - 1, 0] if self._end > self._start else -math.inf

    def between(self, t0_s: float, t1_s: float) -> np.ndarray:
        """Rows with t0_s <= t < t1_s (a view)."""
        t = self._data[self._start:self._end, 0]
        lo, hi = np.searchsorted(t, [t0_s - 1e-12, t1_s - 1e-12])
        return self._data[self._start + lo:self._start + hi]

    def trim_before(self, t_s: float) -> None:
        t = self._data[self._start:self._end, 0]
        self._start += int(np.searchsorted(t, t_s - 1e-12))


class RideMetrics:
    """Running ride metrics from /plant/signals samples (Wk filter state kept across batches).

    Sums of squares are taken over fixed blocks of samples, so the result is the same to
    the last bit however the samples were batched on arrival (live or replayed).

    Args:
        sample_period_s: the signals' sample period, s (the Wk filter is designed for it).
        static_load_n: (m1 + m2) g, N.
    """

    BLOCK = 4096

    def __init__(self, sample_period_s: float, static_load_n: float):
        self._filter = WkFilter(1.0 / sample_period_s)
        self._static_load_n = static_load_n
        self._n = 0
        self._sums = np.zeros(4)
        self._pending = np.empty((0, 4))
        self._first_s = math.nan
        self._last_s = math.nan

    def weight(self, body_accel_mps2: np.ndarray) -> np.ndarray:
        """Wk-weighted body acceleration (the filter runs on across calls)."""
        return self._filter.apply(body_accel_mps2)

    def add(self, t_s, weighted, body_accel, stroke, tyre_force) -> None:
        if len(t_s) == 0:
            return
        if self._n == 0:
            self._first_s = float(t_s[0])
        self._last_s = float(t_s[-1])
        self._n += len(t_s)
        self._pending = np.concatenate([self._pending, np.column_stack([weighted, body_accel, stroke, tyre_force])])
        full = len(self._pending) // self.BLOCK * self.BLOCK
        for lo in range(0, full, self.BLOCK):
            self._sums += _sum_of_squares(self._pending[lo:lo + self.BLOCK])
        self._pending = self._pending[full:]

    def summary(self, sample_period_s: float) -> RideSummary:
        if self._n == 0:
            return _EMPTY_RIDE
        rms = np.sqrt((self._sums + _sum_of_squares(self._pending)) / self._n)
        return RideSummary(self._last_s - self._first_s + sample_period_s, float(rms[0]), float(rms[1]),
                           float(rms[2]), float(rms[3] / self._static_load_n))


def _sum_of_squares(block: np.ndarray) -> np.ndarray:
    return np.einsum('ij,ij->j', block, block)


def ride_summary(rows: np.ndarray, static_load_n: float, sample_period_s: float) -> RideSummary:
    """Ride metrics of SampleLog rows (t, weighted accel, accel, stroke, tyre force)."""
    if len(rows) == 0:
        return _EMPTY_RIDE
    rms = np.sqrt(np.mean(rows[:, 1:] ** 2, axis=0))
    return RideSummary(float(rows[-1, 0] - rows[0, 0] + sample_period_s), float(rms[0]), float(rms[1]),
                       float(rms[2]), float(rms[3] / static_load_n))


@dataclass
class _Cycle:
    start_s: float
    end_s: float
    road_amplitude_m: float
    body_amplitude_m: float = math.nan


@dataclass(frozen=True)
class DwellVerdict:
    """The analysis' judgement of the dwell in progress (design.md, /analysis/dwell_verdict).

    Attributes:
        judged_to_s: every road cycle ending at or before this sim time has been judged, s.
        measured_at_s: end of the road cycle at which the dwell counted as measured, s
            (NaN while it does not).
        reason: 'measuring', 'steady' or 'not settling'.
    """

    judged_to_s: float
    measured_at_s: float
    reason: str

    def stamps_ns(self, period_s: float) -> tuple[int, int]:
        """(judged-to stamp, measured-at stamp or 0) in ns, as /analysis/dwell_verdict carries them.

        The judged-to stamp is one state period short of judged_to_s and the measured-at
        stamp rounds up: a cycle judged after one verdict then always ends after that
        verdict's stamp, whatever the rounding to ns.
        """
        judged_ns = round(self.judged_to_s * 1e9) - round(period_s * 1e9)
        measured_ns = 0 if math.isnan(self.measured_at_s) else math.ceil(self.measured_at_s * 1e9)
        return judged_ns, measured_ns


@dataclass
class _Segment:
    cycles: list = field(default_factory=list)
    body_done: int = 0              # cycles whose body amplitude is known
    quiet_run: int = 0              # consecutive cycles below settle_tolerance
    steady_from_s: float = math.nan
    steady_index: int = -1          # the cycle steady_from_s is the start of
    measured_at_s: float = math.nan  # the verdict: first cycle end at which the dwell was measured
    verdict: str = 'measuring'
    amplitude_sum_m: float = 0.0    # of the cycles' road amplitudes (their mean, per cycle, in O(1))

    def add(self, cycle: _Cycle) -> None:
        self.cycles.append(cycle)
        self.amplitude_sum_m += cycle.road_amplitude_m

    @property
    def start_s(self) -> float:
        return self.cycles[0].start_s

    @property
    def end_s(self) -> float:
        return self.cycles[-1].end_s

    @property
    def period_s(self) -> float:
        return (self.end_s - self.start_s) / len(self.cycles)

    @property
    def road_amplitude_m(self) -> float:
        return self.amplitude_sum_m / len(self.cycles)


class LiveAnalyzer:
    """Dwell detection and measurement on streaming road, state and signal samples.

    Feed `add_road` (t_s, x_in, v_in), `add_state` (t_s, x1, x2, v1, v2) and, for the
    ride metrics, `add_signals` (t_s, body acceleration, stroke, dynamic tyre force);
    `poll()` returns the dwells completed since the last call, `finish()` those left
    when the data ends. Times are sim seconds, increasing within each stream.
    """

    def __init__(self, settings: AnalysisSettings, static_load_n: float, signal_period_s: float = 1e-3):
        self.settings = settings
        self._road = SampleLog(3)
        self._state = SampleLog(5)
        self._signals = SampleLog(5)
        self._ride = RideMetrics(signal_period_s, static_load_n)
        self._signal_period_s = signal_period_s
        self._signals_last_s = None        # newest signal time, None while no signals came
        self._static_load_n = static_load_n
        self._maxima: list[float] = []
        self._last_road_v = None          # (t, v) of the last road sample seen by the maxima search
        self._segment = _Segment()
        self._splits: list[float] = []     # live changes of the loop, s: no dwell spans one
        self._closed: list[_Segment] = []  # ended segments waiting for the state to catch up
        self.dwells: list[DwellResult] = []
        self.rejected_dwells = 0           # segments too short to be a dwell, or without states

    # -- input ------------------------------------------------------------------------

    def add_road(self, rows) -> None:
        """Road samples, rows (t_s, x_in m, v_in m/s)."""
        rows = np.asarray(rows, dtype=float).reshape(-1, 3)
        if len(rows) == 0:
            return
        self._road.extend(rows)
        t, v = rows[:, 0], rows[:, 2]
        if self._last_road_v is not None:
            t = np.concatenate(([self._last_road_v[0]], t))
            v = np.concatenate(([self._last_road_v[1]], v))
        down = np.nonzero((v[:-1] > 0.0) & (v[1:] <= 0.0))[0]
        for i in down:
            self._add_maximum(float(t[i] + (t[i + 1] - t[i]) * v[i] / (v[i] - v[i + 1])))
        self._last_road_v = (t[-1], v[-1])

    def add_state(self, rows) -> None:
        """Plant states, rows (t_s, x1 m, x2 m, x1' m/s, x2' m/s)."""
        self._state.extend(rows)

    def add_signals(self, rows) -> None:
        """Plant signals, rows (t_s, body acceleration m/s^2, stroke m, dynamic tyre force N)."""
        rows = np.asarray(rows, dtype=float).reshape(-1, 4)
        if len(rows) == 0:
            return
        weighted = self._ride.weight(rows[:, 1])
        self._ride.add(rows[:, 0], weighted, rows[:, 1], rows[:, 2], rows[:, 3])
        self._signals.extend(np.column_stack([rows[:, 0], weighted, rows[:, 1:]]))
        self._signals_last_s = float(rows[-1, 0])

    # -- state of the analysis ----------------------------------------------------------

    @property
    def current_freq_hz(self) -> float:
        """Frequency of the segment being tracked, Hz (NaN if none)."""
        return 1.0 / self._segment.period_s if self._segment.cycles else math.nan

    @property
    def current_cycles(self) -> int:
        return len(self._segment.cycles)

    @property
    def current_steady(self) -> bool:
        return not math.isnan(self._segment.steady_from_s)

    def verdict(self) -> DwellVerdict:
        """The verdict on the dwell in progress, as of the data polled so far.

        Every road maximum up to the newest road sample has been found, and `poll` has
        tracked every cycle the states cover: so every cycle ending by the older of the
        two streams' newest samples has been judged. The verdict depends on the samples
        alone, never on how they were batched.
        """
        seg = self._segment
        return DwellVerdict(min(self._road.last_time_s, self._state.last_time_s), seg.measured_at_s, seg.verdict)

    def ride_summary(self) -> RideSummary:
        """Ride metrics over everything received so far."""
        return self._ride.summary(self._signal_period_s)

    @property
    def buffered_samples(self) -> int:
        return len(self._road) + len(self._state) + len(self._signals)

    # -- cycles and segments ------------------------------------------------------------

    def _add_maximum(self, t_s: float) -> None:
        self._maxima.append(t_s)
        if len(self._maxima) < 2:
            return
        start, end = self._maxima[-2], self._maxima[-1]
        self._maxima = self._maxima[-1:]
        cycle = self._road_cycle(start, end)
        if any(start < t < end for t in self._splits):
            cycle = None                  # across a live change: part of neither dwell
        elif any(t == start for t in self._splits):
            self._close_segment()
        seg = self._segment
        s = self.settings
        if cycle is not None and seg.cycles:
            period, amplitude = seg.period_s, seg.road_amplitude_m
            fits = (abs((end - start) - period) <= s.freq_tolerance * period
                    and abs(cycle.road_amplitude_m - amplitude) <= s.amplitude_tolerance * amplitude)
            if fits:
                seg.add(cycle)
                return
        self._close_segment()
        if cycle is not None:
            self._segment.add(cycle)

    def _road_cycle(self, start: float, end: float):
        """The road cycle [start, end) if it is a clean sinusoid, else None."""
        rows = self._road.between(start, end)
        if len(rows) < 8:
            return None
        t, x = rows[:, 0], rows[:, 1]
        amp = first_harmonic(t, x, 1.0 / (end - start))
        w = 2.0 * math.pi / (end - start)
        fit = (amp * np.exp(1j * w * t)).real
        offset = np.mean(x - fit)
        residual = math.sqrt(float(np.mean((x - fit - offset) ** 2)))
        if abs(amp) == 0.0 or residual > self.settings.harmonic_tolerance * abs(amp):
            return None
        return _Cycle(start, end, abs(amp))

    def _close_segment(self) -> None:
        seg = self._segment
        if len(seg.cycles) >= self.settings.min_cycles:
            self._closed.append(seg)
        elif seg.cycles:
            self.rejected_dwells += 1
        self._segment = _Segment()

    # -- the body side ------------------------------------------------------------------

    def _track_body(self, seg: _Segment) -> None:
        """Body amplitude of each cycle the state has covered; the steady-state test."""
        state_end = self._state.last_time_s
        while seg.body_done < len(seg.cycles) and seg.cycles[seg.body_done].end_s <= state_end:
            cycle = seg.cycles[seg.body_done]
            rows = self._state.between(cycle.start_s, cycle.end_s)
            if len(rows) >= 4:
                cycle_freq_hz = 1.0 / (cycle.end_s - cycle.start_s)
                cycle.body_amplitude_m = abs(first_harmonic(rows[:, 0], rows[:, 2], cycle_freq_hz))
            self._settle(seg)

    def _settle(self, seg: _Segment) -> None:
        """The steady-state test and the verdict at cycle seg.body_done, whose body amplitude is known."""
        s = self.settings
        cycle = seg.cycles[seg.body_done]
        if seg.body_done > 0:
            before = seg.cycles[seg.body_done - 1].body_amplitude_m
            change = abs(cycle.body_amplitude_m - before) / max(cycle.body_amplitude_m, 1e-300)
            seg.quiet_run = seg.quiet_run + 1 if change < s.settle_tolerance else 0
            if seg.quiet_run >= s.settle_cycles and math.isnan(seg.steady_from_s):
                seg.steady_index = seg.body_done - s.settle_cycles
                seg.steady_from_s = seg.cycles[seg.steady_index].start_s
        if math.isnan(seg.measured_at_s):
            self._judge(seg, cycle)
        seg.body_done += 1

    def split_at(self, t_s: float) -> None:
        """The loop changed at t_s (a live parameter change): no dwell spans it.

        The dwell in progress ends with its last road cycle before t_s (measured like any
        other, if long enough), a cycle across t_s belongs to neither, and the next dwell
        starts with the first cycle after it, also where the road has not got there yet.
        """
        self._splits.append(t_s)
        seg = self._segment
        if not seg.cycles or seg.end_s <= t_s:
            return
        before = _Segment()
        for cycle in seg.cycles:
            if cycle.end_s <= t_s:
                before.add(cycle)
        for _ in range(min(seg.body_done, len(before.cycles))):
            self._settle(before)         # its steady-state test and verdict, on its own cycles
        after = _Segment()
        for cycle in seg.cycles:
            if cycle.start_s >= t_s:
                after.add(cycle)          # their body amplitudes are tracked again, from the states
        self._segment = before
        self._close_segment()
        self._segment = after

    def _judge(self, seg: _Segment, cycle: _Cycle) -> None:
        """The verdict at the end of the cycle just tracked (the first that counts stands)."""
        s = self.settings
        if not math.isnan(seg.steady_from_s):
            # Steady, and the window's mean body amplitude within settle_tolerance of the
            # window's before: a dwell going on would not change what is measured.
            n = max(1, math.floor(s.window_s / (cycle.end_s - cycle.start_s) + 1e-6))
            if seg.body_done - seg.steady_index + 1 >= 2 * n:
                amplitudes = [c.body_amplitude_m for c in seg.cycles[seg.body_done + 1 - 2 * n:seg.body_done + 1]]
                before, last = sum(amplitudes[:n]) / n, sum(amplitudes[n:]) / n
                if abs(last - before) < s.settle_tolerance * last:
                    seg.measured_at_s, seg.verdict = cycle.end_s, 'steady'
        elif cycle.end_s - seg.start_s >= s.not_settling_after_s:
            seg.measured_at_s, seg.verdict = cycle.end_s, 'not settling'

    def _measure(self, seg: _Segment) -> DwellResult | None:
        s = self.settings
        freq_hz = 1.0 / seg.period_s
        steady = not math.isnan(seg.steady_from_s)
        start = seg.steady_from_s if steady else seg.start_s
        cycles_in_window = max(1, min(math.floor(s.window_s * freq_hz + 1e-6),
                                      round((seg.end_s - start) * freq_hz) or 1))
        window = cycles_in_window / freq_hz
        rows = self._state.between(seg.end_s - window, seg.end_s)
        road_rows = self._road.rows
        if len(rows) < 8 or len(road_rows) < 8:
            return None      # states missing over the window (lost or rejected): nothing to measure
        road_at_t = np.interp(rows[:, 0], road_rows[:, 0], road_rows[:, 1])
        measurement = measure_dwell(rows[:, 0], road_at_t, rows[:, 2], freq_hz, seg.end_s - window, seg.end_s,
                                    window, s.settle_tolerance)
        ride = ride_summary(self._signals.between(seg.end_s - window, seg.end_s), self._static_load_n,
                            self._signal_period_s)
        in_window = [c.body_amplitude_m for c in seg.cycles if c.start_s >= seg.end_s - window - 1e-9]
        variation = (float(np.max(np.abs(np.diff(in_window)) / np.asarray(in_window[1:])))
                     if len(in_window) >= 2 else math.nan)
        span = self._state.between(spectrum_start_s(seg.start_s, seg.end_s, s.spectrum_window_s), seg.end_s)
        try:
            response = classify_response(span[:, 0], span[:, 2], span[:, 2] - span[:, 1], freq_hz)
        except ValueError:
            response = None
        return DwellResult(measurement=measurement, start_s=seg.start_s, end_s=seg.end_s, cycles=len(seg.cycles),
                           road_amplitude_m=seg.road_amplitude_m, steady=steady,
                           steady_after_s=(seg.steady_from_s - seg.start_s) if steady else math.nan,
                           cycle_variation=variation, ride=ride, response=response)

    def poll(self, final: bool = False) -> list[DwellResult]:
        """Dwells completed (and covered by the plant's states and signals) since the last call.

        A dwell is measured once every stream it uses has reached its end: the signals
        of a step come after the next state, so waiting for the states alone would make
        the ride figures depend on how the messages were batched on arrival. `final`:
        the data has ended, measure what there is.
        """
        done = []
        covered_s = self._state.last_time_s
        if self._signals_last_s is not None and not final:
            covered_s = min(covered_s, self._signals_last_s)
        while self._closed and self._closed[0].end_s <= covered_s:
            seg = self._closed.pop(0)
            self._track_body(seg)
            result = self._measure(seg)
            if result is None:
                self.rejected_dwells += 1
            else:
                done.append(result)
        if self._segment.cycles:
            self._track_body(self._segment)
        self.dwells.extend(done)
        self._trim()
        return done

    def finish(self) -> list[DwellResult]:
        """Close the segment in progress (the data ended) and measure what the states cover."""
        seg = self._segment
        state_end = self._state.last_time_s
        while seg.cycles and seg.cycles[-1].end_s > state_end:
            seg.amplitude_sum_m -= seg.cycles.pop().road_amplitude_m
        seg.body_done = min(seg.body_done, len(seg.cycles))
        self._close_segment()
        self._closed = [c for c in self._closed if c.end_s <= state_end]
        return self.poll(final=True)

    def _trim(self) -> None:
        """Drop samples no dwell can need any more (bounded memory on long runs)."""
        keep_from = math.inf
        for seg in self._closed + ([self._segment] if self._segment.cycles else []):
            keep_from = min(keep_from, seg.end_s - max(self.settings.window_s, self.settings.spectrum_window_s)
                            - 2.0 * seg.period_s,
                            seg.cycles[min(seg.body_done, len(seg.cycles) - 1)].start_s)
        if math.isinf(keep_from):
            keep_from = self._maxima[-1] if self._maxima else self._road.last_time_s - 1.0
        keep_from -= 1e-3
        for log in (self._road, self._state, self._signals):
            log.trim_before(keep_from)


class DelayMeter:
    """Measures the delay the controller realized, from what crosses the topics.

    A command carries the relative velocity it was computed with (velocity [vr]); in
    every delay model that is x2' - x1' of the state tau before the command's stamp. The
    meter finds that state by exact value among the recent states' relative velocities.
    Only every `every`-th command is matched (cheap at the loop's full rate).
    """

    def __init__(self, every: int = 50, memory_s: float = 2.0):
        self._every = every
        self._memory_ns = round(memory_s * 1e9)
        self._recent: dict[float, int] = {}
        self._order: list[tuple[int, float]] = []
        self._seen = 0
        self.lags_ns: list[int] = []
        self.unmatched = 0

    def add_states(self, stamps_ns, vr_mps) -> None:
        for stamp, vr in zip(stamps_ns, vr_mps):
            self._recent[vr] = stamp
            self._order.append((stamp, vr))
        if self._order and self._order[-1][0] - self._order[0][0] > 2 * self._memory_ns:
            cut = self._order[-1][0] - self._memory_ns
            keep = [(s, v) for s, v in self._order if s >= cut]
            for s, v in self._order[:len(self._order) - len(keep)]:
                if self._recent.get(v) == s:
                    del self._recent[v]
            self._order = keep

    def source_stamp(self, vr_mps: float) -> int | None:
        """Stamp of the recent state with this relative velocity (None if none had it)."""
        return self._recent.get(vr_mps)

    def add_command(self, stamp_ns: int, vr_mps: float) -> None:
        self._seen += 1
        if self._seen % self._every:
            return
        source = self._recent.get(vr_mps)
        if source is None or source > stamp_ns or vr_mps == 0.0:
            self.unmatched += 1
        else:
            self.lags_ns.append(stamp_ns - source)

    @property
    def realized_delay_s(self) -> float:
        """Median matched lag, s (NaN before any match)."""
        return float(np.median(self.lags_ns)) * 1e-9 if self.lags_ns else math.nan

    @property
    def spread_s(self) -> float:
        """max - min of the matched lags, s (0 for an exact transport delay)."""
        return (max(self.lags_ns) - min(self.lags_ns)) * 1e-9 if self.lags_ns else math.nan
