"""The control-rate study: the run's discretized loop again at h / 2, h / 4, ... (offline).

The live rig's gap to the continuous-time delayed system (DDE) is mostly the
controller's sampling: the on-off law switches only at control instants. Re-running the
same road, vehicle, law, delay model and tau with a faster plant and controller shows
how each dwell's transmissibility moves towards the DDE as the period shrinks, and at
which rate each dwell's response becomes periodic. The runs use the compiled loop
(numerics.discrete_loop), which equals the replica at the rig's own period.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from skyhook_analysis.live.spectrum import ResponseClass, classify_response, spectrum_start_s
from skyhook_analysis.live.transmissibility import measure_dwell


@dataclass(frozen=True)
class RateRun:
    """One control rate: per dwell, the paper's peak measure, the first harmonic and the class."""

    divisor: int
    period_s: float
    peak_ratio: tuple
    harmonic_ratio: tuple
    response: tuple


@dataclass(frozen=True)
class ControlRateStudy:
    """The study's runs, fastest last; runs[0] is the rig's own period (divisor 1)."""

    runs: tuple

    def slowest_periodic_period_s(self, dwell: int) -> float:
        """The longest control period at which the dwell's response is periodic, s (NaN if at none)."""
        periodic = [r.period_s for r in self.runs if r.response[dwell] is not None
                    and r.response[dwell].kind == 'periodic']
        return max(periodic) if periodic else math.nan

    def columns(self, dwell: int) -> dict:
        """The dwell's study results as flat report columns."""
        cols = {}
        for r in self.runs:
            response: ResponseClass | None = r.response[dwell]
            cols[f'rate_h{r.divisor}_peak_ratio'] = r.peak_ratio[dwell]
            cols[f'rate_h{r.divisor}_harmonic_ratio'] = r.harmonic_ratio[dwell]
            cols[f'rate_h{r.divisor}_class'] = response.kind if response else ''
        cols['slowest_periodic_period_s'] = self.slowest_periodic_period_s(dwell)
        return cols


def control_rate_study(setup, profile, results, divisors, spectrum_window_s: float, initial_state,
                       road_sample_period_s: float) -> ControlRateStudy:
    """Run the loop at the rig's period and at period / d for d in divisors; measure every dwell.

    Args:
        setup: replica.RigSetup of the run.
        profile: the road node's profile.
        results: the live DwellResults, in order (their windows are measured again).
        divisors: whole numbers > 1 (1 is always run).
        spectrum_window_s: the analysis' spectrum window, s.
        initial_state, road_sample_period_s: as the live run.
    Raises:
        ParameterError: a set-up the compiled loop does not cover, or a divisor that does
            not give whole nanoseconds.
    """
    from skyhook_analysis.numerics.discrete_loop import simulate_compiled

    spans = [(spectrum_start_s(d.start_s, d.end_s, spectrum_window_s), d.measurement.window_start_s, d.end_s)
             for d in results]
    windows = [(min(a, b), c) for a, b, c in spans]
    end_s = min(max(c for _, c in windows) + setup.plant.period_s, profile.duration_s)
    runs = []
    for divisor in [1] + sorted({int(d) for d in divisors if int(d) > 1}):
        run = simulate_compiled(setup, profile, end_s, windows, period_divisor=divisor, initial_state=initial_state,
                                road_sample_period_s=road_sample_period_s)
        peaks, harmonics, classes = [], [], []
        for dwell, (spec_start, _, _), window in zip(results, spans, run.windows):
            m = dwell.measurement
            road_x, _ = profile.sample(window.t_s)
            body = window.states[:, 2]
            r = measure_dwell(window.t_s, road_x, body, m.freq_hz, m.window_start_s, m.window_end_s,
                              m.window_end_s - m.window_start_s)
            peaks.append(r.peak_ratio)
            harmonics.append(r.harmonic_ratio)
            # classified on the rig's own sample grid: the same spectrum, a tenth of the work at h/10
            sel = np.flatnonzero(window.t_s >= spec_start - 1e-12)[::divisor]
            try:
                classes.append(classify_response(window.t_s[sel], body[sel], body[sel] - window.states[sel, 0],
                                                 m.freq_hz))
            except ValueError:
                classes.append(None)
        runs.append(RateRun(divisor, run.period_s, tuple(peaks), tuple(harmonics), tuple(classes)))
    return ControlRateStudy(tuple(runs))


def gap_columns(row: dict) -> dict:
    """The live-against-averaging gap of one report row in three factors (relative differences).

    transport: live / replica - 1 (the ROS side; 0 in lockstep); sampling: replica / DDE - 1
    (the control period against continuous time); method: DDE / averaging - 1 (first-order
    averaging against the exact delayed system). (1 + each) multiply to live / averaging.
    """
    def rel(a, b):
        return a / b - 1.0 if math.isfinite(a) and math.isfinite(b) and b != 0 else math.nan

    avg = row['averaging_ratio']
    return {
        'gap_transport_peak': rel(row['peak_ratio'], row['replica_peak_ratio']),
        'gap_transport_h1': rel(row['harmonic_ratio'], row['replica_harmonic_ratio']),
        'gap_sampling_peak': rel(row['replica_peak_ratio'], row['offline_max_ratio']),
        'gap_sampling_h1': rel(row['replica_harmonic_ratio'], row['offline_harmonic_ratio']),
        'gap_method_peak': rel(row['offline_max_ratio'], avg),
        'gap_method_h1': rel(row['offline_harmonic_ratio'], avg),
    }


def rate_label(period_s: float, divisor: int) -> str:
    """'h = 1 ms' / 'h/4 = 0.25 ms'."""
    return f'{"h" if divisor == 1 else f"h/{divisor}"} = {period_s * 1e3:g} ms'
