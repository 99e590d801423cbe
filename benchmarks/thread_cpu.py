"""CPU time of each thread of a set of processes, and the machine's steal time (Linux /proc).

Used by the benchmarks to show where a rig run's CPU goes: a background thread reads
/proc/<pid>/task/<tid>/stat of the watched processes every `period_s`, so the figures of
a process survive its exit (the last reading is kept). `window` then gives each thread's
CPU seconds between two moments, which a benchmark divides by the steps taken in them.
"""

from __future__ import annotations

import os
import threading
import time
from collections import defaultdict

CLOCK_TICKS_PER_S = os.sysconf('SC_CLK_TCK')
THREAD_CLASSES = (('dds.shm', 'DDS receive'), ('dds.udp', 'DDS receive'), ('dds.ev', 'DDS events'))


def thread_class(comm: str, main_comm: str) -> str:
    """'main', 'DDS receive', 'DDS events' or 'other', from a thread's name."""
    for prefix, label in THREAD_CLASSES:
        if comm.startswith(prefix):
            return label
    return 'main' if comm == main_comm else 'other'


def machine_cpu_ticks() -> tuple[int, int]:
    """(all ticks, steal ticks) of the machine since boot, from /proc/stat."""
    with open('/proc/stat') as stat:
        fields = [int(v) for v in stat.readline().split()[1:]]
    steal = fields[7] if len(fields) > 7 else 0
    return sum(fields[:8]), steal


def steal_share(start: tuple[int, int], end: tuple[int, int]) -> float:
    """Share of the CPU time the hypervisor took between two machine_cpu_ticks() readings."""
    total = end[0] - start[0]
    return (end[1] - start[1]) / total if total > 0 else 0.0


class ThreadCpuSampler:
    """Samples the per-thread CPU time of named processes in the background."""

    def __init__(self, period_s: float = 0.1):
        self.period_s = period_s
        self._pids: dict[str, int] = {}
        self._snapshots: list[tuple[float, dict]] = []
        self._last: dict[tuple[str, int], tuple[str, float]] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name='thread-cpu', daemon=True)

    def watch(self, name: str, pid: int) -> None:
        """Sample process `pid` under `name` from now on."""
        self._pids[name] = pid

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *_exc) -> None:
        self._stop.set()
        self._thread.join()

    def _run(self) -> None:
        while not self._stop.is_set():
            for name, pid in list(self._pids.items()):
                self._read_process(name, pid)
            self._snapshots.append((time.monotonic(), dict(self._last)))
            self._stop.wait(self.period_s)

    def _read_process(self, name: str, pid: int) -> None:
        try:
            tids = os.listdir(f'/proc/{pid}/task')
        except OSError:
            return
        for tid in tids:
            try:
                with open(f'/proc/{pid}/task/{tid}/stat') as stat:
                    text = stat.read()
            except OSError:
                continue
            comm = text[text.index('(') + 1:text.rindex(')')]
            fields = text[text.rindex(')') + 2:].split()
            self._last[(name, int(tid))] = (comm, (int(fields[11]) + int(fields[12])) / CLOCK_TICKS_PER_S)

    def alive_span(self, name: str) -> tuple[float, float] | None:
        """(first, last) monotonic time at which process `name` was seen."""
        times = [t for t, last in self._snapshots if any(key[0] == name for key in last)]
        return (times[0], times[-1]) if times else None

    def window(self, start_s: float, end_s: float) -> tuple[float, dict[str, dict[str, float]]]:
        """(seconds, {process: {thread class: CPU seconds}}) between two moments."""
        first = min(self._snapshots, key=lambda snap: abs(snap[0] - start_s))
        last = min(self._snapshots, key=lambda snap: abs(snap[0] - end_s))
        main_comm = {name: comm for (name, tid), (comm, _cpu) in last[1].items() if tid == self._pids.get(name)}
        usage: dict[str, dict[str, float]] = defaultdict(lambda: defaultdict(float))
        for key, (comm, cpu_s) in last[1].items():
            before = first[1].get(key, (comm, 0.0))[1]
            usage[key[0]][thread_class(comm, main_comm.get(key[0], ''))] += cpu_s - before
        return last[0] - first[0], usage
