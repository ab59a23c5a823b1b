"""ChildProcess: a child that does not stop on SIGINT is asked for its stacks (SIGUSR1), then killed."""
import sys
import time

import pytest

from cdlr_bringup.launcher import report_exits
from cdlr_bringup.processes import ChildProcess, ProcessGroup

HANGS = ('import faulthandler, signal, time\n'
         'faulthandler.register(signal.SIGUSR1, all_threads=True)\n'
         'signal.signal(signal.SIGINT, signal.SIG_IGN)\n'
         'print("ready", flush=True)\n'
         'def stuck_in_shutdown():\n'
         '    time.sleep(60)\n'
         'stuck_in_shutdown()\n')


@pytest.mark.timeout(30)
def test_a_child_that_ignores_sigint_is_killed_with_its_stack_in_the_output():
    child = ChildProcess('hanging', [sys.executable, '-c', HANGS])
    while 'ready' not in child.tail():
        assert child.alive(), child.tail()
        time.sleep(0.01)
    code = child.stop(timeout=0.5)
    assert code < 0 and child.killed_after == 0.5
    assert 'stuck_in_shutdown' in child.tail(), child.tail()     # where it hung


@pytest.mark.timeout(30)
def test_a_child_that_stops_is_not_marked_killed():
    # SIGINT as a node handles it (run_node installs its handler): a background job inherits SIGINT ignored
    stops = ('import signal, time; signal.signal(signal.SIGINT, signal.default_int_handler); '
             'print("ready", flush=True); time.sleep(60)')
    child = ChildProcess('quick', [sys.executable, '-c', stops])
    while 'ready' not in child.tail():        # SIGINT before Python's handler exists would be another test
        assert child.alive(), child.tail()
        time.sleep(0.01)
    assert child.stop(timeout=10.0) != 0 and child.killed_after is None   # KeyboardInterrupt


@pytest.mark.timeout(30)
def test_a_child_that_ended_itself_after_a_hung_teardown_counts_as_clean_and_is_named(capsys):
    # what cdlr_common.node.bound_teardown does once a node's work is done and rclpy's teardown hangs
    ends = ('import signal, time; signal.signal(signal.SIGINT, lambda *a: signal.setitimer(signal.ITIMER_REAL, 0.1)); '
            'print("ready", flush=True); time.sleep(60)')
    group = ProcessGroup()
    child = group.start('supervisor', [sys.executable, '-c', ends])
    while 'ready' not in child.tail():
        assert child.alive(), child.tail()
        time.sleep(0.01)
    codes = group.stop_all(timeout=10.0)
    assert codes == {'supervisor': 0} and child.teardown_hung and child.killed_after is None
    assert report_exits(group, codes, 0) == 0
    assert "node 'supervisor' finished its work, but rclpy's teardown" in capsys.readouterr().err


class _EndsBetweenPolls:
    """A driver whose exit 0 lands between supervise()'s two looks at it (seen once in a clean-clone run:
    'node driver exited with code 0', the session failed)."""

    def __init__(self):
        self.polls = 0
        self.name, self.cmd, self.killed_after = 'driver', ['/x/driver'], None

    @property
    def returncode(self):
        self.polls += 1
        return None if self.polls == 1 else 0

    def describe_exit(self):
        return "node 'driver' exited with code 0"


def test_supervise_takes_a_driver_ending_between_its_two_looks_as_the_normal_end():
    from cdlr_bringup.launcher import supervise
    group = ProcessGroup()
    driver = group.children['driver'] = _EndsBetweenPolls()
    supervise(group, wall_timeout=5.0, finished='driver')        # returns; raised LaunchError before the fix
    assert driver.polls >= 3


def _held_elsewhere(domain_id):
    """What a third process sees: is the id's reservation held?"""
    import subprocess
    code = ('import fcntl, os; from cdlr_bag import domains\n'
            f'fd = os.open(domains.lock_path({domain_id}), os.O_CREAT | os.O_RDONLY)\n'
            'try:\n    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB); print("free")\n'
            'except OSError:\n    print("held")\n')
    return subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=60,
                          check=True).stdout.strip()


@pytest.mark.timeout(60)
def test_a_node_holds_its_domain_after_the_process_that_reserved_it_let_go():
    import os

    from cdlr_bag.domains import allocate_domain_id, release_domain_id
    d = allocate_domain_id()
    child = ChildProcess('orphan', [sys.executable, '-c', 'import time; print("ready", flush=True); time.sleep(60)'],
                         env={**os.environ, 'ROS_DOMAIN_ID': str(d)})
    try:
        while 'ready' not in child.tail():
            assert child.alive(), child.tail()
            time.sleep(0.01)
        release_domain_id(d)                  # as if the launcher or the test process had been killed
        assert _held_elsewhere(d) == 'held'   # the node that lives on keeps the next graph out
    finally:
        child.kill()
    assert _held_elsewhere(d) == 'free'
