"""The recorder's rclpy teardown is bounded without the GIL: once its bag is closed a hang ends the process
with SIGALRM (the launcher reads it as exit 0); before that, with exit code 1 (no ROS graph: stand-ins)."""
import signal
import subprocess
import sys
import textwrap

import pytest

SCRIPT = textwrap.dedent('''
    import ctypes, sys
    from cdlr_bag import record_cli
    record_cli.TEARDOWN_HANG = 0.3

    class HungNode:
        def destroy_node(self):
            ctypes.PyDLL(None).sleep(60)       # holding the GIL, as rclpy's teardown once did

    class Rclpy:
        @staticmethod
        def ok():
            return False

    record_cli._bounded_teardown(HungNode(), Rclpy, int(sys.argv[1]))
    print('not reached')
''')


@pytest.mark.parametrize('code, expected', [(0, -signal.SIGALRM), (1, 1)])
def test_a_hung_teardown_ends_the_recorder_with_its_stacks(code, expected):
    r = subprocess.run([sys.executable, '-c', SCRIPT, str(code)], capture_output=True, text=True, timeout=30)
    assert r.returncode == expected, (r.returncode, r.stderr)
    assert 'not reached' not in r.stdout and 'in destroy_node' in r.stderr, r.stderr
