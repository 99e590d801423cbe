"""The launcher under Ctrl-C (once, twice, during start-up), SIGTERM, SIGHUP and a node's refusal.

Whatever arrives, every node the launcher started is gone when it exits, the bag is
finished (or rebuilt on the spot), no node's log holds a traceback, and the exit code
says what happened: 130 stopped by the user, 2 a configuration refused.
"""

import json
import signal
import subprocess

import pytest
from launcher_process import LauncherProcess

from skyhook_recording import BagReader

pytestmark = [pytest.mark.integration, pytest.mark.slow]


class Launcher(LauncherProcess):
    """The launcher as a process, with what these tests look at."""

    def stepping(self) -> bool:
        return sum(f.stat().st_size for f in (self.out / 'bag').glob('*.mcap')) > 200_000

    def kill_node(self, executable: str) -> None:
        """SIGKILL the rig's node of that executable (the way a crash ends it)."""
        listed = [line.split()[0] for line in self.nodes_left() if f'{executable} --ros-args' in line]
        assert listed, f'no {executable} process'
        subprocess.run(['kill', '-KILL', listed[0]], check=True)

    def tracebacks(self) -> dict:
        return {log.name: log.read_text()[-2000:] for log in (self.out / 'logs').glob('*.log')
                if 'Traceback' in log.read_text()}


RUN = ('--freqs-hz', '2.0', '6.0', '--dwell-s', '20')


@pytest.mark.parametrize('signals', [(signal.SIGINT,), (signal.SIGINT, signal.SIGINT), (signal.SIGTERM,),
                                     (signal.SIGHUP,)], ids=['ctrl-c', 'ctrl-c-twice', 'sigterm', 'sighup'])
def test_a_stop_mid_run_leaves_no_node_and_a_finished_bag(tmp_path, signals):
    launcher = Launcher(tmp_path / 'run', *RUN)
    launcher.wait_for(launcher.stepping, 120.0, 'the rig stepping')
    for sig, answer in zip(signals, ('stopping the rig', 'stopping in a hurry')):
        launcher.process.send_signal(sig)
        launcher.wait_for_output(answer)
    code = launcher.finish()
    assert code == 130, launcher.stderr[-3000:]
    assert launcher.nodes_left() == []
    assert launcher.tracebacks() == {}
    assert (tmp_path / 'run' / 'bag' / 'metadata.yaml').exists(), launcher.stderr[-3000:]
    with BagReader(tmp_path / 'run' / 'bag') as reader:
        assert reader.topics['/plant/state'].message_count > 100


def test_ctrl_c_three_times_kills_what_is_left_and_rebuilds_the_bag(tmp_path):
    launcher = Launcher(tmp_path / 'run', *RUN)
    launcher.wait_for(launcher.stepping, 120.0, 'the rig stepping')
    # one at a time, as a user presses them: signals sent together arrive as one
    for answer in ('stopping the rig', 'stopping in a hurry', 'killing what is left'):
        launcher.process.send_signal(signal.SIGINT)
        launcher.wait_for_output(answer)
    assert launcher.finish() == 130, launcher.stderr[-3000:]
    assert launcher.nodes_left() == []
    assert 'killing what is left' in launcher.stderr
    with BagReader(tmp_path / 'run' / 'bag') as reader:      # finished, or rebuilt by the launcher
        assert reader.topics['/plant/state'].message_count > 100


def test_ctrl_c_during_start_up_exits_130_without_tracebacks(tmp_path):
    launcher = Launcher(tmp_path / 'run', *RUN)
    launcher.wait_for(lambda: 'skyhook rig:' in launcher.stderr and (tmp_path / 'run' / 'logs').exists(), 120.0,
                      'the launch')
    launcher.process.send_signal(signal.SIGINT)                # nodes are still importing
    assert launcher.finish() == 130, launcher.stderr[-3000:]
    assert launcher.nodes_left() == []
    assert launcher.tracebacks() == {}
    assert 'Traceback' not in launcher.stderr


def test_a_node_refusing_its_configuration_is_the_launchs_exit_2_with_its_reason(tmp_path):
    launcher = Launcher(tmp_path / 'run', *RUN, '-p', "controller:tau_s='ten ms'")
    assert launcher.finish() == 2, launcher.stderr[-3000:]
    assert "controller_node: parameter 'tau_s'" in launcher.stderr, launcher.stderr[-3000:]
    assert launcher.nodes_left() == []
    assert launcher.tracebacks() == {}
    assert not (tmp_path / 'run' / 'bag').exists(), 'a run that never started leaves no bag'


def test_a_plant_killed_mid_dwell_gives_a_report_that_says_the_run_ended_early(tmp_path):
    """2, 6 and 9 Hz planned; the plant is killed once the 2 Hz dwell is measured, inside the 6 Hz one."""
    out = tmp_path / 'run'
    launcher = Launcher(out, '--freqs-hz', '2.0', '6.0', '9.0', '--dwell-s', '20')
    analysis_log = out / 'logs' / 'analysis.log'
    launcher.wait_for(lambda: analysis_log.exists() and '2.0000 Hz: |x2|/b' in analysis_log.read_text(), 180.0,
                      'the first dwell measured')
    launcher.kill_node('plant_node')
    assert launcher.finish(300.0) == 1, launcher.stderr[-3000:]
    assert launcher.nodes_left() == []
    report = (out / 'report.md').read_text()
    assert '**Warning:** the run ended early' in report.split('| f (Hz) |')[0], report[:2000]
    document = json.loads((out / 'analysis.json').read_text())
    assert document['run']['ended_early'] and document['run']['not_run_hz'] == [9.0]
    cut = [d for d in document['dwells'] if d['cut_short']]
    assert all(not d['steady'] for d in cut) and all(abs(d['freq_hz'] - 6.0) < 1e-3 for d in cut)
    assert 'warning: the run ended early' in launcher.stderr


def test_with_controller_restarts_a_killed_controller_is_restarted_and_the_run_completes(tmp_path):
    out = tmp_path / 'run'
    launcher = Launcher(out, '--freqs-hz', '2.0', '6.0', '--dwell-s', '10', '--controller-restarts', '1')
    launcher.wait_for(launcher.stepping, 120.0, 'the rig stepping')
    launcher.kill_node('controller_node')
    assert launcher.finish(300.0) == 0, launcher.stderr[-3000:]
    assert 'restarting it (0 restart(s) left)' in launcher.stderr
    assert 'control resumed' in (out / 'logs' / 'plant.log').read_text()
    assert 'controller done' in (out / 'logs' / 'controller-2.log').read_text()
    document = json.loads((out / 'analysis.json').read_text())
    assert any('fail-safe damper' in w for w in document['warnings']), document['warnings']
    assert not document['run']['ended_early'] and len(document['dwells']) == 2
    assert launcher.nodes_left() == []


def test_without_controller_restarts_a_killed_controller_ends_the_run(tmp_path):
    out = tmp_path / 'run'
    launcher = Launcher(out, *RUN)
    launcher.wait_for(launcher.stepping, 120.0, 'the rig stepping')
    launcher.kill_node('controller_node')
    assert launcher.finish(300.0) == 1, launcher.stderr[-3000:]
    assert 'controller_node exited with code -9' in launcher.stderr
    assert launcher.nodes_left() == []
    assert json.loads((out / 'analysis.json').read_text())['run']['ended_early']
