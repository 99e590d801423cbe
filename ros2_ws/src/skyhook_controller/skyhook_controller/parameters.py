"""The controller node's parameters (declared, checked and documented from here).

A law's own parameters come from the law class (`Law.parameters`): the node declares
them after `law` names the class.
"""

from __future__ import annotations

from collections.abc import Mapping
from importlib.metadata import entry_points

from skyhook_common.errors import ParameterError
from skyhook_common.parameters import Parameter, ParameterSpec
from skyhook_common.realtime import RT_PARAMETERS
from skyhook_common.topics import CLOCK, DAMPER_COMMAND, PLANT_STATE
from skyhook_common.vehicle import VEHICLE_PARAMETERS

from .compensation import COMPENSATIONS, PREDICTOR_DAMPER_MODES, PREDICTOR_ROADS
from .delay_queue import DELAY_APPLIES_TO, INITIAL_COMMANDS
from .laws import ENTRY_POINT_GROUP, Law, law_class, law_names

POSITIVE = {'minimum': 0.0, 'exclusive_minimum': True}
NON_NEGATIVE = {'minimum': 0.0}

CONTROLLER = ParameterSpec('controller', [
    *VEHICLE_PARAMETERS,
    Parameter('law', 'skyhook_on_off', 'control law: a registered name, an entry point of skyhook_controller.laws, '
              'or module:Class', checked_by='a known law'),
    Parameter('tau_s', 0.01, 'transport delay (rounded to whole control periods); a change acts on the states after '
              'it, the commands in flight keep their delay', 's', **NON_NEGATIVE, read_only=False),
    Parameter('period_s', 0.001, 'control period h', 's', **POSITIVE, checked_by='whole ns'),
    Parameter('delay_applies_to', 'relative_velocity', 'relative_velocity: the paper\'s model, switching on the '
              'current state; command: the whole command is delayed', choices=DELAY_APPLIES_TO),
    Parameter('initial_command', 'c_min', 'sent until the delay queue has filled', choices=INITIAL_COMMANDS,
              read_only=False),
    Parameter('delay_jitter_s', 0.0, 'robustness tests: extra random delay up to this', 's', **NON_NEGATIVE),
    Parameter('delay_drop_probability', 0.0, 'robustness tests: probability an entry is lost', minimum=0.0,
              maximum=1.0, exclusive_maximum=True),
    Parameter('delay_seed', 0, 'seed of the jitter and drop draws'),
    Parameter('compensation', 'none', 'delay compensation. predictor: the law runs on the state predicted at the '
              'time its command acts, from the plant model, the queued commands and compensation_road '
              '(delay_applies_to command only); phase_lead: the lead (1 + tau s)/(1 + g tau s) on the delayed '
              'relative velocity (relative_velocity) or on the velocities the law sees (command)',
              choices=COMPENSATIONS, checked_by='combination with delay_applies_to'),
    Parameter('compensation_road', 'zero', 'predictor: the road over the delay. zero: velocity 0, height held at '
              'its estimate; held: velocity held at its estimate (both estimated from the measured states)',
              choices=PREDICTOR_ROADS),
    Parameter('compensation_damper_mode', 'force', "predictor: how the plant applies a command; set the plant's "
              'damper_mode', choices=PREDICTOR_DAMPER_MODES),
    Parameter('compensation_substeps', 2, "predictor: RK4 sub-steps per period of its model; set the plant's "
              'substeps', minimum=1),
    Parameter('phase_lead_pole_ratio', 0.1, 'phase_lead: g, the pole 1/(g tau) over the zero 1/tau (gain up to 1/g)',
              minimum=0.0, maximum=1.0, exclusive_minimum=True),
    Parameter('restart_jump_back_s', 1.0, 'a state stamped more than this before the previous one starts a new run',
              's', **POSITIVE),
    Parameter('min_command_subscribers', 1, f'readers of {DAMPER_COMMAND} to be matched before the first command '
              'of a run (the plant, and the recorder and analysis when they run)', minimum=0),
    Parameter('command_match_timeout_s', 10.0, 'wall time to wait for min_command_subscribers before sending anyway',
              's', **POSITIVE),
    Parameter('answer_every_state', False, 'answer every state received, in order (a bag played into the controller '
              'in bursts: regression against the recorded commands); false: newest wins, states that queued '
              'behind a newer one are run through the law and counted as superseded (a realtime plant)'),
    Parameter('diagnostics_period_s', 1.0, 'wall time between /diagnostics messages', 's', **POSITIVE),
    Parameter('measure_state_age', False, f'subscribe {CLOCK} and report the age of the answered states (realtime '
              'plant mode)'),
    Parameter('plant_gone_timeout_s', 2.0, f'exit (code 0) once {PLANT_STATE} has had no publisher for this long '
              'after a run (0 = never)', 's', **NON_NEGATIVE),
    Parameter('plant_silent_timeout_s', 10.0, 'exit (code 0) after a run when no state came for this long: a killed '
              'plant stays discovered until its DDS lease expires (0 = never)', 's', **NON_NEGATIVE),
    *RT_PARAMETERS,
])


def law_parameters(law_name: str, cls: type[Law]) -> ParameterSpec:
    """The parameters of one law (declared by the node once `law` is known)."""
    return ParameterSpec('controller', [Parameter(name, default, f'{law_name} law parameter', read_only=False)
                                        for name, default in cls.parameters.items()])


def declared_names(values: Mapping | None = None) -> frozenset[str]:
    """The names the controller declares: its own and those of the law `values` names.

    Without values, or with a law that cannot be found (the node refuses that itself):
    the parameters of every law known by name (registered or an entry point).
    """
    law = (values or {}).get('law', next(p.default for p in CONTROLLER.parameters if p.name == 'law'))
    if values is not None and isinstance(law, str):
        try:
            return frozenset(CONTROLLER.names) | frozenset(law_class(law).parameters)
        except ParameterError:
            pass
    laws = [*law_names(), *(ep.name for ep in entry_points(group=ENTRY_POINT_GROUP))]
    names = set(CONTROLLER.names)
    for name in laws:
        try:
            names.update(law_class(name).parameters)
        except ParameterError:
            continue
    return frozenset(names)
