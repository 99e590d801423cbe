"""Test helpers for the rig with its controller over a veth link (--controller-netns).

`hil_launcher` starts the project's launcher as a process in that mode (short runs: one
dwell, no offline references); `skip_without_link` / `skip_without_netem` skip a test with
the launcher's own one-line reason where this machine cannot give the link.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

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


class HilLauncher:
    """The launcher with --controller-netns as a process, its terminal output in a file."""

    def __init__(self, out: Path, *args: str):
        self.out = out
        self.stderr_path = out.parent / f'{out.name}.stderr'
        self._stderr = open(self.stderr_path, 'w')
        self.process = subprocess.Popen(
            [sys.executable, '-m', 'skyhook_bringup.launcher', '--out', str(out), '--controller-netns', *SHORT,
             *args], stdout=subprocess.DEVNULL, stderr=self._stderr, text=True)

    @property
    def stderr(self) -> str:
        return self.stderr_path.read_text()

    @property
    def namespaces(self) -> tuple[str, str]:
        return network_link.namespace_names(self.process.pid)

    def wait_for(self, condition, timeout_s: float, what: str) -> None:
        deadline = time.monotonic() + timeout_s
        while not condition():
            assert self.process.poll() is None, f'the launcher ended before {what}:\n{self.stderr[-3000:]}'
            assert time.monotonic() < deadline, f'{what} did not happen within {timeout_s} s:\n{self.stderr[-3000:]}'
            time.sleep(0.05)

    def stepping(self) -> bool:
        """The plant has stepped a while: a few thousand states have crossed the link."""
        return network_link.link_counters(self.namespaces[0]).get('tx_packets', 0) > 3000

    def finish(self, timeout_s: float = 120.0) -> int:
        try:
            return self.process.wait(timeout=timeout_s)
        finally:
            if self.process.poll() is None:
                self.process.kill()
            self._stderr.close()

    def analysis(self) -> dict:
        return json.loads((self.out / 'analysis.json').read_text())

    def link_record(self) -> dict:
        return json.loads((self.out / 'link.json').read_text())

    def nodes_left(self) -> list[str]:
        listed = subprocess.run(['pgrep', '-af', f'--ros-args .*{self.out}/params.yaml'], capture_output=True,
                                text=True).stdout
        return [line for line in listed.splitlines() if line.strip()]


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
