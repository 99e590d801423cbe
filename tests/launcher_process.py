"""The project's launcher as a process in a test: its terminal output in a file, waits on conditions."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

STOP_GRACE_S = 30.0     # for a launcher stopped with SIGINT to stop its nodes and exit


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
        """The launcher's exit code. If it has not ended within timeout_s, fails with which nodes
        were running and what the launcher and each node last said, after a Ctrl-C (so the
        nodes log their closing summaries: counters, end reason) or else a kill."""
        try:
            return self.process.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            running = self.nodes_left()
            self.process.send_signal(signal.SIGINT)
            try:
                self.process.wait(timeout=STOP_GRACE_S)
            except subprocess.TimeoutExpired:
                pass
            raise AssertionError(f'the launcher did not end within {timeout_s} s; running then:\n'
                                 + '\n'.join(running) + f'\n{self.last_words()}') from None
        finally:
            if self.process.poll() is None:
                self.process.kill()
            self._stderr.close()

    def last_words(self, chars: int = 1500) -> str:
        """The ends of the launcher's terminal output and of each node's log."""
        logs = [self.stderr_path, *sorted((self.out / 'logs').glob('*.log'))]
        return '\n'.join(f'--- {log.name} ---\n{_tail(log, chars)}' for log in logs)

    def nodes_left(self) -> list[str]:
        """The rig's node processes still running (they all read this run's params.yaml)."""
        listed = subprocess.run(['pgrep', '-af', '--', f'--ros-args .*{self.out}/params.yaml'], capture_output=True,
                                text=True)
        assert listed.returncode in (0, 1), f'pgrep failed: {listed.stderr}'     # 1: no process matched
        return [line for line in listed.stdout.splitlines() if line.strip()]


def _tail(path: Path, chars: int) -> str:
    try:
        return path.read_text(errors='replace')[-chars:]
    except OSError as error:
        return f'({error})'
