"""Replay node: plays a bag's serialized messages back onto the graph.

Two time sources:
- `publish_clock: true` (default): the replay owns sim time and publishes /clock from
  the bag's log times, paced at `rate` x wall speed (rate 0: as fast as the consumers
  allow). With `lockstep_topic`/`lockstep_reply_topic` it waits, after each message
  of the lockstep topic, for the answer carrying the same header.stamp (a controller
  under test answering recorded /plant/state with /damper/command): deterministic,
  and as fast as the consumer goes.
- `publish_clock: false`: another node owns /clock (a fresh plant fed a recorded road);
  the replay never publishes /clock and sends each message once that clock has reached
  its header.stamp - preview_s (log time for messages without a header), so the road
  samples stay ahead of the plant's clock the way the road node sends them. When that
  clock's owner has gone (the plant ended or was killed), the replay stops, as the road
  node does.

The recorded /clock is never replayed as such.
"""

from __future__ import annotations

import sys
import time

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from skyhook_common import topics as rig
from skyhook_common.errors import EXIT_BAD_PARAMETER
from skyhook_common.node_support import PeerWatch, flush_publishers, refuse_unknown_parameters, run_node
from skyhook_common.ros import DirectReader, ServiceResponder
from skyhook_common.stamps import NS_PER_S
from skyhook_recording import BagError, BagReader, has_header, leading_time_ns
from skyhook_recording.config import CLOCK_GONE_TIMEOUT_S, RIG_TOPIC_TYPES, ReplayConfig, parse_remap
from skyhook_recording.parameters import REPLAY as PARAMETERS
from skyhook_recording.recorder_node import message_class

POLL_S = 0.05
IDLE_WARN_S = 5.0


class ReplayError(Exception):
    """The replay cannot start or go on (the message names the bag, topic or type)."""


class TypeMismatchError(ReplayError):
    """A published name is on the graph with another type: a configuration error, whenever found."""


def _stamp_msg(t_ns: int) -> Clock:
    msg = Clock()
    msg.clock.sec, msg.clock.nanosec = divmod(t_ns, NS_PER_S)
    return msg


class Replay(Node):
    """Publishes a bag's messages on their topics (remapped), on a bag or followed clock."""

    def __init__(self, stop):
        super().__init__('replay')
        self._stop = stop
        p = PARAMETERS.declare(self)
        refuse_unknown_parameters(self)
        self.config = ReplayConfig(
            bag=p['bag'], topics=tuple(t for t in p['topics'] if t),
            remap=tuple(parse_remap([r for r in p['remap'] if r]).items()),
            rate=p['rate'], start_offset_s=p['start_offset_s'], stop_offset_s=p['stop_offset_s'],
            publish_clock=p['publish_clock'], preview_s=p['preview_s'], clock_period_s=p['clock_period_s'],
            lockstep_topic=p['lockstep_topic'], lockstep_reply_topic=p['lockstep_reply_topic'],
            reply_timeout_s=p['reply_timeout_s'], wait_for_subscribers_s=p['wait_for_subscribers_s'],
            min_subscribers=p['min_subscribers'], clock_silent_timeout_s=p['clock_silent_timeout_s'])
        depth = p['qos_depth']
        self.qos = QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE,
                              history=HistoryPolicy.KEEP_LAST, durability=DurabilityPolicy.VOLATILE)
        # the bag's rig topics by their rig names (a namespaced rig's bag too), published
        # relative to this node's namespace: `__ns:=/rig1` plays a bag into a rig in /rig1
        self.reader = BagReader(self.config.bag, namespace=p['bag_namespace'] or None)
        self.reader.open()
        self.played = self._choose_topics()
        self.publishers_by_topic = {}
        for topic in self.played:
            info = self.reader.topics[topic]
            self._check_graph_type(self._resolved(topic), info.msgtype)
            self.publishers_by_topic[topic] = self.create_publisher(
                message_class(info.msgtype), rig.relative(self.config.published_name(topic)), self.qos)
        self.clock_pub = self.create_publisher(Clock, rig.CLOCK, self.qos) if self.config.publish_clock else None
        self.clock_sub = None if self.config.publish_clock else self.create_subscription(
            Clock, rig.CLOCK, lambda _m: None, self.qos, raw=True)
        self.reply_sub = None
        if self.config.lockstep_topic:
            info = self.reader.topics[self.config.lockstep_topic]
            if not has_header(info.definition):
                raise ReplayError(f'lockstep_topic {self.config.lockstep_topic} ({info.msgtype}) has no '
                                  f'header.stamp to match answers by')
            reply_type = self._reply_type()
            self.reply_sub = self.create_subscription(message_class(reply_type),
                                                      rig.relative(self.config.lockstep_reply_topic),
                                                      lambda _m: None, self.qos, raw=True)
        self.published = {t: 0 for t in self.played}
        self._stamped = {t for t in self.played
                         if has_header(self.reader.topics[t].definition)}
        self.followed_clock_ns: int | None = None
        self.clock_watch = PeerWatch(CLOCK_GONE_TIMEOUT_S, self.config.clock_silent_timeout_s)

    def _choose_topics(self) -> list[str]:
        available = self.reader.topics
        if self.config.topics:
            missing = [t for t in self.config.topics if t not in available]
            if missing:
                raise ReplayError(f'bag {self.config.bag} has no topic {", ".join(missing)} '
                                  f'(it has: {", ".join(sorted(available)) or "none"})')
            chosen = list(self.config.topics)
        else:
            chosen = [t for t in available if t != rig.CLOCK]
        if self.config.lockstep_topic and self.config.lockstep_topic not in chosen:
            raise ReplayError(f'lockstep_topic {self.config.lockstep_topic} is not among the played '
                              f'topics ({", ".join(chosen)}) of bag {self.config.bag}')
        if not chosen:
            raise ReplayError(f'bag {self.config.bag} has nothing to play (topics: {", ".join(available)})')
        return chosen

    def _reply_type(self) -> str:
        name = self.config.lockstep_reply_topic
        if name in self.reader.topics:
            return self.reader.topics[name].msgtype
        for topic, types in self.get_topic_names_and_types():
            if topic == name and len(types) == 1:
                return types[0]
        if name in RIG_TOPIC_TYPES:
            return RIG_TOPIC_TYPES[name]
        raise ReplayError(f'lockstep_reply_topic {name}: type unknown (not in the bag, not on the graph)')

    def _resolved(self, topic: str) -> str:
        """The name a played topic is published on (remapped, in this node's namespace)."""
        return self.resolve_topic_name(rig.relative(self.config.published_name(topic)))

    def _check_graph_type(self, name: str, msgtype: str) -> None:
        for topic, types in self.get_topic_names_and_types():
            if topic == name and any(t != msgtype for t in types):
                raise TypeMismatchError(f'type mismatch on {name}: the bag has {msgtype}, the graph has '
                                  f'{", ".join(types)}')

    # -- waiting helpers --------------------------------------------------------------------

    def _wait_for_subscribers(self) -> None:
        """Wait until each played topic has min_subscribers subscribers.

        Not for a /clock reader: the rig's nodes take their time from the message stamps
        and have none (drop_time_source_subscription), so the wait would always run out;
        a node that follows /clock takes the next tick.
        """
        wanted = {pub: self.config.min_subscribers for pub in self.publishers_by_topic.values()}
        deadline = time.monotonic() + self.config.wait_for_subscribers_s
        next_check = 0.0
        while time.monotonic() < deadline and not self._stop:
            if time.monotonic() >= next_check:   # discovery goes on: check the types again
                for topic in self.played:
                    self._check_graph_type(self._resolved(topic), self.reader.topics[topic].msgtype)
                next_check = time.monotonic() + 0.1
            if all(pub.get_subscription_count() >= n for pub, n in wanted.items()):
                return
            time.sleep(0.01)
        lonely = [pub.topic_name for pub, n in wanted.items() if pub.get_subscription_count() < n]
        if lonely:
            self.get_logger().warning(f'too few subscribers on {", ".join(lonely)} after '
                                   f'{self.config.wait_for_subscribers_s} s; playing anyway')

    def _take_all(self, sub) -> list[bytes]:
        out = []
        while True:
            with sub.handle:
                taken = sub.handle.take_message(sub.msg_type, True)
            if taken is None:
                return out
            out.append(taken[0])

    def _wait_on(self, sub, timeout_s: float) -> None:
        DirectReader(self, [sub]).wait(timeout_s)

    def _follow_until(self, t_ns: int) -> bool:
        """Block until the followed /clock + preview_s reaches t_ns; False if stopped or the clock has gone."""
        lead_ns = round(self.config.preview_s * NS_PER_S)
        last_change = time.monotonic()
        while True:
            for data in self._take_all(self.clock_sub):
                try:
                    t = leading_time_ns(data)
                except BagError:
                    continue
                if self.followed_clock_ns is None or t > self.followed_clock_ns:
                    self.followed_clock_ns = t
                    last_change = time.monotonic()
                    self.clock_watch.seen()
            if (self.followed_clock_ns or 0) + lead_ns >= t_ns:
                return True
            if self._stop:
                return False
            if self.clock_watch.gone(self.clock_sub.get_publisher_count()):
                self.get_logger().info(f'followed {self.clock_sub.topic_name} stopped at '
                                       f'{self.followed_clock_ns * 1e-9:.6f} s '
                                       f'({self.clock_watch.silent_for_s():.1f} s ago): its owner has gone; '
                                       f'stopping before the message at {t_ns} ns')
                return False
            if time.monotonic() - last_change > IDLE_WARN_S:
                self.get_logger().warning(f'followed {self.clock_sub.topic_name} stands at {self.followed_clock_ns} '
                                          f'ns, next message at {t_ns} ns; waiting')
                last_change = time.monotonic()
            self._wait_on(self.clock_sub, POLL_S)

    def _await_reply(self, stamp_ns: int) -> bool:
        """Block until the answer stamped stamp_ns arrives; False if stopped."""
        deadline = time.monotonic() + self.config.reply_timeout_s
        while True:
            for data in self._take_all(self.reply_sub):
                try:
                    if leading_time_ns(data) == stamp_ns:
                        return True
                except BagError:
                    continue
            if self._stop:
                return False
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise ReplayError(f'no answer on {self.reply_sub.topic_name} to the '
                                  f'{self.config.lockstep_topic} message stamped {stamp_ns} ns within '
                                  f'{self.config.reply_timeout_s} s')
            self._wait_on(self.reply_sub, min(POLL_S, remaining))

    def _sleep_until(self, wall_s: float) -> bool:
        while not self._stop:
            ahead = wall_s - time.monotonic()
            if ahead <= 0:
                return True
            time.sleep(min(ahead, POLL_S))
        return False

    # -- the loop ---------------------------------------------------------------------------

    def run(self) -> int:
        """Play the bag; returns the process exit code."""
        cfg = self.config
        try:
            self._wait_for_subscribers()
        except TypeMismatchError as err:    # discovery caught up after start-up: the same refusal
            print(f'error: {err}', file=sys.stderr, flush=True)
            return EXIT_BAD_PARAMETER
        begin_ns = self.reader.start_time_ns + cfg.start_offset_ns
        stop_ns = None if cfg.stop_offset_ns is None else self.reader.start_time_ns + cfg.stop_offset_ns
        clock_period_ns = round(cfg.clock_period_s * NS_PER_S)
        last_clock_ns = None
        wall0 = None   # set at the first message: the start-up work below (logging, the first chunk) is no lag
        clock_source = f'own clock, rate {cfg.rate}' if cfg.publish_clock else f'following {self.clock_sub.topic_name}'
        self.get_logger().info(f'playing {", ".join(self._resolved(t) for t in self.played)} from {cfg.bag} '
                               f'({clock_source})')
        services = ServiceResponder(self)
        for message in self.reader.messages(self.played, start_ns=begin_ns, stop_ns=stop_ns):
            services.poll()
            t = message.log_time_ns
            if wall0 is None:
                wall0 = time.monotonic()
            if cfg.publish_clock:
                if cfg.rate > 0 and not self._sleep_until(wall0 + (t - begin_ns) / NS_PER_S / cfg.rate):
                    break
                if last_clock_ns is None or (t > last_clock_ns and t - last_clock_ns >= clock_period_ns):
                    self.clock_pub.publish(_stamp_msg(t))
                    last_clock_ns = t
            elif not self._follow_until(leading_time_ns(message.data) if message.topic in self._stamped else t):
                break
            if self._stop:
                break
            pub = self.publishers_by_topic[message.topic]
            pub.publish(message.data)
            self.published[message.topic] += 1
            if message.topic == cfg.lockstep_topic:
                if not self._await_reply(leading_time_ns(message.data)):
                    break
        flush_publishers([p for p in [*self.publishers_by_topic.values(), self.clock_pub] if p is not None],
                         cfg.reply_timeout_s, logger=self.get_logger())
        counts = ', '.join(f'{self.publishers_by_topic[k].topic_name} {v}' for k, v in self.published.items())
        self.get_logger().info(f'replay done: {counts}')
        return 0

    def destroy_node(self):
        self.reader.close()
        return super().destroy_node()


def main(args=None) -> int:
    return run_node(Replay, args, startup_errors=(BagError, ReplayError), runtime_errors=(BagError, ReplayError))


if __name__ == '__main__':
    sys.exit(main())
