"""Helpers shared by the bag tests and the benchmark (not needed at run time).

* :func:`executable` finds the installed console scripts
  (``<prefix>/lib/cdlr_bag/<name>``, where ``ros2 run`` looks);
* :func:`domain_id` gives a deterministic ROS_DOMAIN_ID per test name, and
  :func:`ros_env` the environment for child processes (that domain,
  the project's loopback-only transport, cdlr_bag.transport);
* :class:`Proc` runs a child with its output in files (no pipe deadlocks);
* :func:`ros_context` is an rclpy context of its own for the test process.
"""
from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import tempfile
import time
from typing import Dict, List, Optional

from . import transport

PACKAGE = 'cdlr_bag'
_HERE = os.path.dirname(os.path.abspath(__file__))


def _candidate_prefixes() -> List[str]:
    out = []
    for var in ('AMENT_PREFIX_PATH', 'COLCON_PREFIX_PATH'):
        for p in os.environ.get(var, '').split(os.pathsep):
            if p:
                out.append(p)
                out.append(os.path.join(p, PACKAGE))   # COLCON_PREFIX_PATH is the install/
    # source tree: ros2_ws/src/cdlr_bag/cdlr_bag -> ros2_ws/install/cdlr_bag
    ws = os.path.abspath(os.path.join(_HERE, '..', '..', '..'))
    out.append(os.path.join(ws, 'install', PACKAGE))
    return out


def executable(name: str) -> str:
    """Path of an installed executable of cdlr_bag (after scripts/bootstrap.sh)."""
    for prefix in _candidate_prefixes():
        path = os.path.join(prefix, 'lib', PACKAGE, name)
        if os.access(path, os.X_OK):
            return path
    raise FileNotFoundError(
        f"executable '{name}' of {PACKAGE} not found under lib/{PACKAGE} of AMENT_PREFIX_PATH; "
        'run `bash scripts/bootstrap.sh && . scripts/env.sh` first')


def domain_id(key: str = '') -> int:
    """A ROS_DOMAIN_ID reserved machine-wide for this process (cdlr_bag.domains); `key` is unused."""
    from .domains import allocate_domain_id
    return allocate_domain_id()


def ros_env(domain: int, **extra: str) -> Dict[str, str]:
    env = transport.apply(dict(os.environ))         # the project's loopback-only transport
    env['ROS_DOMAIN_ID'] = str(domain)
    env['PYTHONUNBUFFERED'] = '1'
    env.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    env.update(extra)
    return env


class Proc:
    """A child process whose stdout/stderr go to temporary files."""

    def __init__(self, argv: List[str], env: Optional[Dict[str, str]] = None,
                 cwd: Optional[str] = None):
        self.argv = argv
        self._out = tempfile.TemporaryFile()
        self._err = tempfile.TemporaryFile()
        self.popen = subprocess.Popen(argv, env=env, cwd=cwd, stdout=self._out,
                                      stderr=self._err, stdin=subprocess.DEVNULL)
        self.pid = self.popen.pid

    def _read(self, f) -> str:
        f.flush()
        f.seek(0)
        return f.read().decode('utf-8', 'replace')

    @property
    def stdout(self) -> str:
        return self._read(self._out)

    @property
    def stderr(self) -> str:
        return self._read(self._err)

    def poll(self):
        return self.popen.poll()

    def wait_for_output(self, text: str, timeout: float, stream: str = 'stderr') -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if text in (self.stderr if stream == 'stderr' else self.stdout):
                return True
            if self.popen.poll() is not None:
                return text in (self.stderr if stream == 'stderr' else self.stdout)
            time.sleep(0.05)
        return False

    def send(self, sig: int = signal.SIGINT) -> None:
        if self.popen.poll() is None:
            self.popen.send_signal(sig)

    def wait(self, timeout: float = 30.0) -> int:
        try:
            return self.popen.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.popen.send_signal(signal.SIGUSR1)      # the tools dump their threads' stacks (cdlr_bag.signals)
            time.sleep(1.0)
            self.popen.kill()
            self.popen.wait()
            print(f'did not end within {timeout:g} s:\n{self.describe()}', file=sys.stderr)
            raise

    def stop(self, sig: int = signal.SIGINT, timeout: float = 30.0) -> int:
        self.send(sig)
        return self.wait(timeout)

    def kill(self) -> None:
        if self.popen.poll() is None:
            self.popen.kill()
            self.popen.wait()

    def describe(self) -> str:
        return (f'$ {" ".join(self.argv)}\n--- rc={self.popen.poll()}\n--- stdout:\n{self.stdout}'
                f'\n--- stderr:\n{self.stderr}')


def run(argv: List[str], env: Optional[Dict[str, str]] = None,
        timeout: float = 60.0) -> subprocess.CompletedProcess:
    return subprocess.run(argv, env=env, capture_output=True, text=True, timeout=timeout,
                          stdin=subprocess.DEVNULL)


@contextlib.contextmanager
def ros_context(domain: int):
    """An rclpy Context on ``domain`` (localhost discovery), shut down afterwards."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    saved = dict(os.environ)
    transport.apply(os.environ)                         # read by rcl_init (and Fast DDS: its profile)
    ctx = rclpy.Context()
    try:
        rclpy.init(context=ctx, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
    finally:
        os.environ.clear()
        os.environ.update(saved)
    try:
        yield ctx
    finally:
        try:
            ctx.try_shutdown()
        except Exception:  # noqa: BLE001
            pass


def wait_matched(publishers, timeout: float = 15.0, count: int = 1,
                 proc: Optional['Proc'] = None) -> bool:
    """Wait until every publisher has at least ``count`` matched subscriptions.

    Gives up early when ``proc`` (the process expected to subscribe) has exited.
    """
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc is not None and proc.poll() is not None:
            return False
        if all(p.get_subscription_count() >= count for p in publishers):
            return True
        time.sleep(0.02)
    return False


# ------------------------------------------------------------------ sample messages
SAMPLE_TOPICS = {
    '/sample/encoders': 'sensor_msgs/msg/JointState',
    '/sample/tracker': 'geometry_msgs/msg/PointStamped',
    '/sample/tensions': 'std_msgs/msg/Float64MultiArray',
    '/sample/brake': 'std_msgs/msg/Bool',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
}


SAMPLE_T0 = 1_700_000_000_000_000_000
SAMPLE_LATCHED_QOS = {'history': 'keep_last', 'depth': 1, 'reliability': 'reliable',
                      'durability': 'transient_local'}


def sample_message(topic: str, i: int):
    """Deterministic message number ``i`` of one of SAMPLE_TOPICS (rclpy classes)."""
    from builtin_interfaces.msg import Time
    stamp = Time(sec=1000 + i // 1000, nanosec=(i % 1000) * 1_000_000)
    if topic == '/sample/encoders':
        from sensor_msgs.msg import JointState
        m = JointState()
        m.header.stamp, m.header.frame_id = stamp, 'drums'
        m.name = [f'drum{k}' for k in range(1, 5)]
        m.position = [0.001 * i + k for k in range(4)]
        m.velocity = [0.5 * k - 0.25 * (i % 7) for k in range(4)]
        m.effort = [1e-3 * i * k for k in range(4)]
        return m
    if topic == '/sample/tracker':
        from geometry_msgs.msg import PointStamped
        m = PointStamped()
        m.header.stamp, m.header.frame_id = stamp, 'world'
        m.point.x, m.point.y, m.point.z = 0.1 * i, -0.2 * i, 1.0 / (1 + i)
        return m
    if topic == '/sample/tensions':
        from std_msgs.msg import Float64MultiArray, MultiArrayDimension
        m = Float64MultiArray()
        m.layout.dim = [MultiArrayDimension(label='cable', size=4, stride=4)]
        m.layout.data_offset = i % 3
        m.data = [10.0 + i + 0.25 * k for k in range(4)]
        return m
    if topic == '/sample/brake':
        from std_msgs.msg import Bool
        return Bool(data=bool(i % 2 == 0))
    if topic == '/diagnostics':
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
        m = DiagnosticArray()
        m.header.stamp = stamp
        m.status = [DiagnosticStatus(level=bytes([i % 3]), name=f'cdlr/driver{k}',
                                     message=f'status {i}', hardware_id='sim',
                                     values=[KeyValue(key='i', value=str(i)),
                                             KeyValue(key='k', value=str(k))])
                    for k in range(2)]
        return m
    raise KeyError(topic)


def assert_msg_equal(expected, actual, path: str = 'msg') -> None:
    """Field-by-field equality of an rclpy message and a rosbags / mcap_ros2 decoded one."""
    if hasattr(expected, 'get_fields_and_field_types'):
        for name in expected.get_fields_and_field_types():
            assert_msg_equal(getattr(expected, name), getattr(actual, name), f'{path}.{name}')
        return
    if isinstance(expected, (bytes, bytearray)) and len(expected) == 1 and isinstance(
            actual, int):
        expected = expected[0]          # rclpy byte fields vs decoded integers
    if isinstance(expected, (list, tuple)) or type(expected).__name__ in ('array', 'ndarray'):
        expected, actual = list(expected), list(actual)
        assert len(expected) == len(actual), f'{path}: length {len(actual)} != {len(expected)}'
        for k, (e, a) in enumerate(zip(expected, actual)):
            assert_msg_equal(e, a, f'{path}[{k}]')
        return
    if isinstance(actual, (bytes, bytearray)) and len(actual) == 1 and isinstance(expected, int):
        actual = actual[0]
    assert expected == actual, f'{path}: {actual!r} != {expected!r}'


def write_sample_bag(path, n=50, period_ns=1_000_000, **kwargs):
    """A bag (BagWriter) of all SAMPLE_TOPICS, n messages each; returns {topic: [msgs]}."""
    from rclpy.serialization import serialize_message
    from rosbags.typesys import Stores, get_typestore

    from .msgdefs import get_full_text
    from .qos_yaml import default_profile
    from .writer import BagWriter
    ts = get_typestore(Stores.ROS2_JAZZY)
    w = BagWriter(str(path), custom_data={'session': 'test 1'}, **kwargs)
    for topic, type_name in SAMPLE_TOPICS.items():
        w.create_topic(topic, type_name,
                       offered_qos_profiles=[SAMPLE_LATCHED_QOS if topic == '/sample/brake'
                                             else default_profile(10)],
                       type_description_hash=ts.hash_rihs01(type_name),
                       definition=get_full_text(type_name))
    published = {t: [] for t in SAMPLE_TOPICS}
    for i in range(n):
        for k, topic in enumerate(SAMPLE_TOPICS):
            msg = sample_message(topic, i)
            t = SAMPLE_T0 + i * period_ns + k
            w.write(topic, serialize_message(msg), t, t - 1000)
            published[topic].append(msg)
    w.close()
    return published


class Collector:
    """Raw subscriptions in the test process, spun by an executor thread.

    ``received[topic]`` is a list of (monotonic time, serialized bytes).
    """

    def __init__(self, ctx, topics: Dict[str, str], qos: Optional[Dict[str, object]] = None,
                 node_name: str = 'bag_test_collector', parameter_overrides=None):
        import threading

        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile

        from .recorder import import_message_type
        self.node = rclpy.create_node(node_name, context=ctx,
                                      parameter_overrides=parameter_overrides or [])
        self.received: Dict[str, list] = {t: [] for t in topics}
        self._lock = threading.Lock()
        for topic, type_name in topics.items():
            profile = (qos or {}).get(topic) or QoSProfile(depth=1000)
            self.node.create_subscription(
                import_message_type(type_name), topic,
                lambda data, t=topic: self._add(t, data), profile, raw=True)
        self.executor = SingleThreadedExecutor(context=ctx)
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _add(self, topic, data):
        with self._lock:
            self.received[topic].append((time.monotonic(), data))

    def _spin(self):
        while not self._stop.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    def count(self, topic: str) -> int:
        with self._lock:
            return len(self.received[topic])

    def wait_for(self, topic: str, n: int, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.count(topic) >= n:
                return True
            time.sleep(0.02)
        return self.count(topic) >= n

    def close(self):
        self._stop.set()
        self._thread.join(timeout=5)
        self.executor.shutdown(timeout_sec=1)
        self.node.destroy_node()
