"""The parameters of the road node and the plant node (declared, checked and documented from here)."""

from __future__ import annotations

from skyhook_common.parameters import Parameter, ParameterSpec, dataclass_parameters
from skyhook_common.realtime import RT_PARAMETERS
from skyhook_common.topics import (
    CLOCK,
    DWELL_VERDICT,
    OBSERVER_PROGRESS,
    PLANT_SIGNALS,
    PLANT_STATE,
    RIG_QOS_DEPTH,
    ROAD_PROFILE,
)
from skyhook_common.vehicle import VEHICLE_PARAMETERS

from .plant_core import DAMPER_MODES
from .road import PROFILE_KINDS

PLANT_MODES = ('lockstep', 'realtime')
ON_COMMAND_TIMEOUT = ('fallback', 'stop')
POSITIVE = {'minimum': 0.0, 'exclusive_minimum': True}
NON_NEGATIVE = {'minimum': 0.0}

PLANT = ParameterSpec('plant', [
    *VEHICLE_PARAMETERS,
    Parameter('period_s', 0.001, 'control period h', 's', **POSITIVE, checked_by='whole ns'),
    Parameter('substeps', 2, 'RK4 sub-steps per control period', minimum=1),
    Parameter('damper_mode', 'force', 'force: apply F as commanded; semi_active: apply c = F / vr to the current '
              'stroke within [c_min, c_max]; passive: no controller, fixed passive_zeta', choices=DAMPER_MODES),
    Parameter('passive_zeta', 0.15, "damping ratio of the fixed damper in 'passive' mode", **NON_NEGATIVE),
    Parameter('fallback_zeta', 0.15, 'fail-safe damping ratio when commands stop', **NON_NEGATIVE, read_only=False),
    Parameter('mode', 'lockstep', 'lockstep: wait for the command answering each state; realtime: paced by the '
              'wall clock', choices=PLANT_MODES),
    Parameter('rate_factor', 1.0, 'realtime only: sim seconds per wall second', **POSITIVE),
    Parameter('duration_s', 0.0, 'sim time to run (0 = until the road ends)', 's', **NON_NEGATIVE),
    Parameter('clock_every_n', 1, f'publish {CLOCK} every n-th step', minimum=1),
    Parameter('publish_signals', True, f'publish {PLANT_SIGNALS} every step'),
    Parameter('command_timeout_s', 1.0, 'wall time to wait for a command before falling back', 's', **POSITIVE,
              read_only=False),
    Parameter('first_command_timeout_s', 30.0, 'lockstep: wall time to wait for the answer to a run\'s first state '
              'before falling back (DDS may still be matching the controller\'s command writer to this plant)', 's',
              **POSITIVE),
    Parameter('command_resend_s', 0.5, 'lockstep: re-send the first state after this wall time without an answer '
              '(0 = never); a controller\'s command writer can match this plant after the plant matched it', 's',
              **NON_NEGATIVE),
    Parameter('on_command_timeout', 'fallback', 'fallback: carry on with fallback_zeta; stop: exit with code 3',
              choices=ON_COMMAND_TIMEOUT),
    Parameter('road_timeout_s', 10.0, 'wall time to wait for road samples (longer than a road node\'s 5 s exit '
              'flush)', 's', **POSITIVE),
    Parameter('startup_timeout_s', 30.0, 'wall time to wait for road, controller and subscribers', 's', **POSITIVE),
    Parameter('min_state_subscribers', -1, f'subscribers of {PLANT_STATE} to wait for before step 0 (-1: 1 with a '
              'controller, 0 passive)', minimum=-1),
    Parameter('min_clock_subscribers', 0, f'subscribers of {CLOCK} to wait for before step 0 (each reader is '
              f'matched on its own: one that also reads {PLANT_STATE} may still miss the first clocks)', minimum=0),
    Parameter('min_signals_subscribers', 0, f'subscribers of {PLANT_SIGNALS} to wait for before step 0 (ignored '
              'with publish_signals false)', minimum=0),
    Parameter('realtime_command_wait', 0.5, 'realtime only: fraction of the period to wait for the command '
              'answering the state', minimum=0.0, maximum=1.0, exclusive_maximum=True),
    Parameter('initial_state', (0.0, 0.0, 0.0, 0.0), "initial [x1 m, x1' m/s, x2 m, x2' m/s]",
              checked_by='4 finite numbers'),
    Parameter('summary_file', '', 'write a JSON run summary here at exit ("" = none)'),
    Parameter('history_depth', RIG_QOS_DEPTH, f'history of the {PLANT_STATE}, {PLANT_SIGNALS} and {CLOCK} writers: '
              'how many messages a reader may fall behind before it loses one', minimum=1),
    Parameter('observer_max_lag_s', 10.0, 'back-pressure, by the observers\' ' + OBSERVER_PROGRESS + ' reports. '
              'lockstep: hold while the slowest observer is more than this sim time behind; realtime: report '
              'it (0 = off; at most half of history_depth periods, less is used)', 's', **NON_NEGATIVE),
    Parameter('observer_stall_timeout_s', 30.0, 'stop waiting for an observer that reported no progress for this '
              'wall time (it may have died; counted as a stall)', 's', **POSITIVE),
    *RT_PARAMETERS,
])

PROFILE_DESCRIPTIONS = {
    'amplitude_m': Parameter('', 0.0, 'road amplitude b', 'm', **POSITIVE),
    'freq_hz': Parameter('', 0.0, 'excitation frequency', 'Hz', **POSITIVE),
    'duration_s': Parameter('', 0.0, 'length of the road', 's', **NON_NEGATIVE),
    'freqs_hz': Parameter('', 0.0, 'stepped sine: the frequencies', 'Hz', **POSITIVE),
    'dwell_s': Parameter('', 0.0, 'stepped sine: dwell per frequency (one value or one per frequency)', 's',
                         **POSITIVE),
    'end_when_measured': Parameter('', False, 'stepped sine: end each dwell once the live analysis has measured it '
                                   f'({DWELL_VERDICT}); dwell_s are then the longest dwells'),
    'measured_lead_s': Parameter('', 0.0, 'stepped sine, end_when_measured: a dwell ends this long after the road '
                                 'cycle at which it was measured, and the road runs at most this far ahead of the '
                                 'verdicts', 's', **POSITIVE),
    'f0_hz': Parameter('', 0.0, 'chirp: start frequency', 'Hz', **POSITIVE),
    'f1_hz': Parameter('', 0.0, 'chirp: end frequency', 'Hz', **POSITIVE),
    'sweep_s': Parameter('', 0.0, 'chirp: sweep time', 's', **POSITIVE),
    'method': Parameter('', '', 'chirp: frequency law', choices=('linear', 'log')),
    'road_class': Parameter('', '', 'ISO 8608 road class', choices=tuple('ABCDEFGH')),
    'speed_mps': Parameter('', 0.0, 'vehicle speed', 'm/s', **POSITIVE),
    'seed': 'random phase seed',
    'n_min_cycles_per_m': Parameter('', 0.0, 'ISO 8608: lowest spatial frequency', 'cycles/m', **POSITIVE),
    'n_max_cycles_per_m': Parameter('', 0.0, 'ISO 8608: highest spatial frequency', 'cycles/m', **POSITIVE),
    'n_waves': Parameter('', 0, 'ISO 8608: number of cosines', minimum=1),
    'height_m': Parameter('', 0.0, 'bump height', 'm'),
    'length_m': Parameter('', 0.0, 'bump length', 'm', **POSITIVE),
    'start_s': Parameter('', 0.0, 'bump: time the wheel reaches it', 's', **NON_NEGATIVE),
}

ROAD = ParameterSpec('road', [
    Parameter('profile', 'harmonic', 'road profile; its parameters are the group of the same name',
              choices=tuple(PROFILE_KINDS)),
    *(p for name, cls in PROFILE_KINDS.items()
      for p in dataclass_parameters(cls, PROFILE_DESCRIPTIONS, prefix=f'{name}.', checked_by='checked by the profile')),
    Parameter('sample_period_s', 0.001, 'road sample spacing', 's', **POSITIVE, checked_by='whole ns'),
    Parameter('preview_s', 0.5, f'how far ahead of {CLOCK} to publish', 's', **POSITIVE),
    Parameter('min_subscribers', 1, f'subscribers of {ROAD_PROFILE} to wait for before publishing', minimum=0),
    Parameter('startup_timeout_s', 30.0, 'wall time to wait for subscribers', 's', **POSITIVE),
    Parameter('clock_silent_timeout_s', 10.0, f'exit (code 0) when {CLOCK} has not advanced for this long during a '
              'run (0 = never)', 's', **NON_NEGATIVE),
    *RT_PARAMETERS,
])
