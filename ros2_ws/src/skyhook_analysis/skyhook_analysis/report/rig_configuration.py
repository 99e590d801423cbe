"""What the running rig is, from its nodes' parameter values, and what it predicts (no rclpy).

The live analysis node reads the plant's and the controller's ROS parameters (and the
road's, when there is a road node) and builds a `RigConfiguration`: the vehicle, the delay
model the plant/controller combination runs, the effective (rounded) delay, the law.
`Predictions` gives, at any frequency, the first-order averaging prediction for that
model (with the controller's delay compensation, if any) with its stability, and the
exact passive reference.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass

import numpy as np

from skyhook_analysis.numerics.averaging import solve_steady_state
from skyhook_analysis.numerics.models import DamperLaw
from skyhook_common.errors import ParameterError
from skyhook_common.vehicle import QuarterCarParams
from skyhook_controller.compensation import CompensationConfig
from skyhook_plant.quarter_car import passive_transmissibility

#: Laws the averaging method models (the delayed on-off skyhook); others get no prediction.
AVERAGED_LAWS = ('skyhook_on_off',)


@dataclass(frozen=True)
class RigConfiguration:
    """The rig as it runs.

    Attributes:
        parameters: {'plant': {...}, 'controller': {...} or absent, 'road': {...} or absent},
            parameter name -> value as the nodes report them.
        source: where they came from ('nodes', 'topic', 'none').
        dwell_verdicts_ns: the analysis' verdicts of the run, in order (measured-at
            stamps, ns): a road with end_when_measured ended its dwells by them.
        live_changes: the parameter changes made during the run, in order, each
            {'node': 'controller', 'from_ns': first state stamp it acts on, 'values':
            {name: value}}; `parameters` are the start-up values.
    """

    parameters: dict
    source: str = 'nodes'
    dwell_verdicts_ns: tuple = ()
    live_changes: tuple = ()

    def with_live_change(self, node: str, from_ns: int, values: dict) -> RigConfiguration:
        return dataclasses.replace(self, live_changes=(*self.live_changes,
                                                       {'node': node, 'from_ns': int(from_ns), 'values': dict(values)}))

    def changes_before(self, t_ns: float) -> int:
        """How many live changes act on a state stamped t_ns."""
        return sum(1 for change in self.live_changes if change['from_ns'] <= t_ns)

    def after_changes(self, count: int) -> RigConfiguration:
        """The rig as it ran after its first `count` live changes (without the list)."""
        parameters = {node: dict(values) for node, values in self.parameters.items()}
        for change in self.live_changes[:count]:
            parameters.setdefault(change['node'], {}).update(change['values'])
        return dataclasses.replace(self, parameters=parameters, live_changes=())

    def road_profile(self):
        """The road that ran (its dwells ended by the verdicts), None without the road's parameters."""
        road = self.parameters.get('road')
        if not road:
            return None
        from skyhook_plant.road import profile_from_parameters
        return profile_from_parameters(road, self.dwell_verdicts_ns)

    @property
    def plant(self) -> dict:
        return self.parameters.get('plant', {})

    @property
    def controller(self) -> dict | None:
        return self.parameters.get('controller')

    @property
    def known(self) -> bool:
        return bool(self.plant)

    @property
    def vehicle(self) -> QuarterCarParams:
        plant = self.plant
        return QuarterCarParams(**{k: plant[k] for k in QuarterCarParams.field_names() if k in plant})

    @property
    def damper_mode(self) -> str:
        return self.plant.get('damper_mode', 'force')

    @property
    def passive(self) -> bool:
        return self.damper_mode == 'passive' or self.controller is None

    @property
    def law(self) -> str:
        return 'passive' if self.passive else str(self.controller.get('law', 'skyhook_on_off'))

    @property
    def delay_model(self) -> str:
        """'paper', 'force', 'coefficient' or 'passive'.

        Raises:
            ParameterError: the plant/controller combination is none of the three models.
        """
        if self.passive:
            return 'passive'
        from skyhook_common.delay_models import delay_model_name
        return delay_model_name(self.controller.get('delay_applies_to', 'relative_velocity'), self.damper_mode)

    @property
    def compensation(self) -> str:
        """The controller's delay compensation ('none', 'predictor', 'phase_lead')."""
        return 'none' if self.passive else str(self.controller.get('compensation', 'none'))

    @property
    def compensation_config(self) -> CompensationConfig:
        """The controller's delay compensation with its settings (kind 'none' for a passive rig)."""
        return CompensationConfig() if self.passive else CompensationConfig.from_parameters(self.controller)

    @property
    def damper_law(self) -> DamperLaw:
        """The law the continuous-time references model: delay model, effective tau, compensation.

        Raises:
            ParameterError: an invalid combination, or a compensation they do not model.
        """
        if self.passive:
            return DamperLaw(model='passive', passive_zeta=self.passive_zeta)
        return DamperLaw(model=self.delay_model, tau_s=self.effective_tau_s, compensation=self.compensation_config)

    @property
    def tau_s(self) -> float:
        """The configured delay, s (0 for a passive damper)."""
        return 0.0 if self.passive else float(self.controller.get('tau_s', 0.01))

    @property
    def effective_tau_s(self) -> float:
        """The delay the controller's queue realizes: tau rounded to whole control periods, s."""
        if self.passive:
            return 0.0
        from skyhook_controller.delay_queue import DelayConfig
        return DelayConfig(tau_s=self.tau_s, period_s=float(self.controller.get('period_s', 0.001))).effective_tau_s

    @property
    def passive_zeta(self) -> float:
        return float(self.plant.get('passive_zeta', 0.15))

    @property
    def period_s(self) -> float:
        return float(self.plant.get('period_s', 0.001))

    def label(self) -> str:
        """Which model ran, for every plot and table."""
        if not self.known:
            return 'rig configuration unknown (no parameters from the nodes or the bag)'
        if self.passive:
            return f'passive damper, zeta = {self.passive_zeta:g}'
        compensated = ''
        if self.compensation != 'none':
            compensated = f', compensation {self.compensation_config.describe()}'
        return (f'{self.delay_model} delay model, tau = {self.effective_tau_s:g} s (configured {self.tau_s:g} s), '
                f'law {self.law}{compensated}')

    def to_json(self) -> str:
        return json.dumps({'source': self.source, 'parameters': self.parameters,
                           'live_changes': list(self.live_changes)}, sort_keys=True)

    @classmethod
    def from_json(cls, text: str, source: str = 'topic') -> RigConfiguration:
        """Parse what `to_json` wrote.

        Raises:
            ValueError: not a rig configuration document.
        """
        document = json.loads(text)
        if not isinstance(document, dict) or not isinstance(document.get('parameters'), dict):
            raise ValueError('not a rig configuration (expected {"parameters": {...}})')
        changes = document.get('live_changes', [])
        if not isinstance(changes, list) or not all(
                isinstance(c, dict) and isinstance(c.get('from_ns'), int) and isinstance(c.get('values'), dict)
                and isinstance(c.get('node'), str) for c in changes):
            raise ValueError('live_changes must be a list of {"node", "from_ns", "values"}')
        return cls(document['parameters'], source, live_changes=tuple(changes))


@dataclass(frozen=True)
class Prediction:
    """References at one frequency.

    Attributes:
        averaging_ratio: averaging-method transmissibility (NaN when the law is not averaged).
        averaging_stable: all slow-flow eigenvalues in the left half plane.
        averaging_max_real_per_s: largest real part of those eigenvalues, 1/s.
        passive_exact_ratio: exact transmissibility of the passive car at the plant's passive_zeta.
    """

    averaging_ratio: float
    averaging_stable: bool
    averaging_max_real_per_s: float
    passive_exact_ratio: float


class Predictions:
    """Averaging and passive references for one RigConfiguration, frequency by frequency.

    Each frequency's averaging solve is continued from the previous one asked for, so a
    sweep in order costs one root finding per frequency.
    """

    def __init__(self, config: RigConfiguration, road_amplitude_m: float = 0.01):
        self.config = config
        self.vehicle = config.vehicle
        self.road_amplitude_m = road_amplitude_m
        self.reference_c = self.vehicle.damping_from_ratio(config.passive_zeta)
        self.averaged = config.passive or config.law in AVERAGED_LAWS
        self.note = '' if self.averaged else f'no averaging prediction for law {config.law}'
        self.law = config.damper_law
        self._previous: list[float] = []

    def at(self, freq_hz: float) -> Prediction:
        passive = float(passive_transmissibility(self.vehicle, freq_hz, self.reference_c))
        if not self.averaged:
            return Prediction(math.nan, False, math.nan, passive)
        freqs = self._previous[-2:] + [freq_hz]
        result = solve_steady_state(self.vehicle, self.law, freqs, self.road_amplitude_m)
        self._previous.append(freq_hz)
        return Prediction(float(result.transmissibility[-1]), bool(result.stable[-1]),
                          float(result.max_real_eigenvalue[-1]), passive)

    def curve(self, freqs_hz) -> np.ndarray:
        """Averaging transmissibility along freqs_hz (NaN when the law is not averaged)."""
        if not self.averaged:
            return np.full(len(freqs_hz), math.nan)
        return solve_steady_state(self.vehicle, self.law, freqs_hz, self.road_amplitude_m).transmissibility


def relative_difference(value: float, reference: float) -> float:
    """value / reference - 1 (NaN when the reference is 0 or not finite)."""
    if not math.isfinite(reference) or reference == 0.0:
        return math.nan
    return value / reference - 1.0


def dwell_comparison(dwell, prediction: Prediction | None) -> dict:
    """One dwell against its references: topics.TRANSMISSIBILITY_FIELDS, in that order.

    What the analysis node publishes and the report's table starts from. Yes/no stay
    bool (averaging_stable None without a prediction), counts int.
    """
    m = dwell.measurement
    avg = prediction.averaging_ratio if prediction else math.nan
    passive = prediction.passive_exact_ratio if prediction else math.nan
    return {
        'freq_hz': m.freq_hz, 'road_amplitude_m': dwell.road_amplitude_m, 'peak_ratio': m.peak_ratio,
        'harmonic_ratio': m.harmonic_ratio, 'harmonic_phase_rad': m.harmonic_phase_rad,
        'steady': dwell.steady, 'steady_after_s': dwell.steady_after_s, 'cycle_variation': dwell.cycle_variation,
        'window_s': m.window_end_s - m.window_start_s, 'cycles': dwell.cycles,
        'averaging_ratio': avg, 'averaging_stable': bool(prediction.averaging_stable) if prediction else None,
        'averaging_max_real_per_s': prediction.averaging_max_real_per_s if prediction else math.nan,
        'peak_vs_averaging': relative_difference(m.peak_ratio, avg),
        'harmonic_vs_averaging': relative_difference(m.harmonic_ratio, avg),
        'passive_exact_ratio': passive, 'harmonic_vs_passive': relative_difference(m.harmonic_ratio, passive),
        'weighted_body_accel_rms_mps2': dwell.ride.weighted_body_accel_rms_mps2,
        'stroke_rms_m': dwell.ride.stroke_rms_m,
        'dynamic_tyre_load_rms_ratio': dwell.ride.dynamic_tyre_load_rms_ratio,
    }


def configuration_problem(config: RigConfiguration) -> str | None:
    """Why `config` cannot be simulated offline (the replica), or None."""
    if not config.known:
        return config.label()
    try:
        _ = config.vehicle, config.delay_model    # properties that validate
    except ParameterError as err:
        return str(err)
    return None


def theory_problem(config: RigConfiguration) -> str | None:
    """Why the continuous-time references (averaging, the DDE) do not apply to `config`, or None.

    They model the compensation the controller runs (numerics.compensation) where the
    delay model allows; a compensation they do not model gets no prediction, rather than
    the uncompensated law's (which would show the compensation as a gap to theory).
    """
    problem = configuration_problem(config)
    if problem is None:
        try:
            _ = config.damper_law
        except ParameterError as err:
            problem = f'averaging and the DDE do not model this run ({err}); the replica runs it'
    return problem
