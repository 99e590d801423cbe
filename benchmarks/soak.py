"""Soak run: the recorded closed-loop rig for a long sim time, then memory and loss checks.

Starts the paper's rig as processes (config/paper.yaml: controller with on-off skyhook,
the paper's delay model, tau = 0.01 s; recorder; plant in lockstep, force mode; road:
the paper's stepped sine, the sim time shared out over its 29 frequencies), samples
every node's resident memory (VmRSS from /proc/<pid>/status) while it runs and prints
progress. At the end it checks, and prints:

- memory: each node's RSS growth after the warm-up (largest sample after it minus the
  sample at its end) is within the bound (default 32 MiB: a leak of one small object
  per control step, about 60 bytes, grows by 200 MiB in an hour of sim time, while what
  may grow legitimately stays below it: the recorder's chunk indexes, one per 256 KiB
  chunk, about 8 MiB an hour, and the DDS histories, allocated as a lagging subscriber
  makes them fill, about 10 MiB per jump seen here);
- nothing lost: every topic's message count in the bag equals what its publisher sent
  (plant summary, the road's and the controller's final counts), and the recorder saw
  no sequence gap;
- the plant's step count (its summary file) against the bag: steps + 1 states and
  commands (the final state is published and answered too), stamped k h without a gap.

Writes OUT/rss.csv (the samples), OUT/logs/, OUT/plant_summary.json and the bag
(removed after the checks unless --keep-bag). Exit code 0 when every check passes,
1 when a check fails, 2 for bad options (or an --out that is not a soak's output), 3 when
the rig itself failed (a node exited with an error, or the run exceeded --timeout-s).

Usage (after scripts/setup.sh and source scripts/env.sh):
    python benchmarks/soak.py                          # 3600 s of sim time (45 min on the shared machine here)
    python benchmarks/soak.py --sim-s 120 --sample-s 2 --out out/soak-short
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import platform
import re
import shutil
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

import yaml  # noqa: E402
from ament_index_python.packages import get_package_share_directory  # noqa: E402

from skyhook_bringup.node_processes import SOAK_DOMAIN_IDS, NodeProcess, claim_domain_id, wait_all  # noqa: E402
from skyhook_bringup.rig_plan import reader_counts  # noqa: E402
from skyhook_common.topics import PLANT_STATE  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
PERIOD_NS = 1_000_000                 # control period h of config/paper.yaml
NODES = ('controller', 'recorder', 'plant', 'road')
RSS_BOUND_MIB = 32.0
EXIT_CHECK_FAILED = 1
EXIT_RIG_FAILED = 3


def paper_config() -> Path:
    """The installed config/paper.yaml (the main job's parameters)."""
    return Path(get_package_share_directory('skyhook_bringup')) / 'config' / 'paper.yaml'


@dataclass
class RigSetup:
    """What to run: sim time, road, delay, and how many extra /plant/state subscribers to expect.

    Attributes:
        sim_s: the plant's duration, s of sim time.
        freqs_hz: stepped-sine frequencies (None: the paper's 29, from config/paper.yaml);
            the dwell is sim_s shared equally, the road one second longer than the run
            (the plant ends at sim_s, the road once the plant's clock has gone).
        tau_s: the controller's delay (paper model: delay_applies_to relative_velocity,
            plant damper_mode force).
        extra_state_subscribers: subscribers of /plant/state besides the controller and
            the recorder (a test's probe) the plant waits for before step 0.
        recorder: extra recorder parameters (e.g. chunk_size_bytes).
        command_timeout_s: the plant's wait for a command before its fail-safe, s. Longer
            than Fast DDS's 3 s heartbeat period, within which a sample the transport
            dropped is repaired: with paper.yaml's 1 s the plant fell into its fail-safe
            six times in 40 min on the loaded machine (an answer over 1 s late), which
            changes the run; here the timeout only catches a controller that has gone.
    """

    sim_s: float
    freqs_hz: list[float] | None = None
    tau_s: float = 0.01
    extra_state_subscribers: int = 0
    recorder: dict = field(default_factory=dict)
    command_timeout_s: float = 10.0


class RecordedRig:
    """Controller, recorder, plant and road as processes, in the order that loses nothing.

    The controller answers whoever asks, so it starts first and the recorder is ready
    once it has matched the controller's commands; plant and road wait for their
    subscribers (the recorder among them). `finish()` waits for the plant's end, lets
    road and controller notice it and exit, and stops the recorder last, so the bag
    holds everything the others published.
    """

    def __init__(self, out: Path, setup: RigSetup, startup_timeout_s: float = 60.0):
        self.out = Path(out)
        self.setup = setup
        self.logs = self.out / 'logs'
        self.logs.mkdir(parents=True, exist_ok=True)
        self.bag = self.out / 'bag'
        self.summary_file = self.out / 'plant_summary.json'
        self.ready_file = self.logs / 'recorder.ready'
        files = [paper_config(), self._overrides()]
        self.nodes: dict[str, NodeProcess] = {}
        try:
            self.nodes['controller'] = NodeProcess('skyhook_controller', 'controller_node',
                                                   self.logs / 'controller.log', params_files=files,
                                                   node_name='controller')
            self.nodes['recorder'] = NodeProcess('skyhook_recording', 'recorder_node', self.logs / 'recorder.log', {
                'output': str(self.bag), 'use_sim_time': True, 'ready_file': str(self.ready_file),
                'ready_topics': ['/damper/command'], **setup.recorder})
            self._wait_ready(startup_timeout_s)
            self.nodes['plant'] = NodeProcess('skyhook_plant', 'plant_node', self.logs / 'plant.log',
                                              params_files=files, node_name='plant')
            self.nodes['road'] = NodeProcess('skyhook_plant', 'road_node', self.logs / 'road.log',
                                             params_files=files, node_name='road')
        except BaseException:
            self.stop()
            raise

    def _overrides(self) -> Path:
        """Node sections over paper.yaml's (a plain -p would only override its /** section)."""
        setup = self.setup
        freqs = setup.freqs_hz or yaml.safe_load(paper_config().read_text())['road']['ros__parameters'][
            'stepped_sine']['freqs_hz']
        dwell_s = [setup.sim_s / len(freqs)] * len(freqs)
        dwell_s[-1] += 1.0
        path = self.logs / 'overrides.yaml'
        readers = reader_counts(['controller', 'recorder', 'road', 'plant'],
                                extra_readers={PLANT_STATE: setup.extra_state_subscribers})
        path.write_text(yaml.safe_dump({
            'plant': {'ros__parameters': {
                'damper_mode': 'force', 'mode': 'lockstep', 'duration_s': float(setup.sim_s), 'clock_every_n': 1,
                'command_timeout_s': float(setup.command_timeout_s),
                **readers['plant'], 'summary_file': str(self.summary_file)}},
            # no analysis here: the dwells run their length
            'road': {'ros__parameters': {**readers['road'], 'use_sim_time': True, 'stepped_sine': {
                'freqs_hz': [float(f) for f in freqs], 'dwell_s': dwell_s, 'end_when_measured': False}}},
            'controller': {'ros__parameters': {
                'use_sim_time': True, 'tau_s': float(setup.tau_s), 'delay_applies_to': 'relative_velocity',
                **readers['controller']}}}))
        return path

    def _wait_ready(self, timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        while not self.ready_file.exists():
            failed = [n for n in self.nodes.values() if n.returncode is not None]
            if failed or time.monotonic() > deadline:
                raise RuntimeError('the recorder did not get ready:\n' + self.log_tails())
            time.sleep(0.05)

    @property
    def plant(self) -> NodeProcess:
        return self.nodes['plant']

    @property
    def recorder(self) -> NodeProcess:
        return self.nodes['recorder']

    def wait_plant(self, timeout_s: float) -> bool:
        """Wait for the plant to end (its duration); False on timeout."""
        return wait_all([self.plant], timeout_s)

    def finish(self, peers_timeout_s: float = 60.0) -> dict[str, int]:
        """After the plant's end: road and controller exit by themselves, then the recorder is stopped.

        Returns every node's exit code (a node still running after peers_timeout_s is stopped).
        """
        peers = [self.nodes[n] for n in ('road', 'controller') if n in self.nodes]
        wait_all(peers, peers_timeout_s)
        return self.stop()

    def stop(self) -> dict[str, int]:
        """Stop every node (SIGINT first), the recorder last; their exit codes."""
        codes = {name: node.stop() for name, node in self.nodes.items() if name != 'recorder'}
        if 'recorder' in self.nodes:
            codes['recorder'] = self.recorder.stop(grace_s=30.0)
        return codes

    def summary(self) -> dict:
        """The plant's JSON run summary (written at its exit)."""
        return json.loads(self.summary_file.read_text())

    def published(self) -> dict[str, int]:
        """What the publishers sent, from the plant's summary and the road's and controller's last log lines."""
        summary = self.summary()
        steps = summary['steps']
        road = re.search(r'road done: (\d+) samples published', self.nodes['road'].log_text())
        controller = re.search(r'controller done \(.*\): \d+ states, (\d+) commands',
                               self.nodes['controller'].log_text())
        return {'/clock': steps + 1, '/plant/state': steps + 1 + summary['state_resends'], '/plant/signals': steps,
                '/road/profile': int(road.group(1)) if road else -1,
                '/damper/command': int(controller.group(1)) if controller else -1}

    def log_tails(self, chars: int = 1500) -> str:
        """The end of every node's log, for a failure message."""
        return '\n'.join(f'--- {name}\n{node.log_text()[-chars:]}' for name, node in self.nodes.items())


def python_pid(pid: int) -> int:
    """The node's own Python process: `pid`, or its child if a wrapper re-executed Python."""
    children = Path(f'/proc/{pid}/task/{pid}/children')
    try:
        kids = children.read_text().split()
    except OSError:
        return pid
    return int(kids[0]) if len(kids) == 1 else pid


def rss_kib(pid: int) -> int | None:
    """VmRSS of a process, KiB; None once it has gone."""
    try:
        for line in Path(f'/proc/{pid}/status').read_text().splitlines():
            if line.startswith('VmRSS:'):
                return int(line.split()[1])
    except OSError:
        return None
    return None


@dataclass(frozen=True)
class RssSample:
    """One look at every node: wall and sim time since the start, s; VmRSS per node, KiB (None: exited)."""

    wall_s: float
    sim_s: float
    rss_kib: dict[str, int | None]


class SimClock:
    """The newest /clock value, read on demand (best effort, depth 1: it never slows the rig)."""

    def __init__(self):
        import rclpy
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock

        from skyhook_common.ros import DirectReader, ignore
        self._rclpy = rclpy
        self._context = rclpy.Context()
        rclpy.init(context=self._context)
        self._node = rclpy.create_node('soak_clock', context=self._context)
        self._sub = self._node.create_subscription(Clock, '/clock', ignore, QoSProfile(
            depth=1, reliability=ReliabilityPolicy.BEST_EFFORT, history=HistoryPolicy.KEEP_LAST))
        self._reader = DirectReader(self._node, [self._sub])
        self.sim_ns = 0

    def read_s(self) -> float:
        while (msg := self._reader.take(self._sub)) is not None:
            self.sim_ns = max(self.sim_ns, msg.clock.sec * 1_000_000_000 + msg.clock.nanosec)
        return self.sim_ns * 1e-9

    def close(self) -> None:
        self._node.destroy_node()
        self._rclpy.shutdown(context=self._context)


def sample_until_plant_ends(rig: RecordedRig, sample_s: float, timeout_s: float, progress=print) -> list[RssSample]:
    """RSS of every node every sample_s (wall) until the plant has ended; the samples."""
    pids = {name: python_pid(node.process.pid) for name, node in rig.nodes.items()}
    clock = SimClock()
    samples = []
    started = time.monotonic()
    try:
        while True:
            ended = rig.plant.returncode is not None
            wall_s = time.monotonic() - started
            sim_s = clock.read_s()
            sample = RssSample(wall_s, sim_s, {name: rss_kib(pid) for name, pid in pids.items()})
            samples.append(sample)
            rate = f', {sim_s / wall_s:.2f}x real time' if wall_s > 0 else ''
            rss = ' '.join(f'{name} {kib / 1024:.1f}' for name, kib in sample.rss_kib.items() if kib)
            progress(f'sim {sim_s:8.1f} / {rig.setup.sim_s:g} s, wall {wall_s:7.1f} s{rate}; RSS MiB: {rss}')
            if ended or wall_s > timeout_s:
                return samples
            rig.plant.wait(sample_s)
    finally:
        clock.close()


def write_rss_csv(path: Path, samples: list[RssSample]) -> None:
    """The samples as CSV: wall_s, sim_s, then <node>_rss_kib per node (empty once it exited)."""
    names = list(samples[0].rss_kib) if samples else list(NODES)
    with open(path, 'w', newline='', encoding='utf-8') as handle:
        out = csv.writer(handle)
        out.writerow(['wall_s', 'sim_s', *(f'{name}_rss_kib' for name in names)])
        for s in samples:
            out.writerow([f'{s.wall_s:.3f}', f'{s.sim_s:.3f}', *('' if s.rss_kib[n] is None else s.rss_kib[n]
                                                                  for n in names)])


@dataclass(frozen=True)
class Check:
    """One soak check: what, whether it passed, and the figures behind it."""

    name: str
    ok: bool
    detail: str


@dataclass(frozen=True)
class MemoryFigures:
    """One node's memory over the run, MiB: first sample, at the warm-up's end, last, peak, peak after the warm-up."""

    node: str
    start_mib: float
    warm_mib: float
    end_mib: float
    peak_mib: float
    peak_after_warm_mib: float

    @property
    def growth_mib(self) -> float:
        """Largest sample after the warm-up minus the sample at its end."""
        return self.peak_after_warm_mib - self.warm_mib


def memory_figures(samples: list[RssSample], warmup_s: float) -> list[MemoryFigures]:
    """Per node: first sample, the first sample at sim time >= warmup_s, last, peak; MiB.

    Raises:
        ValueError: a node has no sample after the warm-up (the run was too short to judge).
    """
    out = []
    for name in samples[0].rss_kib:
        series = [(s.sim_s, s.rss_kib[name]) for s in samples if s.rss_kib[name] is not None]
        after = [kib for sim_s, kib in series if sim_s >= warmup_s]
        if not after:
            raise ValueError(f'{name}: no RSS sample after the warm-up ({warmup_s} s of sim time)')
        out.append(MemoryFigures(name, series[0][1] / 1024, after[0] / 1024, series[-1][1] / 1024,
                                 max(kib for _, kib in series) / 1024, max(after) / 1024))
    return out


def check_memory(figures: list[MemoryFigures], bound_mib: float) -> list[Check]:
    return [Check(f'RSS growth {f.node}', f.growth_mib <= bound_mib,
                  f'start {f.start_mib:.1f}, after warm-up {f.warm_mib:.1f}, end {f.end_mib:.1f}, '
                  f'peak {f.peak_mib:.1f} MiB; growth after warm-up {f.growth_mib:+.1f} MiB '
                  f'(bound {bound_mib:g} MiB)') for f in figures]


def _stamped_wires() -> dict:
    """The rig's layouts of /plant/state and /damper/command (skyhook_common.wire)."""
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from skyhook_common.topics import JOINT_STATE_LAYOUTS
    from skyhook_common.wire import joint_state_template
    return {topic: joint_state_template(JointState, *JOINT_STATE_LAYOUTS[topic], serialize_message)
            for topic in ('/plant/state', '/damper/command')}


def check_messages(bag: Path, published: dict[str, int], steps: int) -> list[Check]:
    """Bag counts against what was published, the recorder's gap count, states and commands k h apart."""
    from skyhook_recording import BagReader, leading_time_ns, read_metadata_file
    checks = []
    with BagReader(bag) as reader:
        counts = {name: t.message_count for name, t in reader.topics.items()}
        for topic, sent in published.items():
            recorded = counts.get(topic, 0)
            checks.append(Check(f'messages {topic}', sent >= 0 and recorded == sent,
                                f'published {sent}, recorded {recorded}, lost {sent - recorded}'))
        custom = read_metadata_file(bag).get('custom_data') or {}    # none: not written by our recorder
        gaps = custom.get('lost_messages')
        checks.append(Check('recorder sequence gaps', gaps == '0', f'lost_messages = {gaps}, missed_before_first = '
                            f'{custom.get("missed_before_first")}'))
        stamped = ('/plant/state', '/damper/command')
        counted = dict.fromkeys(stamped, 0)
        repeated = dict.fromkeys(stamped, 0)
        previous = dict.fromkeys(stamped)
        gap = dict.fromkeys(stamped, '')

        wires = _stamped_wires()

        def same_values(a, b) -> bool:
            """Same stamp and values (as the rig's layout reads them; the padding may differ)."""
            x = wires[a.topic].parse(a.data)
            return x is not None and x == wires[b.topic].parse(b.data)

        for message in reader.messages(stamped):   # one pass over the chunks for both topics
            topic = message.topic
            last = previous[topic]
            if last is not None and leading_time_ns(message.data) == leading_time_ns(last.data) \
                    and same_values(message, last):   # a re-sent first state and its answer
                repeated[topic] += 1
                continue
            previous[topic] = message
            k = counted[topic]
            if not gap[topic] and leading_time_ns(message.data) != k * PERIOD_NS:
                gap[topic] = f'; message {k} is stamped {leading_time_ns(message.data)} ns'
            counted[topic] = k + 1
        for topic in stamped:
            checks.append(Check(f'plant steps vs {topic}', counted[topic] == steps + 1 and not gap[topic],
                                f'{steps} steps (summary), {counted[topic]} in the bag'
                                + (f' (+{repeated[topic]} repeated unchanged)' if repeated[topic] else '')
                                + (gap[topic] or ', stamped k h without a gap')))
    return checks


def print_checks(checks: list[Check], out=print) -> bool:
    for c in checks:
        out(f'{"PASS" if c.ok else "FAIL"}  {c.name}: {c.detail}')
    return all(c.ok for c in checks)


def replace_output(out: Path) -> None:
    """Clear `out` for a new soak: an earlier soak's output is removed, anything else refused.

    Raises:
        FileExistsError: `out` holds something other than a soak's output.
    """
    if not out.exists() or (out.is_dir() and not any(out.iterdir())):
        return
    if not (out / 'logs' / 'overrides.yaml').is_file():
        raise FileExistsError(f'{out} exists and is not the output of a soak run; not replacing it')
    shutil.rmtree(out)


def run_soak(out: Path, sim_s: float, sample_s: float, warmup_s: float, bound_mib: float, timeout_s: float,
             keep_bag: bool = True, progress=print) -> tuple[int, list[Check]]:
    """One soak: the rig, the RSS samples (OUT/rss.csv), the checks; (exit code, checks)."""
    replace_output(out)
    rig = RecordedRig(out, RigSetup(sim_s))
    try:
        started = time.monotonic()
        samples = sample_until_plant_ends(rig, sample_s, timeout_s, progress)
        wall_s = time.monotonic() - started
        timed_out = rig.plant.returncode is None
        codes = rig.stop() if timed_out else rig.finish()
    finally:
        rig.stop()
    write_rss_csv(out / 'rss.csv', samples)
    if timed_out or any(codes.values()) or not rig.summary_file.exists() \
            or rig.summary()['end_reason'] != 'duration reached':
        progress(f'the rig failed{" (timed out)" if timed_out else ""}: exit codes {codes}\n{rig.log_tails()}')
        return EXIT_RIG_FAILED, []
    summary = rig.summary()
    progress(f'rig done: {summary["steps"]} steps, {sim_s:g} s sim in {wall_s:.0f} s wall '
             f'({sim_s / wall_s:.2f}x real time, {summary["steps_per_s"]:.0f} steps/s in the plant), '
             f'bag {sum(f.stat().st_size for f in rig.bag.iterdir()) / 2**20:.0f} MiB')
    try:
        checks = check_memory(memory_figures(samples, warmup_s), bound_mib)
    except ValueError as exc:   # too few samples to judge the memory: a failed check, not a crash
        checks = [Check('RSS growth', False, str(exc))]
    checks += check_messages(rig.bag, rig.published(), summary['steps'])
    checks.append(Check('plant kept control', summary['command_timeouts'] == 0 and summary['fallback_steps'] == 0,
                        f'command_timeouts {summary["command_timeouts"]}, fallback_steps {summary["fallback_steps"]}'))
    ok = print_checks(checks, progress)
    if not keep_bag:
        shutil.rmtree(rig.bag)
    return (0 if ok else EXIT_CHECK_FAILED), checks


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--sim-s', type=float, default=3600.0, help='sim time to run, s (default 3600)')
    parser.add_argument('--sample-s', type=float, default=10.0, help='wall time between RSS samples, s (default 10)')
    parser.add_argument('--warmup-s', type=float, default=None,
                        help='sim time before memory growth counts, s (default a tenth of --sim-s)')
    parser.add_argument('--rss-bound-mib', type=float, default=RSS_BOUND_MIB,
                        help=f'largest RSS growth per node after the warm-up, MiB (default {RSS_BOUND_MIB:g})')
    parser.add_argument('--timeout-s', type=float, default=None,
                        help='wall-time limit for the run, s (default 2 s per sim second + 300 s)')
    parser.add_argument('--out', type=Path, default=ROOT / 'out' / 'soak',
                        help='output folder (default out/soak; an earlier soak output there is replaced)')
    parser.add_argument('--keep-bag', action='store_true', help='keep OUT/bag after the checks')
    parser.add_argument('--domain-id', type=int, default=None,
                        help='ROS_DOMAIN_ID to use (default: claim a free one in 215-232)')
    args = parser.parse_args(argv)
    if args.sim_s <= 0 or args.sample_s <= 0:
        parser.error('--sim-s and --sample-s must be > 0')
    if args.warmup_s is not None and not 0 <= args.warmup_s < args.sim_s:
        parser.error('--warmup-s must be >= 0 and shorter than --sim-s')
    if args.domain_id is None:
        domain_id, _lock = claim_domain_id(SOAK_DOMAIN_IDS)
    else:
        domain_id = args.domain_id
    os.environ['ROS_DOMAIN_ID'] = str(domain_id)
    warmup_s = args.sim_s / 10 if args.warmup_s is None else args.warmup_s
    timeout_s = 2 * args.sim_s + 300 if args.timeout_s is None else args.timeout_s
    print(f'soak: {args.sim_s:g} s sim, RSS every {args.sample_s:g} s, warm-up {warmup_s:g} s sim, bound '
          f'{args.rss_bound_mib:g} MiB; ROS_DOMAIN_ID {domain_id}; {platform.machine()}, {os.cpu_count()} cores, '
          f'python {platform.python_version()}; out {args.out}', flush=True)
    try:
        code, _ = run_soak(args.out, args.sim_s, args.sample_s, warmup_s, args.rss_bound_mib, timeout_s,
                           keep_bag=args.keep_bag, progress=lambda text: print(text, flush=True))
    except FileExistsError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    print(f'soak {"passed" if code == 0 else "FAILED"} (exit {code}); RSS samples in {args.out / "rss.csv"}')
    return code


if __name__ == '__main__':
    sys.exit(main())
