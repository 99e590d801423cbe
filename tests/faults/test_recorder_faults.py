"""The recorder stopped or killed in the middle of a recorded closed-loop run.

The rig must not depend on its recorder: the plant reaches its duration under control
and the controller answers every state. What the recorder wrote before it went is
intact: after SIGINT a finished bag, after SIGKILL one that bag_rebuild completes
up to its last chunk; either way each topic in the bag is a gapless prefix of what the
rig published.
"""

import signal

import pytest
from sensor_msgs.msg import JointState
from soak import RecordedRig, RigSetup
from topic_probe import TopicProbe

from skyhook_common.stamps import stamp_to_ns
from skyhook_common.topics import CLOCK, DAMPER_COMMAND, PLANT_SIGNALS, PLANT_STATE
from skyhook_recording import BagError, BagReader, leading_time_ns, read_metadata_file
from skyhook_recording.verbs import rebuild as bag_rebuild

pytestmark = pytest.mark.integration

SIM_S = 8.0
STEPS = 8000
PERIOD_NS = 1_000_000
SETUP = dict(sim_s=SIM_S, freqs_hz=[1.3, 10.6], extra_state_subscribers=1,
             recorder={'chunk_size_bytes': 16 * 1024})   # small chunks: a kill loses little
KILL_AFTER_STATES = 3000


def run_and_interrupt(tmp_path, sig):
    """The recorded rig with a probe on states and commands; `sig` to the recorder mid-run.

    Returns (rig, exit codes, probe messages, recorder's exit code).
    """
    with TopicProbe({PLANT_STATE: JointState, DAMPER_COMMAND: JointState}) as probe:
        rig = RecordedRig(tmp_path / 'run', RigSetup(**SETUP))
        try:
            mcap_file = rig.bag / 'bag_0.mcap'
            started = probe.wait_for(lambda: len(probe.messages[PLANT_STATE]) >= KILL_AFTER_STATES
                                     and mcap_file.stat().st_size > 128 * 1024, 120.0)   # ~1000 steps written
            assert started, rig.log_tails()
            assert rig.plant.returncode is None, 'the recorder goes in the middle of the run'
            rig.recorder.send(sig)
            recorder_code = rig.recorder.wait(60.0)
            assert rig.wait_plant(180.0), rig.log_tails()
            codes = rig.finish()
        finally:
            rig.stop()
        assert probe.wait_for(lambda: min(len(m) for m in probe.messages.values()) >= STEPS + 1, 30.0), 'states missing'
    return rig, codes, probe.messages, recorder_code


def check_rig_carried_on(rig, codes, probed):
    """Plant to its duration under control; every state published and answered."""
    assert (codes['plant'], codes['road'], codes['controller']) == (0, 0, 0), rig.log_tails()
    summary = rig.summary()
    assert summary['end_reason'] == 'duration reached' and summary['steps'] == STEPS, summary
    assert summary['command_timeouts'] == 0 and summary['fallback_steps'] == 0, summary
    states = [stamp_to_ns(m.header.stamp) for m in probed[PLANT_STATE]]
    assert states == list(range(0, (STEPS + 1) * PERIOD_NS, PERIOD_NS)), f'{PLANT_STATE}: a step missing'
    # The lockstep plant waited for the answer to every state (no timeout above). The probe's
    # command subscription may match the controller a moment after the first answers went
    # out (nothing waits for it), so from the probe: a gapless run to the last step.
    commands = [stamp_to_ns(m.header.stamp) for m in probed[DAMPER_COMMAND]]
    assert commands and commands[0] < 100 * PERIOD_NS, f'{DAMPER_COMMAND}: the probe saw no early answers'
    assert commands == list(range(commands[0], (STEPS + 1) * PERIOD_NS, PERIOD_NS)), \
        f'{DAMPER_COMMAND}: a step missing'


def check_bag_is_a_prefix(bag, probed):
    """Each topic's messages are the first n the rig published, n short of the whole run."""
    with BagReader(bag) as reader:
        counts = {name: t.message_count for name, t in reader.topics.items()}
        for topic in (CLOCK, PLANT_STATE, PLANT_SIGNALS, DAMPER_COMMAND):
            messages = list(reader.messages([topic]))
            stamps = [leading_time_ns(m.data) for m in messages]
            assert stamps == [k * PERIOD_NS for k in range(len(stamps))], f'{topic}: a gap'
            assert [m.sequence for m in messages] == list(range(1, len(messages) + 1)), topic
        # what the recorder had written (SIGKILL) or received (SIGINT) when it went: not all of the run
        assert 500 <= counts[PLANT_STATE] < STEPS + 1, counts
        for topic in (PLANT_STATE, DAMPER_COMMAND):
            # Matched by stamp: the probe may have missed the very first commands (see above).
            live = {stamp_to_ns(m.header.stamp): (*m.position, *m.velocity, *m.effort) for m in probed[topic]}
            recorded = [(stamp_to_ns(msg.header.stamp), (*msg.position, *msg.velocity, *msg.effort))
                        for msg in map(reader.decode, reader.messages([topic]))]
            seen = [(stamp, values) for stamp, values in recorded if stamp in live]
            assert len(seen) >= len(recorded) - 100, f'{topic}: the probe saw the recorded run'
            assert all(live[stamp] == values for stamp, values in seen), \
                f'{topic}: the bag holds what crossed the topic'
    return counts


def test_recorder_sigint_mid_run_finishes_its_bag_and_the_rig_carries_on(tmp_path):
    rig, codes, probed, recorder_code = run_and_interrupt(tmp_path, signal.SIGINT)
    assert recorder_code == 0, rig.recorder.log_text()[-2000:]
    check_rig_carried_on(rig, codes, probed)
    counts = check_bag_is_a_prefix(rig.bag, probed)   # readable as it is: finished
    info = read_metadata_file(rig.bag)
    assert {t['topic_metadata']['name']: t['message_count'] for t in info['topics_with_message_count']} == counts
    assert info['custom_data']['lost_messages'] == '0'
    assert 'closed' in rig.recorder.log_text()


def test_recorder_sigkill_mid_run_leaves_a_bag_rebuilt_to_its_last_chunk_and_the_rig_carries_on(tmp_path):
    rig, codes, probed, recorder_code = run_and_interrupt(tmp_path, signal.SIGKILL)
    assert recorder_code == -signal.SIGKILL
    check_rig_carried_on(rig, codes, probed)
    assert not (rig.bag / 'metadata.yaml').exists()
    with pytest.raises(BagError, match='bag_rebuild'):
        BagReader(rig.bag).open()
    assert bag_rebuild.main([str(rig.bag)]) == 0
    assert read_metadata_file(rig.bag)['custom_data']['rebuilt_from_truncated'] == 'true'
    check_bag_is_a_prefix(rig.bag, probed)
