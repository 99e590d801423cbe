"""Delay compensation: a state predictor and a phase lead, for every law (plain module, no rclpy).

Both are off by default (`compensation: none`); ControllerCore runs them when asked.

**State predictor** (`compensation: predictor`, command delay model only). With
`delay_applies_to: command` the command computed from the state at t_k acts over
[t_k + tau, t_k + tau + h). The predictor estimates the state at t_k + tau from the
measured state at t_k and runs the law on that estimate (at the stamp t_k + tau), so
that, if the estimate is right, the command that acts is the one the undelayed law
would give. It propagates the plant's own model across tau = n h:
`skyhook_common.quarter_car_model.rk4_period` (the function the plant steps with), with
the plant's `substeps` (`compensation_substeps`) and damper hold
(`compensation_damper_mode`: a held force, or in `semi_active` the coefficient F / vr
clipped to [c_min, c_max] and kept when vr = 0, as PlantCore.damper_hold does). The
commands that act over [t_k, t_k + tau) are known: they are the answers the controller
has queued (and, while the queue fills, its initial command on the predicted stroke
velocity). What it does not know is the road over the interval; it assumes
(`compensation_road`):

- `zero`: the road velocity is 0 and the road displacement is held at its estimate r_k.
- `held`: the road velocity is held at its estimate v_k and the displacement goes on
  from r_k along it: x_in(t_k + s) = r_k + v_k s.

The road estimates come from the measured states alone (x1, x1', x2, x2'), by inverting
the model over the last control period: the previous state x_(k-1) stepped with the
command that acted over [t_(k-1), t_k) and no road gives a state whose wheel velocity
differs from the measured x1'_k by the road's effect, and the model's response to a unit
road over one period (U, by the same rk4_period) scales that back to a road height:

    q_k = (x1'_k - x1'[rk4(x_(k-1), command, road 0)]) / x1'[rk4(0, no damper, road 1)]

For a road constant over the period q_k is that road, to rounding. For a road that is a
ramp r(t) = r0 + v (t - t_(k-1)) it is q_k = r0 + lambda v, with lambda = the wheel
velocity response to the ramp (t, 1) over the period over that to the unit road: about
h/2 + c1/k1 (1.4 ms for the paper's car at h = 1 ms). Hence:

- `zero`: r_k = q_k, v_k = 0;
- `held`: v_k = (q_k - q_(k-1)) / (h + lambda_k - lambda_(k-1)) and
  r_k = q_k + v_k (h - lambda_k), which are the ramp's velocity and its height at t_k,
  to rounding. Until two estimates exist v_k = 0.

Before the first period of a run (no previous state) the road estimate is 0 (the rig's
coordinates are from static equilibrium on a level road); across a gap in the stamps
the last estimate is kept and `held` starts its velocity estimate again. The wheel
velocity row is used because the road acts on it directly (k1 h / m1 = 4.4 per metre
at h = 1 ms); x2 and x2' see the road only through the suspension, three orders later.

The predicted state equals the plant's state at t_k + tau to rounding when the road is
what the assumption says (constant for `zero`, a ramp for `held`):
tests/unit/skyhook_controller/test_compensation.py checks it against the replica, and
states the bound of the error on a harmonic road. With `force` and the queue full the
prediction is linear in the state, the n queued forces and the road estimates; it is
then computed from matrices built once from rk4_period (one period's response to each
state component, to a unit force, to a unit and a ramp road), which is the same map to
rounding and costs a few microseconds whatever tau (`fast=False` forces step by step).
With `semi_active` each period is linear once its held coefficient is known: it is
stepped by that coefficient's one-period map (`coeff_map`, built once per value), and
by rk4_period where a law's coefficients do not repeat.

The predictor refuses `delay_applies_to: relative_velocity` (the paper's model: there
the law already switches on the current state and only the relative velocity in the
force is the one of tau ago; a measurement delayed by the model cannot be predicted from
the undelayed state the controller also has without undoing the model) and delay jitter
or drops (it assumes each command acts exactly tau after its state).

**Phase lead** (`compensation: phase_lead`, both delay models). A first-order lead tuned
from tau,

    L(s) = (1 + tau s) / (1 + g tau s),     g = phase_lead_pole_ratio in (0, 1]

whose zero at 1/tau cancels the delay's phase lag to first order: arg L(j w) =
atan(w tau) - atan(g w tau) ~ (1 - g) w tau for w tau << 1, against the delay's w tau;
|L(j w)| = sqrt((1 + w^2 tau^2) / (1 + g^2 w^2 tau^2)) rises towards 1/g. It is
discretized by the bilinear transform at the control period h:

    y_k = [(1 + 2 tau/h) u_k + (1 - 2 tau/h) u_(k-1) - (1 - 2 g tau/h) y_(k-1)] / (1 + 2 g tau/h)

started at rest on its first input (y_0 = u_0). With `relative_velocity` (paper model)
it leads the delayed relative velocity, F = c(s(t)) L[vr(. - tau)](t); with `command`
it leads the two velocities the law sees (positions pass unchanged), so the command
released tau later is the law on led velocities, vr = L[x2'] - L[x1']. The initial
command is unchanged. With tau = 0 both compensations are inactive (nothing to
compensate: the plain path runs).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from skyhook_common.errors import ParameterError
from skyhook_common.quarter_car_model import rk4_period
from skyhook_common.vehicle import QuarterCarParams

COMPENSATIONS = ('none', 'predictor', 'phase_lead')
PREDICTOR_ROADS = ('zero', 'held')
PREDICTOR_DAMPER_MODES = ('force', 'semi_active')

#: the controller's parameter names -> CompensationConfig fields
PARAMETER_FIELDS = {'compensation': 'kind', 'compensation_road': 'road',
                    'compensation_damper_mode': 'damper_mode', 'compensation_substeps': 'substeps',
                    'phase_lead_pole_ratio': 'lead_pole_ratio'}

_COEFF_CACHE_SIZE = 64
_ZERO_STATE = (0.0, 0.0, 0.0, 0.0)


def _no_road(t_s):
    return 0.0, 0.0


def _unit_road(t_s):
    return 1.0, 0.0


def _ramp_road(t_s):
    return t_s, 1.0


@dataclass(frozen=True)
class CompensationConfig:
    """Which delay compensation the controller runs, and its settings.

    Attributes:
        kind: 'none' (default), 'predictor' or 'phase_lead' (see the module docstring).
        road: the predictor's road over the delay: 'zero' (velocity 0, displacement held
            at its estimate) or 'held' (velocity held at its estimate).
        damper_mode: how the predictor's model applies a command; must be the plant's
            damper_mode: 'force' (held force) or 'semi_active' (held coefficient F/vr).
        substeps: RK4 sub-steps per period of the predictor's model (the plant's substeps).
        lead_pole_ratio: g of the phase lead (1 + tau s)/(1 + g tau s), in (0, 1].
    """

    kind: str = 'none'
    road: str = 'zero'
    damper_mode: str = 'force'
    substeps: int = 2
    lead_pole_ratio: float = 0.1

    def __post_init__(self):
        for name, value, choices in (('compensation', self.kind, COMPENSATIONS),
                                     ('compensation_road', self.road, PREDICTOR_ROADS),
                                     ('compensation_damper_mode', self.damper_mode, PREDICTOR_DAMPER_MODES)):
            if value not in choices:
                raise ParameterError(name, value, f"must be one of {', '.join(choices)}")
        if isinstance(self.substeps, bool) or int(self.substeps) != self.substeps or self.substeps < 1:
            raise ParameterError('compensation_substeps', self.substeps, 'must be a whole number >= 1')
        object.__setattr__(self, 'substeps', int(self.substeps))
        g = self.lead_pole_ratio
        if isinstance(g, bool) or not isinstance(g, (int, float)) or not 0.0 < g <= 1.0:
            raise ParameterError('phase_lead_pole_ratio', g, 'must be within (0, 1]')
        object.__setattr__(self, 'lead_pole_ratio', float(g))

    @classmethod
    def from_parameters(cls, values: Mapping) -> CompensationConfig:
        """The configuration of the controller's parameter values (missing names: defaults)."""
        return cls(**{field: values[name] for name, field in PARAMETER_FIELDS.items() if name in values})

    @property
    def enabled(self) -> bool:
        return self.kind != 'none'

    def describe(self) -> str:
        """One line: 'none', 'predictor(road=zero, damper_mode=force, substeps=2)' or 'phase_lead(g=0.1)'."""
        if self.kind == 'predictor':
            return f'predictor(road={self.road}, damper_mode={self.damper_mode}, substeps={self.substeps})'
        if self.kind == 'phase_lead':
            return f'phase_lead(g={self.lead_pole_ratio:g})'
        return 'none'

    def check(self, delay) -> None:
        """Refuse a combination with the delay configuration that the compensation cannot serve.

        Raises:
            ParameterError('compensation', ...): the predictor with delay_applies_to
                relative_velocity, or with delay jitter or drops.
        """
        if self.kind != 'predictor':
            return
        if delay.applies_to != 'command':
            raise ParameterError('compensation', self.kind,
                                 f"needs delay_applies_to 'command' (with '{delay.applies_to}' the law already "
                                 "switches on the current state and only the force's relative velocity is "
                                 "delayed); use 'phase_lead' for the paper's model")
        if delay.jitter_periods or delay.drop_probability:
            raise ParameterError('compensation', self.kind,
                                 'cannot run with delay_jitter_s or delay_drop_probability: it assumes every '
                                 'command acts exactly tau after its state')


class PhaseLead:
    """The first-order lead (1 + tau s)/(1 + g tau s), bilinear at h, on one signal.

    Args:
        tau_s: the delay to compensate, s (>= 0).
        period_s: the control period h, s.
        pole_ratio: g in (0, 1].
    """

    def __init__(self, tau_s: float, period_s: float, pole_ratio: float):
        a0 = 1.0 + 2.0 * pole_ratio * tau_s / period_s
        self.b0 = (1.0 + 2.0 * tau_s / period_s) / a0
        self.b1 = (1.0 - 2.0 * tau_s / period_s) / a0
        self.a1 = (1.0 - 2.0 * pole_ratio * tau_s / period_s) / a0
        self._u = None
        self._y = 0.0

    def reset(self) -> None:
        self._u = None

    def __call__(self, u: float) -> float:
        """The lead's output for the next input sample."""
        previous = self._u
        if previous is None:
            y = u
        else:
            y = self.b0 * u + self.b1 * previous - self.a1 * self._y
        self._u = u
        self._y = y
        return y


class StatePredictor:
    """The state at t_k + tau from the state at t_k, the queued commands and a road assumption.

    Used by ControllerCore (command delay model): `observe` each measured state (road
    estimate), `predict` the state at the acting time, `acted` with the answer sent and
    the entry queued. See the module docstring for the model and the road estimate.

    Args:
        vehicle: vehicle parameters (the model's).
        period_ns: control period h, ns.
        delay_periods: n = tau / h (>= 1).
        config: the compensation configuration (road, damper_mode, substeps).
        initial_coeff: the coefficient of the controller's initial command (N s/m).
        fast: use the precomputed linear maps where they apply: in force mode the n-period
            map once the queue is full; in semi_active mode one period's map per held
            coefficient (`coeff_map`).
    Attributes:
        road_m, road_velocity_mps: the current road estimates r_k, v_k.
        last_prediction: the last predicted state (x1, x1', x2, x2') at t_k + tau.
        fast_predictions, stepped_predictions: how many predictions took each path.
        mapped_periods: semi_active: periods stepped by a coefficient's map.
        use_coeff_maps: semi_active: step by the coefficients' maps (False: rk4_period
            every period, the reference the maps are checked against).
    """

    def __init__(self, vehicle: QuarterCarParams, period_ns: int, delay_periods: int, config: CompensationConfig,
                 initial_coeff: float, fast: bool = True):
        if delay_periods < 1:
            raise ValueError(f'delay_periods = {delay_periods} must be >= 1')
        self.vehicle = vehicle
        self.period_ns = int(period_ns)
        self.h = self.period_ns * 1e-9
        self.n = int(delay_periods)
        self.substeps = config.substeps
        self.held = config.road == 'held'
        self.force_mode = config.damper_mode == 'force'
        self.initial_coeff = float(initial_coeff)
        self.c_min = vehicle.c_min
        self.c_max = vehicle.c_max
        self._road_response: dict[float, tuple[float, float]] = {}
        self._fast = bool(fast) and self.force_mode
        self._coeff_maps: dict[float, tuple] = {}
        self.use_coeff_maps = bool(fast) and not self.force_mode
        if self.force_mode:
            self._build_force_maps()
        self.reset()

    # -- set-up -------------------------------------------------------------------------
    def _period(self, state, road, force=0.0, coeff=0.0, t0_s=0.0):
        return rk4_period(self.vehicle, state, t0_s, self.h, self.substeps, road, force, coeff)

    def road_response(self, coeff: float) -> tuple[float, float]:
        """(U1, lambda): the wheel velocity after one period from rest for a unit road, and
        lambda = the same for the ramp road (t, 1) over U1, with a held coefficient."""
        cached = self._road_response.get(coeff)
        if cached is None:
            unit = self._period(_ZERO_STATE, _unit_road, 0.0, coeff)[1]
            ramp = self._period(_ZERO_STATE, _ramp_road, 0.0, coeff)[1]
            cached = (unit, ramp / unit)
            if len(self._road_response) < _COEFF_CACHE_SIZE:
                self._road_response[coeff] = cached
        return cached

    def _build_force_maps(self) -> None:
        """One period's linear map in force mode, and the n-period prediction matrices."""
        n = self.n
        phi = np.array([self._period(tuple(float(i == j) for i in range(4)), _no_road) for j in range(4)]).T
        gamma_force = np.array(self._period(_ZERO_STATE, _no_road, 1.0))
        unit = np.array(self._period(_ZERO_STATE, _unit_road))
        ramp = np.array(self._period(_ZERO_STATE, _ramp_road))
        self._phi_v1 = tuple(phi[1].tolist())
        self._gamma_force_v1 = float(gamma_force[1])
        # powers phi^m, m = 0 .. n
        powers = [np.eye(4)]
        for _ in range(n):
            powers.append(phi @ powers[-1])
        # the prediction is one product: map @ [x1, x1', x2, x2', r_k, v_k, F_k ... F_(k+n-1)]
        # (state: phi^n; road r over every period: sum phi^(n-1-j) U; road velocity, t - t_k
        # from t_k on, period j sees j h + (t - t_j); force over period j: phi^(n-1-j) Gamma_F)
        road_map = sum(powers[n - 1 - j] @ unit for j in range(n))
        road_velocity_map = sum(powers[n - 1 - j] @ (j * self.h * unit + ramp) for j in range(n))
        force_map = np.column_stack([powers[n - 1 - j] @ gamma_force for j in range(n)])
        self._map = np.hstack([powers[n], road_map[:, None], road_velocity_map[:, None], force_map])
        self._z = np.zeros(6 + n)           # the vector it multiplies; its last n: the queued forces
        self._out = np.zeros(4)

    def coeff_map(self, coeff: float) -> tuple | None:
        """One period's map with the coefficient held, 4 rows of 6: [x1, x1', x2, x2', height, velocity] -> state.

        The period's road is height + velocity (t - t_j); the map is rk4_period's (linear
        in the state and the road), columns built once per coefficient value and kept for
        up to _COEFF_CACHE_SIZE values (an on-off law holds a few); None beyond them.
        """
        cached = self._coeff_maps.get(coeff)
        if cached is None and len(self._coeff_maps) < _COEFF_CACHE_SIZE:
            columns = [self._period(tuple(float(i == j) for i in range(4)), _no_road, 0.0, coeff) for j in range(4)]
            columns += [self._period(_ZERO_STATE, _unit_road, 0.0, coeff),
                        self._period(_ZERO_STATE, _ramp_road, 0.0, coeff)]
            cached = self._coeff_maps[coeff] = tuple(tuple(row) for row in np.array(columns).T.tolist())
        return cached

    def reset(self) -> None:
        """A new run: no previous state, road estimates 0."""
        self.road_m = 0.0
        self.road_velocity_mps = 0.0
        self.last_prediction = None
        self.fast_predictions = 0
        self.stepped_predictions = 0
        self.mapped_periods = 0
        self._previous = None           # (stamp, state, held force, held coefficient) of the last period
        self._previous_q = None         # (q_(k-1), lambda_(k-1)) for the held road
        self._plant_coeff = self.c_min  # the semi-active plant's held coefficient (PlantCore starts at c_min)
        self._run = 0                   # consecutive pushes on the h grid, ending with the last one
        self._last_push_ns = None
        if self.force_mode:
            self._z[:] = 0.0

    # -- per step -----------------------------------------------------------------------
    def hold(self, force_n: float, vr_mps: float, coeff: float) -> tuple[float, float]:
        """(held force, held coefficient) the plant applies for a command, as PlantCore.damper_hold."""
        if self.force_mode:
            return force_n, 0.0
        if vr_mps:
            c = force_n / vr_mps
            coeff = self.c_min if c < self.c_min else (self.c_max if c > self.c_max else c)
        return 0.0, coeff

    def observe(self, stamp_ns: int, state) -> None:
        """Update the road estimates from the state measured at stamp_ns (see the docstring)."""
        previous = self._previous
        if previous is None or stamp_ns - previous[0] != self.period_ns:
            self._previous_q = None
            return
        _, x_prev, force, coeff = previous
        period_map = None if self.force_mode or not self.use_coeff_maps else self.coeff_map(coeff)
        if self.force_mode:
            row = self._phi_v1
            free_v1 = (row[0] * x_prev[0] + row[1] * x_prev[1] + row[2] * x_prev[2] + row[3] * x_prev[3]
                       + self._gamma_force_v1 * force)
        elif period_map is not None:
            row = period_map[1]
            free_v1 = row[0] * x_prev[0] + row[1] * x_prev[1] + row[2] * x_prev[2] + row[3] * x_prev[3]
        else:
            free_v1 = self._period(x_prev, _no_road, force, coeff)[1]
        unit, lam = self.road_response(coeff)
        q = (state[1] - free_v1) / unit
        if not self.held:
            self.road_m = q
            return
        last = self._previous_q
        self._previous_q = (q, lam)
        if last is None:
            self.road_m, self.road_velocity_mps = q, 0.0
            return
        v = (q - last[0]) / (self.h + lam - last[1])
        self.road_velocity_mps = v
        self.road_m = q + v * (self.h - lam)

    def predict(self, stamp_ns: int, state, released, pending) -> tuple[float, float, float, float]:
        """The state at stamp_ns + n h.

        Args:
            stamp_ns: the measured state's stamp t_k.
            state: (x1, x1', x2, x2') at t_k.
            released: the command (F, vr) answering this state, or None (initial command).
            pending: the delay queue's (due ns, (F, vr)) entries still to be released, in order.
        """
        if (self._fast and released is not None and self._run >= self.n
                and stamp_ns - self._last_push_ns == self.period_ns):
            self.fast_predictions += 1
            z = self._z
            z[0:4] = state
            z[4] = self.road_m
            z[5] = self.road_velocity_mps
            prediction = tuple(np.dot(self._map, z, out=self._out).tolist())
        else:
            self.stepped_predictions += 1
            prediction = self._predict_stepwise(stamp_ns, state, released, pending)
        self.last_prediction = prediction
        return prediction

    def _predict_stepwise(self, stamp_ns, state, released, pending):
        r, v = self.road_m, self.road_velocity_mps
        if self.held:
            def road(t_s):
                return r + v * t_s, v
        else:
            def road(t_s):
                return r, 0.0
        h, period_ns, c_init = self.h, self.period_ns, self.initial_coeff
        x = tuple(state)
        coeff = self._plant_coeff
        current = released
        entries = iter(pending)
        upcoming = next(entries, None)
        for j in range(self.n):
            if j:
                t_ns = stamp_ns + j * period_ns
                while upcoming is not None and upcoming[0] <= t_ns:
                    current = upcoming[1]
                    upcoming = next(entries, None)
            if current is None:
                vr = x[3] - x[1]
                force, vr_cmd = c_init * vr, vr
            else:
                force, vr_cmd = current
            force, coeff = self.hold(force, vr_cmd, coeff)
            period_map = self.coeff_map(coeff) if self.use_coeff_maps else None
            if period_map is None:
                x = rk4_period(self.vehicle, x, j * h, h, self.substeps, road, force, coeff)
            else:
                self.mapped_periods += 1
                x1, v1, x2, v2 = x
                height = r + v * j * h if self.held else r
                velocity = v if self.held else 0.0
                a, b, c, d = period_map
                x = (a[0] * x1 + a[1] * v1 + a[2] * x2 + a[3] * v2 + a[4] * height + a[5] * velocity,
                     b[0] * x1 + b[1] * v1 + b[2] * x2 + b[3] * v2 + b[4] * height + b[5] * velocity,
                     c[0] * x1 + c[1] * v1 + c[2] * x2 + c[3] * v2 + c[4] * height + c[5] * velocity,
                     d[0] * x1 + d[1] * v1 + d[2] * x2 + d[3] * v2 + d[4] * height + d[5] * velocity)
        return x

    def acted(self, stamp_ns: int, state, answer, entry) -> None:
        """Record the answer sent for the state at stamp_ns and the entry queued for it."""
        force, coeff = self.hold(answer[0], answer[1], self._plant_coeff)
        self._plant_coeff = coeff
        self._previous = (stamp_ns, state, force, coeff)
        last = self._last_push_ns
        self._run = self._run + 1 if last is not None and stamp_ns - last == self.period_ns else 1
        self._last_push_ns = stamp_ns
        if self.force_mode:             # the queued forces, oldest first: shift in the new one
            z = self._z
            z[6:-1] = z[7:]
            z[-1] = entry[0]
