"""calibrate BAG --out FILE: a bag of a calibration session in, the robot file out; bad bags refused."""
import os

import numpy as np
import pytest
import yaml
from cdlr_calibration import cli
from cdlr_calibration.bagdata import read_bag, write_bag
from cdlr_calibration.model import MeasurementModel, PoseSet
from cdlr_calibration.synthetic import NOISE, grid_poses, perturbed, recording_from_poses, synthetic_poses

from cdlr_bag.writer import BagWriter
from cdlr_bringup import session
from cdlr_common import topics
from cdlr_model.config import DEFAULT_CONFIG_PATH, default_config, load_config


@pytest.fixture(scope='module')
def poses():
    model = MeasurementModel(default_config())
    truth = perturbed(model.nominal(), np.random.default_rng(1))
    return synthetic_poses(model, truth, grid_poses(), rng=np.random.default_rng(2), noise=NOISE)


def _run(tmp_path, bag, capsys):
    out = tmp_path / 'robot_calibrated.yaml'
    rc = cli.main([str(bag), '--out', str(out)])
    return rc, out, capsys.readouterr()


def test_a_bag_round_trips_and_calibrates(tmp_path, poses, capsys):
    rec = recording_from_poses(poses)
    bag = tmp_path / 'bag'
    graph = {**session.GRAPH_DEFAULTS, 'nodes': ['supervisor', 'controller', 'driver']}
    recorded_on = session.robot_identity(graph, {'/**': {'ros__parameters': {'robot_config': ''}}})
    write_bag(str(bag), rec, custom_data=recorded_on)      # as the session launcher records it
    back = read_bag(str(bag))
    assert np.allclose(back.theta, rec.theta) and np.allclose(back.tracker_time, rec.tracker_time)
    rc, out, cap = _run(tmp_path, bag, capsys)
    assert rc == 0, cap.err
    assert load_config(str(out)).n_cables == 4
    assert os.path.exists(tmp_path / 'robot_calibrated.report.yaml')
    assert 'validation' in cap.out and 'condition number' in cap.out
    assert 'warning' not in cap.err and 'note' not in cap.err
    report = yaml.safe_load(open(tmp_path / 'robot_calibrated.report.yaml', encoding='utf-8'))
    assert report['robot'] == {'file': DEFAULT_CONFIG_PATH, 'fingerprint': default_config().fingerprint(),
                               'checked': 'the bag was recorded with it'}


def test_an_empty_bag_is_refused(tmp_path, capsys):
    w = BagWriter(str(tmp_path / 'empty'))
    w.create_topic(topics.ENCODERS, 'sensor_msgs/msg/JointState')
    w.close()
    rc, out, cap = _run(tmp_path, tmp_path / 'empty', capsys)
    assert rc == 2 and 'is empty' in cap.err and 'no robot file written' in cap.err
    assert not out.exists()


def test_a_bag_without_the_tracker_is_refused(tmp_path, poses, capsys):
    write_bag(str(tmp_path / 'bag'), recording_from_poses(poses), streams=(topics.ENCODERS, topics.TENSIONS))
    rc, out, cap = _run(tmp_path, tmp_path / 'bag', capsys)
    assert rc == 2 and topics.OPTICAL_POSITION in cap.err and 'optical tracker' in cap.err
    assert not out.exists()


def test_a_cable_slack_throughout_is_refused(tmp_path, poses, capsys):
    tension = poses.tension.copy()
    tension[:, 2] = 0.4                                     # cable 3 reads its offset only
    slack = PoseSet(poses.theta, tension, poses.position, poses.time)
    write_bag(str(tmp_path / 'bag'), recording_from_poses(slack))
    rc, out, cap = _run(tmp_path, tmp_path / 'bag', capsys)
    assert rc == 2 and 'cable 3 slack at every pose' in cap.err
    assert not out.exists()


def test_too_few_poses_are_refused(tmp_path, poses, capsys):
    write_bag(str(tmp_path / 'bag'), recording_from_poses(poses.subset(range(9))))
    rc, out, cap = _run(tmp_path, tmp_path / 'bag', capsys)
    assert rc == 2 and 'too few static poses' in cap.err
    assert not out.exists()


def test_a_missing_bag_is_refused(tmp_path, capsys):
    rc, out, cap = _run(tmp_path, tmp_path / 'nothing', capsys)
    assert rc == 2 and 'bag not found' in cap.err and not out.exists()
