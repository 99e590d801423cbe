"""Offline numerics of the on-off skyhook with a time delay, usable with no ROS at all.

- `models`: the delay models and damper laws the numerics share;
- `averaging`: first-order averaging, steady states, slow-flow stability;
- `dde`: the delayed system by the method of steps (the paper's dde23 reference) and
  Floquet multipliers of its periodic orbits;
- `stability`: averaging, Floquet and from-rest verdicts at a (tau, f) point or over a map;
- `replica`: the offline replica of the live rig (plant core + controller core, step for step);
- `discrete_loop`: the replica's loop compiled (the same floats at h, fast at h / d).

Names load on first use, so importing one module does not compile the DDE kernel.
"""

import importlib

_EXPORTS = {
    'DamperLaw': 'models', 'validate_frequencies': 'models',
    'AveragingResult': 'averaging', 'predict_transmissibility': 'averaging', 'solve_steady_state': 'averaging',
    'sweep_tau': 'averaging',
    'DdeOptions': 'dde', 'DdeResult': 'dde', 'FloquetResult': 'dde', 'floquet_multipliers': 'dde',
    'simulate_dde_batch': 'dde', 'step_halving_check': 'dde',
    'StabilityOptions': 'stability', 'StabilityVerdicts': 'stability', 'stability_map': 'stability',
    'stability_point': 'stability', 'stability_row': 'stability',
    'DiscreteRigResult': 'replica', 'RigSetup': 'replica', 'setup_from_parameters': 'replica', 'simulate': 'replica',
    'CompiledRun': 'discrete_loop', 'simulate_compiled': 'discrete_loop',
}
__all__ = sorted(_EXPORTS)


def __getattr__(name):
    if name in _EXPORTS:
        return getattr(importlib.import_module(f'{__name__}.{_EXPORTS[name]}'), name)
    raise AttributeError(f'module {__name__!r} has no attribute {name!r}')
