"""Analysis node: live transmissibility of the running (or replayed) rig against the averaging method.

A thin shell around live_analysis.LiveAnalyzer: it takes /road/profile, /plant/state,
/plant/signals and /damper/command as bytes (no message objects), hands the samples to
the analyzer, and publishes each measured dwell on /analysis/transmissibility with the
averaging prediction for the model the plant and controller actually run (read from
their ROS parameters, or from /analysis/rig_configuration when a bag is replayed),
ride metrics on /analysis/ride, its verdict on the dwell in progress on
/analysis/dwell_verdict (a road with end_when_measured ends its dwells by it) and its
status on /diagnostics. When the plant has gone (or on SIGINT/SIGTERM) it measures what
is left and writes the report.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import subprocess
import sys
import time
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState, TimeReference
from std_msgs.msg import String

from skyhook_analysis.live.analyzer import AnalysisSettings, DelayMeter, DwellResult, LiveAnalyzer
from skyhook_analysis.live.applied_delay import AppliedDelayMeter
from skyhook_analysis.numerics.compiled import PRECOMPILE_COMMAND
from skyhook_analysis.parameters import ANALYSIS as PARAMETERS
from skyhook_analysis.report.rig_configuration import (
    Predictions,
    RigConfiguration,
    dwell_comparison,
    theory_problem,
)
from skyhook_analysis.report.rig_report import ANALYSIS_STATUS, write_report
from skyhook_analysis.report.run_extent import RunExtent, run_extent
from skyhook_common import topics
from skyhook_common.messages import RejectCounter
from skyhook_common.node_support import (
    ERROR,
    OK,
    WARN,
    DiagnosticsPublisher,
    PeerWatch,
    ProgressReporter,
    flush_publishers,
    refuse_unknown_parameters,
    run_node,
)
from skyhook_common.ros import (
    DirectReader,
    PublisherCheck,
    ServiceResponder,
    decode_joint_state,
    drop_time_source_subscription,
    ignore,
    rig_qos,
    topic_wire,
)
from skyhook_common.sequence import OUT_OF_SEQUENCE, GridSequence
from skyhook_common.stamps import NS_PER_S
from skyhook_common.vehicle import QuarterCarParams

WATCHED_STATUS = ('skyhook_plant: plant', 'skyhook_controller: controller', 'skyhook_plant: road')
# What the analysis reads, as the rig publishes it: topic -> (joint names, array fields, values per field).
ROAD_PARAMETER_WAIT_S = 5.0   # the road's parameters are optional: wait this much longer for them, s
BATCH_PERIOD_S = 0.02      # the loop drains its subscriptions this often (fewer wake-ups than one per message)
PRECOMPILE_WAIT_S = 300.0   # longest the report waits for the background compile of the kernels, s
SIGNAL_DAMPER = topics.SIGNAL_NAMES.index('damper_force')
SIGNAL_BODY, SIGNAL_STROKE, SIGNAL_TYRE = (topics.SIGNAL_NAMES.index(n) for n in
                                           ('body_acceleration', 'suspension_stroke', 'tyre_dynamic_force'))

class AnalysisNode(Node):
    """Measures each dwell, compares it with the averaging prediction, publishes and reports."""

    def __init__(self, stop):
        super().__init__('analysis')
        drop_time_source_subscription(self)
        self._stop = stop
        p = PARAMETERS.declare(self)
        refuse_unknown_parameters(self)
        self.settings = AnalysisSettings(**{f.name: p[f.name] for f in dataclasses.fields(AnalysisSettings)})
        self._node_names = {'plant': p['plant_node'], 'controller': p['controller_node'], 'road': p['road_node']}
        self._source = p['configuration_source']
        self._parameter_timeout_s = p['parameter_timeout_s']
        self._report_dir = p['report_dir']
        self._link = p['link']
        self._offline_reference = p['offline_reference']
        self._control_rate_divisors = [d for d in p['control_rate_divisors'] if d > 1]
        self._ride_period_s = p['ride_period_s']
        self._watch = PeerWatch(p['plant_gone_timeout_s'], p['plant_silent_timeout_s'])
        self._progress = ProgressReporter(self)     # for the plant's back-pressure

        rel = topics.relative     # every rig topic relative to the node's namespace (docs/design.md)
        self._state_sub = self.create_subscription(JointState, rel(topics.PLANT_STATE), ignore, rig_qos(), raw=True)
        self._road_sub = self.create_subscription(JointState, rel(topics.ROAD_PROFILE), ignore, rig_qos(), raw=True)
        self._signals_sub = self.create_subscription(JointState, rel(topics.PLANT_SIGNALS), ignore, rig_qos(), raw=True)
        self._command_sub = self.create_subscription(JointState, rel(topics.DAMPER_COMMAND),
                                                     ignore, rig_qos(), raw=True)
        # Published latched (late joiners get it); read volatile, so a replay's publisher matches too.
        self._config_pub = self.create_publisher(String, rel(topics.RIG_CONFIGURATION), QoSProfile(
            depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self._config_sub = self.create_subscription(String, rel(topics.RIG_CONFIGURATION), ignore, rig_qos(10))
        # The other nodes' status: the report says when the run was not the configured loop
        # (the plant's fail-safe damper, rejected commands).
        self._diagnostics_sub = self.create_subscription(DiagnosticArray, rel(topics.DIAGNOSTICS), ignore, rig_qos(100))
        self.node_status: dict[str, dict] = {}
        self._dwell_pub = self.create_publisher(JointState, rel(topics.ANALYSIS_TRANSMISSIBILITY), rig_qos(1000))
        self._ride_pub = self.create_publisher(JointState, rel(topics.ANALYSIS_RIDE), rig_qos(1000))
        self._verdict_pub = self.create_publisher(TimeReference, rel(topics.DWELL_VERDICT), rig_qos(1000))
        self._verdict_sent = (None, None)     # (judged-to ns, measured-at ns) last published
        self.measured_at_ns: list[int] = []    # each dwell's verdict, in order: the road's dwell ends
        self._diagnostics = DiagnosticsPublisher(self, ANALYSIS_STATUS)
        # the names as resolved (namespace, remaps), for the log lines
        self._resolved_names = {topics.ROAD_PROFILE: self._road_sub.topic_name,
                                topics.PLANT_STATE: self._state_sub.topic_name,
                                topics.PLANT_SIGNALS: self._signals_sub.topic_name,
                                topics.DAMPER_COMMAND: self._command_sub.topic_name,
                                topics.RIG_CONFIGURATION: self._config_sub.topic_name,
                                topics.DIAGNOSTICS: self._diagnostics_sub.topic_name}
        self._service_responder = ServiceResponder(self)
        # a second publisher on a per-step topic: reported, exit 4 at the end
        self._publisher_check = PublisherCheck(self)
        self._publisher_check.watch(self._state_sub, self._road_sub, self._signals_sub, self._command_sub)
        self._reader = DirectReader(self, [self._state_sub, self._road_sub, self._signals_sub, self._command_sub,
                                           self._config_sub, self._diagnostics_sub], self._publisher_check)
        self._wires = {topic: topic_wire(topic) for topic in topics.JOINT_STATE_LAYOUTS}
        # Each stream on its grid (skyhook_common.sequence); the commands on the states' grid,
        # known from the second state: commands that come before it wait in _early_commands.
        self._sequences = {topic: GridSequence() for topic in self._wires if topic != topics.DAMPER_COMMAND}
        self._sequences[topics.DAMPER_COMMAND] = None
        self._early_commands = []
        self._received = dict.fromkeys(self._wires, 0)
        self._repeated = dict.fromkeys(self._wires, 0)
        self._rejects = RejectCounter()
        self._config: RigConfiguration | None = None
        self._predictions: Predictions | None = None
        self._config_note = ''
        self._analyzer: LiveAnalyzer | None = None
        self._pending = {name: [] for name in self._wires}   # samples held until the configuration is known
        self._delay = DelayMeter()
        self._applied = AppliedDelayMeter(self._delay.source_stamp)
        self._failsafe_events: list[tuple[float, bool]] = []   # (sim s, fail-safe active) as the plant said
        self._fetcher = None
        if self._source in ('auto', 'nodes'):
            from skyhook_analysis.rig_parameters import ParameterFetcher
            self._fetcher = ParameterFetcher(self, sorted(set(self._node_names.values())))
        self._started_s = time.monotonic()
        self._road_wait_until = None
        self._next_ride_s = self._ride_period_s
        self._results: list[tuple[DwellResult, object]] = []
        self._live_changes_seen: list[tuple[int, dict]] = []   # the controller's, as its diagnostics listed them
        self._changed_predictions: dict = {}    # live changes applied -> Predictions of that rig
        # Averaging solves take up to a second or two: a worker thread does them, in order,
        # so the loop keeps draining (a reader that stops acknowledging would make the
        # road's and the plant's exit flush give up, and lose what it had not taken).
        self._solver = ThreadPoolExecutor(max_workers=1, thread_name_prefix='averaging')
        self._solving: deque = deque()
        self._precompile = self._start_precompile() if self._report_dir and self._offline_reference else None
        self.get_logger().info(f'analysis ready: configuration from {self._source}, '
                               f'report {"to " + self._report_dir if self._report_dir else "off"}')

    def _start_precompile(self):
        """Compile the report's numba kernels now, at idle priority, while the run goes on.

        On a cold numba cache that takes about 40 s, which the report would otherwise
        add at the end; on a warm one it is a 2 s load. A process of its own, not a
        thread: a low-priority thread holding the GIL would stall the loop that drains.
        """
        try:
            process = subprocess.Popen([sys.executable, *PRECOMPILE_COMMAND], stdin=subprocess.DEVNULL,
                                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
        except OSError as err:
            self.get_logger().warning(f'DDE kernel not precompiled ({err}); the report compiles it')
            return None
        try:    # SCHED_IDLE: it runs only on a core nothing else wants (nice 19 slowed the plant)
            os.sched_setscheduler(process.pid, os.SCHED_IDLE, os.sched_param(0))
        except (AttributeError, OSError):
            try:
                os.setpriority(os.PRIO_PROCESS, process.pid, 19)
            except OSError:
                pass
        return process

    def _await_precompile(self) -> None:
        """Let a precompile still running finish (it is ahead of a compile of our own)."""
        if self._precompile is None or self._precompile.poll() is not None:
            return
        try:
            self._precompile.wait(timeout=PRECOMPILE_WAIT_S)
        except subprocess.TimeoutExpired:
            self._stop_precompile()

    def _stop_precompile(self) -> None:
        if self._precompile is not None and self._precompile.poll() is None:
            self._precompile.kill()
            self._precompile.wait()

    # -- configuration ------------------------------------------------------------------

    def _resolve_configuration(self) -> None:
        """Take the rig's parameters from the nodes (or the topic) once they are there."""
        if self._config is not None:
            return
        if self._fetcher is not None:
            self._fetcher.poll()
            plant = self._node_parameters('plant', topics.PLANT_STATE)
            if plant is not None:
                params = {'plant': plant}
                controller = self._node_parameters('controller', topics.DAMPER_COMMAND)
                road = self._node_parameters('road', topics.ROAD_PROFILE)
                passive = plant.get('damper_mode') == 'passive'
                timed_out = time.monotonic() - self._started_s > self._parameter_timeout_s
                if self._road_wait_until is None:
                    self._road_wait_until = time.monotonic() + ROAD_PARAMETER_WAIT_S
                road_done = road is not None or time.monotonic() > self._road_wait_until or timed_out
                if (controller is not None or passive or timed_out) and road_done:
                    if controller is not None and not passive:
                        params['controller'] = controller
                    if road is not None:
                        params['road'] = road
                    if self._link:
                        params['link'] = json.loads(self._link)
                    self._use_configuration(RigConfiguration(params, 'nodes'))
                    return
        if time.monotonic() - self._started_s > self._parameter_timeout_s:
            self._use_configuration(RigConfiguration({}, 'none'))

    def _node_parameters(self, role: str, data_topic: str) -> dict | None:
        """A node's parameters from its services, or else, once its data flows (its start-up,
        and so its declarations, are over), from what it announced on /parameter_events."""
        name = self._node_names[role]
        values = self._fetcher.result(name)
        if values is None and self._received[data_topic]:
            values = self._fetcher.announced(name) or None
        return values

    def _take_configuration_topic(self) -> None:
        while (msg := self._reader.take(self._config_sub)) is not None:
            if self._source == 'nodes' or (self._config is not None and self._config.source != 'topic'):
                continue
            try:
                config = RigConfiguration.from_json(msg.data, 'topic')
            except ValueError as err:
                self._reject(topics.RIG_CONFIGURATION, 'not_a_configuration', -1, str(err))
                continue
            if self._config is None:
                self._use_configuration(dataclasses.replace(config, live_changes=()))
            for change in config.live_changes[len(self._config.live_changes):]:   # a replayed run's live changes
                self._apply_live_change(change['node'], change['from_ns'], change['values'])

    def _use_configuration(self, config: RigConfiguration) -> None:
        problem = theory_problem(config)
        self._config = config
        self._applied.warmup_s = config.effective_tau_s
        if problem:
            self._config_note = problem
            self.get_logger().warning(f'no averaging predictions: {problem}')
        else:
            self._predictions = Predictions(config)
            self._config_note = self._predictions.note
            self.get_logger().info(f'analysing: {config.label()} (parameters from {config.source})')
        if config.source == 'nodes':
            self._config_pub.publish(String(data=config.to_json()))
        if self._fetcher is not None:
            self._fetcher.close()
            self._fetcher = None
        self._changed_predictions = {0: self._predictions} if self._predictions is not None else {}
        vehicle = config.vehicle if not problem else QuarterCarParams()   # the paper's car when unknown
        self._analyzer = LiveAnalyzer(self.settings, vehicle.static_tyre_load_n,
                                      config.period_s if config.known else 1e-3)
        for from_ns, values in self._live_changes_seen:    # made before the parameters were known
            self._apply_live_change('controller', from_ns, values)
        for topic, rows in self._pending.items():
            self._feed(topic, rows)
        self._pending = {name: [] for name in self._wires}

    # -- input --------------------------------------------------------------------------

    def _reject(self, topic: str, reason: str, stamp_ns: int, detail: str = '') -> None:
        if self._rejects.reject(topic, reason, time.monotonic()):
            resolved = self._resolved_names.get(topic, topic)
            self.get_logger().warning(f'rejected a {resolved} message ({reason}{": " + detail if detail else ""}, '
                                   f'stamp {stamp_ns} ns); {self._rejects.total} rejected so far')

    def _parse(self, topic: str, raw: bytes) -> list:
        """The messages (stamp_ns, values...) a received one admits on its stream's grid (counted).

        A message that comes again unchanged, same stamp and values (the plant re-sends its
        first state when no command answered it, and the controller answers it again), is
        counted as repeated and skipped, not rejected. Values, not bytes: the transport may
        pad a message with bytes that differ.
        """
        values, problem = decode_joint_state(self._wires[topic], raw)
        if problem is not None:
            self._reject(topic, problem, values[0])
            return []
        return self._admit(topic, values)

    def _admit(self, topic: str, values) -> list:
        sequence = self._sequences[topic]
        if sequence is None:                # a command before the states' grid is known
            period_ns = self._sequences[topics.PLANT_STATE].period_ns
            if period_ns is None:
                self._early_commands.append(values)
                return []
            sequence = self._sequences[topic] = GridSequence(period_ns)
            early, self._early_commands = self._early_commands, []
            return [row for held in early for row in self._admit(topic, held)] + self._admit(topic, values)
        offered = sequence.offer(values[0], values)
        if offered.repeated:
            self._repeated[topic] += 1
        for stamp_ns, _, reason in offered.rejected:
            self._reject(topic, reason, stamp_ns)
        self._received[topic] += len(offered.admitted)
        return [row for _, row in offered.admitted]

    def _drain(self) -> int:
        got = 0
        take = self._reader.take
        for topic, sub in ((topics.ROAD_PROFILE, self._road_sub), (topics.PLANT_STATE, self._state_sub),
                           (topics.PLANT_SIGNALS, self._signals_sub), (topics.DAMPER_COMMAND, self._command_sub)):
            rows = []
            while (raw := take(sub)) is not None:
                rows += self._parse(topic, raw)
            if rows:
                got += len(rows)
                if topic == topics.PLANT_STATE:
                    self._watch.seen()
                if self._analyzer is None:
                    self._pending[topic].extend(rows)
                else:
                    self._feed(topic, rows)
        self._take_configuration_topic()
        while (array := self._reader.take(self._diagnostics_sub)) is not None:
            for status in array.status:
                if status.name in WATCHED_STATUS:
                    self.node_status[status.name] = {kv.key: kv.value for kv in status.values}
                    if status.name == WATCHED_STATUS[0]:
                        self._note_failsafe(array.header.stamp, self.node_status[status.name])
                    if status.name == WATCHED_STATUS[1]:
                        self._take_live_changes(self.node_status[status.name].get('live_changes_json', '[]'))
        return got

    def _take_live_changes(self, text: str) -> None:
        """The controller's live parameter changes its diagnostics list, the new ones applied."""
        try:
            changes = json.loads(text)
            entries = [(int(c['from_ns']), dict(c['values'])) for c in changes]
        except (ValueError, TypeError, KeyError) as err:
            self._reject(topics.DIAGNOSTICS, 'bad_live_changes', -1, str(err))
            return
        for from_ns, values in entries[len(self._live_changes_seen):]:
            self._live_changes_seen.append((from_ns, values))
            if self._config is not None:
                self._apply_live_change('controller', from_ns, values)

    def _apply_live_change(self, node: str, from_ns: int, values: dict) -> None:
        """A live change of the loop: the dwell in progress ends there; what follows is the new rig."""
        if any(c['node'] == node and c['from_ns'] == from_ns for c in self._config.live_changes):
            return       # known already (a replay brings it on /diagnostics and in the configuration)
        self._config = self._config.with_live_change(node, from_ns, values)
        if self._analyzer is not None:
            self._analyzer.split_at(from_ns * 1e-9)
        self.get_logger().info(f'live change of the {node} from {from_ns * 1e-9:.6f} s ({values}): the dwell in '
                               'progress ends there')
        if self._config.source == 'nodes':
            self._config_pub.publish(String(data=self._config.to_json()))

    def _predictions_at(self, t_ns: float):
        """The averaging references of the rig as it ran at t_ns (after the live changes before it)."""
        if self._predictions is None:
            return None
        count = self._config.changes_before(t_ns)
        if count not in self._changed_predictions:
            self._changed_predictions[count] = Predictions(self._config.after_changes(count))
        return self._changed_predictions[count]

    def _note_failsafe(self, stamp, values: dict) -> None:
        """Record when the plant's fail-safe engaged and released (its diagnostics' stamp, sim s)."""
        active = values.get('fallback_active') == 'True'
        if (self._failsafe_events[-1][1] if self._failsafe_events else False) != active:
            self._failsafe_events.append((stamp.sec + stamp.nanosec * 1e-9, active))

    def _feed(self, topic: str, rows) -> None:
        if not rows:
            return
        a = np.array(rows, dtype=float)
        if topic == topics.ROAD_PROFILE:
            self._analyzer.add_road(np.column_stack([a[:, 0] * 1e-9, a[:, 1], a[:, 2]]))
        elif topic == topics.PLANT_STATE:
            self._analyzer.add_state(np.column_stack([a[:, 0] * 1e-9, a[:, 1:5]]))
            self._delay.add_states([r[0] for r in rows], [r[4] - r[3] for r in rows])
        elif topic == topics.PLANT_SIGNALS:
            self._analyzer.add_signals(np.column_stack([a[:, 0] * 1e-9, a[:, 1 + SIGNAL_BODY],
                                                        a[:, 1 + SIGNAL_STROKE], a[:, 1 + SIGNAL_TYRE]]))
            self._applied.add_signals([r[0] for r in rows], [r[1 + SIGNAL_DAMPER] for r in rows])
        else:
            for r in rows:
                self._delay.add_command(r[0], r[2])
                self._applied.add_command(r[0], r[1], r[2])

    # -- output -------------------------------------------------------------------------

    def _solve(self, dwells) -> None:
        """Queue the averaging prediction of each new dwell on the worker thread."""
        for dwell in dwells:
            predictions = self._predictions_at(dwell.start_s * 1e9)
            self._solving.append((dwell, self._solver.submit(predictions.at, dwell.freq_hz)
                                  if predictions is not None else None))

    def _publish_solved(self, wait: bool = False) -> None:
        """Publish the dwells whose prediction is ready (all of them with wait), in order."""
        ready = []
        while self._solving and (wait or self._solving[0][1] is None or self._solving[0][1].done()):
            dwell, future = self._solving.popleft()
            ready.append((dwell, future.result() if future is not None else None))
        self._publish_dwells(ready)

    def _publish_dwells(self, solved) -> None:
        for dwell, prediction in solved:
            self._results.append((dwell, prediction))
            values = dwell_comparison(dwell, prediction)
            self._dwell_pub.publish(_values_message(dwell.end_s, topics.TRANSMISSIBILITY_FIELDS, values))
            self.get_logger().info(
                f'{values["freq_hz"]:.4f} Hz: |x2|/b peak {values["peak_ratio"]:.5f}, first harmonic '
                f'{values["harmonic_ratio"]:.5f}, averaging {values["averaging_ratio"]:.5f} '
                f'({100 * values["harmonic_vs_averaging"]:+.2f} %), {"steady" if dwell.steady else "NOT steady"}')

    def _publish_verdict(self) -> None:
        """The verdict on the dwell in progress, whenever more of the run has been judged."""
        verdict = self._analyzer.verdict()
        if not math.isfinite(verdict.judged_to_s):
            return
        judged_ns, measured_ns = verdict.stamps_ns(self._config.period_s if self._config.known else 1e-3)
        last_judged, _ = self._verdict_sent
        if judged_ns < 0 or (last_judged is not None and judged_ns <= last_judged):
            return
        if measured_ns and (not self.measured_at_ns or self.measured_at_ns[-1] != measured_ns):
            self.measured_at_ns.append(measured_ns)
            self.get_logger().info(f'dwell at {self._analyzer.current_freq_hz:.4f} Hz measured ({verdict.reason}) '
                                   f'at {measured_ns * 1e-9:.3f} s')
        msg = TimeReference(source=verdict.reason)
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(judged_ns, NS_PER_S)
        msg.time_ref.sec, msg.time_ref.nanosec = divmod(measured_ns, NS_PER_S)
        self._verdict_pub.publish(msg)
        self._verdict_sent = (judged_ns, measured_ns)

    def _publish_ride(self, force: bool = False) -> None:
        if self._analyzer is None:
            return
        sim_s = max(self._sequences[topics.PLANT_SIGNALS].last_ns or 0, 0) * 1e-9
        if not force and sim_s < self._next_ride_s:
            return
        self._next_ride_s = sim_s + self._ride_period_s
        ride = self._analyzer.ride_summary()
        self._ride_pub.publish(_values_message(sim_s, topics.RIDE_FIELDS, dict(zip(ride.FIELDS, ride.as_tuple()))))

    def _status(self):
        a = self._analyzer
        values = [('configuration', self._config.label() if self._config else 'waiting for the nodes\' parameters'),
                  ('configuration_source', self._config.source if self._config else self._source),
                  ('dwells_measured', len(self._results)),
                  ('current_freq_hz', f'{a.current_freq_hz:.6f}' if a else 'nan'),
                  ('current_cycles', a.current_cycles if a else 0),
                  ('current_steady', a.current_steady if a else False),
                  ('segments_not_measured', a.rejected_dwells if a else 0),
                  ('realized_delay_s', f'{self._delay.realized_delay_s:.6f}'),
                  *self._applied_status(),
                  ('buffered_samples', a.buffered_samples if a else sum(map(len, self._pending.values())))]
        values += [('second_publishers', self._publisher_check.status_value)]
        values += [(f'received {t}', n) for t, n in self._received.items()]
        values += [(f'repeated {t}', n) for t, n in self._repeated.items() if n]
        return values + self._rejects.as_key_values()

    def _applied_status(self):
        realized = self._applied.summary()['realized']
        values = [(f'applied_delay_{p}_s', f'{realized[p]:.6f}') for p in ('p50', 'p99', 'max')]
        values += [('failsafe_events', '; '.join(f'{"on" if on else "off"} at {t:.3f} s'
                                                  for t, on in self._failsafe_events) or 'none')]
        return values

    def _publish_diagnostics(self) -> None:
        level, message = OK, 'analysing'
        if self._config is None:
            level, message = WARN, 'waiting for the rig\'s parameters'
        elif self._config_note:
            level, message = WARN, self._config_note
        if self._rejects.total:
            level, message = WARN, f'{self._rejects.total} input messages rejected'
        if (states := self._state_sub.get_publisher_count()) > 1:   # a restarted plant's old one may linger
            level, message = WARN, f'{states} publishers on {self._state_sub.topic_name}'
        if self._publisher_check.topics:
            level, message = ERROR, self._publisher_check.message
        self._diagnostics.publish(level, message, self._status(),
                                  stamp=self._sequences[topics.PLANT_STATE].last_ns)   # its newest state

    # -- the loop -----------------------------------------------------------------------

    def run(self) -> int:
        """Analyse until the plant has gone or a stop signal; then finish and report; exit 0 (4: a second
        publisher)."""
        end_reason = ''
        while not self._stop:
            self._service_responder.poll()
            got = self._drain()
            state_sequence = self._sequences[topics.PLANT_STATE]
            self._progress.report(state_sequence.last_ns if state_sequence is not None else None)
            self._resolve_configuration()
            if self._analyzer is not None:
                self._solve(self._analyzer.poll())
                self._publish_verdict()
                self._publish_solved()
                self._publish_ride()
            if self._diagnostics.due():
                self._publish_diagnostics()
            if not got and self._watch.gone(self._state_sub.get_publisher_count()):
                end_reason = f'no plant on {self._state_sub.topic_name} for {self._watch.silent_for_s():.1f} s'
                break
            if got:
                time.sleep(BATCH_PERIOD_S)
            else:
                self._reader.wait(0.05)
        self._drain()
        for topic, sequence in self._sequences.items():   # stamped where their stream never came
            for stamp_ns, _ in (sequence.drop_held() if sequence is not None else ()):
                self._reject(topic, OUT_OF_SEQUENCE, stamp_ns)
        if self._config is None:
            self._use_configuration(RigConfiguration({}, 'none'))
        self._solve(self._analyzer.finish())
        self._publish_solved(wait=True)
        self._publish_ride(force=True)
        self._publish_diagnostics()
        flush_publishers([self._dwell_pub, self._ride_pub, self._config_pub, self._verdict_pub],
                         logger=self.get_logger())
        status = self._publisher_check.exit_code(0)
        self.get_logger().info(f'analysis done ({end_reason or "stopped by " + self._stop.signal_name}): '
                               f'{len(self._results)} dwells measured{self._publisher_check.closing_note(status)}')
        if self._report_dir:
            self._await_precompile()
            config = dataclasses.replace(self._config, dwell_verdicts_ns=tuple(self.measured_at_ns))
            report = write_report(Path(self._report_dir), config, self._results,
                                  self._analyzer.ride_summary(), self._delay, self.settings,
                                  offline_reference=self._offline_reference,
                                  control_rate_divisors=self._control_rate_divisors,
                                  received=dict(self._received),
                                  repeated={t: n for t, n in self._repeated.items() if n}, rejected=self._rejects.total,
                                  node_status={**self.node_status, ANALYSIS_STATUS: {
                                      'second_publishers': self._publisher_check.status_value}},
                                  extent=self._run_extent(end_reason),
                                  applied=self._applied, failsafe_events=self._failsafe_events)
            self.get_logger().info(f'report: {report}')
        return status

    def _run_extent(self, end_reason: str) -> RunExtent:
        """The planned run against the states that came (a run cut short is reported as such)."""
        last_ns = self._sequences[topics.PLANT_STATE].last_ns
        reason = end_reason or f'stopped by {self._stop.signal_name}'
        return run_extent(self._config.parameters, (last_ns or 0) * 1e-9, f'analysis: {reason}',
                          tuple(self.measured_at_ns))

    def destroy_node(self):
        self._solver.shutdown(wait=False, cancel_futures=True)
        self._stop_precompile()
        if self._fetcher is not None:
            self._fetcher.close()
        return super().destroy_node()


def _values_message(t_s: float, names, values: dict) -> JointState:
    """A JointState carrying named values: name = the field names, position = the values."""
    msg = JointState(name=list(names), position=[math.nan if values[n] is None else float(values[n]) for n in names])
    t_ns = round(t_s * 1e9)
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t_ns, 1_000_000_000)
    return msg


def main(args=None) -> int:
    return run_node(AnalysisNode, args)


if __name__ == '__main__':
    sys.exit(main())
