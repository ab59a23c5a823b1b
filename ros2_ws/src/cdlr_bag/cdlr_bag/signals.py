"""Stopping a tool on SIGINT / SIGTERM with no lock taken in the signal handler.

Python runs a signal handler in the main thread, between two bytecodes of whatever that thread was
doing. A handler that calls `threading.Event.set()` takes the event's lock; when the main thread was
interrupted inside `Event.wait()` while it held that same lock (on its way into or out of the wait,
or preempted there by another Python thread), the handler waits for itself and the process never
ends. Measured here: 1 of 200 processes looping on `Event.wait(0.0001)` never exited on SIGTERM,
and the recorder hung once in ten suite runs (2026-12-24). The handler here sets a plain attribute;
the waiting side polls it.
"""
from __future__ import annotations

import os
import signal
import time

POLL = 0.01          # s: how late wait() may notice the flag (a signal does not shorten a sleep, PEP 475)


class StopFlag:
    """A stop request that a signal handler may set: threading.Event's is_set / set / wait, lock-free."""

    __slots__ = ('_set',)

    def __init__(self):
        self._set = False

    def set(self) -> None:
        self._set = True

    def is_set(self) -> bool:
        return self._set

    def wait(self, timeout: float | None = None) -> bool:
        """Until set or `timeout` s (None: until set); whether it is set. Short waits keep their precision
        (the player paces its messages with them)."""
        if timeout is None:
            while not self._set:
                time.sleep(POLL)
            return True
        end = time.monotonic() + timeout
        while not self._set:
            left = end - time.monotonic()
            if left <= 0:
                return False
            time.sleep(min(left, POLL))
        return True


def stop_on_signals(flag: StopFlag, again: str = '', signals=(signal.SIGINT, signal.SIGTERM)) -> None:
    """Each of `signals` sets `flag`; from the second on, `again` (if any) goes to stderr with one write(2)
    (no lock either: the tool's own logger holds one)."""
    seen = []

    def on_signal(signum, _frame):
        seen.append(signum)
        if len(seen) > 1 and again:
            os.write(2, (again.rstrip('\n') + '\n').encode())
        flag.set()
    for sig in signals:
        signal.signal(sig, on_signal)
    # a tool that does not stop can be asked where it is: SIGUSR1 dumps every thread's stack (as the nodes)
    import faulthandler
    faulthandler.register(signal.SIGUSR1, all_threads=True)
