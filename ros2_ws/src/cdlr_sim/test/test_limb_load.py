"""cdlr_sim.limb_load: the locked prosthetic leg's lumped numbers and the force the cables must supply
along E1, against the multibody leg of cdlr_sim.leg (its equations of motion, not the lumped formula)."""
import numpy as np
import pytest

from cdlr_model.trajectories import E1FlexionExtension
from cdlr_sim.leg import LegPatient, leg_config, segment_parameters
from cdlr_sim.limb_load import e1_wrench, limb_model

G = 9.81


def test_limb_model_is_the_locked_prosthetic_leg():
    limb = limb_model()
    s = segment_parameters(leg_config({'variant': 'prosthetic'}))
    assert limb['mass'] == pytest.approx(10.0)
    assert limb['length'] == pytest.approx(0.42327 + 0.39681)
    assert limb['com'] == pytest.approx((s['m1'] * s['c1'] + s['m2'] * (s['L1'] + s['c2'])) / 10.0)
    assert limb['cuff_mass'] == 1.0 and limb['damping'] == 0.3
    np.testing.assert_allclose(limb['hip'], [0.25, 0.84, 1.2])
    other = limb_model({'hip': [0.2, 0.9, 1.3], 'thigh_length': 0.5, 'shank_length': 0.4})
    assert other['length'] == pytest.approx(0.9) and other['inertia'] > limb['inertia']
    np.testing.assert_allclose(other['hip'], [0.2, 0.9, 1.3])


@pytest.mark.parametrize('params', [{}, {'hip': [0.2, 0.9, 1.3], 'thigh_length': 0.5, 'shank_length': 0.4}])
def test_wrench_swings_the_multibody_leg_along_e1(params):
    """At E1 samples: the cuff force on the leg that gives LegPatient the path's hip acceleration is, along
    the swing, the cuff's inertia and weight minus e1_wrench's (the cuff's Newton equation); x is 0."""
    limb = limb_model(params)
    leg = LegPatient({'variant': 'prosthetic', **params})
    H = limb['hip']
    tr = E1FlexionExtension(*H, l_thigh=leg.seg['L1'], l_calf=leg.seg['L2'])
    t = np.linspace(0.0, tr.duration, 13, endpoint=False) + 0.1
    X, V, A = tr.sample(t)
    th, thd, thdd = tr.angle(t)
    w = e1_wrench(limb, X, V, A, G)
    np.testing.assert_allclose(w[:, 0], 0.0, atol=1e-12)
    for k in range(len(t)):
        q, qd = [th[k], 0.0], [thd[k], 0.0]
        ankle = leg.positions(q)[2]
        np.testing.assert_allclose(ankle, X[k], atol=1e-12)
        tangent = np.array([0.0, -(ankle - H)[2], (ankle - H)[1]]) / limb['length']
        # the cuff force on P is K_c (A - P) + C_c (A' - V): shift P along the swing to set it; q'' is affine in it
        acc = [leg.accelerations(q, qd, ankle - d * tangent, V[k])[0][0] for d in (0.0, 1e-3)]
        d = 1e-3 * (thdd[k] - acc[0]) / (acc[1] - acc[0])
        qdd, F = leg.accelerations(q, qd, ankle - d * tangent, V[k])
        assert qdd[0] == pytest.approx(thdd[k], abs=1e-9) and qdd[1] == pytest.approx(0.0, abs=1e-9)
        # the cuff (mass m_c): m_c A = w + F + m_c g, so w . t = m_c (A - g) . t - F . t
        expect = limb['cuff_mass'] * np.dot(A[k] - [0.0, 0.0, -G], tangent) - np.dot(F, tangent)
        assert np.dot(w[k], tangent) == pytest.approx(expect, rel=1e-7, abs=1e-9)


def test_patient_force_is_subtracted():
    limb = limb_model()
    tr = E1FlexionExtension()
    X, V, A = tr.sample(np.array([0.5, 3.0, 9.0]))
    F = np.array([1.0, -2.0, 10.0])
    np.testing.assert_allclose(e1_wrench(limb, X, V, A, G, F), e1_wrench(limb, X, V, A, G) - F)
