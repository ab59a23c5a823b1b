"""shut_down: the executor first, each node removed from it, closed, destroyed; a hung teardown is reported
and ends the process (no ROS graph: stand-in executor and nodes)."""
import subprocess
import sys
import textwrap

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


def test_a_teardown_that_hangs_is_reported_with_the_stacks_and_the_process_exits():
    script = textwrap.dedent('''
        import time
        from cdlr_common import node as cn
        cn.TEARDOWN_HANG = 0.3

        class Hung:
            def destroy_node(self):
                time.sleep(60)

        cn.shut_down(None, [Hung()])
        print('not reached')
    ''')
    r = subprocess.run([sys.executable, '-c', script], capture_output=True, text=True, timeout=30)
    assert r.returncode == 0
    assert 'not reached' not in r.stdout
    assert 'rclpy teardown (destroy_node, shutdown) not finished after 0.3 s' in r.stderr
    assert 'in destroy_node' in r.stderr              # the hung thread's stack
