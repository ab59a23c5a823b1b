"""Project-wide test settings. The tests import the installed packages (scripts/test.sh builds and
sources the workspace first), so an undeclared dependency fails here as it would for a user; the
fixtures come from the cdlr_bringup pytest plugin (domain_id, cdlr_graph)."""
import os

import pytest

# Modules that run whole graphs, heaviest first (serial seconds on the 2-core VM, docs/testing.md#time).
# scripts/test.sh runs the suite on several workers (pytest-xdist, `--dist loadscope`: a module's tests
# stay on one worker, its module fixtures run once): these modules start first and the fast unit-test
# modules fill in behind them. Only the order matters.
HEAVY_FIRST = ('test_fault_injection', 'test_experiments', 'test_bag_replay_supervisor', 'test_graph_closed_loop',
               'test_soak', 'test_viz', 'test_safety_stop', 'test_maps_cli', 'test_hand_start',
               'test_graph_optimized', 'test_example_user_test', 'test_fidelity_graph', 'test_bag_record',
               'test_bag_play', 'test_launcher')


def pytest_collection_modifyitems(config, items):
    rank = {name: i for i, name in enumerate(HEAVY_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.stem, len(rank)))     # stable: file order otherwise
    if os.environ.get('CDLR_FULL') == '1':
        return
    skip = pytest.mark.skip(reason='slow: run with CDLR_FULL=1 (see docs/testing.md)')
    for item in items:
        if 'slow' in item.keywords:
            item.add_marker(skip)
