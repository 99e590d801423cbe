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

A law may carry the controller's delay compensation (DamperLaw.compensation, inactive
at tau = 0), in its continuous-time limit (numerics/compensation.py):

- **State predictor** (delay model ``force``): the ideal predictor (road known at
  t - tau, exact model, the forces over [t - tau, t) known) makes the law act on
  x(t) - e(t), e(t) = Re(E e^(j w t)) the road's error across tau
  (compensation.predictor_error_phasor), so the system is an ODE: the undelayed law,
  its switching and its force on the shifted velocities x' - e_v(t), with Filippov
  sliding on the moving surfaces; no delay is left (the step is not bounded by tau).
  Idealization: e(t) is that harmonic from t = 0 on, also on a rest start (the
  controller's estimate has a start-up transient instead). Only the predictor's
  'force' damper mode is modelled (a held force, the plant of the force delay model);
  'semi_active' is refused (ParameterError naming 'compensation').
- **Phase lead** L(s) = (1 + tau s) / (1 + g tau s) = 1/g + (1 - 1/g) / (1 + g tau s),
  one filter state per led signal, integrated with the car: model ``paper``
  F = c(s(t)) L[vr(. - tau)](t); ``force`` F = c(s_L) L[vr](t - tau) with
  s_L = L[x2'](t - tau) L[vr](t - tau) (the law on led velocities, delayed);
  ``coefficient`` switching on the led delayed velocities, force c vr(t). The filters
  are at rest on a 'rest' start and in their steady state for the initial harmonic on a
  'passive' start (or given initial_phasors). The Floquet map's state then also holds
  the filter states (and, for force and coefficient, the current velocities: the
  history is of the led ones).

`floquet_multipliers` linearizes the period map of the discretized delayed system about
the settled periodic response (finite differences over the whole discretized history,
from a section where the orbit is far from the switching surfaces, the discrete mode kept)
and returns its largest eigenvalues, the Floquet multipliers, at h and at h/2: stability
without averaging, with its own convergence check.
"""

from __future__ import annotations

import math
import time
from collections import namedtuple
from dataclasses import dataclass, field

import numba
import numpy as np

from skyhook_analysis.numerics import _dde_kernel as kernel
from skyhook_analysis.numerics.compensation import predictor_error_phasor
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
        return np.array([hxs[i, ks[i] % ring[i], :4] for i in range(self.freqs_hz.size)])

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


def _require_modelled(law: DamperLaw) -> None:
    """ParameterError ('compensation') for a compensation these numerics do not model."""
    comp = law.compensated
    if comp is not None and comp.kind == 'predictor' and comp.damper_mode != 'force':
        raise ParameterError('compensation', comp.describe(),
                             "the DDE numerics model the predictor of the delayed force (delay model "
                             "'force') with compensation_damper_mode 'force' only, not "
                             f"{comp.damper_mode!r} (a semi-active plant is not the force delay model)")


def _delay_left(law: DamperLaw) -> float:
    """The delay in the equations, s: none for the passive damper or with the predictor."""
    comp = law.compensated
    if law.model == 'passive' or (comp is not None and comp.kind == 'predictor'):
        return 0.0
    return law.tau_s


def _configs(params, law, freqs, b, options):
    """Per-frequency configuration rows for the kernel."""
    n = freqs.size
    periods = 1.0 / freqs
    h_max = options.max_step_s
    delay = _delay_left(law)
    if delay > 0.0:
        h_max = min(h_max, delay)
    steps = np.maximum(options.min_steps_per_period, np.ceil(periods / h_max - 1e-9)).astype(int)
    h = periods / steps
    tau_steps = delay / h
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
    comp = law.compensated
    if comp is not None and comp.kind == 'predictor':
        cfg[:, kernel.COMP] = kernel.PREDICT
        for i, f in enumerate(freqs):
            e = predictor_error_phasor(params, f, law.tau_s, comp.road, b)
            cfg[i, kernel.SHIFT:kernel.SHIFT + 4] = e[1].real, e[1].imag, e[3].real, e[3].imag
    elif comp is not None:
        cfg[:, kernel.COMP] = kernel.LEAD
        cfg[:, kernel.LEAD_G] = comp.lead_pole_ratio
        cfg[:, kernel.LEAD_T] = comp.lead_pole_ratio * law.tau_s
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


def _width(law: DamperLaw) -> int:
    """Columns of the kernel's state and history buffers for the law (see _dde_kernel)."""
    comp = law.compensated
    if comp is None or comp.kind != 'phase_lead':
        return kernel.PLAIN_WIDTH
    return kernel.LEAD_WIDTH if law.model == 'paper' else kernel.LED_WIDTH


def _initial_phasors(params, freqs, b, initial):
    n = freqs.size
    z = np.zeros((n, 4), dtype=complex)
    if initial == 'passive':
        w = 2.0 * math.pi * freqs
        h1, h2 = passive_frequency_response(params, freqs, params.c_max)
        z = np.stack([b * h1, 1j * w * b * h1, b * h2, 1j * w * b * h2], axis=1)
    return z


def _with_filters(law, freqs, z):
    """The initial function's phasors with the lead's filters in their steady state for it.

    Zero phasors (the rest start) give filters at rest.
    """
    width = _width(law)
    if width == kernel.PLAIN_WIDTH:
        return z
    comp = law.compensated
    w = 2.0 * math.pi * freqs
    pole = 1.0 / (1.0 + 1j * w * comp.lead_pole_ratio * law.tau_s)
    out = np.zeros((freqs.size, width), dtype=complex)
    out[:, :4] = z
    if width == kernel.LEAD_WIDTH:
        out[:, kernel.Z1] = (z[:, 3] - z[:, 1]) * np.exp(-1j * w * law.tau_s) * pole
    else:
        out[:, kernel.Z1] = z[:, 1] * pole
        out[:, kernel.Z2] = z[:, 3] * pole
        g = comp.lead_pole_ratio
        out[:, kernel.V1L] = z[:, 1] / g + (1.0 - 1.0 / g) * out[:, kernel.Z1]
        out[:, kernel.V2L] = z[:, 3] / g + (1.0 - 1.0 / g) * out[:, kernel.Z2]
    return out


def simulate_dde_batch(params: QuarterCarParams, law: DamperLaw, freqs_hz,
                       road_amplitude_m: float = 0.01,
                       options: DdeOptions | None = None, initial_phasors=None) -> DdeResult:
    """Integrate the delayed on-off (or passive) quarter car at every frequency.

    Args:
        params: vehicle parameters.
        law: delay model and tau, or passive damper, with its compensation if any
            (see the module docstring).
        freqs_hz: excitation frequencies, Hz (non-empty, > 0).
        road_amplitude_m: road amplitude b, m (> 0).
        options: discretization and protocol (DdeOptions()).
        initial_phasors: optional complex (n, 4) phasors Z of (x1, x1', x2, x2'): the
            initial function Re(Z exp(i w t)) for t <= 0 (overrides options.initial).
    Returns:
        DdeResult (transmissibilities, periodicity and settling diagnostics, timing).
    Raises:
        ParameterError: invalid frequencies, amplitude or options, or a compensation
            not modelled here ('compensation').
    """
    options = options or DdeOptions()
    _require_modelled(law)
    freqs = validate_frequencies(freqs_hz)
    b = validate_road_amplitude(road_amplitude_m)
    cfg, steps, h, ring = _configs(params, law, freqs, b, options)
    z = _initial_phasors(params, freqs, b, options.initial)
    if initial_phasors is not None:
        z = np.asarray(initial_phasors, dtype=complex).reshape(freqs.size, 4)
    z = _with_filters(law, freqs, z)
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
    width = _width(law)
    hxs = np.zeros((n, lmax, width))
    hds = np.zeros((n, lmax, width))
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


def precompile() -> None:
    """Compile the batch kernel, or load it from numba's cache, on a tiny case (see compiled.py)."""
    simulate_dde_batch(QuarterCarParams(), DamperLaw(), [5.0], 0.01,
                       DdeOptions(protocol='paper', duration_s=0.4, measure_s=0.2))


#: Map dimension up to which the Jacobian is formed column by column and all its
#: eigenvalues computed; above it, Arnoldi iteration (ARPACK) on Jacobian-vector
#: products gives the largest multipliers, and GMRES the Newton steps.
DENSE_MAX = 600
#: Floquet verdict converged: |max |mu| at h - at h/2| <= FLOQUET_TOL max(1, |mu| at h/2).
FLOQUET_TOL = 1e-2
ORBIT_SOURCES = ('rest', 'passive', 'shooting', 'none')


@dataclass
class FloquetResult:
    """Floquet multipliers of the settled periodic responses (arrays over frequencies).

    multipliers: (n, n_keep) complex at the options' step h, largest modulus first;
    max_modulus < 1 means the periodic response is asymptotically stable.
    max_modulus_half_step: the same at h/2 (the orbit found again there); converged:
    the two agree within FLOQUET_TOL (a verdict that is not converged is not to be
    trusted). exponent_per_s = ln(max_modulus) / T is comparable with the averaged slow
    flow's largest real eigenvalue part (1/s). orbit_source: where the orbit came from
    ('rest' or 'passive' start settled, 'shooting' from the averaging prediction,
    'none'). start: the simulation from `initial` at h (its fate: periodic, diverged).
    NaN where no periodic orbit was found.
    """

    freqs_hz: np.ndarray
    law: DamperLaw
    multipliers: np.ndarray
    max_modulus: np.ndarray
    dimension: np.ndarray
    periodic: np.ndarray
    max_modulus_half_step: np.ndarray
    converged: np.ndarray
    orbit_source: np.ndarray
    step_s: np.ndarray
    start: DdeResult
    messages: list = field(default_factory=list)

    @property
    def exponent_per_s(self) -> np.ndarray:
        return np.log(self.max_modulus) * self.freqs_hz

    @property
    def stable(self) -> np.ndarray:
        return self.max_modulus < 1.0

    def as_columns(self) -> dict:
        cols = {'freq_hz': self.freqs_hz, 'max_modulus': self.max_modulus,
                'max_modulus_half_step': self.max_modulus_half_step,
                'converged': self.converged.astype(int),
                'exponent_per_s': self.exponent_per_s, 'stable': self.stable.astype(int),
                'periodic': self.periodic.astype(int), 'orbit_source': self.orbit_source,
                'dimension': self.dimension, 'step_s': self.step_s}
        for j in range(min(4, self.multipliers.shape[1])):
            cols[f'mu{j}_abs'] = np.abs(self.multipliers[:, j])
            cols[f'mu{j}_arg_rad'] = np.angle(self.multipliers[:, j])
        return cols


class _PeriodMap:
    """The period map of one discretized trajectory from grid index k, in scaled coordinates.

    y = z / scale (velocities by b w, their derivatives by b w^2, positions by b), so that
    one finite-difference step relative_eps fits every component; S^-1 J S has the
    Jacobian's eigenvalues.
    """

    def __init__(self, car, cfg, hx, hd, k, st, b, relative_eps):
        self.args = (car, cfg, hx, hd, k, st)
        w = cfg[5]
        L = hx.shape[0]
        extra = len(kernel.map_extra(hx.shape[1]))
        self.scale = np.concatenate([np.tile([w, w, w * w, w * w], L), [1.0, 1.0], np.full(extra, w)]) * b
        self.eps = relative_eps

    def images(self, zs):
        return kernel.period_map_images(*self.args, np.ascontiguousarray(zs))

    def dense_jacobian(self, z, image):
        steps = self.eps * self.scale
        cols = self.images(z[None, :] + np.diag(steps))
        return ((cols - image[None, :]) / self.scale[None, :]).T / self.eps

    def operator(self, z, image):
        from scipy.sparse.linalg import LinearOperator

        def matvec(v):
            v = np.asarray(v, dtype=float).ravel()
            size = np.max(np.abs(v))
            if size == 0.0:
                return np.zeros_like(v)
            img = self.images((z + (self.eps / size) * v * self.scale)[None, :])[0]
            return (img - image) / self.scale * (size / self.eps)

        return LinearOperator((z.size, z.size), matvec=matvec, dtype=float)


def _largest_eigenvalues(pmap, z, image, n_keep):
    """The n_keep largest-modulus eigenvalues of the period map's Jacobian at z."""
    n = z.size
    if n <= DENSE_MAX:
        ev = np.linalg.eigvals(pmap.dense_jacobian(z, image))
    else:
        from scipy.sparse.linalg import ArpackNoConvergence, eigs
        kk = min(n_keep, n - 2)
        v0 = np.random.default_rng(0).standard_normal(n)
        try:
            ev = eigs(pmap.operator(z, image), k=kk, which='LM', v0=v0, ncv=min(n, max(2 * kk + 1, 40)),
                      tol=1e-10, maxiter=200, return_eigenvectors=False)
        except ArpackNoConvergence:
            ev = np.linalg.eigvals(pmap.dense_jacobian(z, image))
    return ev[np.argsort(-np.abs(ev))]


def _newton_step(pmap, z, image, defect):
    """Scaled Newton correction dy of the fixed-point equation P(z) = z."""
    n = z.size
    if n <= DENSE_MAX:
        return np.linalg.solve(pmap.dense_jacobian(z, image) - np.eye(n), -defect)
    from scipy.sparse.linalg import LinearOperator, gmres
    op = pmap.operator(z, image)
    shifted = LinearOperator((n, n), matvec=lambda v: op.matvec(v) - v, dtype=float)
    dy, info = gmres(shifted, -defect, rtol=1e-8, atol=0.0, restart=50, maxiter=2)
    if info < 0:
        raise np.linalg.LinAlgError('gmres failed')
    return dy


def _section(car, cfg, hx, hd, k, st):
    """Move the trajectory to the grid point of the period farthest from the switching surfaces.

    At the section the mode and recorded sides must be those of every nearby state, or a
    finite-difference perturbation would start on the wrong side of a surface; the
    multipliers do not depend on where in the period the section lies.
    """
    margin = kernel.orbit_margins(car, cfg, hx, hd, k, st)
    shift = int(np.argmax(margin))
    if shift > 0 and margin[shift] > 0.0:
        X = hx[k % hx.shape[0]].copy()
        k = kernel.advance(car, cfg, X, hx, hd, k, st, shift)
    return k


def _floquet_at(params, law, freqs, b, base, n_keep, relative_eps, newton_iterations, initial, plan=None):
    """Multipliers at one discretization; see floquet_multipliers.

    plan: optional orbit source per frequency (a previous discretization's): only that
    start is tried ('shooting': none; 'none': the frequency is skipped).
    """
    from skyhook_analysis.numerics.averaging import solve_steady_state

    n = freqs.size
    starts = ['rest', 'passive'] if initial == 'rest' else ['passive']
    source = np.full(n, 'none', dtype=object)
    skip = np.zeros(n, dtype=bool) if plan is None else plan == 'none'
    finals = [None] * n
    first = None
    for start in starts:
        todo = np.flatnonzero((source == 'none') & ~skip & (True if plan is None else plan == start))
        if todo.size == 0:
            break
        opts = DdeOptions(**{**base.__dict__, 'protocol': 'steady', 'initial': start})
        run = simulate_dde_batch(params, law, freqs[todo], b, opts)
        if first is None:
            first = run
        cfg, hxs, hds, sts, ks, ring = run._final
        for j, i in enumerate(todo):
            if run.periodic[j]:
                source[i] = start
                finals[i] = (cfg[j], hxs[j, :ring[j]].copy(), hds[j, :ring[j]].copy(), sts[j].copy(), int(ks[j]))
    todo = np.flatnonzero((source == 'none') & ~skip)
    if todo.size:
        # Start the shooting from the averaged steady state (x = Re(Z exp(i w t))).
        avg = solve_steady_state(params, law, freqs[todo], b)
        z2 = avg.a2 * np.exp(1j * avg.theta2)
        zr = avg.ar * np.exp(1j * avg.thetar)
        w = 2.0 * math.pi * freqs[todo]
        phasors = np.stack([z2 - zr, 1j * w * (z2 - zr), z2, 1j * w * z2], axis=1)
        # One run per frequency, two of its periods long: a start run sized by the batch's
        # lowest frequency would make each shooting result depend on the rest of the batch.
        for j, i in enumerate(todo):
            short = DdeOptions(**{**base.__dict__, 'protocol': 'paper', 'initial': 'rest',
                                  'duration_s': 2.0 / freqs[i], 'measure_s': 0.5 / freqs[i]})
            run = simulate_dde_batch(params, law, freqs[i:i + 1], b, short, initial_phasors=phasors[j:j + 1])
            cfg, hxs, hds, sts, ks, ring = run._final
            finals[i] = (cfg[0], hxs[0, :ring[0]].copy(), hds[0, :ring[0]].copy(), sts[0].copy(), int(ks[0]))
    car = car_tuple(params)
    mult = np.full((n, n_keep), np.nan, dtype=complex)
    dims = np.zeros(n, dtype=int)
    found = np.zeros(n, dtype=bool)
    steps = np.zeros(n)
    messages = []
    for i in np.flatnonzero(~skip):
        cfg, hx, hd, st, k = finals[i]
        dims[i] = 4 * hx.shape[0] + 2 + len(kernel.map_extra(hx.shape[1]))
        steps[i] = cfg[4]
        k = _section(car, cfg, hx, hd, k, st)
        pmap = _PeriodMap(car, cfg, hx, hd, k, st, b, relative_eps)
        z = kernel.map_state(hx, hd, k)
        image = None
        sizes = []
        for it in range(newton_iterations + 1):
            image = pmap.images(z[None, :])[0]
            if not np.all(np.isfinite(image)):
                break
            defect = (image - z) / pmap.scale
            sizes.append(np.max(np.abs(defect)))
            if sizes[-1] < 1e-9:
                found[i] = True
                break
            if it == newton_iterations or (it >= 2 and sizes[-1] > sizes[-2] > sizes[-3]):
                # Out of iterations, or diverging twice in a row: no orbit near the start.
                break
            try:
                z = z + _newton_step(pmap, z, image, defect) * pmap.scale
            except np.linalg.LinAlgError:
                break
            kernel.set_law_map_state(cfg, hx, hd, k, st, z)
        if not found[i]:
            source[i] = 'none'
            messages.append(f'{freqs[i]:g} Hz: no periodic orbit found (simulation and '
                            f'shooting did not converge)')
            continue
        if source[i] == 'none':
            source[i] = 'shooting'
        ev = _largest_eigenvalues(pmap, z, image, n_keep)
        kk = min(n_keep, ev.size)
        mult[i, :kk] = ev[:kk]
    return mult, dims, found, source, steps, first, messages


def floquet_multipliers(params: QuarterCarParams, law: DamperLaw, freqs_hz,
                        road_amplitude_m: float = 0.01, options: DdeOptions | None = None,
                        n_keep: int = 6, relative_eps: float = 1e-6,
                        newton_iterations: int = 8, initial: str = 'passive',
                        half_step: bool = True) -> FloquetResult:
    """Floquet multipliers of the delayed system's periodic response, without averaging.

    The periodic orbit is a fixed point of the period map of the discretized system
    (state: the velocities and their derivatives at the grid points spanning one delay,
    and the current positions; the discrete state, free or sliding and on which side,
    is that of the orbit). It is found by simulation ('steady' protocol from `initial`;
    from 'rest', the passive start is tried next) and, where that does not settle (an
    unstable orbit, or a slowly settling one), by Newton's method on the period map
    (shooting) started from the averaging prediction. The map is taken from the grid
    point of the period farthest from the switching surfaces, so that no
    finite-difference perturbation starts on the wrong side of one; its Jacobian
    (finite differences) gives the multipliers. With half_step, the same again at h/2:
    max_modulus_half_step and converged. A compensated law's map also carries the lead's
    filter states; with the predictor it is the delay-free map of the shifted law.

    Args:
        params, law, freqs_hz, road_amplitude_m: as simulate_dde_batch.
        options: discretization (protocol and initial are overridden).
        n_keep: multipliers kept per frequency.
        relative_eps: finite-difference step relative to the state's scale.
        newton_iterations: most Newton steps on the period map per frequency.
        initial: 'passive' or 'rest': the start whose settled response is linearized.
        half_step: also compute the largest modulus at h/2 (the convergence check).
    Raises:
        ParameterError: as simulate_dde_batch, or a bad `initial`.
    """
    base = options or DdeOptions()
    if initial not in INITIAL_CONDITIONS:
        raise ParameterError('initial', initial, f"must be one of {', '.join(INITIAL_CONDITIONS)}")
    freqs = validate_frequencies(freqs_hz)
    b = validate_road_amplitude(road_amplitude_m)
    args = (n_keep, relative_eps, newton_iterations, initial)
    mult, dims, found, source, steps, first, messages = _floquet_at(params, law, freqs, b, base, *args)
    max_mod = np.abs(mult[:, 0])
    half = np.full(freqs.size, np.nan)
    if half_step:
        halved = DdeOptions(**{**base.__dict__, 'max_step_s': base.max_step_s / 2.0,
                               'min_steps_per_period': 2 * base.min_steps_per_period})
        mult2, _, _, _, _, _, msg2 = _floquet_at(params, law, freqs, b, halved, *args, plan=source)
        half = np.abs(mult2[:, 0])
        messages += [f'at h/2: {m}' for m in msg2]
    converged = np.abs(max_mod - half) <= FLOQUET_TOL * np.maximum(1.0, half)
    for i in np.flatnonzero(found & ~converged & np.isfinite(half)):
        messages.append(f'{freqs[i]:g} Hz: Floquet not converged in the step: max |mu| = '
                        f'{max_mod[i]:.4g} at h, {half[i]:.4g} at h/2')
    return FloquetResult(freqs_hz=freqs, law=law, multipliers=mult, max_modulus=max_mod,
                         dimension=dims, periodic=found, max_modulus_half_step=half,
                         converged=converged, orbit_source=source, step_s=steps, start=first,
                         messages=messages)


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
