"""Reading a rosbag2 MCAP bag: topics, messages in log-time order, time windows, truncated files.

A bag of a rig in a namespace holds the resolved names (/rig1/plant/state, /rig1/clock). The
reader finds that namespace (or takes one) and shows the rig's topics by their rig names
(/plant/state, /clock), so every reader of rig topics works on both kinds of bag.
"""

from __future__ import annotations

import os
import struct
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

from mcap.exceptions import McapError
from mcap.reader import make_reader

from skyhook_common import topics as rig

from .errors import BagError
from .message_types import deserialize, message_type, message_type_from_definition
from .metadata import MCAP_MAGIC, MESSAGE_ENCODING, SCHEMA_ENCODING
from .qos import OfferedQos, parse_qos_yaml


@dataclass(frozen=True)
class TopicInfo:
    """A topic as stored in a bag."""

    name: str
    msgtype: str
    message_count: int
    offered_qos: tuple[OfferedQos, ...] = ()
    type_hash: str = ''
    definition: str = ''


@dataclass(frozen=True)
class BagMessage:
    """One stored message: topic, log time (ns), publish time (ns), CDR bytes."""

    topic: str
    log_time_ns: int
    publish_time_ns: int
    data: bytes
    sequence: int = 0


def find_mcap(path: Path | str) -> Path:
    """The MCAP file of a bag directory (or `path` itself if it is a .mcap file).

    Raises:
        BagError: no such bag, or the directory holds no or several .mcap files.
    """
    path = Path(path)
    if path.is_file():
        return path
    if not path.is_dir():
        raise BagError(f'{path}: no such bag (neither a bag directory nor an .mcap file)')
    files = sorted(path.glob('*.mcap'))
    if len(files) != 1:
        raise BagError(f'{path}: expected one .mcap file in the bag directory, found {len(files)}')
    return files[0]


class BagReader:
    """Reads a complete bag (directory or bare .mcap) through its MCAP summary.

    Lifecycle: `open()` (checks the file and reads the summary), `messages()`,
    `close()`; usable as a context manager.

    Args:
        path: bag directory or .mcap file.
        namespace: the namespace of the rig to read ('' the root, '/rig1'); None: the one
            rig namespace the bag holds (a bag of several rigs keeps its stored names).
        rig_names: show the rig's topics by their rig names (topics.in_namespace undone);
            False: every topic by its stored name.
    """

    def __init__(self, path: Path | str, namespace: str | None = None, rig_names: bool = True):
        self.path = Path(path)
        self._namespace = None if namespace is None else rig.normalize_namespace(namespace)
        self._rig_names = rig_names
        self.rig_namespace: str | None = None    # after open(): the rig's namespace ('' root; None: several)
        self._to_bag: dict[str, str] = {}
        self._from_bag: dict[str, str] = {}
        self._stream = None
        self._reader = None
        self.topics: dict[str, TopicInfo] = {}
        self.start_time_ns = 0
        self.end_time_ns = 0
        self.message_count = 0

    def open(self) -> None:
        """Open and check the bag.

        Raises:
            BagError: missing, not MCAP, truncated (no summary: run rebuild_bag), or
                not a ros2/cdr bag.
        """
        if self._stream is not None:
            raise BagError(f'bag {self.path} is already open')
        mcap_path = find_mcap(self.path)
        try:
            self._stream = open(mcap_path, 'rb')
            if self._stream.read(8) != MCAP_MAGIC:
                raise BagError(f'{mcap_path} is not an MCAP file (no MCAP magic at its start)')
            self._stream.seek(-8, os.SEEK_END)
            if self._stream.read(8) != MCAP_MAGIC:
                raise BagError(f'{mcap_path} is truncated or was not closed (no MCAP footer); '
                               f'recover it with: bag_rebuild {self.path}')
            self._stream.seek(0)
            self._reader = make_reader(self._stream, validate_crcs=True)
            summary = self._reader.get_summary()
        except BagError:
            self.close()
            raise
        except (McapError, OSError, ValueError, EOFError, struct.error) as exc:
            self.close()
            raise BagError(f'{mcap_path} is not a readable MCAP file: {exc}') from None
        if summary is None or summary.statistics is None:
            self.close()
            raise BagError(f'{mcap_path} is truncated or was not closed (no summary); '
                           f'recover it with: bag_rebuild {self.path}')
        counts = summary.statistics.channel_message_counts
        topics = {}
        for channel in summary.channels.values():
            schema = summary.schemas.get(channel.schema_id)
            if channel.message_encoding != MESSAGE_ENCODING or schema is None \
                    or schema.encoding != SCHEMA_ENCODING:
                self.close()
                raise BagError(f'{mcap_path}: topic {channel.topic} is not cdr with a ros2msg '
                               f'schema (encoding {channel.message_encoding!r})')
            topics[channel.topic] = TopicInfo(
                channel.topic, schema.name, counts.get(channel.id, 0),
                parse_qos_yaml(channel.metadata.get('offered_qos_profiles', '')),
                channel.metadata.get('topic_type_hash', ''), schema.data.decode('utf-8'))
        try:
            self.rig_namespace = self._find_namespace(topics)
        except BagError:
            self.close()
            raise
        self.topics = self._rig_view(topics) if self._rig_names and self.rig_namespace else topics
        self.start_time_ns = summary.statistics.message_start_time
        self.end_time_ns = summary.statistics.message_end_time
        self.message_count = summary.statistics.message_count

    def messages(self, topics: Iterable[str] | None = None, start_ns: int | None = None,
                 stop_ns: int | None = None) -> Iterator[BagMessage]:
        """Messages in log-time order, optionally only `topics` and log times in [start_ns, stop_ns].

        Raises:
            BagError: not open, an unknown topic, or a corrupt chunk.
        """
        if self._reader is None:
            raise BagError(f'bag {self.path} is not open')
        wanted = None
        if topics is not None:
            wanted = list(topics)
            unknown = [t for t in wanted if t not in self.topics]
            if unknown:
                several = '' if self.rig_namespace is not None else ' (rigs of several namespaces: choose one)'
                raise BagError(f'{self.path} has no topic {", ".join(unknown)} '
                               f'(it has: {", ".join(sorted(self.topics)) or "none"}){several}')
            wanted = [self._to_bag.get(t, t) for t in wanted]
        try:
            for _, channel, message in self._reader.iter_messages(
                    topics=wanted, starting_at=start_ns, ending_at=stop_ns, log_time_order=True):
                yield BagMessage(self._from_bag.get(channel.topic, channel.topic), message.log_time,
                                 message.publish_time, message.data, message.sequence)
        except Exception as exc:  # mcap, zstd and lz4 each raise their own types on corrupt data
            raise BagError(f'{self.path} is corrupt: {type(exc).__name__}: {exc}') from None

    def _find_namespace(self, topics: dict) -> str | None:
        found = rig.rig_namespaces(topics)
        if self._namespace is None:
            return found[0] if len(found) == 1 else '' if not found else None
        if self._namespace not in found:
            raise BagError(f'{self.path} holds no rig in namespace {self._namespace or "/"} '
                           f'(its rigs: {", ".join(n or "/" for n in found) or "none"})')
        return self._namespace

    def _rig_view(self, topics: dict) -> dict:
        """The topics with the rig's by their rig names; the rest as stored (a stored name that
        a rig topic takes, e.g. /clock beside /rig1/clock, is left out)."""
        namespace = self.rig_namespace
        for name in topics:
            rig_name = name[len(namespace):]
            if name.startswith(namespace + '/') and rig.in_namespace(rig_name, namespace) == name:
                self._to_bag[rig_name], self._from_bag[name] = name, rig_name
        view = {}
        for name, info in topics.items():
            rig_name = self._from_bag.get(name)
            if rig_name is not None:
                view[rig_name] = TopicInfo(rig_name, info.msgtype, info.message_count, info.offered_qos,
                                           info.type_hash, info.definition)
            elif name not in self._to_bag:
                view[name] = info
        return view

    def decode(self, message: BagMessage):
        """Decode a message of this bag (rosbags message object)."""
        info = self.topics[message.topic]
        if info.definition:
            try:
                message_type(info.msgtype)
            except BagError:
                message_type_from_definition(info.msgtype, info.definition)
        return deserialize(message.data, info.msgtype)

    def close(self) -> None:
        """Release the file (idempotent)."""
        if self._stream is not None:
            self._stream.close()
        self._stream = None
        self._reader = None

    def __enter__(self) -> BagReader:
        self.open()
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        self.close()
        return False
