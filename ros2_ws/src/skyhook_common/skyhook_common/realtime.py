"""Real-time scheduling for a node's loop: SCHED_FIFO, locked memory, CPU pinning (no rclpy).

A loop node (plant, controller, road) asks for it with its `rt_*` parameters and calls
`apply_realtime` from its loop thread once the node is built. Where the system does not
permit it (no CAP_SYS_NICE and RLIMIT_RTPRIO below the priority; RLIMIT_MEMLOCK too small
without CAP_IPC_LOCK), the run goes on at normal priority and `RealtimeOutcome.warning`
says, in one line, what is missing and how to grant it. The loops that may run at FIFO
priority block between steps (DDS wait sets, sleeps to a deadline): none of them spins,
so the kernel's RT throttling is never what keeps the machine responsive.
"""

from __future__ import annotations

import ctypes
import os
import resource
import threading
from dataclasses import dataclass, field

from .errors import ParameterError
from .parameters import Parameter

#: Which threads get the priority and the CPU set: the loop thread, or every thread of
#: the process at that moment (the middleware's receive and event threads included).
RT_THREADS = ('loop', 'process')

RT_PARAMETERS = [
    Parameter('rt_priority', 0, 'SCHED_FIFO priority of the loop (0 = normal scheduling); falls back to normal '
              'scheduling with a warning where not permitted', minimum=0, maximum=99),
    Parameter('rt_cpus', '', 'CPUs to pin the loop to, e.g. "1" or "0-1,3" ("" = no pinning)',
              checked_by='CPUs of this machine'),
    Parameter('rt_lock_memory', True, 'with rt_priority > 0: lock the process\'s memory (mlockall), so no page '
              'fault stalls the loop'),
    Parameter('rt_threads', 'loop', 'loop: the loop thread only; process: every thread of the node\'s process, the '
              'middleware\'s included', choices=RT_THREADS),
]
RT_PARAMETER_NAMES = tuple(p.name for p in RT_PARAMETERS)

_CAP_IPC_LOCK = 14
_CAP_SYS_NICE = 23
_MCL_CURRENT, _MCL_FUTURE = 1, 2


def parse_cpus(text: str, available: set[int] | None = None) -> tuple[int, ...]:
    """'0-1,3' -> (0, 1, 3); ParameterError naming rt_cpus for anything else or a CPU not available."""
    available = os.sched_getaffinity(0) if available is None else available
    allowed = f'a list of CPUs of this machine like "1" or "0-1,3" (available: {_cpu_list(available)})'
    cpus: set[int] = set()
    for part in filter(None, (p.strip() for p in str(text).split(','))):
        low, dash, high = part.partition('-')
        try:
            first, last = int(low), int(high if dash else low)
        except ValueError:
            raise ParameterError('rt_cpus', text, f'must be {allowed}') from None
        if first < 0 or last < first:
            raise ParameterError('rt_cpus', text, f'must be {allowed}')
        cpus.update(range(first, last + 1))
    if not cpus.issubset(available):
        raise ParameterError('rt_cpus', text, f'must be {allowed}')
    return tuple(sorted(cpus))


@dataclass(frozen=True)
class RealtimeRequest:
    """What a node's `rt_*` parameters ask for."""

    priority: int = 0
    cpus: tuple[int, ...] = ()
    lock_memory: bool = True
    threads: str = 'loop'

    @classmethod
    def from_parameters(cls, p: dict) -> RealtimeRequest:
        return cls(priority=int(p['rt_priority']), cpus=parse_cpus(p['rt_cpus']),
                   lock_memory=bool(p['rt_lock_memory']), threads=p['rt_threads'])

    @property
    def requested(self) -> bool:
        return self.priority > 0 or bool(self.cpus)


@dataclass
class RealtimeOutcome:
    """What the node runs with: policy, priority, CPUs, locked memory, and why not, if not."""

    priority: int = 0
    cpus: tuple[int, ...] = ()
    memory_locked: bool = False
    threads: str = 'loop'
    thread_count: int = 0
    problems: list[str] = field(default_factory=list)
    grants: list[str] = field(default_factory=list)

    @property
    def fifo(self) -> bool:
        return self.priority > 0

    def describe(self) -> str:
        """One phrase for logs, diagnostics and the report: 'SCHED_FIFO 50 (loop thread), cpus 1, memory locked'."""
        if self.fifo:
            who = 'loop thread' if self.threads == 'loop' else f'{self.thread_count} threads of the process'
            parts = [f'SCHED_FIFO {self.priority} ({who})']
        else:
            parts = ['normal scheduling']
        if self.cpus:
            parts.append(f'cpus {_cpu_list(self.cpus)}')
        if self.memory_locked:
            parts.append('memory locked')
        return ', '.join(parts)

    @property
    def warning(self) -> str:
        """'' when everything asked for was granted, else one line: what is missing and how to grant it."""
        if not self.problems:
            return ''
        return (f'real-time scheduling not fully granted ({"; ".join(self.problems)}): running with '
                f'{self.describe()}; to grant it: {"; ".join(self.grants)}')

    def status_values(self) -> list[tuple[str, str]]:
        return [('scheduling', self.describe()), ('rt_warning', self.warning or 'none')]


def apply_realtime(request: RealtimeRequest) -> RealtimeOutcome:
    """Give the calling thread (or the whole process) what `request` asks, as far as permitted."""
    outcome = RealtimeOutcome(threads=request.threads)
    if not request.requested:
        return outcome
    tids = _thread_ids(request.threads)
    outcome.thread_count = len(tids)
    if request.cpus:
        try:
            _for_each_thread(tids, lambda tid: os.sched_setaffinity(tid, request.cpus))
            outcome.cpus = request.cpus
        except OSError as error:
            outcome.problems.append(f'rt_cpus {_cpu_list(request.cpus)}: {error.strerror}')
            outcome.grants.append('pick CPUs of this process\'s cpuset (taskset -p, cgroup cpuset.cpus)')
    if request.priority > 0:
        _set_fifo(request.priority, tids, outcome)
        if request.lock_memory:
            _lock_memory(outcome)
    return outcome


#: the priority `--rt-priority auto` asks for where it is permitted (ros2_control's default)
AUTO_PRIORITY = 50


def fifo_permitted(priority: int = AUTO_PRIORITY) -> bool:
    """Whether this process may put a thread under SCHED_FIFO `priority` (tried on a thread of its own)."""
    result = []

    def attempt():
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
            result.append(True)
        except (PermissionError, OSError):
            result.append(False)

    thread = threading.Thread(target=attempt, name='fifo-probe')
    thread.start()
    thread.join()
    return result[0]


def rt_throttling() -> str:
    """The kernel's RT throttling, as /proc/sys/kernel/sched_rt_{runtime,period}_us give it."""
    try:
        runtime = int(open('/proc/sys/kernel/sched_rt_runtime_us').read())
        period = int(open('/proc/sys/kernel/sched_rt_period_us').read())
    except (OSError, ValueError):
        return 'unknown'
    return 'off' if runtime < 0 else f'{runtime} us per {period} us'


def _set_fifo(priority: int, tids: list[int], outcome: RealtimeOutcome) -> None:
    try:
        _for_each_thread(tids, lambda tid: os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(priority)))
        outcome.priority = priority
        return
    except PermissionError:     # undo a partial success: all or nothing
        _for_each_thread(tids, lambda tid: os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0)))
    soft, _ = resource.getrlimit(resource.RLIMIT_RTPRIO)
    if _has_capability(_CAP_SYS_NICE):
        outcome.problems.append(f'SCHED_FIFO {priority} refused although CAP_SYS_NICE is held (a container or '
                                'cgroup without an RT runtime budget)')
        outcome.grants.append('give the cgroup an RT budget (cpu.rt_runtime_us) or run outside the container')
        return
    limit = 'unlimited' if soft == resource.RLIM_INFINITY else str(soft)
    outcome.problems.append(f'SCHED_FIFO {priority} needs CAP_SYS_NICE or RLIMIT_RTPRIO >= {priority}, '
                            f'have RLIMIT_RTPRIO {limit} and no CAP_SYS_NICE')
    outcome.grants.append(f'`ulimit -r {priority}` in the shell that starts the rig, or an "rtprio {priority}" line '
                          'in /etc/security/limits.d/, or CAP_SYS_NICE (setcap cap_sys_nice+ep on the Python binary)')


def _lock_memory(outcome: RealtimeOutcome) -> None:
    soft, _ = resource.getrlimit(resource.RLIMIT_MEMLOCK)
    if soft != resource.RLIM_INFINITY and not _has_capability(_CAP_IPC_LOCK):
        outcome.problems.append(f'rt_lock_memory needs RLIMIT_MEMLOCK unlimited or CAP_IPC_LOCK, have '
                                f'RLIMIT_MEMLOCK {soft // 1024} KiB')
        outcome.grants.append('`ulimit -l unlimited`, a "memlock unlimited" line in /etc/security/limits.d/, or '
                              'CAP_IPC_LOCK')
        return
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.mlockall(_MCL_CURRENT | _MCL_FUTURE) != 0:
        outcome.problems.append(f'mlockall: {os.strerror(ctypes.get_errno())}')
        outcome.grants.append('free memory or raise RLIMIT_MEMLOCK')
        return
    outcome.memory_locked = True


def _thread_ids(threads: str) -> list[int]:
    if threads == 'loop':
        return [threading.get_native_id()]
    return sorted(int(tid) for tid in os.listdir('/proc/self/task'))


def _for_each_thread(tids: list[int], change) -> None:
    for tid in tids:
        try:
            change(tid)
        except ProcessLookupError:     # a thread that ended since it was listed
            pass


def _has_capability(bit: int) -> bool:
    try:
        with open('/proc/self/status', encoding='ascii') as status:
            for line in status:
                if line.startswith('CapEff:'):
                    return bool(int(line.split()[1], 16) >> bit & 1)
    except OSError:
        pass
    return False


def _cpu_list(cpus) -> str:
    return ','.join(str(c) for c in sorted(cpus))
