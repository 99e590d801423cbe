"""Semi-active damper control laws (plain module, no rclpy).

A law turns one plant state into a damper coefficient (N s/m) or a damper force (N).
Every law here is a small object built from the vehicle parameters and its own
documented parameters:

    law = make_law('skyhook_on_off', vehicle)
    c = law.command(t_ns, x1, v1, x2, v2)        # N s/m, law.output == 'coefficient'

Sign conventions are the paper's (eq. 1): x1 wheel, x2 body, upward positive,
vr = x2' - x1' the relative (stroke) velocity, F = c vr the damper force on the body
(the force on the wheel is +F). A semi-active damper can only dissipate, so every law
here returns a coefficient within [c_min, c_max] of the vehicle.

Adding a law: subclass `Law` (set `name`, `output`, `parameters` and implement
`command`), then register it with `@register_law`, or expose it through the entry-point
group `skyhook_controller.laws` of your own package, or name it as 'module:Class'.
The controller node finds it by its name without any change to the node.
"""

from __future__ import annotations

import importlib
from importlib.metadata import entry_points
from typing import ClassVar

import numpy as np

from skyhook_common.errors import ParameterError, require_non_negative
from skyhook_common.vehicle import QuarterCarParams

ENTRY_POINT_GROUP = 'skyhook_controller.laws'
OUTPUTS = ('coefficient', 'force')


def skyhook_on_off_coefficient(body_velocity_mps, relative_velocity_mps, c_min, c_max):
    """On-off skyhook (paper eq. 2, Karnopp 1974): the damper coefficient, N s/m.

    c = c_max when x2' (x2' - x1') >= 0, else c_min.

    Args:
        body_velocity_mps: x2', m/s.
        relative_velocity_mps: vr = x2' - x1', m/s.
        c_min, c_max: soft and hard damper coefficients, N s/m.
    """
    return np.where(np.asarray(body_velocity_mps) * relative_velocity_mps >= 0.0, c_max, c_min)


class Law:
    """Base of every control law.

    Class attributes a law sets:
        name: the name the node's `law` parameter selects it by.
        output: 'coefficient' (command returns c, N s/m; the controller sends F = c vr)
            or 'force' (command returns F, N). Only coefficient laws can run with the
            paper's delay model (`delay_applies_to: relative_velocity`).
        parameters: the law's own parameters and their defaults (name -> float); the
            node declares them as ROS parameters of the same names.

    Args:
        vehicle: vehicle parameters (c_min, c_max, m2, w2 ... come from here).
        **values: the law's parameters (names from `parameters`; missing ones default).
    Raises:
        ParameterError: an unknown parameter name or a value outside its range.
    """

    name: ClassVar[str] = ''
    output: ClassVar[str] = 'coefficient'
    parameters: ClassVar[dict[str, float]] = {}

    def __init__(self, vehicle: QuarterCarParams, **values):
        for key in values:
            if key not in self.parameters:
                allowed = ', '.join(self.parameters) or 'none'
                raise ParameterError(key, values[key], f"is not a parameter of law '{self.name}' (it has: {allowed})")
        self.vehicle = vehicle
        self.c_min = vehicle.c_min
        self.c_max = vehicle.c_max
        self.values = {key: float(values.get(key, default)) for key, default in self.parameters.items()}

    def reset(self) -> None:
        """Forget any history (laws with memory override this)."""

    def command(self, t_ns: int, x1: float, v1: float, x2: float, v2: float) -> float:
        """The law's output for the state at t_ns: coefficient (N s/m) or force (N)."""
        raise NotImplementedError

    def describe(self) -> str:
        """One line naming the law and its parameter values."""
        inner = ', '.join(f'{k}={v:g}' for k, v in self.values.items())
        return f'{self.name}({inner})' if inner else self.name


_REGISTRY: dict[str, type[Law]] = {}


def register_law(cls: type[Law]) -> type[Law]:
    """Class decorator: make a Law subclass selectable by its `name`.

    Raises:
        ValueError: the class has no name, a bad output, or the name is taken.
    """
    if not cls.name:
        raise ValueError(f'{cls.__qualname__} has no name')
    if cls.output not in OUTPUTS:
        raise ValueError(f"{cls.__qualname__}.output = {cls.output!r}, must be one of {', '.join(OUTPUTS)}")
    if cls.name in _REGISTRY and _REGISTRY[cls.name] is not cls:
        raise ValueError(f"a law named '{cls.name}' is registered already ({_REGISTRY[cls.name].__qualname__})")
    _REGISTRY[cls.name] = cls
    return cls


def law_names() -> tuple[str, ...]:
    """Names of the registered laws (built-in and registered so far)."""
    return tuple(_REGISTRY)


def law_class(name: str) -> type[Law]:
    """The Law class selected by `name`.

    Looks in the registry, then the entry-point group `skyhook_controller.laws`, then
    treats 'package.module:ClassName' as an import path.

    Raises:
        ParameterError('law', ...): no law of that name.
    """
    if name in _REGISTRY:
        return _REGISTRY[name]
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        if ep.name == name:
            return _check_law_class(name, ep.load())
    if ':' in name:
        module_name, _, attr = name.partition(':')
        try:
            return _check_law_class(name, getattr(importlib.import_module(module_name), attr))
        except (ImportError, AttributeError) as err:
            raise ParameterError('law', name, f'cannot be imported ({err})') from None
    raise ParameterError('law', name, f"must be one of {', '.join(law_names())}, an entry point of "
                         f"'{ENTRY_POINT_GROUP}' or 'module:Class'")


def _check_law_class(name: str, cls) -> type[Law]:
    if not (isinstance(cls, type) and issubclass(cls, Law)) or cls.output not in OUTPUTS:
        raise ParameterError('law', name, 'must name a subclass of skyhook_controller.laws.Law')
    return cls


def make_law(name: str, vehicle: QuarterCarParams, **values) -> Law:
    """Build the law `name` for `vehicle` with its parameters (see `law_class`)."""
    return law_class(name)(vehicle, **values)


def _ratio(law: Law, key: str) -> float:
    return require_non_negative(key, law.values[key])


def _clip(c: float, c_min: float, c_max: float) -> float:
    return c_min if c < c_min else (c_max if c > c_max else c)


@register_law
class Passive(Law):
    """Passive damper: a fixed coefficient c = 2 passive_zeta m2 w2.

    Parameters:
        passive_zeta: damping ratio of the fixed damper (>= 0, default 0.15, the paper's
            zeta_max). Not clipped to [c_min, c_max]: a passive reference may lie outside.
    """

    name = 'passive'
    parameters = {'passive_zeta': 0.15}

    def __init__(self, vehicle, **values):
        super().__init__(vehicle, **values)
        self.coefficient = vehicle.damping_from_ratio(_ratio(self, 'passive_zeta'))

    def command(self, t_ns, x1, v1, x2, v2):
        return self.coefficient


@register_law
class SkyhookOnOff(Law):
    """On-off skyhook, the paper's eq. 2: c_max if x2' (x2' - x1') >= 0, else c_min.

    No parameters of its own: c_min and c_max come from the vehicle's zeta_min and
    zeta_max (paper defaults 0.001 and 0.15). The comparison is `>=`, as printed.
    """

    name = 'skyhook_on_off'

    def command(self, t_ns, x1, v1, x2, v2):
        return self.c_max if v2 * (v2 - v1) >= 0.0 else self.c_min


@register_law
class SkyhookContinuous(Law):
    """Continuous (clipped) skyhook: the passive damper closest to the ideal skyhook.

    The ideal skyhook force is F_sky = c_sky x2' with c_sky = 2 sky_zeta m2 w2. Where
    x2' vr > 0 the damper can produce it, c = clip(c_sky x2' / vr, c_min, c_max);
    elsewhere (and at vr = 0) c = c_min.

    Parameters:
        sky_zeta: skyhook gain as a damping ratio (>= 0, default 0.15).
    """

    name = 'skyhook_continuous'
    parameters = {'sky_zeta': 0.15}

    def __init__(self, vehicle, **values):
        super().__init__(vehicle, **values)
        self.c_sky = vehicle.damping_from_ratio(_ratio(self, 'sky_zeta'))

    def command(self, t_ns, x1, v1, x2, v2):
        vr = v2 - v1
        if v2 * vr > 0.0:
            return _clip(self.c_sky * v2 / vr, self.c_min, self.c_max)
        return self.c_min


@register_law
class GroundhookOnOff(Law):
    """On-off groundhook (Valasek 1997): damps the wheel to the ground.

    The ideal groundhook force on the wheel is -c_gnd x1'; the damper pushes the wheel
    with +c vr, so it can help where -x1' vr >= 0: c = c_max there, else c_min.
    No parameters of its own (c_min, c_max from the vehicle).
    """

    name = 'groundhook_on_off'

    def command(self, t_ns, x1, v1, x2, v2):
        return self.c_max if -v1 * (v2 - v1) >= 0.0 else self.c_min


@register_law
class HybridSkyGround(Law):
    """Hybrid skyhook-groundhook (Ahmadian): a blend of the two ideal forces, clipped.

    sigma_sky = x2' where x2' vr > 0 (else 0), sigma_gnd = -x1' where -x1' vr > 0
    (else 0); desired force F_d = alpha c_sky sigma_sky + (1 - alpha) c_gnd sigma_gnd
    (same sign as vr), c = clip(F_d / vr, c_min, c_max), c_min at vr = 0.
    alpha = 1 is the continuous skyhook, alpha = 0 the continuous groundhook.

    Parameters:
        hybrid_alpha: blend, in [0, 1] (default 0.5).
        sky_zeta: skyhook gain as a damping ratio, c_sky = 2 sky_zeta m2 w2 (>= 0, 0.15).
        ground_zeta: groundhook gain as a damping ratio of the same form (>= 0, 0.15).
    """

    name = 'hybrid'
    parameters = {'hybrid_alpha': 0.5, 'sky_zeta': 0.15, 'ground_zeta': 0.15}

    def __init__(self, vehicle, **values):
        super().__init__(vehicle, **values)
        alpha = self.values['hybrid_alpha']
        if not 0.0 <= alpha <= 1.0:
            raise ParameterError('hybrid_alpha', alpha, 'must be within [0, 1]')
        self.sky_gain = alpha * vehicle.damping_from_ratio(_ratio(self, 'sky_zeta'))
        self.ground_gain = (1.0 - alpha) * vehicle.damping_from_ratio(_ratio(self, 'ground_zeta'))

    def command(self, t_ns, x1, v1, x2, v2):
        vr = v2 - v1
        if vr == 0.0:
            return self.c_min
        desired = 0.0
        if v2 * vr > 0.0:
            desired += self.sky_gain * v2
        if -v1 * vr > 0.0:
            desired -= self.ground_gain * v1
        return _clip(desired / vr, self.c_min, self.c_max)


@register_law
class AccelerationDrivenDamper(Law):
    """Acceleration-driven damper, ADD (Savaresi et al. 2005): c_max if x2'' vr > 0, else c_min.

    The damper force on the body (-c vr / m2 in x2'') then opposes the body
    acceleration, which is what minimizes it. The controller answers /plant/state only,
    so x2'' is estimated from consecutive states by the backward difference
    (x2'_k - x2'_(k-1)) / (t_k - t_(k-1)): it lags the true acceleration by half a
    control period. At the first state (no previous one) the estimate is 0, which
    gives c_min. `reset()` forgets the previous state.
    No parameters of its own (c_min, c_max from the vehicle).
    """

    name = 'add'

    def __init__(self, vehicle, **values):
        super().__init__(vehicle, **values)
        self._last_t_ns = None
        self._last_v2 = 0.0

    def reset(self):
        self._last_t_ns = None
        self._last_v2 = 0.0

    def body_acceleration_estimate(self, t_ns: int, v2: float) -> float:
        """Backward-difference x2'' (m/s^2) at t_ns; updates the stored previous state."""
        last_t = self._last_t_ns
        accel = 0.0 if last_t is None or t_ns <= last_t else (v2 - self._last_v2) / ((t_ns - last_t) * 1e-9)
        self._last_t_ns = t_ns
        self._last_v2 = v2
        return accel

    def command(self, t_ns, x1, v1, x2, v2):
        accel = self.body_acceleration_estimate(t_ns, v2)
        return self.c_max if accel * (v2 - v1) > 0.0 else self.c_min

