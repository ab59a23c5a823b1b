"""The tools' stop on SIGINT / SIGTERM takes no lock in the signal handler (cdlr_bag.signals)."""
import os
import signal
import subprocess
import sys
import time

import pytest

from cdlr_bag import signals


@pytest.fixture
def sigusr2():
    """SIGUSR2 as the stop signal of the test, its handler restored afterwards."""
    old = signal.getsignal(signal.SIGUSR2)
    yield signal.SIGUSR2
    signal.signal(signal.SIGUSR2, old)


def test_a_signal_in_the_middle_of_a_wait_ends_it(sigusr2, monkeypatch):
    """The signal arrives inside wait() (here: from its own sleep, where an Event would hold its lock on
    the way in or out); the handler returns, and wait() returns True."""
    flag = signals.StopFlag()
    signals.stop_on_signals(flag, signals=(sigusr2,))
    sleep = time.sleep
    calls = []

    def sleep_then_signal(seconds):
        calls.append(seconds)
        if len(calls) == 3:
            os.kill(os.getpid(), sigusr2)
        sleep(seconds)
    monkeypatch.setattr(signals.time, 'sleep', sleep_then_signal)
    t0 = time.monotonic()
    assert flag.wait(30.0) is True
    assert time.monotonic() - t0 < 5.0 and len(calls) <= 4
    assert flag.is_set()


def test_wait_times_out_and_keeps_short_waits_precise():
    flag = signals.StopFlag()
    t0 = time.monotonic()
    assert flag.wait(0.05) is False
    assert 0.05 <= time.monotonic() - t0 < 1.0
    assert flag.wait(0.0) is False
    flag.set()
    assert flag.wait(10.0) is True and flag.wait() is True


def test_the_second_signal_says_why_stopping_takes_a_moment():
    """In a process of its own (a real SIGTERM, twice): the notice goes to stderr, the flag is set once."""
    code = ('import os, signal, time\n'
            'from cdlr_bag.signals import StopFlag, stop_on_signals\n'
            'f = StopFlag(); stop_on_signals(f, "still closing")\n'
            'os.kill(os.getpid(), signal.SIGTERM); assert f.wait(5)\n'
            'os.kill(os.getpid(), signal.SIGTERM); time.sleep(0.05); print("done")\n')
    run = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == 'done' and run.stderr.count('still closing') == 1, run.stderr
