"""ros2 launch skyhook_bringup rig.launch.py: the rig on a full ROS 2 install.

Starts the same nodes from the same parameter file as the project's launcher
(python -m skyhook_bringup.launcher). Examples:
    ros2 launch skyhook_bringup rig.launch.py
    ros2 launch skyhook_bringup rig.launch.py delay_model:=coefficient tau_s:=0.02
    ros2 launch skyhook_bringup rig.launch.py delay_model:=passive profile:=harmonic freq_hz:=1.3
    ros2 launch skyhook_bringup rig.launch.py freqs_hz:="[1.0, 1.3, 5.0]" record:=true bag:=/tmp/run1
    ros2 launch skyhook_bringup rig.launch.py live_view:=true     # Foxglove app: ws://localhost:8765
    ros2 launch skyhook_bringup rig.launch.py record:=true live_view:=true   # served by the recorder
    ros2 launch skyhook_bringup rig.launch.py namespace:=/rig2 tau_s:=0.02   # a second rig in the same domain
The analysis node writes its report into report_dir when the plant has finished; then
the launch shuts down (the recorder, if any, finalizes its bag).
"""

import os
import shutil
import tempfile
from pathlib import Path

import yaml
from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, LogInfo, OpaqueFunction, RegisterEventHandler
from launch.event_handlers import OnProcessExit, OnShutdown
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from skyhook_bringup.rig_plan import (
    ANALYSIS,
    CONTROLLER,
    LIVE_VIEW,
    OBSERVER_TRANSPORT_ENV,
    PLANT,
    PRESETS,
    RECORDER,
    ROAD,
    config_path,
    delay_model_overrides,
    live_view_parameters,
    load_parameters,
    plan_rig,
    realtime_overrides,
    recorder_live_view,
)
from skyhook_common.delay_models import MODEL_NAMES
from skyhook_common.errors import EXIT_SECOND_PUBLISHER
from skyhook_common.topics import CLOCK, in_namespace, normalize_namespace

ARGUMENTS = [
    ('config', os.path.join(get_package_share_directory('skyhook_bringup'), 'config', 'paper.yaml'),
     'ROS parameter file shared by all rig nodes, or a shipped preset by name: ' + ', '.join(PRESETS)),
    ('mode', '', 'plant stepping: lockstep | realtime ("" = from config)'),
    ('delay_model', '', 'paper | force | coefficient | passive (no controller) ("" = from config)'),
    ('tau_s', '', 'transport delay, s ("" = from config)'),
    ('law', '', 'control law name ("" = from config)'),
    ('compensation', '', "the controller's delay compensation: none | predictor | phase_lead (\"\" = from config)"),
    ('profile', '', 'road profile override: harmonic | stepped_sine | chirp | iso8608 | bump ("" = from config)'),
    ('freq_hz', '1.3', 'harmonic road frequency, Hz (with profile:=harmonic)'),
    ('freqs_hz', '', 'stepped-sine frequencies, Hz, e.g. "[1.0, 1.3, 5.0]" ("" = from config)'),
    ('dwell_s', '0.0', 'stepped-sine dwell per frequency, s; the longest where dwells end when measured '
                       '(0 = from config)'),
    ('duration_s', '0.0', 'plant: sim time to run, s (0 = until the road ends)'),
    ('record', 'false', 'record every rig topic with the recorder: true | false'),
    ('bag', 'skyhook_rig_bag', 'bag directory the recorder writes (must not exist)'),
    ('observer_transport', 'default', 'DDS transport of the recorder and the analysis: default | udp'),
    ('live_view', 'false', 'serve the rig to the Foxglove app: false | true (port 8765) | a port; by the recorder '
                           'with record:=true, else by live_view_node'),
    ('report_dir', 'skyhook_rig_report', 'where the analysis node writes report.md, CSV, PNG ("" = no report)'),
    ('rt_priority', '0', 'SCHED_FIFO priority of the loop nodes (road, plant, controller; 0 = normal scheduling)'),
    ('rt_cpus', '', 'CPUs to pin the loop nodes to, e.g. "1" ("" = no pinning)'),
    ('namespace', '', 'node namespace of the whole rig, e.g. /rig1: its topics under it, /clock remapped to '
                      'NAMESPACE/clock ("" = the root namespace)'),
    ('rt_threads', 'loop', 'with rt_priority: loop (each loop thread) | process (all threads of the loop nodes)'),
]

#: After a Ctrl-C the analysis writes its report (offline replica, DDE, averaging: about a
#: minute for the main job on a cold cache) and the recorder finalizes its bag; launch's
#: default of 5 s before SIGTERM and 5 s more before SIGKILL would cut both short.
OBSERVER_STOP_TIMEOUTS = {'analysis': {'sigterm_timeout': '300', 'sigkill_timeout': '10'},
                          'recorder': {'sigterm_timeout': '60', 'sigkill_timeout': '10'}}


def _shut_down_on_failure(name: str):
    """OnProcessExit handler: a loop node (road, plant, controller) that fails ends the rig.

    Without it the others wait on: a plant that refuses its parameters left the road to
    time out after 30 s and the analysis and the controller idling until Ctrl-C. A node
    that saw a second publisher (exit 4) has completed its run: the rig finishes as usual
    (the analysis writes its report), and the line says why the code is not 0.
    """
    def on_exit(event, _context):
        if event.returncode == 0:
            return None
        if event.returncode == EXIT_SECOND_PUBLISHER:
            return [LogInfo(msg=f'error: {name} saw a second publisher on a rig topic (exit {EXIT_SECOND_PUBLISHER}; '
                                'its error line above names the topic); its run completed')]
        reason = f'{name} exited with code {event.returncode}: stopping the rig (see its output above)'
        return [LogInfo(msg=f'error: {reason}'), EmitEvent(event=Shutdown(reason=reason))]
    return on_exit


def _watched(node, name: str) -> list:
    """The node, and the handler that ends the rig if it fails."""
    return [node, RegisterEventHandler(OnProcessExit(target_action=node, on_exit=_shut_down_on_failure(name)))]


def _nodes(context):
    # Discovery stays on this host unless the user has chosen otherwise (the nodes inherit it).
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    arg = {name: LaunchConfiguration(name).perform(context) for name, _, _ in ARGUMENTS}
    if arg['observer_transport'] not in OBSERVER_TRANSPORT_ENV:
        raise ValueError(f"observer_transport '{arg['observer_transport']}' must be one of "
                         f"{', '.join(OBSERVER_TRANSPORT_ENV)}")
    observer_env = OBSERVER_TRANSPORT_ENV[arg['observer_transport']]
    if arg['delay_model'] and arg['delay_model'] not in MODEL_NAMES:
        raise ValueError(f"delay_model '{arg['delay_model']}' must be one of {', '.join(MODEL_NAMES)}")
    # What is not given comes from the parameter file, as with the project's launcher.
    overrides = {'road': {}, 'plant': {'duration_s': float(arg['duration_s'])}, 'controller': {'use_sim_time': True}}
    if arg['delay_model']:
        for node, values in delay_model_overrides(arg['delay_model']).items():
            overrides[node].update(values)
    given = {('plant', 'mode'): arg['mode'], ('controller', 'law'): arg['law'],
             ('controller', 'compensation'): arg['compensation']}
    for (node, name), value in given.items():
        if value:
            overrides[node][name] = value
    if arg['tau_s']:
        overrides['controller']['tau_s'] = float(arg['tau_s'])
    record = arg['record'].lower() in ('true', '1', 'yes')
    overrides['analysis'] = {'use_sim_time': True, 'report_dir': os.path.abspath(arg['report_dir'])
                             if arg['report_dir'] else ''}
    if record:
        overrides['recorder'] = {'use_sim_time': True, 'output': os.path.abspath(arg['bag'])}
    if arg['freqs_hz']:
        overrides['road'].update({'profile': 'stepped_sine',
                                  'stepped_sine.freqs_hz': [float(f) for f in yaml.safe_load(arg['freqs_hz'])]})
    if float(arg['dwell_s']) > 0:
        overrides['road']['stepped_sine.dwell_s'] = [float(arg['dwell_s'])]
    if int(arg['rt_priority']) or arg['rt_cpus']:
        for node, values in realtime_overrides(int(arg['rt_priority']), arg['rt_cpus'], arg['rt_threads']).items():
            overrides[node].update(values)
    if arg['profile']:
        overrides['road']['profile'] = arg['profile']
        if arg['profile'] == 'harmonic':
            overrides['road']['harmonic.freq_hz'] = float(arg['freq_hz'])
            overrides['road']['harmonic.duration_s'] = float(arg['duration_s'])
    # One merged file, as the project's launcher writes: a dict after the file would be a
    # wildcard entry and lose against the file's node sections. An unknown node or parameter
    # name (file or argument) is refused here, before any node starts (LaunchError).
    plan = plan_rig(load_parameters(config_path(arg['config'])), overrides, record=record, bounded=False)
    if float(arg['duration_s']) > 0:
        plan.params['plant']['duration_s'] = float(arg['duration_s'])
    live_view_port = _live_view_port(arg['live_view'])
    live_view = live_view_parameters(plan.params, live_view_port) if live_view_port is not None else None
    if live_view is not None and record:    # the recorder takes every message anyway: no extra reader
        plan.params['recorder'].update(recorder_live_view(live_view))
    merged_dir = Path(tempfile.mkdtemp(prefix='skyhook_rig_'))
    namespace = normalize_namespace(arg['namespace'])
    merged = plan.write(merged_dir / 'params.yaml', namespace)
    # every node in the rig's namespace, /clock inside it (launch_ros applies `namespace` to the node only)
    placed = {'namespace': namespace, 'remappings': [(CLOCK, in_namespace(CLOCK, namespace))]} if namespace else {}
    # The nodes read the file at start-up; it goes with the launch.
    nodes = [RegisterEventHandler(OnShutdown(on_shutdown=lambda event, context: shutil.rmtree(merged_dir, True)))]
    nodes += [LogInfo(msg=f'note: {note}') for note in plan.notes]
    if live_view is not None:
        nodes.append(LogInfo(msg=f'live view: served by {"the recorder" if record else LIVE_VIEW.executable} on '
                                 f'ws://127.0.0.1:{live_view_port}'))
    if record:
        nodes.append(Node(package=RECORDER.package, executable=RECORDER.executable, name=RECORDER.name,
                          output='screen', parameters=[merged], additional_env=observer_env,
                          **OBSERVER_STOP_TIMEOUTS['recorder'], **placed))
    analysis = Node(package=ANALYSIS.package, executable=ANALYSIS.executable, name=ANALYSIS.name,
                    output='screen', parameters=[merged], additional_env=observer_env,
                    **OBSERVER_STOP_TIMEOUTS['analysis'], **placed)
    # The analysis finishes (report written) once the plant has gone: then stop the rest,
    # so the recorder finalizes its bag.
    nodes += [
        analysis,
        RegisterEventHandler(OnProcessExit(target_action=analysis, on_exit=[
            EmitEvent(event=Shutdown(reason='the analysis has finished'))])),
        *_watched(Node(package=ROAD.package, executable=ROAD.executable, name=ROAD.name, output='screen',
                       parameters=[merged], **placed), ROAD.name),
        *_watched(Node(package=PLANT.package, executable=PLANT.executable, name=PLANT.name, output='screen',
                       parameters=[merged], **placed), PLANT.name),
    ]
    if live_view is not None and not record:
        # Beside the rig: it joins once the run has started and is stopped with the launch.
        nodes.append(Node(package=LIVE_VIEW.package, executable=LIVE_VIEW.executable, name=LIVE_VIEW.name,
                          output='screen', parameters=[merged, live_view], additional_env=observer_env, **placed))
    if plan.with_controller:
        nodes += _watched(Node(package=CONTROLLER.package, executable=CONTROLLER.executable, name=CONTROLLER.name,
                               output='screen', parameters=[merged], **placed), CONTROLLER.name)
    return nodes


def _live_view_port(text: str) -> int | None:
    """The live_view argument: None (false), 8765 (true) or the port given."""
    text = text.strip().lower()
    if text in ('false', '0', 'no', ''):
        return None
    if text in ('true', 'yes'):
        return 8765
    if not text.isdigit() or not 0 < int(text) <= 65535:
        raise ValueError(f"live_view '{text}' must be true, false or a TCP port")
    return int(text)


def generate_launch_description():
    return LaunchDescription(
        [DeclareLaunchArgument(name, default_value=default, description=text) for name, default, text in ARGUMENTS]
        + [OpaqueFunction(function=_nodes)])
