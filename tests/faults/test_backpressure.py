"""Back-pressure: an observer stopped mid-run (SIGSTOP) loses nothing in lockstep.

The recorder is frozen while the lockstep plant runs, with the plant's writer history and
the recorder's reader history cut to DEPTH messages. With `observer_max_lag_s` the plant
holds until the recorder catches up, and the bag has every step. Without it (the control
case) the recorder stays frozen until the plant is twice DEPTH steps further on, so the
history cannot hold what it missed: the recorder loses messages and counts them, which
shows that the first test can fail.
"""

from __future__ import annotations

import re
import signal
import time

import pytest
from rig_fixture import Rig
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import TimeReference
from topic_probe import TopicProbe

from skyhook_common.stamps import stamp_to_ns
from skyhook_common.topics import CLOCK, OBSERVER_PROGRESS, PLANT_SIGNALS, PLANT_STATE
from skyhook_recording import BagReader

pytestmark = pytest.mark.integration

DEPTH = 2000              # messages of history on both sides: past the road's 0.5 s lead and the 256-step look
SIM_S = 10.0
FROZEN_S = 3.0            # the stimulus with the bound on: how long the recorder is stopped
OVERRUN_S = 2 * DEPTH * 1e-3   # without it: the sim time the plant runs on while the recorder is stopped
ROAD = {'profile': 'harmonic', 'harmonic.freq_hz': 2.0, 'harmonic.amplitude_m': 0.01,
        'harmonic.duration_s': SIM_S + 1.0}


def run_with_frozen_recorder(logs, observer_max_lag_s: float):
    """The recorded passive rig with the recorder SIGSTOPped once it has recorded 1 s.

    With the bound on, it stays stopped for FROZEN_S (the plant holds meanwhile); with it
    off, until the plant's clock is OVERRUN_S further on.
    """
    overrides = {'plant': {'damper_mode': 'passive', 'duration_s': SIM_S, 'history_depth': DEPTH,
                           'observer_max_lag_s': observer_max_lag_s},
                 'recorder': {'qos_depth': DEPTH}, 'road': ROAD}
    probe_topics = {OBSERVER_PROGRESS: TimeReference, CLOCK: Clock}
    # the plant waits for the probe's /clock reader before step 0: the control case reads the clock
    with TopicProbe(probe_topics) as probe, Rig(logs, overrides, readers=(CLOCK,), record=True) as rig:
        rig.start()
        recorder = rig['recorder']

        def recorded_past(t_s):
            return any(r.source == 'recorder' and stamp_to_ns(r.header.stamp) > t_s * 1e9
                       for r in probe.messages[OBSERVER_PROGRESS])

        assert probe.wait_for(lambda: recorded_past(1.0), 60.0), rig.tail()
        recorder.send(signal.SIGSTOP)
        try:
            if observer_max_lag_s > 0.0:
                time.sleep(FROZEN_S)
            else:
                # the first clock the probe has may be at or after the stop: that only makes the wait longer
                assert probe.wait_for(lambda: probe.messages[CLOCK], 60.0), rig.tail()
                frozen_at_ns = stamp_to_ns(probe.messages[CLOCK][-1].clock)
                assert probe.wait_for(lambda: stamp_to_ns(probe.messages[CLOCK][-1].clock)
                                      > frozen_at_ns + OVERRUN_S * 1e9, 120.0), rig.tail()
        finally:
            recorder.send(signal.SIGCONT)
        assert rig.wait_for_plant(120.0) == 0, rig.tail()
        rig.assert_clean_stop()
        with BagReader(rig.bag) as reader:
            counts = {name: t.message_count for name, t in reader.topics.items()}
        lost = int(re.search(r'closed: .*; (\d+) lost', recorder.log_text()).group(1))
        return counts, lost, rig.summary(), rig['plant'].log_text()


def test_lockstep_plant_holds_for_a_frozen_recorder_and_the_bag_has_every_step(tmp_path):
    counts, lost, summary, plant_log = run_with_frozen_recorder(tmp_path, observer_max_lag_s=0.2)
    steps = summary['steps']
    context = (counts, lost, summary)
    assert counts[PLANT_STATE] == steps + 1, context
    assert counts[CLOCK] == steps + 1, context
    assert counts[PLANT_SIGNALS] == steps, context
    assert lost == 0, context
    assert summary['observer_holds'] >= 1 and summary['observer_hold_s'] > 1.0, context
    assert 'observer recorder is' in plant_log     # the hold is said, naming whom it waits for
    assert summary['observers'] == ['recorder'] and summary['observer_stalls'] == 0


def test_without_back_pressure_the_frozen_recorder_loses_messages(tmp_path):
    """The control case: the same stall with the bound off loses messages, and the recorder counts them."""
    counts, lost, summary, _ = run_with_frozen_recorder(tmp_path, observer_max_lag_s=0.0)
    assert summary['observer_holds'] == 0
    assert counts[PLANT_STATE] < summary['steps'] + 1, (counts, lost, summary)
    assert lost > 0, (counts, lost, summary)
