"""The loop nodes' rt_priority: granted, the loop thread (or the whole process) runs under
SCHED_FIFO; refused (RLIMIT_RTPRIO 0, no CAP_SYS_NICE), one warning line and the node runs on."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from skyhook_bringup.node_processes import NodeProcess

pytestmark = pytest.mark.integration

SCHED_OTHER, SCHED_FIFO = 0, 1
REFUSED = 'real-time scheduling not fully granted'


def fifo_permitted() -> bool:
    probe = 'import os; os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))'
    return subprocess.run([sys.executable, '-c', probe], capture_output=True).returncode == 0


def without_rt_permission() -> list[str]:
    """A prefix that runs a command with RLIMIT_RTPRIO 0 and (as root) without CAP_SYS_NICE."""
    prefix = ['prlimit', '--rtprio=0', '--']
    return prefix + (['setpriv', '--bounding-set=-sys_nice', '--'] if os.geteuid() == 0 else [])


def thread_policies(pid: int) -> dict[int, tuple[int, int]]:
    """{tid: (policy, rt_priority)} of a process's threads, from /proc/PID/task/TID/stat."""
    out = {}
    for task in Path(f'/proc/{pid}/task').iterdir():
        fields = task.joinpath('stat').read_text().rsplit(')', 1)[1].split()
        out[int(task.name)] = (int(fields[38]), int(fields[37]))     # fields 41 and 40 of stat(5)
    return out


def start_controller(tmp_path, name, prefix=(), **rt):
    return NodeProcess('skyhook_controller', 'controller_node', tmp_path / f'{name}.log',
                       {'rt_priority': 50, **rt}, prefix=prefix)


def wait_for_line(node: NodeProcess, text: str, timeout_s: float = 60.0) -> str:
    import time
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        lines = [line for line in node.log_text().splitlines() if text in line]
        if lines:
            return lines
        assert node.returncode is None, node.log_text()
        time.sleep(0.05)
    raise AssertionError(f'no "{text}" in the log:\n{node.log_text()[-2000:]}')


def test_refused_priority_is_one_warning_line_and_the_node_runs_at_normal_priority(tmp_path):
    with start_controller(tmp_path, 'refused', prefix=without_rt_permission()) as node:
        lines = wait_for_line(node, REFUSED)
        assert len(lines) == 1, lines
        line = lines[0]
        assert 'WARN' in line and 'RLIMIT_RTPRIO 0' in line and '`ulimit -r 50`' in line
        assert 'CAP_SYS_NICE' in line and 'running with normal scheduling' in line
        assert {policy for policy, _ in thread_policies(node.process.pid).values()} == {SCHED_OTHER}
        assert node.returncode is None
        assert node.stop() == 0
    assert node.log_text().count(REFUSED) == 1


@pytest.mark.skipif(not fifo_permitted(), reason='SCHED_FIFO is not permitted here (no CAP_SYS_NICE, RLIMIT_RTPRIO 0)')
@pytest.mark.parametrize('threads', ['loop', 'process'])
def test_granted_priority_puts_the_loop_thread_or_the_whole_process_under_sched_fifo(tmp_path, threads):
    with start_controller(tmp_path, threads, rt_threads=threads, rt_lock_memory=False) as node:
        wait_for_line(node, 'loop runs with SCHED_FIFO 50')
        policies = thread_policies(node.process.pid)
        pid = node.process.pid
        assert policies[pid] == (SCHED_FIFO, 50), policies     # the loop is the main thread
        others = {policy for tid, policy in policies.items() if tid != pid}
        assert len(policies) > 1
        assert others == ({(SCHED_OTHER, 0)} if threads == 'loop' else {(SCHED_FIFO, 50)}), policies
        assert node.stop() == 0
    assert REFUSED not in node.log_text()


def test_the_launchers_auto_probe_says_whether_fifo_is_permitted_and_leaves_the_caller_alone():
    probe = ('import os; from skyhook_common.realtime import fifo_permitted; '
             'print(fifo_permitted(), os.sched_getscheduler(0))')
    refused = subprocess.run([*without_rt_permission(), sys.executable, '-c', probe], capture_output=True, text=True)
    assert refused.stdout.split() == ['False', str(SCHED_OTHER)], refused.stderr
    here = subprocess.run([sys.executable, '-c', probe], capture_output=True, text=True)
    assert here.stdout.split() == [str(fifo_permitted()), str(SCHED_OTHER)], here.stderr
