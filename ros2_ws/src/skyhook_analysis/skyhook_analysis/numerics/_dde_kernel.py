"""Compiled core of the offline delayed-system numerics (used by dde.py only).

The equations are quarter_car.accelerations itself, compiled by numba: there is no
second copy of the model. One trajectory per frequency, frequencies in parallel.

Discretization (per frequency): h = T / M (M steps per excitation period, so the period
map and the harmonic analysis fall on the grid), classic RK4, delayed velocities by cubic
Hermite interpolation of the stored solution (values and derivatives at grid points:
fourth order, like RK4; exact at grid points when tau is a whole number of steps).

Discontinuities of the on-off law are not stepped over:
- switching on the delayed state (models force, coefficient): the switching instants are
  zeros of the stored history's interpolant, located before the step; the step is split
  there, so each sub-step integrates a smooth right-hand side;
- switching on the current state (model paper, and every model at tau = 0): a trial step
  detects a sign change of x2' or x2' - x1'; the crossing is located on the step's cubic
  Hermite interpolant and the step redone in two parts. At the crossing, if the vector
  fields on both sides point into the surface (Filippov sliding, e.g. the undelayed law
  above ~10 Hz), the motion slides: the damper force is the equivalent force that keeps
  the surface velocity at zero, clipped to the two forces the damper can give; sliding
  ends when the equivalent force leaves that interval.

Compensation (cfg[COMP], see dde.py): with the predictor the law's variables are the
velocities less the road error's harmonic (_shift), with no delay, so the current-state
path runs on moving surfaces; with the phase lead the filter states are integrated with
the car (_rk4_lead) and, for force and coefficient, the delayed law reads the history of
the led velocities (buffer width LED_WIDTH). Plain laws run the code paths they ran
before, with zero offsets (bit for bit the same results).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from skyhook_plant import quarter_car

_acc = nb.njit(cache=True)(quarter_car.accelerations)

#: The step's functions are compiled without the runtime's reference counting of arrays
#: (numba's `_nrt` flag): they allocate nothing and keep no array past their return (the
#: callers own every array), and the atomic count updates on their array arguments, at
#: each call and each inlined helper, took about half of a step's time.
_step_jit = nb.njit(cache=True, _nrt=False)

PAPER, FORCE, COEFFICIENT, PASSIVE = 0, 1, 2, 3
FREE, SLIDE_BODY, SLIDE_STROKE = 0, 1, 2
#: Layout of a trajectory's bookkeeping array st: [mode, side of x2', side of x2' - x1',
#: sliding entries, largest x2 at a located x2' = 0 crossing, head, tail, look-back
#: start, then a ring of past switching instants (in steps) from EVENTS on; its length
#: is EVENTS + EVENT_FIELDS * EVENT_RING.
HEAD, TAIL, LOOK, EVENTS = 5, 6, 7, 8
#: cfg row: [model code, c_min, c_max, tau / h, h, w, b, M, passive c, L, compensation
#: code, the predictor's velocity errors (Re, Im of E_v1, E_v2), lead pole ratio g,
#: lead time constant g tau (s), then cos and sin of the excitation phase at the
#: 2 M + 1 half-step points of a period].
COMP, SHIFT, LEAD_G, LEAD_T = 10, 11, 15, 16
TABLE = 17
#: Compensation codes (cfg[COMP]).
NO_COMP, PREDICT, LEAD = 0, 1, 2
#: Columns of the state and history buffers (hx values, hd derivatives): x1, x1', x2,
#: x2' (PLAIN_WIDTH); with the phase lead also the lead's filter states z1, z2 (Z1, Z2;
#: model paper: one, on the delayed relative velocity, in Z1) and, where the law sees
#: led velocities (models force and coefficient: LED_WIDTH), the led velocities
#: L[x1'], L[x2'] (V1L, V2L), whose history the delayed law reads instead of x1', x2'.
PLAIN_WIDTH, LEAD_WIDTH, LED_WIDTH = 4, 6, 8
Z1, Z2, V1L, V2L = 4, 5, 6, 7
#: Each past switching instant: (time in steps, v1, v2, a1 before, a2 before, a1 after,
#: a2 after): the history's velocity has a kink there, which interpolation must respect.
EVENT_FIELDS = 7
#: Switching instants kept (a compile-time constant: the ring index is a cheap modulo).
EVENT_RING = 256


@nb.njit(cache=True, inline='always')
def _hermite(y0, d0, y1, d1, s, h):
    s2 = s * s
    s3 = s2 * s
    return ((2 * s3 - 3 * s2 + 1) * y0 + (s3 - 2 * s2 + s) * h * d0
            + (-2 * s3 + 3 * s2) * y1 + (s3 - s2) * h * d1)


@nb.njit(cache=True)
def _hermite_max(y0, d0, y1, d1, h):
    """Largest value of the cubic Hermite interpolant on [0, 1] (a maximum inside)."""
    qa = 6.0 * (y0 - y1) + 3.0 * h * (d0 + d1)
    qb = -6.0 * (y0 - y1) - 4.0 * h * d0 - 2.0 * h * d1
    qc = h * d0
    best = max(y0, y1)
    if qa == 0.0:
        roots = (-qc / qb if qb != 0.0 else -1.0, -1.0)
    else:
        disc = qb * qb - 4.0 * qa * qc
        if disc < 0.0:
            return best
        sq = math.sqrt(disc)
        q = -0.5 * (qb + math.copysign(sq, qb))
        roots = (q / qa, qc / q if q != 0.0 else -1.0)
    for r in roots:
        if 0.0 < r < 1.0:
            best = max(best, _hermite(y0, d0, y1, d1, r, h))
    return best


@nb.njit(cache=True, inline='always')
def _delayed_vel(hx, hd, st, k, theta, tau_steps, h):
    """(v1, v2) at time (k + theta) h - tau from the ring buffers.

    Cubic Hermite between grid points, or between a grid point and a recorded switching
    instant inside the interval (where the velocity has a kink), so the interpolation
    keeps its fourth order across switchings.
    """
    L = hx.shape[0]
    c1, c2 = (V1L, V2L) if hx.shape[1] == LED_WIDTH else (1, 3)
    u = k + theta - tau_steps
    j = int(math.floor(u))
    a = j % L
    c = a + 1 if a + 1 < L else 0
    t0, v10, v20, a10, a20 = float(j), hx[a, c1], hx[a, c2], hd[a, c1], hd[a, c2]
    t1, v11, v21, a11, a21 = float(j + 1), hx[c, c1], hx[c, c2], hd[c, c1], hd[c, c2]
    ring = EVENT_RING
    p = int(st[LOOK])
    tail = int(st[TAIL])
    if tail - p > ring:
        p = tail - ring
    while p < tail:
        base = EVENTS + EVENT_FIELDS * (p % ring)
        te = st[base]
        if te >= t1:
            break
        if te > t0:
            if te <= u:
                t0, v10, v20, a10, a20 = te, st[base + 1], st[base + 2], st[base + 5], st[base + 6]
            else:
                t1, v11, v21, a11, a21 = te, st[base + 1], st[base + 2], st[base + 3], st[base + 4]
                break
        p += 1
    span = t1 - t0
    s = (u - t0) / span if span > 0.0 else 0.0
    hs = span * h
    v1 = _hermite(v10, a10, v11, a11, s, hs)
    v2 = _hermite(v20, a20, v21, a21, s, hs)
    return v1, v2


@_step_jit
def _record_event(car, cfg, X, hx, hd, st, k, kk, theta, coeff, mode, d_left, tmp):
    """Log a switching instant with the one-sided derivatives (for later interpolation)."""
    if cfg[3] <= 0.0:
        return
    ring = EVENT_RING
    _rhs(car, cfg, X, hx, hd, st, k, kk, theta, coeff, mode, tmp)
    c1, c2 = (V1L, V2L) if hx.shape[1] == LED_WIDTH else (1, 3)
    tail = int(st[TAIL])
    base = EVENTS + EVENT_FIELDS * (tail % ring)
    st[base] = k + theta
    st[base + 1] = X[c1]
    st[base + 2] = X[c2]
    st[base + 3] = d_left[c1]
    st[base + 4] = d_left[c2]
    st[base + 5] = tmp[c1]
    st[base + 6] = tmp[c2]
    st[TAIL] = tail + 1


@nb.njit(cache=True, inline='always')
def _road(cfg, kk, theta):
    """Road (x_in, v_in) at step kk + theta of the period; tabulated at whole and half steps."""
    b, w, M = cfg[6], cfg[5], int(cfg[7])
    t2 = 2.0 * theta
    if t2 == 0.0 or t2 == 1.0 or t2 == 2.0:
        idx = 2 * kk + int(t2)
        return b * cfg[TABLE + idx], -b * w * cfg[TABLE + 2 * M + 1 + idx]
    phase = 2.0 * math.pi * (kk + theta) / M
    return b * math.cos(phase), -b * w * math.sin(phase)


@nb.njit(cache=True, inline='always')
def _shift(cfg, kk, theta):
    """The predictor's error on the law's switching variables at step kk + theta of the period.

    (e_b, e_s, e_b', e_s'): e_b = e_v2 and e_s = e_v2 - e_v1 of e(t) = Re(E e^(j w t)),
    so the law sees x2' - e_b and x2' - x1' - e_s; all zero without the predictor.
    """
    if cfg[COMP] != PREDICT:
        return 0.0, 0.0, 0.0, 0.0
    w, M = cfg[5], int(cfg[7])
    t2 = 2.0 * theta
    if t2 == 0.0 or t2 == 1.0 or t2 == 2.0:
        idx = 2 * kk + int(t2)
        c, s = cfg[TABLE + idx], cfg[TABLE + 2 * M + 1 + idx]
    else:
        phase = 2.0 * math.pi * (kk + theta) / M
        c, s = math.cos(phase), math.sin(phase)
    r1, i1, r2, i2 = cfg[SHIFT], cfg[SHIFT + 1], cfg[SHIFT + 2], cfg[SHIFT + 3]
    e2 = r2 * c - i2 * s
    d2 = -w * (r2 * s + i2 * c)
    return e2, e2 - (r1 * c - i1 * s), d2, d2 + w * (r1 * s + i1 * c)


@nb.njit(cache=True, inline='always')
def _sliding_force(car, x1, v1, x2, v2, xin, vin, fa, fb, mode, rate_b, rate_s):
    """Equivalent force holding the sliding surface's velocity, clipped to [fa, fb].

    rate_b, rate_s: the rate the surface's variable must keep (the predictor's error
    rates e_b', e_s'; 0 without it).
    """
    a1z, a2z = _acc(car, x1, v1, x2, v2, xin, vin, 0.0)
    a1u, a2u = _acc(car, x1, v1, x2, v2, xin, vin, 1.0)
    if mode == SLIDE_BODY:
        g0, g1 = a2z - rate_b, a2u - a2z
    else:
        g0, g1 = a2z - a1z - rate_s, (a2u - a1u) - (a2z - a1z)
    feq = -g0 / g1
    lo, hi = min(fa, fb), max(fa, fb)
    return min(max(feq, lo), hi), feq


@nb.njit(cache=True, inline='always')
def _inputs(cfg, hx, hd, st, k, kk, theta):
    """Road (x_in, v_in), delayed relative velocity and sliding rates at time (k + theta) h.

    The parts of the right-hand side that depend on the time only: RK4 stages at one
    time share them. Without a delay, vrd is the offset of the relative velocity the law
    sees (-e_s with the predictor, else 0) and rate_b, rate_s the sliding rates (_shift).
    """
    xin, vin = _road(cfg, kk, theta)
    vrd = 0.0
    rate_b = 0.0
    rate_s = 0.0
    if int(cfg[0]) != PASSIVE and cfg[3] > 0.0:
        v1d, v2d = _delayed_vel(hx, hd, st, k, theta, cfg[3], cfg[4])
        vrd = v2d - v1d
    elif cfg[COMP] == PREDICT:
        _, e_s, rate_b, rate_s = _shift(cfg, kk, theta)
        vrd = -e_s
    return xin, vin, vrd, rate_b, rate_s


@nb.njit(cache=True, inline='always')
def _deriv(car, cfg, x1, v1, x2, v2, xin, vin, vrd, rate_b, rate_s, coeff, mode):
    """Derivative of (x1, v1, x2, v2) given the time's inputs (see _inputs)."""
    code, cmin, cmax, tau_steps = int(cfg[0]), cfg[1], cfg[2], cfg[3]
    vr = v2 - v1
    if code == PASSIVE:
        force = coeff * vr
    else:
        if not tau_steps > 0.0:
            vrd = vr + vrd
        if mode == FREE:
            force = coeff * (vr if code == COEFFICIENT else vrd)
        else:
            force, _ = _sliding_force(car, x1, v1, x2, v2, xin, vin, cmax * vrd, cmin * vrd, mode,
                                      rate_b, rate_s)
    a1, a2 = _acc(car, x1, v1, x2, v2, xin, vin, force)
    return v1, a1, v2, a2


@nb.njit(cache=True, inline='always')
def _lead(cfg, u, v1, v2, z1, z2):
    """The phase lead at one stage: (relative velocity for the law, z1', z2').

    L(s) = 1/g + (1 - 1/g) / (1 + g tau s): output u / g + (1 - 1/g) z with
    z' = (u - z) / (g tau). Model paper: u is the delayed relative velocity (filter z1,
    its output the law's); otherwise the filters z1, z2 take x1', x2' and the law's
    input (from the led history) passes unchanged.
    """
    g, T = cfg[LEAD_G], cfg[LEAD_T]
    if int(cfg[0]) == PAPER:
        return u / g + (1.0 - 1.0 / g) * z1, (u - z1) / T, 0.0
    return u, (v1 - z1) / T, (v2 - z2) / T


@nb.njit(cache=True, inline='always')
def _led_columns(cfg, X, d):
    """Fill the led velocities and their derivatives (V1L, V2L) from the state and filters."""
    g = cfg[LEAD_G]
    a, c = 1.0 / g, 1.0 - 1.0 / g
    X[V1L] = a * X[1] + c * X[Z1]
    X[V2L] = a * X[3] + c * X[Z2]
    d[V1L] = a * d[1] + c * d[Z1]
    d[V2L] = a * d[3] + c * d[Z2]


@nb.njit(cache=True, inline='always')
def _rhs(car, cfg, X, hx, hd, st, k, kk, theta, coeff, mode, out):
    """Derivative of X = (x1, v1, x2, v2[, filters, led velocities]) at time (k + theta) h, into out."""
    xin, vin, vrd, rb, rs = _inputs(cfg, hx, hd, st, k, kk, theta)
    if cfg[COMP] == LEAD:
        vrd, out[Z1], out[Z2] = _lead(cfg, vrd, X[1], X[3], X[Z1], X[Z2])
    out[0], out[1], out[2], out[3] = _deriv(car, cfg, X[0], X[1], X[2], X[3], xin, vin, vrd, rb, rs,
                                            coeff, mode)
    if X.size == LED_WIDTH:
        _led_columns(cfg, X, out)


@_step_jit
def _rk4(car, cfg, X, hx, hd, st, k, kk, th0, th1, coeff, mode, d0, d1, have_d0):
    """RK4 from step fraction th0 to th1 in place on X; d0, d1 get the end derivatives.

    have_d0: d0 already holds the derivative at th0 (the previous sub-step's end
    derivative, same state, time and damper: first same as last), so it is not evaluated
    again. The time's inputs are evaluated once per stage time: k2 and k3 share the
    midpoint's, k4 and the end derivative th1's.
    """
    if cfg[COMP] == LEAD:
        _rk4_lead(car, cfg, X, hx, hd, st, k, kk, th0, th1, coeff, mode, d0, d1)
        return
    h = cfg[4]
    dt = (th1 - th0) * h
    x1, v1, x2, v2 = X[0], X[1], X[2], X[3]
    if have_d0:
        p1, p2, p3, p4 = d0[0], d0[1], d0[2], d0[3]
    else:
        xin, vin, vrd, rb, rs = _inputs(cfg, hx, hd, st, k, kk, th0)
        p1, p2, p3, p4 = _deriv(car, cfg, x1, v1, x2, v2, xin, vin, vrd, rb, rs, coeff, mode)
        d0[0], d0[1], d0[2], d0[3] = p1, p2, p3, p4
    if dt <= 0.0:
        for i in range(4):
            d1[i] = d0[i]
        return
    thm = 0.5 * (th0 + th1)
    xin, vin, vrd, rb, rs = _inputs(cfg, hx, hd, st, k, kk, thm)
    q1, q2, q3, q4 = _deriv(car, cfg, x1 + 0.5 * dt * p1, v1 + 0.5 * dt * p2,
                            x2 + 0.5 * dt * p3, v2 + 0.5 * dt * p4, xin, vin, vrd, rb, rs, coeff, mode)
    r1, r2, r3, r4 = _deriv(car, cfg, x1 + 0.5 * dt * q1, v1 + 0.5 * dt * q2,
                            x2 + 0.5 * dt * q3, v2 + 0.5 * dt * q4, xin, vin, vrd, rb, rs, coeff, mode)
    xin, vin, vrd, rb, rs = _inputs(cfg, hx, hd, st, k, kk, th1)
    s1, s2, s3, s4 = _deriv(car, cfg, x1 + dt * r1, v1 + dt * r2, x2 + dt * r3, v2 + dt * r4,
                            xin, vin, vrd, rb, rs, coeff, mode)
    x1 = x1 + dt / 6.0 * (p1 + 2.0 * (q1 + r1) + s1)
    v1 = v1 + dt / 6.0 * (p2 + 2.0 * (q2 + r2) + s2)
    x2 = x2 + dt / 6.0 * (p3 + 2.0 * (q3 + r3) + s3)
    v2 = v2 + dt / 6.0 * (p4 + 2.0 * (q4 + r4) + s4)
    X[0], X[1], X[2], X[3] = x1, v1, x2, v2
    d1[0], d1[1], d1[2], d1[3] = _deriv(car, cfg, x1, v1, x2, v2, xin, vin, vrd, rb, rs, coeff, mode)


@_step_jit
def _rk4_lead(car, cfg, X, hx, hd, st, k, kk, th0, th1, coeff, mode, d0, d1):
    """_rk4 with the phase lead's filter states integrated alongside (every stage fresh)."""
    h = cfg[4]
    dt = (th1 - th0) * h
    x1, v1, x2, v2, z1, z2 = X[0], X[1], X[2], X[3], X[Z1], X[Z2]
    xin, vin, u, rb, rs = _inputs(cfg, hx, hd, st, k, kk, th0)
    vrd, pz1, pz2 = _lead(cfg, u, v1, v2, z1, z2)
    p1, p2, p3, p4 = _deriv(car, cfg, x1, v1, x2, v2, xin, vin, vrd, rb, rs, coeff, mode)
    d0[0], d0[1], d0[2], d0[3], d0[Z1], d0[Z2] = p1, p2, p3, p4, pz1, pz2
    if dt > 0.0:
        thm = 0.5 * (th0 + th1)
        xin, vin, u, rb, rs = _inputs(cfg, hx, hd, st, k, kk, thm)
        a1, a2, a3, a4 = x1 + 0.5 * dt * p1, v1 + 0.5 * dt * p2, x2 + 0.5 * dt * p3, v2 + 0.5 * dt * p4
        vrd, qz1, qz2 = _lead(cfg, u, a2, a4, z1 + 0.5 * dt * pz1, z2 + 0.5 * dt * pz2)
        q1, q2, q3, q4 = _deriv(car, cfg, a1, a2, a3, a4, xin, vin, vrd, rb, rs, coeff, mode)
        a1, a2, a3, a4 = x1 + 0.5 * dt * q1, v1 + 0.5 * dt * q2, x2 + 0.5 * dt * q3, v2 + 0.5 * dt * q4
        vrd, rz1, rz2 = _lead(cfg, u, a2, a4, z1 + 0.5 * dt * qz1, z2 + 0.5 * dt * qz2)
        r1, r2, r3, r4 = _deriv(car, cfg, a1, a2, a3, a4, xin, vin, vrd, rb, rs, coeff, mode)
        xin, vin, u, rb, rs = _inputs(cfg, hx, hd, st, k, kk, th1)
        a1, a2, a3, a4 = x1 + dt * r1, v1 + dt * r2, x2 + dt * r3, v2 + dt * r4
        vrd, sz1, sz2 = _lead(cfg, u, a2, a4, z1 + dt * rz1, z2 + dt * rz2)
        s1, s2, s3, s4 = _deriv(car, cfg, a1, a2, a3, a4, xin, vin, vrd, rb, rs, coeff, mode)
        x1 = x1 + dt / 6.0 * (p1 + 2.0 * (q1 + r1) + s1)
        v1 = v1 + dt / 6.0 * (p2 + 2.0 * (q2 + r2) + s2)
        x2 = x2 + dt / 6.0 * (p3 + 2.0 * (q3 + r3) + s3)
        v2 = v2 + dt / 6.0 * (p4 + 2.0 * (q4 + r4) + s4)
        z1 = z1 + dt / 6.0 * (pz1 + 2.0 * (qz1 + rz1) + sz1)
        z2 = z2 + dt / 6.0 * (pz2 + 2.0 * (qz2 + rz2) + sz2)
        X[0], X[1], X[2], X[3], X[Z1], X[Z2] = x1, v1, x2, v2, z1, z2
    vrd, ez1, ez2 = _lead(cfg, u, v1, v2, z1, z2)
    d1[0], d1[1], d1[2], d1[3] = _deriv(car, cfg, x1, v1, x2, v2, xin, vin, vrd, rb, rs, coeff, mode)
    d1[Z1], d1[Z2] = ez1, ez2
    if X.size == LED_WIDTH:
        _led_columns(cfg, X, d1)


@nb.njit(cache=True)
def _sign(x):
    return 1.0 if x >= 0.0 else -1.0


@_step_jit
def _delayed_switch_value(hx, hd, st, k, theta, tau_steps, h, which):
    v1, v2 = _delayed_vel(hx, hd, st, k, theta, tau_steps, h)
    return v2 if which == 0 else v2 - v1


@_step_jit
def _root_delayed(hx, hd, st, k, lo, hi, flo, fhi, tau_steps, h, which):
    """Zero of the delayed switching variable in (lo, hi) (Illinois regula falsi)."""
    side = 0
    best, fbest = (lo, flo) if abs(flo) <= abs(fhi) else (hi, fhi)
    for _ in range(60):
        if fhi == flo:
            break
        x = (lo * fhi - hi * flo) / (fhi - flo)
        if not (lo < x < hi):
            x = 0.5 * (lo + hi)
        fx = _delayed_switch_value(hx, hd, st, k, x, tau_steps, h, which)
        if (fx >= 0.0) == (flo >= 0.0):
            lo, flo = x, fx
            if side == -1:
                fhi *= 0.5
            side = -1
        else:
            hi, fhi = x, fx
            if side == 1:
                flo *= 0.5
            side = 1
        if abs(fx) < abs(fbest):
            best, fbest = x, fx
        if hi - lo < 1e-13 or fx == 0.0:
            break
    return best


@nb.njit(cache=True)
def _root_hermite(y0, d0, y1, d1, hs):
    """Zero in (0, 1) of the cubic Hermite interpolant (Illinois regula falsi)."""
    lo, hi, flo, fhi = 0.0, 1.0, y0, y1
    side = 0
    best, fbest = (lo, flo) if abs(flo) <= abs(fhi) else (hi, fhi)
    for _ in range(60):
        if fhi == flo:
            break
        x = (lo * fhi - hi * flo) / (fhi - flo)
        if not (lo < x < hi):
            x = 0.5 * (lo + hi)
        fx = _hermite(y0, d0, y1, d1, x, hs)
        if (fx >= 0.0) == (flo >= 0.0):
            lo, flo = x, fx
            if side == -1:
                fhi *= 0.5
            side = -1
        else:
            hi, fhi = x, fx
            if side == 1:
                flo *= 0.5
            side = 1
        if abs(fx) < abs(fbest):
            best, fbest = x, fx
        if hi - lo < 1e-13 or fx == 0.0:
            break
    return best


@nb.njit(cache=True, inline='always')
def _take_d1(d1_coeff, coeff, d0, d1):
    """Whether d1 (end of the last sub-step) is the next sub-step's first stage; copies it to d0."""
    if d1_coeff != coeff:
        return False
    for i in range(4):
        d0[i] = d1[i]
    return True


@_step_jit
def step(car, cfg, X, hx, hd, k, kk, st, d0, d1, work, X0, d1_coeff):
    """Advance X over one step [k h, (k+1) h]; st: see EVENTS above.

    Stores nothing; the caller writes X and d1 (derivative at the new grid point) into
    the ring buffers. d1_coeff: the damper coefficient d1 was evaluated with at X, the
    end of the previous step, or NaN if it must not be reused (X changed since, or
    sliding); the first RK4 stage reuses d1 when the coefficient is the same. work: (5, 8)
    scratch. Returns (number of switching events in the step, the same for this step's end).
    """
    code, cmin, cmax, tau_steps, h = int(cfg[0]), cfg[1], cfg[2], cfg[3], cfg[4]
    events = 0
    tmp = work[2]
    # Non-literal mode and flags: numba then compiles _rk4 and _record_event once for all
    # the calls below, not once per distinct constant argument (a first compile 15 s shorter).
    free = np.int64(FREE)
    yes, no = np.bool_(True), np.bool_(False)
    if kk == 0:
        # The road table's last point (2 pi) is not bit-equal to its first (0).
        d1_coeff = np.nan
    ring = EVENT_RING
    look = int(st[LOOK])
    tail = int(st[TAIL])
    while look < tail and st[EVENTS + EVENT_FIELDS * (look % ring)] <= k - tau_steps - 2.0:
        look += 1
    st[LOOK] = look
    if code == PASSIVE:
        reuse = _take_d1(d1_coeff, cfg[8], d0, d1)
        _rk4(car, cfg, X, hx, hd, st, k, kk, 0.0, 1.0, cfg[8], free, d0, d1, reuse)
        return 0, cfg[8]
    if tau_steps > 0.0 and code != PAPER:
        # Switching on the delayed state: locate the instants in the stored history.
        bounds = work[0]
        nb_ = 0
        bounds[nb_] = 0.0
        nb_ += 1
        probes = work[1]
        probes[0] = 0.0
        n_probe = 1
        u_grid = math.floor(k + 1.0 - tau_steps)
        th_grid = u_grid - (k - tau_steps)
        if 0.0 < th_grid < 1.0:
            probes[n_probe] = th_grid
            n_probe += 1
        probes[n_probe] = 1.0
        n_probe += 1
        # Both switching variables at every probe, from one interpolation per probe.
        body = work[3]
        stroke = work[4]
        for q in range(n_probe):
            v1d, v2d = _delayed_vel(hx, hd, st, k, probes[q], tau_steps, h)
            body[q] = v2d
            stroke[q] = v2d - v1d
        for which in range(2):
            vals = body if which == 0 else stroke
            for q in range(n_probe - 1):
                fa = vals[q]
                fb = vals[q + 1]
                if (fa >= 0.0) != (fb >= 0.0):
                    bounds[nb_] = _root_delayed(hx, hd, st, k, probes[q], probes[q + 1], fa, fb,
                                                tau_steps, h, which)
                    nb_ += 1
        bounds[nb_] = 1.0
        nb_ += 1
        bs = bounds
        for q in range(1, nb_):
            v = bs[q]
            r = q - 1
            while r >= 0 and bs[r] > v:
                bs[r + 1] = bs[r]
                r -= 1
            bs[r + 1] = v
        prev = -1.0
        for q in range(nb_ - 1):
            mid = 0.5 * (bs[q] + bs[q + 1])
            v1d, v2d = _delayed_vel(hx, hd, st, k, mid, tau_steps, h)
            coeff = cmax if v2d * (v2d - v1d) >= 0.0 else cmin
            if q > 0 and coeff != prev:
                _record_event(car, cfg, X, hx, hd, st, k, kk, bs[q], coeff, free, d1, tmp)
            prev = coeff
            reuse = _take_d1(d1_coeff, coeff, d0, d1)
            _rk4(car, cfg, X, hx, hd, st, k, kk, bs[q], bs[q + 1], coeff, free, d0, d1, reuse)
            d1_coeff = coeff
        return nb_ - 2, d1_coeff
    # Switching on the current state, with Filippov sliding. With a delay (model paper)
    # the delayed relative velocity has kinks tau after every past switching instant:
    # the step is also split there (the instants are logged in st[EVENTS:]).
    # With the predictor (no delay left) the law's variables are x2' - e_b and
    # x2' - x1' - e_s (_shift): the surfaces move with the road's harmonic.
    track = tau_steps > 0.0
    pred = cfg[COMP] == PREDICT
    lead = cfg[COMP] == LEAD
    theta = 0.0
    while theta < 1.0:
        th_end = 1.0
        if track:
            head = int(st[HEAD])
            tail = int(st[TAIL])
            if tail - head > ring:
                head = tail - ring
            while head < tail and st[EVENTS + EVENT_FIELDS * (head % ring)] + tau_steps <= k + theta + 1e-12:
                head += 1
            st[HEAD] = head
            if head < tail:
                kink = st[EVENTS + EVENT_FIELDS * (head % ring)] + tau_steps - k
                if kink < 1.0:
                    th_end = kink
        mode = int(st[0])
        if mode == FREE:
            coeff = cmax if st[1] * st[2] >= 0.0 else cmin
            for i in range(X.size):
                X0[i] = X[i]
            reuse = _take_d1(d1_coeff, coeff, d0, d1)
            _rk4(car, cfg, X, hx, hd, st, k, kk, theta, th_end, coeff, free, d0, d1, reuse)
            d1_coeff = coeff
            vr0 = X0[3] - X0[1]
            vr1 = X[3] - X[1]
            vb0, vb1 = X0[3], X[3]
            db0, db1 = d0[3], d1[3]
            ds0, ds1 = d0[3] - d0[1], d1[3] - d1[1]
            if pred:
                eb, es, rb, rs = _shift(cfg, kk, theta)
                vb0, vr0, db0, ds0 = vb0 - eb, vr0 - es, db0 - rb, ds0 - rs
                eb, es, rb, rs = _shift(cfg, kk, th_end)
                vb1, vr1, db1, ds1 = vb1 - eb, vr1 - es, db1 - rb, ds1 - rs
            # A crossing: the end is off the expected side and the sign really changed.
            cross_b = _sign(vb1) != st[1] and _sign(vb1) != _sign(vb0)
            cross_s = _sign(vr1) != st[2] and _sign(vr1) != _sign(vr0)
            if (not cross_b and not cross_s) or events >= 6:
                if events >= 6:
                    st[1] = _sign(vb1)
                    st[2] = _sign(vr1)
                theta = th_end
                continue
            hs = (th_end - theta) * h
            sig_b = 2.0
            sig_s = 2.0
            if cross_b:
                sig_b = _root_hermite(vb0, db0, vb1, db1, hs)
            if cross_s:
                sig_s = _root_hermite(vr0, ds0, vr1, ds1, hs)
            surface = SLIDE_BODY if sig_b <= sig_s else SLIDE_STROKE
            sig = min(sig_b, sig_s)
            th_c = theta + sig * (th_end - theta)
            for i in range(X.size):
                X[i] = X0[i]
            # d0 is still the derivative at X0 and theta.
            _rk4(car, cfg, X, hx, hd, st, k, kk, theta, th_c, coeff, free, d0, d1, yes)
            theta = th_c
            events += 1
            d1_coeff = np.nan
            if surface == SLIDE_BODY:
                st[4] = max(st[4], X[2])
            # Which way do the two sides' vector fields point at the crossing?
            xin, vin = _road(cfg, kk, theta)
            eb, es, rb, rs = _shift(cfg, kk, theta)
            if tau_steps > 0.0:
                v1d, v2d = _delayed_vel(hx, hd, st, k, theta, tau_steps, h)
                vrf = v2d - v1d
                if lead:
                    vrf, _, _ = _lead(cfg, vrf, 0.0, 0.0, X[Z1], 0.0)
            else:
                vrf = X[3] - X[1] - es
            a1a, a2a = _acc(car, X[0], X[1], X[2], X[3], xin, vin, cmax * vrf)
            a1b, a2b = _acc(car, X[0], X[1], X[2], X[3], xin, vin, cmin * vrf)
            if surface == SLIDE_BODY:
                side = st[2]
                ga, gb = a2a - rb, a2b - rb
            else:
                side = st[1]
                ga, gb = a2a - a1a - rs, a2b - a1b - rs
            if ga * side < 0.0 and gb * (-side) < 0.0:
                st[0] = surface
                st[3] += 1
                if surface == SLIDE_BODY:
                    X[3] = eb
                else:
                    X[1] = X[3] - es
            elif surface == SLIDE_BODY:
                st[1] = -st[1]
            else:
                st[2] = -st[2]
            _record_event(car, cfg, X, hx, hd, st, k, kk, theta,
                          cmax if st[1] * st[2] >= 0.0 else cmin, int(st[0]), d1, tmp)
        else:
            _rk4(car, cfg, X, hx, hd, st, k, kk, theta, th_end, 0.0, mode, d0, d1, no)
            theta = th_end
            d1_coeff = np.nan
            xin, vin = _road(cfg, kk, theta)
            eb, es, rb, rs = _shift(cfg, kk, theta)
            if tau_steps > 0.0:
                v1d, v2d = _delayed_vel(hx, hd, st, k, theta, tau_steps, h)
                vrf = v2d - v1d
                if lead:
                    vrf, _, _ = _lead(cfg, vrf, 0.0, 0.0, X[Z1], 0.0)
            else:
                vrf = X[3] - X[1] - es
            fa, fb = cmax * vrf, cmin * vrf
            force, feq = _sliding_force(car, X[0], X[1], X[2], X[3], xin, vin, fa, fb, mode, rb, rs)
            if feq != force:
                # Sliding ends: the side is the one whose force the clip returned.
                on_a = abs(force - fa) <= abs(force - fb)
                if mode == SLIDE_BODY:
                    st[2] = _sign(X[3] - X[1] - es)
                    st[1] = st[2] if on_a else -st[2]
                else:
                    st[1] = _sign(X[3] - eb)
                    st[2] = st[1] if on_a else -st[1]
                st[0] = FREE
                _record_event(car, cfg, X, hx, hd, st, k, kk, theta,
                              cmax if st[1] * st[2] >= 0.0 else cmin, free, d1, tmp)
            elif mode == SLIDE_BODY:
                X[3] = eb
                st[2] = _sign(X[3] - X[1] - es)
            else:
                X[1] = X[3] - es
                st[1] = _sign(X[3] - eb)
    return events, d1_coeff


@nb.njit(cache=True)
def _init_history(cfg, init_re, init_im, hx, hd, L):
    """Fill the ring for grid indices 1..L (t = (k - L) h) from a harmonic initial function."""
    h, w = cfg[4], cfg[5]
    for kidx in range(1, L + 1):
        t = (kidx - L) * h
        c, s = math.cos(w * t), math.sin(w * t)
        slot = kidx % L
        for i in range(hx.shape[1]):
            hx[slot, i] = init_re[i] * c - init_im[i] * s
            hd[slot, i] = w * (-init_re[i] * s - init_im[i] * c)


@nb.njit(cache=True)
def _scaled_diff(X, Y, b, w):
    r = 0.0
    for i in range(4):
        sc = b if i % 2 == 0 else b * w
        r = max(r, abs(X[i] - Y[i]) / sc)
    return r


@nb.njit(cache=True)
def run_one(car, cfg, init_re, init_im, p_max, p_min, measure_periods, fixed, settle_tol,
            window, hx, hd, st, out):
    """Integrate one frequency; fills out[:] and leaves the final history in the buffers.

    out: [periods run, settled, remaining-transient estimate, last period-map residual,
    max x2 over the window, first-harmonic cos and sin coefficients of x2 and of xr,
    sliding fraction, switchings per period, final grid index, diverged].

    fixed: run exactly p_max periods and measure the last measure_periods (the paper's
    protocol); otherwise run until the period map settles (or p_max), then measure.
    """
    M = int(cfg[7])
    b, w, h = cfg[6], cfg[5], cfg[4]
    L = hx.shape[0]
    width = hx.shape[1]
    _init_history(cfg, init_re, init_im, hx, hd, L)
    k = L
    slot = k % L
    X = hx[slot].copy()
    st[0] = FREE
    eb, es, _, _ = _shift(cfg, 0, 0.0)
    st[1] = _sign(X[3] - eb)
    st[2] = _sign(X[3] - X[1] - es)
    st[3] = 0
    st[4] = -np.inf
    st[HEAD] = 0
    st[TAIL] = 0
    st[LOOK] = 0
    d0 = np.zeros(LED_WIDTH)
    d1 = np.zeros(LED_WIDTH)
    work = np.zeros((5, 8))
    X0 = np.zeros(LED_WIDTH)
    d1_coeff = np.nan
    Xp = X.copy()
    measure_from = p_max - measure_periods if fixed else -1
    prev_window = -1.0
    cur_window = 0.0
    settled = False
    diverged = False
    err_est = np.inf
    resid = np.inf
    x2max = -np.inf
    acc = np.zeros(4)
    n_meas = 0
    slide_steps = 0
    events = 0
    p = 0
    while p < p_max:
        measuring = measure_from >= 0 and p >= measure_from
        if measuring and p == measure_from:
            st[4] = -np.inf
        for i in range(4):
            Xp[i] = X[i]
        for m in range(M):
            kk = m
            if measuring:
                c, s = cfg[TABLE + 2 * m], cfg[TABLE + 2 * M + 1 + 2 * m]
                xr = X[2] - X[0]
                acc[0] += X[2] * c
                acc[1] += X[2] * s
                acc[2] += xr * c
                acc[3] += xr * s
                n_meas += 1
                if st[0] != FREE:
                    slide_steps += 1
            v2_before = X[3]
            x2_before = X[2]
            ev, d1_coeff = step(car, cfg, X, hx, hd, k, kk, st, d0, d1, work, X0, d1_coeff)
            if measuring:
                events += ev
                x2max = max(x2max, X[2])
                if v2_before > 0.0 and X[3] <= 0.0:
                    x2max = max(x2max, _hermite_max(x2_before, v2_before, X[2], X[3], h))
            k += 1
            slot = slot + 1 if slot + 1 < L else 0
            for i in range(width):
                hx[slot, i] = X[i]
                hd[slot, i] = d1[i]
        p += 1
        resid = _scaled_diff(X, Xp, b, w)
        if not (resid < 1e6):
            # Unbounded growth (the system is homogeneous: no amplitude limits it).
            diverged = True
            break
        if measure_from >= 0:
            if p >= p_max:
                break
            continue
        cur_window = max(cur_window, resid)
        if p % window == 0:
            if prev_window > 0.0:
                if cur_window < 1e-12:
                    err_est = cur_window
                else:
                    rho = (cur_window / prev_window) ** (1.0 / window)
                    err_est = cur_window * rho / (1.0 - rho) if rho < 1.0 else np.inf
                if p >= p_min and err_est < settle_tol:
                    settled = True
                    measure_from = p
                    p_max = p + measure_periods
            prev_window = cur_window
            cur_window = 0.0
    x2max = max(x2max, st[4])
    if fixed and not diverged:
        # Settling estimate over the measured window (for reporting only).
        settled = resid < settle_tol
        err_est = resid
    if diverged:
        settled = False
    scale = 2.0 / max(n_meas, 1)
    out[0] = p
    out[1] = 1.0 if settled else 0.0
    out[2] = err_est
    out[3] = resid
    out[4] = x2max
    out[5] = scale * acc[0]
    out[6] = scale * acc[1]
    out[7] = scale * acc[2]
    out[8] = scale * acc[3]
    out[9] = slide_steps / max(n_meas, 1)
    out[10] = events / max(measure_periods, 1)
    out[11] = k
    out[12] = 1.0 if diverged else 0.0


@nb.njit(cache=True, parallel=True)
def run_batch(car, cfgs, init_re, init_im, p_max, p_min, measure_periods, fixed, settle_tol,
              window, order, starts, hxs, hds, sts, outs):
    """run_one over the rows of cfgs (one frequency each), in lanes run in parallel.

    Lane t runs rows order[starts[t]:starts[t + 1]] one after the other: one lane per
    thread, so the caller balances the work (a prange over the rows would give each
    thread a contiguous block of them). Each row has its own buffers.
    """
    for t in nb.prange(starts.size - 1):
        for j in range(starts[t], starts[t + 1]):
            i = order[j]
            L = int(cfgs[i, 9])
            run_one(car, cfgs[i], init_re[i], init_im[i], p_max[i], p_min[i], measure_periods[i],
                    fixed, settle_tol, window, hxs[i, :L], hds[i, :L], sts[i], outs[i])


@nb.njit(cache=True)
def advance(car, cfg, X, hx, hd, k, st, n_steps):
    """Advance a trajectory n_steps from grid index k (state X = hx[k % L]); returns k."""
    M = int(cfg[7])
    L = hx.shape[0]
    d0 = np.zeros(LED_WIDTH)
    d1 = np.zeros(LED_WIDTH)
    work = np.zeros((5, 8))
    X0 = np.zeros(LED_WIDTH)
    d1_coeff = np.nan
    for _ in range(n_steps):
        kk = (k - L) % M
        _, d1_coeff = step(car, cfg, X, hx, hd, k, kk, st, d0, d1, work, X0, d1_coeff)
        k += 1
        slot = k % L
        for i in range(hx.shape[1]):
            hx[slot, i] = X[i]
            hd[slot, i] = d1[i]
    return k


def map_extra(width):
    """The map state's entries after the history and the positions, by buffer width.

    Plain: none (the current velocities are the history's last); model paper with the
    lead: its filter state z1 (z2 is unused); led velocities in the history: the current x1', x2',
    z1, z2 (the law's history is of the led velocities, the state's velocities are not in it).
    """
    return {PLAIN_WIDTH: (), LEAD_WIDTH: (Z1,), LED_WIDTH: (1, 3, Z1, Z2)}[width]


@nb.njit(cache=True)
def _map_columns(hx):
    if hx.shape[1] == LED_WIDTH:
        return V1L, V2L, 4
    if hx.shape[1] == LEAD_WIDTH:
        return 1, 3, 1
    return 1, 3, 0


@nb.njit(cache=True)
def _map_state(hx, hd, k, out):
    L = hx.shape[0]
    c1, c2, n_extra = _map_columns(hx)
    for lag in range(L):
        slot = (k - L + 1 + lag) % L
        out[4 * lag + 0] = hx[slot, c1]
        out[4 * lag + 1] = hx[slot, c2]
        out[4 * lag + 2] = hd[slot, c1]
        out[4 * lag + 3] = hd[slot, c2]
    out[4 * L] = hx[k % L, 0]
    out[4 * L + 1] = hx[k % L, 2]
    if n_extra == 1:
        out[4 * L + 2] = hx[k % L, Z1]
    elif n_extra == 4:
        out[4 * L + 2] = hx[k % L, 1]
        out[4 * L + 3] = hx[k % L, 3]
        out[4 * L + 4] = hx[k % L, Z1]
        out[4 * L + 5] = hx[k % L, Z2]


@nb.njit(cache=True)
def _write_map_state(hx, hd, k, z):
    L = hx.shape[0]
    c1, c2, n_extra = _map_columns(hx)
    for lag in range(L):
        slot = (k - L + 1 + lag) % L
        hx[slot, c1] = z[4 * lag + 0]
        hx[slot, c2] = z[4 * lag + 1]
        hd[slot, c1] = z[4 * lag + 2]
        hd[slot, c2] = z[4 * lag + 3]
        if n_extra < 4:
            hd[slot, 0] = hx[slot, 1]
            hd[slot, 2] = hx[slot, 3]
    hx[k % L, 0] = z[4 * L]
    hx[k % L, 2] = z[4 * L + 1]
    if n_extra == 1:
        hx[k % L, Z1] = z[4 * L + 2]
    elif n_extra == 4:
        hx[k % L, 1] = z[4 * L + 2]
        hx[k % L, 3] = z[4 * L + 3]
        hx[k % L, Z1] = z[4 * L + 4]
        hx[k % L, Z2] = z[4 * L + 5]


@nb.njit(cache=True, inline='always')
def _keep_sides(hx, k, st, eb, es):
    """Free motion: the recorded sides are the current state's (the law's variables, less
    the predictor's offsets eb, es); sliding keeps its mode."""
    if st[0] == FREE:
        X = hx[k % hx.shape[0]]
        st[1] = _sign(X[3] - eb)
        st[2] = _sign(X[3] - X[1] - es)


@nb.njit(cache=True, inline='always')
def _offsets_at(cfg, hx, k):
    """The predictor's offsets (e_b, e_s) at grid index k (zero without it)."""
    eb, es, _, _ = _shift(cfg, (k - hx.shape[0]) % int(cfg[7]), 0.0)
    return eb, es


@nb.njit(cache=True)
def set_map_state(hx, hd, k, st, z):
    """Write a map state z (see period_map_images) into the buffers at index k.

    The discrete state stays: a sliding mode is not reset to free motion (z is a nearby
    state of the same orbit, so the same mode holds at the section).
    """
    _write_map_state(hx, hd, k, z)
    _keep_sides(hx, k, st, 0.0, 0.0)


@nb.njit(cache=True)
def set_law_map_state(cfg, hx, hd, k, st, z):
    """set_map_state for the law of cfg (the predictor's sides are of the shifted state)."""
    _write_map_state(hx, hd, k, z)
    eb, es = _offsets_at(cfg, hx, k)
    _keep_sides(hx, k, st, eb, es)


@nb.njit(cache=True)
def map_state(hx, hd, k):
    out = np.empty(4 * hx.shape[0] + 2 + _map_columns(hx)[2])
    _map_state(hx, hd, k, out)
    return out


@nb.njit(cache=True, parallel=True)
def period_map_images(car, cfg, hx, hd, k, st, zs):
    """Images under the period map of the map states zs[j] (rows, in parallel).

    The map's state is what the future depends on: the velocities x1', x2' and their
    derivatives at the L grid points ending at index k (oldest first), then the current
    positions x1, x2: 4 L + 2 numbers. The discrete state (mode, recorded sides, logged
    switching instants) is that of st for every row, with the sides of free motion
    taken from the row's own state.
    """
    L = hx.shape[0]
    M = int(cfg[7])
    out = np.empty_like(zs)
    for j in nb.prange(zs.shape[0]):
        hxc = hx.copy()
        hdc = hd.copy()
        stc = st.copy()
        _write_map_state(hxc, hdc, k, zs[j])
        eb, es = _offsets_at(cfg, hxc, k)
        _keep_sides(hxc, k, stc, eb, es)
        X = hxc[k % L].copy()
        k_end = advance(car, cfg, X, hxc, hdc, k, stc, M)
        _map_state(hxc, hdc, k_end, out[j])
    return out


@nb.njit(cache=True)
def orbit_margins(car, cfg, hx, hd, k, st):
    """Distance of the orbit from the switching surfaces at each grid point of a period.

    Advances copies of the buffers over M steps from index k; margin[m] (at index k + m)
    is min(|x2'|, |x2' - x1'|) / (b w) where the motion is free, 0 where it slides: a
    section with a large margin has every small perturbation on the recorded sides.
    """
    L = hx.shape[0]
    M = int(cfg[7])
    b, w = cfg[6], cfg[5]
    hxc = hx.copy()
    hdc = hd.copy()
    stc = st.copy()
    margin = np.zeros(M)
    kc = k
    for m in range(M):
        X = hxc[kc % L]
        if stc[0] == FREE:
            eb, es, _, _ = _shift(cfg, (kc - L) % M, 0.0)
            margin[m] = min(abs(X[3] - eb), abs(X[3] - X[1] - es)) / (b * w)
        Xs = X.copy()
        kc = advance(car, cfg, Xs, hxc, hdc, kc, stc, 1)
    return margin
