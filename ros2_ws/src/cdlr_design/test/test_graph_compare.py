"""`design compare-graph` without DDS: its ROS_DOMAIN_ID is a machine-wide cdlr_bag.domains
reservation, held over both runs and given back after; the comparison files it writes."""
import fcntl
import json
import os
from types import SimpleNamespace

from cdlr_bag import domains
from cdlr_design import graph_compare
from cdlr_model.config import DEFAULT_CONFIG_PATH


def _locked_elsewhere(domain_id: int) -> bool:
    """True if another open file description holds the id's lock (flock is per open, even in one process)."""
    fd = os.open(domains.lock_path(domain_id), os.O_CREAT | os.O_RDONLY, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        return True
    finally:
        os.close(fd)
    return False


def test_reserve_domain_takes_a_machine_wide_reservation_or_the_given_id():
    domain, reserved = graph_compare.reserve_domain()
    try:
        assert reserved and 1 <= domain <= 100
        assert _locked_elsewhere(domain)
    finally:
        domains.release_domain_id(domain)
    assert not _locked_elsewhere(domain)
    assert graph_compare.reserve_domain(42) == (42, False)


def _fake_runs(monkeypatch):
    seen = []

    def run_graph(session, robot_config, domain_id, summary_json, duration=None, extra_sets=(), timeout=None):
        seen.append((robot_config, domain_id, _locked_elsewhere(domain_id)))
        summary = {'samples': 3000, 'estop': False, 's_index': {'min': 0.2, 'mean': 0.25 if robot_config else 0.3}}
        return {'returncode': 0, 'summary': summary, 'wall_s': 1.0, 'stdout': '', 'stderr': '', 'command': []}
    monkeypatch.setattr(graph_compare, 'run_graph', run_graph)
    monkeypatch.setattr(graph_compare, 'session_path', lambda s: '/sessions/' + s)
    return seen


def _args(out, domain_id=None):
    return SimpleNamespace(optimized=DEFAULT_CONFIG_PATH, domain_id=domain_id, out=str(out), session='e1_none.yaml',
                           duration=1.0, set=[], format='json')


def test_compare_holds_its_reservation_over_both_runs_and_releases_it(monkeypatch, tmp_path, capsys):
    seen = _fake_runs(monkeypatch)
    assert graph_compare.main(_args(tmp_path)) == 0
    (_, d1, held1), (cfg2, d2, held2) = seen
    assert d1 == d2 and held1 and held2 and cfg2 == DEFAULT_CONFIG_PATH
    assert not _locked_elsewhere(d1)                     # given back after the runs
    result = json.loads(capsys.readouterr().out)
    assert result['ok'] and result['domain_id'] == d1
    assert json.loads((tmp_path / 'comparison.json').read_text())['domain_id'] == d1
    md = (tmp_path / 'comparison.md').read_text()
    assert '| S_index mean | 0.3 | 0.25 |' in md and '| e-stop | False | False |' in md


def test_compare_uses_a_given_domain_id_as_it_is(monkeypatch, tmp_path, capsys):
    seen = _fake_runs(monkeypatch)
    assert graph_compare.main(_args(tmp_path, domain_id=97)) == 0
    assert [d for _, d, _ in seen] == [97, 97]
    assert json.loads(capsys.readouterr().out)['domain_id'] == 97


def test_a_bad_optimised_yaml_is_refused_before_any_run(monkeypatch, tmp_path, capsys):
    seen = _fake_runs(monkeypatch)
    bad = tmp_path / 'bad.yaml'
    bad.write_text('not: a robot\n')
    args = _args(tmp_path)
    args.optimized = str(bad)
    assert graph_compare.main(args) == 2
    assert seen == [] and 'error' in capsys.readouterr().out

