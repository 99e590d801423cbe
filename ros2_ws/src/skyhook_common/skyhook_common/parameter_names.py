"""Which parameter names the rig's nodes take, and the rule that refuses any other (no rclpy).

A name a node is given but does not declare would be ignored by ROS, leaving the default
in force without a word (a typo, `tau_ss` for `tau_s`). The rule, applied by every node
at start-up (node_support.refuse_unknown_parameters) and by the launchers to the merged
parameter file before anything starts (skyhook_bringup.rig_plan):

- a name given to this node by name (its own section of a parameter file, `-p`) must be
  one it declares;
- a name given to every node (a `/**` or other wildcard section) must be declared by
  some rig node: a shared section may carry parameters meant for only some of them;
- rclpy's own parameters (use_sim_time, start_type_description_service, qos_overrides.*)
  are always allowed.

A refused name is one line: `unknown parameter 'tau_ss' (did you mean 'tau_s'?)`, the
closest declared name found by difflib (UnknownParameterError, a ParameterError: exit 2).
"""

from __future__ import annotations

import difflib
import importlib
from collections.abc import Collection, Iterable, Mapping
from functools import cache
from pathlib import Path

from .errors import ParameterError

#: parameters rclpy declares on every node
ROS_PARAMETERS = frozenset({'use_sim_time', 'start_type_description_service'})
#: prefixes of parameters rclpy declares when a node opts into QoS overrides
ROS_PARAMETER_PREFIXES = ('qos_overrides.',)

#: every rig node -> its declared names: 'module:attribute' of a ParameterSpec, or of a
#: function (values of the node -> names) where what it declares depends on a value (the
#: controller's law). Imported on first use: those packages import this one. Cheapest first.
NODE_PARAMETERS = {
    'plant': 'skyhook_plant.parameters:PLANT',
    'road': 'skyhook_plant.parameters:ROAD',
    'controller': 'skyhook_controller.parameters:declared_names',
    'recorder': 'skyhook_recording.parameters:RECORDER',
    'replay': 'skyhook_recording.parameters:REPLAY',
    'analysis': 'skyhook_analysis.parameters:ANALYSIS',
    'live_view': 'skyhook_recording.parameters:LIVE_VIEW',
}


class UnknownParameterError(ParameterError):
    """A node was given a parameter it does not declare; the message names the closest one."""

    def __init__(self, name: str, value, message: str):
        ValueError.__init__(self, message)
        self.name = name
        self.value = value
        self.allowed = message


def closest_name(name: str, candidates: Iterable[str]) -> str | None:
    """The candidate most like `name` (difflib), or None if none is close."""
    matches = difflib.get_close_matches(name, sorted(set(candidates)), n=1, cutoff=0.6)
    return matches[0] if matches else None


def unknown_parameter_message(name: str, candidates: Iterable[str], shared: bool = False) -> str:
    """`unknown parameter 'x' (did you mean 'y'?)`; `shared`: x was given to every node.

    Without a close candidate, the rig nodes that do declare x are named, if any.
    """
    suggestion = closest_name(name, candidates)
    if suggestion:
        hint = f"did you mean '{suggestion}'?"
    elif owners := [node for node in NODE_PARAMETERS if name in node_parameter_names(node)]:
        hint = f'a parameter of {", ".join(owners)}'
    else:
        hint = 'no declared parameter is close'
    return f"unknown parameter '{name}' ({'no rig node declares it; ' if shared else ''}{hint})"


def is_ros_parameter(name: str) -> bool:
    """A parameter rclpy itself declares (allowed on every node)."""
    return name in ROS_PARAMETERS or name.startswith(ROS_PARAMETER_PREFIXES)


def node_names() -> tuple[str, ...]:
    """Every rig node's (default) name."""
    return tuple(NODE_PARAMETERS)


def node_parameter_names(node: str, values: Mapping | None = None) -> frozenset[str]:
    """The names `node` declares given its parameter `values` (None: whatever it may declare).

    Raises:
        KeyError: `node` is not a rig node.
    """
    target = _resolve(NODE_PARAMETERS[node])
    names = target(values) if callable(target) else target.names
    return frozenset(names) | ROS_PARAMETERS


def declared_by_some_node(name: str) -> bool:
    """Whether any rig node declares `name` (imports the nodes' packages only as far as needed)."""
    return is_ros_parameter(name) or any(name in node_parameter_names(node) for node in NODE_PARAMETERS)


def rig_parameter_names() -> frozenset[str]:
    """Every name some rig node declares."""
    return frozenset().union(*(node_parameter_names(node) for node in NODE_PARAMETERS))


def find_unknown(given: Iterable[str], declared: Collection[str], own: Collection[str] | None = None):
    """The first refused name of `given` (sorted) and its message, or None.

    Args:
        given: the names a node was given.
        declared: the names it declares.
        own: the names of `given` given to this node by name; the others were given to
            every node (None: all are its own).
    """
    for name in sorted(given):
        if name in declared or is_ros_parameter(name):
            continue
        if own is None or name in own:
            return name, unknown_parameter_message(name, declared)
        if not declared_by_some_node(name):
            return name, unknown_parameter_message(name, rig_parameter_names(), shared=True)
    return None


def check_given_parameters(given: Mapping, declared: Collection[str], own: Collection[str] | None = None) -> None:
    """Raise UnknownParameterError for the first refused name of `given` ({name: value}); see find_unknown."""
    found = find_unknown(given, declared, own)
    if found:
        name, message = found
        raise UnknownParameterError(name, given[name], message)


def own_parameter_names(argv: Iterable[str], node_name: str, namespace: str = '/') -> set[str]:
    """The parameter names the ROS arguments in `argv` give to this node by name.

    That is every `-p name:=value` (one process, one node), `-p node:name:=value` for this
    node, and the names of a `--params-file` section whose key is this node's full name
    (`plant` or `/plant` in the root namespace, `/ns/plant` or nested `/ns: {plant: ...}`)
    rather than a wildcard (`/**`, `/*`): the other names rcl gives the node came from one.
    """
    own: set[str] = set()
    for kind, text in _ros_parameter_arguments(argv):
        if kind == 'param':
            target, _, _ = text.partition(':=')
            prefix, sep, name = target.rpartition(':')
            if not sep or _matches_node(prefix, node_name, namespace):
                own.add(name)
        else:
            for section, names in _parameter_file_sections(text).items():
                if _matches_node(section, node_name, namespace):
                    own.update(names)
    return own


_ROS_FLAGS_WITH_VALUE = ('-r', '--remap', '-e', '--enclave', '--log-level', '--log-file-name',
                         '--log-config-file')


def _ros_parameter_arguments(argv: Iterable[str]):
    """('param', 'name:=value') and ('file', path) of the `--ros-args ... [--]` parts of argv."""
    inside = False
    args = iter(argv)
    for arg in args:
        if arg == '--ros-args':
            inside = True
        elif not inside:
            continue
        elif arg == '--':
            inside = False
        elif arg in ('-p', '--param'):
            yield 'param', next(args, '')
        elif arg == '--params-file':
            yield 'file', next(args, '')
        elif arg in _ROS_FLAGS_WITH_VALUE:
            next(args, None)


def _parameter_file_sections(path: str) -> dict[str, set[str]]:
    """{node key ('/ns/plant', '/**'): its dotted names} of a ROS parameter file ({} if unreadable)."""
    import yaml
    try:
        document = yaml.safe_load(Path(path).read_text(encoding='utf-8'))
    except (OSError, yaml.YAMLError):
        return {}     # rcl has read it already (or refused it)
    sections: dict[str, set[str]] = {}

    def walk(mapping, key):
        for name, value in mapping.items():
            if not isinstance(value, dict):
                continue
            path_key = f'{key}/{str(name).strip("/")}'
            if 'ros__parameters' in value and isinstance(value['ros__parameters'], dict):
                sections.setdefault(path_key, set()).update(flat_names(value['ros__parameters']))
            else:
                walk(value, path_key)

    if isinstance(document, dict):
        walk(document, '')
    return sections


def flat_names(mapping: Mapping, prefix: str = '') -> list[str]:
    """Dotted names of a nested parameter mapping ({a: {b: 1}} -> ['a.b'])."""
    names = []
    for key, value in mapping.items():
        if isinstance(value, Mapping):
            names += flat_names(value, f'{prefix}{key}.')
        else:
            names.append(f'{prefix}{key}')
    return names


def _matches_node(key: str, node_name: str, namespace: str) -> bool:
    """Whether a section key or `-p` prefix names this node itself (its full name, as rcl matches it)."""
    return key.strip('/') == f'{namespace.strip("/")}/{node_name}'.strip('/')


@cache
def _resolve(reference: str):
    module, _, attribute = reference.partition(':')
    return getattr(importlib.import_module(module), attribute)
