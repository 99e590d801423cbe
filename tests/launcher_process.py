"""The project's launcher as a process in a test: its terminal output in a file, waits on conditions."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path


class LauncherProcess:
    """`python -m skyhook_bringup.launcher --out OUT ARGS...`, stderr kept in OUT.stderr beside it."""

    def __init__(self, out: Path, *args: str):
        self.out = out
        self.stderr_path = out.parent / f'{out.name}.stderr'
        self._stderr = open(self.stderr_path, 'w')
        self.process = subprocess.Popen([sys.executable, '-m', 'skyhook_bringup.launcher', '--out', str(out), *args],
                                        stdout=subprocess.DEVNULL, stderr=self._stderr, text=True)

    @property
    def stderr(self) -> str:
        return self.stderr_path.read_text()

    def wait_for(self, condition, timeout_s: float, what: str) -> None:
        """Until condition() holds; fails if the launcher ends first or the time is up."""
        deadline = time.monotonic() + timeout_s
        while not condition():
            assert self.process.poll() is None, f'the launcher ended before {what}:\n{self.stderr[-3000:]}'
            assert time.monotonic() < deadline, f'{what} did not happen within {timeout_s} s:\n{self.stderr[-3000:]}'
            time.sleep(0.05)

    def wait_for_output(self, text: str, timeout_s: float = 30.0) -> None:
        self.wait_for(lambda: text in self.stderr, timeout_s, f'"{text}" on the terminal')

    def finish(self, timeout_s: float = 120.0) -> int:
        """The launcher's exit code (killed if it has not ended within timeout_s)."""
        try:
            return self.process.wait(timeout=timeout_s)
        finally:
            if self.process.poll() is None:
                self.process.kill()
            self._stderr.close()

    def nodes_left(self) -> list[str]:
        """The rig's node processes still running (they all read this run's params.yaml)."""
        listed = subprocess.run(['pgrep', '-af', f'--ros-args .*{self.out}/params.yaml'], capture_output=True,
                                text=True).stdout
        return [line for line in listed.splitlines() if line.strip()]
