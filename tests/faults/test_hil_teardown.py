"""--controller-netns leaves nothing behind: no namespace, no veth, no qdisc, no node,
whether a node fails (the launcher's stop path, which a Ctrl-C and a normal end share),
or the launcher itself is killed (its watchdog removes what it left).

Needs root or CAP_NET_ADMIN (the CI runs as root); elsewhere skips with the reason.
"""

import subprocess

import pytest
from hil_link import HilLauncher, left_behind, skip_without_link, wait_until_gone

from skyhook_bringup import network_link

pytestmark = [pytest.mark.integration, pytest.mark.slow]

LONG = ('--mode', 'realtime', '--dwell-s', '60', '--link-rate-mbit', '100', '--no-record')


def _started(tmp_path) -> HilLauncher:
    skip_without_link()
    launcher = HilLauncher(tmp_path / 'run', *LONG)
    launcher.wait_for(launcher.stepping, 90.0, 'the plant stepping over the link')
    assert set(launcher.namespaces) <= set(network_link.list_namespaces())
    return launcher


def test_a_killed_launcher_leaves_no_namespace_and_no_node(tmp_path):
    launcher = _started(tmp_path)
    names = launcher.namespaces
    launcher.process.kill()
    launcher.finish()
    assert not wait_until_gone(names), 'the watchdog must remove the namespaces of a killed launcher'
    assert not launcher.nodes_left()


def test_a_failed_node_ends_the_run_and_the_link(tmp_path):
    """The launcher's stop path (also a Ctrl-C's and a normal end's) removes the link before it exits."""
    launcher = _started(tmp_path)
    names = launcher.namespaces
    pid = subprocess.run(['ip', 'netns', 'pids', names[1]], capture_output=True, text=True).stdout.split()
    assert pid, 'the controller must run in the ecu namespace'
    subprocess.run(['kill', '-KILL', *pid], check=True)
    assert launcher.finish() == 1, launcher.stderr[-3000:]
    assert not left_behind(names), 'removed before the launcher exits'
    assert not launcher.nodes_left()
    assert f'link: removed {names[0]} and {names[1]}' in launcher.stderr


def test_a_stale_namespace_of_a_dead_launcher_is_removed_at_the_next_start():
    skip_without_link()
    dead = subprocess.Popen(['true'])
    dead.wait()
    names = network_link.namespace_names(dead.pid)
    for name in names:
        subprocess.run(['ip', 'netns', 'add', name], check=True)
    assert set(names) <= set(network_link.remove_stale())
    assert not left_behind(names)
