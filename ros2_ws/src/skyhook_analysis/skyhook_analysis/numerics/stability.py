"""Stability verdicts of the delayed on-off skyhook at one (tau, f) point or over a map.

Each verdict states three answers, each from its own method:

- averaging: the largest real part of the averaged slow flow's eigenvalues about the
  averaged steady state (the paper's Figs. 5 and 6);
- floquet: local stability of the periodic orbit of the full delayed system (its
  largest Floquet multiplier, at the step h and at h/2, and whether the two agree);
- from_rest: the fate of the response from rest (direct simulation of the delayed
  system): 'periodic', 'bounded' (not periodic, but bounded) or 'growing', with its
  first-harmonic transmissibility where it is periodic.

A law may carry the controller's delay compensation (`compensation=`, a
skyhook_controller.compensation.CompensationConfig: the predictor with delay model
'force', the phase lead with every delay model): the averaging is given the law with it,
and the Floquet and from-rest verdicts are those of the compensated delayed system
(numerics/dde.py, which states how each compensator is modelled in continuous time).

A locally stable orbit need not attract the rest start (its basin may not hold it), so
the last two can differ and both are stated. The orbit Floquet linearizes is the one
the rest start settles onto when it settles (then a multiplier outside the unit circle
would contradict the simulation: `consistent` says it did not happen), else the one
the passive start settles onto, else one found by shooting.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from skyhook_analysis.numerics.averaging import solve_steady_state
from skyhook_analysis.numerics.dde import DdeOptions, floquet_multipliers
from skyhook_analysis.numerics.models import DELAY_MODELS, DamperLaw, validate_frequencies, validate_road_amplitude
from skyhook_common.errors import ParameterError, require_non_negative, require_positive
from skyhook_common.vehicle import QuarterCarParams
from skyhook_controller.compensation import CompensationConfig

OUTCOMES = ('periodic', 'bounded', 'growing')
#: A response that is not periodic is 'growing' once its state exceeds this many times
#: the road's scale (b, b w): the system is homogeneous in (state, b), so a bounded
#: response stays of the order of b, and an unstable one grows exponentially past any bound.
GROWING_AMPLITUDE = 1e3


@dataclass(frozen=True)
class StabilityOptions:
    """How the verdicts are computed.

    Attributes:
        dde: discretization of the delayed numerics (protocol and initial are set here).
        from_rest_duration_s: longest simulation from rest, s: a response that has not
            settled by then is 'bounded' or 'growing'.
        half_step: also compute the Floquet multipliers at h/2 (the convergence check).
    """

    dde: DdeOptions = field(default_factory=DdeOptions)
    from_rest_duration_s: float = 300.0
    half_step: bool = True

    def __post_init__(self):
        require_positive('from_rest_duration_s', self.from_rest_duration_s)


@dataclass
class StabilityVerdicts:
    """Verdicts over a batch of points (arrays of one shape: (n,) or (n_tau, n_freq)).

    `compensation` describes the law's delay compensation ('none' for the plain law).
    """

    model: str
    tau_s: np.ndarray
    freq_hz: np.ndarray
    road_amplitude_m: float
    averaging_max_real_eig_per_s: np.ndarray
    averaging_stable: np.ndarray
    averaging_converged: np.ndarray
    averaging_transmissibility: np.ndarray
    floquet_max_modulus: np.ndarray
    floquet_max_modulus_half_step: np.ndarray
    floquet_converged: np.ndarray
    floquet_orbit: np.ndarray
    from_rest_outcome: np.ndarray
    from_rest_transmissibility_h1: np.ndarray
    messages: list = field(default_factory=list)
    compensation: str = 'none'

    @property
    def floquet_stable(self) -> np.ndarray:
        """True where the orbit is locally stable (max |mu| < 1 at h; False where no orbit)."""
        return self.floquet_max_modulus < 1.0

    @property
    def orbit_found(self) -> np.ndarray:
        return np.isfinite(self.floquet_max_modulus)

    @property
    def consistent(self) -> np.ndarray:
        """False where the rest start settles onto an orbit that Floquet calls unstable."""
        return ~((self.floquet_orbit == 'rest') & (self.floquet_max_modulus > 1.0))

    @property
    def averaging_wrong(self) -> np.ndarray:
        """Averaging's verdict on the orbit contradicts the full system's.

        Where averaging converged: averaging stable where no periodic orbit was found, or
        its verdict the opposite of a converged Floquet verdict.
        """
        found = self.orbit_found
        sure = found & self.floquet_converged
        return self.averaging_converged & ((self.averaging_stable & ~found)
                                           | (sure & (self.averaging_stable != self.floquet_stable)))

    def point(self, index) -> dict:
        """One point's verdict as the nested dict the CLI prints as JSON."""
        def num(x):
            x = float(x)
            return x if math.isfinite(x) else None

        return {
            'model': self.model, **({'compensation': self.compensation} if self.compensation != 'none' else {}),
            'tau_s': float(self.tau_s[index]), 'freq_hz': float(self.freq_hz[index]),
            'road_amplitude_m': self.road_amplitude_m,
            'averaging': {'max_real_eig_per_s': num(self.averaging_max_real_eig_per_s[index]),
                          'stable': bool(self.averaging_stable[index]),
                          'converged': bool(self.averaging_converged[index]),
                          'transmissibility': num(self.averaging_transmissibility[index])},
            'floquet': {'max_modulus': num(self.floquet_max_modulus[index]),
                        'max_modulus_half_step': num(self.floquet_max_modulus_half_step[index]),
                        'stable': bool(self.floquet_stable[index]),
                        'converged': bool(self.floquet_converged[index]),
                        'orbit': str(self.floquet_orbit[index])},
            'from_rest': {'outcome': str(self.from_rest_outcome[index]),
                          'transmissibility_h1': num(self.from_rest_transmissibility_h1[index])},
            'consistent': bool(self.consistent[index]),
            'averaging_wrong': bool(self.averaging_wrong[index]),
        }

    def as_columns(self) -> dict:
        """Flat columns (one row a point) for CSV output."""
        return {
            'tau_s': self.tau_s.ravel(), 'freq_hz': self.freq_hz.ravel(),
            'averaging_max_real_eig_per_s': self.averaging_max_real_eig_per_s.ravel(),
            'averaging_stable': self.averaging_stable.ravel().astype(int),
            'averaging_converged': self.averaging_converged.ravel().astype(int),
            'averaging_transmissibility': self.averaging_transmissibility.ravel(),
            'floquet_max_modulus': self.floquet_max_modulus.ravel(),
            'floquet_max_modulus_half_step': self.floquet_max_modulus_half_step.ravel(),
            'floquet_stable': self.floquet_stable.ravel().astype(int),
            'floquet_converged': self.floquet_converged.ravel().astype(int),
            'floquet_orbit': self.floquet_orbit.ravel(),
            'from_rest_outcome': self.from_rest_outcome.ravel(),
            'from_rest_transmissibility_h1': self.from_rest_transmissibility_h1.ravel(),
            'consistent': self.consistent.ravel().astype(int),
            'averaging_wrong': self.averaging_wrong.ravel().astype(int),
        }


#: The columns of stability_row, in order.
ROW_COLUMNS = ('averaging_max_real_eig_per_s', 'averaging_stable', 'averaging_converged',
               'averaging_transmissibility', 'floquet_max_modulus', 'floquet_max_modulus_half_step',
               'floquet_converged', 'floquet_orbit', 'from_rest_outcome', 'from_rest_transmissibility_h1')


def stability_row(params: QuarterCarParams, law: DamperLaw, freqs, b: float,
                  options: StabilityOptions) -> tuple[dict, list]:
    """Verdict arrays at one delay over a batch of frequencies, and their messages.

    The per-point computation of every stability map (stability_map here, the campaign
    runner's stability points): the averaging is continued along the frequencies in the
    given order, the Floquet and from-rest verdicts of a frequency do not depend on the
    rest of the batch. The law's compensation, if any, goes to all three.
    """
    avg = solve_steady_state(params, law, freqs, b)
    dde = DdeOptions(**{**options.dde.__dict__, 'max_duration_s': options.from_rest_duration_s,
                        'min_duration_s': min(options.dde.min_duration_s, options.from_rest_duration_s)})
    floq = floquet_multipliers(params, law, freqs, b, dde, initial='rest', half_step=options.half_step)
    rest = floq.start
    w = 2.0 * math.pi * freqs
    size = np.max(np.abs(rest.final_state) / (b * np.stack([np.ones_like(w), w, np.ones_like(w), w], axis=1)),
                  axis=1)
    grows = rest.diverged | ~(size < GROWING_AMPLITUDE)
    outcome = np.where(rest.periodic, 'periodic', np.where(grows, 'growing', 'bounded')).astype(object)
    messages = list(avg.messages) + list(floq.messages)
    inconsistent = (floq.orbit_source == 'rest') & (floq.max_modulus > 1.0)
    for i in np.flatnonzero(inconsistent):
        messages.append(f'{freqs[i]:g} Hz: the rest start settles onto an orbit Floquet calls '
                        f'unstable (max |mu| = {floq.max_modulus[i]:.4g}): a numerical defect')
    return {
        'averaging_max_real_eig_per_s': avg.max_real_eigenvalue, 'averaging_stable': avg.stable,
        'averaging_converged': avg.converged, 'averaging_transmissibility': avg.transmissibility,
        'floquet_max_modulus': floq.max_modulus, 'floquet_max_modulus_half_step': floq.max_modulus_half_step,
        'floquet_converged': floq.converged, 'floquet_orbit': floq.orbit_source,
        'from_rest_outcome': outcome, 'from_rest_transmissibility_h1': rest.transmissibility_h1,
    }, [f'{law.label()}: {m}' for m in messages]


def require_delay_model(name: str, value: str) -> str:
    """Return value if it is one of the delay models (no passive damper), else ParameterError."""
    if value not in DELAY_MODELS:
        raise ParameterError(name, value, f"must be one of {', '.join(DELAY_MODELS)}")
    return value


def _validate_law(model, tau_s, compensation=None):
    return DamperLaw(require_delay_model('model', model), require_non_negative('tau_s', tau_s),
                     compensation=compensation)


def stability_point(params: QuarterCarParams, model: str, tau_s: float, freq_hz: float,
                    road_amplitude_m: float = 0.01, options: StabilityOptions | None = None,
                    compensation: CompensationConfig | None = None) -> dict:
    """The three verdicts at one (tau, f): the nested dict of StabilityVerdicts.point.

    Raises:
        ParameterError: bad model, tau, frequency, amplitude or compensation.
    """
    verdicts = stability_map(params, model, [tau_s], [freq_hz], road_amplitude_m, options,
                             compensation=compensation)
    return {**verdicts.point((0, 0)), 'messages': verdicts.messages}


def stability_map(params: QuarterCarParams, model: str, taus_s, freqs_hz,
                  road_amplitude_m: float = 0.01, options: StabilityOptions | None = None,
                  progress=None, compensation: CompensationConfig | None = None) -> StabilityVerdicts:
    """The three verdicts over the (tau, f) grid: arrays of shape (n_tau, n_freq).

    Each delay's frequencies run as one batch (in parallel, see simulate_dde_batch).

    Args:
        params: vehicle parameters.
        model: delay model ('paper', 'force', 'coefficient').
        taus_s: delays, s (>= 0, non-empty).
        freqs_hz: excitation frequencies, Hz (> 0, non-empty).
        road_amplitude_m: road amplitude b, m (> 0).
        options: StabilityOptions().
        progress: optional callable(done, total, tau_s) after each delay.
        compensation: the controller's delay compensation (None: the plain law; inactive
            at tau = 0).
    Raises:
        ParameterError: bad model, delays, frequencies or amplitude, or a compensation
            the delay model does not allow or the numerics do not model.
    """
    options = options or StabilityOptions()
    taus = np.atleast_1d(np.asarray(taus_s, dtype=float))
    if taus.ndim != 1 or taus.size == 0:
        raise ParameterError('tau_s', list(np.ravel(taus)), 'must be a non-empty list of delays >= 0 s')
    laws = [_validate_law(model, tau, compensation) for tau in taus]
    freqs = validate_frequencies(freqs_hz, 'freq_hz')
    b = validate_road_amplitude(road_amplitude_m)
    rows = []
    messages = []
    for j, law in enumerate(laws):
        row, msg = stability_row(params, law, freqs, b, options)
        rows.append(row)
        messages += msg
        if progress is not None:
            progress(j + 1, taus.size, float(taus[j]))
    cols = {name: np.stack([r[name] for r in rows]) for name in rows[0]}
    tt, ff = np.meshgrid(taus, freqs, indexing='ij')
    described = laws[0].compensation.describe() if laws[0].compensation is not None else 'none'
    return StabilityVerdicts(model=model, compensation=described, tau_s=tt, freq_hz=ff, road_amplitude_m=b,
                             messages=messages, **cols)
