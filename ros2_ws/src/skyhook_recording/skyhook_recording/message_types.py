"""Message types of a bag: their full definitions (for the MCAP schemas), CDR decoding, leading stamps."""

from __future__ import annotations

import functools
import os
import re
import struct
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from skyhook_common.stamps import NS_PER_S

from .errors import BagError


@dataclass(frozen=True)
class MessageType:
    """A message type as a bag stores it.

    Attributes:
        name: 'pkg/msg/Type'.
        definition: full ros2msg text (the type, then every nested type after a
            line of 80 '=' and 'MSG: pkg/Type'), what rosbag2 puts in the schema.
        type_hash: 'RIHS01_<sha256>', the type description hash ROS 2 computes.
    """

    name: str
    definition: str
    type_hash: str


@functools.lru_cache(maxsize=1)
def _typestore():
    from rosbags.typesys import Stores, get_typestore
    return get_typestore(Stores.ROS2_JAZZY)


def _find_msg_file(msgtype: str, prefixes: Sequence[str]) -> Path | None:
    pkg, _, name = msgtype.partition('/msg/')
    for prefix in prefixes:
        candidate = Path(prefix) / 'share' / pkg / 'msg' / f'{name}.msg'
        if candidate.is_file():
            return candidate
    return None


@functools.lru_cache(maxsize=256)
def message_type(msgtype: str) -> MessageType:
    """The full definition and type hash of `msgtype` ('pkg/msg/Type').

    Standard ROS 2 Jazzy types come from rosbags' Jazzy type store; other types from
    their .msg files under the AMENT_PREFIX_PATH prefixes (share/<pkg>/msg/<Type>.msg).

    Raises:
        BagError: the type (or a type it uses) is unknown.
    """
    from rosbags.typesys import TypesysError, get_types_from_msg
    if not re.fullmatch(r'[A-Za-z][\w]*/msg/[A-Za-z][\w]*', msgtype):
        raise BagError(f'message type {msgtype!r} is not of the form pkg/msg/Type')
    store = _typestore()
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    for _ in range(64):
        try:
            definition, _ = store.generate_msgdef(msgtype, ros_version=2)
            return MessageType(msgtype, definition, store.hash_rihs01(msgtype))
        except TypesysError as exc:
            match = re.search(r"Type '([^']+)' is unknown", str(exc))
            missing = match.group(1) if match else msgtype
            path = _find_msg_file(missing, prefixes)
            if path is None:
                raise BagError(f'message type {msgtype!r} is unknown: no definition of {missing!r} '
                               f'(not a standard Jazzy type, no share/.../msg file under '
                               f'AMENT_PREFIX_PATH)') from None
            store.register(get_types_from_msg(path.read_text(encoding='utf-8'), missing))
    raise BagError(f'message type {msgtype!r}: nesting too deep')


def message_type_from_definition(msgtype: str, definition: str) -> MessageType:
    """A MessageType from a bag's schema text (registers the types for decoding).

    Raises:
        BagError: the definition does not parse.
    """
    from rosbags.typesys import TypesysError, get_types_from_msg
    store = _typestore()
    try:
        types = {}
        parts = re.split(r'^={80}\n', definition, flags=re.MULTILINE)
        types.update(get_types_from_msg(parts[0], msgtype))
        for part in parts[1:]:
            header, _, body = part.partition('\n')
            name = header.removeprefix('MSG: ').strip()
            if '/msg/' not in name:
                name = name.replace('/', '/msg/', 1)
            types.update(get_types_from_msg(body, name))
        unknown = {k: v for k, v in types.items() if k not in store.fielddefs}
        if unknown:
            store.register(unknown)
        return MessageType(msgtype, definition, store.hash_rihs01(msgtype))
    except (TypesysError, ValueError) as exc:
        raise BagError(f'message definition of {msgtype!r} does not parse: {exc}') from None


def deserialize(data: bytes, msgtype: str):
    """Decode CDR bytes of `msgtype` into a rosbags message object (attribute access).

    Raises:
        BagError: the type is unknown or the bytes do not decode as it.
    """
    message_type(msgtype)
    try:
        return _typestore().deserialize_cdr(data, msgtype)
    except Exception as exc:  # rosbags raises several types for malformed CDR
        raise BagError(f'{len(data)} bytes do not decode as {msgtype}: {exc}') from None


def has_header(definition: str) -> bool:
    """Whether a type's first field is a std_msgs/Header (its messages are stamped).

    `definition` is the type's ros2msg text (a bag's schema or message_type's); comments
    and blank lines before the first field are skipped.
    """
    for line in definition.splitlines():
        field = line.split('#', 1)[0].split()
        if field:
            return field[0] in ('std_msgs/Header', 'std_msgs/msg/Header', 'Header')
    return False


def leading_time_ns(data: bytes) -> int:
    """The builtin_interfaces/Time at the start of a CDR message, in ns.

    That is header.stamp for every message whose first field is a std_msgs/Header
    (JointState, DiagnosticArray, ...) and the clock of a rosgraph_msgs/Clock.

    Raises:
        BagError: the data is too short or not CDR.
    """
    if len(data) < 12 or data[0] != 0 or data[1] not in (0, 1):
        raise BagError(f'{len(data)} bytes are not a CDR message starting with a time')
    sec, nanosec = struct.unpack_from('<iI' if data[1] == 1 else '>iI', data, 4)
    return sec * NS_PER_S + nanosec
