"""Delay models and damper laws shared by the averaging method and the offline numerics.

The rig runs one of three delay models (docs/design.md, "Transport delay"), with the on-off
skyhook switching function s = x2' (x2' - x1') (paper eq. 2), c = c_max if s >= 0 else
c_min, and vr = x2' - x1':

- ``paper``: F(t) = c(s(t)) vr(t - tau)   (paper eq. 3: switching on the current state)
- ``force``: F(t) = c(s(t - tau)) vr(t - tau)   (the whole command delayed)
- ``coefficient``: F(t) = c(s(t - tau)) vr(t)   (a valve acting on the current stroke)

and ``passive``: F = c vr with a constant coefficient. At tau = 0 the three delayed models
coincide (the undelayed on-off law).

A law may carry the controller's delay compensation (skyhook_controller.compensation):
the state predictor (``force``) or the phase lead (every delay model).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from skyhook_common import delay_models
from skyhook_common.errors import ParameterError, require_non_negative, require_positive
from skyhook_controller.compensation import CompensationConfig

DELAY_MODELS = tuple(delay_models.DELAY_MODELS)
ALL_MODELS = delay_models.MODEL_NAMES

#: Integer codes of the models inside the compiled numerics.
MODEL_CODES = {'paper': 0, 'force': 1, 'coefficient': 2, 'passive': 3}


def require_model(name: str, value: str) -> str:
    """Return value if it is one of ALL_MODELS, else raise ParameterError."""
    if value not in ALL_MODELS:
        raise ParameterError(name, value, f"must be one of {', '.join(ALL_MODELS)}")
    return value


@dataclass(frozen=True)
class DamperLaw:
    """Which damper runs: a delay model with its delay, or a passive damper.

    Attributes:
        model: 'paper', 'force', 'coefficient' (on-off skyhook with a transport delay)
            or 'passive'.
        tau_s: transport delay, s (>= 0); ignored by 'passive'.
        passive_zeta: damping ratio of the passive damper (used when model='passive';
            None means the vehicle's zeta_max).
        compensation: the controller's delay compensation; None or kind 'none' is the
            plain law, and it is inactive at tau = 0 (as in the controller).
    """

    model: str = 'paper'
    tau_s: float = 0.01
    passive_zeta: float | None = None
    compensation: CompensationConfig | None = None

    def __post_init__(self):
        require_model('delay_model', self.model)
        object.__setattr__(self, 'tau_s', require_non_negative('tau_s', self.tau_s))
        if self.passive_zeta is not None:
            object.__setattr__(self, 'passive_zeta',
                               require_non_negative('passive_zeta', self.passive_zeta))
        if self.compensation is not None and not self.compensation.enabled:
            object.__setattr__(self, 'compensation', None)
        if self.compensation is not None:
            allowed = {'predictor': ('force',), 'phase_lead': ('paper', 'force', 'coefficient')}[self.compensation.kind]
            if self.model not in allowed:
                raise ParameterError('compensation', self.compensation.kind,
                                     f"is modelled with delay model {' or '.join(allowed)}, not '{self.model}'")

    @property
    def compensated(self) -> CompensationConfig | None:
        """The compensation in effect: None when there is none or tau is 0."""
        return self.compensation if self.tau_s > 0.0 else None

    @property
    def switches_on_current_state(self) -> bool:
        """True when the switching function uses the current (undelayed) state."""
        return self.model == 'paper' or (self.model != 'passive' and self.tau_s == 0.0)

    def passive_coefficient(self, params) -> float:
        """Passive damper coefficient c, N s/m (zeta_max when passive_zeta is None)."""
        zeta = params.zeta_max if self.passive_zeta is None else self.passive_zeta
        return params.damping_from_ratio(zeta)

    def label(self) -> str:
        """Short text for plots and tables."""
        if self.model == 'passive':
            zeta = 'zeta_max' if self.passive_zeta is None else f'zeta={self.passive_zeta:g}'
            return f'passive ({zeta})'
        compensated = f', {self.compensation.describe()}' if self.compensated else ''
        return f'skyhook, delay model {self.model}, tau={self.tau_s * 1e3:g} ms{compensated}'


def validate_frequencies(freqs_hz, name: str = 'freqs_hz') -> np.ndarray:
    """Return freqs_hz as a 1-D float array of finite values > 0, else ParameterError."""
    arr = np.atleast_1d(np.asarray(freqs_hz, dtype=float))
    if arr.ndim != 1 or arr.size == 0:
        raise ParameterError(name, list(np.ravel(arr)), 'must be a non-empty list of frequencies > 0 Hz')
    bad = ~np.isfinite(arr) | (arr <= 0.0)
    if bad.any():
        raise ParameterError(name, float(arr[bad][0]), 'every frequency must be a finite number > 0 Hz')
    return arr


def validate_road_amplitude(b_m: float) -> float:
    """Road amplitude b, m (> 0)."""
    return require_positive('road_amplitude_m', b_m)


def wrap_phase(theta):
    """Phase wrapped to (-pi, pi]."""
    return np.mod(np.asarray(theta) + math.pi, 2.0 * math.pi) - math.pi
