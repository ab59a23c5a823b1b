"""The printed session summary reads right whatever the session did (no DDS)."""
import io

from cdlr_bringup.monitor import print_summary


def _printed(summary):
    out = io.StringIO()
    print_summary(summary, out)
    return out.getvalue()


def test_switch_line_with_and_without_switches():
    assert 'training-mode switches: 2 at t = 7.40, 10.84 s\n' in _printed(
        {'mode_switches': 2, 'mode_switch_times_s': [7.4, 10.84]})
    text = _printed({'mode_switches': 0, 'mode_switch_times_s': []})
    assert 'training-mode switches: 0\n' in text and 'at t' not in text
    text = _printed({'mode_switches': 12, 'mode_switch_times_s': [float(i) for i in range(10)]})
    assert 'training-mode switches: 12 at t = 0.00, ' in text and '9.00 s (the first 10)' in text


def test_stop_line_names_the_reason_only_for_a_stop():
    assert 'e-stop: no   brake: no\n' in _printed({'estop': False, 'brake': False, 'stop_reason': 'x'})
    assert 'e-stop: YES   brake: YES   reason: slack_cable' in _printed(
        {'estop': True, 'brake': True, 'stop_reason': 'slack_cable'})


def test_samples_the_supervisor_missed_are_printed_only_when_there_are_some():
    assert 'never evaluated' not in _printed({'estop': False})
    assert 'WARNING: the supervisor never evaluated 241 sensor samples' in _printed(
        {'supervisor_samples_missed': 241})
