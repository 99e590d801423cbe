"""How much of the planned run took place, so a report of a run cut short says so.

The plan is the plant's `duration_s` (else the road's length) and, for a stepped sine,
its dwells; what happened is the plant's last state. A run that ended before its plan
is reported at the top; a dwell it ended inside is cut short (its numbers are not those
of the full dwell, so it is never called steady); dwells after the end never ran.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from skyhook_common.errors import ParameterError

#: relative frequency difference within which a measured dwell is a planned one
FREQ_MATCH = 1e-3


@dataclass(frozen=True)
class RunExtent:
    """The planned run against the one that took place.

    Attributes:
        planned_s: planned sim duration, s (inf or NaN: no end planned, or unknown).
        ended_s: the plant's last state, s.
        end_reason: why the analysis stopped reading ('no plant on /plant/state ...').
        dwells: planned stepped-sine dwells ((freq_hz, start_s, end_s), ...); empty otherwise.
        tolerance_s: how far short of a planned end still counts as reaching it (a period).
    """

    planned_s: float
    ended_s: float
    end_reason: str = ''
    dwells: tuple = ()
    tolerance_s: float = 1e-3

    @property
    def ended_early(self) -> bool:
        return math.isfinite(self.planned_s) and self.ended_s < self.planned_s - self.tolerance_s

    def cut_short(self, freq_hz: float) -> bool:
        """The run ended inside the planned dwell at freq_hz."""
        return any(start < self.ended_s < end - self.tolerance_s for f, start, end in self.dwells
                   if abs(f - freq_hz) <= FREQ_MATCH * f)

    @property
    def not_run_hz(self) -> list[float]:
        """Planned dwells the run ended before."""
        return [f for f, start, _ in self.dwells if start >= self.ended_s]

    def warnings(self) -> list[str]:
        if not self.ended_early:
            return []
        reason = f' ({self.end_reason})' if self.end_reason else ''
        lines = [f'the run ended early: the plant\'s last state is at {self.ended_s:.3f} s of the '
                 f'{self.planned_s:.3f} s planned{reason}']
        cut = [f for f, start, end in self.dwells if start < self.ended_s < end - self.tolerance_s]
        if cut:
            lines.append(f'dwell cut short at {self.ended_s:.3f} s: {", ".join(f"{f:g}" for f in cut)} Hz '
                         '(measured over what there was; not steady)')
        if self.not_run_hz:
            lines.append(f'dwells that never ran: {", ".join(f"{f:g}" for f in self.not_run_hz)} Hz')
        return lines


def run_extent(parameters: dict, ended_s: float, end_reason: str = '', dwell_verdicts_ns=()) -> RunExtent:
    """The RunExtent of a run from its nodes' parameters ({'plant': ..., 'road': ...}).

    Without the road's parameters (no road node, a replayed road) the plan is the
    plant's duration_s alone, or unknown. A road whose dwells end when measured plans
    the dwells the verdicts (dwell_verdicts_ns) gave it, and its end.
    """
    plant = parameters.get('plant') or {}
    road = parameters.get('road')
    period_s = float(plant.get('period_s', 1e-3))
    planned_s = float(plant.get('duration_s', 0.0) or 0.0) or math.nan
    dwells: tuple = ()
    if road:
        from skyhook_plant.road import SteppedSineRoad, profile_from_parameters
        try:
            profile = profile_from_parameters(road, dwell_verdicts_ns)
        except ParameterError:
            profile = None
        if profile is not None:
            measured = isinstance(profile, SteppedSineRoad) and profile.end_when_measured
            if math.isnan(planned_s) or measured:
                planned_s = min(planned_s, profile.duration_s) if math.isfinite(planned_s) else profile.duration_s
            if isinstance(profile, SteppedSineRoad):
                dwells = tuple((float(f), float(profile.starts_s[i]), float(profile.starts_s[i + 1]))
                               for i, f in enumerate(profile.freqs_hz))
    dwells = tuple(d for d in dwells if not d[1] >= planned_s) if math.isfinite(planned_s) else dwells
    return RunExtent(planned_s, ended_s, end_reason, dwells, period_s)
