"""The live view against a real client of the Foxglove WebSocket protocol, on a short lockstep rig.

The client (tests/live_view_client: @foxglove/ws-protocol, @foxglove/rosmsg2-serialization,
pinned in its package-lock.json and installed here with `npm ci`) connects, subscribes to
/plant/state, decodes every message from its CDR bytes with the channel's ros2msg schema
and prints it as JSON; the states it got must be the rig's own, as the bag holds them,
whether the live view node serves them (beside the rig) or the recorder (live_view_port).
"""

from __future__ import annotations

import hashlib
import json
import math
import re
import shutil
import signal
import socket
import subprocess
import time
from pathlib import Path

import pytest
from rig_fixture import Rig

from skyhook_bringup.node_processes import NodeProcess
from skyhook_common.topics import JOINT_STATE_LAYOUTS, PLANT_STATE
from skyhook_recording import BagReader, read_metadata_file
from skyhook_recording.parameters import LIVE_VIEW

pytestmark = pytest.mark.integration

CLIENT = Path(__file__).resolve().parents[1] / 'live_view_client'
H_NS = 1_000_000                                     # the plant's default control period
EVERY = LIVE_VIEW.get('decimate_per_step').default   # the default decimation, 10
# A 6 s stepped sine: a few seconds of lockstep, long enough to see the live view join the run.
ROAD = {'profile': 'stepped_sine', 'stepped_sine.freqs_hz': [1.5, 9.0], 'stepped_sine.dwell_s': [3.0],
        'stepped_sine.amplitude_m': 0.01}
DURATION_NS = 6_000_000_000


@pytest.fixture(scope='session')
def live_view_client() -> Path:
    """client.js with its pinned packages: `npm ci` once per package-lock.json (stamped in node_modules)."""
    npm, node = shutil.which('npm'), shutil.which('node')
    if npm is None or node is None:
        pytest.fail('the live view test needs Node.js 20 and npm on PATH (its client is a Node program)')
    lock = hashlib.sha256((CLIENT / 'package-lock.json').read_bytes()).hexdigest()
    stamp = CLIENT / 'node_modules' / '.skyhook-lock'
    if not stamp.exists() or stamp.read_text().strip() != lock:
        done = subprocess.run([npm, 'ci', '--no-audit', '--no-fund'], cwd=CLIENT, capture_output=True, text=True,
                              timeout=300)
        assert done.returncode == 0, f'npm ci failed:\n{done.stdout}\n{done.stderr}'
        stamp.write_text(lock + '\n')
    return CLIENT / 'client.js'


def wait_for(condition, timeout_s: float, what: str, poll_s: float = 0.05):
    """condition() once it is truthy; fails with `what` after timeout_s."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(poll_s)
    pytest.fail(f'timed out after {timeout_s} s waiting for {what}')


def served_port(live_view: NodeProcess) -> int | None:
    """The port of the live view's `serving ... on ws://127.0.0.1:PORT` line (None before it)."""
    assert live_view.returncode is None, live_view.log_text()
    match = re.search(r'on ws://127\.0\.0\.1:(\d+) ', live_view.log_text())
    return int(match.group(1)) if match else None


def records(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text(encoding='utf-8').splitlines() if line.strip()]


def stamp_ns(message: dict) -> int:
    stamp = message['header']['stamp']
    return int(stamp['sec']) * 1_000_000_000 + int(stamp['nanosec'])


def start_client(live_view_client: Path, port: int, tmp_path: Path) -> tuple[subprocess.Popen, Path]:
    """The client, subscribed to /plant/state (returns once the server has advertised it)."""
    output = tmp_path / 'client.jsonl'
    with open(output, 'wb') as stdout, open(tmp_path / 'client.err', 'wb') as stderr:
        client = subprocess.Popen(['node', str(live_view_client), f'ws://127.0.0.1:{port}', PLANT_STATE],
                                  stdout=stdout, stderr=stderr, stdin=subprocess.DEVNULL)
    wait_for(lambda: any(r['event'] == 'advertise' for r in records(output)), 30.0,
             f'the client to subscribe to {PLANT_STATE}:\n' + (tmp_path / 'client.err').read_text())
    return client, output


def wait_for_the_last_states(output: Path, within_steps: int = EVERY) -> None:
    """A state of the run's last `within_steps` at the client (sent by the server's next round):
    the last one the decimation keeps, or, from a best-effort reader that may lose it, one
    close to it."""
    wait_for(lambda: any(r['event'] == 'message' and stamp_ns(r['message']) > DURATION_NS - within_steps * H_NS
                         for r in records(output)), 60.0, f'a state of the last {within_steps} steps at the client')


def stop_client(client: subprocess.Popen) -> int:
    client.send_signal(signal.SIGTERM)
    return client.wait(10.0)


def check_the_states(output: Path, steps: int, bag: Path) -> list[int]:
    """What the client got is the rig's own states, every EVERY-th, logged as in the bag; their stamps."""
    got = records(output)
    assert got[0]['event'] == 'serverInfo' and 'time' in got[0]['capabilities']
    [advertised] = [r for r in got if r['event'] == 'advertise']
    assert (advertised['topic'], advertised['encoding'], advertised['schemaName'], advertised['schemaEncoding']) == \
        (PLANT_STATE, 'cdr', 'sensor_msgs/msg/JointState', 'ros2msg')
    states = [r for r in got if r['event'] == 'message']
    assert all(r['topic'] == PLANT_STATE for r in states)
    stamps = [stamp_ns(r['message']) for r in states]
    # every EVERY-th state to the end (the standalone node joins once the run has started)
    assert len(states) >= 0.5 * (steps + 1) / EVERY, (len(states), steps)
    assert all(s % H_NS == 0 for s in stamps), 'stamps on the h grid'
    assert all(b > a for a, b in zip(stamps, stamps[1:])), 'stamps increasing'
    steps_between = [(b - a) // H_NS for a, b in zip(stamps, stamps[1:])]
    assert all(n % EVERY == 0 for n in steps_between) and steps_between.count(EVERY) >= 0.95 * len(steps_between), \
        steps_between
    assert [int(r['logTime']) for r in states] == stamps, 'logged at the header stamp, as in a bag'
    names, fields, counts = JOINT_STATE_LAYOUTS[PLANT_STATE]
    with BagReader(bag) as reader:
        recorded = {m.log_time_ns: reader.decode(m) for m in reader.messages([PLANT_STATE])}
    for record in states:
        message = record['message']
        assert message['name'] == list(names)
        for field, count in zip(fields, counts):
            assert len(message[field]) == count and all(math.isfinite(v) for v in message[field])
            assert message[field] == list(getattr(recorded[stamp_ns(message)], field)), 'the rig\'s own state'
    times = [int(r['ns']) for r in got if r['event'] == 'time']
    assert times and all(b >= a for a, b in zip(times, times[1:])) and 0 < times[-1] <= DURATION_NS
    return stamps


def test_a_foxglove_client_gets_the_rigs_decimated_states(tmp_path, live_view_client):
    live_view = NodeProcess('skyhook_recording', 'live_view_node', tmp_path / 'live_view.log',
                            {'port': 0, 'use_sim_time': True}, node_name='live_view')
    port = wait_for(lambda: served_port(live_view), 60.0, 'the live view to serve')
    client, output = start_client(live_view_client, port, tmp_path)
    try:
        with Rig(tmp_path / 'rig', {'road': ROAD, 'plant': {'duration_s': DURATION_NS / 1e9}}, record=True,
                 only=['recorder', 'controller', 'road', 'plant']) as rig:
            rig.start()
            assert rig.wait_for_plant(120.0) == 0, rig.tail()
            steps = rig.summary()['steps']
            wait_for_the_last_states(output, within_steps=50 * EVERY)   # its per-step readers are best effort
            rig.assert_clean_stop()
    finally:
        client_code = stop_client(client)
        live_view_code = live_view.stop()
    assert (client_code, live_view_code) == (0, 0), (tmp_path / 'client.err').read_text() + live_view.log_text()
    assert 'the rig is running: showing the per-step topics' in live_view.log_text()
    check_the_states(output, steps, rig.bag)


def test_the_recorder_serves_the_same_view_from_step_0_and_still_records_every_message(tmp_path, live_view_client):
    overrides = {'road': ROAD, 'plant': {'duration_s': DURATION_NS / 1e9}, 'recorder': {'live_view_port': 0}}
    with Rig(tmp_path / 'rig', overrides, record=True,
             only=['recorder', 'controller', 'road', 'plant']) as rig:
        rig.start('recorder')
        port = wait_for(lambda: served_port(rig['recorder']), 60.0, 'the recorder to serve the live view')
        client, output = start_client(live_view_client, port, tmp_path)
        try:
            rig.start()
            assert rig.wait_for_plant(120.0) == 0, rig.tail()
            steps = rig.summary()['steps']
            wait_for_the_last_states(output)
        finally:
            client_code = stop_client(client)    # before its server goes with the recorder
        assert client_code == 0, (tmp_path / 'client.err').read_text()
        rig.assert_clean_stop()
    log = rig['recorder'].log_text()
    assert f'live view: serving 10 rig topics on ws://127.0.0.1:{port} ' in log, log
    stamps = check_the_states(output, steps, rig.bag)
    assert stamps[0] == 0, 'the recorder is a reader of the rig from step 0: it serves the first state'
    assert len(stamps) >= 0.95 * (steps // EVERY + 1), (len(stamps), steps)
    with BagReader(rig.bag) as reader:
        assert reader.topics[PLANT_STATE].message_count == steps + 1, 'the bag still holds every state'
    assert read_metadata_file(rig.bag)['custom_data']['lost_messages'] == '0'
    done = re.search(r'live view done: sent (.*);', log)
    assert done and f'{PLANT_STATE} {steps // EVERY + 1},' in done.group(1) + ',', 'every EVERY-th, from the first'


def test_a_taken_port_or_a_bad_parameter_is_one_line_and_exit_2(tmp_path):
    with socket.socket() as taken:
        taken.bind(('127.0.0.1', 0))
        taken.listen()
        port = taken.getsockname()[1]
        bag = tmp_path / 'bag'
        for name, executable, parameters, expected in (
                ('port', 'live_view_node', {'port': port}, f'error: cannot serve on 127.0.0.1:{port}: '),
                ('decimation', 'live_view_node', {'port': 0, 'decimate_per_step': 0},
                 "error: parameter 'decimate_per_step'"),
                ('recorder port', 'recorder_node', {'output': str(bag), 'live_view_port': port},
                 f'error: live view: cannot serve on 127.0.0.1:{port}: ')):
            node = NodeProcess('skyhook_recording', executable, tmp_path / f'{name}.log', parameters)
            assert node.wait(60.0) == 2, node.log_text()
            errors = [line for line in node.log_text().splitlines() if line.startswith('error: ')]
            assert len(errors) == 1 and errors[0].startswith(expected), node.log_text()
        assert not bag.exists(), 'refused before the bag exists'
