"""The robot file's optional calibration section: validated, absent = the nominal model, and the
calibrated kinematics (a radius per drum, identified reference lengths, swivelling pulleys)."""
import math

import numpy as np
import pytest

from cdlr_model.config import ConfigError, config_from_dict, default_config
from cdlr_model.kinematics import EncoderPoseEstimator, Kinematics, default_home
from cdlr_model.pulleys import pulley_frames, pulley_lengths

RADII = [0.0402, 0.0399, 0.0401, 0.0398]
GAIN = [1.01, 0.99, 1.005, 0.995]
OFFSET = [0.8, -1.2, 0.3, 2.0]


def _calibrated(**section):
    cfg = default_config()
    frames = np.repeat(pulley_frames(cfg.pulley_entry), 4, axis=0)
    L0 = pulley_lengths(cfg.pulleys, frames, cfg.pulley_radius, default_home(cfg)) + [0.002, -0.001, 0.0, 0.003]
    data = cfg.to_dict()
    data['calibration'] = {'drum_radii': RADII, 'reference_lengths': L0.tolist(),
                           'load_cell_gain': GAIN, 'load_cell_offset': OFFSET, **section}
    return data


def test_absent_is_the_nominal_model():
    cfg = default_config()
    assert cfg.calibration is None and 'calibration' not in cfg.to_dict()
    assert np.array_equal(cfg.drum_radii, np.full(4, cfg.drum_radius))
    readings = np.array([10.0, 20.0, 30.0, 40.0])
    assert np.array_equal(cfg.measured_tensions(readings), readings)
    kin = Kinematics(cfg)
    assert kin.r == cfg.drum_radius and not kin.over_pulleys


def test_a_calibration_section_loads_and_round_trips():
    cfg = config_from_dict(_calibrated())
    cal = cfg.calibration
    assert np.array_equal(cal.drum_radii, RADII) and np.array_equal(cfg.drum_radii, RADII)
    assert config_from_dict(cfg.to_dict()).fingerprint() == cfg.fingerprint()
    assert cfg.fingerprint() != default_config().fingerprint()
    assert cfg.with_changes(calibration=None).fingerprint() == default_config().fingerprint()
    T = np.array([12.0, 25.0, 40.0, 80.0])
    readings = np.asarray(GAIN) * T + np.asarray(OFFSET)
    assert np.allclose(cfg.measured_tensions(readings), T)


@pytest.mark.parametrize('key, value, message', [
    ('drum_radii', [0.04, 0.04, math.nan, 0.04], 'calibration.drum_radii'),
    ('drum_radii', [0.04, 0.04, 0.04], 'expected 4 finite numbers'),
    ('drum_radii', [0.04, 0.0, 0.04, 0.04], r'calibration.drum_radii\[1\]'),
    ('reference_lengths', [1.0, 1.0, -1.0, 1.0], r'calibration.reference_lengths\[2\]'),
    ('load_cell_gain', [1.0, 0.0, 1.0, 1.0], r'calibration.load_cell_gain\[1\]'),
    ('load_cell_offset', [0.0, 0.0, 0.0, 5000.0], r'calibration.load_cell_offset\[3\]'),
    ('typo', 1, "calibration: unknown key 'typo'"),
])
def test_a_bad_calibration_value_is_refused(key, value, message):
    with pytest.raises(ConfigError, match=message):
        config_from_dict(_calibrated(**{key: value}))


def test_every_calibration_key_is_required():
    data = _calibrated()
    del data['calibration']['load_cell_offset']
    with pytest.raises(ConfigError, match='calibration.load_cell_offset: missing'):
        config_from_dict(data)


def test_calibrated_kinematics_use_the_pulleys_and_each_drum():
    cfg = config_from_dict(_calibrated())
    kin = Kinematics(cfg)
    assert kin.over_pulleys and np.array_equal(kin.L0, cfg.calibration.reference_lengths)
    frames = np.repeat(pulley_frames(cfg.pulley_entry), 4, axis=0)
    P = np.array([0.31, 0.7, 0.45])
    L = pulley_lengths(cfg.pulleys, frames, cfg.pulley_radius, P)
    theta = kin.drum_angles(P)
    assert np.allclose(theta, (cfg.calibration.reference_lengths - L) / np.asarray(RADII))
    assert np.allclose(kin.forward_from_angles(theta, guess=default_home(cfg)), P, atol=1e-10)
    dP = np.array([0.05, -0.02, 0.1])
    h = 1e-6
    assert np.allclose(kin.drum_rates(P, dP), (kin.drum_angles(P + h * dP) - kin.drum_angles(P - h * dP)) / (2 * h),
                       atol=1e-7)


def test_the_estimator_tracks_on_the_calibrated_model():
    cfg = config_from_dict(_calibrated())
    kin = Kinematics(cfg)
    est = EncoderPoseEstimator(kin, default_home(cfg), iterations=1)
    for k in range(200):          # a slow move, one Gauss-Newton step a sample
        P = default_home(cfg) + np.array([0.0004, -0.0003, 0.0002]) * k
        got, V = est.update(kin.drum_angles(P), omega=kin.drum_rates(P, np.array([0.4, -0.3, 0.2])))
    assert np.allclose(got, P, atol=1e-8) and np.allclose(V, [0.4, -0.3, 0.2], atol=1e-8)


def test_a_pulley_step_is_the_least_squares_gauss_newton_step():
    """The estimator's one-pose step (normal equations in floats) equals numpy's lstsq step of the pulley model."""
    cfg = config_from_dict(_calibrated())
    kin = Kinematics(cfg)
    P = default_home(cfg) + np.array([0.01, -0.02, 0.015])
    start = P + np.array([2e-3, -1e-3, 3e-3])
    lengths = kin.lengths(P)
    u, L = kin.geometry(start)
    step, *_ = np.linalg.lstsq(-u, lengths - L, rcond=None)
    est = EncoderPoseEstimator(kin, start, iterations=1)
    got, _ = est.update(kin.drum_angles(P))
    assert np.allclose(got, start + step, rtol=0, atol=1e-13)


def test_a_bare_file_name_finds_a_packaged_robot_file(tmp_path, monkeypatch):
    from cdlr_model.config import DEFAULT_CONFIG_PATH, load_config, resolve_config_path
    monkeypatch.chdir(tmp_path)
    assert resolve_config_path(None) == DEFAULT_CONFIG_PATH
    assert resolve_config_path('robot.yaml') == DEFAULT_CONFIG_PATH
    assert load_config('robot.yaml').fingerprint() == default_config().fingerprint()
    (tmp_path / 'robot.yaml').write_text('gravity: 1\n')        # a file here wins
    assert resolve_config_path('robot.yaml') == 'robot.yaml'
    assert resolve_config_path('no_such.yaml') == 'no_such.yaml'


def test_the_shipped_calibration_loads_by_its_bare_name(tmp_path, monkeypatch):
    from cdlr_model.config import load_config
    monkeypatch.chdir(tmp_path)
    cfg = load_config('robot_calibrated_hw1.yaml')     # e1_variable_calibrated.yaml's robot_config
    assert cfg.calibration is not None and cfg.pulley_radius > 0
    assert np.allclose(cfg.drum_radii.mean(), cfg.drum_radius)
