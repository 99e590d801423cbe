"""The rig's Fast DDS profile (fastdds_profile.xml), for every rig node unless the user has one.

Two of Fast DDS's periods, 3 s each by default, bound how long the rig waits. A node
started after another learns of it at that other's next participant announcement, so
the plant waited for peers already running. Readers acknowledge, and ask for what the
transport dropped, at a reliable writer's next heartbeat, so a node waited for its
readers' acknowledgements before exiting, and a lost sample came again that late. The
profile shortens the two periods to 0.5 s and 0.1 s (docs/design.md, QoS). It is applied
by pointing Fast DDS's profiles variable at it before rclpy starts, and only when the
middleware is Fast DDS and the user has not chosen a profile of their own (the variable
set, or DEFAULT_FASTRTPS_PROFILES.xml in the working directory, which Fast DDS loads by
itself).
"""

from __future__ import annotations

import os
from pathlib import Path

PROFILE_FILE = Path(__file__).with_name('fastdds_profile.xml')
ANNOUNCEMENT_PERIOD_S = 0.5
HEARTBEAT_PERIOD_S = 0.1
PROFILE_VARIABLES = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE')
WORKING_DIRECTORY_PROFILE = 'DEFAULT_FASTRTPS_PROFILES.xml'
FAST_DDS_RMWS = ('', 'rmw_fastrtps_cpp', 'rmw_fastrtps_dynamic_cpp')     # '': Jazzy's default, Fast DDS


def apply_rig_profile(environ=os.environ, cwd: Path | None = None) -> bool:
    """Point Fast DDS at the rig's profile in `environ` unless the user chose their own; True if it did.

    Call before rclpy.init: Fast DDS reads the variable when it makes the first participant.
    """
    if environ.get('RMW_IMPLEMENTATION', '') not in FAST_DDS_RMWS:
        return False
    if any(environ.get(name) for name in PROFILE_VARIABLES):
        return False
    if ((cwd or Path.cwd()) / WORKING_DIRECTORY_PROFILE).exists():
        return False
    environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(PROFILE_FILE)
    return True
