"""First-order averaging of the on-off skyhook quarter car with a transport delay.

Derived from the equations of motion (quarter_car.accelerations, the one implementation),
not from the paper's printed formulas (eq. 4, 9, 10, 13 have misprints).

Nondimensional time t1 = w t (w the excitation, rad/s), ' = d/dt1. The coordinates are
x2 (body) and xr = x2 - x1 (suspension stroke); each obeys q'' + q = g_q with
g_q = q_tt / w^2 + q. With the paper's standard form q = a cos(t1 + theta),
q' = -a sin(t1 + theta), variation of constants gives a' = -g sin(t1 + theta) and
a theta' = -g cos(t1 + theta). We integrate in the equivalent Cartesian form
P = a cos(theta), Q = a sin(theta) (q = P cos t1 - Q sin t1), where the averaged
slow flow is

    P' = -<g sin t1>,   Q' = -<g cos t1>,   <.> = (1/2pi) integral over t1 in [0, 2pi],

with a, theta (P, Q) frozen over the period. Delayed values are q(t1 - w tau) with the
same frozen amplitudes. The switching function is piecewise constant over the period with
four switching instants (zeros of x2' and xr', current or delayed), known exactly from
the phases, so the period is split there and each smooth piece is integrated with
Gauss-Legendre quadrature (to rounding). The eigenvalues of the slow flow's Jacobian
do not depend on the choice of (a, theta) or (P, Q) coordinates (a != 0).

For a passive damper the steady state of this averaged system is the harmonic balance of
a linear system, i.e. the exact frequency response (test: 1e-9).

In phasor form (a velocity is Re(V e^(j t1))) a delay multiplies V by e^(-j w tau), so
each delay model applies the law to phasors made from the state's (`law_velocities`). The
controller's delay compensation enters the same way, in its continuous-time limit
(numerics.compensation): the phase lead multiplies the velocities the law sees by
L(j w); the state predictor subtracts its road error E from the state, undelayed.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np
from scipy import optimize

from skyhook_analysis.numerics.compensation import lead_response, predictor_error_phasor
from skyhook_analysis.numerics.models import DamperLaw, validate_frequencies, validate_road_amplitude
from skyhook_common.vehicle import QuarterCarParams
from skyhook_controller.compensation import CompensationConfig
from skyhook_plant.quarter_car import accelerations, passive_frequency_response

_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(12)
#: Residual (max abs of the averaged derivatives, relative to b) accepted as converged.
RESIDUAL_TOL = 1e-10


def _zero_phases(phasor) -> np.ndarray:
    """t1 in [0, 2pi) where Re(phasor e^(j t1)) is zero."""
    first = 0.5 * math.pi - np.angle(phasor)
    return np.mod(np.array([first, first + math.pi]), 2.0 * math.pi)


def _quadrature_nodes(breaks):
    """Nodes and weights on [0, 2pi] split at `breaks` (plus the quarter points)."""
    edges = np.unique(np.concatenate([[0.0, 2.0 * math.pi], np.arange(1, 4) * math.pi / 2,
                                      np.clip(breaks, 0.0, 2.0 * math.pi)]))
    lo, hi = edges[:-1], edges[1:]
    keep = hi - lo > 0.0
    lo, hi = lo[keep], hi[keep]
    half = 0.5 * (hi - lo)
    mid = 0.5 * (hi + lo)
    nodes = (mid[:, None] + half[:, None] * _GL_NODES[None, :])
    weights = half[:, None] * _GL_WEIGHTS[None, :]
    return nodes, weights, mid, half


def _state_at(y, t1, w):
    """(x1, v1, x2, v2) in SI at phase t1 of the frozen harmonic y = (P2, Q2, Pr, Qr)."""
    p2, q2, pr, qr = y
    c, s = np.cos(t1), np.sin(t1)
    x2 = p2 * c - q2 * s
    xr = pr * c - qr * s
    v2 = w * (-p2 * s - q2 * c)
    vr = w * (-pr * s - qr * c)
    return x2 - xr, v2 - vr, x2, v2


@functools.lru_cache(maxsize=256)
def _predictor_error(params, freq_hz, tau_s, road, road_amplitude_m):
    """Velocity phasors (E_v1, E_v2) of the ideal predictor's error (numerics.compensation)."""
    error = predictor_error_phasor(params, freq_hz, tau_s, road, road_amplitude_m)
    return complex(error[1]), complex(error[3])


def law_velocities(params: QuarterCarParams, law: DamperLaw, freq_hz: float, v2, vr,
                   road_amplitude_m: float = 1.0):
    """Phasors (switching x2', switching vr, the force's vr) of the law, from the state's (v2, vr).

    A velocity is Re(V e^(j w t)); a delay tau multiplies its phasor by e^(-j w tau), the
    phase lead by L(j w), and the ideal predictor subtracts its road error (the law then
    acts on the state less the error, undelayed). The passive damper's force is on vr.
    """
    if law.model == 'passive':
        return v2, vr, vr
    w = 2.0 * math.pi * freq_hz
    compensation = law.compensated
    if compensation is not None and compensation.kind == 'predictor':
        e1, e2 = _predictor_error(params, freq_hz, law.tau_s, compensation.road, road_amplitude_m)
        return v2 - e2, vr - (e2 - e1), vr - (e2 - e1)
    lead = (lead_response(law.tau_s, compensation.lead_pole_ratio, freq_hz)
            if compensation is not None else 1.0)
    seen = lead * np.exp(-1j * w * law.tau_s)
    if law.model == 'paper':
        return v2, vr, seen * vr
    if law.model == 'force':
        return seen * v2, seen * vr, seen * vr
    return seen * v2, seen * vr, vr


def averaged_rates(params: QuarterCarParams, law: DamperLaw, freq_hz: float, y,
                   road_amplitude_m: float = 1.0) -> np.ndarray:
    """Averaged slow flow d(P2, Q2, Pr, Qr)/dt1 at the frozen amplitudes y.

    Args:
        params: vehicle parameters.
        law: delay model and tau (or passive), with its compensation if any.
        freq_hz: excitation frequency, Hz.
        y: (P2, Q2, Pr, Qr), m: Cartesian amplitudes of x2 and xr.
        road_amplitude_m: road amplitude b, m.
    Returns:
        array of 4 rates, m per unit of nondimensional time.
    """
    w = 2.0 * math.pi * freq_hz
    y = np.asarray(y, dtype=float)
    switch2, switchr, force_vr = law_velocities(params, law, freq_hz, 1j * w * complex(y[0], y[1]),
                                                1j * w * complex(y[2], y[3]), road_amplitude_m)
    if law.model == 'passive':
        breaks = np.empty(0)
    else:
        breaks = np.concatenate([_zero_phases(switch2), _zero_phases(switchr)])
    nodes, weights, mid, _ = _quadrature_nodes(breaks)
    x1, v1, x2, v2 = _state_at(y, nodes, w)
    if law.model == 'passive':
        force = law.passive_coefficient(params) * (v2 - v1)
    else:
        # Coefficient per piece from the switching function at the piece's midpoint.
        rotation = np.exp(1j * mid)
        on = (switch2 * rotation).real * (switchr * rotation).real >= 0.0
        coeff = np.where(on, params.c_max, params.c_min)[:, None]
        force = coeff * (force_vr * np.exp(1j * nodes)).real
    x_in = road_amplitude_m * np.cos(nodes)
    v_in = -road_amplitude_m * w * np.sin(nodes)
    a1, a2 = accelerations(params, x1, v1, x2, v2, x_in, v_in, force)
    g2 = a2 / w**2 + x2
    gr = (a2 - a1) / w**2 + (x2 - x1)
    s, c = np.sin(nodes), np.cos(nodes)
    scale = 1.0 / (2.0 * math.pi)
    return -scale * np.array([np.sum(weights * g2 * s), np.sum(weights * g2 * c),
                              np.sum(weights * gr * s), np.sum(weights * gr * c)])


def slow_flow_jacobian(params, law, freq_hz, y, road_amplitude_m=1.0) -> np.ndarray:
    """4x4 Jacobian of averaged_rates at y by central differences (nondimensional time)."""
    y = np.asarray(y, dtype=float)
    scale = max(float(np.max(np.abs(y))), road_amplitude_m * 1e-6)
    step = 1e-6 * scale
    jac = np.empty((4, 4))
    for j in range(4):
        dy = np.zeros(4)
        dy[j] = step
        jac[:, j] = (averaged_rates(params, law, freq_hz, y + dy, road_amplitude_m)
                     - averaged_rates(params, law, freq_hz, y - dy, road_amplitude_m)) / (2 * step)
    return jac


def passive_guess(params, freq_hz, coeff_ns_per_m, road_amplitude_m=1.0) -> np.ndarray:
    """(P2, Q2, Pr, Qr) of the exact linear response with a passive damper coeff."""
    h1, h2 = passive_frequency_response(params, freq_hz, coeff_ns_per_m)
    hr = h2 - h1
    return road_amplitude_m * np.array([h2.real, h2.imag, hr.real, hr.imag])


@dataclass
class AveragingResult:
    """Steady states of the averaged equations along a frequency sweep.

    Arrays are over the frequencies (shape (n,)) unless noted. Amplitudes in m, phases in
    rad (x = a cos(w t + theta)), eigenvalues of the slow flow's Jacobian in 1/s
    (nondimensional-time eigenvalues times w), shape (n, 4).
    """

    freqs_hz: np.ndarray
    law: DamperLaw
    road_amplitude_m: float
    a2: np.ndarray
    theta2: np.ndarray
    ar: np.ndarray
    thetar: np.ndarray
    residual: np.ndarray
    converged: np.ndarray
    eigenvalues: np.ndarray
    messages: list = field(default_factory=list)

    @property
    def transmissibility(self) -> np.ndarray:
        """Body displacement transmissibility a2 / b."""
        return self.a2 / self.road_amplitude_m

    @property
    def max_real_eigenvalue(self) -> np.ndarray:
        """Largest real part of the Jacobian's eigenvalues, 1/s."""
        return np.max(self.eigenvalues.real, axis=1)

    @property
    def max_real_eigenvalue_nondim(self) -> np.ndarray:
        """Largest real part in the paper's nondimensional slow time t1 = w t."""
        return self.max_real_eigenvalue / (2.0 * math.pi * self.freqs_hz)

    @property
    def stable(self) -> np.ndarray:
        """True where every eigenvalue has a negative real part."""
        return self.max_real_eigenvalue < 0.0

    @property
    def all_converged(self) -> bool:
        return bool(np.all(self.converged))

    def as_columns(self) -> dict:
        """Flat columns for CSV output."""
        return {
            'freq_hz': self.freqs_hz, 'transmissibility': self.transmissibility,
            'a2_m': self.a2, 'theta2_rad': self.theta2, 'ar_m': self.ar, 'thetar_rad': self.thetar,
            'max_real_eig_per_s': self.max_real_eigenvalue,
            'max_real_eig_nondim': self.max_real_eigenvalue_nondim,
            'stable': self.stable.astype(int), 'residual': self.residual,
            'converged': self.converged.astype(int),
        }


def _solve_one(params, law, freq_hz, guesses, b):
    """Newton-type root of the averaged rates from the first guess that converges."""
    best = None
    for guess in guesses:
        sol = optimize.root(lambda y: averaged_rates(params, law, freq_hz, y, b) / b,
                            guess, method='hybr', options={'xtol': 1e-13})
        res = float(np.max(np.abs(averaged_rates(params, law, freq_hz, sol.x, b)))) / b
        if best is None or res < best[1]:
            best = (sol.x, res, sol.message)
        if res < RESIDUAL_TOL:
            break
    return best


def solve_steady_state(params: QuarterCarParams, law: DamperLaw, freqs_hz,
                       road_amplitude_m: float = 0.01, initial=None) -> AveragingResult:
    """Steady states of the averaged equations, continued along the frequency list.

    Each frequency starts from the previous solution (secant prediction from the two
    previous ones); the exact passive responses with c_max, c_min and their mean are
    fall-back guesses. The residual (max |averaged rate| / b) is checked.

    Args:
        params: vehicle parameters.
        law: delay model, tau, or passive damper.
        freqs_hz: excitation frequencies, Hz (non-empty, > 0), swept in the given order.
        road_amplitude_m: road amplitude b, m (> 0).
        initial: optional (P2, Q2, Pr, Qr) guess for the first frequency.
    Returns:
        AveragingResult with amplitudes, phases, residuals, eigenvalues.
    Raises:
        ParameterError: empty or non-positive frequencies, b <= 0.
    """
    freqs = validate_frequencies(freqs_hz)
    b = validate_road_amplitude(road_amplitude_m)
    n = freqs.size
    ys = np.zeros((n, 4))
    residual = np.zeros(n)
    eig = np.zeros((n, 4), dtype=complex)
    messages = []
    for i, f in enumerate(freqs):
        fallbacks = [passive_guess(params, f, c, b) for c in
                     (params.c_max, 0.5 * (params.c_min + params.c_max), params.c_min)]
        if law.model == 'passive':
            fallbacks.insert(0, passive_guess(params, f, law.passive_coefficient(params), b))
        guesses = []
        if i >= 2:
            df = (f - freqs[i - 1]) / (freqs[i - 1] - freqs[i - 2]) if freqs[i - 1] != freqs[i - 2] else 0.0
            guesses.append(ys[i - 1] + df * (ys[i - 1] - ys[i - 2]))
        if i >= 1:
            guesses.append(ys[i - 1])
        elif initial is not None:
            guesses.append(np.asarray(initial, dtype=float))
        y, res, msg = _solve_one(params, law, f, guesses + fallbacks, b)
        ys[i] = y
        residual[i] = res
        jac = slow_flow_jacobian(params, law, f, y, b)
        eig[i] = np.linalg.eigvals(jac) * (2.0 * math.pi * f)
        if res >= RESIDUAL_TOL:
            messages.append(f'{f:g} Hz: not converged (residual {res:.2e}): {msg}')
    a2 = np.hypot(ys[:, 0], ys[:, 1])
    ar = np.hypot(ys[:, 2], ys[:, 3])
    return AveragingResult(
        freqs_hz=freqs, law=law, road_amplitude_m=b,
        a2=a2, theta2=np.arctan2(ys[:, 1], ys[:, 0]),
        ar=ar, thetar=np.arctan2(ys[:, 3], ys[:, 2]),
        residual=residual, converged=residual < RESIDUAL_TOL, eigenvalues=eig, messages=messages)


def sweep_tau(params: QuarterCarParams, model: str, freq_hz: float, taus_s,
              road_amplitude_m: float = 0.01, compensation: CompensationConfig | None = None) -> AveragingResult:
    """Steady states at one frequency continued along a list of delays.

    Returns an AveragingResult whose arrays run over taus_s (freqs_hz repeats freq_hz);
    its `law` is the law at taus_s[0]. Use `taus_s` beside it for the axis. A
    compensation is tuned to each tau, as the controller tunes it.
    """
    taus = np.asarray(taus_s, dtype=float)
    b = validate_road_amplitude(road_amplitude_m)
    f = float(validate_frequencies([freq_hz])[0])
    ys = np.zeros((taus.size, 4))
    residual = np.zeros(taus.size)
    eig = np.zeros((taus.size, 4), dtype=complex)
    messages = []
    for i, tau in enumerate(taus):
        law = DamperLaw(model=model, tau_s=float(tau), compensation=compensation)
        guesses = [ys[i - 1]] if i else []
        guesses += [passive_guess(params, f, c, b) for c in
                    (params.c_max, 0.5 * (params.c_min + params.c_max), params.c_min)]
        y, res, msg = _solve_one(params, law, f, guesses, b)
        ys[i], residual[i] = y, res
        eig[i] = np.linalg.eigvals(slow_flow_jacobian(params, law, f, y, b)) * (2 * math.pi * f)
        if res >= RESIDUAL_TOL:
            messages.append(f'tau {tau:g} s: not converged (residual {res:.2e}): {msg}')
    return AveragingResult(
        freqs_hz=np.full(taus.size, f), law=DamperLaw(model=model, tau_s=float(taus[0]), compensation=compensation),
        road_amplitude_m=b, a2=np.hypot(ys[:, 0], ys[:, 1]), theta2=np.arctan2(ys[:, 1], ys[:, 0]),
        ar=np.hypot(ys[:, 2], ys[:, 3]), thetar=np.arctan2(ys[:, 3], ys[:, 2]),
        residual=residual, converged=residual < RESIDUAL_TOL, eigenvalues=eig, messages=messages)


def predict_transmissibility(params: QuarterCarParams, delay_model: str, tau_s: float, freqs_hz,
                             road_amplitude_m: float = 0.01, passive_zeta: float | None = None,
                             compensation: CompensationConfig | None = None) -> AveragingResult:
    """Averaging prediction of the body transmissibility for what the rig runs.

    The call the live analysis node makes: amplitudes, phases, stability (eigenvalues of
    the slow flow) and residuals for each frequency.

    Args:
        params: vehicle parameters.
        delay_model: 'paper', 'force', 'coefficient' or 'passive'.
        tau_s: transport delay, s (>= 0).
        freqs_hz: excitation frequencies, Hz (non-empty, > 0).
        road_amplitude_m: road amplitude b, m (> 0); the transmissibility does not
            depend on it.
        passive_zeta: damping ratio of a passive damper (delay_model 'passive').
        compensation: the controller's delay compensation (None: none).
    Raises:
        ParameterError: invalid model, tau, frequencies or amplitude, or a compensation
            the averaging does not model with this delay model.
    """
    law = DamperLaw(model=delay_model, tau_s=tau_s, passive_zeta=passive_zeta, compensation=compensation)
    return solve_steady_state(params, law, freqs_hz, road_amplitude_m)
