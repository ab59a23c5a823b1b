"""Project-wide test settings. The tests import the installed packages (scripts/test.sh builds and
sources the workspace first), so an undeclared dependency fails here as it would for a user; the
fixtures come from the cdlr_bringup pytest plugin (domain_id, cdlr_graph)."""
import os
import tempfile

import pytest

# Modules that run whole graphs, heaviest first (worker seconds of a 4-worker clean run on the 2-core
# VM, 2026-12-24: fault injection 228, the experiment runner 186, canopen graph 76, bag replay 73, ...).
# scripts/test.sh runs the suite on several workers (pytest-xdist, `--dist loadscope
# --no-loadscope-reorder`: a module's tests, or a class's, stay on one worker, its fixtures run once,
# and the modules go out in this order): these start first, the fast unit-test modules fill in behind.
HEAVY_FIRST = ('test_fault_injection', 'test_experiments', 'test_canopen_graph', 'test_bag_replay_supervisor',
               'test_graph_closed_loop', 'test_viz', 'test_compose', 'test_safety_stop', 'test_session_isolation',
               'test_maps_cli', 'test_hand_start', 'test_soak', 'test_closed_loop', 'test_graph_contract',
               'test_fidelity_graph', 'test_bag_play', 'test_example_user_test', 'test_bag_record',
               'test_error_budget', 'test_calibration_graph', 'test_launcher', 'test_estimator',
               'test_transport_loopback', 'test_simdata', 'test_session_end', 'test_bus', 'test_sweep')


def pytest_collection_modifyitems(config, items):
    rank = {name: i for i, name in enumerate(HEAVY_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.stem, len(rank)))     # stable: file order otherwise
    if os.environ.get('CDLR_FULL') == '1':
        return
    skip = pytest.mark.skip(reason='slow: run with CDLR_FULL=1 (see docs/testing.md)')
    for item in items:
        if 'slow' in item.keywords:
            item.add_marker(skip)


@pytest.fixture(scope='session', autouse=True)
def _temp_files_under_pytest_basetemp(tmp_path_factory):
    """Node logs, parameter files and bags the harness and the tools write go under pytest's basetemp
    (kept for the last three runs, then removed by pytest), not straight into /tmp, where every run
    left ~25 directories behind. The domain locks do not move (cdlr_bag.domains)."""
    base = str(tmp_path_factory.mktemp('tmp', numbered=False))
    old_env, old_dir = os.environ.get('TMPDIR'), tempfile.tempdir
    os.environ['TMPDIR'], tempfile.tempdir = base, base      # this worker and the processes it starts
    yield
    tempfile.tempdir = old_dir
    if old_env is None:
        os.environ.pop('TMPDIR', None)
    else:
        os.environ['TMPDIR'] = old_env
