"""Closed loop over real DDS: driver, FSMVA controller and supervisor, composed in one process for the
full E1 cycle (a result; lockstep gives the same messages) and both ways for the same-seed check.

Lockstep simulated time with the default sensor noise, quantisation and
latency switched on. Errors are measured against the simulation truth
(/cdlr/sim/true_position) at the stamps of the controller's reference.
"""
import numpy as np
import pytest
from geometry_msgs.msg import PointStamped
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64

import cdlr_common as rc
from cdlr_bringup.testing import GraphRun, allocate_domain_id
from cdlr_model.metrics import error_stats

pytestmark = [pytest.mark.integration]

# The admittance trends and the variable-admittance law are tested from recorded bags in
# test_experiments.py (the runner's short E1 runs), not repeated here.
TRACKING_TOPICS = {rc.TRUE_POSITION: PointStamped, rc.REFERENCE: PointStamped, rc.SAFETY_INDEX: Float64}


def paired(g, a=rc.TRUE_POSITION, b=rc.REFERENCE):
    """(t, actual, desired) of the samples both topics have, by stamp."""
    def table(topic):
        return {rc.stamp_to_ns(m.header.stamp): (m.point.x, m.point.y, m.point.z) for m in g.messages[topic]}
    ta, tb = table(a), table(b)
    stamps = sorted(set(ta) & set(tb))
    return (np.array(stamps) * 1e-9, np.array([ta[s] for s in stamps]), np.array([tb[s] for s in stamps]))


def run_e1(domain_id, admittance, duration, timeout=240, **fsmva):
    overrides = {'cdlr_driver': {'duration': duration}, 'cdlr_fsmva': {'admittance.mode': admittance, **fsmva}}
    with GraphRun(domain_id, 'e1_variable.yaml', overrides, topics=TRACKING_TOPICS,
                  latched_topics={rc.ESTOP: Bool}, compose=True) as g:
        code = g.wait_finished(timeout)
    assert code == 0, g.logs()
    assert all(c == 0 for c in g.exit_codes.values()), (g.exit_codes, g.logs())
    assert not any(m.data for m in g.messages[rc.ESTOP]), g.logs()
    return g


@pytest.mark.timeout(300)
def test_e1_without_admittance_tracks_below_1mm(domain_id, record_property):
    g = run_e1(domain_id, 'none', 14.6)
    t, P, Xd = paired(g)
    assert len(t) == 14601                      # every step, nothing lost
    stats = error_stats(P, Xd)
    record_property('e1_none_rmse_mm', stats.rmse * 1e3)
    print(f'E1 no admittance: RMSE {stats.rmse * 1e3:.4f} mm, mean {stats.mean * 1e3:.4f} mm, '
          f'max {stats.max * 1e3:.4f} mm (paper hardware: 3.87 mm RMSE)')
    assert stats.rmse < 1e-3
    assert stats.max < 3e-3
    # the reference really moves: the ankle rises ~110 mm and comes back
    assert np.ptp(Xd[:, 2]) > 0.1
    index = np.array([m.data for m in g.messages[rc.SAFETY_INDEX]])
    assert len(index) == len(t) and np.all(index > 0.01)


@pytest.mark.timeout(300)
def test_same_seed_gives_bitwise_equal_tensions(domain_id):
    """Separate processes, then the three composed in one: the same bytes."""
    runs = []
    for i in range(2):
        overrides = {'cdlr_driver': {'duration': 1.5, 'seed': 7}, 'cdlr_fsmva': {'admittance.mode': 'variable'}}
        with GraphRun(domain_id if i == 0 else allocate_domain_id(), 'e1_variable.yaml', overrides,
                      topics={rc.TENSIONS: JointState, rc.ENCODERS: JointState}, compose=i == 1) as g:
            assert g.wait_finished(200) == 0, g.logs()
        runs.append((np.array([m.effort for m in g.messages[rc.TENSIONS]]),
                     np.array([m.position for m in g.messages[rc.ENCODERS]])))
    (T1, E1), (T2, E2) = runs
    assert T1.shape == (1501, 4)
    assert T1.tobytes() == T2.tobytes()
    assert E1.tobytes() == E2.tobytes()
    # and the seed matters: the load-cell noise is not frozen
    assert np.std(np.diff(T1[:, 0])) > 0.1
