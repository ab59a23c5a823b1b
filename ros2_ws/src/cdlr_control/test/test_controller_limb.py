"""FsmvaController with a limb on a hip (limb_length > 0): the constrained distribution, its loops, no DDS."""
import numpy as np
import pytest

from cdlr_control.controller import FsmvaController
from cdlr_model.config import default_config
from cdlr_model.kinematics import unit_vectors
from cdlr_model.limb_statics import limb_direction
from cdlr_sim.plant import Plant

HIP = np.array([0.25, 0.84, 1.2])
LIMB = {'limb_length': 0.82008, 'limb_start': False}     # E1 from the first sample (the start: its own tests)


@pytest.fixture(scope='module')
def cfg():
    return default_config()


def _start(cfg, params=None):
    """The controller, the plant's start angles and speeds, and tensions of a hanging 1 kg cuff (~5.7 N)."""
    ctrl = FsmvaController(cfg, params or {})
    plant = Plant(cfg, ctrl.trajectory.initial_position, servo_velocity_gain=ctrl.servo_velocity_gain)
    st = plant.state
    u, _ = unit_vectors(cfg.pulleys, st.P)
    cuff = np.full(4, cfg.gravity / (4 * u[0, 2]))
    return ctrl, st.theta.copy(), st.omega.copy(), cuff


def test_no_limb_is_the_free_point(cfg):
    ctrl, th, om, T = _start(cfg)
    assert not ctrl.limb_on
    _, st = ctrl.step(0.0, th, om, T)
    assert np.isnan(st.limb_compression) and st.pretension_offset == 0.0


def test_limb_tensions_hold_the_floor_and_balance_perpendicular_to_the_limb(cfg):
    ctrl, th, om, T = _start(cfg, {**LIMB, 'limb_pretension_ramp': 0.0, 'limb_floor': 20.0})
    assert ctrl.limb_on
    _, st = ctrl.step(0.0, th, om, T)
    assert st.feasible and np.min(st.T_ff) == pytest.approx(20.0, abs=1e-6)
    u, _ = unit_vectors(cfg.pulleys, st.X_cmd)
    e, _ = limb_direction(st.X_cmd, HIP)
    F_ext = ctrl.m * ctrl.g - ctrl.m * ctrl._last_acc_c + st.F_hat      # what T_ff holds (force_feedforward)
    resid = u.T @ st.T_ff + F_ext
    assert np.linalg.norm(resid - np.dot(resid, e) * e) < 1e-9          # exact perpendicular to the limb
    # along the limb the cables pull c toward the hip; the limb's compression is c minus what w asks
    assert st.limb_compression == pytest.approx(np.dot(u.T @ st.T_ff, e) + np.dot(F_ext, e), rel=1e-9)


def test_floor_ramps_in_from_the_first_measured_tensions(cfg):
    ctrl, th, om, T = _start(cfg, {**LIMB, 'limb_pretension_ramp': 1.0, 'limb_floor': 20.0})
    _, st0 = ctrl.step(0.0, th, om, T)
    assert np.min(st0.T_ff) < 20.0 - 1.0                # the first plan is not the full floor (hanging: ~T)
    for k in range(1, 501):
        _, st = ctrl.step(k * 1e-3, th, om, T)
    assert ctrl._limb_floor_now() == pytest.approx(np.min(T) + (20.0 - np.min(T)) * 0.5, rel=1e-3)
    assert np.min(st.T_ff) == pytest.approx(ctrl._limb_floor_now(), rel=1e-3, abs=0.05)


def test_pretension_loop_moves_the_command_toward_the_hip_when_the_measured_pretension_is_short(cfg):
    ctrl, th, om, T = _start(cfg, {**LIMB, 'limb_pretension_ramp': 0.0, 'limb_pretension_gain': 1e-3,
                                   'limb_internal_gain': 0.0})
    for k in range(200):
        _, st = ctrl.step(k * 1e-3, th, om, T)          # the measured tensions stay at the hanging level
    e, _ = limb_direction(st.X_c, HIP)
    offset = st.X_cmd - st.X_c
    assert st.pretension_offset > 0 and np.dot(offset, e) == pytest.approx(st.pretension_offset, rel=1e-6)
    assert np.linalg.norm(offset - np.dot(offset, e) * e) < 1e-9


def test_internal_force_loop_shifts_the_drum_references_along_the_null_vector(cfg):
    common = {**LIMB, 'limb_pretension_ramp': 0.0, 'limb_pretension_gain': 0.0}
    ref, th, om, T = _start(cfg, {**common, 'limb_internal_gain': 0.0})
    ctrl, _, _, _ = _start(cfg, {**common, 'limb_internal_gain': 1e-3})
    _, st = ctrl.step(0.0, th, om, T)
    n = ctrl._limb_plan.null_basis[:, 1]
    T_meas = st.T_ff - 5.0 * n                          # measured internal force 5 N short along n
    ref.step(0.0, th, om, T)
    for k in range(1, 50):
        c_ref, _ = ref.step(k * 1e-3, th, om, T_meas)
        c, _ = ctrl.step(k * 1e-3, th, om, T_meas)
    psi = ctrl.internal.offset
    assert psi > 0
    d = c.angle_reference - c_ref.angle_reference
    np.testing.assert_allclose(d, psi / cfg.drum_radius * ctrl._limb_plan.null_basis[:, 1], atol=1e-9)


def test_home_at_start_zeroes_the_first_position_error(cfg):
    ctrl, th, om, T = _start(cfg, LIMB)
    th_off = th + np.array([0.05, -0.02, 0.03, 0.0])     # the model's lengths differ from the robot's
    cmd, _ = ctrl.step(0.0, th_off, om, T)
    np.testing.assert_allclose(cmd.angle_reference, th_off, atol=1e-12)
    cmd, _ = ctrl.step(1e-3, th_off, om, T)
    assert np.max(np.abs(cmd.angle_reference - th_off)) < 1e-3
    off, _, _, _ = _start(cfg, {**LIMB, 'limb_home_at_start': False})
    cmd, _ = off.step(0.0, th_off, om, T)
    assert np.max(np.abs(cmd.angle_reference - th_off)) > 0.01
    ctrl.reset()                                        # a reset forgets the homing
    assert ctrl._home_shift is None and ctrl._L0 == [float(v) for v in ctrl.L0]


def test_admittance_sees_the_force_perpendicular_to_the_limb(cfg):
    ctrl, _, _, _ = _start(cfg, LIMB)
    P = HIP - np.array([0.0, 0.0, 0.82008])
    F = ctrl._limb_perpendicular(np.array([1.0, 2.0, 30.0]), P)
    np.testing.assert_allclose(F, [1.0, 2.0, 0.0], atol=1e-12)


def test_limb_parameters_are_checked(cfg):
    for bad, name in [({'limb_hip': [0.25, 0.84]}, 'limb_hip'), ({'limb_length': -0.1}, 'limb_length'),
                      ({'limb_floor': 600.0}, 'limb_floor'), ({'limb_pretension_gain': -1.0}, 'limb_pretension_gain')]:
        with pytest.raises(ValueError, match=name):
            FsmvaController(cfg, bad)
    ctrl = FsmvaController(cfg, {**LIMB, 'limb_hip': [0.3, 0.8, 1.1]})
    assert ctrl.get_parameters()['limb_hip'] == [0.3, 0.8, 1.1]
    ctrl.set_parameters({'limb_floor': 18.0})
    assert ctrl.params.limb_floor == 18.0


def _pretensioned(T, floor=25.0):
    """Measured tensions after the start: the hanging ones raised to the floor."""
    return np.maximum(T, floor)


def test_the_start_holds_the_reference_in_torque_mode_until_every_cable_is_pretensioned(cfg):
    ctrl, th, om, T = _start(cfg, {'limb_length': 0.82008})     # limb_start is the default with a limb
    P0 = np.asarray(ctrl.trajectory.initial_position)
    cmd, st = ctrl.step(0.0, th, om, T)
    assert cmd.velocity_reference is None                       # torque mode: no velocity loop on the drives
    assert st.mode == 'pretension' and st.t_ref == 0.0
    np.testing.assert_allclose(st.X_d, P0)
    np.testing.assert_allclose(cmd.torque, ctrl.r * T, rtol=1e-9)   # the ramp starts at the first tensions
    plan = ctrl.start_ramp.plan
    assert np.min(plan) == pytest.approx(ctrl.params.limb_floor, abs=1e-6)   # the limb distribution at the start
    t, up = 1e-3, _pretensioned(T)
    while True:                                                 # every cable up: ready after the dwell (0.5 s)
        cmd, st = ctrl.step(t, th, om, up)
        if st.mode != 'pretension':
            break
        assert cmd.velocity_reference is None
        t += 1e-3
        assert t < 1.0
    assert t == pytest.approx(1e-3 + 0.5 + 0.05, abs=0.06)      # dwell, plus the floor check's 50 ms low-pass
    assert cmd.velocity_reference is not None and st.t_ref == 0.0   # E1 starts at this sample
    assert ctrl.start_decision.state == 'ready' and ctrl.start_check is None
    _, st2 = ctrl.step(t + 1e-3, th, om, up)
    assert st2.t_ref == pytest.approx(1e-3)


def test_a_failed_start_commands_nothing_more(cfg):
    ctrl, th, om, T = _start(cfg, {'limb_length': 0.82008, 'limb_start_timeout': 0.2, 'limb_start_dwell': 0.1})
    t, cmd = 0.0, None
    for k in range(300):                                       # hanging throughout: never pretensioned
        t = k * 1e-3
        cmd, st = ctrl.step(t, th, om, T)
        if cmd is None:
            break
    assert cmd is None and t == pytest.approx(0.2, abs=2e-3)
    d = ctrl.start_decision
    assert d.failed and d.reason == 'timeout' and 'cable' in d.detail
    assert st.mode == 'start_failed'
    assert ctrl.step(t + 1e-3, th, om, _pretensioned(T))[0] is None     # latched: no command ever again


def test_a_start_with_a_cable_caught_fails_at_once(cfg):
    ctrl, th, om, T = _start(cfg, {'limb_length': 0.82008})
    ctrl.step(0.0, th, om, T)
    high = T.copy()
    high[2] = 150.0
    cmd, _ = ctrl.step(1e-3, th, om, high)
    assert cmd is None and ctrl.start_decision.reason == 'over_tension' and 'cable 3' in ctrl.start_decision.detail


def test_start_parameters_are_checked(cfg):
    with pytest.raises(ValueError, match='limb_start_margin'):
        FsmvaController(cfg, {'limb_length': 0.82008, 'limb_floor': 3.0, 'limb_start_margin': 3.0})
    with pytest.raises(ValueError, match='limb_start_timeout'):
        FsmvaController(cfg, {'limb_length': 0.82008, 'limb_start_timeout': 0.0})
    FsmvaController(cfg, {'limb_floor': 3.0, 'limb_start_margin': 3.0})     # no limb: the start does not apply


def test_with_a_limb_the_cables_carry_the_cuff_and_the_leg_is_the_patient(cfg):
    free = FsmvaController(cfg, {})
    assert free.m == free.estimator.mass == cfg.total_mass == 10.0
    limb = FsmvaController(cfg, {**LIMB, 'limb_cuff_mass': 1.5})
    assert limb.m == limb.estimator.mass == 1.5          # the force estimate and the feed-forward
    assert limb.smc.m == cfg.total_mass                  # the sliding-mode law keeps the robot file's inertia
