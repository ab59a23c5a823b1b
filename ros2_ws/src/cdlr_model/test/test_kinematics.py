"""Kinematics (model.md, "Kinematics") and configuration validation.

Cross-checks against finite differences and round trips, not snapshots.
"""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cdlr_model.config import ConfigError, default_config, load_config
from cdlr_model.kinematics import (
    EncoderPoseEstimator,
    Kinematics,
    KinematicsError,
    cable_lengths,
    default_home,
    jacobian,
    length_accelerations,
    length_rates,
    unit_vectors,
)

CFG = default_config()
B = CFG.pulleys

box = st.tuples(st.floats(0.02, 0.48), st.floats(0.02, 1.66), st.floats(0.3, 0.75)).map(np.array)


def test_unit_vectors_point_to_pulleys():
    P = np.array([0.25, 0.84, 0.5])
    u, L = unit_vectors(B, P)
    np.testing.assert_allclose(P + u * L[:, None], B, atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(u, axis=1), 1.0)
    assert np.all(u[:, 2] > 0)        # all pulleys above P


def test_unit_vectors_raise_on_pulley():
    with pytest.raises(KinematicsError):
        unit_vectors(B, B[0])


@settings(deadline=None, max_examples=40)
@given(box)
def test_jacobian_matches_finite_differences(P):
    J = jacobian(B, P)
    h = 1e-6
    fd = np.stack([(cable_lengths(B, P + h * e) - cable_lengths(B, P - h * e)) / (2 * h)
                   for e in np.eye(3)], axis=1)
    np.testing.assert_allclose(J, fd, atol=1e-8)


@settings(deadline=None, max_examples=30)
@given(box, st.tuples(*[st.floats(-0.5, 0.5)] * 3).map(np.array),
       st.tuples(*[st.floats(-2, 2)] * 3).map(np.array))
def test_length_rates_and_accelerations_match_finite_differences(P, V, A):
    # Richardson-extrapolated central differences (error O(h^4)): the plain ones' truncation term,
    # h^2/6 times the third derivative, reached 1.9e-7 for a cable 8 cm from its pulley
    # (P = (0.031, 1.625, 0.75), V = 0.5 m/s on each axis)
    h = 1e-4
    path = lambda t: P + V * t + 0.5 * A * t * t  # noqa: E731
    L = lambda t: cable_lengths(B, path(t))  # noqa: E731
    rate = lambda k: (L(k) - L(-k)) / (2 * k)  # noqa: E731
    accel = lambda k: (L(k) - 2 * L(0) + L(-k)) / k ** 2  # noqa: E731
    np.testing.assert_allclose(length_rates(B, P, V), (4 * rate(h / 2) - rate(h)) / 3, atol=1e-7)
    np.testing.assert_allclose(length_accelerations(B, P, V, A), (4 * accel(h / 2) - accel(h)) / 3, atol=1e-4)


def test_batch_shapes_broadcast():
    P = np.random.default_rng(0).uniform([0, 0, 0.3], [0.5, 1.68, 0.75], (5, 7, 3))
    assert cable_lengths(B, P).shape == (5, 7, 4)
    assert jacobian(B, P).shape == (5, 7, 4, 3)
    np.testing.assert_allclose(cable_lengths(B, P)[2, 3], cable_lengths(B, P[2, 3]))


@settings(deadline=None, max_examples=40)
@given(box, st.tuples(*[st.floats(-0.02, 0.02)] * 3).map(np.array))
def test_inverse_then_forward_returns_pose(P, offset):
    kin = Kinematics(CFG)
    theta = kin.drum_angles(P)
    np.testing.assert_allclose(kin.forward_from_angles(theta, guess=P + offset), P, atol=1e-9)


def test_forward_from_default_guess():
    kin = Kinematics(CFG)
    for P in ([0.25, 0.84, 0.5], [0.1, 0.3, 0.4], [0.45, 1.5, 0.7]):
        np.testing.assert_allclose(kin.forward(kin.lengths(np.array(P))), P, atol=1e-9)


def test_drum_angle_convention_winding_positive():
    kin = Kinematics(CFG)
    home = default_home(CFG)
    np.testing.assert_allclose(kin.drum_angles(home), 0.0, atol=1e-15)
    # Raising P shortens every cable: the drums wind in, theta > 0.
    assert np.all(kin.drum_angles(home + [0, 0, 0.05]) > 0)
    theta = kin.drum_angles(home + [0.03, -0.1, 0.02])
    np.testing.assert_allclose(kin.lengths_from_angles(theta), kin.lengths(home + [0.03, -0.1, 0.02]))
    V = np.array([0.1, -0.2, 0.3])
    np.testing.assert_allclose(kin.drum_rates(home, V), -length_rates(B, home, V) / CFG.drum_radius)


def test_forward_rejects_bad_lengths():
    kin = Kinematics(CFG)
    with pytest.raises(KinematicsError):
        kin.forward(np.array([1.0, np.nan, 1.0, 1.0]))
    with pytest.raises(KinematicsError):
        kin.forward(np.array([1.0, 1.0, 1.0]))


# ---------------------------------------------------------------- config
@pytest.mark.parametrize('overrides, field', [
    ({'tension': {'max': -5.0}}, 'tension.max'),
    ({'tension': {'min': 600.0}}, 'tension.min'),
    ({'cable': {'diameter': 'thick'}}, 'cable.diameter'),
    ({'geometry': {'pulleys': [[0, 0, 0.8]]}}, 'geometry.pulleys'),
    ({'safety': {'pairing': 'other'}}, 'safety.pairing'),
    ({'safety': {'v_max': 0.0}}, 'safety.v_max'),
    ({'elastic_element': {'sign': 'mirror'}}, 'elastic_element.sign'),
    ({'elastic_element': {'groups': {'A': {'stiffness': -1.0, 'free_length': 0.9, 'damping': 0.0}}}},
     'elastic_element.groups.A.stiffness'),
    ({'workspace': {'x': [0.5, 0.0]}}, 'workspace.x'),
    ({'workspace': {'scan_z': [0.5, 0.85]}}, 'workspace.scan_z'),
    ({'workspace': {'upper_surface_z': 0.9}}, 'workspace.upper_surface_z'),
    ({'sensors': {'encoder_counts_per_rev': 2.5}}, 'sensors.encoder_counts_per_rev'),
    ({'sensors': 'none'}, 'sensors'),
])
def test_config_errors_name_the_field(overrides, field):
    with pytest.raises(ConfigError, match=field.replace('.', r'\.')):
        load_config(overrides=overrides)


def test_config_missing_file_and_bad_yaml(tmp_path):
    with pytest.raises(ConfigError, match='not found'):
        load_config(tmp_path / 'nope.yaml')
    bad = tmp_path / 'bad.yaml'
    bad.write_text('geometry: [1, 2\n')
    with pytest.raises(ConfigError, match='not valid YAML'):
        load_config(bad)


def test_config_fingerprint_tracks_changes():
    a = default_config()
    assert a.fingerprint() == default_config().fingerprint()
    assert a.fingerprint() != a.with_changes(elastic_group='A').fingerprint()
    assert a.with_changes(elastic_group='A').elastic.stiffness == 200.0
    assert a.elastic is None


def test_encoder_pose_estimator_with_stretch_converges_to_the_true_pose():
    """Moved from the controller's EncoderPosition (now this one estimator): one Gauss-Newton step per
    update with the stretch correction, warm-started 2 mm off, reaches the pose that produced the angles."""
    cfg = default_config()
    kin = Kinematics(cfg)
    P = np.array([0.26, 0.95, 0.41])
    T = np.array([40.0, 55.0, 60.0, 45.0])
    paid_out = kin.lengths(P) * cfg.cable_ea / (cfg.cable_ea + T)     # unstretched lengths
    theta = (kin.L0 - paid_out) / cfg.drum_radius
    ep = EncoderPoseEstimator(kin, P + np.array([1e-3, -2e-3, 1e-3]), iterations=1, cable_ea=cfg.cable_ea)
    for _ in range(4):
        est, _ = ep.update(theta, tensions=T)
    assert np.allclose(est, P, atol=1e-10)


def test_encoder_pose_estimator_step_mode_equals_the_converged_solve():
    cfg = default_config()
    kin = Kinematics(cfg)
    P = np.array([0.31, 0.62, 0.47])
    V = np.array([0.02, -0.05, 0.03])
    theta, omega = kin.drum_angles(P), kin.drum_rates(P, V)
    solved, V_solved = EncoderPoseEstimator(kin, P + 3e-3).update(theta, omega)
    stepped = EncoderPoseEstimator(kin, P + 3e-3, iterations=5)
    for _ in range(3):
        P_step, V_step = stepped.update(theta, omega)
    assert np.allclose(solved, P, atol=1e-12) and np.allclose(P_step, solved, atol=1e-12)
    assert np.allclose(V_solved, V, atol=1e-12) and np.allclose(V_step, V, atol=1e-12)
