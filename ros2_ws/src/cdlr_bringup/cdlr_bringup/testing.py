"""The test harness for topic-level integration tests: real node processes over real DDS.

Public API (docs/testing.md has a complete example to copy):

* ``GraphRun`` - start the graph (or chosen nodes) from a session file with
  per-node overrides in a domain of its own, collect topics, publish, await
  values, call services, stop cleanly; the ``cdlr_graph`` pytest fixture
  (cdlr_bringup.pytest_plugin) wraps it;
* ``NodeProcess`` - one node executable as a process (``ros2 run`` style);
* ``probe_node``, ``spin_until``, ``spin_for`` - an rclpy node of the test's own;
* ``allocate_domain_id`` / ``release_domain_id`` (the ``domain_id`` fixture), ``ros_env``.

Each test gets its own ROS_DOMAIN_ID (and the loopback-only transport of cdlr_bag.transport), so
tests never see each other's graphs or anything else on the machine. Node
executables are resolved the way `ros2 run` resolves them.
"""
from __future__ import annotations

import os
import tempfile
import time
from contextlib import contextmanager
from typing import Callable

import yaml

import cdlr_common as rc
from cdlr_bag import transport
from cdlr_bag.domains import allocate_domain_id, release_domain_id  # noqa: F401 (part of the harness API)

from .nodes import CORE_NODES, NODES, start_order
from .processes import ChildProcess
from .session import LaunchError, load_session, prepare_driver, resolve_executable, session_dir, session_path


def ros_env(domain_id: int) -> dict:
    """The environment of a node of the test's graph: its domain, the project's transport (cdlr_bag.transport)."""
    env = transport.apply(dict(os.environ))
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    env['PYTHONUNBUFFERED'] = '1'
    return env


class NodeProcess(ChildProcess):
    """One node executable started as its own process, its output in a log file."""

    def __init__(self, package: str, executable: str, domain_id: int, params: dict | None = None,
                 node_name: str | None = None, args: list[str] | None = None, workdir: str | None = None,
                 name: str | None = None):
        self.package, self.executable = package, executable
        self.workdir = workdir or tempfile.mkdtemp(prefix=f'cdlr_{executable}_')
        cmd = [resolve_executable(package, executable)] + list(args or [])
        if params is not None:
            pfile = os.path.join(self.workdir, f'{executable}_params.yaml')
            with open(pfile, 'w', encoding='utf-8') as f:
                yaml.safe_dump({node_name or '/**': {'ros__parameters': params}}, f)
            cmd += ['--ros-args', '--params-file', pfile]
        super().__init__(name or executable, cmd, env=ros_env(domain_id),
                         log_path=os.path.join(self.workdir, f'{executable}.log'))


@contextmanager
def probe_node(domain_id: int, name: str = 'cdlr_test_probe'):
    """An rclpy node in its own context on the test's domain (no global init)."""
    import rclpy
    from rclpy.context import Context
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    node = rclpy.create_node(name, context=ctx)
    executor = rc.make_executor(context=ctx)   # the C++ events executor keeps up with 1 kHz streams
    executor.add_node(node)
    node.executor_for_tests = executor
    try:
        yield node
    finally:
        executor.shutdown()
        node.destroy_node()
        ctx.try_shutdown()


def spin_until(node, predicate: Callable[[], bool], timeout: float, step: float = 0.02) -> bool:
    """Spin the test node until predicate() is true or timeout (wall s) passes."""
    deadline = time.monotonic() + timeout
    ex = node.executor_for_tests
    while time.monotonic() < deadline:
        if predicate():
            return True
        ex.spin_once(timeout_sec=step)
    return predicate()


def spin_for(node, seconds: float) -> None:
    spin_until(node, lambda: False, seconds)


class GraphRun:
    """The graph's nodes as separate processes plus a probe node that records topics.

    with GraphRun(domain_id, 'e1_none.yaml', {'cdlr_driver': {'duration': 2.0}},
                  topics={rc.TENSIONS: JointState}) as g:
        g.wait_finished(timeout=120)
    g.messages[rc.TENSIONS] -> list of messages, in arrival order

    Topic names are the cdlr_common.topics constants (``import cdlr_common as rc``).

    session: a path or the name of an installed session file; its node sections
    are the nodes' parameter file; overrides (node name or '/**' -> {param: value})
    are merged per node. nodes: keys of cdlr_bringup.nodes.NODES (default CORE_NODES, the control
    graph without the viz node; pass e.g. nodes=(*CORE_NODES, 'viz') to add it). In lockstep
    the driver starts stepping only when the probe is subscribed too, so nothing
    published is missed. A node that exits while the graph starts raises
    AssertionError with its output.

    compose: supervisor, controller and driver (those of `nodes`) in one process (cdlr_bringup.compose),
    for lockstep tests of a result that do not need process isolation: the same messages, less CPU.
    `procs[key]` is then that one process under each of their keys (killing one kills all three).
    """

    def __init__(self, domain_id: int, session: str, overrides: dict | None = None, topics: dict | None = None,
                 nodes=CORE_NODES, latched_topics: dict | None = None, preset: str | None = 'ideal',
                 compose: bool = False):
        from .compose import composable
        self.domain_id = domain_id
        self.composed = composable(nodes) if compose else []
        # tests check the software: the ideal robot unless a test asks for another preset (None: the session's)
        self.graph_options, params = load_session(session_path(session), preset=preset)
        for node, values in (overrides or {}).items():
            params.setdefault(node, {}).setdefault('ros__parameters', {}).update(values)
        self.topics = dict(topics or {})
        self.graph_options['nodes'] = list(nodes)
        self.graph_options['duration'] = 0.0     # the driver's own `duration` parameter decides
        probe_sensors = rc.ENCODERS in self.topics and rc.TENSIONS in self.topics
        # a composed driver is built with its peers: the probe's truth subscription, made once it sees every
        # publisher it listens to, is what lets it step
        self._truth_gate = 'driver' in self.composed
        prepare_driver(self.graph_options, params, sensor_monitors=int(probe_sensors),
                       truth_monitors=int(rc.TRUE_POSITION in self.topics or self._truth_gate))
        self.params = params
        self.latched_topics = dict(latched_topics or {})
        self.node_keys = tuple(nodes)
        start_order(self.node_keys)              # unknown keys fail here
        self.messages: dict[str, list] = {t: [] for t in {**self.topics, **self.latched_topics}}
        self.arrival: dict[str, list] = {t: [] for t in self.messages}
        self.procs: dict[str, NodeProcess] = {}
        self.publishers: dict[str, object] = {}
        self.workdir = tempfile.mkdtemp(prefix='cdlr_graph_test_')
        self.exit_codes: dict[str, int] = {}

    def __enter__(self):
        self._probe_cm = probe_node(self.domain_id)
        self.probe = self._probe_cm.__enter__()
        try:
            self._start()
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def _start(self):
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        # deep queue: the probe must not drop samples while the test thread is busy
        deep = QoSProfile(depth=20000, reliability=ReliabilityPolicy.RELIABLE)
        for topic, typ in self.topics.items():
            if not (self._truth_gate and topic == rc.TRUE_POSITION):
                self.probe.create_subscription(typ, topic, self._collector(topic), deep)
        for topic, typ in self.latched_topics.items():
            self.probe.create_subscription(typ, topic, self._collector(topic), rc.LATCHED_QOS)
        pfile = os.path.join(self.workdir, 'params.yaml')
        with open(pfile, 'w', encoding='utf-8') as f:
            yaml.safe_dump(self.params, f)
        driver_topics = {rc.ENCODERS, rc.TENSIONS, rc.OPTICAL_POSITION, rc.TRUE_POSITION,
                         rc.BRAKE, rc.DRIVER_DIAGNOSTICS, rc.DRIVER_RUN_ENDED, rc.CLOCK, rc.LEG}
        for spec in start_order(self.node_keys):
            if spec.key in self.composed:
                if spec.key == self.composed[-1]:      # where the last of them (the driver) starts
                    self._start_composed(pfile, deep)
                continue
            if spec.key == 'driver':
                # the driver starts stepping at once: first let the probe see every other publisher
                others = [t for t in self.messages if t not in driver_topics]
                if not self.spin_until(lambda: self._check_alive() and
                                       all(self.probe.count_publishers(t) > 0 for t in others), 30.0):  # noqa: B023 - called right here
                    raise AssertionError(f'publishers of {others} did not appear\n{self.logs()}')
                self.spin_for(0.2)
            self.procs[spec.key] = NodeProcess(spec.package, spec.executable, self.domain_id,
                                               args=['--ros-args', '--params-file', pfile],
                                               workdir=self.workdir, name=spec.key)

    def _start_composed(self, pfile: str, qos) -> None:
        from .compose import COMPOSED, composed_command
        cmd = composed_command(self.composed, ['--ros-args', '--params-file', pfile])
        proc = ChildProcess(COMPOSED, cmd, env=ros_env(self.domain_id),
                            log_path=os.path.join(self.workdir, 'composed.log'))
        for key in self.composed:
            self.procs[key] = proc
        if not self._truth_gate:
            return
        if not self.spin_until(lambda: self._check_alive() and
                               all(self.probe.count_publishers(t) > 0 for t in self.messages), 30.0):
            raise AssertionError(f'publishers of {list(self.messages)} did not appear\n{self.logs()}')
        from geometry_msgs.msg import PointStamped
        collect = self._collector(rc.TRUE_POSITION) if rc.TRUE_POSITION in self.topics else (lambda m: None)
        self.probe.create_subscription(PointStamped, rc.TRUE_POSITION, collect, qos)

    def _check_alive(self) -> bool:
        dead = [p for p in self.procs.values() if not p.alive()]
        if dead:
            raise AssertionError('; '.join(p.describe_exit() for p in dead) + f'\n{self.logs()}')
        return True

    def _collector(self, topic):
        def cb(msg):
            self.messages[topic].append(msg)
            self.arrival[topic].append(time.monotonic())
        return cb

    # ---- probes ------------------------------------------------------------------
    def spin_until(self, predicate, timeout: float) -> bool:
        return spin_until(self.probe, predicate, timeout)

    def spin_for(self, seconds: float) -> None:
        spin_until(self.probe, lambda: False, seconds)

    def latest(self, topic: str):
        """The newest collected message of a topic (None before the first)."""
        msgs = self.messages[topic]
        return msgs[-1] if msgs else None

    def await_message(self, topic: str, predicate: Callable[[object], bool] = lambda m: True,
                      timeout: float = 10.0):
        """Spin until a collected message of `topic` (from now on) satisfies predicate; returns it.

        Raises AssertionError naming the topic and the last value seen when it times out.
        """
        start = len(self.messages[topic])
        found = []

        def seen():
            for m in self.messages[topic][start + len(found):]:
                if predicate(m):
                    found.append(m)
                    return True
            return False
        if not self.spin_until(seen, timeout):
            raise AssertionError(f'no message on {topic} matched within {timeout} s '
                                 f'(last: {self.latest(topic)!r})\n{self.logs()}')
        return found[-1]

    def publish(self, topic: str, msg, qos=None, subscribers: int = 1, timeout: float = 10.0) -> None:
        """Publish from the probe once `subscribers` readers have matched (a message published before
        discovery completes would be lost). One publisher per topic, created on first use (reliable,
        depth 50, unless `qos` is given)."""
        pub = self.publishers.get(topic)
        if pub is None:
            pub = self.publishers[topic] = self.probe.create_publisher(type(msg), topic, qos or rc.CONTROL_QOS)
        if not self.spin_until(lambda: pub.get_subscription_count() >= subscribers, timeout):
            raise AssertionError(f'{topic}: {pub.get_subscription_count()} subscriber(s) after {timeout} s, '
                                 f'expected {subscribers}\n{self.logs()}')
        pub.publish(msg)

    def wait_finished(self, timeout: float) -> int:
        """Spin until the driver exits (its `duration` reached); returns its exit code."""
        driver = self.procs['driver']
        ok = self.spin_until(lambda: not driver.alive(), timeout)
        if not ok:
            raise AssertionError(f'the driver did not finish within {timeout} s\n{self.logs()}')
        self.spin_for(0.3)
        return driver.returncode

    def call(self, srv_type, name: str, request=None, timeout: float = 10.0):
        """Call a service from the probe; returns the response.

        The request comes third, as in rclpy's ``Client.call(request)`` (None: an empty
        ``srv_type.Request()``); `timeout` (wall s) bounds both the wait for the service
        and the wait for its response.
        """
        client = self.probe.create_client(srv_type, name)
        if not self.spin_until(client.service_is_ready, timeout):
            raise AssertionError(f'service {name} not available')
        future = client.call_async(request if request is not None else srv_type.Request())
        self.spin_until(future.done, timeout)
        self.probe.destroy_client(client)
        return future.result()

    def logs(self) -> str:
        unique = {id(p): (k, p) for k, p in reversed(list(self.procs.items()))}     # a composed process once
        return '\n'.join(f'--- {k} ---\n{p.output()[-4000:]}' for k, p in reversed(list(unique.values())))

    def stop(self) -> dict:
        """SIGINT every node (reverse start order); returns their exit codes (also in exit_codes)."""
        stopped = {}
        for key in reversed(list(self.procs)):
            if key not in self.exit_codes:
                proc = self.procs[key]
                if id(proc) not in stopped:
                    stopped[id(proc)] = proc.stop()
                self.exit_codes[key] = stopped[id(proc)]
        return dict(self.exit_codes)

    def __exit__(self, *exc):
        self.stop()
        if getattr(self, '_probe_cm', None) is not None:
            self._probe_cm.__exit__(None, None, None)
            self._probe_cm = None
        return False


def stamp_seconds(msg) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


__all__ = ['GraphRun', 'NodeProcess', 'probe_node', 'spin_until', 'spin_for', 'allocate_domain_id',
           'release_domain_id', 'ros_env', 'session_dir', 'stamp_seconds', 'NODES', 'LaunchError']
