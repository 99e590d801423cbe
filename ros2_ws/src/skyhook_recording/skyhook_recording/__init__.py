"""Recording and replay of the skyhook rig: rosbag2 bags (metadata.yaml version 9 + one MCAP file).

No rclpy in the bag modules: the recorder and replay nodes only move serialized messages
between the ROS graph and these classes, and the offline tools (rebuild, compare, tests)
use them directly.

A bag is a directory holding `metadata.yaml` (rosbag2 version 9, written last, on a
clean close) and `<dir name>_0.mcap`: profile `ros2`, schemas `ros2msg` with the full
message definitions, message encoding `cdr`, the publishers' offered QoS and the type
hash in each channel's metadata, chunk and message indexes, statistics and the
`rosbag2` metadata record in the summary; this is what rosbag2's own MCAP plugin
writes, so `ros2 bag info/play`, Foxglove, the mcap readers and rosbags open it.

Crash safety: every completed chunk goes straight to the operating system (no
user-space buffer), so after SIGKILL the file is readable up to its last completed
chunk; `rebuild_bag` turns such a file back into a complete bag. A directory without
metadata.yaml is an incomplete bag, never passed off as complete.
"""

from .compare import Command, ComparisonResult, Mismatch, compare_commands, read_commands
from .errors import BagError
from .message_types import (
    MessageType,
    deserialize,
    has_header,
    leading_time_ns,
    message_type,
    message_type_from_definition,
)
from .metadata import read_metadata_file, write_metadata_file
from .qos import OfferedQos
from .reader import BagMessage, BagReader, TopicInfo, find_mcap
from .rebuild import RebuildResult, rebuild_bag
from .writer import BagWriter

__all__ = [
    'BagError',
    'BagMessage',
    'BagReader',
    'BagWriter',
    'Command',
    'ComparisonResult',
    'MessageType',
    'Mismatch',
    'OfferedQos',
    'RebuildResult',
    'TopicInfo',
    'compare_commands',
    'deserialize',
    'find_mcap',
    'has_header',
    'leading_time_ns',
    'message_type',
    'message_type_from_definition',
    'read_commands',
    'read_metadata_file',
    'rebuild_bag',
    'write_metadata_file',
]
