"""The project's own rig launcher, for machines without ros2cli/launch.

Starts the rig's nodes as processes (as `ros2 run` would) from one ROS parameter file,
shows the sweep's progress, stops every node cleanly at the end or on Ctrl-C, lets the
analysis node write the run's report, prints its summary table and exits non-zero if a
node failed. A recorder that fails does not stop the rig (the run goes on unrecorded and
the launcher exits 1 at the end); any other node that fails stops it. `ros2 launch skyhook_bringup
rig.launch.py` starts the same nodes from the same file on a full ROS install.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import shutil
import signal
import sys
import time
from pathlib import Path

import yaml

from skyhook_bringup import network_link
from skyhook_bringup.node_processes import LAUNCHER_DOMAIN_IDS, NodeProcess, NodeProcessError, claim_domain_id
from skyhook_bringup.rig_plan import (
    ANALYSIS,
    CONTROLLER,
    LIVE_VIEW,
    OBSERVER_TRANSPORT_ENV,
    OBSERVERS,
    PLANT,
    PRESETS,
    RECORDER,
    ROAD,
    LaunchError,
    config_path,
    default_config_path,
    delay_model_overrides,
    ends_when_measured,
    live_view_parameters,
    load_parameters,
    namespace_remappings,
    plan_rig,
    realtime_overrides,
    recorder_live_view,
)
from skyhook_common.delay_models import MODEL_NAMES
from skyhook_common.errors import EXIT_SECOND_PUBLISHER
from skyhook_common.realtime import AUTO_PRIORITY, RT_THREADS, fifo_permitted
from skyhook_common.topics import PLANT_STATE as PLANT_STATE_TOPIC
from skyhook_common.topics import normalize_namespace
from skyhook_controller.compensation import COMPENSATIONS

READY_TIMEOUT_S = 60.0
LIVE_VIEW_PORT = 8765
REPORT_TIMEOUT_S = 600.0   # the analysis node's report includes the offline numerics
EXIT_STOPPED = 130         # stopped by the user (Ctrl-C, SIGTERM, SIGHUP), as a shell reports SIGINT


class StopRequests:
    """SIGINT, SIGTERM and SIGHUP, counted instead of raised where they happen to land.

    The first stops the rig in order (the analysis may finish its report, the recorder
    its bag); a second stops it in a hurry; a third kills what is left. Every child is
    gone before the launcher exits, whatever the count.
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)

    def __init__(self, stream=sys.stderr):
        self.count = 0
        self._stream = stream
        self._previous = {sig: signal.signal(sig, self._handle) for sig in self.SIGNALS}

    def _handle(self, signum, _frame) -> None:
        self.count += 1
        name = signal.Signals(signum).name
        message = {1: f'stopping the rig ({name})', 2: f'{name} again: stopping in a hurry'}.get(
            self.count, f'{name} again: killing what is left')
        print(f'\n{message}', file=self._stream, flush=True)

    def urgency(self) -> int:
        """0 for an ordinary stop, 1 in a hurry, 2 or more: kill."""
        return max(0, self.count - 1)

    def __bool__(self) -> bool:
        return self.count > 0

    def restore(self) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)


class NodeRefused(LaunchError):
    """A node refused its configuration at start-up (its exit 2): the launch's own exit 2."""


class Progress:
    """A one-line progress bar on stderr, fed with sim time."""

    def __init__(self, total_s: float, stream=sys.stderr, at_most: bool = False):
        self.total_s = total_s
        self._of = 'at most ' if at_most else ''     # dwells that end when measured: the total is a bound
        self._stream = stream
        self._started = time.monotonic()
        self._last_draw = 0.0
        self._interactive = stream.isatty()

    def update(self, sim_s: float, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now - self._last_draw < (0.2 if self._interactive else 10.0):
            return
        self._last_draw = now
        fraction = min(1.0, sim_s / self.total_s) if self.total_s > 0 else 0.0
        elapsed = now - self._started
        eta = elapsed * (1 - fraction) / fraction if fraction > 0 else float('nan')
        bar = '#' * int(30 * fraction) + '-' * (30 - int(30 * fraction))
        line = (f'[{bar}] {100 * fraction:5.1f}%  sim {sim_s:7.1f} of {self._of}{self.total_s:.1f} s  '
                f'wall {elapsed:6.1f} s  eta {self._of}{eta:6.1f} s  '
                f'({sim_s / elapsed if elapsed else 0:.2f}x real time)')
        self._stream.write(('\r' if self._interactive else '') + line + ('' if self._interactive else '\n'))
        self._stream.flush()

    def close(self) -> None:
        if self._interactive:
            self._stream.write('\n')


class ClockWatch:
    """In-process reader of the newest /clock (best effort, depth 1), for the progress bar."""

    def __init__(self, namespace: str = ''):
        import rclpy
        from rclpy.node import Node
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock

        from skyhook_common.dds_profile import apply_rig_profile
        from skyhook_common.ros import DirectReader, ignore
        from skyhook_common.stamps import stamp_to_ns
        from skyhook_common.topics import CLOCK, in_namespace
        self._rclpy = rclpy
        self._stamp_to_ns = stamp_to_ns
        self._context = rclpy.Context()
        apply_rig_profile()      # the nodes' profile (they inherit the variable)
        rclpy.init(context=self._context)
        self.node = Node('_rig_launcher', context=self._context)
        self._sub = self.node.create_subscription(Clock, in_namespace(CLOCK, namespace), ignore,
                                                  QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
        self._reader = DirectReader(self.node, [self._sub])
        self._sim_ns = 0

    @property
    def sim_time_s(self) -> float:
        while (msg := self._reader.take(self._sub)) is not None:
            self._sim_ns = max(self._sim_ns, self._stamp_to_ns(msg.clock))
        return self._sim_ns * 1e-9

    def close(self):
        self.node.destroy_node()
        self._rclpy.shutdown(context=self._context)


def parse_args(argv):
    parser = argparse.ArgumentParser(
        prog='rig', description='Run the skyhook rig end to end: road, plant (and controller), with report.')
    parser.add_argument('--config', default=None,
                        help='ROS parameter file, or the name of a shipped preset: '
                             + '; '.join(f'{name}: {what}' for name, what in PRESETS.items()))
    parser.add_argument('--out', type=Path, default=Path('out/rig'), help='output folder (default: out/rig)')
    parser.add_argument('--mode', choices=('lockstep', 'realtime'), default=None, help='plant stepping mode')
    parser.add_argument('--delay-model', choices=MODEL_NAMES, default=None,
                        help='delay model (default from the config: paper); passive runs no controller')
    parser.add_argument('--tau-s', type=float, default=None, help='controller transport delay, s')
    parser.add_argument('--law', default=None, help='control law (default from the config: skyhook_on_off)')
    parser.add_argument('--compensation', choices=COMPENSATIONS, default=None,
                        help='the controller\'s delay compensation (predictor: with the force or coefficient delay '
                             'model; its plant model set from the plant\'s damper_mode and substeps)')
    parser.add_argument('--freqs-hz', type=float, nargs='+', default=None, help='stepped-sine frequencies, Hz')
    parser.add_argument('--dwell-s', type=float, default=None,
                        help='dwell per frequency, s; the longest where each dwell ends once the analysis has '
                             'measured it (stepped_sine.end_when_measured, on in the main job)')
    parser.add_argument('--timeout-s', type=float, default=3600.0, help='stop the rig after this wall time, s')
    parser.add_argument('--bag', type=Path, default=None,
                        help='record every rig topic into this rosbag2 bag (default: OUT/bag, replaced each run)')
    parser.add_argument('--no-record', action='store_true', help='do not record a bag')
    parser.add_argument('--observer-transport', choices=tuple(OBSERVER_TRANSPORT_ENV), default='default',
                        help='DDS transport of the recorder and the analysis: default (Fast DDS: shared memory '
                             'on this host) or udp (UDPv4 loopback; faster for the loop on the 2-core test '
                             'machine, see docs/benchmarks.md)')
    parser.add_argument('--live-view', type=_port, nargs='?', const=LIVE_VIEW_PORT, default=None, metavar='PORT',
                        help=f'serve the rig live to the Foxglove app on ws://127.0.0.1:PORT (default '
                             f'{LIVE_VIEW_PORT}): served by the recorder, or with --no-record by the live view '
                             'node beside the rig; the loop never waits for it')
    parser.add_argument('--controller-restarts', type=int, default=0, metavar='N',
                        help='restart a controller that dies during the run, up to N times (HIL: the plant '
                             'damps on its fail-safe meanwhile); default 0: a dead node ends the run')
    parser.add_argument('--rt-priority', type=_rt_priority, default=None, metavar='P|auto',
                        help='run the loop (road, plant, controller) under SCHED_FIFO priority P (1-99; the '
                             'recorder and analysis stay at normal priority); falls back with a warning where not '
                             f'permitted. auto: {AUTO_PRIORITY} where permitted, else normal scheduling without a '
                             'warning. Default: the config\'s rt_priority (0, normal scheduling)')
    parser.add_argument('--rt-cpus', default='', metavar='LIST',
                        help='pin the loop nodes to these CPUs, e.g. 1 or 0-1 (with --rt-priority)')
    parser.add_argument('--rt-threads', choices=RT_THREADS, default='loop',
                        help='with --rt-priority: loop: each loop node\'s loop thread; process: all its threads, '
                             'the middleware\'s included')
    parser.add_argument('--namespace', type=_namespace, default='', metavar='NS',
                        help='run the rig in node namespace NS (e.g. /rig1): its topics under NS, /clock remapped '
                             'to NS/clock, so several rigs share a domain (docs/nodes/README.md)')
    parser.add_argument('-p', '--param', action='append', default=[], metavar='NODE:NAME=VALUE',
                        help='override one parameter, e.g. -p plant:passive_zeta=0.3 (repeatable)')
    _add_link_arguments(parser)
    return parser.parse_args(argv)


def _add_link_arguments(parser) -> None:
    """--controller-netns and the link's options (docs/hil.md)."""
    link = parser.add_argument_group('controller on another host (docs/hil.md; root or CAP_NET_ADMIN)')
    link.add_argument('--controller-netns', action='store_true',
                      help='run the controller in network namespace "ecu", the rest of the rig in "rig", joined '
                           'by a veth link on a private /30; removed again at the end')
    link.add_argument('--link-delay-ms', type=float, default=0.0, help='netem delay on each direction, ms')
    link.add_argument('--link-jitter-ms', type=float, default=0.0, help='netem delay spread, ms')
    link.add_argument('--link-distribution', default='normal', choices=network_link.DISTRIBUTIONS,
                      help='distribution of the delay spread (default normal)')
    link.add_argument('--link-loss-pct', type=float, default=0.0, help='netem random loss, %% of packets')
    link.add_argument('--link-reorder-pct', type=float, default=0.0, help='netem reordering, %% of packets')
    link.add_argument('--link-rate-mbit', type=float, default=0.0, help='rate limit, Mbit/s (tbf; 0 = none)')
    link.add_argument('--link-partition', type=float, nargs=2, default=None, metavar=('AT_S', 'FOR_S'),
                      help='take the link down at sim time AT_S for FOR_S wall seconds')


def _link_options(args) -> network_link.LinkOptions | None:
    """The link of --controller-netns (None without it); its options refused without it."""
    at_s, for_s = args.link_partition or (None, 0.0)
    options = network_link.LinkOptions(
        delay_ms=args.link_delay_ms, jitter_ms=args.link_jitter_ms, distribution=args.link_distribution,
        loss_pct=args.link_loss_pct, reorder_pct=args.link_reorder_pct, rate_mbit=args.link_rate_mbit,
        partition_at_s=at_s, partition_for_s=for_s)
    if not args.controller_netns:
        if options != network_link.LinkOptions(distribution=args.link_distribution):
            raise LaunchError('the --link-* options need --controller-netns')
        return None
    if not network_link.has_net_admin():
        raise network_link.LinkUnavailable(f'--controller-netns {network_link.NO_PRIVILEGE}')
    options.check()
    return options


def _port(text: str) -> int:
    try:
        port = int(text)
    except ValueError:
        port = -1
    if not 0 <= port <= 65535:
        raise argparse.ArgumentTypeError(f'must be a TCP port 0-65535 (0: a free one), got {text!r}')
    return port


def _namespace(text: str) -> str:
    namespace = normalize_namespace(text)
    if namespace and not all(part.isidentifier() and part.isascii() for part in namespace[1:].split('/')):
        raise argparse.ArgumentTypeError(f'must be a ROS namespace such as /rig1, got {text!r}')
    return namespace


def _rt_priority(text: str):
    if text == 'auto':
        return text
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number 0-99 or 'auto', got {text!r}") from None


def _parse_override(text: str):
    try:
        node, rest = text.split(':', 1)
        name, value = rest.split('=', 1)
    except ValueError:
        raise LaunchError(f"override '{text}' is not NODE:NAME=VALUE") from None
    return node, name, yaml.safe_load(value) if value else ''    # NAME= is the empty string, as with ros2 run's -p


def main(argv=None) -> int:
    stops = StopRequests()
    try:
        args = parse_args(sys.argv[1:] if argv is None else argv)
        os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
        if 'ROS_DOMAIN_ID' not in os.environ:     # a domain of its own, held for the run
            domain_id, _lock = claim_domain_id(LAUNCHER_DOMAIN_IDS)
            os.environ['ROS_DOMAIN_ID'] = str(domain_id)
        return run(args, stops)
    except (LaunchError, NodeProcessError, network_link.LinkError) as err:
        print(f'error: {err}', file=sys.stderr)
        return 2
    finally:
        stops.restore()


def run(args, stops: StopRequests) -> int:
    config = config_path(args.config) if args.config else default_config_path()
    if args.controller_restarts < 0:
        raise LaunchError(f'--controller-restarts must be >= 0, got {args.controller_restarts}')
    overrides: dict = {}
    if args.mode:
        overrides.setdefault('plant', {})['mode'] = args.mode
    if args.delay_model:
        for node, values in delay_model_overrides(args.delay_model).items():
            overrides.setdefault(node, {}).update(values)
    if args.tau_s is not None:
        overrides.setdefault('controller', {})['tau_s'] = args.tau_s
    if args.law:
        overrides.setdefault('controller', {})['law'] = args.law
    if args.compensation:
        overrides.setdefault('controller', {})['compensation'] = args.compensation
    if args.freqs_hz:
        overrides.setdefault('road', {}).update({'profile': 'stepped_sine', 'stepped_sine.freqs_hz': args.freqs_hz})
    if args.dwell_s:
        overrides.setdefault('road', {})['stepped_sine.dwell_s'] = [args.dwell_s]
    if args.rt_priority == 'auto':
        args.rt_priority = AUTO_PRIORITY if fifo_permitted(AUTO_PRIORITY) else 0
        scheduling = f'SCHED_FIFO {args.rt_priority}' if args.rt_priority else 'normal scheduling (FIFO not permitted)'
        print(f'skyhook rig: the loop at {scheduling} (--rt-priority auto)', file=sys.stderr)
    if args.rt_priority is not None or args.rt_cpus:
        for node, values in realtime_overrides(args.rt_priority or 0, args.rt_cpus, args.rt_threads).items():
            overrides.setdefault(node, {}).update(values)
    for text in args.param:
        node, name, value = _parse_override(text)
        overrides.setdefault(node, {})[name] = value
    record = not args.no_record
    link_options = _link_options(args)
    plan = plan_rig(load_parameters(config), overrides, record=record)
    params, specs, duration_s, with_controller = plan.params, plan.nodes, plan.duration_s, plan.with_controller
    live_view_params = live_view_parameters(params, args.live_view) if args.live_view is not None else None

    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    if record:
        bag = args.bag or out / 'bag'
        if args.bag is None and bag.exists():
            shutil.rmtree(bag)
        ready_file = out / 'logs' / 'recorder.ready'
        ready_file.parent.mkdir(parents=True, exist_ok=True)
        ready_file.unlink(missing_ok=True)
        params['recorder'].update({'output': str(bag), 'use_sim_time': True, 'ready_file': str(ready_file)})
        if with_controller:
            params['recorder']['ready_topics'] = ['/damper/command']
        if live_view_params is not None:     # the recorder takes every message anyway: no extra reader
            params['recorder'].update(recorder_live_view(live_view_params))
    summary_file = params[PLANT.name].setdefault('summary_file', str((out / 'logs' / 'plant-summary.json').resolve()))
    plant_summary = Path(summary_file) if summary_file else None      # '': the user asked for none
    if plant_summary is not None:
        plant_summary.unlink(missing_ok=True)     # this run's, not an earlier one's
    params['analysis'].setdefault('report_dir', str(out.resolve()))
    params['analysis'].setdefault('use_sim_time', True)
    if link_options is not None:
        params['analysis']['link'] = json.dumps(link_options.describe(), sort_keys=True)
    run_params = plan.write(out / 'params.yaml', args.namespace)
    remappings = namespace_remappings(args.namespace)
    link = _open_link(link_options, out) if link_options is not None else None
    for note in plan.notes:
        print(f'note: {note}', file=sys.stderr)
    if live_view_params is not None:
        print(f'live view: {_live_view_note(args.live_view, record)}', file=sys.stderr)
    measured = ' at most, its dwells ending when measured' if ends_when_measured(params[ROAD.name]) else ''
    print(f'skyhook rig: {config} -> {out}  (ROS_DOMAIN_ID {os.environ["ROS_DOMAIN_ID"]}, '
          f'{"namespace " + args.namespace + ", " if args.namespace else ""}'
          f'{duration_s:.1f} s of road{measured})', file=sys.stderr)
    launched_at = time.time()
    try:
        clock = ClockWatch(args.namespace)
    except BaseException:
        _close_link(link, None)
        raise
    partition = (network_link.Partition(link, link_options.partition_at_s, link_options.partition_for_s,
                                        log=lambda text: print(f'\n{text}', file=sys.stderr))
                 if link is not None and link_options.partition_at_s is not None else None)
    processes = []
    failed = []
    recorder_lost = False
    refused = None
    live_view = None
    live_view_lost = False
    try:
        if live_view_params is not None and not record:
            live_view = _start_live_view(live_view_params, out, OBSERVER_TRANSPORT_ENV[args.observer_transport],
                                         remappings)
        for spec in specs:
            if spec is ROAD and record:
                _wait_for_file(ready_file, processes, stops)
            if stops:
                break
            env = OBSERVER_TRANSPORT_ENV[args.observer_transport] if spec in OBSERVERS else {}
            prefix = ()
            if link is not None and spec is CONTROLLER:
                env, prefix = {**env, **ECU_ENV}, link.exec_prefix(network_link.ECU_ROLE)
            processes.append(NodeProcess(spec.package, spec.executable, out / 'logs' / f'{spec.name}.log',
                                         params_files=[run_params], node_name=spec.name, remappings=remappings,
                                         env={**os.environ, **env} if env else None, prefix=prefix))
        progress = Progress(duration_s, at_most=ends_when_measured(params[ROAD.name]))
        deadline = time.monotonic() + args.timeout_s
        plant = processes[specs.index(PLANT)] if not stops else None
        analysis = processes[specs.index(ANALYSIS)] if not stops else None
        restarts_left = args.controller_restarts
        while not stops and plant.returncode is None:
            if time.monotonic() > deadline:
                raise LaunchError(f'rig still running after --timeout-s {args.timeout_s} s')
            if restarts_left and CONTROLLER in specs:
                restarts_left -= _respawn_controller(processes, specs, out, run_params, restarts_left, link,
                                                     remappings)
            recorder_lost = _check_processes(processes, recorder_lost)
            live_view_lost = _check_live_view(live_view, live_view_lost)
            if partition is not None:
                partition.poll(clock.sim_time_s)
            progress.update(clock.sim_time_s)
            time.sleep(0.1)
        if not stops:
            progress.update(max(clock.sim_time_s, _summary_sim_time_s(plant_summary)), force=True)
            progress.close()
            _check_processes([plant], recorder_lost)     # raises if it failed (exit 4: its run is complete)
            # The analysis node finishes by itself once the plant has gone: last dwell, report.
            print('analysis: measuring the last dwell and writing the report', file=sys.stderr)
            report_deadline = time.monotonic() + REPORT_TIMEOUT_S
            while not stops and analysis.returncode is None and time.monotonic() < report_deadline:
                recorder_lost = _check_processes(processes, recorder_lost)
                time.sleep(0.1)
    except NodeRefused as err:
        refused = err
        print(f'\nerror: {err}', file=sys.stderr)
    except LaunchError as err:
        print(f'\nerror: {err}', file=sys.stderr)
    finally:
        for proc in reversed(processes):
            code = proc.stop(grace_s=REPORT_TIMEOUT_S if proc.name == ANALYSIS.name else 5.0, urgency=stops.urgency)
            if code != 0 and not (stops and code in (-signal.SIGKILL, -signal.SIGINT)):
                failed.append((proc.name, code, proc.log_path))
        if live_view is not None:     # the last: it shows the analysis' last results too
            processes.append(live_view)
            code = live_view.stop(grace_s=5.0, urgency=stops.urgency)
            if code != 0 and not (stops and code in (-signal.SIGKILL, -signal.SIGINT)):
                failed.append((live_view.name, code, live_view.log_path))
        clock.close()
        _close_link(link, partition, out)
        if record:
            _finish_bag(Path(params['recorder']['output']), processes, started=refused is None and not stops)
    print('\nnode                           exit  log', file=sys.stderr)
    for proc in processes:
        print(f'{proc.name:30s} {proc.returncode:4d}  {proc.log_path}', file=sys.stderr)
    for name, code, log_path in failed:
        if code == EXIT_SECOND_PUBLISHER:
            print(f'error: {name}: {_second_publisher_reason(log_path)} (exit {code}; see {log_path})', file=sys.stderr)
    if refused is not None:
        return 2
    report = out / 'report.md'
    written = report.exists() and report.stat().st_mtime >= launched_at   # this run's, not a previous one's
    if written:
        print_summary(out / 'analysis.json')     # also of a run that ended early: its warnings say so
        print(f'\nreport: {report}', file=sys.stderr)
        if record and (Path(params['recorder']['output']) / 'metadata.yaml').exists():
            print(f'bag: {params["recorder"]["output"]}', file=sys.stderr)
    if failed or stops:
        return 1 if failed else EXIT_STOPPED
    if not written:
        print(f'error: the analysis node wrote no report; see {analysis.log_path}', file=sys.stderr)
        return 1
    return 0


def _live_view_note(port: int, record: bool) -> str:
    """Which process serves the live view, and where (the launcher's log)."""
    where = f'ws://127.0.0.1:{port}' if port else 'a free port of 127.0.0.1'
    if record:
        return f'served by the recorder on {where} (logs/{RECORDER.name}.log)'
    return f'served by {LIVE_VIEW.executable} beside the rig on {where} (logs/{LIVE_VIEW.name}.log)'


def _start_live_view(values: dict, out: Path, env: dict, remappings: dict) -> NodeProcess:
    """The live view node; it joins the rig once the run has started, so it may start first."""
    return NodeProcess(LIVE_VIEW.package, LIVE_VIEW.executable, out / 'logs' / f'{LIVE_VIEW.name}.log', values,
                       node_name=LIVE_VIEW.name, remappings=remappings, env={**os.environ, **env} if env else None)


def _check_live_view(proc, lost: bool) -> bool:
    """A live view that refused its configuration (its port taken) stops the launch; one that failed
    otherwise is reported once, and the rig goes on without it (the launcher exits 1 at the end).

    Raises:
        NodeRefused: it exited with 2.
    """
    if proc is None or proc.returncode in (None, 0):
        return lost
    if proc.returncode == 2:
        _check_processes([proc], False)
    if not lost:
        print(f'\nwarning: the live view exited with code {proc.returncode} (see {proc.log_path}); the rig goes '
              'on without it', file=sys.stderr)
    return True


def _respawn_controller(processes, specs, out: Path, run_params: Path, restarts_left: int, link=None,
                        remappings: dict | None = None) -> int:
    """Start the controller again if it died (--controller-restarts); 1 if it was restarted."""
    index = specs.index(CONTROLLER)
    dead = processes[index]
    if dead.returncode is None:
        return 0
    number = len(list((out / 'logs').glob('controller*.log'))) + 1
    print(f'\nwarning: the controller exited with code {dead.returncode} (see {dead.log_path}); restarting it '
          f'({restarts_left - 1} restart(s) left), the plant on its fail-safe damper meanwhile', file=sys.stderr)
    processes[index] = NodeProcess(CONTROLLER.package, CONTROLLER.executable, out / 'logs' / f'controller-{number}.log',
                                   params_files=[run_params], node_name=CONTROLLER.name, remappings=remappings,
                                   **({'env': {**os.environ, **ECU_ENV}, 'prefix': link.exec_prefix('ecu')}
                                      if link is not None else {}))
    return 1


# The controller's process in "ecu" speaks UDP only: Fast DDS would otherwise use shared
# memory with the rig's processes on this same machine, and nothing would cross the link.
ECU_ENV = {'FASTDDS_BUILTIN_TRANSPORTS': 'UDPv4'}


def _open_link(options: network_link.LinkOptions, out: Path) -> network_link.NetworkLink:
    """Create the namespaces and the link, move the launcher (and so the rig's nodes) into
    "rig", and let DDS discover across the link there (SUBNET: the namespaces hold only
    `lo` and the link)."""
    link = network_link.NetworkLink(options)
    link.create()
    try:
        link.host_namespace_fd = os.open('/proc/self/ns/net', os.O_RDONLY)
        network_link.enter_namespace(link.rig)
    except BaseException:
        link.remove()
        raise
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'SUBNET'
    print(f'link: controller in {link.ecu} ({network_link.ECU_ADDRESS}), rig in {link.rig} '
          f'({network_link.RIG_ADDRESS}); qdisc: {" ".join(options.qdisc_args()) or "none"}', file=sys.stderr)
    (out / 'link.json').write_text(json.dumps({**options.describe(), 'rig_namespace': link.rig,
                                               'ecu_namespace': link.ecu}, indent=2), encoding='utf-8')
    return link


def _close_link(link, partition, out: Path | None = None) -> None:
    """Back to the host's namespace, the link's record written, the namespaces removed."""
    if link is None:
        return
    record = {'counters': link.counters(), 'partition': partition.record() if partition is not None else None}
    network_link.leave_namespace(link.host_namespace_fd)
    link.remove()
    if out is not None:
        document = json.loads((out / 'link.json').read_text(encoding='utf-8'))
        (out / 'link.json').write_text(json.dumps({**document, **record}, indent=2), encoding='utf-8')
        print(f'link: removed {link.rig} and {link.ecu}; {record["counters"]}', file=sys.stderr)


def _check_processes(processes, recorder_lost: bool) -> bool:
    """Raise if a node other than the recorder failed; warn once if the recorder did.

    A node that exited with EXIT_SECOND_PUBLISHER has finished its run (it saw a second
    publisher on a rig topic and said so): the run goes on, and it fails the launch at the end.

    Raises:
        NodeRefused: a node refused its configuration (exit 2); its own line is the message.
        LaunchError: a node failed otherwise.
    """
    for proc in processes:
        if proc.returncode in (None, 0, EXIT_SECOND_PUBLISHER):   # 4: its run is over; named at the end
            continue
        if proc.returncode == 2:
            reason = next((line for line in reversed(proc.log_text().splitlines()) if line.startswith('error: ')),
                          'error: refused its configuration')
            raise NodeRefused(f'{proc.name}: {reason[len("error: "):]} (log: {proc.log_path})')
        if proc.name != f'{RECORDER.package}/{RECORDER.executable}':
            raise LaunchError(f'{proc.name} exited with code {proc.returncode}; see {proc.log_path}')
        if not recorder_lost:
            print(f'\nwarning: the recorder exited with code {proc.returncode} (see {proc.log_path}); '
                  'the rig goes on without recording', file=sys.stderr)
        recorder_lost = True
    return recorder_lost


def _summary_sim_time_s(summary: Path | None) -> float:
    """The sim time the plant ran to, from its summary file (0 without one): the progress bar's
    last line, which the best-effort /clock reader may not have seen."""
    if summary is None:
        return 0.0
    try:
        return float(json.loads(summary.read_text(encoding='utf-8'))['sim_time_s'])
    except (OSError, ValueError, KeyError, TypeError):
        return 0.0


def _second_publisher_reason(log_path: Path) -> str:
    """What a node that exited with EXIT_SECOND_PUBLISHER said: 'second publisher on <topics>'."""
    try:
        text = Path(log_path).read_text(encoding='utf-8', errors='replace')
    except OSError:
        text = ''
    topics = list(dict.fromkeys(re.findall(r'second publisher on ([^\s:,]+): ', text)))   # its error lines
    return f'second publisher on {", ".join(topics)}' if topics else 'a second publisher on a rig topic'


def print_summary(analysis_json: Path, stream=sys.stderr) -> None:
    """The per-dwell table of the analysis node's results, on the terminal.

    Besides the measures: live against averaging split into transport (live vs replica),
    sampling (replica vs DDE) and method (DDE vs averaging), on the first harmonic, and
    the response's class.
    """
    document = json.loads(analysis_json.read_text(encoding='utf-8'))

    def pct(value):
        return f'{100 * value:+7.2f}%' if isinstance(value, (int, float)) and math.isfinite(value) else f'{"n/a":>8}'

    print(f'\n{document["label"]}', file=stream)
    print(f'{"f (Hz)":>9} {"peak":>9} {"1st harm":>9} {"replica":>9} {"DDE":>9} {"averaging":>9} {"vs avg":>8} '
          f'{"transp.":>8} {"sampling":>8} {"method":>8} {"steady":>6}  response', file=stream)
    for r in document['dwells']:
        print(f'{r["freq_hz"]:9.4f} {r["peak_ratio"]:9.5f} {r["harmonic_ratio"]:9.5f} '
              f'{r["replica_harmonic_ratio"]:9.5f} {r["offline_harmonic_ratio"]:9.5f} {r["averaging_ratio"]:9.5f} '
              f'{pct(r["harmonic_vs_averaging"])} {pct(r.get("gap_transport_h1"))} {pct(r.get("gap_sampling_h1"))} '
              f'{pct(r.get("gap_method_h1"))} {"cut" if r.get("cut_short") else "yes" if r["steady"] else "no":>6}  '
              f'{r.get("response_class") or "n/a"}', file=stream)
    for warning in document.get('warnings', []):
        print(f'warning: {warning}', file=stream)
    ride = document['ride']
    print(f'ride: Wk-weighted rms body acceleration {ride["weighted_body_accel_rms_mps2"]:.4g} m/s2, rms stroke '
          f'{1e3 * ride["stroke_rms_m"]:.4g} mm, rms dynamic tyre load '
          f'{100 * ride["dynamic_tyre_load_rms_ratio"]:.3g} % '
          f'of static; realized delay {document["delay"]["realized_s"]} s', file=stream)


def _wait_for_file(path: Path, processes, stops) -> None:
    """Wait for the recorder's ready file (or a stop request); fail if a started node died meanwhile."""
    deadline = time.monotonic() + READY_TIMEOUT_S
    while not path.exists() and not stops:
        for proc in processes:
            if proc.returncode not in (None, 0):
                _check_processes([proc], False)
                raise LaunchError(f'{proc.name} exited with code {proc.returncode}; see {proc.log_path}')
        if time.monotonic() > deadline:
            raise LaunchError(f'the recorder did not get ready within {READY_TIMEOUT_S:g} s ({path})')
        time.sleep(0.05)


def _finish_bag(bag: Path, processes, started: bool) -> None:
    """After the rig has stopped: a bag the recorder could not finish is rebuilt on the spot;
    a run that never started (a node refused its configuration) leaves no bag behind."""
    from skyhook_recording import BagError, rebuild_bag
    if not bag.exists():
        return
    if not started and (not any(bag.glob('*.mcap')) or _no_states(bag)):
        shutil.rmtree(bag)
        print(f'bag: none (the run never started; removed {bag})', file=sys.stderr)
        return
    if not (bag / 'metadata.yaml').exists() and any(bag.glob('*.mcap')):
        try:
            result = rebuild_bag(bag)
        except BagError as err:
            print(f'warning: the recorder left {bag} unfinished and it cannot be rebuilt: {err}', file=sys.stderr)
            return
        print(f'bag: the recorder left it unfinished; rebuilt: {result.message}', file=sys.stderr)


def _no_states(bag: Path) -> bool:
    """The bag holds no plant state: the nodes' start-up chatter (diagnostics, parameter
    events), but no step of a run."""
    from skyhook_recording import BagError, BagReader
    try:
        with BagReader(bag) as reader:
            states = reader.topics.get(PLANT_STATE_TOPIC)
            return states is None or states.message_count == 0
    except BagError:
        return False


if __name__ == '__main__':
    raise SystemExit(main())
