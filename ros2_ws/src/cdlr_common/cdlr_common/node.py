"""The standard main() of every CDLR node, the executor it spins and the real-time rate loop."""
from __future__ import annotations

import faulthandler
import signal
import sys
import time
from typing import Any, Callable

import rclpy

from . import profiling, realtime
from .params import ParameterError


def make_executor(context=None):
    """The executor the nodes spin: rclpy's C++ EventsExecutor where available.

    Measured here: a DDS ping-pong round trip between two Python processes
    took ~0.12 ms with EventsExecutor and ~0.77 ms with SingleThreadedExecutor,
    which decides how fast a lockstep run can go. CDLR_EXECUTOR=single forces
    the classic executor.
    """
    import os
    kind = os.environ.get('CDLR_EXECUTOR', 'events')
    if kind == 'events':
        try:
            from rclpy.experimental import EventsExecutor
            return EventsExecutor(context=context) if context is not None else EventsExecutor()
        except ImportError:
            pass
    return rclpy.executors.SingleThreadedExecutor(context=context)


def run_node(program: str, make_node: Callable[[], Any], argv: list[str] | None = None,
             executor_factory: Callable[[], Any] | None = None) -> int:
    """Standard main(): init, build the node, spin, shut down cleanly.

    SIGINT/SIGTERM end the spin and the process exits 0; an invalid parameter
    prints one line naming it and exits 2 before anything is published.
    """
    argv = sys.argv if argv is None else argv
    try:
        rclpy.init(args=argv, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    except Exception as exc:          # e.g. an unparsable --ros-args -p override
        print(f'{program}: invalid ROS arguments: {exc}', file=sys.stderr)
        return 2
    stop = install_stop_signals()
    node = executor = None
    code = 0
    profiler = profiling.enable(program)
    try:
        node = make_node()
        executor = executor_factory() if executor_factory else make_executor()
        executor.add_node(node)
        # after start-up (the DDS threads exist now): priority, affinity, locked memory, gc.freeze
        values = getattr(node, 'p', None)
        if isinstance(values, dict) and any(k.startswith('realtime.') for k in values):
            realtime.apply(values, node.get_logger())
        if profiler is not None:
            profiler.instrument_node(node)
            executor = profiler.wrap_executor(executor)
        should_stop = lambda: stop['flag'] or not rclpy.ok()  # noqa: E731
        if hasattr(node, 'spin'):
            node.spin(executor, should_stop)      # nodes with their own real-time loop
        else:
            while not should_stop():
                executor.spin_once(timeout_sec=0.05)
    except ParameterError as exc:
        print(f'{program}: {exc}', file=sys.stderr)
        code = 2
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        pass
    finally:
        if profiler is not None and node is not None:
            profiler.write()          # the spin's window, before shutting down
        shut_down(executor, [node] if node is not None else [])
    return code


def install_stop_signals() -> dict:
    """SIGINT/SIGTERM set the returned {'flag': True} (the node's loop ends and shuts down cleanly); SIGUSR1
    dumps every thread's stack (a launcher that has to kill a node that does not stop sends it first)."""
    stop = {'flag': False}

    def on_signal(signum, frame):
        stop['flag'] = True
        # Stopping is under way: a second signal (a terminal's Ctrl-C reaches every process of the
        # group, then a launcher forwards its own) must not kill the node mid-shutdown; CPython restores
        # SIG_DFL for handled signals when it finalises, but leaves SIG_IGN alone.
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    faulthandler.register(signal.SIGUSR1, all_threads=True)
    return stop


# wall s that rclpy's teardown (destroy_node, shutdown) may take before the process ends itself
TEARDOWN_HANG = 5.0
# How a process whose rclpy teardown hung after its work was done ends: SIGALRM's default action (nothing
# here handles SIGALRM). The launcher and the test harness read it as a clean exit and say so
# (cdlr_bringup.processes); an apt install's `ros2 launch` shows exit code -14.
TEARDOWN_HUNG_SIGNAL = signal.SIGALRM


def shut_down(executor, nodes) -> None:
    """The executor first, then each node (its close(), destroy_node()), last to first; then rclpy.

    The executor first: it drops its suspended wait (the entities it holds "in use") while they still
    exist. Left to garbage collection after destroy_node, that wait's exit on destroyed QoS-event handles
    hung a node's shutdown in CI (rclpy event_handler.__exit__, killed after 20 s). Then each node is
    removed from it: a supervisor once hung in destroy_node (Node.destroy_when_not_in_use) in CI, its node
    still the executor's. If rclpy's teardown still hangs, bound_teardown ends the process: the node's
    work is done, its publishers gone (the close() of each node, which may brake hardware, runs before
    the bound starts).
    """
    if executor is not None:
        getattr(executor, 'shutdown', lambda timeout_sec=None: True)(timeout_sec=1.0)
        for node in nodes:
            try:
                executor.remove_node(node)
            except Exception:       # noqa: BLE001 - already removed, or an executor without it
                pass
    for node in reversed(list(nodes)):
        close = getattr(node, 'close', None)
        if close is not None:
            close()
    bound_teardown(TEARDOWN_HANG, work_done=True)
    try:
        for node in reversed(list(nodes)):
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    finally:
        cancel_teardown_bound()


def bound_teardown(seconds: float, work_done: bool) -> None:
    """After `seconds` of wall time every thread's stack goes to stderr and the process ends, whatever it
    is doing: with TEARDOWN_HUNG_SIGNAL if its work is done, else with exit code 1.

    Neither needs the GIL. rclpy's teardown once hung inside destroy_node holding it, and a
    threading.Timer watchdog, which needs the GIL to run, never fired (a clean-clone suite run, 2026-12-25: the
    supervisor killed by the launcher after 19.6 s). faulthandler's watchdog is a C thread, and the kernel delivers
    the signal."""
    sys.stderr.flush()
    faulthandler.dump_traceback_later(seconds, exit=not work_done, file=sys.stderr)
    if work_done:
        signal.setitimer(signal.ITIMER_REAL, seconds + 0.5)   # after the stacks are written


def cancel_teardown_bound() -> None:
    signal.setitimer(signal.ITIMER_REAL, 0)
    faulthandler.cancel_dump_traceback_later()


class RateLoop:
    """Absolute-deadline periodic loop: sleep most of the period, spin the rest.

    Plain timers in rclpy drift and jitter by milliseconds; this keeps the
    phase and reports late wake-ups.
    """

    def __init__(self, period: float, spin_margin: float = 0.0003):
        self.period = period
        self.spin_margin = spin_margin
        self.next = time.perf_counter() + period
        self.missed = 0

    def wait(self) -> float:
        """Block until the next deadline; returns the wake-up lateness (s)."""
        remaining = self.next - time.perf_counter()
        if remaining > self.spin_margin:
            time.sleep(remaining - self.spin_margin)
        while time.perf_counter() < self.next:
            pass
        late = time.perf_counter() - self.next
        self.next += self.period
        if late > self.period:
            self.missed += 1
            self.next = time.perf_counter() + self.period   # re-phase after an overrun
        return late
