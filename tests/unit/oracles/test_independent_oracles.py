"""Independent oracles: scipy integrations written here from the paper's equations, not the rig's code.

- The discretized rig: every control period of a delayed on-off run re-integrated by
  scipy (DOP853, tight tolerances) from the replica's state at its start, with the exact
  road and the damper force the replica says acted, lands on the replica's next state.
- The continuous-time delayed system: a method of steps with scipy's event location
  for the switching (and, at tau = 0, Filippov sliding on x2' = 0) reaches the same
  periodic response as the DDE kernel, at a frequency without sliding and at one with it.

The model, M q'' + C q' + K q = f, is written out here from the paper's eq. (1).
"""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from skyhook_analysis.numerics.dde import DdeOptions, simulate_dde_batch
from skyhook_analysis.numerics.models import DamperLaw
from skyhook_analysis.numerics.replica import simulate
from skyhook_common.vehicle import QuarterCarParams
from skyhook_controller.delay_queue import DelayConfig
from skyhook_controller.laws import make_law
from skyhook_plant.plant_core import PlantConfig
from skyhook_plant.road import HarmonicRoad

P = QuarterCarParams()
B_M = 0.01


def quarter_car_rhs(t, y, damper_force_n, road):
    """Paper eq. (1): wheel m1, body m2, tyre k1 c1, suspension k2 and the damper force F on the body."""
    x1, v1, x2, v2 = y
    xin, vin = road(t)
    a1 = (damper_force_n + P.k2 * (x2 - x1) - P.k1 * (x1 - xin) - P.c1 * (v1 - vin)) / P.m1
    a2 = (-damper_force_n - P.k2 * (x2 - x1)) / P.m2
    return [v1, a1, v2, a2]


def harmonic(freq_hz):
    """The paper's road, x_in = b cos(w t), and its velocity."""
    w = 2 * math.pi * freq_hz
    return lambda t: (B_M * math.cos(w * t), -B_M * w * math.sin(w * t))


@pytest.mark.parametrize('freq_hz', [1.3, 11.5])
def test_each_control_period_of_the_delayed_loop_is_the_model_integrated_with_the_held_force(freq_hz):
    road = HarmonicRoad(amplitude_m=B_M, freq_hz=freq_hz)
    run = simulate(P, PlantConfig(), road, 1.5, law=make_law('skyhook_on_off', P), delay=DelayConfig(tau_s=0.01))
    assert np.allclose(road.sample(0.3)[0], harmonic(freq_hz)(0.3)[0], rtol=1e-14)
    t, states = run.t_s, run.states
    scale = np.max(np.abs(states), axis=0)
    worst = 0.0
    for k in range(0, len(t) - 1, 3):
        ivp = solve_ivp(quarter_car_rhs, (t[k], t[k + 1]), states[k], method='DOP853', rtol=1e-12, atol=1e-15,
                        args=(run.damper_force_n[k], harmonic(freq_hz)))
        worst = max(worst, float(np.max(np.abs(ivp.y[:, -1] - states[k + 1]) / scale)))
    # RK4 with two sub-steps of 0.5 ms: a local error of order (w h)^5, about 1e-8 here.
    assert worst < 2e-7, worst
    switches = np.count_nonzero(np.diff(np.sign(run.damper_force_n[10:])))
    assert switches > 10, 'the force switched: the run exercised the on-off law'


def _skyhook_dde(freq_hz, tau_s, duration_s):
    """The paper model, F(t) = c(s(t)) vr(t - tau), s = x2' (x2' - x1'), by the method of steps.

    Integrates from rest with vr = 0 before t = 0. Between events the damper coefficient is
    constant; the events are sign changes of s, and at tau = 0 the sliding of x2' on zero
    (Filippov: both sides' body accelerations point at x2' = 0), which ends when the force
    holding it would leave [c_min vr, c_max vr]. Returns (t, x2) on a fine uniform grid.
    """
    road = harmonic(freq_hz)
    segments = []                      # dense outputs of past pieces, for vr(t - tau)

    def vr_at(t):
        if t <= 0.0:
            return 0.0
        for t0, t1, sol in reversed(segments):
            if t0 - 1e-15 <= t <= t1 + 1e-15:
                y = sol(t)
                return y[3] - y[1]
        raise AssertionError(f'no history at {t}')

    def force(t, y, c, sliding):
        if sliding:
            return -P.k2 * (y[2] - y[0])            # holds x2'' = 0
        return c * (vr_at(t - tau_s) if tau_s > 0 else y[3] - y[1])

    def rhs(t, y, c, sliding):
        dy = quarter_car_rhs(t, y, force(t, y, c, sliding), road)
        if sliding:
            dy[3] = 0.0
        return dy

    def coeff(y):
        return P.c_max if y[3] * (y[3] - y[1]) >= 0.0 else P.c_min

    def slides(t, y):
        if tau_s > 0 or abs(y[3]) > 1e-12:
            return False
        vr = y[3] - y[1]
        spring = P.k2 * (y[2] - y[0])
        # x2'' on either side of x2' = 0: above it the law gives c(+) vr, below c(-) vr
        above = -(coeff([0, y[1], 0, 1e-9]) * vr + spring)
        below = -(coeff([0, y[1], 0, -1e-9]) * vr + spring)
        return above < 0.0 < below

    def nudge(t, y, c):
        """1 ns past an event with coefficient c, so the next piece starts off the surface."""
        sol = solve_ivp(rhs, (t, t + 1e-9), y, method='DOP853', rtol=1e-12, atol=1e-16, args=(c, False),
                        dense_output=True)
        segments.append((t, t + 1e-9, sol.sol))
        return t + 1e-9, sol.y[:, -1]

    t, y, sliding = 0.0, np.zeros(4), False
    c = P.c_min
    step = min(1e-3, tau_s) if tau_s > 0 else 1e-3
    events = 0
    while t < duration_s:
        t_end = min(duration_s, t + (tau_s if tau_s > 0 else 0.05))

        def switch(tt, yy, c=c, sliding=sliding):
            if sliding:
                f = -P.k2 * (yy[2] - yy[0])
                vr = yy[3] - yy[1]
                lo, hi = sorted((P.c_min * vr, P.c_max * vr))
                return min(f - lo, hi - f)
            return yy[3] * (yy[3] - yy[1])
        switch.terminal = True
        sol = solve_ivp(rhs, (t, t_end), y, method='DOP853', rtol=1e-11, atol=1e-14, dense_output=True,
                        events=switch, args=(c, sliding), max_step=step)
        segments.append((t, sol.t[-1], sol.sol))
        t, y = sol.t[-1], sol.y[:, -1].copy()
        if sol.status != 1:
            continue
        events += 1
        assert events < 20_000, f'no progress at t = {t}'
        if sliding:                        # the holding force reached c vr for one of the two c
            f, vr = -P.k2 * (y[2] - y[0]), y[3] - y[1]
            c = P.c_min if abs(f - P.c_min * vr) < abs(f - P.c_max * vr) else P.c_max
            sliding = False
            t, y = nudge(t, y, c)          # leaves on the side whose coefficient it reached
        elif tau_s == 0 and abs(y[3]) < 1e-9 and slides(t, np.array([y[0], y[1], y[2], 0.0])):
            sliding, y[3] = True, 0.0
        else:
            t, y = nudge(t, y, c)          # across the surface with the old coefficient
            c = coeff(y)
    grid = np.arange(0.0, duration_s, 2e-4)
    x2 = np.full_like(grid, np.nan)
    for t0, t1, sol in segments:
        sel = (grid >= t0) & (grid <= t1)
        if np.any(sel):
            x2[sel] = sol(grid[sel])[2]
    assert np.all(np.isfinite(x2))
    return grid, x2


def _h1(t, x, freq_hz, t_end, cycles):
    sel = (t >= t_end - cycles / freq_hz - 1e-12) & (t < t_end - 1e-12)
    w = 2 * math.pi * freq_hz
    basis = np.column_stack([np.cos(w * t[sel]), np.sin(w * t[sel]), np.ones(sel.sum())])
    coeffs, *_ = np.linalg.lstsq(basis, x[sel], rcond=None)
    return math.hypot(coeffs[0], coeffs[1]) / B_M


@pytest.mark.parametrize('freq_hz, tau_s', [(3.0, 0.01), (14.0, 0.0)], ids=['3Hz-tau10ms', '14Hz-tau0-sliding'])
def test_the_dde_kernel_reaches_the_periodic_response_of_an_independent_method_of_steps(freq_hz, tau_s):
    duration_s = 12.0
    t, x2 = _skyhook_dde(freq_hz, tau_s, duration_s)
    independent = _h1(t, x2, freq_hz, duration_s, 6)
    earlier = _h1(t, x2, freq_hz, duration_s - 2.0, 6)
    assert independent == pytest.approx(earlier, rel=1e-6), 'the independent run has settled'
    errors = []
    for halving in (1, 2):
        kernel = simulate_dde_batch(P, DamperLaw('paper', tau_s), [freq_hz], B_M, DdeOptions(
            protocol='steady', initial='rest', max_step_s=1e-3 / halving, min_steps_per_period=64 * halving))
        assert kernel.periodic[0]
        errors.append(abs(float(kernel.transmissibility_h1[0]) / independent - 1.0))
        sliding = float(kernel.sliding_fraction[0])
    if tau_s > 0:
        assert sliding == 0.0, 'the independent solver here does not slide with a delay'
        assert errors[0] < 1e-7, errors
    else:
        # Sliding exits are found at step ends: first order in the step (7e-5, then 1.4e-5 at h/2).
        assert sliding > 0.05, 'the orbit slides'
        assert errors[0] < 2e-4 and errors[1] < 0.5 * errors[0], errors


@pytest.mark.parametrize('freq_hz, tau_s', [(10.6, 0.075), (5.0, 0.0)], ids=['sliding-tau75ms', 'tau0'])
def test_the_largest_floquet_multiplier_is_the_decay_of_a_small_perturbation(freq_hz, tau_s):
    """Displace the body and wheel of the settled orbit by 1e-4 b and follow both simulations period
    by period: their difference e_n decays like the dominant multipliers' powers. A two-term
    recurrence e_(n+2) = a e_(n+1) + b e_n fitted to it (Prony: a complex pair or two real modes)
    gives |mu| as its largest root, with no Jacobian or eigenvalue solver in sight."""
    from skyhook_analysis.numerics import _dde_kernel as kernel
    from skyhook_analysis.numerics.dde import car_tuple, floquet_multipliers

    law = DamperLaw('paper', tau_s)
    options = DdeOptions(protocol='steady', initial='passive')
    orbit = simulate_dde_batch(P, law, [freq_hz], B_M, options)
    assert orbit.periodic[0]
    cfg, hxs, hds, sts, ks, ring = orbit._final
    cfg, steps = cfg[0], int(cfg[0][7])
    runs = [[hxs[0, :ring[0]].copy(), hds[0, :ring[0]].copy(), sts[0].copy(), int(ks[0])] for _ in range(2)]
    hx, hd, st, k = runs[1]
    z = kernel.map_state(hx, hd, k)
    scale = np.abs(z).max()
    z[-2:] += 1e-4 * B_M * np.array([1.0, -0.7])        # positions only: no velocity crosses a surface
    kernel.set_map_state(hx, hd, k, st, z)
    car = car_tuple(P)
    distance, deviation = [], []
    for _ in range(100):
        for run in runs:
            hx, hd, st, k = run
            run[3] = kernel.advance(car, cfg, hx[k % hx.shape[0]].copy(), hx, hd, k, st, steps)
        states = [kernel.map_state(hx, hd, k) for hx, hd, _, k in runs]
        deviation.append((states[1] - states[0]) / scale)
        distance.append(np.max(np.abs(deviation[-1])))
    distance = np.array(distance)
    fit = np.flatnonzero((np.arange(distance.size) >= 5) & (distance > 1e-11))   # past the fast modes
    assert fit.size >= 10 and distance[fit[-1]] < 0.1 * distance[fit[0]], distance[::10]
    e = np.array(deviation)[fit[0]:fit[-1] + 1]
    (a, b), *_ = np.linalg.lstsq(np.column_stack([e[1:-1].ravel(), e[:-2].ravel()]), e[2:].ravel(), rcond=None)
    decay = max(abs(np.roots([1.0, -a, -b])))
    floquet = floquet_multipliers(P, law, [freq_hz], B_M, options)
    assert decay == pytest.approx(float(floquet.max_modulus[0]), abs=1e-2), distance[::10]
