"""What every rig node shares: start-up, parameter objects from ROS parameters, stop
signals, diagnostics. (rclpy side; the rules themselves live in the plain modules.)
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import ParameterEvent, SetParametersResult
from rclpy.duration import Duration
from rclpy.qos import qos_profile_parameter_events
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import TimeReference

from skyhook_common.dds_profile import apply_rig_profile
from skyhook_common.errors import EXIT_BAD_PARAMETER, EXIT_RUNTIME_FAILURE, ParameterError
from skyhook_common.parameter_names import check_given_parameters, own_parameter_names
from skyhook_common.realtime import RealtimeOutcome, RealtimeRequest, apply_realtime, rt_throttling
from skyhook_common.ros import given_parameters
from skyhook_common.stamps import set_stamp
from skyhook_common.topics import DIAGNOSTICS, OBSERVER_PROGRESS, relative

#: the command line rclpy was initialized with (init_ros), whose ROS arguments gave the parameters
_ros_argv: list[str] | None = None
#: longest wait for rclpy's and the middleware's teardown at a node's exit, s
TEARDOWN_TIMEOUT_S = 10.0


class StopFlag:
    """Set by SIGINT/SIGTERM; the nodes' loops wait with short timeouts and check it."""

    def __init__(self):
        self.requested = False
        self.signal_name = ''
        signal.signal(signal.SIGINT, self._handle)
        signal.signal(signal.SIGTERM, self._handle)

    def _handle(self, signum, _frame):
        self.requested = True
        self.signal_name = signal.Signals(signum).name

    def __bool__(self) -> bool:
        return self.requested


def init_ros(args=None) -> StopFlag:
    """rclpy.init with the nodes' own signal handling (loops check the returned flag) and the
    rig's Fast DDS profile (dds_profile) unless the user has one."""
    global _ros_argv
    _ros_argv = list(sys.argv if args is None else args)
    apply_rig_profile()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    return StopFlag()


def refuse_unknown_parameters(node) -> None:
    """Refuse a parameter the node was given but does not declare (call once all are declared).

    The rule is skyhook_common.parameter_names: a name given to this node by name must be
    declared by it; one from a wildcard section (`/**`) by some rig node.

    Raises:
        UnknownParameterError (a ParameterError: one line, exit 2): the first such name.
    """
    own = own_parameter_names(sys.argv if _ros_argv is None else _ros_argv, node.get_name(), node.get_namespace())
    check_given_parameters(given_parameters(node), set(node.list_parameters([], 0).names), own)


class ParameterAnnouncer:
    """Re-announces a node's parameters on /parameter_events (as changed, same values).

    A node announces each parameter once, as it declares it, at start-up: a reader whose
    match with the node's /parameter_events writer came later (DDS matches each pair on
    its own) missed that, and the node's parameter services take seconds to be
    discovered. The analysis node reads the rig's parameters either way; announcing them
    again once the run has started and at its end lets it have them after a run shorter
    than service discovery.
    """

    def __init__(self, node):
        self._node = node
        self.publisher = node.create_publisher(ParameterEvent, '/parameter_events', qos_profile_parameter_events)

    def announce(self) -> None:
        node = self._node
        event = ParameterEvent(node=node.get_fully_qualified_name(), stamp=node.get_clock().now().to_msg())
        event.changed_parameters = [parameter.to_parameter_msg()
                                    for _, parameter in sorted(node.get_parameters_by_prefix('').items())]
        self.publisher.publish(event)


class LiveParameters:
    """Run-time changes of a node's live parameters (`ros2 param set`), checked as at start-up.

    rclpy itself refuses a read-only parameter. For a live one, each value is checked by
    its spec (ParameterError's one line is the refusal's reason), then `apply({name:
    value})` gets every value of the request at once; it may refuse with ParameterError
    too, and must change nothing then. The node serves its parameter services in its own
    loop (ServiceResponder), so `apply` runs there, between two steps.
    """

    def __init__(self, node, specs, apply):
        self._specs = tuple(specs)
        self._apply = apply
        node.add_on_set_parameters_callback(self._on_set)

    def _on_set(self, parameters) -> SetParametersResult:
        values = {}
        try:
            for parameter in parameters:
                spec = next((s.get(parameter.name) for s in self._specs if s.get(parameter.name)), None)
                if spec is None or spec.read_only:     # declared ones are refused by rclpy; this is for the rest
                    raise ParameterError(parameter.name, parameter.value, 'cannot be set at run time')
                values[parameter.name] = spec.check(parameter.value)
            self._apply(values)
        except ParameterError as err:
            return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=True)


class ProgressReporter:
    """An observer's progress for the plant's back-pressure (/rig/observer_progress).

    `report(stamp_ns)` with the newest /plant/state the observer has taken: sent at most
    every `period_s`, and a report held back by that limit goes out at a later call even
    if nothing new came (a plant holding for this observer must learn it has caught up).
    """

    def __init__(self, node, period_s: float = 0.02):
        self._pub = node.create_publisher(TimeReference, relative(OBSERVER_PROGRESS), 10)
        self._msg = TimeReference(source=node.get_name())
        self._period_s = period_s
        self._sent_ns = None
        self._next_s = 0.0

    def report(self, stamp_ns: int | None) -> None:
        if stamp_ns is None or stamp_ns == self._sent_ns:
            return
        now = time.monotonic()
        if now < self._next_s:
            return
        set_stamp(self._msg.header.stamp, stamp_ns)
        self._msg.time_ref = self._msg.header.stamp
        self._pub.publish(self._msg)
        self._sent_ns, self._next_s = stamp_ns, now + self._period_s


class PeerWatch:
    """Tells a node that the peer it follows (the plant, its clock) has gone after a run.

    Gone means: data was seen, and then either none came for `silent_timeout_s` (a
    killed process stays discovered until its DDS lease expires), or none came for
    `gone_timeout_s` and the topic has no publisher left. A timeout of 0 disables its rule.
    """

    def __init__(self, gone_timeout_s: float, silent_timeout_s: float):
        self.gone_timeout_s = gone_timeout_s
        self.silent_timeout_s = silent_timeout_s
        self._last_seen_s = None

    def seen(self) -> None:
        self._last_seen_s = time.monotonic()

    def silent_for_s(self) -> float:
        return 0.0 if self._last_seen_s is None else time.monotonic() - self._last_seen_s

    def gone(self, publisher_count: int) -> bool:
        if self._last_seen_s is None:
            return False
        silent = self.silent_for_s()
        if self.silent_timeout_s and silent > self.silent_timeout_s:
            return True
        return bool(self.gone_timeout_s) and silent > self.gone_timeout_s and publisher_count == 0


def flush_publishers(publishers, timeout_s: float = 5.0, logger=None) -> list[str]:
    """Wait until reliable subscribers acknowledged everything published (before exit).

    Returns as soon as all is acknowledged, after timeout_s at most in all (one deadline
    for every publisher: a subscriber that died without leaving the graph, e.g. a killed
    recorder, never acknowledges, and must not cost timeout_s per publisher). Readers
    acknowledge at a writer's heartbeat (every 0.1 s with the rig's profile, dds_profile);
    the timeout is longer than Fast DDS's stock 3 s period too, so a sample the transport
    dropped near the end is still repaired; the publishers' repairs run in parallel.

    Returns the topics whose readers did not acknowledge everything in time; with a
    logger, says so in one warning (a reader may then miss the last messages).
    """
    deadline_s = time.monotonic() + timeout_s
    unacknowledged = [publisher.topic_name for publisher in publishers
                      if not publisher.wait_for_all_acked(Duration(seconds=max(0.0, deadline_s - time.monotonic())))]
    if unacknowledged and logger is not None:
        logger.warning(f'exit: readers of {", ".join(unacknowledged)} did not acknowledge everything within '
                       f'{timeout_s:g} s; they may miss the last messages')
    return unacknowledged


def enter_realtime(node, request: RealtimeRequest) -> RealtimeOutcome:
    """Give the calling (loop) thread the scheduling `request` asks for, and log what it got.

    Called from the loop thread once the node is built. What was not permitted is one
    warning line (what is missing, how to grant it); the run goes on at normal priority.
    """
    outcome = apply_realtime(request)
    if outcome.warning:
        node.get_logger().warning(outcome.warning)
    elif request.requested:
        node.get_logger().info(f'loop runs with {outcome.describe()} (kernel RT throttling: {rt_throttling()})')
    return outcome


def run_node(node_factory, args=None, startup_errors=(), runtime_errors=(),
             runtime_exit: int = EXIT_RUNTIME_FAILURE) -> int:
    """Create the node, run its loop and shut down; exit codes: 0 ok, 2 bad parameter, 3 failure.

    A ParameterError (or one of `startup_errors`) from the constructor becomes one line
    naming the problem, exit 2; one of `runtime_errors` from the loop becomes one line and
    `runtime_exit`. Anything else is a bug and keeps its traceback.
    """
    stop = init_ros(args)
    node = None
    status = EXIT_RUNTIME_FAILURE      # what a hung teardown exits with unless the run said otherwise
    try:
        try:
            node = node_factory(stop)
        except (ParameterError, *startup_errors) as err:
            print(f'error: {err}', file=sys.stderr, flush=True)
            status = EXIT_BAD_PARAMETER
            return status
        try:
            status = int(node.run() or 0)
        except runtime_errors as err:
            print(f'error: {err}', file=sys.stderr, flush=True)
            status = runtime_exit
        # A stop signal that arrives during teardown must not turn a clean exit into death by signal.
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        return status
    finally:
        watchdog = threading.Timer(TEARDOWN_TIMEOUT_S, _teardown_hung, args=(status,))
        watchdog.daemon = True
        watchdog.start()
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
        watchdog.cancel()


def _teardown_hung(status: int) -> None:
    """The teardown (destroy_node, rclpy.shutdown) hangs, as seen rarely after a run: the run is
    over and its results are out, so exit with the run's code instead of hanging the rig
    that waits for this process."""
    print(f'warning: the middleware\'s teardown took more than {TEARDOWN_TIMEOUT_S:g} s; exiting without it',
          file=sys.stderr, flush=True)
    os._exit(status)


class DiagnosticsPublisher:
    """Publishes one DiagnosticStatus on /diagnostics at most every `interval_s` (wall)."""

    def __init__(self, node, status_name: str, interval_s: float = 1.0):
        self._pub = node.create_publisher(DiagnosticArray, relative(DIAGNOSTICS), 10)
        self._node = node
        self._name = status_name
        self._interval_s = interval_s
        self._next_s = 0.0

    @property
    def publisher(self):
        return self._pub

    def due(self) -> bool:
        return time.monotonic() >= self._next_s

    def publish(self, level: int, message: str, values, stamp=None) -> None:
        """Publish now: level is OK, WARN or ERROR (below), values (key, value) pairs.

        `stamp`: the node's sim time at publication (design.md's stamp table), a
        builtin_interfaces/Time or integer ns; None leaves it 0 (unset).
        """
        self._next_s = time.monotonic() + self._interval_s
        array = DiagnosticArray()
        if hasattr(stamp, 'nanosec'):
            array.header.stamp = stamp
        elif stamp is not None:
            set_stamp(array.header.stamp, int(stamp))
        array.status = [DiagnosticStatus(
            level=level, name=self._name, message=message,
            hardware_id=self._node.get_fully_qualified_name(),
            values=[KeyValue(key=str(k), value=str(v)) for k, v in values])]
        self._pub.publish(array)


OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR
