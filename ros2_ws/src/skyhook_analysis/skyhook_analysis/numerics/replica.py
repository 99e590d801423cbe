"""The discretized closed loop the live rig runs, simulated offline step by step (no rclpy).

Same code as the live rig, in the same order: the road sampled at the road node's
stamps into a RoadSampleBuffer (cubic Hermite), PlantCore (control period h, RK4
sub-steps, damper held over the period, damper_hold for the plant's damper mode) and
ControllerCore (the same law and transport-delay queue as the controller node). So a
lockstep run of the rig and `simulate` with the same parameters give the same floats,
state by state; the tests and the live analysis compare against it.

    result = simulate(QuarterCarParams(), PlantConfig(), HarmonicRoad(freq_hz=1.3), 20.0,
                      law=make_law('skyhook_on_off', vehicle), delay=DelayConfig(tau_s=0.01))
    result.body_transmissibility(1.3, 0.01, t_start_s=15.0, t_end_s=20.0)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from skyhook_common.delay_models import delay_model_name
from skyhook_common.errors import ParameterError, require_positive
from skyhook_common.stamps import NS_PER_S
from skyhook_common.vehicle import QuarterCarParams
from skyhook_controller.compensation import CompensationConfig
from skyhook_controller.controller_core import ControllerCore
from skyhook_controller.delay_queue import DelayConfig
from skyhook_controller.laws import Law, law_class
from skyhook_plant.plant_core import PlantConfig, PlantCore, RoadSampleBuffer
from skyhook_plant.plant_loop import PlantLoop


@dataclass(frozen=True)
class SteadyAmplitude:
    """Steady amplitude of a signal over a window of whole excitation cycles.

    Attributes:
        first_harmonic: amplitude of the least-squares fit a cos + b sin + offset.
        half_peak_to_peak: (max - min) / 2 over the window (the paper's max measure, on
            the sampled signal).
        cycles: whole cycles in the window.
        residual_rms: rms of what the first harmonic leaves (0 for a pure harmonic).
    """

    first_harmonic: float
    half_peak_to_peak: float
    cycles: int
    residual_rms: float


def steady_amplitude(t_s, x, freq_hz: float, t_end_s: float, window_s: float) -> SteadyAmplitude:
    """Amplitude of x at freq_hz over the whole cycles of [t_end_s - window_s, t_end_s).

    Args:
        t_s: sample times, s (1-D).
        x: samples, same shape.
        freq_hz: excitation frequency, Hz (> 0).
        t_end_s: end of the window, s.
        window_s: window length, s (at least one cycle).
    Raises:
        ParameterError: the window holds no whole cycle or no samples.
    """
    require_positive('freq_hz', freq_hz)
    t_s = np.asarray(t_s, dtype=float)
    x = np.asarray(x, dtype=float)
    cycles = math.floor(window_s * freq_hz + 1e-9)
    if cycles < 1:
        raise ParameterError('window_s', window_s, f'must hold at least one cycle of {freq_hz} Hz')
    t_start = t_end_s - cycles / freq_hz
    mask = (t_s >= t_start - 1e-12) & (t_s < t_end_s - 1e-12)
    if mask.sum() < 4:
        raise ParameterError('window_s', window_s, 'holds fewer than 4 samples')
    tw, xw = t_s[mask], x[mask]
    w = 2.0 * math.pi * freq_hz
    basis = np.column_stack([np.cos(w * tw), np.sin(w * tw), np.ones_like(tw)])
    coeffs, *_ = np.linalg.lstsq(basis, xw, rcond=None)
    residual = xw - basis @ coeffs
    return SteadyAmplitude(first_harmonic=float(math.hypot(coeffs[0], coeffs[1])),
                           half_peak_to_peak=float(0.5 * (xw.max() - xw.min())),
                           cycles=cycles, residual_rms=float(np.sqrt(np.mean(residual**2))))


@dataclass(frozen=True)
class DiscreteRigResult:
    """One offline closed-loop run.

    Attributes:
        stamps_ns: state stamps k h, ns, shape (n + 1,).
        states: (x1 m, x1' m/s, x2 m, x2' m/s) at each stamp, shape (n + 1, 4).
        commands: (F N, vr m/s) the controller sent answering state k, shape (n, 2)
            (zeros in the plant's passive mode, which has no controller).
        damper_force_n: damper force acting at the start of period k, shape (n,).
        delay_model: 'paper', 'force', 'coefficient', 'passive', or
            '<delay_applies_to>+<damper_mode>' for a combination with no name.
        law: the law's description ('' in passive mode).
        tau_effective_s: the delay that ran, s (0 in passive mode).
        initial_commands: commands sent while the delay queue filled.
    """

    stamps_ns: np.ndarray
    states: np.ndarray
    commands: np.ndarray
    damper_force_n: np.ndarray
    delay_model: str
    law: str
    tau_effective_s: float
    initial_commands: int

    @property
    def t_s(self) -> np.ndarray:
        return self.stamps_ns * 1e-9

    def body_transmissibility(self, freq_hz: float, amplitude_m: float, t_end_s: float,
                              window_s: float) -> SteadyAmplitude:
        """Steady body amplitude / road amplitude over [t_end_s - window_s, t_end_s)."""
        a = steady_amplitude(self.t_s, self.states[:, 2], freq_hz, t_end_s, window_s)
        return SteadyAmplitude(a.first_harmonic / amplitude_m, a.half_peak_to_peak / amplitude_m, a.cycles,
                               a.residual_rms / amplitude_m)


def road_sample_arrays(profile, last_stamp_ns: int, sample_period_ns: int):
    """The road node's samples up to last_stamp_ns as arrays: stamps (ns), x_in (m), v_in (m/s).

    Sampled as road_node does (numpy on the stamp grid, stamps * 1e-9 s), so the values
    are the floats the live plant buffers.
    """
    count = last_stamp_ns // sample_period_ns + 1
    if math.isfinite(profile.duration_s):
        count = min(count, math.floor(profile.duration_s * NS_PER_S / sample_period_ns) + 1)
    stamps = np.arange(count, dtype=np.int64) * sample_period_ns
    x, v = profile.sample(stamps * 1e-9)
    return stamps, np.atleast_1d(x), np.atleast_1d(v)


def road_samples(profile, last_stamp_ns: int, sample_period_ns: int):
    """road_sample_arrays as lists of Python numbers (what the plant's road buffer takes)."""
    return tuple(a.tolist() for a in road_sample_arrays(profile, last_stamp_ns, sample_period_ns))


def simulate(vehicle: QuarterCarParams, plant: PlantConfig, profile, duration_s: float, law: Law | None = None,
             delay: DelayConfig | None = None, initial_state=(0.0, 0.0, 0.0, 0.0),
             road_sample_period_s: float | None = None,
             compensation: CompensationConfig | None = None) -> DiscreteRigResult:
    """Run the discretized closed loop for duration_s of sim time.

    Args:
        vehicle: vehicle parameters (plant and controller share them, as one YAML does).
        plant: the plant's discretization and damper mode.
        profile: road profile (skyhook_plant.road), sampled like the road node.
        duration_s: sim time, s: n = round(duration_s / h) steps, states 0..n.
        law: the control law (not used in the plant's passive mode).
        delay: the controller's delay (default DelayConfig with the plant's period).
        initial_state: (x1, x1', x2, x2') at t = 0.
        road_sample_period_s: road node's sample_period_s (default: the control period).
        compensation: the controller's delay compensation (default none).
    Returns:
        DiscreteRigResult.
    Raises:
        ParameterError: inconsistent periods, a missing law, or a road that ends early.
    """
    period_ns = plant.period_ns
    steps = round(require_positive('duration_s', duration_s) * NS_PER_S / period_ns)
    sample_ns = period_ns if road_sample_period_s is None else round(
        require_positive('sample_period_s', road_sample_period_s) * NS_PER_S)
    passive = plant.damper_mode == 'passive'
    core = None
    if not passive:
        if law is None:
            raise ParameterError('law', None, f"is needed with damper_mode '{plant.damper_mode}'")
        delay = delay or DelayConfig(period_s=plant.period_s)
        if delay.period_ns != period_ns:
            raise ParameterError('period_s', delay.period_s,
                                 f"controller's period must equal the plant's ({plant.period_s} s)")
        core = ControllerCore(law, vehicle, delay, compensation=compensation)

    buffer = RoadSampleBuffer()
    for stamp, x, v in zip(*road_samples(profile, steps * period_ns, sample_ns)):
        buffer.append(stamp, x, v)
    if buffer.last_stamp_ns is None or buffer.last_stamp_ns < steps * period_ns:
        raise ParameterError('duration_s', duration_s, f'must not exceed the road ({profile.duration_s} s)')

    car = PlantCore(vehicle, plant, initial_state)
    replica = _InProcessRig(car, core, steps)
    loop = PlantLoop(car, replica, _NO_STOP, road=buffer, needs_command=core is not None)
    loop.run(steps * period_ns)

    if passive:
        model, law_name, tau_s, initial = 'passive', '', 0.0, 0
    else:
        try:
            model = delay_model_name(delay.applies_to, plant.damper_mode)
        except ParameterError:
            model = f'{delay.applies_to}+{plant.damper_mode}'
        law_name, tau_s, initial = law.describe(), delay.effective_tau_s, core.initial_commands
    return DiscreteRigResult(stamps_ns=np.arange(steps + 1, dtype=np.int64) * period_ns, states=replica.states,
                             commands=replica.commands, damper_force_n=replica.forces, delay_model=model, law=law_name,
                             tau_effective_s=tau_s, initial_commands=initial)


class _NoStop:
    """The replica runs to its end: no stop request ever comes."""

    signal_name = ''

    def __bool__(self) -> bool:
        return False


_NO_STOP = _NoStop()


class _InProcessRig:
    """The replica's PlantTransport: the controller core answers each state in this process.

    The plant loop is the live plant's own (plant_loop.PlantLoop); the road is in the
    buffer before the run and every state gets its answer at once, so the loop never
    waits, and the states, commands and applied forces are recorded step by step.
    """

    def __init__(self, car: PlantCore, controller: ControllerCore | None, steps: int):
        self._car = car
        self._controller = controller
        self._answer = None
        self.states = np.empty((steps + 1, 4))
        self.commands = np.zeros((steps, 2))
        self.forces = np.empty(steps)

    def publish_state(self, t_ns: int, state: tuple, with_clock: bool) -> None:
        k = self._car.step_index
        self.states[k] = state
        if k:
            self.forces[k - 1] = self._car.applied_force_n
        if self._controller is not None and k < len(self.commands):   # the final state needs no answer
            force, vr = self._controller.step(t_ns, *state)
            self.commands[k] = force, vr
            self._answer = (t_ns, force, vr)

    def take_command(self):
        answer, self._answer = self._answer, None
        return answer

    def take_road(self, road) -> None:
        pass

    def road_source_gone(self) -> bool:
        return False

    def resend_state(self, t_ns: int) -> None:
        raise AssertionError('the replica answers every state at once')

    def wait_road(self, timeout_s: float) -> None:
        raise AssertionError('the replica\'s road is buffered before the run')

    def wait_command(self, timeout_s: float) -> None:
        raise AssertionError('the replica answers every state at once')

    def publish_signals(self, t_ns: int, signals) -> None:
        pass

    def reject(self, topic: str, reason: str, stamp_ns: int) -> None:
        raise AssertionError(f'the replica rejected its own {topic} ({reason})')

    def report(self, event: str, t_ns: int) -> None:
        raise AssertionError(f'the replica reported {event} at {t_ns} ns')

    def housekeeping(self) -> None:
        pass


@dataclass(frozen=True)
class RigSetup:
    """What `simulate` needs besides the road, built from the nodes' parameters."""

    vehicle: QuarterCarParams
    plant: PlantConfig
    law: Law | None
    delay: DelayConfig | None
    compensation: CompensationConfig | None = None

    def simulate(self, profile, duration_s: float, initial_state=(0.0, 0.0, 0.0, 0.0),
                 road_sample_period_s: float | None = None) -> DiscreteRigResult:
        """`simulate` with this set-up."""
        return simulate(self.vehicle, self.plant, profile, duration_s, law=self.law, delay=self.delay,
                        initial_state=initial_state, road_sample_period_s=road_sample_period_s,
                        compensation=self.compensation)


def setup_from_parameters(parameters: dict) -> RigSetup:
    """The offline rig of a live one, from its nodes' parameter values (one YAML's names).

    Args:
        parameters: name -> value as the plant and the controller read them (the vehicle
            m1 ... zeta_max, period_s, substeps, damper_mode, passive_zeta, fallback_zeta,
            law and its parameters, tau_s, delay_applies_to, initial_command, delay_*,
            compensation*, phase_lead_pole_ratio);
            missing names take the nodes' defaults, other names are ignored.
    Raises:
        ParameterError: a value is invalid (named as the node would name it).
    """
    vehicle = QuarterCarParams(**{k: parameters[k] for k in QuarterCarParams.field_names() if k in parameters})
    plant_names = ('period_s', 'substeps', 'damper_mode', 'passive_zeta', 'fallback_zeta')
    plant = PlantConfig(**{k: parameters[k] for k in plant_names if k in parameters})
    if plant.damper_mode == 'passive':
        return RigSetup(vehicle, plant, None, None)
    cls = law_class(parameters.get('law', 'skyhook_on_off'))
    law = cls(vehicle, **{k: parameters[k] for k in cls.parameters if k in parameters})
    delay_names = {'tau_s': 'tau_s', 'period_s': 'period_s', 'delay_applies_to': 'applies_to',
                   'initial_command': 'initial_command', 'delay_jitter_s': 'jitter_s',
                   'delay_drop_probability': 'drop_probability', 'delay_seed': 'seed'}
    delay = DelayConfig(**{field: parameters[name] for name, field in delay_names.items() if name in parameters})
    return RigSetup(vehicle, plant, law, delay, CompensationConfig.from_parameters(parameters))
