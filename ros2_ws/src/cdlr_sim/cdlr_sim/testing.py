"""Helpers for topic-level integration tests: real node processes over real DDS.

Each test gets its own ROS_DOMAIN_ID (and discovery limited to localhost), so
tests never see each other's graphs or anything else on the machine. Node
executables are resolved the way `ros2 run` resolves them.
"""
from __future__ import annotations

import itertools
import os
import signal
import subprocess
import tempfile
import time
from contextlib import contextmanager
from typing import Callable

import yaml

from .graph_launcher import resolve_executable

_counter = itertools.count()
# Fast DDS maps domain ids to ports; 1..100 are safe on Linux with default port ranges.
_DOMAIN_BASE = int(os.environ.get('CDLR_TEST_DOMAIN_BASE', '0'))


def allocate_domain_id() -> int:
    """A domain id distinct per test (and, with high probability, per test process)."""
    return 1 + (_DOMAIN_BASE + os.getpid() * 13 + next(_counter)) % 100


def ros_env(domain_id: int) -> dict:
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    env['PYTHONUNBUFFERED'] = '1'
    return env


class NodeProcess:
    """One node executable started as its own process, its output in a log file."""

    def __init__(self, package: str, executable: str, domain_id: int, params: dict | None = None,
                 node_name: str | None = None, args: list[str] | None = None, workdir: str | None = None):
        self.package, self.executable = package, executable
        self.workdir = workdir or tempfile.mkdtemp(prefix=f'cdlr_{executable}_')
        self.log_path = os.path.join(self.workdir, f'{executable}.log')
        cmd = [resolve_executable(package, executable)] + list(args or [])
        if params is not None:
            pfile = os.path.join(self.workdir, f'{executable}_params.yaml')
            with open(pfile, 'w', encoding='utf-8') as f:
                yaml.safe_dump({node_name or '/**': {'ros__parameters': params}}, f)
            cmd += ['--ros-args', '--params-file', pfile]
        self.cmd = cmd
        self._log = open(self.log_path, 'w', encoding='utf-8')
        self.proc = subprocess.Popen(cmd, stdout=self._log, stderr=subprocess.STDOUT, env=ros_env(domain_id))

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stop(self, sig=signal.SIGINT, timeout: float = 10.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._log.close()
        return self.proc.returncode

    def kill(self) -> None:
        self.proc.kill()
        self.proc.wait()
        self._log.close()

    def output(self) -> str:
        self._log.flush()
        with open(self.log_path, encoding='utf-8', errors='replace') as f:
            return f.read()


@contextmanager
def test_node(domain_id: int, name: str = 'cdlr_test_probe'):
    """An rclpy node in its own context on the test's domain (no global init)."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    node = rclpy.create_node(name, context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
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
