"""shut_down: the executor first, each node removed from it, closed, destroyed; a hung teardown is reported
and ends the process (no ROS graph: stand-in executor and nodes)."""
import subprocess
import sys
import textwrap
import time

import pytest

from cdlr_common import node as cn


class _Executor:
    def __init__(self):
        self.calls = []

    def shutdown(self, timeout_sec=None):
        self.calls.append('shutdown')
        return True

    def remove_node(self, node):
        self.calls.append(f'remove {node.name}')


class _Node:
    def __init__(self, name, calls):
        self.name, self.calls = name, calls

    def close(self):
        self.calls.append(f'close {self.name}')

    def destroy_node(self):
        self.calls.append(f'destroy {self.name}')


def test_the_executor_lets_go_of_every_node_before_they_are_closed_and_destroyed():
    ex = _Executor()
    nodes = [_Node('supervisor', ex.calls), _Node('driver', ex.calls)]
    cn.shut_down(ex, nodes)
    assert ex.calls == ['shutdown', 'remove supervisor', 'remove driver', 'close driver', 'close supervisor',
                        'destroy driver', 'destroy supervisor']


HUNG_TEARDOWN = textwrap.dedent('''
    import ctypes, sys, time
    from cdlr_common import node as cn
    cn.TEARDOWN_HANG = 0.3

    class Hung:
        def destroy_node(self):
            if sys.argv[1] == 'holding-the-gil':
                ctypes.PyDLL(None).sleep(60)     # libc sleep without releasing the GIL, as rclpy's hung
            else:
                time.sleep(60)

    cn.shut_down(None, [Hung()])
    print('not reached')
''')


@pytest.mark.parametrize('how', ['releasing-the-gil', 'holding-the-gil'])
def test_a_teardown_that_hangs_ends_the_process_with_the_stacks(how):
    """Bounded without the GIL: a threading.Timer watchdog never fired on a hang inside rclpy."""
    t0 = time.monotonic()
    r = subprocess.run([sys.executable, '-c', HUNG_TEARDOWN, how], capture_output=True, text=True, timeout=30)
    assert r.returncode == -cn.TEARDOWN_HUNG_SIGNAL, (r.returncode, r.stderr)
    assert time.monotonic() - t0 < 20
    assert 'not reached' not in r.stdout
    assert 'in destroy_node' in r.stderr, r.stderr              # the hung thread's stack


def test_a_teardown_that_finishes_cancels_the_bound():
    script = textwrap.dedent('''
        import time
        from cdlr_common import node as cn
        cn.TEARDOWN_HANG = 0.3

        class Quick:
            def destroy_node(self):
                pass

        cn.shut_down(None, [Quick()])
        time.sleep(1.0)                       # past the bound: nothing fires
        print('finished')
    ''')
    r = subprocess.run([sys.executable, '-c', script], capture_output=True, text=True, timeout=30)
    assert r.returncode == 0 and 'finished' in r.stdout and 'Thread' not in r.stderr, r.stderr


def test_a_bound_before_the_work_is_done_exits_1():
    script = textwrap.dedent('''
        import ctypes
        from cdlr_common import node as cn
        cn.bound_teardown(0.3, work_done=False)
        ctypes.PyDLL(None).sleep(60)
    ''')
    r = subprocess.run([sys.executable, '-c', script], capture_output=True, text=True, timeout=30)
    assert r.returncode == 1 and 'Timeout' in r.stderr, (r.returncode, r.stderr)
