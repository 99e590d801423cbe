"""A CPU-bound load beside a benchmark (stress-like), bounded in time.

`CpuLoad(n, max_s)` starts n processes that spin at normal priority until they are
stopped, `max_s` has passed or the benchmark that started them has gone (each watches
its deadline and its parent, so a benchmark that dies leaves nothing running). Used by
the benchmarks' `--load N`.
"""

from __future__ import annotations

import subprocess
import sys

_SPIN = '''import os, time
parent, end = os.getppid(), time.monotonic() + {max_s}
while time.monotonic() < end and os.getppid() == parent:
    for _ in range(100_000):
        pass
'''


class CpuLoad:
    """Context manager: n busy processes for at most max_s seconds (n = 0: none)."""

    def __init__(self, n: int, max_s: float = 600.0):
        self.n = n
        self.max_s = max_s
        self._procs: list[subprocess.Popen] = []

    def __enter__(self) -> CpuLoad:
        self._procs = [subprocess.Popen([sys.executable, '-c', _SPIN.format(max_s=self.max_s)])
                       for _ in range(self.n)]
        return self

    def __exit__(self, *_exc) -> None:
        for proc in self._procs:
            proc.kill()
        for proc in self._procs:
            proc.wait()
        self._procs = []

    def describe(self) -> str:
        return f'{self.n} CPU-bound processes beside it' if self.n else 'no other load'
