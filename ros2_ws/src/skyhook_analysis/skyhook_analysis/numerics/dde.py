"""Offline numerics of the full delayed on-off system (the role dde23 plays in the paper).

`simulate_dde_batch` integrates the quarter car (quarter_car.accelerations, compiled) with
the damper law and delay model for a batch of frequencies at once (numpy arrays in and
out, one trajectory per frequency, in parallel), with a fixed-step method of steps:
h = T / M per frequency, RK4, delayed values by cubic Hermite interpolation of the stored
solution, switching instants located and Filippov sliding treated (see _dde_kernel).

The frequencies are dealt to numba's threads (NUMBA_NUM_THREADS, default one per core;
numba.set_num_threads lowers it at run time); each frequency's result is the same,
bit for bit, whatever the thread count and whatever else is in the batch.

Two protocols:
- ``paper``: run duration_s (300 s), measure over the last measure_s (100 s), as the
  paper did with dde23. The period-map residual over the last period says whether the
  response was periodic by then (light damping settles slowly: it often is not).
- ``steady``: run until the period map has settled (the remaining transient, estimated
  from its decay rate, is below settle_tol), then measure over measure_periods periods.

Both report the maximum of x2 over the window (the paper's measure) and the first-harmonic
amplitude of x2 at the excitation frequency; where the response is not periodic the
transmissibilities are NaN and a message says so.

`floquet_multipliers` linearizes the period map of the discretized delayed system about
the settled periodic response (finite differences over the whole discretized history) and
returns its eigenvalues, the Floquet multipliers: stability without averaging.
"""

from __future__ import annotations

import math
import time
from collections import namedtuple
from dataclasses import dataclass, field

import numba
import numpy as np

from skyhook_analysis.numerics import _dde_kernel as kernel
from skyhook_analysis.numerics.models import MODEL_CODES, DamperLaw, validate_frequencies, validate_road_amplitude
from skyhook_common.errors import ParameterError, require_positive
from skyhook_common.vehicle import QuarterCarParams
from skyhook_plant.quarter_car import passive_frequency_response

_Car = namedtuple('_Car', 'm1 m2 k1 k2 c1')

PROTOCOLS = ('paper', 'steady')
#: A period's switchings and delayed kinks cost about as much as this many more steps
#: (for balancing the threads' work only).
_PERIOD_OVERHEAD_STEPS = 16
INITIAL_CONDITIONS = ('rest', 'passive')


@dataclass(frozen=True)
class DdeOptions:
    """Discretization and protocol of the offline numerics.

    Attributes:
        max_step_s: largest step h, s (> 0); h = T / M with M the smallest whole number
            of steps per period giving h <= max_step_s (and h <= tau).
        min_steps_per_period: lower bound on M (>= 8).
        protocol: 'paper' (fixed duration, last window measured) or 'steady'.
        duration_s: total simulated time of the 'paper' protocol, s.
        measure_s: measured window at the end of the 'paper' protocol, s (< duration_s).
        settle_tol: 'steady': accepted remaining transient, relative to b (and b w for
            velocities); also the periodicity threshold of the period-map residual.
        max_duration_s: 'steady': give up (not periodic) after this simulated time, s.
        min_duration_s: 'steady': simulate at least this long, s.
        measure_periods: 'steady': periods measured after settling (>= 1).
        initial: 'rest' (zero state and history, as dde23 in the paper) or 'passive'
            (the exact steady response with c_max as initial function: shorter transients).
        settle_window: periods per window of the settling test (>= 2).
    """

    max_step_s: float = 1e-3
    min_steps_per_period: int = 64
    protocol: str = 'paper'
    duration_s: float = 300.0
    measure_s: float = 100.0
    settle_tol: float = 1e-6
    max_duration_s: float = 4000.0
    min_duration_s: float = 5.0
    measure_periods: int = 8
    initial: str = 'rest'
    settle_window: int = 8

    def __post_init__(self):
        require_positive('max_step_s', self.max_step_s)
        for name in ('duration_s', 'measure_s', 'settle_tol', 'max_duration_s', 'min_duration_s'):
            require_positive(name, getattr(self, name))
        if int(self.min_steps_per_period) != self.min_steps_per_period or self.min_steps_per_period < 8:
            raise ParameterError('min_steps_per_period', self.min_steps_per_period, 'must be an integer >= 8')
        if int(self.measure_periods) != self.measure_periods or self.measure_periods < 1:
            raise ParameterError('measure_periods', self.measure_periods, 'must be an integer >= 1')
        if int(self.settle_window) != self.settle_window or self.settle_window < 2:
            raise ParameterError('settle_window', self.settle_window, 'must be an integer >= 2')
        if self.protocol not in PROTOCOLS:
            raise ParameterError('protocol', self.protocol, f"must be one of {', '.join(PROTOCOLS)}")
        if self.initial not in INITIAL_CONDITIONS:
            raise ParameterError('initial', self.initial, f"must be one of {', '.join(INITIAL_CONDITIONS)}")
        if self.measure_s >= self.duration_s:
            raise ParameterError('measure_s', self.measure_s, f'must be < duration_s = {self.duration_s}')


@dataclass
class DdeResult:
    """Offline numerics over a batch of frequencies (arrays of shape (n,)).

    transmissibility_max is the paper's measure (max of x2 over the window / b),
    transmissibility_h1 the first-harmonic amplitude of x2 / b; both NaN where the
    response was not periodic (the *_raw fields keep the numbers anyway).
    """

    freqs_hz: np.ndarray
    law: DamperLaw
    options: DdeOptions
    road_amplitude_m: float
    step_s: np.ndarray
    steps_per_period: np.ndarray
    periods_run: np.ndarray
    periodic: np.ndarray
    settled: np.ndarray
    period_residual: np.ndarray
    settle_error: np.ndarray
    transmissibility_max_raw: np.ndarray
    transmissibility_h1_raw: np.ndarray
    stroke_h1_raw_m: np.ndarray
    phase_h1_rad: np.ndarray
    sliding_fraction: np.ndarray
    switches_per_period: np.ndarray
    diverged: np.ndarray
    wall_s: float
    messages: list = field(default_factory=list)
    _final: tuple = field(default=None, repr=False)

    @property
    def transmissibility_max(self) -> np.ndarray:
        return np.where(self.periodic, self.transmissibility_max_raw, np.nan)

    @property
    def transmissibility_h1(self) -> np.ndarray:
        return np.where(self.periodic, self.transmissibility_h1_raw, np.nan)

    @property
    def simulated_s(self) -> np.ndarray:
        return self.periods_run / self.freqs_hz

    @property
    def final_state(self) -> np.ndarray:
        """(x1, v1, x2, v2) at the end of each run, shape (n, 4)."""
        _, hxs, _, _, ks, ring = self._final
        return np.array([hxs[i, ks[i] % ring[i]] for i in range(self.freqs_hz.size)])

    def as_columns(self) -> dict:
        """Flat columns for CSV output."""
        return {
            'freq_hz': self.freqs_hz, 'transmissibility_max': self.transmissibility_max,
            'transmissibility_h1': self.transmissibility_h1,
            'transmissibility_max_raw': self.transmissibility_max_raw,
            'transmissibility_h1_raw': self.transmissibility_h1_raw,
            'stroke_h1_m': self.stroke_h1_raw_m, 'phase_h1_rad': self.phase_h1_rad,
            'periodic': self.periodic.astype(int), 'settled': self.settled.astype(int),
            'diverged': self.diverged.astype(int),
            'period_residual': self.period_residual, 'settle_error': self.settle_error,
            'simulated_s': self.simulated_s, 'step_s': self.step_s,
            'sliding_fraction': self.sliding_fraction,
            'switches_per_period': self.switches_per_period,
        }


def car_tuple(params: QuarterCarParams):
    """The vehicle parameters in the form the compiled accelerations take."""
    return _Car(params.m1, params.m2, params.k1, params.k2, params.c1)


def _configs(params, law, freqs, b, options):
    """Per-frequency configuration rows for the kernel."""
    n = freqs.size
    periods = 1.0 / freqs
    h_max = options.max_step_s
    if law.model != 'passive' and law.tau_s > 0.0:
        h_max = min(h_max, law.tau_s)
    steps = np.maximum(options.min_steps_per_period, np.ceil(periods / h_max - 1e-9)).astype(int)
    h = periods / steps
    tau_steps = np.zeros(n) if law.model == 'passive' else law.tau_s / h
    ring = np.floor(tau_steps).astype(int) + 3
    width = kernel.TABLE + 2 * (2 * int(steps.max()) + 1)
    cfg = np.zeros((n, width))
    cfg[:, 0] = MODEL_CODES[law.model]
    cfg[:, 1] = params.c_min
    cfg[:, 2] = params.c_max
    cfg[:, 3] = tau_steps
    cfg[:, 4] = h
    cfg[:, 5] = 2.0 * math.pi * freqs
    cfg[:, 6] = b
    cfg[:, 7] = steps
    cfg[:, 8] = law.passive_coefficient(params) if law.model == 'passive' else 0.0
    cfg[:, 9] = ring
    for i, m in enumerate(steps):
        phase = np.pi * np.arange(2 * m + 1) / m
        cfg[i, kernel.TABLE:kernel.TABLE + 2 * m + 1] = np.cos(phase)
        cfg[i, kernel.TABLE + 2 * m + 1:kernel.TABLE + 4 * m + 2] = np.sin(phase)
    return cfg, steps, h, ring


def _lanes(cost, n_lanes):
    """Deal runs of estimated cost to n_lanes lanes: longest first, to the least loaded.

    Returns (order, starts): lane t runs order[starts[t]:starts[t + 1]].
    """
    n_lanes = max(1, min(int(n_lanes), cost.size))
    load = np.zeros(n_lanes)
    lane = np.empty(cost.size, dtype=np.int64)
    for i in np.argsort(-cost, kind='stable'):
        t = int(np.argmin(load))
        lane[i] = t
        load[t] += cost[i]
    order = np.argsort(lane, kind='stable')
    starts = np.searchsorted(lane[order], np.arange(n_lanes + 1)).astype(np.int64)
    return order.astype(np.int64), starts


def _initial_phasors(params, freqs, b, initial):
    n = freqs.size
    re = np.zeros((n, 4))
    im = np.zeros((n, 4))
    if initial == 'passive':
        w = 2.0 * math.pi * freqs
        h1, h2 = passive_frequency_response(params, freqs, params.c_max)
        for col, z in ((0, b * h1), (1, 1j * w * b * h1), (2, b * h2), (3, 1j * w * b * h2)):
            re[:, col] = z.real
            im[:, col] = z.imag
    return re, im


def simulate_dde_batch(params: QuarterCarParams, law: DamperLaw, freqs_hz,
                       road_amplitude_m: float = 0.01,
                       options: DdeOptions | None = None, initial_phasors=None) -> DdeResult:
    """Integrate the delayed on-off (or passive) quarter car at every frequency.

    Args:
        params: vehicle parameters.
        law: delay model and tau, or passive damper.
        freqs_hz: excitation frequencies, Hz (non-empty, > 0).
        road_amplitude_m: road amplitude b, m (> 0).
        options: discretization and protocol (DdeOptions()).
        initial_phasors: optional complex (n, 4) phasors Z of (x1, x1', x2, x2'): the
            initial function Re(Z exp(i w t)) for t <= 0 (overrides options.initial).
    Returns:
        DdeResult (transmissibilities, periodicity and settling diagnostics, timing).
    Raises:
        ParameterError: invalid frequencies, amplitude or options.
    """
    options = options or DdeOptions()
    freqs = validate_frequencies(freqs_hz)
    b = validate_road_amplitude(road_amplitude_m)
    cfg, steps, h, ring = _configs(params, law, freqs, b, options)
    re, im = _initial_phasors(params, freqs, b, options.initial)
    if initial_phasors is not None:
        z = np.asarray(initial_phasors, dtype=complex).reshape(freqs.size, 4)
        re, im = np.ascontiguousarray(z.real), np.ascontiguousarray(z.imag)
    n = freqs.size
    fixed = options.protocol == 'paper'
    if fixed:
        p_max = np.maximum(2, np.round(options.duration_s * freqs)).astype(np.int64)
        measure = np.clip(np.round(options.measure_s * freqs), 1, p_max - 1).astype(np.int64)
        p_min = p_max
    else:
        p_max = np.maximum(2, np.ceil(options.max_duration_s * freqs)).astype(np.int64)
        p_min = np.maximum(2 * options.settle_window,
                           np.ceil(options.min_duration_s * freqs)).astype(np.int64)
        measure = np.full(n, options.measure_periods, dtype=np.int64)
    lmax = int(ring.max())
    hxs = np.zeros((n, lmax, 4))
    hds = np.zeros((n, lmax, 4))
    sts = np.zeros((n, kernel.EVENTS + kernel.EVENT_FIELDS * kernel.EVENT_RING))
    outs = np.zeros((n, 13))
    order, starts = _lanes(p_max * (steps + _PERIOD_OVERHEAD_STEPS), numba.get_num_threads())
    start = time.perf_counter()
    kernel.run_batch(car_tuple(params), cfg, re, im, p_max, p_min, measure, fixed,
                     options.settle_tol, options.settle_window, order, starts, hxs, hds, sts, outs)
    wall = time.perf_counter() - start
    residual = outs[:, 3]
    diverged = outs[:, 12] > 0.5
    periodic = (residual < options.settle_tol if fixed else outs[:, 1] > 0.5) & ~diverged
    settled = outs[:, 1] > 0.5
    messages = []
    for i in np.flatnonzero(~periodic):
        if diverged[i]:
            messages.append(f'{freqs[i]:g} Hz: the response grows without bound (unstable) '
                            f'after {outs[i, 0] / freqs[i]:.1f} s')
        elif fixed:
            messages.append(f'{freqs[i]:g} Hz: not periodic after {options.duration_s:g} s '
                            f'(period-map residual {residual[i]:.1e} > {options.settle_tol:g})')
        else:
            messages.append(f'{freqs[i]:g} Hz: did not settle to a periodic response within '
                            f'{options.max_duration_s:g} s (remaining transient {outs[i, 2]:.1e})')
    return DdeResult(
        freqs_hz=freqs, law=law, options=options, road_amplitude_m=b, step_s=h,
        steps_per_period=steps, periods_run=outs[:, 0].astype(int), periodic=periodic,
        settled=settled, period_residual=residual, settle_error=outs[:, 2],
        transmissibility_max_raw=outs[:, 4] / b,
        transmissibility_h1_raw=np.hypot(outs[:, 5], outs[:, 6]) / b,
        stroke_h1_raw_m=np.hypot(outs[:, 7], outs[:, 8]),
        phase_h1_rad=np.arctan2(-outs[:, 6], outs[:, 5]),
        sliding_fraction=outs[:, 9], switches_per_period=outs[:, 10], diverged=diverged,
        wall_s=wall,
        messages=messages, _final=(cfg, hxs, hds, sts, outs[:, 11].astype(np.int64), ring))


PRECOMPILE_COMMAND = ('-c', 'from skyhook_analysis.numerics.dde import precompile; precompile()')


def precompile() -> None:
    """Compile the batch kernel, or load it from numba's cache, on a tiny case.

    Its first compile on a cold cache (a fresh clone, an edited `_dde_kernel.py`) takes
    about 40 s; run as `python` + PRECOMPILE_COMMAND in a low-priority process at the start
    of a run, it is done by the time the report needs the kernel.
    """
    simulate_dde_batch(QuarterCarParams(), DamperLaw(), [5.0], 0.01,
                       DdeOptions(protocol='paper', duration_s=0.4, measure_s=0.2))


@dataclass
class FloquetResult:
    """Floquet multipliers of the settled periodic responses (arrays over frequencies).

    multipliers: (n, n_keep) complex, largest modulus first; max_modulus < 1 means the
    periodic response is asymptotically stable. exponent_per_s = ln(max_modulus) / T is
    comparable with the averaged slow flow's largest real eigenvalue part (1/s).
    NaN where the response did not settle (no periodic orbit to linearize about).
    """

    freqs_hz: np.ndarray
    law: DamperLaw
    multipliers: np.ndarray
    max_modulus: np.ndarray
    dimension: np.ndarray
    periodic: np.ndarray
    messages: list = field(default_factory=list)

    @property
    def exponent_per_s(self) -> np.ndarray:
        return np.log(self.max_modulus) * self.freqs_hz

    @property
    def stable(self) -> np.ndarray:
        return self.max_modulus < 1.0

    def as_columns(self) -> dict:
        cols = {'freq_hz': self.freqs_hz, 'max_modulus': self.max_modulus,
                'exponent_per_s': self.exponent_per_s, 'stable': self.stable.astype(int),
                'periodic': self.periodic.astype(int), 'dimension': self.dimension}
        for j in range(min(4, self.multipliers.shape[1])):
            cols[f'mu{j}_abs'] = np.abs(self.multipliers[:, j])
            cols[f'mu{j}_arg_rad'] = np.angle(self.multipliers[:, j])
        return cols


def floquet_multipliers(params: QuarterCarParams, law: DamperLaw, freqs_hz,
                        road_amplitude_m: float = 0.01, options: DdeOptions | None = None,
                        n_keep: int = 6, relative_eps: float = 1e-6,
                        newton_iterations: int = 8) -> FloquetResult:
    """Floquet multipliers of the delayed system's periodic response, without averaging.

    The periodic orbit is a fixed point of the period map of the discretized system
    (state: the velocities and their derivatives at the grid points spanning one delay,
    and the current positions). It is found by simulation ('steady' protocol) and, where
    that does not settle (an unstable orbit, or a slowly settling one), by Newton's method
    on the period map (shooting) started from the averaging prediction. The map's
    Jacobian, by finite differences, gives the multipliers.

    Args:
        params, law, freqs_hz, road_amplitude_m: as simulate_dde_batch.
        options: discretization (protocol and initial are overridden).
        n_keep: multipliers kept per frequency.
        relative_eps: finite-difference step relative to the state's scale.
        newton_iterations: most Newton steps on the period map per frequency.
    """
    from skyhook_analysis.numerics.averaging import solve_steady_state

    base = options or DdeOptions()
    opts = DdeOptions(**{**base.__dict__, 'protocol': 'steady', 'initial': 'passive'})
    freqs = validate_frequencies(freqs_hz)
    b = validate_road_amplitude(road_amplitude_m)
    sim = simulate_dde_batch(params, law, freqs, b, opts)
    cfg, hxs, hds, sts, ks, ring = sim._final
    todo = ~sim.periodic
    if np.any(todo):
        # Start the shooting from the averaged steady state (x = Re(Z exp(i w t))).
        avg = solve_steady_state(params, law, freqs[todo], b)
        z2 = avg.a2 * np.exp(1j * avg.theta2)
        zr = avg.ar * np.exp(1j * avg.thetar)
        w = 2.0 * math.pi * freqs[todo]
        phasors = np.stack([z2 - zr, 1j * w * (z2 - zr), z2, 1j * w * z2], axis=1)
        short = DdeOptions(**{**base.__dict__, 'protocol': 'paper', 'initial': 'rest',
                              'duration_s': 2.0 / freqs[todo].min(), 'measure_s': 0.5 / freqs[todo].max()})
        start = simulate_dde_batch(params, law, freqs[todo], b, short, initial_phasors=phasors)
        _, hx2, hd2, st2, k2, _ = start._final
        hxs, hds, sts, ks = hxs.copy(), hds.copy(), sts.copy(), ks.copy()
        hxs[todo], hds[todo], sts[todo], ks[todo] = hx2, hd2, st2, k2
    car = car_tuple(params)
    n = freqs.size
    mult = np.full((n, n_keep), np.nan, dtype=complex)
    dims = np.zeros(n, dtype=int)
    found = np.zeros(n, dtype=bool)
    messages = []
    for i in range(n):
        L = int(ring[i])
        dims[i] = 4 * L + 2
        w = cfg[i, 5]
        eps = relative_eps * b * np.array([w, w * w, 1.0])
        scale = np.concatenate([np.tile([w, w, w * w, w * w], L), [1.0, 1.0]]) * b
        hx, hd, st, k = hxs[i, :L].copy(), hds[i, :L].copy(), sts[i].copy(), int(ks[i])
        z = kernel.map_state(hx, hd, k)
        jac = None
        for _ in range(newton_iterations + 1):
            image, jac = kernel.period_map_columns(car, cfg[i], hx, hd, k, st, eps)
            if not (np.all(np.isfinite(jac)) and np.all(np.isfinite(image))):
                jac = None
                break
            defect = image - z
            if np.max(np.abs(defect) / scale) < 1e-9:
                found[i] = True
                break
            try:
                z = z - np.linalg.solve(jac - np.eye(z.size), defect)
            except np.linalg.LinAlgError:
                jac = None
                break
            kernel.set_map_state(hx, hd, k, st, z)
        if not found[i] or jac is None:
            messages.append(f'{freqs[i]:g} Hz: no periodic orbit found (simulation and '
                            f'shooting did not converge)')
            continue
        ev = np.linalg.eigvals(jac)
        ev = ev[np.argsort(-np.abs(ev))]
        kk = min(n_keep, ev.size)
        mult[i, :kk] = ev[:kk]
    return FloquetResult(freqs_hz=freqs, law=law, multipliers=mult,
                         max_modulus=np.abs(mult[:, 0]), dimension=dims,
                         periodic=found, messages=messages)


@dataclass
class ConvergenceCheck:
    """Step halving: the same runs at h and h/2 (and twice the minimum steps per period).

    relative_change_max / relative_change_h1: |T(h) / T(h/2) - 1| per frequency (NaN where
    either run was not periodic).
    """

    coarse: DdeResult
    fine: DdeResult

    @property
    def relative_change_max(self) -> np.ndarray:
        return np.abs(self.coarse.transmissibility_max / self.fine.transmissibility_max - 1.0)

    @property
    def relative_change_h1(self) -> np.ndarray:
        return np.abs(self.coarse.transmissibility_h1 / self.fine.transmissibility_h1 - 1.0)

    @property
    def worst(self) -> float:
        """Largest relative change of either measure (NaN if none could be compared)."""
        both = np.concatenate([self.relative_change_max, self.relative_change_h1])
        return float(np.nanmax(both)) if np.any(np.isfinite(both)) else math.nan


def step_halving_check(params: QuarterCarParams, law: DamperLaw, freqs_hz,
                       road_amplitude_m: float = 0.01,
                       options: DdeOptions | None = None) -> ConvergenceCheck:
    """Run simulate_dde_batch at the options' step and at half of it; compare.

    Raises:
        ParameterError: as simulate_dde_batch.
    """
    options = options or DdeOptions()
    halved = DdeOptions(**{**options.__dict__, 'max_step_s': options.max_step_s / 2.0,
                           'min_steps_per_period': 2 * options.min_steps_per_period})
    return ConvergenceCheck(
        coarse=simulate_dde_batch(params, law, freqs_hz, road_amplitude_m, options),
        fine=simulate_dde_batch(params, law, freqs_hz, road_amplitude_m, halved))
