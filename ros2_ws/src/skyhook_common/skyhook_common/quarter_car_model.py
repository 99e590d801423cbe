"""The quarter car's equations of motion and their RK4 step (paper eq. 1): the one implementation.

Coordinates from static equilibrium, upward positive, SI units throughout:
x1 wheel displacement (m), x2 body displacement (m), x_in road displacement (m).

    m2 x2'' + F + k2 (x2 - x1) = 0
    m1 x1'' + c1 (x1' - x_in') - F + k1 (x1 - x_in) + k2 (x1 - x2) = 0

F (N) is the damper force on the body. These two functions live here, in the common
package, because the plant steps the car with them and the controller's state predictor
(skyhook_controller.compensation) propagates its model of the car with the very same
code, while plant and controller meet only through skyhook_common.
`skyhook_plant.quarter_car` re-exports them beside the rest of the model (derived
signals, the linear state-space form, the exact passive response). Python floats and,
elementwise, numpy arrays of any shape.
"""

from __future__ import annotations

from skyhook_common.vehicle import QuarterCarParams


def accelerations(p: QuarterCarParams, x1, v1, x2, v2, x_in, v_in, damper_force_n):
    """Wheel and body accelerations (x1'', x2''), m/s^2, from paper eq. 1.

    Args:
        p: vehicle parameters.
        x1, v1: wheel displacement (m) and velocity (m/s).
        x2, v2: body displacement (m) and velocity (m/s).
        x_in, v_in: road displacement (m) and velocity (m/s).
        damper_force_n: damper force F on the body (N).
    Returns:
        (a1, a2), same shape as the inputs.
    """
    spring = p.k2 * (x2 - x1)
    a2 = -(damper_force_n + spring) / p.m2
    a1 = (damper_force_n + spring - p.c1 * (v1 - v_in) - p.k1 * (x1 - x_in)) / p.m1
    return a1, a2


def rk4_period(p: QuarterCarParams, state, t0_s: float, period_s: float, substeps: int,
               road, damper_force_n=0.0, damper_coeff_ns_per_m=0.0):
    """Advance the state over one control period with `substeps` classic RK4 steps.

    The damper is held over the period (zero-order hold of a sampled controller):
    F = damper_force_n + damper_coeff_ns_per_m * (x2' - x1'), i.e. a held force
    (`force` mode), a held coefficient acting on the current stroke velocity
    (`semi_active` mode, passive damper), or both.

    Args:
        p: vehicle parameters.
        state: (x1, v1, x2, v2) at t0_s; floats or arrays of one shape.
        t0_s: start time of the period, s.
        period_s: control period h, s.
        substeps: RK4 sub-steps per period (>= 1).
        road: callable t_s -> (x_in, v_in) giving the road input inside the period.
        damper_force_n: held damper force, N.
        damper_coeff_ns_per_m: held damper coefficient, N s/m.
    Returns:
        (x1, v1, x2, v2) at t0_s + period_s.
    """
    x1, v1, x2, v2 = state
    dt = period_s / substeps
    half = 0.5 * dt
    force = damper_force_n
    coeff = damper_coeff_ns_per_m
    r_start = road(t0_s)
    for i in range(substeps):
        ts = t0_s + i * dt
        r_mid = road(ts + half)
        r_end = road(t0_s + (i + 1) * dt)
        a1, a2 = accelerations(p, x1, v1, x2, v2, r_start[0], r_start[1],
                               force + coeff * (v2 - v1))
        k1x1, k1v1, k1x2, k1v2 = v1, a1, v2, a2
        y1, w1, y2, w2 = x1 + half * k1x1, v1 + half * k1v1, x2 + half * k1x2, v2 + half * k1v2
        a1, a2 = accelerations(p, y1, w1, y2, w2, r_mid[0], r_mid[1], force + coeff * (w2 - w1))
        k2x1, k2v1, k2x2, k2v2 = w1, a1, w2, a2
        y1, w1, y2, w2 = x1 + half * k2x1, v1 + half * k2v1, x2 + half * k2x2, v2 + half * k2v2
        a1, a2 = accelerations(p, y1, w1, y2, w2, r_mid[0], r_mid[1], force + coeff * (w2 - w1))
        k3x1, k3v1, k3x2, k3v2 = w1, a1, w2, a2
        y1, w1, y2, w2 = x1 + dt * k3x1, v1 + dt * k3v1, x2 + dt * k3x2, v2 + dt * k3v2
        a1, a2 = accelerations(p, y1, w1, y2, w2, r_end[0], r_end[1], force + coeff * (w2 - w1))
        sixth = dt / 6.0
        x1 = x1 + sixth * (k1x1 + 2.0 * (k2x1 + k3x1) + w1)
        v1 = v1 + sixth * (k1v1 + 2.0 * (k2v1 + k3v1) + a1)
        x2 = x2 + sixth * (k1x2 + 2.0 * (k2x2 + k3x2) + w2)
        v2 = v2 + sixth * (k1v2 + 2.0 * (k2v2 + k3v2) + a2)
        r_start = r_end
    return x1, v1, x2, v2
