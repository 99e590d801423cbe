"""The road's side of dwells that end when measured (no rclpy).

The analysis judges the dwell in progress road cycle by road cycle and publishes its
verdict (/analysis/dwell_verdict): every cycle up to `judged_ns` has been judged, and
the dwell was measured at the end of the cycle `measured_ns` (0 while it was not). The
dwell then ends measured_lead_s later (SteppedSineRoad.end_dwell). So that a verdict is
never too late to act, the road publishes no sample later than judged_ns +
measured_lead_s: a lockstep rig then samples the same road, and so gives the same bag,
however fast each node ran.
"""

from __future__ import annotations

from .road import SteppedSineRoad


class DwellGate:
    """How far the road may publish, and the road its verdicts give.

    Args:
        profile: a stepped sine with end_when_measured (dwell_s are the longest dwells).
    """

    def __init__(self, profile: SteppedSineRoad):
        self.profile = profile
        self._lead_ns = round(profile.measured_lead_s * 1e9)
        self.judged_ns = 0
        self.verdicts_ns: list[int] = []   # each measured-at stamp, once, in order
        self.too_late = 0                  # verdicts whose end the road had already published past
        self.open = False                  # no verdicts to wait for any more (the analysis has gone)

    @property
    def limit_ns(self) -> int | None:
        """The latest stamp the road may publish now (None: no limit)."""
        return None if self.open else self.judged_ns + self._lead_ns

    def take(self, judged_ns: int, measured_ns: int, published_ns: int) -> bool:
        """One verdict; published_ns is the road's newest published stamp. True if the road changed."""
        changed = False
        if measured_ns and (not self.verdicts_ns or self.verdicts_ns[-1] != measured_ns):
            self.verdicts_ns.append(measured_ns)
            ended = self.profile.end_dwell(measured_ns)
            if ended is not self.profile:
                if measured_ns + self._lead_ns <= published_ns:
                    self.too_late += 1
                else:
                    self.profile, changed = ended, True
        self.judged_ns = max(self.judged_ns, judged_ns)
        return changed
