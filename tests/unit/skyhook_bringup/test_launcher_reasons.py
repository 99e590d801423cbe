"""What the launcher says of a node that exited because a second publisher sent on a rig topic."""

from skyhook_bringup.launcher import _second_publisher_reason


def test_the_topics_come_from_the_nodes_log(tmp_path):
    log = tmp_path / 'plant.log'
    log.write_text('[INFO] [1.0] [plant]: plant ready\n'
                   '[ERROR] [2.0] [plant]: second publisher on /rig/road/profile: the messages of two publishers '
                   'interleave (publication sequence number 502 continues ...)\n'
                   '[ERROR] [2.5] [plant]: second publisher on /rig/damper/command: the messages ...\n'
                   '[INFO] [9.0] [plant]: plant done (duration reached): ... wall; second publisher on '
                   '/rig/road/profile, /rig/damper/command (exit 4); summary {"status": 4}\n')
    assert _second_publisher_reason(log) == 'second publisher on /rig/road/profile, /rig/damper/command'
    assert _second_publisher_reason(tmp_path / 'missing.log') == 'a second publisher on a rig topic'
