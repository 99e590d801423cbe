"""Start the recorder, replay and the synthetic rig as processes (test side)."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

from skyhook_bringup.node_processes import NodeProcess

SYNTHETIC_RIG = Path(__file__).with_name('synthetic_rig.py')


def start_recorder(output: Path, log_dir: Path, wait: bool = True, **parameters) -> NodeProcess:
    """The recorder, started and (wait) ready: its ready file exists."""
    ready = log_dir / f'{output.name}.ready'
    params = {'output': str(output), 'use_sim_time': True, 'ready_file': str(ready), **parameters}
    recorder = NodeProcess('skyhook_recording', 'recorder_node', log_dir / f'{output.name}.recorder.log', params)
    if wait:
        deadline = time.monotonic() + 30.0
        while not ready.exists():
            if recorder.returncode is not None or time.monotonic() > deadline:
                recorder.stop()
                raise AssertionError(f'recorder did not get ready:\n{recorder.log_text()}')
            time.sleep(0.02)
    return recorder


def run_synthetic_rig(*args: str, timeout_s: float = 60.0) -> dict:
    """Run synthetic_rig.py to the end; its publishers' counters."""
    done = subprocess.run([sys.executable, str(SYNTHETIC_RIG), *args], capture_output=True, text=True,
                          timeout=timeout_s)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def start_synthetic_rig(*args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, str(SYNTHETIC_RIG), *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def tool(executable: str, *args: str) -> subprocess.CompletedProcess:
    """Run one of skyhook_recording's command-line tools (as `ros2 run` would)."""
    from skyhook_bringup.node_processes import find_executable
    return subprocess.run([str(find_executable('skyhook_recording', executable)), *args], capture_output=True,
                          text=True, timeout=120)
