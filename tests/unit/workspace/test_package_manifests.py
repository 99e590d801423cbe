"""Each package's package.xml declares exactly what its code imports, and the roles stay apart.

colcon and rosdep read package.xml, not the imports: a dependency the code has but the
manifest lacks breaks `rosdep install` and the build order on a full ROS install.
"""

from __future__ import annotations

import ast
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[3] / 'ros2_ws' / 'src'
PACKAGES = sorted(p.name for p in SRC.iterdir() if (p / 'package.xml').exists())
# Python module -> its rosdep key (ROS packages are their own key).
ROSDEP_KEYS = {'numpy': 'python3-numpy', 'scipy': 'python3-scipy', 'matplotlib': 'python3-matplotlib',
               'yaml': 'python3-yaml', 'numba': 'python3-numba', 'mcap': 'python3-mcap',
               'mcap_ros2': 'python3-mcap-ros2-support', 'rosbags': 'python3-rosbags',
               'dask': 'python3-dask', 'distributed': 'python3-distributed', 'pyarrow': 'python3-pyarrow',
               'threadpoolctl': 'python3-threadpoolctl', 'foxglove': 'python3-foxglove-sdk-pip'}
EXEC_TAGS = ('depend', 'exec_depend')
# What a package runs rather than imports: the bringup starts every node's package, and
# `ros2 launch` comes from ros2launch.
RUNS = {'skyhook_bringup': {'skyhook_plant', 'skyhook_controller', 'skyhook_recording', 'skyhook_analysis',
                            'ros2launch'}}


def imported_modules(package: str) -> set[str]:
    """Top-level modules the package's code (its Python package and launch files) imports."""
    root = SRC / package
    files = [*(root / package).rglob('*.py'), *(root / 'launch').glob('*.py')]
    found = set()
    for path in files:
        for node in ast.walk(ast.parse(path.read_text(encoding='utf-8'))):
            if isinstance(node, ast.Import):
                found.update(alias.name.split('.')[0] for alias in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                found.add(node.module.split('.')[0])
    return {m for m in found if m not in sys.stdlib_module_names and m != '__future__'} - {package}


def declared(package: str, tags=EXEC_TAGS) -> set[str]:
    tree = ET.parse(SRC / package / 'package.xml')
    return {element.text.strip() for tag in tags for element in tree.getroot().iter(tag)}


@pytest.mark.parametrize('package', PACKAGES)
def test_package_xml_declares_what_the_code_imports(package):
    needed = {ROSDEP_KEYS.get(module, module) for module in imported_modules(package)} | RUNS.get(package, set())
    have = declared(package)
    assert needed - have == set(), f'{package}/package.xml lacks {sorted(needed - have)}'
    assert have - needed == set(), f'{package}/package.xml declares {sorted(have - needed)} that no code imports'


def test_every_import_has_a_rosdep_key_or_is_a_ros_package():
    ros_packages = set(PACKAGES) | {'rclpy', 'sensor_msgs', 'rosgraph_msgs', 'diagnostic_msgs', 'rcl_interfaces',
                                    'std_msgs', 'builtin_interfaces', 'launch', 'launch_ros', 'ament_index_python'}
    unknown = {m for p in PACKAGES for m in imported_modules(p)} - ros_packages - set(ROSDEP_KEYS)
    assert unknown == set(), f'no rosdep key known for {sorted(unknown)}'


def test_plant_and_controller_meet_only_through_the_common_package():
    assert 'skyhook_controller' not in imported_modules('skyhook_plant')
    assert 'skyhook_plant' not in imported_modules('skyhook_controller')
    assert imported_modules('skyhook_common') & set(PACKAGES) == set()


def test_recording_needs_no_numerics_or_plotting():
    assert imported_modules('skyhook_recording') & {'scipy', 'numba', 'matplotlib', 'skyhook_analysis'} == set()


def test_the_bringup_runs_the_packages_of_the_rig_plan():
    from skyhook_bringup import rig_plan
    started = {spec.package for spec in (rig_plan.ROAD, rig_plan.PLANT, rig_plan.CONTROLLER, rig_plan.RECORDER,
                                         rig_plan.ANALYSIS)}
    assert started == RUNS['skyhook_bringup'] - {'ros2launch'}


def test_the_rclpy_private_api_is_used_in_one_module_only():
    users = sorted(str(path.relative_to(SRC)) for path in SRC.rglob('*.py')
                   if '_rclpy_pybind11' in (text := path.read_text(encoding='utf-8')) or '._time_source' in text)
    assert users == ['skyhook_common/skyhook_common/ros.py']
