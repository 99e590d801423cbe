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


def analyse_replayed_bag(bag: Path, out: Path, **analysis_parameters) -> dict:
    """A fresh analysis node fed from `bag` by a replay (its measurement topics and the rig
    configuration, at 4x): the analysis.json it writes into `out`."""
    from skyhook_common import topics
    played = [topics.ROAD_PROFILE, topics.PLANT_STATE, topics.PLANT_SIGNALS, topics.DAMPER_COMMAND,
              topics.RIG_CONFIGURATION]
    analysis = NodeProcess('skyhook_analysis', 'analysis_node', out / 'analysis.log',
                           {'report_dir': str(out), 'use_sim_time': True, 'parameter_timeout_s': 60.0,
                            **analysis_parameters})
    replay = NodeProcess('skyhook_recording', 'replay_node', out / 'replay.log',
                         {'bag': str(bag), 'topics': played, 'rate': 4.0,
                          'wait_for_subscribers_s': 30.0, 'reply_timeout_s': 60.0})
    assert replay.wait(120) == 0, replay.log_text()[-2000:]
    assert 'too few subscribers' not in replay.log_text(), 'the replay waited out its time for a reader'
    assert analysis.wait(180) == 0, analysis.log_text()[-2000:]
    return json.loads((out / 'analysis.json').read_text())
