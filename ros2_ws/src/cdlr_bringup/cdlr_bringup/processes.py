"""Child processes of a graph: started like `ros2 run`, output kept, failures noticed, stopped in order.

The launcher and the test harness both run nodes through ChildProcess, so a
node that exits during start-up or the run is reported the same way: its name,
its exit code and the last lines it printed.
"""
from __future__ import annotations

import collections
import os
import signal
import subprocess
import threading
import time

from cdlr_bag import domains

# A node whose rclpy teardown hung after its work was done ends itself with this signal
# (cdlr_common.node.bound_teardown; the recorder likewise): read as exit code 0, and named.
TEARDOWN_HUNG_CODE = -signal.SIGALRM

# how long every node of a graph gets to stop after SIGINT (wall s) before it is killed: a few s on an
# idle machine, but a 2-core machine running two graphs and a test suite has taken over 10
STOP_TIMEOUT = 20.0


class ChildProcess:
    """One executable as its own process; its output goes to a log file and, optionally, to a stream.

    The last lines are kept in memory for error messages (`tail()`).
    """

    def __init__(self, name: str, cmd: list[str], env: dict | None = None, log_path: str | None = None,
                 echo=None, tail_lines: int = 40):
        self.name = name
        self.cmd = list(cmd)
        self.log_path = log_path
        self._echo = echo
        self._tail = collections.deque(maxlen=tail_lines)
        self._log = open(log_path, 'w', encoding='utf-8') if log_path else None
        # the child holds its domain's reservation too (cdlr_bag.domains): if this process is killed, the
        # nodes that outlive it keep their domain from the next graph
        lock = domains.reservation_fd((os.environ if env is None else env).get('ROS_DOMAIN_ID'))
        self.proc = subprocess.Popen(self.cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env,
                                     text=True, errors='replace', bufsize=1,
                                     pass_fds=() if lock is None else (lock,))
        self.killed_after: float | None = None     # set when it had to be killed after this many s
        self.teardown_hung = False                 # it ended itself after its work: rclpy's teardown hung
        self._reader = threading.Thread(target=self._pump, name=f'output of {name}', daemon=True)
        self._reader.start()

    def _pump(self) -> None:
        for line in self.proc.stdout:
            self._tail.append(line.rstrip('\n'))
            if self._log is not None:
                self._log.write(line)
                self._log.flush()
            if self._echo is not None:
                try:
                    self._echo.write(line)
                    self._echo.flush()
                except (OSError, ValueError):
                    pass

    @property
    def returncode(self) -> int | None:
        return self._clean(self.proc.poll())

    def _clean(self, code: int | None) -> int | None:
        if code == TEARDOWN_HUNG_CODE:
            self.teardown_hung = True
            return 0
        return code

    def alive(self) -> bool:
        return self.proc.poll() is None

    def tail(self, n: int | None = None) -> str:
        lines = list(self._tail)
        return '\n'.join(lines[-n:] if n else lines)

    def output(self) -> str:
        """Everything it printed so far (from the log file), or the kept tail without one."""
        if self.log_path is None:
            return self.tail()
        with open(self.log_path, encoding='utf-8', errors='replace') as f:
            return f.read()

    def send_signal(self, sig) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(sig)

    def wait(self, timeout: float) -> int:
        """Exit code; after `timeout` wall seconds SIGUSR1 (a node started by run_node prints every thread's
        stack: where it hangs), then SIGKILL; `killed_after` records the timeout."""
        try:
            code = self.proc.wait(timeout=max(0.1, timeout))
        except subprocess.TimeoutExpired:
            self.killed_after = timeout
            self.send_signal(signal.SIGUSR1)
            try:
                code = self.proc.wait(timeout=1.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                code = self.proc.wait()
        self._reader.join(timeout=2.0)
        if self._log is not None and not self._log.closed:
            self._log.close()
        return self._clean(code)

    def stop(self, sig=signal.SIGINT, timeout: float = 10.0) -> int:
        self.send_signal(sig)
        return self.wait(timeout)

    def kill(self) -> None:
        self.proc.kill()
        self.wait(5.0)

    def describe_exit(self) -> str:
        code = self.proc.poll()
        how = f'was killed by signal {-code}' if code is not None and code < 0 else f'exited with code {code}'
        last = self.tail(8)
        return f"node '{self.name}' ({' '.join(os.path.basename(c) for c in self.cmd[:1])}) {how}" + \
            (f':\n{last}' if last else '')


class ProcessGroup:
    """The children of one graph, in start order."""

    def __init__(self):
        self.children: dict[str, ChildProcess] = {}

    def start(self, name: str, cmd: list[str], **kwargs) -> ChildProcess:
        child = ChildProcess(name, cmd, **kwargs)
        self.children[name] = child
        return child

    def exited(self, expected: set[str] = frozenset()) -> list[ChildProcess]:
        """Children that have exited, except those in `expected` that exited with code 0."""
        return [c for n, c in self.children.items()
                if c.returncode is not None and not (n in expected and c.returncode == 0)]

    def stop_all(self, timeout: float = STOP_TIMEOUT) -> dict[str, int]:
        """SIGINT every child (reverse start order), then SIGKILL what is left; returns exit codes."""
        for child in reversed(list(self.children.values())):
            child.send_signal(signal.SIGINT)
        deadline = time.monotonic() + timeout
        return {name: child.wait(deadline - time.monotonic()) for name, child in self.children.items()}
