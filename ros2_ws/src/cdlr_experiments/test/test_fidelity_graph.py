"""The presets through the real graph: the realistic robot with the prosthetic limb publishes the leg,
and the limb's start from hanging (the controller's pretension, the supervisor armed after it) runs."""
import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, PoseArray

import cdlr_common as rc
from cdlr_bringup.session import load_session, session_path
from cdlr_bringup.testing import GraphRun

pytestmark = [pytest.mark.integration]


def test_session_presets_fill_the_driver_parameters():
    _, params = load_session(session_path('e1_variable.yaml'))
    drv = params['cdlr_driver']['ros__parameters']
    assert drv['hardware'] == 'realistic' and drv['patient_type'] == 'constant'   # the main job: preset paper
    assert drv['patient_force'] == [0.0, 0.0, -10.0]
    assert params['cdlr_safety_supervisor']['ros__parameters']['tracker_disagreement'] == 0.025
    _, params = load_session(session_path('e1_variable.yaml'), preset='realistic')
    drv = params['cdlr_driver']['ros__parameters']
    assert drv['hardware'] == 'realistic' and drv['patient_type'] == 'leg'
    assert drv['index_arm_tension'] == 22.0            # the hanging start: both index rules arm when up
    assert params['cdlr_fsmva']['ros__parameters']['limb_length'] == 0.82008
    sup = params['cdlr_safety_supervisor']['ros__parameters']
    assert sup['start_pretension'] == 22.0
    assert sup['limb_length'] == 0.82008 and sup['limb_hip'] == [0.25, 0.84, 1.2]     # its limb rule
    _, params = load_session(session_path('e1_variable.yaml'), preset='ideal')
    assert params['cdlr_driver']['ros__parameters']['hardware'] == 'ideal'
    _, params = load_session(session_path('e2_groupA.yaml'), preset='realistic')
    drv = params['cdlr_driver']['ros__parameters']
    assert drv['hardware'] == 'realistic' and drv['patient_type'] == 'none'         # the session's own wins


def _values(msg: DiagnosticArray) -> dict:
    return {kv.key: kv.value for kv in msg.status[0].values}


@pytest.mark.timeout(240)
def test_realistic_preset_starts_the_limb_from_hanging_and_publishes_hip_knee_ankle(domain_id):
    # the shipped drive, the default 25 N floor (docs/safety.md)
    overrides = {'cdlr_driver': {'duration': 2.0}, 'cdlr_fsmva': {'admittance.mode': 'none', 'status_rate': 200.0}}
    with GraphRun(domain_id, 'e1_variable.yaml', overrides, preset='realistic',
                  topics={rc.LEG: PoseArray, rc.TRUE_POSITION: PointStamped, rc.REFERENCE: PointStamped,
                          rc.CONTROLLER_STATE: DiagnosticArray, rc.SAFETY_DIAGNOSTICS: DiagnosticArray}) as g:
        code = g.wait_finished(180)
    assert code == 0, g.logs()
    ctrl = [_values(m) for m in g.messages[rc.CONTROLLER_STATE]]
    sup = [_values(m) for m in g.messages[rc.SAFETY_DIAGNOSTICS]]
    # the controller holds the start pose in torque mode, then E1 starts; the supervisor arms after it
    assert any(c['limb_start'] == 'pretensioning' and c['t_ref'] == '0.000000' for c in ctrl), g.logs()
    assert ctrl[-1]['limb_start'] == 'ready', g.logs()
    assert any(s['start'] == 'pretensioning' for s in sup) and sup[-1]['start'] == 'armed', g.logs()
    assert 1.0 < float(sup[-1]['armed_at']) < 1.8
    assert all(s['estop'] == 'false' for s in sup), [s['stop_condition'] for s in sup if s['estop'] == 'true']
    assert max(float(c['t_ref']) for c in ctrl) > 0.2          # E1 ran after the start
    # the supervisor's limb rule judged the limb once armed: the pretension's load on the hip, the cuff's distance
    assert 15.0 < float(sup[-1]['limb_compression']) < 80.0, sup[-1]
    assert abs(float(sup[-1]['limb_length_error'])) < 0.025, sup[-1]
    legs = g.messages[rc.LEG]
    assert len(legs) >= 50                                          # 50 Hz over 1.5 s
    m = legs[-1]
    assert m.header.frame_id == rc.BASE_FRAME and len(m.poses) == 3
    hip, knee, ankle = (np.array([p.position.x, p.position.y, p.position.z]) for p in m.poses)
    np.testing.assert_allclose(hip, [0.25, 0.84, 1.2], atol=1e-12)
    assert np.linalg.norm(knee - hip) == pytest.approx(0.42327, abs=1e-9)
    assert np.linalg.norm(ankle - knee) == pytest.approx(0.39681, abs=1e-9)
    P = g.messages[rc.TRUE_POSITION][-1].point
    assert np.linalg.norm(ankle - [P.x, P.y, P.z]) < 0.02             # the ankle in the cuff (spring deflection)
