"""The plant's discrete-time core: road buffer, damper modes and one control step.

This is the discretized model the rig runs: control period h, `substeps` RK4 steps per
period, the road interpolated from its samples (cubic Hermite on position and
velocity), the damper command held over the period. The plant node only moves
messages in and out of it; offline tools run the very same code to reproduce a live
run to the last bit.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, replace

from skyhook_common.errors import ParameterError, require_non_negative, require_positive
from skyhook_common.stamps import NS_PER_S
from skyhook_common.vehicle import QuarterCarParams
from skyhook_plant.quarter_car import derived_signals, rk4_period

DISCARD_BATCH = 1024  # road samples dropped at once by RoadSampleBuffer.discard_before
DAMPER_MODES = ('force', 'semi_active', 'passive')


class RoadGapError(LookupError):
    """The road buffer does not cover the requested time."""


class RoadSampleBuffer:
    """Time-ordered road samples (stamp ns, x_in m, v_in m/s), interpolated by cubic Hermite.

    Hermite interpolation on position and velocity is exact for cubics, so a harmonic
    road sampled at the control period is reproduced to ~(w h)^4 / 384 relative.
    `spacing_changes` counts samples whose spacing differs from the one before: on a
    road published on a fixed grid, each is a lost sample the plant interpolated across.
    """

    def __init__(self):
        self._t_ns: list[int] = []
        self._x: list[float] = []
        self._v: list[float] = []
        self._cursor = 0
        self._spacing_ns = None
        self.spacing_changes = 0

    def __len__(self) -> int:
        return len(self._t_ns)

    @property
    def last_stamp_ns(self) -> int | None:
        return self._t_ns[-1] if self._t_ns else None

    @property
    def first_stamp_ns(self) -> int | None:
        return self._t_ns[0] if self._t_ns else None

    def append(self, stamp_ns: int, x_m: float, v_mps: float) -> None:
        """Add a sample; stamps must increase strictly.

        Raises:
            ValueError: the stamp is not after the last one, or a value is not finite.
        """
        if self._t_ns and stamp_ns <= self._t_ns[-1]:
            raise ValueError(f'road stamp {stamp_ns} ns is not after the last one ({self._t_ns[-1]} ns)')
        if not (math.isfinite(x_m) and math.isfinite(v_mps)):
            raise ValueError(f'road sample at {stamp_ns} ns is not finite: x={x_m}, v={v_mps}')
        if self._t_ns:
            spacing = stamp_ns - self._t_ns[-1]
            if self._spacing_ns is not None and spacing != self._spacing_ns:
                self.spacing_changes += 1
            self._spacing_ns = spacing
        self._t_ns.append(stamp_ns)
        self._x.append(x_m)
        self._v.append(v_mps)

    def covers(self, stamp_ns: int) -> bool:
        """True if stamp_ns lies within the buffered samples."""
        return bool(self._t_ns) and self._t_ns[0] <= stamp_ns <= self._t_ns[-1]

    def discard_before(self, stamp_ns: int) -> None:
        """Drop samples no longer needed: keeps the last one before stamp_ns and all after.

        Samples go in batches of DISCARD_BATCH, so dropping is O(1) per call on average
        however much road is buffered (the offline replica buffers all of it).
        """
        i = bisect.bisect_left(self._t_ns, stamp_ns) - 1
        if i >= DISCARD_BATCH:
            del self._t_ns[:i], self._x[:i], self._v[:i]
            self._cursor = max(0, self._cursor - i)

    def evaluate(self, t_s: float):
        """Road (x_in, v_in) at t_s, interpolated; raises RoadGapError outside the samples.

        The interval is the one that ends at or after t_s (t_a < t <= t_b, times rounded to
        whole ns), so the result depends only on samples up to t_b: a buffer that has
        received more of the road gives the same floats as one that has just enough.
        """
        t_ns = self._t_ns
        n = len(t_ns)
        req_ns = round(t_s * NS_PER_S)
        i = self._cursor
        if not (0 <= i < n - 1 and t_ns[i] < req_ns <= t_ns[i + 1]):
            i = bisect.bisect_left(t_ns, req_ns) - 1
            if i < 0 and n >= 2 and req_ns == t_ns[0]:
                i = 0
            if i < 0 or i >= n - 1:
                raise RoadGapError(f'no road samples around t = {t_s:.9f} s')
            self._cursor = i
        ta = t_ns[i] * 1e-9
        dt = t_ns[i + 1] * 1e-9 - ta
        s = (t_s - ta) / dt
        xa, xb, va, vb = self._x[i], self._x[i + 1], self._v[i], self._v[i + 1]
        s2 = s * s
        s3 = s2 * s
        x = (2 * s3 - 3 * s2 + 1) * xa + (s3 - 2 * s2 + s) * dt * va + (3 * s2 - 2 * s3) * xb \
            + (s3 - s2) * dt * vb
        v = (6 * s2 - 6 * s) * (xa - xb) / dt + (3 * s2 - 4 * s + 1) * va + (3 * s2 - 2 * s) * vb
        return x, v


@dataclass(frozen=True)
class PlantConfig:
    """Discretization and damper configuration of the plant.

    Attributes:
        period_s: control period h, s (> 0, a whole number of nanoseconds).
        substeps: RK4 sub-steps per control period (>= 1).
        damper_mode: 'force' (apply the commanded force), 'semi_active' (apply the
            commanded coefficient F/vr, clipped to [c_min, c_max], to the current
            stroke velocity) or 'passive' (no controller: fixed coefficient).
        passive_zeta: damping ratio of the fixed damper in 'passive' mode.
        fallback_zeta: fail-safe damping ratio used when commands stop coming.
    """

    period_s: float = 0.001
    substeps: int = 2
    damper_mode: str = 'force'
    passive_zeta: float = 0.15
    fallback_zeta: float = 0.15

    def __post_init__(self):
        require_positive('period_s', self.period_s)
        if abs(self.period_s * NS_PER_S - round(self.period_s * NS_PER_S)) > 1e-6:
            raise ParameterError('period_s', self.period_s, 'must be a whole number of nanoseconds')
        if isinstance(self.substeps, bool) or int(self.substeps) != self.substeps or self.substeps < 1:
            raise ParameterError('substeps', self.substeps, 'must be a whole number >= 1')
        if self.damper_mode not in DAMPER_MODES:
            raise ParameterError('damper_mode', self.damper_mode, f'must be one of {", ".join(DAMPER_MODES)}')
        require_non_negative('passive_zeta', self.passive_zeta)
        require_non_negative('fallback_zeta', self.fallback_zeta)
        object.__setattr__(self, 'substeps', int(self.substeps))

    @property
    def period_ns(self) -> int:
        return round(self.period_s * NS_PER_S)


class PlantCore:
    """The quarter car stepped one control period at a time.

    Step k runs from t_k = k h to t_(k+1); `state` is the state at t_k. Times are kept as
    integer nanoseconds (the stamps), so step k's time is exactly k * period_ns.
    """

    def __init__(self, params: QuarterCarParams, config: PlantConfig, initial_state=(0.0, 0.0, 0.0, 0.0)):
        self.params = params
        self.config = config
        self.state = tuple(float(s) for s in initial_state)
        self.step_index = 0
        self._period_ns = config.period_ns
        self._period_s = self._period_ns * 1e-9
        self._c_min = params.c_min
        self._c_max = params.c_max
        self._semi_active_coeff = params.c_min
        self.passive_coeff = params.damping_from_ratio(config.passive_zeta)
        self.fallback_coeff = params.damping_from_ratio(config.fallback_zeta)
        self.applied_force_n = 0.0

    @property
    def time_ns(self) -> int:
        return self.step_index * self._period_ns

    def set_fallback_zeta(self, fallback_zeta: float) -> None:
        """A new fail-safe damping ratio from the next step on (ParameterError if invalid)."""
        self.config = replace(self.config, fallback_zeta=fallback_zeta)
        self.fallback_coeff = self.params.damping_from_ratio(self.config.fallback_zeta)

    @property
    def next_time_ns(self) -> int:
        return (self.step_index + 1) * self._period_ns

    def damper_hold(self, command_force_n: float | None, command_vr_mps: float | None,
                    fallback: bool = False) -> tuple[float, float]:
        """(held force N, held coefficient N s/m) for this period from a command.

        In 'semi_active' mode the coefficient is F/vr clipped to [c_min, c_max]; when the
        command's vr is zero (F/vr undefined) the previous coefficient is kept.
        `fallback` (or a missing command outside 'passive' mode) gives the fail-safe damper.
        """
        mode = self.config.damper_mode
        if mode == 'passive':
            return 0.0, self.passive_coeff
        if fallback or command_force_n is None:
            return 0.0, self.fallback_coeff
        if mode == 'force':
            return command_force_n, 0.0
        if command_vr_mps:
            coeff = command_force_n / command_vr_mps
            self._semi_active_coeff = min(max(coeff, self._c_min), self._c_max)
        return 0.0, self._semi_active_coeff

    def step(self, road, force_n: float, coeff_ns_per_m: float) -> tuple:
        """Advance one control period with a held damper (force, coefficient).

        Args:
            road: callable t_s -> (x_in, v_in) covering [t_k, t_(k+1)].
            force_n, coeff_ns_per_m: the damper hold from `damper_hold`.
        Returns:
            The new state (x1, v1, x2, v2) at t_(k+1).
        """
        t0 = self.time_ns * 1e-9
        x1, v1, x2, v2 = self.state
        self.applied_force_n = force_n + coeff_ns_per_m * (v2 - v1)
        self.state = rk4_period(self.params, self.state, t0, self._period_s, self.config.substeps,
                                road, force_n, coeff_ns_per_m)
        self.step_index += 1
        return self.state

    def signals(self, road_x_m: float, road_v_mps: float, force_n: float, coeff_ns_per_m: float):
        """Derived signals at the current time for the damper hold that acts from now."""
        x1, v1, x2, v2 = self.state
        return derived_signals(self.params, self.state, road_x_m, road_v_mps,
                               force_n + coeff_ns_per_m * (v2 - v1))
