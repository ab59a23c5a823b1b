"""Closed loop over real DDS: driver, FSMVA controller and supervisor as separate processes.

Lockstep simulated time with the default sensor noise, quantisation and
latency switched on. Errors are measured against the simulation truth
(/cdlr/sim/true_position) at the stamps of the controller's reference.
"""
import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64

from cdlr_sim import ros_common as rc
from cdlr_sim.metrics import error_stats
from cdlr_sim.testing import GraphRun

pytestmark = [pytest.mark.integration]

TRACKING_TOPICS = {rc.TRUE_POSITION: PointStamped, rc.REFERENCE: PointStamped,
                   rc.CONTROLLER_STATE: DiagnosticArray, rc.SAFETY_INDEX: Float64}


def paired(g, a=rc.TRUE_POSITION, b=rc.REFERENCE):
    """(t, actual, desired) of the samples both topics have, by stamp."""
    def table(topic):
        return {rc.stamp_to_ns(m.header.stamp): (m.point.x, m.point.y, m.point.z) for m in g.messages[topic]}
    ta, tb = table(a), table(b)
    stamps = sorted(set(ta) & set(tb))
    return (np.array(stamps) * 1e-9, np.array([ta[s] for s in stamps]), np.array([tb[s] for s in stamps]))


def controller_states(g):
    rows = []
    for m in g.messages[rc.CONTROLLER_STATE]:
        kv = {v.key: v.value for v in m.status[0].values}
        rows.append((rc.stamp_to_ns(m.header.stamp) * 1e-9, kv))
    return rows


def run_e1(domain_id, admittance, duration, timeout=240, **fsmva):
    overrides = {'cdlr_driver': {'duration': duration}, 'cdlr_fsmva': {'admittance': admittance, **fsmva}}
    with GraphRun(domain_id, 'e1_variable.yaml', overrides, topics=TRACKING_TOPICS,
                  latched_topics={rc.ESTOP: Bool}) as g:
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


@pytest.mark.timeout(420)
def test_e1_fixed_admittance_trend_larger_parameters_smaller_deviation(domain_id):
    """The paper's trend under the 10 N force: small > medium > large deviation from X_d."""
    deviation = {}
    for i, name in enumerate(('small', 'medium', 'large')):
        g = run_e1(_next_domain(domain_id, i), name, 5.0)
        t, P, Xd = paired(g)
        deviation[name] = error_stats(P, Xd).rmse
    print('E1 fixed admittance RMSE vs X_d (mm):', {k: round(v * 1e3, 3) for k, v in deviation.items()})
    assert deviation['small'] > deviation['medium'] > deviation['large'] > 0.5e-3


def _next_domain(base, i):
    return 1 + (base - 1 + 37 * (i + 1)) % 100


@pytest.mark.timeout(300)
def test_e1_variable_admittance_switches_at_reversal_and_follows_the_law(domain_id):
    g = run_e1(domain_id, 'variable', 9.0)
    rows = controller_states(g)
    modes = [kv['mode'] for _, kv in rows]
    switches = [t for (t, a), (_, b) in zip(((t, kv['mode']) for t, kv in rows),
                                            ((t, kv['mode']) for t, kv in rows[1:])) if a != b]
    assert modes[0] == 'active' and modes[-1] == 'passive', modes[:3] + modes[-3:]
    assert len(switches) == 1, switches
    assert 7.0 < switches[0] < 8.0, switches       # the motion reverses at 7.3 s
    # M_d, B_d, K_d follow S_index by the adjustment law (paper table, SI: N s^2/mm -> x1e3 kg)
    law = {'active': (30e3, 5e3, 5e3, 2e3, 10e3, 3e3), 'passive': (15e3, -0.6e3, 2e3, -0.2e3, 5e3, -0.5e3)}
    checked = 0
    for t, kv in rows:
        if abs(t - switches[0]) < 1.0 or t < 0.5:
            continue                                   # rate-limited transition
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


@pytest.mark.timeout(300)
def test_same_seed_gives_bitwise_equal_tensions(domain_id):
    runs = []
    for i in range(2):
        overrides = {'cdlr_driver': {'duration': 1.5, 'seed': 7}, 'cdlr_fsmva': {'admittance': 'variable'}}
        with GraphRun(_next_domain(domain_id, i), 'e1_variable.yaml', overrides,
                      topics={rc.TENSIONS: JointState, rc.ENCODERS: JointState}) as g:
            assert g.wait_finished(200) == 0, g.logs()
        runs.append((np.array([m.effort for m in g.messages[rc.TENSIONS]]),
                     np.array([m.position for m in g.messages[rc.ENCODERS]])))
    (T1, E1), (T2, E2) = runs
    assert T1.shape == (1501, 4)
    assert T1.tobytes() == T2.tobytes()
    assert E1.tobytes() == E2.tobytes()
    # and the seed matters: the load-cell noise is not frozen
    assert np.std(np.diff(T1[:, 0])) > 0.1
