"""Experiments runner end to end: real graph (lockstep, DDS), one bag per run, metrics from the bags.

CI-short: E1 large, medium and small for 3 s (one class), E1 variable for 9 s and E2 group none for
6.5 s (line and the start of the small circle; another class): a class-scoped fixture each, so that
pytest-xdist (--dist loadscope) runs the two groups on two workers; each runs its graphs one at a
time beside the other workers (two at a time alone). The reports skip their GIFs (test_viz renders
one). CDLR_FULL=1 adds the 32 s E2 run (small circle vs the start of the large one, steps at 25 and 30 s).
"""
import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

from cdlr_experiments import catalog
from cdlr_experiments.analysis import AnalysisError, analyze_bag, load_bag, sanitize
from cdlr_experiments.runner import run_experiments

pytestmark = [pytest.mark.integration]

FIXED = {'e1_large': 3.0, 'e1_medium': 3.0, 'e1_small': 3.0}
VARIABLE_AND_E2 = {'e1_variable': 9.0, 'e2_groupnone': 6.5}


def _cli(*args, timeout=300):
    return subprocess.run([sys.executable, '-m', 'cdlr_experiments', *args], capture_output=True,
                          text=True, timeout=timeout)


def _run_short(tmp_path_factory, durations):
    out = str(tmp_path_factory.mktemp('experiments'))
    # two graphs at a time; one when the suite runs on several workers (scripts/test.sh): the other
    # workers run graphs of their own, and more than two at once on two cores starve the recorders
    jobs = 1 if os.environ.get('PYTEST_XDIST_WORKER') else 2
    runs = run_experiments(catalog.resolve(list(durations)), out, jobs=jobs, durations=durations, report=True,
                           animation=False)
    return out, {r.exp.name: r for r in runs}


def _metrics(short_runs, name):
    out, runs = short_runs
    r = runs[name]
    assert r.status == 'done', f'{name}: {r.error}'
    return r.metrics


def _check_run_reports(out, names):
    rep = os.path.join(out, 'report')
    for name in names:
        md = open(os.path.join(rep, f'{name}.md')).read()
        for png in ('path', 'error', 'tensions', 'sindex'):
            assert f'{name}_{png}.png' in md and os.path.getsize(os.path.join(rep, f'{name}_{png}.png')) > 1000
        assert not os.path.exists(os.path.join(rep, f'{name}_scene.gif'))      # animation=False
    return open(os.path.join(rep, 'summary.md')).read()


def test_catalog_resolves_names():
    assert [e.name for e in catalog.resolve(['all'])] == list(catalog.CATALOG)
    assert [e.name for e in catalog.resolve(['small', 'C'])] == ['e1_small', 'e2_groupC']
    assert len(catalog.resolve(['e1'])) == 5 and len(catalog.resolve(['e2'])) == 4
    with pytest.raises(KeyError):
        catalog.resolve(['e3'])
    assert all(os.path.isfile(catalog.session_path(e)) for e in catalog.CATALOG.values())


class TestFixedAdmittanceE1:
    """E1 with the small, medium and large fixed admittance, 3 s each; the analysis CLI and the reader."""

    @pytest.fixture(scope='class')
    @classmethod
    def short_runs(cls, tmp_path_factory):
        return _run_short(tmp_path_factory, FIXED)

    @pytest.mark.timeout(900)
    def test_larger_admittance_smaller_deviation(self, short_runs):
        large, medium, small = (_metrics(short_runs, f'e1_{n}') for n in ('large', 'medium', 'small'))
        for m in (large, medium, small):
            assert m['samples'] >= 2900 and not m['stop']['estop']
        rmse = [m['truth']['all']['rmse_mm'] for m in (small, medium, large)]
        print('E1 3 s RMSE vs X_d small/medium/large (mm):', rmse)
        assert rmse[0] > rmse[1] > rmse[2] > 0.05
        assert small['truth']['all']['rmse_mm'] > 1.5 * large['truth']['all']['rmse_mm']
        assert small['truth']['all']['mean_mm'] > large['truth']['all']['mean_mm']
        # the position loop tracks X_c in both: the deviation is the admittance's
        assert large['truth_vs_commanded']['all']['rmse_mm'] < 0.2
        # the tracker sees the same ordering (tracker samples vs the reference at their stamps)
        assert small['tracker']['all']['rmse_mm'] > large['tracker']['all']['rmse_mm']
        assert 150 < large['tracker']['all']['rate_hz'] < 210

    @pytest.mark.timeout(900)
    def test_analyze_cli_equals_runner_metrics(self, short_runs, tmp_path):
        out, runs = short_runs
        m = _metrics(short_runs, 'e1_large')
        bag = runs['e1_large'].bag        # written by the project's recorder (cdlr_bag record) via the launcher
        path = tmp_path / 'm.json'
        proc = _cli('analyze', bag, '--experiment', 'e1', '--json', str(path))
        assert proc.returncode == 0, proc.stderr
        cli = json.loads(path.read_text())
        ours = sanitize(m)
        for key in ('truth', 'tracker', 'truth_vs_commanded', 's_index', 'tensions', 'mode', 'admittance', 'stop',
                    'trend'):
            assert cli[key] == ours[key], key
        stored = json.loads(open(os.path.join(out, 'metrics', 'e1_large.json')).read())
        assert stored['truth'] == cli['truth']
        # the inferred experiment kind is the same
        assert analyze_bag(bag)['experiment'] == 'e1'

    @pytest.mark.timeout(900)
    def test_fast_decoder_matches_rclpy(self, short_runs):
        from geometry_msgs.msg import PointStamped
        from rclpy.serialization import deserialize_message
        from sensor_msgs.msg import JointState

        from cdlr_bag.reader import BagReader
        out, runs = short_runs
        d = load_bag(runs['e1_large'].bag)
        ref, tens = [], []
        for msg in BagReader(runs['e1_large'].bag).messages(topics=['/cdlr/reference', '/cdlr/tensions']):
            if msg.topic == '/cdlr/reference' and len(ref) < 50:
                p = deserialize_message(msg.data, PointStamped)
                ref.append((p.header.stamp.sec + p.header.stamp.nanosec * 1e-9, p.point.x, p.point.y, p.point.z))
            elif msg.topic == '/cdlr/tensions' and len(tens) < 50:
                tens.append(list(deserialize_message(msg.data, JointState).effort))
        np.testing.assert_array_equal(np.array(ref)[:, 0], d['t_ref'][:50])
        np.testing.assert_array_equal(np.array(ref)[:, 1:], d['ref'][:50])
        np.testing.assert_array_equal(np.array(tens), d['tens'][:50])
        assert len(d['index']) == len(d['t_index']) and d['n_index_unpaired'] <= 1

    @pytest.mark.timeout(900)
    def test_reports_written(self, short_runs):
        out, runs = short_runs
        summary = _check_run_reports(out, FIXED)
        assert '12.85' in summary and '4.29' in summary          # the paper's numbers side by side
        assert 'reproduced' in summary

    @pytest.mark.timeout(900)
    def test_missing_and_corrupt_bag_clear_error(self, short_runs, tmp_path):
        proc = _cli('analyze', str(tmp_path / 'nope'))
        assert proc.returncode == 1 and 'bag not found' in proc.stderr and 'Traceback' not in proc.stderr
        out, runs = short_runs
        bad = tmp_path / 'bad'
        shutil.copytree(runs['e1_small'].bag, bad)
        mcap = next(p for p in bad.iterdir() if p.suffix == '.mcap')
        data = mcap.read_bytes()
        mcap.write_bytes(data[:len(data) // 2])              # truncated: no summary, no footer
        proc = _cli('analyze', str(bad))
        assert proc.returncode == 1 and 'Traceback' not in proc.stderr
        assert 'experiments analyze:' in proc.stderr and str(bad) in proc.stderr, proc.stderr
        garbage = tmp_path / 'garbage'
        garbage.mkdir()
        (garbage / 'garbage_0.mcap').write_bytes(b'not an mcap file at all' * 10)
        with pytest.raises(AnalysisError):
            analyze_bag(str(garbage))


class TestVariableAdmittanceAndE2:
    """E1 with the variable admittance (9 s: the switch at the reversal) and E2 group none (6.5 s)."""

    @pytest.fixture(scope='class')
    @classmethod
    def short_runs(cls, tmp_path_factory):
        return _run_short(tmp_path_factory, VARIABLE_AND_E2)

    @pytest.mark.timeout(900)
    def test_variable_admittance_switch_and_phase_errors(self, short_runs):
        m = _metrics(short_runs, 'e1_variable')
        assert m['mode']['switches'] == 1
        assert 7.3 <= m['mode']['switch_times'][0] <= 7.8          # reversal at 7.3 s, detector dead band + dwell
        # the paper's trend: small error in the active phase, larger in the passive phase (ours 9 s: 0.78 < 0.92 mm)
        assert m['trend']['active_mean_mm'] < m['trend']['passive_mean_mm']
        adm = m['admittance']
        assert adm['M_d_z']['max'] > 2.5e4 and adm['M_d_z']['min'] < 2.0e4    # active ~30 t -> passive ~15 t
        # M_d, B_d, K_d follow the S_index the controller used, by the adjustment law (paper table, SI:
        # N s^2/mm -> x1e3 kg), away from the rate-limited transition at the switch
        law = {'active': (30e3, 5e3, 5e3, 2e3, 10e3, 3e3), 'passive': (15e3, -0.6e3, 2e3, -0.2e3, 5e3, -0.5e3)}
        t_switch = m['mode']['switch_times'][0]
        rows = load_bag(short_runs[1]['e1_variable'].bag)['cstate']
        checked = 0
        for t, kv in rows:
            if abs(t - t_switch) < 1.0 or t < 0.5:
                continue
            M0, a, B0, b, K0, c = law[kv['mode']]
            S = float(kv['S_index_used'])
            for axis in 'xyz':
                assert float(kv[f'M_d_{axis}']) == pytest.approx(M0 + (1 - S) * a, rel=2e-3)
                assert float(kv[f'B_d_{axis}']) == pytest.approx(B0 + (1 - S) * b, rel=2e-3)
                assert float(kv[f'K_d_{axis}']) == pytest.approx(K0 + (1 - S) * c, rel=2e-3)
            checked += 1
        assert checked > 100
        S_used = np.array([float(kv['S_index_used']) for _, kv in rows])
        assert 0.01 < S_used.min() < S_used.max() < 0.5      # the index is live, not a constant
        s = m['s_index']
        assert 0.01 < s['min'] <= s['mean'] <= s['max'] < 1

    @pytest.mark.timeout(900)
    def test_e2_short_step_at_5s(self, short_runs):
        m = _metrics(short_runs, 'e2_groupnone')
        assert not m['stop']['estop']
        assert m['truth']['all']['rmse_mm'] < 1.0
        per = m['s_index']['per_phase']
        assert per['small_circle']['mean'] < per['line1']['mean']
        step = m['trend']['steps']['5']
        assert step['ratio'] > 1.3, step          # a jump in S_use where the path turns onto the circle

    @pytest.mark.timeout(900)
    def test_reports_written(self, short_runs):
        out, runs = short_runs
        _check_run_reports(out, VARIABLE_AND_E2)
        rep = os.path.join(out, 'report')
        assert os.path.exists(os.path.join(rep, 'e2_groupnone_factors.png'))
        assert os.path.exists(os.path.join(rep, 'e1_variable_admittance.png'))

    @pytest.mark.timeout(900)
    def test_analysis_infers_the_experiment_kind(self, short_runs):
        out, runs = short_runs
        assert analyze_bag(runs['e2_groupnone'].bag)['experiment'] == 'e2'
        assert analyze_bag(runs['e1_variable'].bag)['experiment'] == 'e1'


def test_failed_run_reported_others_continue(tmp_path, monkeypatch):
    """A run whose graph fails is reported; the next one still runs (no graph needed: a stub)."""
    from cdlr_experiments import runner
    calls = []

    def fake_command(self):
        calls.append(self.exp.name)
        return [sys.executable, '-c', 'import sys; sys.exit(3)'] if self.exp.name == 'e1_small' else \
            [sys.executable, '-c', 'pass']
    monkeypatch.setattr(runner.Run, 'command', fake_command)
    runs = run_experiments(catalog.resolve(['e1_small', 'e1_large']), str(tmp_path), report=False)
    assert calls == ['e1_small', 'e1_large']
    assert runs[0].status == 'failed' and 'code 3' in runs[0].error
    assert runs[1].status == 'failed' and 'bag not found' in runs[1].error     # no bag recorded by the stub


@pytest.mark.slow
@pytest.mark.timeout(1200)
def test_e2_small_circle_safer_than_large(tmp_path):
    """32 s of E2 (no elastic element): S_use higher on the small circle than at the start of the large."""
    runs = run_experiments(catalog.resolve(['e2_groupnone']), str(tmp_path), durations={'e2_groupnone': 32.0},
                           report=False)
    m = runs[0].metrics
    assert runs[0].status == 'done', runs[0].error
    tr = m['trend']
    assert tr['s_small_circle_mean'] > tr['s_large_circle_mean']
    assert set(tr['steps']) == {'5', '25', '30'}
