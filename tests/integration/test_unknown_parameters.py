"""A parameter name no node declares is refused at start-up, by the nodes and by the launcher (issue #24).

The nodes: one line naming the parameter and the closest declared name, exit 2; a `/**`
name that another rig node declares is fine. The launcher: one line naming file, node,
parameter and closest name, exit 2, nothing started and no output folder; the
params.yaml of a run holds only the names each node declares.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from skyhook_bringup.node_processes import NodeProcess
from skyhook_bringup.rig_plan import default_config_path
from skyhook_common.errors import EXIT_BAD_PARAMETER
from skyhook_common.parameter_names import node_parameter_names

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[2]
PAPER = default_config_path().read_text(encoding='utf-8')
NODES = {   # node: package, executable, (typo, meant), valid values of the parameters without a usable default
    'plant': ('skyhook_plant', 'plant_node', ('passive_zta', 'passive_zeta'), {}),
    'road': ('skyhook_plant', 'road_node', ('preview_ss', 'preview_s'), {}),
    'controller': ('skyhook_controller', 'controller_node', ('tau_ss', 'tau_s'), {}),
    'recorder': ('skyhook_recording', 'recorder_node', ('chunk_size_byte', 'chunk_size_bytes'),
                 {'output': '{tmp}/bag'}),
    'replay': ('skyhook_recording', 'replay_node', ('start_ofset_s', 'start_offset_s'),
               {'bag': str(ROOT / 'bags' / 'paper_sample')}),
    'analysis': ('skyhook_analysis', 'analysis_node', ('windows_s', 'window_s'), {}),
    'live_view': ('skyhook_recording', 'live_view_node', ('decimate_per_stp', 'decimate_per_step'), {}),
}


def error_lines(text: str) -> list[str]:
    return [line for line in text.splitlines() if line.startswith('error:')]


def assert_refused(proc: NodeProcess, line: str) -> None:
    code = proc.wait(60.0)
    text = proc.log_text()
    assert (code, error_lines(text)) == (EXIT_BAD_PARAMETER, [line]), text[-2000:]
    assert 'Traceback' not in text


def launch(out, *args, timeout_s=300):
    return subprocess.run([sys.executable, '-m', 'skyhook_bringup.launcher', '--out', str(out), *args],
                          capture_output=True, text=True, timeout=timeout_s)


def test_a_typo_on_the_command_line_is_refused_with_the_closest_name(tmp_path):
    proc = NodeProcess('skyhook_controller', 'controller_node', tmp_path / 'controller.log', {'tau_ss': 0.02})
    assert_refused(proc, "error: unknown parameter 'tau_ss' (did you mean 'tau_s'?)")


def test_every_node_refuses_a_typo_in_its_section_of_a_parameter_file(tmp_path):
    running = []
    for node, (package, executable, (typo, meant), valid) in NODES.items():
        values = {name: value.format(tmp=tmp_path) for name, value in valid.items()}
        path = tmp_path / f'{node}.yaml'
        path.write_text(yaml.safe_dump({node: {'ros__parameters': {**values, typo: 1.0}}}), encoding='utf-8')
        running.append((meant, typo, NodeProcess(package, executable, tmp_path / f'{node}.log', params_files=[path],
                                                 node_name=node)))
    for meant, typo, proc in running:
        assert_refused(proc, f"error: unknown parameter '{typo}' (did you mean '{meant}'?)")
    assert not (tmp_path / 'bag').exists(), 'the recorder refused before making its bag'


def test_a_shared_name_no_rig_node_declares_is_refused(tmp_path):
    path = tmp_path / 'typo.yaml'
    path.write_text(PAPER.replace('zeta_max: 0.15', 'zeta_mx: 0.3'), encoding='utf-8')
    proc = NodeProcess('skyhook_plant', 'road_node', tmp_path / 'road.log', params_files=[path], node_name='road')
    assert_refused(proc, "error: unknown parameter 'zeta_mx' (no rig node declares it; did you mean 'zeta_max'?)")


def test_a_shared_name_meant_for_another_node_is_accepted(tmp_path):
    # paper.yaml's /** holds the vehicle and period_s, which the road does not declare; the
    # analysis node's window_s in /** as well
    path = tmp_path / 'shared.yaml'
    path.write_text(PAPER.replace('    period_s: 0.001\n', '    period_s: 0.001\n    window_s: 3.0\n', 1),
                    encoding='utf-8')
    with NodeProcess('skyhook_plant', 'road_node', tmp_path / 'road.log', {'min_subscribers': 0},
                     params_files=[path], node_name='road') as proc:
        deadline = time.monotonic() + 60.0
        while 'road ready' not in proc.log_text() and proc.returncode is None and time.monotonic() < deadline:
            time.sleep(0.1)
        assert proc.returncode is None and 'road ready' in proc.log_text(), proc.log_text()[-2000:]
        assert proc.stop() == 0, proc.log_text()[-2000:]


def test_the_launcher_refuses_a_typo_in_its_config_before_anything_starts(tmp_path):
    config = tmp_path / 'typo.yaml'
    config.write_text(PAPER.replace('zeta_max: 0.15', 'zeta_mx: 0.3'), encoding='utf-8')
    out = tmp_path / 'out'
    result = launch(out, '--config', str(config))
    assert result.returncode == EXIT_BAD_PARAMETER, result.stderr[-3000:]
    assert result.stderr.strip().splitlines() == [
        f"error: {config}: /**: unknown parameter 'zeta_mx' (no rig node declares it; did you mean 'zeta_max'?)"]
    assert not out.exists(), 'nothing made: no output folder, no params.yaml, no bag'


def test_the_launcher_refuses_a_typo_in_an_override(tmp_path):
    out = tmp_path / 'out'
    result = launch(out, '-p', 'plant:zeta_mx=0.3')
    assert result.returncode == EXIT_BAD_PARAMETER, result.stderr[-3000:]
    assert result.stderr.strip().splitlines() == [
        "error: plant: unknown parameter 'zeta_mx' (did you mean 'zeta_max'?)"]
    assert not out.exists()


@pytest.mark.slow
def test_the_params_yaml_of_a_run_lists_only_what_each_node_declares(tmp_path):
    result = launch(tmp_path, '--freqs-hz', '2.0', '--dwell-s', '5', '-p', 'plant:damper_mode=passive', '--no-record',
                    '-p', 'analysis:offline_reference=false')
    assert result.returncode == 0, result.stderr[-3000:]
    document = yaml.safe_load((tmp_path / 'params.yaml').read_text(encoding='utf-8'))
    assert set(document) == {'analysis', 'road', 'plant'}

    def flat(mapping, prefix=''):
        for key, value in mapping.items():
            if isinstance(value, dict):
                yield from flat(value, f'{prefix}{key}.')
            else:
                yield f'{prefix}{key}', value

    written = {node: dict(flat(section['ros__parameters'])) for node, section in document.items()}
    for node, values in written.items():
        assert set(values) <= node_parameter_names(node, values), node
    assert 'm1' not in written['road'] and 'zeta_max' not in written['analysis']
    assert written['plant']['m1'] == 36.0 and written['plant']['damper_mode'] == 'passive'
