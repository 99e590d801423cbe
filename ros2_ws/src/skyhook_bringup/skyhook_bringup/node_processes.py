"""Start rig nodes as processes the way `ros2 run` does, and stop them cleanly (no rclpy).

Used by the project's launcher and by the integration tests: an executable is found
through the ament index (<prefix>/lib/<package>/<executable>), parameters are passed
as `--ros-args -p name:=value` and/or `--params-file`, and every process's output goes
to a log file.
"""

from __future__ import annotations

import fcntl
import os
import random
import signal
import subprocess
import time
from pathlib import Path

from ament_index_python.packages import PackageNotFoundError, get_package_prefix

STARTUP_GRACE_S = 15.0   # longest wait for a node to finish importing before it is signalled
HURRIED_GRACE_S = 2.0    # each grace period of a stop in a hurry
POLL_S = 0.02


class NodeProcessError(RuntimeError):
    """A node executable cannot be found or started."""


def find_executable(package: str, executable: str) -> Path:
    """Path of <prefix>/lib/<package>/<executable>, as `ros2 run` resolves it.

    Raises:
        NodeProcessError: the package is not in the ament index or has no such executable.
    """
    try:
        prefix = Path(get_package_prefix(package))
    except PackageNotFoundError:
        raise NodeProcessError(f"package '{package}' not found in AMENT_PREFIX_PATH "
                               '(run scripts/setup.sh and source scripts/env.sh)') from None
    path = prefix / 'lib' / package / executable
    if not os.access(path, os.X_OK):
        raise NodeProcessError(f"package '{package}' has no executable '{executable}' ({path})")
    return path


# ROS_DOMAIN_IDs by user, each claimed with a lock file so that two runs on one machine never
# share a domain: test runs 10-99, the launcher 100-149, the benchmarks 150-199, the soak 215-232.
TEST_DOMAIN_IDS = range(10, 100)
LAUNCHER_DOMAIN_IDS = range(100, 150)
BENCHMARK_DOMAIN_IDS = range(150, 200)
SOAK_DOMAIN_IDS = range(215, 233)


def claim_domain_id(ids) -> tuple[int, object]:
    """A ROS_DOMAIN_ID from `ids` that no other run on this machine holds, and its lock.

    The lock (an flock on /tmp/skyhook-rig-domain-<id>.lock) lasts as long as the returned
    handle stays open, normally the claiming process's life.

    Raises:
        NodeProcessError: every id in `ids` is taken.
    """
    ids = list(ids)
    random.shuffle(ids)
    for domain_id in ids:
        handle = open(f'/tmp/skyhook-rig-domain-{domain_id}.lock', 'w')
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        return domain_id, handle
    raise NodeProcessError(f'no free ROS_DOMAIN_ID in {min(ids)}..{max(ids)}')


def format_parameter(value) -> str:
    """A Python value as the YAML text `-p name:=value` expects."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return '[' + ','.join(format_parameter(v) for v in value) + ']'
    text = str(value)
    return f"'{text}'" if _looks_numeric(text) or text in ('true', 'false', '') else text


def _looks_numeric(text: str) -> bool:
    try:
        float(text)
        return True
    except ValueError:
        return False


def ros_arguments(parameters: dict | None = None, params_files=(), remappings: dict | None = None,
                  node_name: str | None = None) -> list[str]:
    """The `--ros-args ...` list for parameters, parameter files, remappings and a node name."""
    args = ['--ros-args']
    if node_name:
        args += ['-r', f'__node:={node_name}']
    for path in params_files:
        args += ['--params-file', str(path)]
    for name, value in (parameters or {}).items():
        args += ['-p', f'{name}:={format_parameter(value)}']
    for old, new in (remappings or {}).items():
        args += ['-r', f'{old}:={new}']
    return args


class NodeProcess:
    """One node running as a child process, with its output in a log file.

    Use as a context manager, or call stop(); stopping sends SIGINT, then SIGTERM,
    then SIGKILL, each after a grace period, so a stuck node never hangs its caller.
    `prefix` runs the node through a command that execs it (`ip netns exec NAME`).
    """

    def __init__(self, package: str, executable: str, log_path: Path, parameters: dict | None = None,
                 params_files=(), remappings: dict | None = None, node_name: str | None = None,
                 env: dict | None = None, prefix=()):
        self.package = package
        self.executable = executable
        self.log_path = Path(log_path)
        self.command = [*prefix, str(find_executable(package, executable))] + ros_arguments(
            parameters, params_files, remappings, node_name)
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        self._log = open(self.log_path, 'wb')
        try:
            self.process = subprocess.Popen(self.command, stdout=self._log, stderr=subprocess.STDOUT,
                                            stdin=subprocess.DEVNULL, env=env, start_new_session=True)
        except OSError as err:
            self._log.close()
            raise NodeProcessError(f'cannot start {self.command[0]}: {err}') from err

    @property
    def name(self) -> str:
        return f'{self.package}/{self.executable}'

    @property
    def returncode(self) -> int | None:
        return self.process.poll()

    def wait(self, timeout_s: float) -> int | None:
        """Wait for the process to end; its exit code, or None on timeout."""
        try:
            return self.process.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            return None

    def send(self, sig: int) -> None:
        if self.process.poll() is None:
            self.process.send_signal(sig)

    def handles_stop_signals(self) -> bool:
        """True once the node catches (or, tearing down, ignores) SIGTERM itself: past its
        imports, where a SIGINT would end it in a KeyboardInterrupt traceback. True where
        /proc cannot tell."""
        try:
            status = Path(f'/proc/{self.process.pid}/status').read_text()
        except OSError:
            return True
        masks = [int(line.split()[1], 16) for line in status.splitlines() if line.startswith(('SigCgt:', 'SigIgn:'))]
        return not masks or any(mask >> (signal.SIGTERM - 1) & 1 for mask in masks)

    def stop(self, grace_s: float = 5.0, urgency=lambda: 0) -> int:
        """SIGINT, then SIGTERM, then SIGKILL, each after grace_s; returns the exit code.

        A node still importing gets up to STARTUP_GRACE_S to reach its own signal handling
        first. `urgency()` is polled meanwhile: 1 cuts each grace to HURRIED_GRACE_S (a
        second Ctrl-C), 2 or more kills at once (a third); the process is gone either way.
        """
        deadline = time.monotonic() + STARTUP_GRACE_S
        while self.process.poll() is None and not self.handles_stop_signals() and urgency() < 2 \
                and time.monotonic() < deadline:
            time.sleep(POLL_S)
        for sig in (signal.SIGINT, signal.SIGTERM):
            if self.process.poll() is not None or urgency() >= 2:
                break
            self.send(sig)
            deadline = time.monotonic() + grace_s
            while self.process.poll() is None and urgency() < 2:
                if urgency() >= 1:
                    deadline = min(deadline, time.monotonic() + HURRIED_GRACE_S)
                if time.monotonic() >= deadline:
                    break
                time.sleep(POLL_S)
        if self.process.poll() is None:
            self.process.kill()
            self.process.wait()
        if not self._log.closed:
            self._log.close()
        return self.process.returncode

    def log_text(self) -> str:
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text(encoding='utf-8', errors='replace')

    def __enter__(self):
        return self

    def __exit__(self, *_exc):
        self.stop()


def wait_all(processes, timeout_s: float, poll_s: float = 0.05) -> bool:
    """Wait until every process has ended; False on timeout."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if all(p.returncode is not None for p in processes):
            return True
        time.sleep(poll_s)
    return False
