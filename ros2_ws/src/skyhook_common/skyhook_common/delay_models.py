"""The rig's delay models: the one table of their names (controller, plant, analysis, launch).

A delay model is what the controller's `delay_applies_to` and the plant's `damper_mode`
run together (docs/design.md, "Transport delay"):

    paper        relative_velocity + force:        F(t) = c(s(t)) vr(t - tau)   (paper eq. 3)
    force        command + force:                  F(t) = c(s(t - tau)) vr(t - tau)
    coefficient  command + semi_active:            F(t) = c(s(t - tau)) vr(t)

`passive` runs no controller: the plant's fixed damper.
"""

from __future__ import annotations

from skyhook_common.errors import ParameterError

#: delay model -> (controller delay_applies_to, plant damper_mode)
DELAY_MODELS = {
    'paper': ('relative_velocity', 'force'),
    'force': ('command', 'force'),
    'coefficient': ('command', 'semi_active'),
}
PASSIVE = 'passive'
#: every model the rig runs, the delayed ones first
MODEL_NAMES = (*DELAY_MODELS, PASSIVE)


def delay_model_name(delay_applies_to: str, damper_mode: str) -> str:
    """Name of the delay model a controller/plant combination runs: paper, force or coefficient.

    Raises:
        ParameterError: a combination that is none of the three (e.g. relative_velocity
            with a semi_active plant, or a passive plant).
    """
    for name, combination in DELAY_MODELS.items():
        if combination == (delay_applies_to, damper_mode):
            return name
    allowed = '; '.join(f'{a} + {m} = {n}' for n, (a, m) in DELAY_MODELS.items())
    raise ParameterError('delay_applies_to', f'{delay_applies_to} with damper_mode {damper_mode}',
                         f'must be one of: {allowed}')


def model_settings(name: str) -> tuple[str | None, str]:
    """(controller delay_applies_to or None, plant damper_mode) of a model in MODEL_NAMES."""
    if name == PASSIVE:
        return None, 'passive'
    try:
        return DELAY_MODELS[name]
    except KeyError:
        raise ParameterError('delay_model', name, f"must be one of {', '.join(MODEL_NAMES)}") from None
