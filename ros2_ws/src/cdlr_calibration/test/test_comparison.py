"""The controller comparison on the calibrated robot (cdlr_calibration.comparison): a short run through the CLI.

The calibrated model is the packaged robot file of hardware seed 1 (--calibrated), so the test does not
simulate the 135 s excitation; the in-process calibration is cdlr_calibration.seeds' (its own tests)."""
import json

import pytest
from cdlr_calibration import comparison


@pytest.fixture(scope='module')
def study(tmp_path_factory):
    d = tmp_path_factory.mktemp('comparison')
    md, js = d / 'comparison.md', d / 'comparison.json'
    rc = comparison.main(['--seeds', '1', '--calibrated', '1=robot_calibrated_hw1.yaml', '--patients', 'stand_in',
                          '--admittances', 'none', 'variable', '--duration', '1.0', '--workers', '1',
                          '--markdown', str(md), '--json', str(js)])
    return rc, md.read_text(encoding='utf-8'), json.loads(js.read_text(encoding='utf-8'))


def test_every_run_is_there_and_ok(study):
    rc, _, data = study
    assert rc == 0
    runs = data['runs']
    assert {(r['model'], r['admittance']) for r in runs} == {(m, a) for m in comparison.MODELS
                                                             for a in ('none', 'variable')}
    assert all(r['status'] == 'ok' and r['seed'] == 1 and r['patient'] == 'stand_in' for r in runs)
    for r in runs:
        assert r['rmse_mm'] > 0 and 9.9 < r['force_rms_N'] < 10.1        # the 10 N stand-in in the cuff
        assert isinstance(r['would_stop'], bool)
        assert 0.0 <= r['below_s_star_fraction'] <= 1.0 and 0.0 <= r['slack_fraction'] <= 1.0
        assert len(r['slack_fraction_per_cable']) == 4
        assert r['would_stop'] == (r['first_stop_s'] is not None)      # the same causes as run_metrics
        assert r['first_stop_after_start_s'] is None or r['first_stop_after_start_s'] >= comparison.START_S


def test_the_calibrated_model_changes_the_runs(study):
    _, _, data = study
    by = {(r['model'], r['admittance']): r for r in data['runs']}
    for a in ('none', 'variable'):
        n, c = by[('nominal', a)], by[('calibrated', a)]
        assert abs(n['rmse_mm'] - c['rmse_mm']) > 0.1
        assert n['s_index_min'] != c['s_index_min']


def test_the_tables_have_their_structure(study):
    _, text, data = study
    lines = text.splitlines()
    head = next(i for i, line in enumerate(lines) if line.startswith('| patient | admittance | RMSE nominal'))
    rows = [line for line in lines[head + 2:head + 4]]
    assert [r.split(' | ')[1] for r in rows] == ['none', 'variable']
    assert all(r.count('|') == lines[head].count('|') for r in rows)
    assert '| stand_in | nominal |' in text and '| stand_in | calibrated |' in text
    per_seed = next(line for line in lines if line.startswith('| 1 | no |'))
    assert per_seed.count('->') == 2                     # none and variable, nominal -> calibrated
    f = {x['model']: x for x in data['findings']}
    assert f['calibrated']['paper_order'] is None        # no fixed admittance run: not asked
    assert f['calibrated']['variable_below_none'] in (0, 1) and f['calibrated']['seeds'] == 1
    assert len(data['summary']) == 4


def test_unknown_names_are_refused(capsys):
    with pytest.raises(SystemExit) as exc:
        comparison.main(['--seeds', '1', '--patients', 'nobody'])
    assert exc.value.code == 2
    assert 'nobody' in capsys.readouterr().err
