"""scripts/env.sh gives a shell what ros2cli needs: the workspace and the wheels' packages on the ament index."""

import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]


def sourced(command: str) -> str:
    done = subprocess.run(['bash', '-c', f'source {ROOT}/scripts/env.sh && source {ROOT}/scripts/env.sh && {command}'],
                          capture_output=True, text=True, check=True, env={'PATH': '/usr/bin:/bin', 'HOME': '/tmp'})
    return done.stdout.strip()


def test_the_venv_and_the_workspace_are_on_the_ament_prefix_path_once():
    prefixes = sourced('echo "$AMENT_PREFIX_PATH"').split(':')
    assert prefixes.count(str(ROOT / '.venv')) == 1, 'sourced twice: still once'
    assert prefixes.index(str(ROOT / 'ros2_ws' / 'install' / 'skyhook_plant')) < prefixes.index(str(ROOT / '.venv'))


def test_a_standard_message_package_resolves_as_ros2_interface_show_needs_it():
    share = sourced('python -c "from ament_index_python.packages import get_package_share_directory as g; '
                    'print(g(\'sensor_msgs\'))"')
    assert Path(share, 'msg', 'JointState.msg').is_file(), share
