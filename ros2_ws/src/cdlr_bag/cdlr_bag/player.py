"""The player: publishes a bag's serialized messages with the original timing.

Messages are published as the recorded CDR bytes (``Publisher.publish(bytes)``
publishes raw serialized data in rclpy), in log-time order, at
``wall = start + (log_time - bag_start) / rate``.  Publisher QoS per topic
follows ``Rosbag2QoS::adapt_offer_to_recorded_offers`` (the recorded offer
with keep_last(depth) history).  ``clock_hz`` publishes ``/clock``
(rosgraph_msgs/Clock, best effort, depth 1 like rclcpp::ClockQoS) with the
bag time, so nodes with ``use_sim_time`` follow the bag.
"""
from __future__ import annotations

import re
import threading
import time
from dataclasses import dataclass, field
from typing import Callable, Dict, List, Optional

from .qos_yaml import adapt_offer_to_recorded_offers, describe_profile, profile_to_rclpy
from .reader import BagReader
from .recorder import import_message_type

__all__ = ['PlayerOptions', 'Player', 'PlayStats', 'parse_remaps']


def parse_remaps(items) -> Dict[str, str]:
    out = {}
    for item in items or []:
        if ':=' not in item:
            raise ValueError(f'remap {item!r} is not old:=new')
        old, new = item.split(':=', 1)
        old, new = old.strip(), new.strip()
        if not old or not new:
            raise ValueError(f'remap {item!r} is not old:=new')
        out['/' + old.lstrip('/')] = '/' + new.lstrip('/')
    return out


@dataclass
class PlayerOptions:
    rate: float = 1.0
    start_offset: float = 0.0            # s from the bag start
    duration: Optional[float] = None     # s of bag time to play
    loop: bool = False
    topics: List[str] = field(default_factory=list)
    regex: List[str] = field(default_factory=list)
    exclude_topics: List[str] = field(default_factory=list)
    exclude_regex: List[str] = field(default_factory=list)
    remap: Dict[str, str] = field(default_factory=dict)
    clock_hz: Optional[float] = None
    qos_depth: int = 10
    delay: float = 0.0
    wait_for_all_acked: float = 1.0
    wait_for_subscribers: float = 0.0    # s; 0 = do not wait


@dataclass
class PlayStats:
    published: int = 0
    per_topic: Dict[str, int] = field(default_factory=dict)
    loops: int = 0
    wall_time: float = 0.0
    max_lag: float = 0.0                 # s behind schedule at worst
    interrupted: bool = False


class Player:
    def __init__(self, node, reader: BagReader, options: PlayerOptions,
                 log: Optional[Callable[[str], None]] = None):
        self.node = node
        self.reader = reader
        self.options = options
        self.log = log or (lambda text: print(text, flush=True))
        self.publishers: Dict[str, object] = {}
        self.reliable: List[object] = []
        self.skipped: Dict[str, str] = {}
        self._clock_pub = None
        self._clock_state = None          # (bag_time0, wall0_ns, rate) or None
        self._clock_lock = threading.Lock()

    # ----------------------------------------------------------- selection
    def selected_topics(self) -> List[str]:
        o = self.options
        wanted = {'/' + t.lstrip('/') for t in o.topics}
        rx = [re.compile(r) for r in o.regex]
        ex = {'/' + t.lstrip('/') for t in o.exclude_topics}
        exrx = [re.compile(r) for r in o.exclude_regex]
        out = []
        for name in sorted(self.reader.topics):
            if (wanted or rx) and name not in wanted and not any(r.search(name) for r in rx):
                continue
            if name in ex or any(r.search(name) for r in exrx):
                continue
            out.append(name)
        return out

    def setup(self) -> List[str]:
        """Create one publisher per selected topic (and /clock); returns the topics."""
        topics = []
        for name in self.selected_topics():
            info = self.reader.topics[name]
            if info.serialization_format != 'cdr':
                self.skipped[name] = f'serialization format {info.serialization_format!r}'
                continue
            try:
                msg_type = import_message_type(info.type)
            except (ImportError, AttributeError) as exc:
                self.skipped[name] = f"type '{info.type}' is not installed ({exc})"
                continue
            profile = adapt_offer_to_recorded_offers(
                info.offered_qos_profiles, depth=self.options.qos_depth,
                warn=lambda text, n=name: self.log(f"[play] WARNING: '{n}': {text}"))
            out_name = self.options.remap.get(name, name)
            pub = self.node.create_publisher(msg_type, out_name, profile_to_rclpy(profile))
            self.publishers[name] = pub
            if profile['reliability'] == 'reliable':
                self.reliable.append(pub)
            topics.append(name)
            arrow = f' -> {out_name}' if out_name != name else ''
            self.log(f"[play] Publisher '{name}'{arrow} [{info.type}] "
                     f'({describe_profile(profile)})')
        for name, why in self.skipped.items():
            self.log(f"[play] WARNING: topic '{name}' is not played: {why}")
        if self.options.clock_hz:
            from rclpy.qos import QoSProfile, ReliabilityPolicy
            from rosgraph_msgs.msg import Clock
            self._clock_pub = self.node.create_publisher(
                Clock, '/clock', QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
        return topics

    # --------------------------------------------------------------- clock
    def _clock_loop(self, stop: threading.Event) -> None:
        from rosgraph_msgs.msg import Clock
        period = 1.0 / float(self.options.clock_hz)
        msg = Clock()
        next_t = time.monotonic()
        while not stop.is_set():
            with self._clock_lock:
                state = self._clock_state
            if state is not None:
                bag0, wall0, rate, bag_end = state
                t = bag0 + int((time.monotonic_ns() - wall0) * rate)
                if bag_end is not None and t > bag_end:
                    t = bag_end
                msg.clock.sec, msg.clock.nanosec = divmod(max(t, 0), 1_000_000_000)
                try:
                    self._clock_pub.publish(msg)
                except Exception:  # noqa: BLE001 - shutting down
                    return
            next_t += period
            delay = next_t - time.monotonic()
            if delay < -period:          # fell behind: do not burst
                next_t = time.monotonic()
                delay = 0
            stop.wait(max(delay, 0))

    def wait_for_subscribers(self, timeout: float, stop) -> bool:
        """Wait until every publisher has a matched subscription (at most ``timeout`` s)."""
        deadline = time.monotonic() + timeout
        while not stop.is_set():
            missing = [t for t, p in self.publishers.items() if p.get_subscription_count() == 0]
            if not missing:
                return True
            if time.monotonic() >= deadline:
                self.log(f'[play] WARNING: no subscriber after {timeout:g} s on: '
                         + ', '.join(missing) + '; playing anyway')
                return False
            stop.wait(0.02)
        return False

    # ---------------------------------------------------------------- play
    def play(self, stop) -> PlayStats:
        """Play until the end (or the loop's), or until `stop` (a threading.Event or the CLI's
        signals.StopFlag: is_set / wait) is set."""
        o = self.options
        stats = PlayStats(per_topic={t: 0 for t in self.publishers})
        r = self.reader
        if r.start_time is None or not self.publishers:
            return stats
        bag_start = r.start_time + int(o.start_offset * 1e9)
        bag_end = bag_start + int(o.duration * 1e9) if o.duration is not None else None
        topics = list(self.publishers)
        rate = float(o.rate)
        pubs = self.publishers
        clock_stop = threading.Event()
        clock_thread = None
        if self._clock_pub is not None:
            clock_thread = threading.Thread(target=self._clock_loop, args=(clock_stop,),
                                            name='bag-clock', daemon=True)
            clock_thread.start()
        t_start = time.monotonic()
        if o.wait_for_subscribers > 0:
            self.wait_for_subscribers(o.wait_for_subscribers, stop)
        try:
            while not stop.is_set():
                if o.delay > 0 and stop.wait(o.delay):
                    break
                wall0 = time.monotonic_ns()
                clock_end = r.end_time if bag_end is None else min(bag_end, r.end_time)
                with self._clock_lock:
                    self._clock_state = (bag_start, wall0, rate, clock_end)
                for msg in r.messages(topics=topics, start_time=bag_start, end_time=bag_end):
                    target = wall0 + (msg.log_time - bag_start) / rate
                    now = time.monotonic_ns()
                    wait = (target - now) / 1e9
                    if wait > 0:
                        if wait > 0.02:
                            if stop.wait(wait - 0.001):
                                break
                            wait = (target - time.monotonic_ns()) / 1e9
                        if wait > 0:
                            time.sleep(wait)
                    elif -wait > stats.max_lag:
                        stats.max_lag = -wait
                    if stop.is_set():
                        break
                    pubs[msg.topic].publish(msg.data)
                    stats.published += 1
                    stats.per_topic[msg.topic] += 1
                stats.loops += 1
                if not o.loop or stop.is_set():
                    break
        finally:
            stats.interrupted = stop.is_set()
            stats.wall_time = time.monotonic() - t_start
            clock_stop.set()
            if clock_thread is not None:
                clock_thread.join(timeout=2.0)
        self._wait_acked()
        return stats

    def _wait_acked(self) -> None:
        if self.options.wait_for_all_acked <= 0 or not self.reliable:
            return
        from rclpy.duration import Duration
        deadline = time.monotonic() + self.options.wait_for_all_acked
        for pub in self.reliable:
            left = deadline - time.monotonic()
            if left <= 0:
                break
            try:
                pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9)))
            except Exception:  # noqa: BLE001 - best effort only
                pass
