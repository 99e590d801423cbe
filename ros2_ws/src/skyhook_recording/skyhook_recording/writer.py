"""Writing a rosbag2 bag: one MCAP file, chunked, unbuffered (crash-safe), metadata.yaml last."""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType

import yaml
from mcap.writer import IndexType
from mcap.writer import Writer as McapWriter

from .errors import BagError
from .message_types import MessageType, message_type
from .metadata import (
    BAG_VERSION,
    COMPRESSIONS,
    DEFAULT_CHUNK_SIZE_BYTES,
    INFINITE_NS,
    LIBRARY,
    MCAP_PROFILE,
    MESSAGE_ENCODING,
    METADATA_FILE,
    MIN_CHUNK_SIZE_BYTES,
    ROS_DISTRO,
    SCHEMA_ENCODING,
    STORAGE_IDENTIFIER,
    write_metadata_file,
)
from .qos import OfferedQos, qos_yaml


class _UnbufferedFile:
    """Write-only file whose writes go straight to the OS (they survive SIGKILL).

    Not an io.RawIOBase on purpose: mcap's writer would wrap that in a BufferedWriter.
    """

    def __init__(self, path: Path):
        self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        self._position = 0

    def write(self, data) -> int:
        view = memoryview(data)
        while view:
            written = os.write(self._fd, view)
            view = view[written:]
            self._position += written
        return len(data)

    def tell(self) -> int:
        return self._position

    def flush(self) -> None:
        pass

    def sync(self) -> None:
        os.fsync(self._fd)

    def close(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


@dataclass
class _TopicState:
    name: str
    msgtype: MessageType
    offered_qos: tuple[OfferedQos, ...]
    channel_id: int
    message_count: int = 0


class BagWriter:
    """Writes one rosbag2 bag (metadata.yaml version 9 + one MCAP file).

    Lifecycle: `open()`, `add_topic()`, `write()`..., then `close()` (writes the MCAP
    summary and metadata.yaml) or `abort()` (stops, leaves an incomplete bag without
    metadata.yaml). Usable as a context manager: closes on success, aborts on error.
    After a write error (e.g. disk full) the writer is aborted and refuses more.
    """

    def __init__(self, path: Path | str, *, chunk_size_bytes: int = DEFAULT_CHUNK_SIZE_BYTES,
                 compression: str = 'zstd', file_name: str | None = None):
        """Prepare a writer; nothing is created before open().

        Args:
            path: the bag directory to create (must not exist).
            chunk_size_bytes: uncompressed size at which a chunk is completed
                (>= MIN_CHUNK_SIZE_BYTES); at most this much is lost on SIGKILL.
            compression: chunk compression, 'zstd', 'lz4' or 'none'.
            file_name: the MCAP file's name (default '<dir name>_0.mcap', as rosbag2).

        Raises:
            BagError: the path exists or an argument is out of range.
        """
        self.path = Path(path)
        if self.path.exists():
            raise BagError(f'{self.path} exists already, not overwriting')
        if compression not in COMPRESSIONS:
            raise BagError(f'compression {compression!r} is not one of {", ".join(COMPRESSIONS)}')
        if int(chunk_size_bytes) != chunk_size_bytes or chunk_size_bytes < MIN_CHUNK_SIZE_BYTES:
            raise BagError(f'chunk_size_bytes {chunk_size_bytes} must be a whole number >= '
                           f'{MIN_CHUNK_SIZE_BYTES}')
        self.chunk_size_bytes = int(chunk_size_bytes)
        self.compression = compression
        self.file_name = file_name or f'{self.path.name}_0.mcap'
        self.custom_data: dict[str, str] = {}
        self._file: _UnbufferedFile | None = None
        self._mcap: McapWriter | None = None
        self._topics: dict[str, _TopicState] = {}
        self._schemas: dict[str, int] = {}
        self._by_channel: dict[int, _TopicState] = {}
        self._state = 'new'
        self._start_ns = INFINITE_NS
        self._end_ns = 0
        self.message_count = 0

    @property
    def mcap_path(self) -> Path:
        return self.path / self.file_name

    @property
    def is_open(self) -> bool:
        return self._state == 'open'

    def open(self) -> None:
        """Create the directory and the MCAP file (header written at once).

        Raises:
            BagError: already opened, the path exists, or it cannot be created.
        """
        if self._state != 'new':
            raise BagError(f'bag {self.path} was already opened')
        try:
            self.path.mkdir(mode=0o755, parents=True)
        except FileExistsError:
            raise BagError(f'{self.path} exists already, not overwriting') from None
        except OSError as exc:
            raise BagError(f'cannot create bag directory {self.path}: {exc.strerror}') from None
        try:
            self._file = _UnbufferedFile(self.mcap_path)
            self._mcap = McapWriter(self._file, chunk_size=self.chunk_size_bytes,
                                    compression=COMPRESSIONS[self.compression],
                                    index_types=IndexType.ALL)
            self._mcap.start(profile=MCAP_PROFILE, library=LIBRARY)
        except OSError as exc:
            self._fail()
            raise BagError(f'cannot write {self.mcap_path}: {exc.strerror}') from None
        self._state = 'open'

    def set_custom_data(self, key: str, value: str) -> None:
        """Set a custom_data entry of metadata.yaml (strings only)."""
        if not isinstance(key, str) or not isinstance(value, str):
            raise BagError(f'custom_data entries must be strings, got {key!r}: {value!r}')
        self.custom_data[key] = value

    def add_topic(self, name: str, msgtype: MessageType | str,
                  offered_qos: Sequence[OfferedQos] = ()) -> int:
        """Register a topic (schema + channel); returns the id write() takes.

        Raises:
            BagError: not open, the topic exists already, or the type is unknown.
        """
        self._require_open()
        if name in self._topics:
            raise BagError(f'topic {name} was already added to {self.path}')
        if not isinstance(msgtype, MessageType):
            msgtype = message_type(msgtype)
        try:
            schema_id = self._schemas.get(msgtype.name)
            if schema_id is None:
                schema_id = self._mcap.register_schema(msgtype.name, SCHEMA_ENCODING,
                                                       msgtype.definition.encode('utf-8'))
                self._schemas[msgtype.name] = schema_id
            channel_id = self._mcap.register_channel(
                name, MESSAGE_ENCODING, schema_id,
                {'offered_qos_profiles': qos_yaml(offered_qos), 'topic_type_hash': msgtype.type_hash})
        except OSError as exc:
            self._fail()
            raise BagError(f'write to {self.mcap_path} failed: {exc.strerror}') from None
        state = _TopicState(name, msgtype, tuple(offered_qos), channel_id)
        self._topics[name] = state
        self._by_channel[channel_id] = state
        return channel_id

    def has_topic(self, name: str) -> bool:
        return name in self._topics

    def write(self, topic_id: int, log_time_ns: int, data: bytes, publish_time_ns: int | None = None,
              sequence: int = 0) -> None:
        """Append one serialized message.

        Args:
            topic_id: what add_topic returned.
            log_time_ns: the message's time on the bag's time axis (the recorder's rule:
                config.LogClock).
            data: CDR bytes.
            publish_time_ns: when it was published (default: log_time_ns).
            sequence: the publisher's sequence number (kept modulo 2^32).

        Raises:
            BagError: not open, unknown topic id, or the write failed (then aborted).
        """
        self._require_open()
        state = self._by_channel.get(topic_id)
        if state is None:
            raise BagError(f'topic id {topic_id} was not added to {self.path}')
        try:
            self._mcap.add_message(topic_id, log_time_ns, data,
                                   log_time_ns if publish_time_ns is None else publish_time_ns,
                                   sequence & 0xFFFFFFFF)
        except OSError as exc:
            self._fail()
            raise BagError(f'write to {self.mcap_path} failed: {exc.strerror}; the bag is '
                           f'incomplete (no {METADATA_FILE})') from None
        state.message_count += 1
        self.message_count += 1
        if log_time_ns < self._start_ns:
            self._start_ns = log_time_ns
        if log_time_ns > self._end_ns:
            self._end_ns = log_time_ns

    def topic_counts(self) -> dict[str, int]:
        """Messages written per topic."""
        return {name: t.message_count for name, t in self._topics.items()}

    def metadata(self) -> dict:
        """metadata.yaml's content for what has been written so far."""
        start = 0 if self.message_count == 0 else self._start_ns
        duration = 0 if self.message_count == 0 else self._end_ns - self._start_ns
        topics = [{'topic_metadata': {'name': t.name, 'type': t.msgtype.name,
                                      'serialization_format': MESSAGE_ENCODING,
                                      'offered_qos_profiles': [q.to_dict() for q in t.offered_qos],
                                      'type_description_hash': t.msgtype.type_hash},
                   'message_count': t.message_count} for t in self._topics.values()]
        info = {'version': BAG_VERSION, 'storage_identifier': STORAGE_IDENTIFIER,
                'duration': {'nanoseconds': duration},
                'starting_time': {'nanoseconds_since_epoch': start},
                'message_count': self.message_count, 'topics_with_message_count': topics,
                'compression_format': '', 'compression_mode': '',
                'relative_file_paths': [self.file_name],
                'files': [{'path': self.file_name, 'starting_time': {'nanoseconds_since_epoch': start},
                           'duration': {'nanoseconds': duration}, 'message_count': self.message_count}],
                'custom_data': dict(self.custom_data) or None, 'ros_distro': ROS_DISTRO}
        return {'rosbag2_bagfile_information': info}

    def close(self) -> None:
        """Complete the bag: last chunk, summary, rosbag2 metadata record, metadata.yaml.

        Raises:
            BagError: not open, or writing failed (then the bag stays incomplete).
        """
        self._require_open()
        metadata = self.metadata()
        try:
            self._mcap.add_metadata('rosbag2', {'serialized_metadata': yaml.safe_dump(
                metadata['rosbag2_bagfile_information'], sort_keys=False)})
            self._mcap.finish()
            self._file.sync()
            self._file.close()
            write_metadata_file(self.path, metadata)
        except OSError as exc:
            self._fail()
            raise BagError(f'closing {self.path} failed: {exc.strerror}; the bag is incomplete '
                           f'(no {METADATA_FILE})') from None
        self._state = 'closed'

    def abort(self) -> None:
        """Stop without completing: the file keeps its completed chunks, no metadata.yaml."""
        if self._state == 'open':
            self._fail()

    def _fail(self) -> None:
        if self._file is not None:
            try:
                self._file.close()
            except OSError:
                pass
        self._state = 'aborted'

    def _require_open(self) -> None:
        if self._state != 'open':
            raise BagError(f'bag {self.path} is not open (state: {self._state})')

    def __enter__(self) -> BagWriter:
        self.open()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> bool:
        if exc_type is None:
            self.close()
        else:
            self.abort()
        return False
