"""rosbag2's metadata.yaml (version 9): the format constants and the file's writing and reading."""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

import yaml
from mcap.writer import CompressionType

from .errors import BagError

BAG_VERSION = 9
ROS_DISTRO = 'jazzy'
STORAGE_IDENTIFIER = 'mcap'
METADATA_FILE = 'metadata.yaml'
MCAP_PROFILE = 'ros2'
SCHEMA_ENCODING = 'ros2msg'
MESSAGE_ENCODING = 'cdr'
LIBRARY = 'skyhook_recording bag writer'
COMPRESSIONS = {'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4, 'none': CompressionType.NONE}
DEFAULT_CHUNK_SIZE_BYTES = 256 * 1024
MIN_CHUNK_SIZE_BYTES = 1024
INFINITE_NS = 2**63 - 1
MCAP_MAGIC = b'\x89MCAP0\r\n'
# Every key rosbag2 (Jazzy, version 9) reads from metadata.yaml, in the order it writes them.
METADATA_KEYS = ('version', 'storage_identifier', 'duration', 'starting_time', 'message_count',
                 'topics_with_message_count', 'compression_format', 'compression_mode',
                 'relative_file_paths', 'files', 'custom_data', 'ros_distro')
TOPIC_METADATA_KEYS = ('name', 'type', 'serialization_format', 'offered_qos_profiles',
                       'type_description_hash')
QOS_KEYS = ('history', 'depth', 'reliability', 'durability', 'deadline', 'lifespan', 'liveliness',
            'liveliness_lease_duration', 'avoid_ros_namespace_conventions')
FILE_KEYS = ('path', 'starting_time', 'duration', 'message_count')


def write_metadata_file(bag_dir: Path, metadata: Mapping) -> None:
    """Write metadata.yaml atomically (temporary file, fsync, rename)."""
    target = Path(bag_dir) / METADATA_FILE
    tmp = target.with_suffix('.yaml.tmp')
    with open(tmp, 'w', encoding='utf-8') as handle:
        yaml.safe_dump(dict(metadata), handle, sort_keys=False, default_flow_style=False)
        handle.flush()
        os.fsync(handle.fileno())
    os.replace(tmp, target)


def read_metadata_file(bag_dir: Path | str) -> dict:
    """The rosbag2_bagfile_information mapping of a bag's metadata.yaml.

    Raises:
        BagError: missing or not a rosbag2 metadata file.
    """
    path = Path(bag_dir) / METADATA_FILE
    try:
        content = yaml.safe_load(path.read_text(encoding='utf-8'))
        return content['rosbag2_bagfile_information']
    except FileNotFoundError:
        raise BagError(f'{path} is missing: the bag is incomplete (recover it with '
                       f'bag_rebuild {bag_dir})') from None
    except (yaml.YAMLError, KeyError, TypeError) as exc:
        raise BagError(f'{path} is not rosbag2 metadata: {exc}') from None
