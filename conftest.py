"""Makes the workspace's package sources importable for the library tests.

Library tests exercise the source tree directly (fast, no rebuild needed);
the integration tests start the installed executables of the colcon build.
"""
import os
import sys

_SRC = os.path.join(os.path.dirname(__file__), 'ros2_ws', 'src')
for _pkg in ('cdlr_sim', 'cdlr_safety', 'cdlr_control', 'cdlr_driver'):
    _path = os.path.join(_SRC, _pkg)
    if _path not in sys.path:
        sys.path.insert(0, _path)
