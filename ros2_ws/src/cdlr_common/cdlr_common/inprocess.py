"""In-process delivery of the control loop's streams between nodes composed in one process.

rclpy has no intra-process communication (rclcpp's `use_intra_process_comms`): two nodes of one
process exchange every message through Fast DDS - the publish writes it into the local reader's
history, the executor wakes, takes and hands over the bytes. In the lockstep loop of a composed
process (cdlr_bringup.compose) that is three to five executor passes a step. This bus hands the
serialized bytes of the hot streams from a composed node's publisher straight to the composed
subscribers' raw callbacks, in publish order, when the process serves its callbacks
(:func:`serve`); every publish still goes to DDS as well, so the nodes of other processes (the
supervisor apart, the launcher's monitor, a recorder, `ros2 topic echo`) see the same topics.

What it changes, and only in a composed process (:func:`activate`):

* a composed node subscribes to a stream published in its own process only on the bus: it does not
  hear another process's publisher of that topic. A foreign publisher of the command or S_index
  topics still brakes the driver (its shared-input check counts the graph's publishers), and names
  it; a foreign sensor stream is not mixed in;
* `ros2 topic info` does not list the composed subscribers of these topics; the publishers'
  `get_subscription_count()` adds them (the lockstep start counts its readers with it);
* with CDLR_FAST_CODEC=0 (messages, not bytes) the bus is off: everything goes through DDS.

The two stop flags (the supervisor's e-stop, the driver's brake) go on the bus as well as through
DDS, and their subscribers hear both (:func:`subscribe_flag`): on the bus a stop keeps its place
among the streams (the e-stop before the S_index of the sample that latched it, the brake before
the next encoder sample), so a composed controller freezes before the sample after the stop, at
the same sample in every run, and still hears an e-stop from any other process.

A subscription's QoS depth bounds what waits for it (KEEP_LAST, as DDS would keep); nothing is
lost in lockstep, where every answer is awaited before the next sample.
"""
from __future__ import annotations

from collections import deque
from typing import Callable

from . import profiling


class _LocalSubscription:
    __slots__ = ('topic', 'callback', 'pending')

    def __init__(self, topic: str, callback: Callable, depth: int):
        self.topic = topic
        self.callback = callback
        self.pending: deque = deque(maxlen=max(1, depth))


class InProcessBus:
    """The topics published in this process and their local subscribers; bytes wait in publish order."""

    def __init__(self, topics):
        self.topics = frozenset(topics)
        self.subscriptions: dict[str, list[_LocalSubscription]] = {t: [] for t in self.topics}
        self.order: deque = deque()          # the subscriptions with a message waiting, in publish order
        self.delivered = 0

    def serves(self, topic: str) -> bool:
        return topic in self.topics

    def subscribe(self, topic: str, callback: Callable[[bytes], None], depth: int) -> _LocalSubscription:
        if profiling.PROFILER is not None:
            callback = profiling.PROFILER.timed(f'callback {topic} (in process)', callback)
        sub = _LocalSubscription(topic, callback, depth)
        self.subscriptions[topic].append(sub)
        return sub

    def subscriber_count(self, topic: str) -> int:
        return len(self.subscriptions.get(topic, ()))

    def publish(self, topic: str, buf: bytes) -> None:
        for sub in self.subscriptions[topic]:
            sub.pending.append(buf)
            self.order.append(sub)

    def drain(self) -> int:
        """Run the waiting callbacks, those their publishes add included; how many ran."""
        ran = 0
        order = self.order
        while order:
            sub = order.popleft()
            if sub.pending:                  # empty when its depth dropped the message
                sub.callback(sub.pending.popleft())
                ran += 1
        self.delivered += ran
        return ran


class TeePublisher:
    """An rclpy publisher whose bytes also go to the bus's local subscribers."""

    __slots__ = ('_pub', '_bus', '_topic')

    def __init__(self, pub, bus: InProcessBus, topic: str):
        self._pub, self._bus, self._topic = pub, bus, topic

    def publish(self, msg) -> None:
        self._pub.publish(msg)
        if isinstance(msg, (bytes, bytearray)):
            self._bus.publish(self._topic, bytes(msg))
        else:                                # a plain message on a hot topic (rare: start-up, tests)
            from rclpy.serialization import serialize_message
            self._bus.publish(self._topic, serialize_message(msg))

    def get_subscription_count(self) -> int:
        return self._pub.get_subscription_count() + self._bus.subscriber_count(self._topic)

    def __getattr__(self, name):
        return getattr(self._pub, name)


BUS: InProcessBus | None = None


def activate(topics) -> InProcessBus | None:
    """A composed process (before its nodes are built): the bus for the streams its nodes publish
    among `topics`; None (and DDS for everything) when the fast codec is off."""
    global BUS
    from . import fastcdr
    BUS = InProcessBus(topics) if fastcdr.ENABLED and topics else None
    return BUS


def publisher(node, msg_type, topic: str, qos):
    """node.create_publisher, teed to the bus when this process serves `topic`."""
    pub = node.create_publisher(msg_type, topic, qos)
    return TeePublisher(pub, BUS, topic) if BUS is not None and BUS.serves(topic) else pub


def subscribe_raw(node, msg_type, topic: str, callback: Callable[[bytes], None], qos):
    """A raw (bytes) subscription: on the bus when this process publishes `topic`, else through DDS."""
    if BUS is not None and BUS.serves(topic):
        return BUS.subscribe(topic, callback, qos.depth)
    return node.create_subscription(msg_type, topic, callback, qos, raw=True)


def subscribe_flag(node, topic: str, callback: Callable[[bool, str], None], qos):
    """A latched std_msgs/Bool stop flag (topics.ESTOP, topics.BRAKE) through DDS, and also on the bus when
    this process publishes it: callback(on, path) with path 'dds' or 'bus'. The subscriber combines the two
    paths: a stop holds while either says stop (cdlr_control.gate, combined_flag)."""
    from std_msgs.msg import Bool

    from . import fastcdr

    sub = node.create_subscription(Bool, topic, lambda msg: callback(bool(msg.data), 'dds'), qos)
    if BUS is not None and BUS.serves(topic):
        BUS.subscribe(topic, lambda buf: callback(fastcdr.decode_bool(buf), 'bus'), qos.depth)
    return sub


def combined_flag(callback: Callable[[bool], None]) -> Callable[[bool, str], None]:
    """A subscribe_flag callback that hands callback(on) the OR of each path's newest value: the first path
    to say stop stops, both must have cleared to clear (a DDS copy served after the bus's newer value cannot
    undo it for longer than its own delivery)."""
    newest: dict[str, bool] = {}

    def deliver(on: bool, path: str = 'dds') -> None:
        newest[path] = bool(on)
        callback(any(newest.values()))
    return deliver


def serve(executor, timeout: float) -> None:
    """One round of callbacks: the bus's waiting ones if any, else the executor's (blocking up to timeout)."""
    if BUS is not None and BUS.order:
        BUS.drain()
        return
    executor.spin_once(timeout_sec=timeout)
