"""The fault benchmark's steps that need no graph: a scenario's parameters, the supervisor's S*, and
what a run's messages and the driver's stats say (test_fault_injection.py runs the whole over DDS)."""
import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped

from cdlr_experiments import fault_benchmark as fb
from cdlr_model.config import default_config


def test_scenario_overrides_add_the_scenario_to_the_common_ones():
    o = fb.scenario_overrides(fb.SCENARIOS['out_of_safe_region'], '/tmp/s.json', record=True)
    assert o['cdlr_driver']['stats_file'] == '/tmp/s.json' and o['cdlr_driver']['min_truth_subscribers'] == 2
    assert o['cdlr_fsmva']['trajectory_params'] == fb.json.dumps(fb.TOWARD_WALL)
    o = fb.scenario_overrides(fb.SCENARIOS['garbage_command'], 's', record=False)
    assert o['cdlr_driver']['exclusive_inputs'] is False and 'min_truth_subscribers' not in o['cdlr_driver']
    assert 'stats_file' not in fb.OVERRIDES['cdlr_driver'] and 'exclusive_inputs' not in fb.OVERRIDES['cdlr_driver']


def test_the_stop_threshold_is_the_supervisors_robot_config():
    assert fb.supervisor_stop_threshold({}) == default_config().estop_threshold
    params = {'/**': {'ros__parameters': {'robot_config': ''}},
              'cdlr_safety_supervisor': {'ros__parameters': {'robot_overrides': '{safety: {estop_threshold: 0.03}}'}},
              'cdlr_driver': {'ros__parameters': {'robot_overrides': '{safety: {estop_threshold: 0.5}}'}}}
    assert fb.supervisor_stop_threshold(params) == 0.03


def _diag(**kv):
    return DiagnosticArray(status=[DiagnosticStatus(values=[KeyValue(key=k, value=str(v)) for k, v in kv.items()])])


def test_the_supervisors_first_stop_and_its_last_rejection_counts():
    msgs = [_diag(rejected_encoders=1), _diag(stop_condition='slack_cable', stop_detail='cable 2', stop_time=2.5,
                                              stop_wall_ns=123, rejected_encoders=2),
            _diag(stop_condition='index_below_threshold', stop_time=3.0, rejected_encoders=4)]
    sup = fb._supervisor_stop(msgs)
    assert sup == {'stop': 'slack_cable', 'detail': 'cable 2', 'rejected': {'encoders': 4}, 'time': 2.5,
                   'wall_ns': 123}
    assert fb._supervisor_stop([_diag(rejected_tensions=0)])['stop'] == ''


def test_displacement_and_tracking_after_the_fault():
    tn = np.arange(5, dtype=np.int64) * 10**6                      # 1 ms samples
    P = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.001, 0.0, 0.0], [0.003, 0.0, 0.0], [0.002, 0.0, 0.0]])
    disp, P_fault = fb._displacement_after(P, tn, 0.002)            # from the sample before t_fault
    assert disp == pytest.approx(3.0) and list(P_fault) == [0.0, 0.0, 0.0]
    assert fb._displacement_after(P, tn, None) == (None, None)
    assert fb._displacement_after(P, tn, 0.010) == (None, None)     # no sample after the fault
    refs = []
    for k in (1, 3, 4):                                            # no reference at 2 ms
        m = PointStamped()
        m.header.stamp.nanosec = k * 10**6
        refs.append(m)
    assert fb._tracking_error_after(P, tn, refs, 0.002) == pytest.approx(3.0)
    assert fb._tracking_error_after(P, tn, refs[:1], 0.002) is None


def test_a_parameter_fault_is_timed_by_the_drivers_own_marks():
    sc = fb.SCENARIOS['nan_encoders']
    marks = {'fault_nan_burst_duration_wall_ns': 5, 'fault_nan_burst_wall_ns': 7}
    counters = {'fault_nan_burst_sim_t': 1.502}
    assert fb._parameter_fault_instant(sc, counters, marks, 3) == (7, 1.502)
    assert fb._parameter_fault_instant(sc, {}, {}, 3) == (3, None)


def test_the_publish_loop_paces_and_does_not_burst_after_its_own_stall(monkeypatch):
    """500 Hz in 10 ms batches; a 100 ms stall of the publisher is not caught up with a burst."""
    now = [0.0]
    sent = []

    class Pub:
        def publish(self, m):
            sent.append(now[0])

    class Graph:
        probe = None

        def spin_until(self, predicate, timeout):
            now[0] += timeout               # the wait passes
            if len(sent) == 25:             # the fifth batch: this process stalls for 100 ms
                now[0] += 0.1
            return predicate()

    monkeypatch.setattr(fb.time, 'monotonic', lambda: now[0])
    rate = fb._publish_loop(Graph(), [(Pub(), [object()])], 500.0, 0.5)
    batches = sorted(set(sent))
    assert all(sent.count(t) == 5 for t in batches)                       # 5 messages per batch, never more
    assert min(b - a for a, b in zip(batches, batches[1:])) >= 0.0099     # and never two batches at once
    assert rate < 500.0                                                   # the stall's messages are not made up
