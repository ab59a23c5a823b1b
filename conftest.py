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

import pytest  # noqa: E402

# DDS isolation: discovery limited to this machine for every node a test starts.
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')


@pytest.fixture
def domain_id():
    """A ROS_DOMAIN_ID of this test alone, reserved machine-wide (its nodes and its probe node use it)."""
    from cdlr_sim.testing import allocate_domain_id, release_domain_id
    d = allocate_domain_id()
    yield d
    release_domain_id(d)


def pytest_collection_modifyitems(config, items):
    if os.environ.get('CDLR_FULL') == '1':
        return
    skip = pytest.mark.skip(reason='slow: run with CDLR_FULL=1 (see README, "Tests")')
    for item in items:
        if 'slow' in item.keywords:
            item.add_marker(skip)
