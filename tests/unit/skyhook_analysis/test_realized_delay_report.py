"""The report's realized-delay section: the split, the link, the fail-safe's timeline, and
when the predictions are re-run with the measured delay."""

from skyhook_analysis.live.applied_delay import AppliedDelayMeter
from skyhook_analysis.report.realized_delay import differs_from_tau, network_delay_s, section_lines
from skyhook_analysis.report.rig_configuration import RigConfiguration

MS = 1_000_000
PLANT = {'damper_mode': 'force', 'mode': 'realtime', 'period_s': 0.001}
CONTROLLER = {'tau_s': 0.01, 'law': 'skyhook_on_off', 'delay_applies_to': 'relative_velocity', 'period_s': 0.001}


def _summary(lateness_ms):
    states = {}
    meter = AppliedDelayMeter(states.get)
    for k, late in enumerate(lateness_ms):
        stamp = (20 + k) * MS
        states[0.001 * k + 0.5] = stamp - 10 * MS
        meter.add_command(stamp, 100.0 + k, 0.001 * k + 0.5)
        meter.add_signals([stamp + late * MS], [100.0 + k])
    return meter.summary()


def test_over_a_netem_link_the_network_part_is_its_round_trip_and_the_rest_is_scheduling():
    config = RigConfiguration({'plant': PLANT, 'controller': CONTROLLER,
                               'link': {'delay_ms': 5.0, 'qdisc': 'netem delay 5ms', 'rig_address': '10.203.0.1',
                                        'ecu_address': '10.203.0.2'}})
    assert network_delay_s(config) == 0.010
    summary = _summary([10, 10, 12, 10])
    text = '\n'.join(section_lines(config, summary, {}, [], None, [(1.5, True), (3.25, False)]))
    assert 'veth link 10.203.0.1 <-> 10.203.0.2' in text and 'qdisc netem delay 5ms' in text
    assert '| realized (total) | 4 | 20.000 |' in text
    assert 'network 10.000 ms' in text and 'host scheduling and the rest 0.500 ms' in text
    assert 'engaged at sim 1.500 s; released at sim 3.250 s' in text
    assert differs_from_tau(config, summary)


def test_lockstep_on_loopback_needs_no_predictions_of_its_own():
    config = RigConfiguration({'plant': {**PLANT, 'mode': 'lockstep'}, 'controller': CONTROLLER})
    summary = _summary([0, 0, 0])
    text = '\n'.join(section_lines(config, summary, {}, [], None))
    assert 'loopback (controller on this host)' in text and 'network 0.000 ms (loopback: none)' in text
    assert not differs_from_tau(config, summary)


def test_a_semi_active_damper_is_not_measured_and_says_why():
    config = RigConfiguration({'plant': {**PLANT, 'damper_mode': 'semi_active'}, 'controller': CONTROLLER})
    text = '\n'.join(section_lines(config, _summary([0]), {}, [], None))
    assert 'Not measured with damper_mode `semi_active`' in text
