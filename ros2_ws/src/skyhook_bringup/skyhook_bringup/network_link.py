"""The controller on another "host": two network namespaces joined by a veth link (no rclpy).

`LinkOptions` describes the link (what `tc` puts on it, the partition of a run) and checks
itself; `NetworkLink` creates the namespaces "rig" and "ecu" (named with the launcher's pid,
e.g. skyhook-rig-1234), the veth pair directly between them (never in the host's own
namespace), a private point-to-point /30, `lo` up in both, a multicast route for DDS
discovery, and the qdiscs; it takes the link down and up for a partition and removes
everything again. A watchdog process (`python -m skyhook_bringup.network_link watch`)
outlives a launcher that is killed and removes what it left; `remove_stale` removes what
a dead launcher's namespaces left when the next one starts. Needs root or CAP_NET_ADMIN.
"""

from __future__ import annotations

import ctypes
import os
import subprocess
import sys
import time
from dataclasses import asdict, dataclass

NAME_PREFIX = 'skyhook-'
RIG_ROLE, ECU_ROLE = 'rig', 'ecu'
RIG_DEVICE, ECU_DEVICE = 'shk-rig', 'shk-ecu'
RIG_ADDRESS, ECU_ADDRESS, PREFIX_LENGTH = '10.203.0.1', '10.203.0.2', 30
MULTICAST_ROUTE = '224.0.0.0/4'
DISTRIBUTIONS = ('uniform', 'normal', 'pareto', 'paretonormal')
NO_PRIVILEGE = 'needs root or CAP_NET_ADMIN (it creates network namespaces and a veth link)'
NO_NETEM = 'kernel has no sch_netem (CONFIG_NET_SCH_NETEM)'
CAP_NET_ADMIN = 12
CLONE_NEWNET = 0x40000000
WATCH_POLL_S = 0.2


class LinkError(RuntimeError):
    """The link cannot be set up as asked (one line: the option and why)."""


class LinkUnavailable(LinkError):
    """This machine cannot give the link (no privilege, no netem): the launcher exits 2."""


@dataclass(frozen=True)
class LinkOptions:
    """What is on the controller's link, each direction alike (both veth ends' egress).

    Attributes:
        delay_ms, jitter_ms, distribution: netem delay, its spread and the spread's
            distribution ('uniform' is netem's default, no table).
        loss_pct, reorder_pct: netem random loss and reordering, % of packets.
        rate_mbit: rate limit, Mbit/s (0: none); tbf without netem, netem's rate with it.
        partition_at_s, partition_for_s: take the link down at this sim time for this
            wall time (None: no partition).
    """

    delay_ms: float = 0.0
    jitter_ms: float = 0.0
    distribution: str = 'normal'
    loss_pct: float = 0.0
    reorder_pct: float = 0.0
    rate_mbit: float = 0.0
    partition_at_s: float | None = None
    partition_for_s: float = 0.0

    def check(self) -> None:
        """Raises LinkError naming the first option out of range."""
        for name in ('delay_ms', 'jitter_ms', 'loss_pct', 'reorder_pct', 'rate_mbit', 'partition_for_s'):
            value = getattr(self, name)
            if not value >= 0.0:
                raise LinkError(f'--link-{_option(name)} must be >= 0, got {value:g}')
        for name in ('loss_pct', 'reorder_pct'):
            if getattr(self, name) > 100.0:
                raise LinkError(f'--link-{_option(name)} must be <= 100, got {getattr(self, name):g}')
        if self.distribution not in DISTRIBUTIONS:
            raise LinkError(f'--link-distribution must be one of {", ".join(DISTRIBUTIONS)}, '
                            f'got {self.distribution!r}')
        if self.reorder_pct and not self.delay_ms:
            raise LinkError('--link-reorder-pct needs --link-delay-ms > 0 (netem reorders by sending some packets '
                            'without the delay)')
        if self.jitter_ms and not self.delay_ms:
            raise LinkError('--link-jitter-ms needs --link-delay-ms > 0')
        if self.partition_at_s is not None and (not self.partition_at_s >= 0.0 or not self.partition_for_s > 0.0):
            raise LinkError(f'--link-partition AT_S FOR_S needs AT_S >= 0 and FOR_S > 0, got '
                            f'{self.partition_at_s:g} {self.partition_for_s:g}')

    @property
    def needs_netem(self) -> bool:
        return bool(self.delay_ms or self.jitter_ms or self.loss_pct or self.reorder_pct)

    def netem_options(self) -> list[str]:
        """The netem options named (for the one-line refusal without netem)."""
        return [f'--link-{_option(name)}' for name in ('delay_ms', 'jitter_ms', 'loss_pct', 'reorder_pct')
                if getattr(self, name)]

    def qdisc_args(self) -> list[str]:
        """`tc qdisc add dev DEV root ...` arguments of one end ([] for a bare link)."""
        if self.needs_netem:
            args = ['netem', 'delay', f'{self.delay_ms:g}ms']
            if self.jitter_ms:
                args += [f'{self.jitter_ms:g}ms']
                if self.distribution != 'uniform':
                    args += ['distribution', self.distribution]
            if self.loss_pct:
                args += ['loss', f'{self.loss_pct:g}%']
            if self.reorder_pct:
                args += ['reorder', f'{self.reorder_pct:g}%']
            if self.rate_mbit:
                args += ['rate', f'{self.rate_mbit:g}mbit']
            return args
        if self.rate_mbit:
            burst_bytes = max(1600, round(self.rate_mbit * 1e6 / 8 / 250))   # 4 ms of the rate
            return ['tbf', 'rate', f'{self.rate_mbit:g}mbit', 'burst', str(burst_bytes), 'latency', '50ms']
        return []

    def describe(self) -> dict:
        """The options and the link as a plain mapping (the bag's rig configuration)."""
        return {**asdict(self), 'rig_address': RIG_ADDRESS, 'ecu_address': ECU_ADDRESS,
                'prefix_length': PREFIX_LENGTH, 'qdisc': ' '.join(self.qdisc_args()) or 'none',
                'discovery': 'ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET (multicast on the link)'}


def _option(name: str) -> str:
    return name.replace('_', '-')


def has_net_admin() -> bool:
    """CAP_NET_ADMIN in the effective set (root has it unless it was dropped)."""
    try:
        for line in open('/proc/self/status', encoding='ascii'):
            if line.startswith('CapEff:'):
                return bool(int(line.split()[1], 16) >> CAP_NET_ADMIN & 1)
    except OSError:
        pass
    return os.geteuid() == 0


def netem_missing() -> str:
    """'' if this kernel has netem, else why not (NO_PRIVILEGE or NO_NETEM): tried once
    on a veth pair inside a namespace of its own, removed again."""
    if not has_net_admin():
        return NO_PRIVILEGE
    name = f'{NAME_PREFIX}probe-{os.getpid()}'
    try:
        _ip('netns', 'add', name)
        _ip('-n', name, 'link', 'add', 'probe0', 'type', 'veth', 'peer', 'name', 'probe1')
        result = subprocess.run(['tc', '-n', name, 'qdisc', 'add', 'dev', 'probe0', 'root', 'netem', 'delay', '1ms'],
                                capture_output=True, text=True)
        return '' if result.returncode == 0 else NO_NETEM
    finally:
        remove_namespace(name)


def namespace_names(owner_pid: int) -> tuple[str, str]:
    """(rig namespace, ecu namespace) of the launcher `owner_pid`."""
    return f'{NAME_PREFIX}{RIG_ROLE}-{owner_pid}', f'{NAME_PREFIX}{ECU_ROLE}-{owner_pid}'


def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    result = subprocess.run(['ip', *args], capture_output=True, text=True)
    if check and result.returncode != 0:
        raise LinkError(f'ip {" ".join(args)}: {result.stderr.strip()}')
    return result


def list_namespaces() -> list[str]:
    """Names of this machine's named network namespaces (`ip netns list`)."""
    listed = _ip('netns', 'list', check=False).stdout
    return [line.split()[0] for line in listed.splitlines() if line.strip()]


def remove_namespace(name: str) -> None:
    """Kill every process still in namespace `name`, then delete it (its veth end and
    qdiscs go with it; the peer end goes with the pair). Quiet if it is gone already."""
    pids = [int(p) for p in _ip('netns', 'pids', name, check=False).stdout.split() if p.isdigit()]
    for pid in pids:
        if pid != os.getpid():
            try:
                os.kill(pid, 9)
            except ProcessLookupError:
                pass
    _ip('netns', 'delete', name, check=False)


def remove_stale() -> list[str]:
    """Delete the skyhook namespaces whose launcher (the pid in the name) is gone."""
    removed = []
    for name in list_namespaces():
        if not name.startswith(NAME_PREFIX):
            continue
        pid = name.rsplit('-', 1)[-1]
        if pid.isdigit() and not _alive(int(pid)):
            remove_namespace(name)
            removed.append(name)
    return removed


def _alive(pid: int) -> bool:
    """The process runs (a zombie, killed but not yet reaped by its parent, does not)."""
    try:
        with open(f'/proc/{pid}/stat', encoding='ascii') as handle:
            return handle.read().rsplit(')', 1)[1].split()[0] != 'Z'
    except (OSError, IndexError):
        return False


def enter_namespace(name: str) -> None:
    """Move the calling thread (before it starts others: the process) into namespace `name`."""
    _setns(f'/run/netns/{name}')


def leave_namespace(host_fd: int | None) -> None:
    """Back into the namespace `host_fd` (opened from /proc/self/ns/net before entering)."""
    if host_fd is not None:
        _setns_fd(host_fd, 'the host namespace')
        os.close(host_fd)


def _setns(path: str) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        _setns_fd(fd, path)
    finally:
        os.close(fd)


def _setns_fd(fd: int, what: str) -> None:
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.setns(fd, CLONE_NEWNET) != 0:
        raise LinkError(f'setns {what}: {os.strerror(ctypes.get_errno())}')


class NetworkLink:
    """The two namespaces and the veth link of one launcher (`owner_pid`)."""

    def __init__(self, options: LinkOptions, owner_pid: int | None = None):
        self.options = options
        self.owner_pid = os.getpid() if owner_pid is None else owner_pid
        self.rig, self.ecu = namespace_names(self.owner_pid)
        self._watchdog: subprocess.Popen | None = None
        self.host_namespace_fd: int | None = None

    def create(self, watchdog: bool = True) -> None:
        """Namespaces, veth, addresses, routes, qdiscs; the watchdog first (it removes
        them should this process die before `remove`).

        Raises:
            LinkUnavailable: no privilege, or a netem option on a kernel without netem.
            LinkError: a step failed (what was made is removed again).
        """
        if not has_net_admin():
            raise LinkUnavailable(f'--controller-netns {NO_PRIVILEGE}')
        self.options.check()
        remove_stale()
        if watchdog:
            self._watchdog = subprocess.Popen(
                [sys.executable, '-m', 'skyhook_bringup.network_link', 'watch', str(self.owner_pid), self.rig,
                 self.ecu], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, start_new_session=True)
        try:
            self._create()
        except BaseException:
            self.remove()
            raise

    def _create(self) -> None:
        rig, ecu = self.rig, self.ecu
        _ip('netns', 'add', rig)
        _ip('netns', 'add', ecu)
        _ip('link', 'add', RIG_DEVICE, 'netns', rig, 'type', 'veth', 'peer', 'name', ECU_DEVICE, 'netns', ecu)
        for namespace, device, address in ((rig, RIG_DEVICE, RIG_ADDRESS), (ecu, ECU_DEVICE, ECU_ADDRESS)):
            _ip('-n', namespace, 'link', 'set', 'lo', 'up')
            _ip('-n', namespace, 'addr', 'add', f'{address}/{PREFIX_LENGTH}', 'dev', device)
            _ip('-n', namespace, 'link', 'set', device, 'up')
            self._route(namespace, device)
            args = self.options.qdisc_args()
            if args:
                result = subprocess.run(['tc', '-n', namespace, 'qdisc', 'add', 'dev', device, 'root', *args],
                                        capture_output=True, text=True)
                if result.returncode != 0:
                    if self.options.needs_netem and 'unknown' in result.stderr.lower():
                        raise LinkUnavailable(f'{", ".join(self.options.netem_options())}: {NO_NETEM}')
                    raise LinkError(f'tc qdisc add dev {device} root {" ".join(args)}: {result.stderr.strip()}')

    @staticmethod
    def _route(namespace: str, device: str) -> None:
        """DDS discovery's multicast goes out on the link (the namespaces have no default route)."""
        _ip('-n', namespace, 'route', 'replace', MULTICAST_ROUTE, 'dev', device)

    def exec_prefix(self, role: str) -> list[str]:
        """The command prefix that runs a process in the `role` ('rig'/'ecu') namespace."""
        return ['ip', 'netns', 'exec', self.rig if role == RIG_ROLE else self.ecu]

    def set_link(self, up: bool) -> None:
        """Take the link down (both ends: a partition) or up again (routes restored)."""
        for namespace, device in ((self.rig, RIG_DEVICE), (self.ecu, ECU_DEVICE)):
            _ip('-n', namespace, 'link', 'set', device, 'up' if up else 'down')
        if up:
            for namespace, device in ((self.rig, RIG_DEVICE), (self.ecu, ECU_DEVICE)):
                self._route(namespace, device)

    def counters(self) -> dict:
        return link_counters(self.rig)

    def qdiscs(self) -> str:
        """`tc qdisc show` of both ends (for the run's log)."""
        return '\n'.join(subprocess.run(['tc', '-n', ns, 'qdisc', 'show', 'dev', dev], capture_output=True,
                                        text=True).stdout.strip()
                         for ns, dev in ((self.rig, RIG_DEVICE), (self.ecu, ECU_DEVICE)))

    def remove(self) -> None:
        """Remove both namespaces (their processes killed), so the veth and qdiscs too."""
        for name in (self.ecu, self.rig):
            if name in list_namespaces():
                remove_namespace(name)
        if self._watchdog is not None:
            self._watchdog.kill()
            self._watchdog.wait()
            self._watchdog = None


def link_counters(rig_namespace: str) -> dict:
    """{'rx_bytes', 'tx_bytes', 'rx_packets', 'tx_packets'} of the rig's end (what crossed
    the link); {} when the namespace is gone."""
    base = f'/sys/class/net/{RIG_DEVICE}/statistics'
    result = subprocess.run(['ip', 'netns', 'exec', rig_namespace, 'cat', f'{base}/rx_bytes', f'{base}/tx_bytes',
                             f'{base}/rx_packets', f'{base}/tx_packets'], capture_output=True, text=True)
    values = result.stdout.split()
    if len(values) != 4:
        return {}
    return dict(zip(('rx_bytes', 'tx_bytes', 'rx_packets', 'tx_packets'), map(int, values)))


class Partition:
    """The partition of a run: down once sim time reaches `at_s`, up `for_s` wall seconds later."""

    def __init__(self, link: NetworkLink, at_s: float, for_s: float, log=print):
        self._link = link
        self.at_s = at_s
        self.for_s = for_s
        self._log = log
        self.down_at_wall: float | None = None
        self.down_sim_s: float | None = None
        self.up_sim_s: float | None = None
        self.done = False

    def poll(self, sim_s: float) -> None:
        if self.done:
            return
        now = time.monotonic()
        if self.down_at_wall is None and sim_s >= self.at_s:
            self._link.set_link(False)
            self.down_at_wall, self.down_sim_s = now, sim_s
            self._log(f'link: down at sim {sim_s:.3f} s for {self.for_s:g} s (partition)')
        elif self.down_at_wall is not None and now - self.down_at_wall >= self.for_s:
            self._link.set_link(True)
            self.up_sim_s, self.done = sim_s, True
            self._log(f'link: up again at sim {sim_s:.3f} s')

    def record(self) -> dict:
        return {'at_s': self.at_s, 'for_s': self.for_s, 'down_sim_s': self.down_sim_s, 'up_sim_s': self.up_sim_s}


def watch(owner_pid: int, names: list[str]) -> int:
    """Wait for `owner_pid` to end, then remove `names` (the launcher was killed)."""
    while _alive(owner_pid):
        time.sleep(WATCH_POLL_S)
    for name in names:
        if name in list_namespaces():
            remove_namespace(name)
    return 0


def main(argv=None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) >= 2 and args[0] == 'watch' and args[1].isdigit():
        return watch(int(args[1]), args[2:])
    if args == ['clean']:
        for name in remove_stale():
            print(f'removed {name}')
        return 0
    print('usage: python -m skyhook_bringup.network_link watch PID NAMESPACE... | clean', file=sys.stderr)
    return 2


if __name__ == '__main__':
    raise SystemExit(main())
