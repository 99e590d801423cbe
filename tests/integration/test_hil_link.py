"""The controller on another "host" (--controller-netns): its namespaces and veth link, a run
over it in realtime and in lockstep, netem's delay, a partition, and the refusals.

Needs root or CAP_NET_ADMIN (the CI runs as root); the netem test also a kernel with
sch_netem. Elsewhere they skip with the launcher's own reason.
"""

import json
import os
import re
import subprocess
import sys

import pytest
from hil_link import HilLauncher, applied_delays_s, left_behind, skip_without_link, skip_without_netem

from skyhook_bringup import network_link
from skyhook_recording import BagReader

pytestmark = [pytest.mark.integration, pytest.mark.slow]

TAU_S = 0.01
PERIOD_S = 0.001


def test_the_link_lives_in_its_two_namespaces_and_goes_with_them():
    skip_without_link()
    link = network_link.NetworkLink(network_link.LinkOptions(rate_mbit=50.0), owner_pid=os.getpid())
    link.create(watchdog=False)
    try:
        assert {link.rig, link.ecu} <= set(network_link.list_namespaces())
        assert 'tbf' in link.qdiscs() and '50Mbit' in link.qdiscs()
        routes = subprocess.run(['ip', '-n', link.ecu, 'route'], capture_output=True, text=True).stdout
        assert network_link.MULTICAST_ROUTE in routes
        addresses = subprocess.run(['ip', '-n', link.ecu, '-o', 'addr'], capture_output=True, text=True).stdout
        assert f'{network_link.ECU_ADDRESS}/30' in addresses and '127.0.0.1' in addresses
        link.set_link(False)
        state = subprocess.run(['ip', '-n', link.rig, '-o', 'link', 'show', network_link.RIG_DEVICE],
                               capture_output=True, text=True).stdout
        assert 'state DOWN' in state
        link.set_link(True)
        routes = subprocess.run(['ip', '-n', link.rig, 'route'], capture_output=True, text=True).stdout
        assert network_link.MULTICAST_ROUTE in routes, 'the multicast route must come back with the link'
        assert not left_behind([])          # nothing of the link in the host's namespace
    finally:
        link.remove()
    assert not left_behind([link.rig, link.ecu])


def test_a_realtime_run_over_the_link_measures_each_commands_delay(tmp_path):
    skip_without_link()
    launcher = HilLauncher(tmp_path / 'run', '--mode', 'realtime', '--tau-s', str(TAU_S), '--dwell-s', '2',
                           '--no-record', '--link-rate-mbit', '100')
    names = launcher.namespaces
    code = launcher.finish()
    assert code == 0, launcher.stderr[-3000:]
    assert not left_behind(names)
    analysis = launcher.analysis()
    applied = analysis['delay']['applied']
    assert applied['realized']['count'] > 500, applied
    assert min(applied_delays_s(analysis)) >= TAU_S - 1e-9, applied['histogram_s']
    assert analysis['configuration']['parameters']['link']['qdisc'].startswith('tbf')
    record = launcher.link_record()
    assert record['counters']['tx_packets'] > 2000, 'the states must cross the link'
    report = (tmp_path / 'run' / 'report.md').read_text()
    assert '## Realized delay' in report and 'veth link 10.203.0.1 <-> 10.203.0.2' in report
    assert re.search(r'\| realized \(total\) \| \d+ \| 10\.000 \|', report), report
    assert (tmp_path / 'run' / 'realized_delay.png').exists()


def test_a_lockstep_run_over_the_link_realizes_tau_exactly(tmp_path):
    skip_without_link()
    launcher = HilLauncher(tmp_path / 'run', '--mode', 'lockstep', '--tau-s', str(TAU_S), '--dwell-s', '2',
                           '--no-record')
    code = launcher.finish()
    assert code == 0, launcher.stderr[-3000:]
    applied = launcher.analysis()['delay']['applied']
    assert applied['realized']['count'] > 1000, applied
    assert applied_delays_s(launcher.analysis()) == [pytest.approx(TAU_S)], applied['histogram_s']
    assert applied['transport']['max'] == 0.0


def test_netem_delay_adds_to_every_applied_command(tmp_path):
    skip_without_netem()
    launcher = HilLauncher(tmp_path / 'run', '--mode', 'realtime', '--tau-s', str(TAU_S), '--dwell-s', '2.5',
                           '--no-record', '--link-delay-ms', '5')
    code = launcher.finish()
    assert code == 0, launcher.stderr[-3000:]
    analysis = launcher.analysis()
    assert min(applied_delays_s(analysis)) >= TAU_S + 0.005 - 1e-9, analysis['delay']['applied']['histogram_s']
    assert 'netem delay 5ms' in (tmp_path / 'run' / 'report.md').read_text()


def test_a_partition_engages_the_fail_safe_and_the_loop_resumes(tmp_path):
    skip_without_link()
    launcher = HilLauncher(tmp_path / 'run', '--mode', 'realtime', '--tau-s', str(TAU_S), '--dwell-s', '4',
                           '-p', 'plant:command_timeout_s=0.3', '--link-partition', '1.0', '1.0')
    code = launcher.finish()
    assert code == 0, launcher.stderr[-3000:]
    partition = launcher.link_record()['partition']
    assert partition['down_sim_s'] >= 1.0 and partition['up_sim_s'] > partition['down_sim_s'], partition
    events = launcher.analysis()['delay']['failsafe_events']
    assert [e['active'] for e in events] == [True, False], events
    engaged, released = events[0]['sim_s'], events[1]['sim_s']
    assert partition['down_sim_s'] < engaged < partition['down_sim_s'] + 1.0, (partition, events)
    assert released > partition['up_sim_s']
    plant_log = (tmp_path / 'run' / 'logs' / 'plant.log').read_text()
    assert 'control resumed' in plant_log
    summary = json.loads(re.search(r'summary (\{.*\})', plant_log).group(1))
    assert summary['command_timeouts'] == 1 and not summary['fallback_active']
    controller_log = (tmp_path / 'run' / 'logs' / 'controller.log').read_text()
    published = int(re.search(r'(\d+) commands', controller_log.splitlines()[-1]).group(1))
    with BagReader(tmp_path / 'run' / 'bag') as reader:
        counts = {topic: info.message_count for topic, info in reader.topics.items()}
    assert counts['/plant/state'] == summary['steps'] + 1, 'every state published is in the bag'
    assert counts['/damper/command'] == published, 'every command published is in the bag'
    report = (tmp_path / 'run' / 'report.md').read_text()
    assert re.search(r'Fail-safe \(from the plant\'s /diagnostics\): engaged at sim [\d.]+ s; released', report)


def test_netem_options_on_a_kernel_without_netem_are_refused_in_one_line(tmp_path):
    skip_without_link()
    if not network_link.netem_missing():
        pytest.skip('this kernel has sch_netem')
    launcher = HilLauncher(tmp_path / 'run', '--link-delay-ms', '5', '--link-loss-pct', '1')
    names = launcher.namespaces
    assert launcher.finish(timeout_s=60) == 2
    errors = [line for line in launcher.stderr.splitlines() if line.startswith('error:')]
    assert errors == ['error: --link-delay-ms, --link-loss-pct: kernel has no sch_netem (CONFIG_NET_SCH_NETEM)']
    assert not left_behind(names)


def test_without_net_admin_the_mode_says_so_and_exits_2(tmp_path):
    if not network_link.has_net_admin() or not os.path.exists('/usr/bin/setpriv'):
        pytest.skip('needs CAP_NET_ADMIN (to drop it) and setpriv')
    command = ['setpriv', '--inh-caps=-net_admin', '--bounding-set=-net_admin', sys.executable, '-m',
               'skyhook_bringup.launcher', '--out', str(tmp_path / 'run'), '--controller-netns']
    result = subprocess.run(command, capture_output=True, text=True, timeout=60)
    assert result.returncode == 2, result.stderr
    assert result.stderr.strip().splitlines() == [f'error: --controller-netns {network_link.NO_PRIVILEGE}']
