"""The vehicle's parameters (paper Tables 1 and 2): the object plant, controller and analysis share.

The equations that use them are in skyhook_common.quarter_car_model (re-exported with the
rest of the model by skyhook_plant.quarter_car); a controller needs the parameters
(c_min, c_max, masses) and, for its state predictor, the equations, so both live in the
common package, where it can import them without the plant.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np

from skyhook_common.errors import ParameterError, require_non_negative, require_positive
from skyhook_common.parameters import Parameter

GRAVITY_MPS2 = 9.80665


@dataclass(frozen=True)
class QuarterCarParams:
    """Vehicle parameters, defaults from the paper's Tables 1 and 2.

    Damping is given as ratios, as in the paper (with zeta = c / (2 m w), the paper's
    printed zeta = 2 m w / c being inverted): c1 = 2 zeta1 m1 w1,
    c2 = 2 zeta m2 w2 with w1 = sqrt(k1/m1), w2 = sqrt(k2/m2).

    Attributes:
        m1: wheel (unsprung) mass, kg.
        m2: quarter body (sprung) mass, kg.
        k1: tyre stiffness, N/m.
        k2: suspension spring stiffness, N/m.
        zeta1: tyre damping ratio, c1 = 2 zeta1 m1 w1.
        zeta_min: damping ratio of the damper's soft setting (c_min).
        zeta_max: damping ratio of the damper's hard setting (c_max).
    """

    m1: float = 36.0
    m2: float = 240.0
    k1: float = 160_000.0
    k2: float = 16_000.0
    zeta1: float = 0.03
    zeta_min: float = 0.001
    zeta_max: float = 0.15
    c1: float = field(init=False, repr=False)
    c_min: float = field(init=False, repr=False)
    c_max: float = field(init=False, repr=False)

    def __post_init__(self):
        for name in ('m1', 'm2', 'k1', 'k2'):
            object.__setattr__(self, name, require_positive(name, getattr(self, name)))
        for name in ('zeta1', 'zeta_min', 'zeta_max'):
            object.__setattr__(self, name, require_non_negative(name, getattr(self, name)))
        if self.zeta_min > self.zeta_max:
            raise ParameterError('zeta_min', self.zeta_min,
                                 f'must be <= zeta_max = {self.zeta_max}')
        object.__setattr__(self, 'c1', 2.0 * self.zeta1 * self.m1 * self.w1)
        object.__setattr__(self, 'c_min', self.damping_from_ratio(self.zeta_min))
        object.__setattr__(self, 'c_max', self.damping_from_ratio(self.zeta_max))

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        """Names of the constructor arguments (the user-settable parameters)."""
        return tuple(f.name for f in fields(cls) if f.init)

    @property
    def w1(self) -> float:
        """Tyre natural frequency sqrt(k1/m1), rad/s."""
        return math.sqrt(self.k1 / self.m1)

    @property
    def w2(self) -> float:
        """Body natural frequency sqrt(k2/m2), rad/s."""
        return math.sqrt(self.k2 / self.m2)

    @property
    def static_tyre_load_n(self) -> float:
        """Static tyre load (m1 + m2) g, N: the reference for relative dynamic load."""
        return (self.m1 + self.m2) * GRAVITY_MPS2

    def damping_from_ratio(self, zeta: float) -> float:
        """Damper coefficient c = 2 zeta m2 w2 (N s/m) for a suspension damping ratio."""
        return 2.0 * zeta * self.m2 * self.w2

    def ratio_from_damping(self, c_ns_per_m: float) -> float:
        """Suspension damping ratio zeta = c / (2 m2 w2) of a damper coefficient (N s/m)."""
        return c_ns_per_m / (2.0 * self.m2 * self.w2)

    def undamped_mode_frequencies_hz(self) -> tuple[float, float]:
        """Coupled undamped natural frequencies (body, wheel hop), Hz."""
        stiffness = np.array([[self.k1 + self.k2, -self.k2], [-self.k2, self.k2]])
        mass = np.array([self.m1, self.m2])
        scaled = stiffness / np.sqrt(np.outer(mass, mass))
        w_squared = np.sort(np.linalg.eigvalsh(scaled))
        body, wheel = np.sqrt(w_squared) / (2.0 * math.pi)
        return float(body), float(wheel)


#: The vehicle's ROS parameters (paper defaults), declared by every node that needs the car.
VEHICLE_PARAMETERS = (
    Parameter('m1', 36.0, 'wheel (unsprung) mass', 'kg', minimum=0.0, exclusive_minimum=True),
    Parameter('m2', 240.0, 'quarter body (sprung) mass', 'kg', minimum=0.0, exclusive_minimum=True),
    Parameter('k1', 160_000.0, 'tyre stiffness', 'N/m', minimum=0.0, exclusive_minimum=True),
    Parameter('k2', 16_000.0, 'suspension spring stiffness', 'N/m', minimum=0.0, exclusive_minimum=True),
    Parameter('zeta1', 0.03, 'tyre damping ratio, c1 = 2 zeta1 m1 w1', minimum=0.0),
    Parameter('zeta_min', 0.001, 'soft damper setting as a damping ratio, c_min = 2 zeta_min m2 w2', minimum=0.0,
              checked_by='<= zeta_max'),
    Parameter('zeta_max', 0.15, 'hard damper setting as a damping ratio, c_max = 2 zeta_max m2 w2', minimum=0.0),
)


def vehicle_from(values: dict) -> QuarterCarParams:
    """The vehicle of a node's checked parameter values (see VEHICLE_PARAMETERS)."""
    return QuarterCarParams(**{name: values[name] for name in QuarterCarParams.field_names()})
