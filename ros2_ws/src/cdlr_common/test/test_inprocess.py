"""The in-process bus of composed nodes (cdlr_common.inprocess): publish order, depth, the tee, the routing.
Its use in a composed graph (the same summary as separate processes) is test_compose's."""
from types import SimpleNamespace

import pytest

from cdlr_common import inprocess


class FakePublisher:
    def __init__(self):
        self.sent = []

    def publish(self, msg):
        self.sent.append(msg)

    def get_subscription_count(self):
        return 1                                     # one reader in another process

    topic_name = '/t/a'


class FakeNode:
    def __init__(self):
        self.dds_subscriptions = []

    def create_publisher(self, msg_type, topic, qos):
        return FakePublisher()

    def create_subscription(self, msg_type, topic, callback, qos, raw=False):
        self.dds_subscriptions.append((topic, raw))
        self.dds_callbacks = getattr(self, 'dds_callbacks', {})
        self.dds_callbacks[topic] = callback
        return 'dds'


QOS = SimpleNamespace(depth=50)


@pytest.fixture
def bus():
    previous = inprocess.BUS
    inprocess.BUS = inprocess.InProcessBus(['/t/a', '/t/b'])
    yield inprocess.BUS
    inprocess.BUS = previous


def test_messages_arrive_in_publish_order_across_topics_and_only_when_served(bus):
    got = []
    node = FakeNode()
    inprocess.subscribe_raw(node, None, '/t/a', lambda b: got.append(('a', b)), QOS)
    inprocess.subscribe_raw(node, None, '/t/b', lambda b: got.append(('b', b)), QOS)
    pa, pb = inprocess.publisher(node, None, '/t/a', QOS), inprocess.publisher(node, None, '/t/b', QOS)
    pa.publish(b'1')
    pb.publish(b'2')
    pa.publish(bytearray(b'3'))
    assert got == [] and node.dds_subscriptions == []        # nothing runs inside publish
    assert bus.drain() == 3
    assert got == [('a', b'1'), ('b', b'2'), ('a', b'3')]
    assert pa._pub.sent == [b'1', bytearray(b'3')]             # DDS got every message too


def test_a_callback_that_publishes_is_served_in_the_same_drain(bus):
    got = []
    node = FakeNode()
    pb = inprocess.publisher(node, None, '/t/b', QOS)
    inprocess.subscribe_raw(node, None, '/t/a', lambda b: pb.publish(b + b'!'), QOS)
    inprocess.subscribe_raw(node, None, '/t/b', got.append, QOS)
    inprocess.publisher(node, None, '/t/a', QOS).publish(b'x')
    assert bus.drain() == 2 and got == [b'x!'] and not bus.order


def test_the_depth_keeps_the_newest_like_keep_last(bus):
    got = []
    node = FakeNode()
    inprocess.subscribe_raw(node, None, '/t/a', got.append, SimpleNamespace(depth=1))
    pub = inprocess.publisher(node, None, '/t/a', QOS)
    for k in range(3):
        pub.publish(bytes([k]))
    bus.drain()
    assert got == [b'\x02']


def test_a_topic_the_process_does_not_publish_goes_through_dds(bus):
    node = FakeNode()
    assert inprocess.subscribe_raw(node, None, '/t/other', print, QOS) == 'dds'
    assert node.dds_subscriptions == [('/t/other', True)]
    assert isinstance(inprocess.publisher(node, None, '/t/other', QOS), FakePublisher)


def test_the_subscription_count_adds_the_local_readers(bus):
    node = FakeNode()
    pub = inprocess.publisher(node, None, '/t/a', QOS)
    assert pub.get_subscription_count() == 1
    inprocess.subscribe_raw(node, None, '/t/a', print, QOS)
    assert pub.get_subscription_count() == 2 and pub.topic_name == '/t/a'


def test_serve_drains_the_bus_first_else_spins_the_executor(bus):
    spun = []
    executor = SimpleNamespace(spin_once=lambda timeout_sec: spun.append(timeout_sec))
    got = []
    node = FakeNode()
    inprocess.subscribe_raw(node, None, '/t/a', got.append, QOS)
    inprocess.publisher(node, None, '/t/a', QOS).publish(b'm')
    inprocess.serve(executor, 0.5)
    assert got == [b'm'] and spun == []
    inprocess.serve(executor, 0.5)
    assert spun == [0.5]


def test_a_stop_flag_keeps_its_place_among_the_streams_and_says_its_path(bus):
    from std_msgs.msg import Bool
    got = []
    node = FakeNode()
    inprocess.subscribe_flag(node, '/t/a', lambda on, path: got.append((path, on)), QOS)
    inprocess.subscribe_raw(node, None, '/t/b', lambda b: got.append(('stream', b)), QOS)
    flag, stream = inprocess.publisher(node, Bool, '/t/a', QOS), inprocess.publisher(node, None, '/t/b', QOS)
    flag.publish(Bool(data=True))           # a plain message: serialized for the bus
    stream.publish(b'k')
    bus.drain()
    assert got == [('bus', True), ('stream', b'k')]
    assert node.dds_subscriptions == [('/t/a', False)] and flag._pub.sent == [Bool(data=True)]
    node.dds_callbacks['/t/a'](Bool(data=True))     # the DDS copy
    assert got[-1] == ('dds', True)


def test_a_combined_flag_stops_on_either_path_and_clears_on_both():
    got = []
    deliver = inprocess.combined_flag(got.append)
    deliver(True, 'bus')
    deliver(True, 'dds')
    deliver(False, 'bus')                   # cleared on the bus, the DDS copy still says stop
    assert got == [True, True, True]
    deliver(False, 'dds')
    assert got[-1] is False
    deliver(True)                           # another process's e-stop, through DDS alone
    assert got[-1] is True


def test_a_stop_flag_outside_a_composed_process_is_dds_alone():
    previous = inprocess.BUS
    try:
        inprocess.BUS = None
        from std_msgs.msg import Bool
        got = []
        node = FakeNode()
        inprocess.subscribe_flag(node, '/t/a', lambda on, path: got.append((on, path)), QOS)
        node.dds_callbacks['/t/a'](Bool(data=True))
        assert got == [(True, 'dds')]
    finally:
        inprocess.BUS = previous


def test_no_bus_outside_a_composed_process():
    previous = inprocess.BUS
    try:
        inprocess.BUS = None
        node = FakeNode()
        assert isinstance(inprocess.publisher(node, None, '/t/a', QOS), FakePublisher)
        assert inprocess.subscribe_raw(node, None, '/t/a', print, QOS) == 'dds'
        assert inprocess.activate([]) is None
    finally:
        inprocess.BUS = previous
