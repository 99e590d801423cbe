"""The controller link's options: what they put on the link, what they refuse, what the bag records."""

import pytest

from skyhook_bringup.launcher import _link_options, parse_args
from skyhook_bringup.network_link import NO_NETEM, LinkError, LinkOptions, namespace_names
from skyhook_bringup.rig_plan import LaunchError


def test_a_bare_link_has_no_qdisc_and_a_rate_alone_is_a_token_bucket():
    assert LinkOptions().qdisc_args() == []
    assert not LinkOptions(rate_mbit=10).needs_netem
    assert LinkOptions(rate_mbit=10).qdisc_args()[:3] == ['tbf', 'rate', '10mbit']


def test_delay_jitter_loss_reorder_and_rate_make_one_netem_qdisc():
    options = LinkOptions(delay_ms=5, jitter_ms=1, distribution='pareto', loss_pct=0.5, reorder_pct=2, rate_mbit=10)
    assert options.qdisc_args() == ['netem', 'delay', '5ms', '1ms', 'distribution', 'pareto', 'loss', '0.5%',
                                    'reorder', '2%', 'rate', '10mbit']
    assert options.netem_options() == ['--link-delay-ms', '--link-jitter-ms', '--link-loss-pct', '--link-reorder-pct']
    assert LinkOptions(delay_ms=5, jitter_ms=1, distribution='uniform').qdisc_args() == ['netem', 'delay', '5ms',
                                                                                         '1ms']


@pytest.mark.parametrize('options, message', [
    (LinkOptions(delay_ms=-1), '--link-delay-ms must be >= 0'),
    (LinkOptions(loss_pct=101), '--link-loss-pct must be <= 100'),
    (LinkOptions(distribution='gauss'), '--link-distribution must be one of'),
    (LinkOptions(reorder_pct=5), '--link-reorder-pct needs --link-delay-ms'),
    (LinkOptions(jitter_ms=1), '--link-jitter-ms needs --link-delay-ms'),
    (LinkOptions(partition_at_s=1.0, partition_for_s=0.0), '--link-partition AT_S FOR_S needs'),
])
def test_bad_options_are_refused_naming_the_option(options, message):
    with pytest.raises(LinkError, match=message.replace('.', r'\.')):
        options.check()


def test_the_description_the_bag_keeps_names_the_link_and_its_qdisc():
    described = LinkOptions(delay_ms=5).describe()
    assert described['delay_ms'] == 5 and described['qdisc'] == 'netem delay 5ms'
    assert described['rig_address'] == '10.203.0.1' and described['ecu_address'] == '10.203.0.2'
    assert 'SUBNET' in described['discovery']


def test_namespaces_carry_the_launchers_pid():
    assert namespace_names(1234) == ('skyhook-rig-1234', 'skyhook-ecu-1234')


def test_link_options_need_the_mode():
    with pytest.raises(LaunchError, match='the --link-\\* options need --controller-netns'):
        _link_options(parse_args(['--link-delay-ms', '5']))
    assert _link_options(parse_args([])) is None


def test_the_netem_reason_names_the_kernel_option():
    assert NO_NETEM == 'kernel has no sch_netem (CONFIG_NET_SCH_NETEM)'
