"""Bag-level determinism of the recorded closed loop: the same configuration twice, the same bytes.

Road, plant in lockstep, controller (on-off skyhook, the paper's delay model, tau =
0.01 s) and recorder as processes, run twice; every /plant/state and /damper/command
in the two bags must be byte for byte the same serialized message (CDR, stamps
included), message by message. The plant-only version is test_plant_determinism.py.
"""

import numpy as np
import pytest
from soak import RecordedRig, RigSetup

from skyhook_bringup.node_processes import wait_all
from skyhook_common.topics import DAMPER_COMMAND, PLANT_STATE
from skyhook_recording import BagReader, leading_time_ns

pytestmark = pytest.mark.integration

SIM_S = 5.0
STEPS = 5000
PERIOD_NS = 1_000_000
TOPICS = (PLANT_STATE, DAMPER_COMMAND)


def recorded_run(root):
    """One recorded run to the plant's duration; {topic: [(stamp ns, CDR bytes), ...]} and the bag."""
    rig = RecordedRig(root, RigSetup(sim_s=SIM_S, freqs_hz=[1.3, 10.6], tau_s=0.01))
    try:
        assert rig.wait_plant(180.0), rig.log_tails()
        assert wait_all([rig.nodes['road'], rig.nodes['controller']], 60.0), 'both notice the plant has gone'
        assert rig.recorder.returncode is None, 'the recorder outlives the rig: it records until stopped'
        codes = rig.finish()
    finally:
        rig.stop()
    assert set(codes.values()) == {0}, f'{codes}\n{rig.log_tails()}'
    summary = rig.summary()
    assert summary['steps'] == STEPS and summary['command_timeouts'] == 0 and summary['fallback_steps'] == 0
    with BagReader(rig.bag) as reader:
        return {topic: [(leading_time_ns(m.data), m.data) for m in reader.messages([topic])]
                for topic in TOPICS}, rig.bag


def test_two_recorded_closed_loop_runs_have_bit_identical_states_and_commands(tmp_path):
    first, bag = recorded_run(tmp_path / 'first')
    second, _ = recorded_run(tmp_path / 'second')
    for topic in TOPICS:
        a, b = first[topic], second[topic]
        assert len(a) == len(b) == STEPS + 1, (topic, len(a), len(b))
        assert [stamp for stamp, _ in a] == [k * PERIOD_NS for k in range(STEPS + 1)], topic
        differ = [k for k, (x, y) in enumerate(zip(a, b)) if x != y]
        assert not differ, (f'{topic}: {len(differ)} messages differ, the first at stamp {a[differ[0]][0]} ns:'
                            f'\n{a[differ[0]][1].hex()}\n{b[differ[0]][1].hex()}')
    with BagReader(bag) as reader:   # a loop that did something: the car moved, the damper switched
        body = np.array([reader.decode(m).position[1] for m in reader.messages([PLANT_STATE])])
        coefficient = np.array([(c.effort[0] / c.velocity[0]) for c in map(reader.decode, reader.messages(
            [DAMPER_COMMAND])) if abs(c.velocity[0]) > 1e-6])
    assert np.max(np.abs(body)) > 1e-3
    assert np.ptp(coefficient) > 100.0, 'commands between c_min (3.9) and c_max (588 N s/m)'
