"""The recorder, replay and live view nodes' parameters (declared, checked and documented from here).

The config objects (config.py) check what a single range cannot: topic specs, remaps,
compression names against the writer's.
"""

from __future__ import annotations

from skyhook_common import topics as rig
from skyhook_common.parameters import Parameter, ParameterSpec
from skyhook_common.topics import CLOCK, RIG_QOS_DEPTH

from .metadata import COMPRESSIONS, DEFAULT_CHUNK_SIZE_BYTES, MIN_CHUNK_SIZE_BYTES

POSITIVE = {'minimum': 0.0, 'exclusive_minimum': True}
NON_NEGATIVE = {'minimum': 0.0}
#: the live view's default decimation (live_view_node and the recorder): 1 in 10 messages of the per-step topics
DECIMATE_PER_STEP = 10
PER_STEP_NOTE = ', '.join((rig.ROAD_PROFILE, rig.PLANT_STATE, rig.PLANT_SIGNALS, rig.DAMPER_COMMAND, CLOCK))

RECORDER = ParameterSpec('recorder', [
    Parameter('output', '', 'bag directory to create (must not exist)', checked_by='a new directory'),
    Parameter('topics', ('',), 'topics to record: "/name" (rig topics, in the recorder\'s namespace; the bag holds '
              'the resolved names) or "/name=pkg/msg/Type"; empty: every rig topic'),
    Parameter('chunk_size_bytes', DEFAULT_CHUNK_SIZE_BYTES, 'MCAP chunk size; at most this is lost on SIGKILL',
              'bytes', minimum=MIN_CHUNK_SIZE_BYTES),
    Parameter('compression', 'zstd', 'chunk compression', choices=tuple(COMPRESSIONS)),
    Parameter('qos_depth', RIG_QOS_DEPTH, 'keep-last depth of the reliable subscriptions (default the rig QoS depth)',
              minimum=1),
    Parameter('discover', False, 'also record every other topic on the graph'),
    Parameter('ready_file', '', 'file written once the subscriptions exist ("" = none)'),
    Parameter('ready_topics', ('',), 'topics whose publishers must be matched before the ready file is written'),
    Parameter('live_view_port', -1, 'also serve the recorded rig topics to the Foxglove app, as live_view_node does, '
              'on this TCP port of 127.0.0.1 (-1: no live view; 0: a free port, logged)', minimum=-1, maximum=65535),
    Parameter('live_view_decimate_per_step', DECIMATE_PER_STEP, 'with live_view_port: send every N-th message of '
              f'the per-step topics ({PER_STEP_NOTE}; 1 = every one); the other topics whole', minimum=1),
])

REPLAY = ParameterSpec('replay', [
    Parameter('bag', '', 'bag directory or .mcap file to play', checked_by='a readable bag'),
    Parameter('bag_namespace', '', 'namespace of the rig to play from a bag of namespaced rigs ("/" the root; "": '
              'the one the bag holds); its topics are played by their rig names, relative to the node\'s namespace'),
    Parameter('topics', ('',), f'topics to play (rig names); empty: all but {CLOCK}'),
    Parameter('remap', ('',), '"/from=/to" (or "/from:=/to") entries', checked_by='/from=/to'),
    Parameter('rate', 1.0, 'speed factor; 0: as fast as the consumers allow', **NON_NEGATIVE),
    Parameter('start_offset_s', 0.0, 'skip this much of the bag', 's', **NON_NEGATIVE),
    Parameter('stop_offset_s', -1.0, 'stop at this offset from the start (< 0: the end)', 's'),
    Parameter('publish_clock', True, f'publish {CLOCK} from the bag; false: follow {CLOCK}'),
    Parameter('preview_s', 0.5, 'follow mode: publish this far ahead of the followed clock', 's', **NON_NEGATIVE),
    Parameter('clock_period_s', 0.0, f'least sim time between {CLOCK} messages', 's', **NON_NEGATIVE),
    Parameter('lockstep_topic', '', 'played topic whose messages are each answered ("" = none)'),
    Parameter('lockstep_reply_topic', '', 'topic of the answers (same header.stamp)'),
    Parameter('reply_timeout_s', 5.0, 'wait for an answer at most this long', 's', **POSITIVE),
    Parameter('wait_for_subscribers_s', 5.0, 'wait this long for subscribers before playing', 's', **NON_NEGATIVE),
    Parameter('min_subscribers', 1, 'subscribers each played topic must have first', minimum=0),
    Parameter('clock_silent_timeout_s', 10.0, f'follow mode: stop when the followed {CLOCK} has not advanced for '
              'this long after it started (0 = never)', 's', **NON_NEGATIVE),
    Parameter('qos_depth', RIG_QOS_DEPTH, 'keep-last depth of the reliable publishers', minimum=1),
])

LIVE_VIEW = ParameterSpec('live_view', [
    Parameter('port', 8765, 'TCP port of the Foxglove WebSocket server, on 127.0.0.1 only (0: a free port, '
              'logged)', minimum=0, maximum=65535),
    Parameter('decimate_per_step', DECIMATE_PER_STEP, 'send every N-th message of the per-step topics '
              f'({PER_STEP_NOTE}; 1 = every one); the other topics whole', minimum=1),
])
