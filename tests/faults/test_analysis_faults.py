"""The analysis node under bad input: rejected, counted, and the measurement undisturbed."""

import json
import math

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import JointState
from topic_probe import TopicProbe, last_status

from skyhook_bringup.node_processes import NodeProcess
from skyhook_common.topics import (
    ANALYSIS_TRANSMISSIBILITY,
    DIAGNOSTICS,
    PLANT_STATE,
    ROAD_PROFILE,
    TRANSMISSIBILITY_FIELDS,
)

pytestmark = pytest.mark.integration

FREQ_HZ = 4.0
GAIN = 0.5           # the fake plant's body follows the road with this gain and no lag


def _joint_state(t_ns, names, position, velocity):
    msg = JointState(name=list(names), position=list(position), velocity=list(velocity))
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t_ns, 1_000_000_000)
    return msg


def test_bad_input_on_every_topic_is_rejected_and_the_dwell_is_still_measured_exactly(tmp_path):
    analysis = NodeProcess('skyhook_analysis', 'analysis_node', tmp_path / 'analysis.log',
                           {'report_dir': str(tmp_path), 'parameter_timeout_s': 1.0, 'plant_gone_timeout_s': 1.0,
                            'offline_reference': False})
    w = 2 * math.pi * FREQ_HZ
    with TopicProbe({ANALYSIS_TRANSMISSIBILITY: JointState, DIAGNOSTICS: DiagnosticArray}) as probe:
        road_pub = probe.publisher(JointState, ROAD_PROFILE)
        state_pub = probe.publisher(JointState, PLANT_STATE)
        assert probe.wait_for(lambda: road_pub.get_subscription_count() and state_pub.get_subscription_count(), 30)
        bad = 0
        for k in range(6001):      # 6 s at 1 kHz, bad messages mixed in
            t_ns = k * 1_000_000
            x, v = 0.01 * math.sin(w * k * 1e-3), 0.01 * w * math.cos(w * k * 1e-3)
            road_pub.publish(_joint_state(t_ns, ['road'], [x], [v]))
            state_pub.publish(_joint_state(t_ns, ['wheel', 'body'], [x, GAIN * x], [v, GAIN * v]))
            if k % 500 == 250:
                road_pub.publish(_joint_state(t_ns, ['road'], [math.nan], [0.0]))          # not finite
                road_pub.publish(_joint_state(t_ns, ['road'], [x + 1e-3], [v]))            # duplicated stamp
                state_pub.publish(_joint_state(t_ns, ['wheel', 'body'], [x, GAIN * x], [v, GAIN * v]))  # repeat
                road_pub.publish(_joint_state(t_ns - 5_000_000, ['road'], [x], [v]))       # backwards
                state_pub.publish(_joint_state(t_ns + 1, ['body', 'wheel'], [x, x], [v, v]))   # wrong names
                state_pub.publish(_joint_state(t_ns + 1, ['wheel', 'body'], [x], [v, v]))      # wrong length
                state_pub.publish(_joint_state(t_ns + 1, ['wheel', 'body'], [x, math.inf], [v, v]))
                bad += 6
        assert analysis.wait(60) == 0, analysis.log_text()[-2000:]
        assert probe.wait_for(lambda: probe.messages[ANALYSIS_TRANSMISSIBILITY], 10)
        _, values = last_status(probe.messages[DIAGNOSTICS], 'skyhook_analysis: analysis')
    report = json.loads((tmp_path / 'analysis.json').read_text())
    assert report['rejected'] == bad
    assert report['received'][ROAD_PROFILE] == 6001 and report['received'][PLANT_STATE] == 6001
    assert report['repeated'] == {PLANT_STATE: 12}, 'an unchanged repeat is skipped, not rejected'
    assert int(values[f'repeated {PLANT_STATE}']) == 12
    assert int(values['rejected /road/profile not_finite:position']) == 12
    assert int(values['rejected /road/profile stamp_not_increasing']) == 24
    assert int(values['rejected /plant/state wrong_names']) == 12
    (dwell,) = report['dwells']
    assert dwell['freq_hz'] == pytest.approx(FREQ_HZ, rel=1e-7)
    assert dwell['harmonic_ratio'] == pytest.approx(GAIN, rel=1e-9)
    assert dwell['peak_ratio'] == pytest.approx(GAIN, rel=1e-9)
    assert dwell['steady'] is True
    (published,) = probe.messages[ANALYSIS_TRANSMISSIBILITY]
    assert published.position[TRANSMISSIBILITY_FIELDS.index('harmonic_ratio')] == dwell['harmonic_ratio']
    assert report['configuration']['source'] == 'none'       # no plant node: measurements only
