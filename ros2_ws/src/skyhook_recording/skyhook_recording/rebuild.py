"""Repair of a bag whose recorder was killed: rewrite the MCAP up to its last chunk, add metadata.yaml."""

from __future__ import annotations

import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path

from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader

from .errors import BagError
from .message_types import MessageType, message_type, message_type_from_definition
from .metadata import METADATA_FILE
from .qos import parse_qos_yaml
from .reader import find_mcap
from .writer import BagWriter


@dataclass(frozen=True)
class RebuildResult:
    """What rebuild_bag recovered.

    Attributes:
        path: the bag directory.
        message_count: messages in the rebuilt bag.
        topic_counts: messages per topic.
        truncated: the file ended inside a record (cut off, e.g. by SIGKILL).
        dropped_bytes: bytes after the last complete record, not recoverable.
        message: one line for the user.
    """

    path: Path
    message_count: int
    topic_counts: dict[str, int] = field(default_factory=dict)
    truncated: bool = False
    dropped_bytes: int = 0
    message: str = ''


class _CountingStream:
    """Read-only stream wrapper that knows how far the reader got."""

    def __init__(self, handle):
        self._handle = handle
        self.position = 0

    def read(self, size: int = -1) -> bytes:
        data = self._handle.read(size)
        self.position += len(data)
        return data

    def readinto(self, buffer) -> int:
        count = self._handle.readinto(buffer)
        self.position += count
        return count

    def seekable(self) -> bool:
        return False


def rebuild_bag(path: Path | str, *, force: bool = False, compression: str = 'zstd') -> RebuildResult:
    """Turn an unfinished bag (recorder killed, no metadata.yaml) into a complete one.

    Reads the MCAP file from the start up to its last complete chunk, writes a new
    MCAP file with every message recovered (log/publish times, sequence numbers,
    schemas, channels and their QoS metadata kept) and a summary, replaces the old
    file with it and writes metadata.yaml.

    Args:
        path: the bag directory (or its .mcap file).
        force: rebuild even if metadata.yaml exists (a cleanly closed bag).

    Raises:
        BagError: no such bag, metadata.yaml exists (without force), or the file is
            not MCAP at all.
    """
    mcap_path = find_mcap(path)
    bag_dir = mcap_path.parent
    if (bag_dir / METADATA_FILE).exists() and not force:
        raise BagError(f'{bag_dir / METADATA_FILE} exists: the bag was closed cleanly '
                       f'(--force, or force=True, rebuilds it anyway)')
    total = mcap_path.stat().st_size
    tmp_dir = bag_dir.with_name(bag_dir.name + '.rebuild-tmp')
    if tmp_dir.exists():
        shutil.rmtree(tmp_dir)
    writer = BagWriter(tmp_dir, compression=compression, file_name=mcap_path.name)
    writer.open()
    schemas: dict[int, Schema] = {}
    channels: dict[int, int] = {}
    truncated = False
    good_position = 0
    with open(mcap_path, 'rb') as handle:
        stream = _CountingStream(handle)
        reader = StreamReader(stream, record_size_limit=total + 16)
        try:
            for record in reader.records:
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    if record.id in channels:
                        continue
                    schema = schemas.get(record.schema_id)
                    if schema is None:
                        raise BagError(f'{mcap_path}: channel {record.topic} has no schema')
                    name = schema.name
                    try:
                        msgtype = message_type(name)
                    except BagError:
                        msgtype = message_type_from_definition(name, schema.data.decode('utf-8'))
                    if schema.data:
                        msgtype = MessageType(name, schema.data.decode('utf-8'),
                                              record.metadata.get('topic_type_hash') or msgtype.type_hash)
                    channels[record.id] = writer.add_topic(
                        record.topic, msgtype,
                        parse_qos_yaml(record.metadata.get('offered_qos_profiles', '')))
                elif isinstance(record, Message):
                    if record.channel_id in channels:
                        writer.write(channels[record.channel_id], record.log_time, record.data,
                                     record.publish_time, record.sequence)
                good_position = stream.position
        except BagError:
            writer.abort()
            shutil.rmtree(tmp_dir, ignore_errors=True)
            raise
        except Exception as exc:  # a record cut off or garbled: stop at the last good one
            if good_position == 0 and writer.message_count == 0 and not channels:
                writer.abort()
                shutil.rmtree(tmp_dir, ignore_errors=True)
                raise BagError(f'{mcap_path} is not a readable MCAP file: {exc}') from None
            truncated = True
    writer.set_custom_data('rebuilt_from_truncated', 'true' if truncated else 'false')
    writer.close()
    os.replace(tmp_dir / mcap_path.name, mcap_path)
    os.replace(tmp_dir / METADATA_FILE, bag_dir / METADATA_FILE)
    shutil.rmtree(tmp_dir, ignore_errors=True)
    dropped = max(0, total - good_position) if truncated else 0
    counts = writer.topic_counts()
    message = (f'{bag_dir}: recovered {writer.message_count} messages on {len(counts)} topics'
               + (f'; the file had no summary (recording cut off), {dropped} bytes after the last '
                  f'complete record dropped' if truncated else '; the file was complete'))
    return RebuildResult(bag_dir, writer.message_count, counts, truncated, dropped, message)
