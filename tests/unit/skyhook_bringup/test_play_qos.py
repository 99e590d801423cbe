"""config/play_qos.yaml: the stock player's QoS overrides for the rig's per-step topics."""

from pathlib import Path

import yaml

from skyhook_common import topics
from skyhook_recording.config import RIG_TOPIC_TYPES

PLAY_QOS = Path(__file__).parents[3] / 'ros2_ws' / 'src' / 'skyhook_bringup' / 'config' / 'play_qos.yaml'
# The policy keys of rosbag2's --qos-profile-overrides-path file (its QoS overrides tutorial).
ROSBAG2_POLICIES = {'history', 'depth', 'reliability', 'durability', 'deadline', 'lifespan', 'liveliness',
                    'liveliness_lease_duration', 'avoid_ros_namespace_conventions'}


def test_every_per_step_topic_is_played_reliable_and_keep_all():
    overrides = yaml.safe_load(PLAY_QOS.read_text())
    assert set(overrides) == set(topics.JOINT_STATE_LAYOUTS) and set(overrides) <= set(RIG_TOPIC_TYPES)
    for topic, policies in overrides.items():
        assert set(policies) <= ROSBAG2_POLICIES, topic
        assert policies == {'history': 'keep_all', 'reliability': 'reliable', 'durability': 'volatile'}, topic
