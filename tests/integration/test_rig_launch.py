"""The main job's launcher end to end (short sweeps): nodes, live analysis, report, replay, exit codes."""

import csv
import json
import math
import subprocess
import sys

import pytest
from recording_helpers import analyse_replayed_bag

from skyhook_analysis.live.spectrum import RESPONSE_CLASSES
from skyhook_analysis.live.transmissibility import measure_dwell
from skyhook_analysis.numerics.replica import setup_from_parameters
from skyhook_bringup.rig_plan import load_parameters
from skyhook_common import topics
from skyhook_common.vehicle import QuarterCarParams
from skyhook_plant.quarter_car import passive_transmissibility
from skyhook_plant.road import profile_from_parameters
from skyhook_recording import BagReader

pytestmark = pytest.mark.integration

E2E_FREQS_HZ = (1.25, 3.0, 8.0, 11.0)
E2E_DWELL_S = 12.0   # long enough for each dwell to hold 3 s of whole cycles after its transient


def launch(out, *args, timeout_s=300):
    return subprocess.run([sys.executable, '-m', 'skyhook_bringup.launcher', '--out', str(out), *args],
                          capture_output=True, text=True, timeout=timeout_s)


@pytest.fixture(scope='module')
def paper_run(tmp_path_factory):
    """The paper rig (controller, recorder, analysis) on a short stepped sine, run once for several tests.

    The recorder and the analysis talk UDP (`--observer-transport udp`); the replay test
    feeds the bag to an analysis node on the default transport, so the two paths meet.
    """
    out = tmp_path_factory.mktemp('paper_run')
    freqs = [str(f) for f in E2E_FREQS_HZ]
    result = launch(out, '--freqs-hz', *freqs, '--dwell-s', str(E2E_DWELL_S), '--observer-transport', 'udp')
    assert result.returncode == 0, result.stderr[-3000:]
    return out, result, json.loads((out / 'analysis.json').read_text())


def test_short_passive_sweep_writes_a_report_that_matches_the_exact_response(tmp_path):
    result = launch(tmp_path, '--freqs-hz', '2.0', '9.0', '--dwell-s', '8', '-p', 'plant:damper_mode=passive',
                    '--no-record')
    assert result.returncode == 0, result.stderr[-3000:]
    assert (tmp_path / 'report.md').exists() and (tmp_path / 'transmissibility.png').stat().st_size > 10_000
    assert (tmp_path / 'params.yaml').exists() and (tmp_path / 'logs' / 'plant.log').exists()
    rows = list(csv.DictReader(open(tmp_path / 'transmissibility.csv')))
    assert [float(r['freq_hz']) for r in rows] == pytest.approx([2.0, 9.0], rel=1e-7)
    p = QuarterCarParams()
    for row in rows:
        exact = float(passive_transmissibility(p, float(row['freq_hz']), p.c_max))
        assert float(row['harmonic_ratio']) == pytest.approx(exact, rel=1e-3)
        assert float(row['averaging_ratio']) == pytest.approx(exact, rel=1e-9)   # averaging is exact here
        assert row['steady'] == 'True'
    assert '100.0%' in result.stderr
    assert 'passive damper, zeta = 0.15' in (tmp_path / 'report.md').read_text()


def test_live_transmissibility_agrees_with_the_offline_discretized_model(paper_run):
    out, result, analysis = paper_run
    dwells = analysis['dwells']
    assert [d['freq_hz'] for d in dwells] == pytest.approx(E2E_FREQS_HZ, rel=1e-7)
    # The offline reference, computed here from the run's parameter file: the same
    # discretized loop, measured over the last 3 s of each dwell as it was configured.
    params = load_parameters(out / 'params.yaml')
    profile = profile_from_parameters(params['road'])
    sim = setup_from_parameters({**params['plant'], **params['controller']}).simulate(profile, profile.duration_s)
    road_x, _ = profile.sample(sim.t_s)
    for i, (d, f) in enumerate(zip(dwells, E2E_FREQS_HZ)):
        offline = measure_dwell(sim.t_s, road_x, sim.states[:, 2], f, profile.starts_s[i], profile.starts_s[i + 1], 3.0)
        assert d['harmonic_ratio'] == pytest.approx(offline.harmonic_ratio, rel=5e-3), f
        assert d['peak_ratio'] == pytest.approx(offline.peak_ratio, rel=5e-3), f
        assert d['peak_vs_replica'] == 0.0 and d['harmonic_vs_replica'] == 0.0   # lockstep: the very same floats
        # The references, bounded: the 1 ms sampled loop's first harmonic lies within 3 % of
        # the continuous-time DDE here (0.5 % at the body mode), and the DDE within 0.5 % of
        # averaging at the body mode, within 12 % of it above (where averaging is first order).
        body_mode = f < 2.0
        assert abs(d['harmonic_ratio'] / d['offline_harmonic_ratio'] - 1.0) < (0.005 if body_mode else 0.03), f
        assert abs(d['offline_harmonic_ratio'] / d['averaging_ratio'] - 1.0) < (0.005 if body_mode else 0.12), f
    report = (out / 'report.md').read_text()
    assert 'paper delay model, tau = 0.01 s' in report
    assert sum(line.startswith(f'| {f:.4f} |') for line in report.splitlines() for f in E2E_FREQS_HZ) \
        == 3 * len(E2E_FREQS_HZ)   # a row per dwell in the dwell, gap and control-rate tables
    assert analysis['delay']['realized_s'] == pytest.approx(0.01, abs=1e-9)
    assert analysis['configuration']['source'] == 'nodes'
    assert analysis['configuration']['parameters']['controller']['tau_s'] == 0.01
    assert 'skyhook_analysis/analysis_node' in result.stderr and 'averaging' in result.stderr


def test_the_report_splits_the_gap_and_reruns_the_loop_at_faster_control_rates(paper_run):
    out, result, analysis = paper_run
    dwells = analysis['dwells']
    assert analysis['control_rate']['divisors'] == [1, 2, 4, 10]
    for d in dwells:
        assert d['gap_transport_peak'] == 0.0 and d['gap_transport_h1'] == 0.0
        product = math.prod(1.0 + d[f'gap_{part}_h1'] for part in ('transport', 'sampling', 'method'))
        assert product == pytest.approx(d['harmonic_ratio'] / d['averaging_ratio'], rel=1e-9)
        # the compiled loop at the rig's own period is the replica, hence the live run, to the bit
        assert d['rate_h1_harmonic_ratio'] == d['harmonic_ratio'] and d['rate_h1_peak_ratio'] == d['peak_ratio']
        assert d['response_class'] in RESPONSE_CLASSES and d['rate_h10_class'] in RESPONSE_CLASSES
    low, wheel_hop = dwells[0], dwells[-1]                      # 1.25 Hz, 11 Hz
    assert low['response_class'] == 'periodic'
    assert wheel_hop['response_class'] != 'periodic'            # the 1 ms sampled law's slow component
    sampling = [abs(wheel_hop[f'rate_h{n}_harmonic_ratio'] / wheel_hop['offline_harmonic_ratio'] - 1.0)
                for n in (1, 2, 4, 10)]
    assert sampling == sorted(sampling, reverse=True) and sampling[-1] < 0.3 * sampling[0], sampling
    for name in ('gaps.png', 'control_rate.png'):
        assert (out / name).stat().st_size > 10_000
    report = (out / 'report.md').read_text()
    assert '## The gap to averaging, decomposed' in report and '## Control-rate study' in report
    assert 'sampling' in result.stderr and wheel_hop['response_class'] in result.stderr


def test_each_dwell_crosses_the_topic_and_lands_in_the_bag(paper_run):
    out, _, analysis = paper_run
    reader = BagReader(out / 'bag')
    reader.open()
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String
    published = [deserialize_message(m.data, JointState) for m in reader.messages([topics.ANALYSIS_TRANSMISSIBILITY])]
    configs = [deserialize_message(m.data, String) for m in reader.messages([topics.RIG_CONFIGURATION])]
    rides = [deserialize_message(m.data, JointState) for m in reader.messages([topics.ANALYSIS_RIDE])]
    reader.close()
    # /analysis/ride: about once per sim second, its duration growing, the last one the report's
    assert tuple(rides[-1].name) == topics.RIDE_FIELDS and len(rides) >= len(E2E_FREQS_HZ) * E2E_DWELL_S - 2
    durations = [m.position[0] for m in rides]
    assert durations == sorted(durations) and durations[-1] > 0.9 * len(E2E_FREQS_HZ) * E2E_DWELL_S
    assert dict(zip(topics.RIDE_FIELDS, rides[-1].position)) == pytest.approx(analysis['ride'], rel=1e-12)
    assert len(published) == len(E2E_FREQS_HZ)
    assert all(tuple(m.name) == topics.TRANSMISSIBILITY_FIELDS for m in published)
    index = topics.TRANSMISSIBILITY_FIELDS.index('harmonic_ratio')
    assert [m.position[index] for m in published] == [d['harmonic_ratio'] for d in analysis['dwells']]
    assert len(configs) == 1 and json.loads(configs[0].data)['parameters']['plant']['damper_mode'] == 'force'


def test_the_replayed_bag_gives_the_same_table_as_the_live_run(paper_run, tmp_path):
    out, _, live = paper_run
    replayed = analyse_replayed_bag(out / 'bag', tmp_path)
    assert replayed['configuration']['source'] == 'topic'
    keys = ('freq_hz', 'peak_ratio', 'harmonic_ratio', 'harmonic_phase_rad', 'steady', 'averaging_ratio',
            'averaging_stable', 'replica_peak_ratio', 'offline_max_ratio', 'weighted_body_accel_rms_mps2')
    assert [{k: d[k] for k in keys} for d in replayed['dwells']] == [{k: d[k] for k in keys} for d in live['dwells']]
    assert replayed['ride'] == live['ride']


def test_realtime_mode_through_the_launcher_runs_the_loop_at_the_wall_clock(tmp_path):
    result = launch(tmp_path, '--freqs-hz', '2.0', '--dwell-s', '5', '--mode', 'realtime', '--no-record')
    assert result.returncode == 0, result.stderr[-3000:]
    analysis = json.loads((tmp_path / 'analysis.json').read_text())
    assert analysis['configuration']['parameters']['plant']['mode'] == 'realtime'
    [dwell] = analysis['dwells']
    assert dwell['freq_hz'] == pytest.approx(2.0, rel=1e-7)
    # Late or missing commands may make it differ from the lockstep replica; by little at 2 Hz.
    assert abs(dwell['gap_transport_h1']) < 0.02, (dwell['gap_transport_h1'], analysis['warnings'])
    plant_log = (tmp_path / 'logs' / 'plant.log').read_text()
    assert 'mode=realtime' in plant_log


def test_a_bad_parameter_fails_the_launch_with_the_nodes_message(tmp_path):
    result = launch(tmp_path, '--freqs-hz', '2.0', '--dwell-s', '2', '-p', 'plant:substeps=0')
    assert result.returncode == 2, result.stderr[-3000:]
    assert "plant_node: parameter 'substeps'" in result.stderr      # the reason on the terminal
    assert "parameter 'substeps'" in (tmp_path / 'logs' / 'plant.log').read_text()


def test_a_bad_analysis_parameter_fails_the_launch_with_its_message(tmp_path):
    result = launch(tmp_path, '--freqs-hz', '2.0', '--dwell-s', '2', '-p', 'analysis:window_s=-1')
    assert result.returncode == 2, result.stderr[-3000:]
    assert "analysis_node: parameter 'window_s'" in result.stderr
    assert "parameter 'window_s'" in (tmp_path / 'logs' / 'analysis.log').read_text()


def test_a_bad_road_is_refused_before_anything_starts(tmp_path):
    result = launch(tmp_path, '--freqs-hz', '-2.0', '--dwell-s', '2')
    assert result.returncode == 2
    assert "parameter 'freqs_hz'" in result.stderr


def test_the_rig_runs_on_when_the_recorder_is_killed_and_the_launcher_says_so(tmp_path):
    import os
    import signal
    import time
    launcher = subprocess.Popen([sys.executable, '-m', 'skyhook_bringup.launcher', '--out', str(tmp_path),
                                 '--freqs-hz', '2.0', '6.0', '--dwell-s', '6'],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        pid = None
        while pid is None and time.monotonic() < deadline:       # the recorder, once the rig is stepping
            pattern = f'skyhook_recording/recorder_node --ros-args .*{tmp_path}/params.yaml'
            listed = subprocess.run(['pgrep', '-f', pattern], capture_output=True, text=True).stdout.split()
            stepping = sum(f.stat().st_size for f in (tmp_path / 'bag').glob('*.mcap')) > 1_000_000
            pid = int(listed[0]) if listed and stepping else None
            time.sleep(0.1)
        assert pid is not None, 'the recorder never ran'
        os.kill(pid, signal.SIGKILL)
        _, stderr = launcher.communicate(timeout=300)
    finally:
        if launcher.poll() is None:
            launcher.kill()
    assert launcher.returncode == 1, stderr[-3000:]
    assert 'the rig goes on without recording' in stderr, stderr[-3000:]
    analysis = json.loads((tmp_path / 'analysis.json').read_text())
    assert [d['freq_hz'] for d in analysis['dwells']] == pytest.approx([2.0, 6.0], rel=1e-7)
    assert (tmp_path / 'report.md').exists()
