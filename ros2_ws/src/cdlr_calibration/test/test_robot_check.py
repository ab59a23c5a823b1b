"""calibrate refuses a bag recorded with another robot file than --robot; the session's recording names it."""
import importlib.util
import os
import sys

import numpy as np
import pytest
import yaml
from cdlr_calibration import cli
from cdlr_calibration.bagdata import recorded_robot, write_bag
from cdlr_calibration.model import MeasurementModel
from cdlr_calibration.pipeline import check_robot
from cdlr_calibration.synthetic import NOISE, grid_poses, perturbed, recording_from_poses, synthetic_poses

from cdlr_bag import record_cli
from cdlr_bringup import launcher, session
from cdlr_model.config import DEFAULT_CONFIG_PATH, default_config, load_config, resolve_config_path

SESSION = os.path.join(os.path.dirname(__file__), '..', 'config', 'calibration.yaml')
LAUNCH_FILE_TEST = os.path.join(os.path.dirname(__file__), '..', '..', 'cdlr_bringup', 'test', 'test_launch_file.py')
CALIBRATED = resolve_config_path('robot_calibrated_hw1.yaml')      # the shipped calibrated file


@pytest.fixture(scope='module')
def rec():
    model = MeasurementModel(default_config())
    truth = perturbed(model.nominal(), np.random.default_rng(1))
    return recording_from_poses(synthetic_poses(model, truth, grid_poses(), rng=np.random.default_rng(2),
                                                noise=NOISE))


def identity(robot_config='', overrides=''):
    """The custom_data the session launcher gives the recorder of a session on this robot file."""
    graph = {**session.GRAPH_DEFAULTS, 'nodes': ['supervisor', 'controller', 'driver']}
    params = {'/**': {'ros__parameters': {'robot_config': robot_config, 'robot_overrides': overrides}}}
    return session.robot_identity(graph, params)


def heavier(tmp_path, name='robot_heavy.yaml', mass=3.5):
    data = yaml.safe_load(open(DEFAULT_CONFIG_PATH, encoding='utf-8'))
    data['end_effector']['mass'] = mass
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return str(path)


def run(tmp_path, bag, capsys, *robot):
    out = tmp_path / 'robot_calibrated.yaml'
    rc = cli.main([str(bag), '--out', str(out), *(['--robot', str(robot[0])] if robot else [])])
    return rc, out, capsys.readouterr()


def test_the_calibration_session_records_the_controllers_robot_file():
    graph, params = session.load_session(SESSION)
    graph['record'] = 'calib_bag'
    session.apply_overrides(params, [f'cdlr_fsmva.robot_config={CALIBRATED}',
                                     '/**.robot_overrides={end_effector: {disturbance_mass: 0.0}}'])
    session.check_session(graph, params)
    session.prepare_recorder(graph, params)
    args = record_cli.build_parser().parse_args(graph['record_args'])
    custom, problem = record_cli._check_arguments(args)        # what the recorder stores
    assert problem is None and args.regex == ['^/cdlr/'] and args.compression == 'zstd'
    assert custom['robot.node'] == 'cdlr_fsmva' and custom['robot.file'] == CALIBRATED
    over = {'end_effector': {'disturbance_mass': 0.0}}
    assert custom['robot.fingerprint'] == load_config(CALIBRATED, over).fingerprint()
    assert custom['robot.overrides'] == '{end_effector: {disturbance_mass: 0.0}}'
    # the session's own custom data is kept; a session that records nothing is left alone
    graph['record_args'] = ['-e', '^/cdlr/', '--custom-data', 'operator=ab']
    session.prepare_recorder(graph, params)
    custom, _ = record_cli._check_arguments(record_cli.build_parser().parse_args(graph['record_args']))
    assert custom['operator'] == 'ab' and custom['robot.node'] == 'cdlr_fsmva'
    graph.update(record='', record_args=['-e', '^/cdlr/'])
    session.prepare_recorder(graph, params)
    assert graph['record_args'] == ['-e', '^/cdlr/']
    plain = identity()
    assert plain['robot.file'] == DEFAULT_CONFIG_PATH and plain['robot.fingerprint'] == default_config().fingerprint()
    assert 'robot.overrides' not in plain


def _recorder_custom_data(cmd):
    """The custom_data the recorder command line stores (record -o DIR ARGS...)."""
    args = record_cli.build_parser().parse_args(cmd[1:])
    return record_cli._check_arguments(args)[0]


def _load(name, path):
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_launcher_and_the_launch_file_give_the_recorder_the_robot(tmp_path, monkeypatch):
    fingerprint = default_config().fingerprint()
    args = launcher.build_parser().parse_args([SESSION, '--record', str(tmp_path / 'bag')])
    graph, params = launcher.checked_session(args)
    recorder = dict(launcher.build_commands(graph, str(tmp_path / 'params.yaml')))[launcher.RECORDER]
    assert _recorder_custom_data(recorder)['robot.fingerprint'] == fingerprint
    # the launch file (built against test_launch_file's stand-ins for launch / launch_ros)
    test_module = _load('launch_file_test', LAUNCH_FILE_TEST)
    for name, mod in test_module._stand_ins().items():
        monkeypatch.setitem(sys.modules, name, mod)
    module = _load('session_launch', test_module.LAUNCH_FILE)
    monkeypatch.setenv('ROS_DOMAIN_ID', '17')
    actions = module._session({'session': SESSION, 'duration': '', 'record': str(tmp_path / 'bag2'), 'domain': ''})
    [recorder] = [a for a in actions if type(a).__name__ == 'ExecuteProcess' and a.kwargs.get('name') == 'recorder']
    assert _recorder_custom_data(recorder.kwargs['cmd'])['robot.fingerprint'] == fingerprint


def test_a_bag_of_another_robot_file_is_refused(tmp_path, rec, capsys):
    heavy = heavier(tmp_path)
    write_bag(str(tmp_path / 'bag'), rec, custom_data=identity(heavy))
    rc, out, cap = run(tmp_path, tmp_path / 'bag', capsys)
    assert rc == 2 and not out.exists() and not (tmp_path / 'robot_calibrated.report.yaml').exists()
    fp_heavy, fp_nominal = load_config(heavy).fingerprint(), default_config().fingerprint()
    assert (f'bag {tmp_path / "bag"} was recorded with another robot file: its session ran on {heavy} '
            f"(cdlr_fsmva's robot_config, fingerprint {fp_heavy}), --robot is {DEFAULT_CONFIG_PATH} "
            f'(fingerprint {fp_nominal}); they differ in end_effector.mass; pass --robot {heavy} '
            f'(the file it was recorded with); no robot file written') in cap.err
    # the single .mcap file of the bag says the same (its rosbag2 metadata record)
    mcap = next(p for p in (tmp_path / 'bag').iterdir() if p.suffix == '.mcap')
    rc, out, cap = run(tmp_path, mcap, capsys)
    assert rc == 2 and 'they differ in end_effector.mass' in cap.err and not out.exists()


# The fit itself is not repeated here (10-30 s a fit): test_cli's round trip calibrates a bag that names its
# robot and checks the report's robot entry; these check what calibrate says before it fits.

def test_the_robot_file_it_was_recorded_with_passes(tmp_path):
    recorded = recorded_robot_of(tmp_path, identity())
    assert recorded.file == DEFAULT_CONFIG_PATH and recorded.fingerprint == default_config().fingerprint()
    assert check_robot(recorded, default_config(), DEFAULT_CONFIG_PATH, 'bag') == []


def test_an_older_bag_without_the_robot_gets_a_warning(tmp_path):
    path = tmp_path / 'old_bag'
    model = MeasurementModel(default_config())
    poses = synthetic_poses(model, model.nominal(), grid_poses()[:2], rng=np.random.default_rng(0), noise=NOISE)
    write_bag(str(path), recording_from_poses(poses))
    assert recorded_robot(str(path)) is None
    [warning] = check_robot(None, default_config(), DEFAULT_CONFIG_PATH, str(path))
    assert warning.startswith(f'warning: bag {path} does not say which robot file its session ran on')
    assert f'the robot could not be checked; make sure --robot ({DEFAULT_CONFIG_PATH}) is the file' in warning


def test_a_calibrated_robot_file(tmp_path, rec, capsys):
    # a session on the nominal file, --robot the calibrated one: refused, pointing at the nominal file
    write_bag(str(tmp_path / 'nominal_bag'), rec, custom_data=identity())
    rc, out, cap = run(tmp_path, tmp_path / 'nominal_bag', capsys, CALIBRATED)
    assert rc == 2 and not out.exists()
    assert ('they differ in cable.elastic_modulus, calibration, geometry.drum_radius, geometry.pulley_radius, '
            'geometry.pulleys;') in cap.err
    assert f'pass --robot {DEFAULT_CONFIG_PATH} (the file it was recorded with)' in cap.err
    # the session ran on the calibrated file: accepted, with the note (the fit from its geometry gave the
    # nominal file's optimum to 4e-14 m, 6e-11, 4e-11 m: docs/calibration.md)
    [note] = check_robot(recorded_robot_of(tmp_path, identity(CALIBRATED)), load_config(CALIBRATED), CALIBRATED,
                         'bag')
    assert note.startswith(f'note: --robot {CALIBRATED} is a calibrated robot file')


def test_what_the_check_says_in_the_other_cases(tmp_path):
    nominal = default_config()
    heavy = heavier(tmp_path)
    recorded = recorded_robot_of(tmp_path, identity(heavy))
    # the same path, the file edited since the recording
    with pytest.raises(ValueError, match=f'{heavy} has changed since the recording: pass --robot the version it '
                                         f'was recorded with \\(fingerprint {recorded.fingerprint}\\)'):
        check_robot(recorded, nominal, heavy, 'bag')
    # robot_overrides in the session
    over = recorded_robot_of(tmp_path, identity(overrides='{end_effector: {mass: 3.5}}'))
    with pytest.raises(ValueError, match=f"ran on {DEFAULT_CONFIG_PATH} with robot_overrides "
                                         f"'{{end_effector: {{mass: 3.5}}}}' .*they differ in end_effector.mass; "
                                         f"pass --robot a copy of {DEFAULT_CONFIG_PATH} with those robot_overrides"):
        check_robot(over, nominal, DEFAULT_CONFIG_PATH, 'bag')
    assert check_robot(over, load_config(heavy), heavy, 'bag') == []     # the same robot, another file
    # a robot record this version cannot load: not checked, a warning
    broken = recorded_robot_of(tmp_path, {**identity(heavy), 'robot.config': '{"geometry": 1}'})
    [warning] = check_robot(broken, nominal, DEFAULT_CONFIG_PATH, 'bag')
    assert warning.startswith(f'warning: bag bag names robot file {heavy}') and 'could not be checked' in warning


def recorded_robot_of(tmp_path, custom):
    path = tmp_path / f'bag_{len(list(tmp_path.iterdir()))}'
    model = MeasurementModel(default_config())
    poses = synthetic_poses(model, model.nominal(), grid_poses()[:2], rng=np.random.default_rng(0), noise=NOISE)
    write_bag(str(path), recording_from_poses(poses), custom_data=custom)
    return recorded_robot(str(path))
