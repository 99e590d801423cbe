"""The rig plan: which nodes run, with which merged parameters and which readers to wait for.

One plan serves the project's launcher, `ros2 launch skyhook_bringup rig.launch.py`, the
soak run, the benchmarks, the sample-bag script and the tests, so the rules below are
written once: the node list and start order, `/**` merged into every node section, the
overrides of a run, every name checked against what its node declares (an unknown one
stops the launch before anything starts), the plant's duration from the road, and the
readers each publisher waits for before step 0 (each DDS reader matches each topic on
its own, so every topic a reader needs from step 0 is waited for). The written file holds
each node's declared names only: what it ran with.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from skyhook_common import topics
from skyhook_common.delay_models import model_settings
from skyhook_common.errors import ParameterError
from skyhook_common.parameter_names import (
    closest_name,
    find_unknown,
    is_ros_parameter,
    node_names,
    node_parameter_names,
)
from skyhook_plant.parameters import PLANT as PLANT_PARAMETERS

DEFAULT_CONFIG = 'paper.yaml'
#: the parameter files shipped in skyhook_bringup/config, by name (`--config NAME`)
PRESETS = {'paper': "the paper's rig, the main job (default)",
           'compensation': 'the force delay model at 20 ms with the state predictor, body and wheel-hop bands'}


class LaunchError(RuntimeError):
    """The rig cannot be launched as configured."""


@dataclass(frozen=True)
class NodeSpec:
    """One rig node: package, executable, node name (its section in the parameter file)."""

    package: str
    executable: str
    name: str


ROAD = NodeSpec('skyhook_plant', 'road_node', 'road')
PLANT = NodeSpec('skyhook_plant', 'plant_node', 'plant')
CONTROLLER = NodeSpec('skyhook_controller', 'controller_node', 'controller')
RECORDER = NodeSpec('skyhook_recording', 'recorder_node', 'recorder')
ANALYSIS = NodeSpec('skyhook_analysis', 'analysis_node', 'analysis')
OBSERVERS = (RECORDER, ANALYSIS)
#: the Foxglove live view of a rig that does not record (--live-view --no-record): beside the rig, not of
#: it: no reader count, no back-pressure (a recording rig's recorder serves it: recorder_live_view)
LIVE_VIEW = NodeSpec('skyhook_recording', 'live_view_node', 'live_view')
#: the nodes of the closed loop: the ones --rt-priority puts under SCHED_FIFO (observers stay normal)
LOOP_NODES = (ROAD, PLANT, CONTROLLER)
# --observer-transport udp: Fast DDS's own switch, for the observers' processes only; the
# loop (road, plant, controller) keeps the default shared-memory transport among itself.
OBSERVER_TRANSPORT_ENV = {'default': {}, 'udp': {'FASTDDS_BUILTIN_TRANSPORTS': 'UDPv4'}}

#: node name -> the per-step topics it reads from step 0
READS = {
    CONTROLLER.name: (topics.PLANT_STATE,),
    ANALYSIS.name: (topics.PLANT_STATE, topics.PLANT_SIGNALS, topics.ROAD_PROFILE, topics.DAMPER_COMMAND),
    RECORDER.name: (topics.CLOCK, topics.PLANT_STATE, topics.PLANT_SIGNALS, topics.ROAD_PROFILE,
                    topics.DAMPER_COMMAND),
    ROAD.name: (topics.CLOCK,),
    PLANT.name: (topics.ROAD_PROFILE, topics.DAMPER_COMMAND),
}
#: (publishing node, topic) -> the node's parameter that says how many readers to wait for
READER_PARAMETERS = {
    (PLANT.name, topics.PLANT_STATE): 'min_state_subscribers',
    (PLANT.name, topics.PLANT_SIGNALS): 'min_signals_subscribers',
    (PLANT.name, topics.CLOCK): 'min_clock_subscribers',
    (ROAD.name, topics.ROAD_PROFILE): 'min_subscribers',
    (CONTROLLER.name, topics.DAMPER_COMMAND): 'min_command_subscribers',
}


def reader_counts(nodes: Iterable[str], extra_readers: Mapping[str, int] | None = None) -> dict:
    """publisher -> {parameter: readers to wait for}, for a rig of the named nodes.

    Args:
        nodes: node names of the rig (road, plant, controller, recorder, analysis).
        extra_readers: topic -> readers outside the rig (a test's probe, a benchmark's
            observer) to wait for as well.
    """
    names = set(nodes)
    counts: dict = {}
    for (publisher, topic), parameter in READER_PARAMETERS.items():
        if publisher not in names:
            continue
        readers = sum(topic in READS[name] for name in names) + (extra_readers or {}).get(topic, 0)
        counts.setdefault(publisher, {})[parameter] = readers
    return counts


def _shipped_config_folder() -> Path:
    """The config folder of skyhook_bringup: the installed share folder, or the source tree."""
    try:
        from ament_index_python.packages import get_package_share_directory
        folder = Path(get_package_share_directory('skyhook_bringup')) / 'config'
        if (folder / DEFAULT_CONFIG).exists():
            return folder
    except (ImportError, LookupError):
        pass
    return Path(__file__).resolve().parents[1] / 'config'


def default_config_path() -> Path:
    """config/paper.yaml from the installed share folder (or the source tree)."""
    return _shipped_config_folder() / DEFAULT_CONFIG


def config_path(value: str) -> Path:
    """A parameter file given as a path, or as the name of a shipped preset ('compensation').

    Raises:
        LaunchError: a bare name that is no preset.
    """
    if '/' in value or value.endswith(('.yaml', '.yml')):
        return Path(value)
    if value not in PRESETS:
        raise LaunchError(f"--config {value!r}: no such file or preset (presets: {', '.join(PRESETS)})")
    return _shipped_config_folder() / f'{value}.yaml'


def load_parameters(path: Path) -> dict:
    """{node name: {parameter: value}} from a ROS parameter file, `/**` merged into each node.

    Nested mappings become dotted names (stepped_sine: {freqs_hz: ...} -> stepped_sine.freqs_hz).
    Every name is checked (skyhook_common.parameter_names): a node section may only hold
    names its node can declare, `/**` names some rig node declares.

    Raises:
        LaunchError: the file is missing or not a ROS parameter file, or names an
            unknown node or parameter (one line: file, node, parameter, closest name).
    """
    try:
        document = yaml.safe_load(Path(path).read_text(encoding='utf-8'))
    except OSError as err:
        raise LaunchError(f'cannot read parameter file {path}: {err.strerror}') from None
    except yaml.YAMLError as err:
        raise LaunchError(f'{path} is not valid YAML: {err}') from None
    if not isinstance(document, dict):
        raise LaunchError(f'{path} is not a ROS parameter file (expected node sections)')
    flat = {}
    for node, section in document.items():
        if not isinstance(section, dict) or 'ros__parameters' not in section:
            raise LaunchError(f"{path}: section '{node}' has no ros__parameters")
        # a node's section by its full name (/rig1/plant, as written for a namespaced rig, or
        # /**/plant, any namespace) is its section: the namespace comes from the launch
        name = node.strip('/') if node.strip('/') == '**' else node.strip('/').rpartition('/')[2]
        if name in flat:
            raise LaunchError(f"{path}: sections '{node}' and another one both name node '{name}' "
                              '(one rig per file; its namespace is set at launch)')
        flat[name] = _flatten(section['ros__parameters'])
    for node, values in flat.items():
        problem = _unknown_in_section(node, values)
        if problem:
            raise LaunchError(f'{path}: {problem}')
    shared = flat.pop('**', {})
    return {node: {**shared, **params} for node, params in flat.items()} | {'**': shared}


def _unknown_in_section(node: str, values: dict) -> str:
    """'' if every name of a file's section is one its node may declare, else the problem in one line."""
    if node == '**':
        found = find_unknown(values, (), own=())
        return f'/**: {found[1]}' if found else ''
    if node not in node_names():
        suggestion = closest_name(node, node_names())
        return (f"unknown node '{node}' "
                f"({f'did you mean {suggestion!r}?' if suggestion else 'rig nodes: ' + ', '.join(node_names())})")
    # what the node may declare (any law) or declares with the section's own values (its law,
    # e.g. one from an entry point); plan_rig checks the merged values once more
    found = find_unknown(values, node_parameter_names(node) | node_parameter_names(node, values))
    return f'{node}: {found[1]}' if found else ''


def _flatten(mapping: dict, prefix: str = '') -> dict:
    out = {}
    for key, value in mapping.items():
        if isinstance(value, dict):
            out.update(_flatten(value, f'{prefix}{key}.'))
        else:
            out[f'{prefix}{key}'] = value
    return out


def namespace_remappings(namespace: str) -> dict:
    """The remappings that put a node into the rig of `namespace` ({} for the root): the node
    namespace, and /clock inside it (the convention keeps /clock absolute; two rigs in one
    domain must not share it)."""
    namespace = topics.normalize_namespace(namespace)
    return {'__ns': namespace, topics.CLOCK: topics.in_namespace(topics.CLOCK, namespace)} if namespace else {}


def write_parameters(path: Path, params: dict, namespace: str = '') -> Path:
    """Write {node: {dotted name: value}} as a ROS parameter file (nested sections).

    The rig gets one file with every override merged in: a `-p` on the command line
    would lose against a node's own section in a file. A rig in a namespace gets sections
    by the nodes' full names (/rig1/plant): a bare `plant` section matches /plant only.
    """
    namespace = topics.normalize_namespace(namespace)
    document = {}
    for node, values in params.items():
        if node == '**':
            continue
        section: dict = {}
        for name, value in sorted(values.items()):
            target = section
            *parents, leaf = name.split('.')
            for parent in parents:
                target = target.setdefault(parent, {})
            target[leaf] = list(value) if isinstance(value, tuple) else value
        document[f'{namespace}/{node}' if namespace else node] = {'ros__parameters': section}
    path.write_text(yaml.safe_dump(document, sort_keys=False), encoding='utf-8')
    return path


#: how long the analysis may take, beyond its parameter_timeout_s, to send its first verdict, s
ANALYSIS_START_S = 15.0


def ends_when_measured(road_params: dict) -> bool:
    """Whether the road is a stepped sine whose dwells end once the analysis has measured them."""
    return road_params.get('profile') == 'stepped_sine' and road_params.get('stepped_sine.end_when_measured') is True


def road_duration_s(road_params: dict) -> float:
    """Length of the configured road, s (from the same profile classes the road node uses)."""
    from skyhook_plant.road import profile_from_parameters
    return profile_from_parameters(road_params).duration_s


def realtime_overrides(priority: int, cpus: str = '', threads: str = 'loop') -> dict:
    """The loop nodes' rt_* parameters for the launcher's --rt-priority, --rt-cpus and --rt-threads."""
    values = {'rt_priority': priority, 'rt_threads': threads} | ({'rt_cpus': cpus} if cpus else {})
    return {spec.name: dict(values) for spec in LOOP_NODES}


def delay_model_overrides(delay_model: str) -> dict:
    """{node: {parameter: value}} that select a delay model (docs/design.md, "Transport delay")."""
    applies_to, damper_mode = model_settings(delay_model)
    overrides = {PLANT.name: {'damper_mode': damper_mode}}
    if applies_to is not None:
        overrides[CONTROLLER.name] = {'delay_applies_to': applies_to}
    return overrides


@dataclass
class RigPlan:
    """The nodes of one run in start order and their merged parameters ({node: {name: value}})."""

    nodes: list[NodeSpec]
    params: dict
    duration_s: float
    record: bool
    with_controller: bool
    notes: list[str] = field(default_factory=list)   # what the plan changed in the configuration, and why

    def write(self, path: Path, namespace: str = '') -> Path:
        """The plan's parameter file: one section per node of the plan, the names it declares
        (sections by full names for a rig in `namespace`).

        `/**` names meant for other nodes are left out, so the file holds what each node ran with.
        """
        return write_parameters(path, {spec.name: declared_only(spec.name, self.params[spec.name])
                                       for spec in self.nodes}, namespace)


def declared_only(node: str, values: dict) -> dict:
    """The values of the names `node` declares (with these values, e.g. the controller's law)."""
    declared = node_parameter_names(node, values)
    return {name: value for name, value in values.items() if name in declared}


def check_node_parameters(node: str, values: dict, shared: Mapping = ()) -> None:
    """Refuse a name of `values` that `node` does not declare with these values.

    A name of `shared` (the `/**` section merged in) with the shared value is meant for
    every node; it only has to be declared by some rig node.

    Raises:
        LaunchError: one line naming the node, the parameter and the closest declared name.
    """
    shared = dict(shared)
    own = {name for name in values if name not in shared or values[name] != shared[name]}
    declared = node_parameter_names(node, values)
    found = find_unknown(values, declared, own)
    if not found:
        return
    name, message = found
    if name in own and name in node_parameter_names(node) and not is_ros_parameter(name):
        message = (f"unknown parameter '{name}' ({node} declares it only with other settings, "
                   'e.g. another law)')
    raise LaunchError(f'{node}: {message}')


def live_view_parameters(params: dict, port: int) -> dict:
    """The live view's parameters (a launch's live view): its section of `params` (the file's and the
    overrides'), checked as the rig's nodes' are, with `port` and sim time.

    Raises:
        LaunchError: a name the live view does not declare.
    """
    shared = params.get('**', {})
    values = dict(params.get(LIVE_VIEW.name, shared))
    check_node_parameters(LIVE_VIEW.name, values, shared)
    return {**declared_only(LIVE_VIEW.name, values), 'port': port, 'use_sim_time': True}


def recorder_live_view(live_view: Mapping) -> dict:
    """The recorder's parameters that make it serve the live view of `live_view` (live_view_parameters).

    A rig that records serves its live view from the recorder, which takes every message
    anyway: no live view node, so no extra reader of every per-step writer.
    """
    values = {'live_view_port': live_view['port']}
    if 'decimate_per_step' in live_view:
        values['live_view_decimate_per_step'] = live_view['decimate_per_step']
    return values


def plan_rig(params: dict, overrides: Mapping[str, Mapping] = (), record: bool = True,
             with_analysis: bool = True, extra_readers: Mapping[str, int] | None = None,
             bounded: bool = True) -> RigPlan:
    """The rig for `params` (from load_parameters) with `overrides` ({node: {name: value}}).

    Start order: the recorder, the controller (it answers whoever asks), the analysis,
    then road and plant, which wait for their readers; stop in reverse, so the bag is
    finished last. A passive plant (damper_mode passive) runs no controller. The plant
    runs for the road's duration (`bounded`; else an endless road runs until stopped);
    reader counts a user gave stay.

    Raises:
        LaunchError: an override names an unknown node, a node of the plan has a parameter
            it does not declare (check_node_parameters), the road is invalid, or has no
            end in a bounded plan.
    """
    params = {node: dict(values) for node, values in params.items()}
    shared = params.get('**', {})
    for node, values in dict(overrides).items():
        if node not in node_names():
            suggestion = closest_name(node, node_names())
            raise LaunchError(f"override of unknown node '{node}'"
                              + (f" (did you mean '{suggestion}'?)" if suggestion else ''))
        params.setdefault(node, dict(shared)).update(values)
    for name in (ROAD.name, PLANT.name):
        params.setdefault(name, dict(shared))
    with_controller = params[PLANT.name].get('damper_mode', 'force') != 'passive'
    nodes = (([RECORDER] if record else []) + ([CONTROLLER] if with_controller else [])
             + ([ANALYSIS] if with_analysis else []) + [ROAD, PLANT])
    for spec in nodes:
        params.setdefault(spec.name, dict(shared))
        check_node_parameters(spec.name, params[spec.name], shared)
    try:
        duration_s = road_duration_s(params[ROAD.name])
    except ParameterError as err:
        raise LaunchError(f'road: {err}') from None
    notes = []
    if ends_when_measured(params[ROAD.name]):
        if not with_analysis:
            raise LaunchError('road: stepped_sine.end_when_measured needs the live analysis, which this rig does '
                              'not run (set it to false)')
        # The road waits for the analysis' first verdict, which waits for the rig's parameters:
        # the lockstep plant must wait for the road that long, and the road must not take the
        # clock standing still meanwhile for a plant that has gone.
        analysis_wait_s = float(params[ANALYSIS.name].get('parameter_timeout_s', 30.0)) + ANALYSIS_START_S
        params[PLANT.name]['road_timeout_s'] = max(float(params[PLANT.name].get('road_timeout_s', 10.0)),
                                                   analysis_wait_s)
        silent_s = float(params[ROAD.name].get('clock_silent_timeout_s', 10.0))
        if silent_s > 0.0:
            params[ROAD.name]['clock_silent_timeout_s'] = max(silent_s, analysis_wait_s)
        if params[PLANT.name].get('mode') == 'realtime':
            # A realtime plant cannot wait for a road held back by the verdicts.
            params[ROAD.name]['stepped_sine.end_when_measured'] = False
            notes.append('the realtime plant runs every dwell to its stepped_sine.dwell_s (ending dwells when '
                         'measured needs the lockstep plant)')
    if math.isfinite(duration_s):
        params[PLANT.name]['duration_s'] = duration_s
    elif bounded:
        raise LaunchError('the road has no end: give the road a duration_s for a launched run')
    for node, counts in reader_counts([spec.name for spec in nodes], extra_readers).items():
        for name, count in counts.items():
            params[node].setdefault(name, count)
    if with_controller:
        _match_predictor_to_plant(params[CONTROLLER.name], params[PLANT.name])
    return RigPlan(nodes, params, duration_s, record, with_controller, notes)


#: the controller's predictor parameter -> the plant parameter it must equal
PREDICTOR_PLANT_SETTINGS = {'compensation_damper_mode': 'damper_mode', 'compensation_substeps': 'substeps'}


def _match_predictor_to_plant(controller: dict, plant: dict) -> None:
    """With compensation: predictor, the controller's model of the plant takes the plant's
    damper_mode and substeps; one given that differs from the plant's is refused."""
    if controller.get('compensation') != 'predictor':
        return
    defaults = {p.name: p.default for p in PLANT_PARAMETERS.parameters}
    for name, plant_name in PREDICTOR_PLANT_SETTINGS.items():
        value = plant.get(plant_name, defaults[plant_name])
        if name in controller and controller[name] != value:
            raise LaunchError(f"controller: {name} = {controller[name]!r} but the plant's {plant_name} is "
                              f'{value!r}: the predictor would model another plant (leave it out: the plan sets it)')
        controller[name] = value
