"""Test helpers for the rig with its controller over a veth link (--controller-netns).

`hil_launcher` starts the project's launcher as a process in that mode (short runs: one
dwell, no offline references); `skip_without_link` / `skip_without_netem` skip a test with
the launcher's own one-line reason where this machine cannot give the link.
"""

from __future__ import annotations

import json
import subprocess
import time
from pathlib import Path

import pytest
from launcher_process import LauncherProcess

from skyhook_bringup import network_link

SHORT = ('--freqs-hz', '2.0', '-p', 'analysis:offline_reference=false', '-p', 'analysis:control_rate_divisors=[1]')


def skip_without_link() -> None:
    if not network_link.has_net_admin():
        pytest.skip(f'--controller-netns {network_link.NO_PRIVILEGE}')


def skip_without_netem() -> None:
    skip_without_link()
    missing = network_link.netem_missing()
    if missing:
        pytest.skip(missing)


class HilLauncher(LauncherProcess):
    """The launcher with --controller-netns as a process, its terminal output in a file."""

    def __init__(self, out: Path, *args: str):
        super().__init__(out, '--controller-netns', *SHORT, *args)

    @property
    def namespaces(self) -> tuple[str, str]:
        return network_link.namespace_names(self.process.pid)

    def stepping(self) -> bool:
        """The plant has stepped a while: a few thousand states have crossed the link."""
        return network_link.link_counters(self.namespaces[0]).get('tx_packets', 0) > 3000

    def analysis(self) -> dict:
        return json.loads((self.out / 'analysis.json').read_text())

    def link_record(self) -> dict:
        return json.loads((self.out / 'link.json').read_text())


def left_behind(names) -> list[str]:
    """The namespaces of `names` that still exist, and any veth of the link in the host's namespace."""
    left = [name for name in names if name in network_link.list_namespaces()]
    host_links = subprocess.run(['ip', '-o', 'link', 'show'], capture_output=True, text=True).stdout
    return left + [line for line in host_links.splitlines()
                   if network_link.RIG_DEVICE in line or network_link.ECU_DEVICE in line]


def wait_until_gone(names, timeout_s: float = 10.0) -> list[str]:
    deadline = time.monotonic() + timeout_s
    while (left := left_behind(names)) and time.monotonic() < deadline:
        time.sleep(0.1)
    return left


def applied_delays_s(analysis: dict) -> list[float]:
    """Each distinct realized delay of the run's applied commands, s."""
    return [float(k) for k in analysis['delay']['applied']['histogram_s']]
