"""Two-DOF quarter-car model of the paper (eq. 1, damper force as an input).

Coordinates from static equilibrium, upward positive, SI units throughout:
x1 wheel displacement (m), x2 body displacement (m), x_in road displacement (m).

    m2 x2'' + F + k2 (x2 - x1) = 0
    m1 x1'' + c1 (x1' - x_in') - F + k1 (x1 - x_in) + k2 (x1 - x2) = 0

F (N) is the damper force on the body; a damper of coefficient c gives
F = c (x2' - x1'). Every function here works on Python floats and, elementwise, on
numpy arrays of any shape, so the plant (one car, floats) and the offline tools
(a batch of cars, arrays) share one implementation of the equations. The equations
themselves (`accelerations`) and the RK4 step (`rk4_period`) are in
skyhook_common.quarter_car_model, so that the controller's state predictor runs the same
code without depending on the plant; they are re-exported here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from skyhook_common.quarter_car_model import accelerations, rk4_period
from skyhook_common.vehicle import QuarterCarParams

__all__ = ['DerivedSignals', 'QuarterCarParams', 'accelerations', 'derived_signals', 'passive_frequency_response',
           'passive_transmissibility', 'rk4_period', 'state_matrices']


@dataclass(frozen=True)
class DerivedSignals:
    """What a rig's sensors and load cells show at one instant (SI units).

    body_acceleration_mps2 is the headline comfort signal; tyre_dynamic_force_n is the
    tyre load change from static (positive = more load on the road), the road-holding
    signal; suspension_stroke_m = x2 - x1 (positive = extended).
    """

    body_acceleration_mps2: float
    wheel_acceleration_mps2: float
    suspension_stroke_m: float
    suspension_velocity_mps: float
    tyre_deflection_m: float
    tyre_dynamic_force_n: float
    damper_force_n: float

    NAMES = ('body_acceleration', 'wheel_acceleration', 'suspension_stroke',
             'suspension_velocity', 'tyre_deflection', 'tyre_dynamic_force', 'damper_force')

    def as_tuple(self) -> tuple[float, ...]:
        return (self.body_acceleration_mps2, self.wheel_acceleration_mps2,
                self.suspension_stroke_m, self.suspension_velocity_mps,
                self.tyre_deflection_m, self.tyre_dynamic_force_n, self.damper_force_n)


def derived_signals(p: QuarterCarParams, state, x_in, v_in, damper_force_n) -> DerivedSignals:
    """Accelerations, stroke, tyre load and damper force at one instant.

    Args:
        p: vehicle parameters.
        state: (x1, v1, x2, v2).
        x_in, v_in: road displacement (m) and velocity (m/s) at the same instant.
        damper_force_n: damper force acting at that instant, N.
    """
    x1, v1, x2, v2 = state
    a1, a2 = accelerations(p, x1, v1, x2, v2, x_in, v_in, damper_force_n)
    tyre_deflection = x_in - x1
    return DerivedSignals(
        body_acceleration_mps2=a2,
        wheel_acceleration_mps2=a1,
        suspension_stroke_m=x2 - x1,
        suspension_velocity_mps=v2 - v1,
        tyre_deflection_m=tyre_deflection,
        tyre_dynamic_force_n=p.k1 * tyre_deflection + p.c1 * (v_in - v1),
        damper_force_n=damper_force_n,
    )


def state_matrices(p: QuarterCarParams, damper_coeff_ns_per_m: float):
    """Linear state-space form x' = A x + B [x_in, v_in] of the passive car.

    State order (x1, v1, x2, v2). Used for exact solutions of the passive case.
    """
    c2 = damper_coeff_ns_per_m
    a = np.array([
        [0.0, 1.0, 0.0, 0.0],
        [-(p.k1 + p.k2) / p.m1, -(p.c1 + c2) / p.m1, p.k2 / p.m1, c2 / p.m1],
        [0.0, 0.0, 0.0, 1.0],
        [p.k2 / p.m2, c2 / p.m2, -p.k2 / p.m2, -c2 / p.m2],
    ])
    b = np.array([[0.0, 0.0], [p.k1 / p.m1, p.c1 / p.m1], [0.0, 0.0], [0.0, 0.0]])
    return a, b


def passive_frequency_response(p: QuarterCarParams, freq_hz, damper_coeff_ns_per_m: float):
    """Exact complex responses (X1/X_in, X2/X_in) of the passive car, tyre damping included.

    Args:
        p: vehicle parameters.
        freq_hz: excitation frequency, Hz (scalar or array, > 0).
        damper_coeff_ns_per_m: passive damper coefficient c2, N s/m.
    Returns:
        (h1, h2): complex arrays of freq_hz's shape; |h2| is the body transmissibility.
    """
    w = 2.0 * np.pi * np.asarray(freq_hz, dtype=float)
    jw = 1j * w
    c2 = damper_coeff_ns_per_m
    suspension = p.k2 + jw * c2
    body = suspension - w**2 * p.m2
    wheel = p.k1 + p.k2 + jw * (p.c1 + c2) - w**2 * p.m1
    tyre = p.k1 + jw * p.c1
    h2 = tyre * suspension / (wheel * body - suspension**2)
    h1 = body * h2 / suspension
    return h1, h2


def passive_transmissibility(p: QuarterCarParams, freq_hz, damper_coeff_ns_per_m: float):
    """Exact body displacement transmissibility |X2/X_in| of the passive car."""
    return np.abs(passive_frequency_response(p, freq_hz, damper_coeff_ns_per_m)[1])
