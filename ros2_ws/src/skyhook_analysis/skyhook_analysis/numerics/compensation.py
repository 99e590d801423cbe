"""The controller's delay compensators in continuous time, for the averaging and the DDE.

The controller (skyhook_controller.compensation) compensates at the control period h;
the continuous-time references take its limit h -> 0:

- **Phase lead** L(s) = (1 + tau s) / (1 + g tau s) on the velocities the law sees: on a
  harmonic of angular frequency w it multiplies the phasor by L(j w) (`lead_response`).
- **State predictor** (command delay model `force`). The law acts at t on the state
  predicted from x(t - tau) by the car's model with the forces that act over
  [t - tau, t) (known: the controller sent them) and an assumed road r^ over the
  interval. With the car written as x' = A x + B F + G_x x_in + G_v x_in' (x = (x1, x1',
  x2, x2'); linear, `car_matrices`), the true and the predicted state differ by the
  road's error alone, whatever the law:

      e(t) = x(t) - x^(t) = integral_0^tau e^(A (tau - s)) [G_x (r - r^) + G_v (r' - r^')](t - tau + s) ds

  with the road known at t - tau (the continuous limit of the controller's estimate):
  `zero` r^ = r(t - tau), r^' = 0; `held` r^ = r(t - tau) + s r'(t - tau), r^' = r'(t - tau).
  On the road b cos(w t) the error is the harmonic e(t) = Re(E e^(j w t))
  (`predictor_error_phasor`, closed form below), so the compensated law is the undelayed
  law on x - e(t): an ODE, no delay left.

Closed forms (A is invertible and j w is not one of its eigenvalues: the car without its
damper is damped through the tyre), with Phi = e^(A tau):

    int_0^tau e^(A (tau - s)) e^(j w s) ds = (j w I - A)^-1 (e^(j w tau) I - Phi)
    int_0^tau e^(A (tau - s)) ds           = A^-1 (Phi - I)
    int_0^tau e^(A (tau - s)) s ds         = A^-2 (Phi - I) - tau A^-1
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm

from skyhook_common.quarter_car_model import accelerations
from skyhook_common.vehicle import QuarterCarParams
from skyhook_controller.compensation import PREDICTOR_ROADS

#: the state's order in every vector here
STATE = ('x1', 'v1', 'x2', 'v2')


def car_matrices(params: QuarterCarParams) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, G_x, G_v) of x' = A x + B F + G_x x_in + G_v x_in' (x = (x1, x1', x2, x2')).

    Read off quarter_car_model.accelerations (the one implementation), which is linear.
    """
    def column(state=(0.0, 0.0, 0.0, 0.0), x_in=0.0, v_in=0.0, force=0.0):
        x1, v1, x2, v2 = state
        a1, a2 = accelerations(params, x1, v1, x2, v2, x_in, v_in, force)
        return np.array([v1, a1, v2, a2], dtype=float)

    a = np.column_stack([column(tuple(np.eye(4)[j])) for j in range(4)])
    return a, column(force=1.0), column(x_in=1.0), column(v_in=1.0)


def predictor_error_phasor(params: QuarterCarParams, freq_hz: float, tau_s: float, road: str,
                           road_amplitude_m: float = 1.0) -> np.ndarray:
    """E (complex, shape (4,), order STATE): x(t) - x^(t) = Re(E e^(j w t)) on b cos(w t).

    Args:
        params: vehicle parameters.
        freq_hz: road frequency, Hz (> 0).
        tau_s: the delay predicted across, s (>= 0).
        road: the predictor's road assumption, 'zero' or 'held'.
        road_amplitude_m: b, m.
    """
    if road not in PREDICTOR_ROADS:
        raise ValueError(f"road must be one of {', '.join(PREDICTOR_ROADS)}, not {road!r}")
    a, _, g_x, g_v = car_matrices(params)
    w = 2.0 * np.pi * freq_hz
    eye = np.eye(4)
    phi = expm(a * tau_s)
    a_inv = np.linalg.inv(a)
    harmonic = np.linalg.solve(1j * w * eye - a, np.exp(1j * w * tau_s) * eye - phi)
    constant = a_inv @ (phi - eye)
    ramp = a_inv @ a_inv @ (phi - eye) - tau_s * a_inv
    # The road from t - tau on, in units of b e^(j w (t - tau)): e^(j w s), derivative j w e^(j w s).
    integral = harmonic @ (g_x + 1j * w * g_v) - constant @ g_x
    if road == 'held':
        integral = integral - 1j * w * (ramp @ g_x + constant @ g_v)
    return road_amplitude_m * np.exp(-1j * w * tau_s) * integral


def lead_response(tau_s: float, pole_ratio: float, freq_hz: float) -> complex:
    """L(j w) of the phase lead (1 + tau s) / (1 + g tau s), g = pole_ratio."""
    jw_tau = 2j * np.pi * freq_hz * tau_s
    return complex((1.0 + jw_tau) / (1.0 + pole_ratio * jw_tau))
