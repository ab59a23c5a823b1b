"""A short calibration session end to end (issue 18): the real graph, recorded, then the real `calibrate`.

The driver on the realistic hardware of one hardware seed, the controller and the supervisor run as
separate processes over DDS in lockstep (the `graph` launcher, in this test's own domain, on the
project's loopback-only transport), the project's recorder writes the session to an MCAP bag, and
`calibrate` (cdlr_calibration.cli.main) fits that bag. The shipped session (27 fit + 8 validation
poses, 135 s simulated) is far too long for CI; this one visits 6 of its fit poses and 2 of its
validation poses (the default plan's, so calibrate's own plan matching picks the 2 as validation),
held 2 s, at 125 Hz: 26.8 s simulated, 3357 lockstep steps.

Why these choices (measured on hardware seeds 21 and 3, in-process and through the graph):
* 6 fit poses is the fewest at which the residuals (10 a pose) outnumber the unknowns (36 + 3 a
  pose), pipeline.MIN_POSES' own reasoning; fitted on the holds of the whole shipped session
  (in-process, seed 21), subsets of 6 spread over the grid's corners brought the error on these 2
  validation poses from 7 mm to 0.15-0.25 mm, 4 poses only to 1.8 mm. With 6 poses the fit has
  little redundancy: the closure residual of the fit poses falls near zero for any fit that
  converges, so the assertions that can fail are those on what the fit did not see: the 2
  validation poses and the sim's true robot (drum radii, anchors).
* (0.31, 0.5, 0.64) is left out: after a move the closed loop creeps there for over a second and
  the hold was not found. The others are still 0.4 s after arriving; holds of 2 s give still runs
  of 1.7 s against holds.MIN_HOLD's 1.5 s (lockstep: the same every run).
* 125 Hz instead of 1 kHz: the wall time of a lockstep step is mostly the hand-over between the
  processes, whatever the rate (this graph: 27 s at 125 Hz, 43 s at 200 Hz on a loaded 2-core
  machine), so 8 x fewer steps; in-process at 125, 200, 250 and 1000 Hz the same holds were found
  and the validation error came out 0.12-0.18 mm.
"""
import json
import subprocess

import numpy as np
import pytest
import yaml
from cdlr_calibration import cli
from cdlr_calibration.bagdata import recorded_robot
from cdlr_calibration.excitation import ExcitationPlan, default_plan, session_text
from cdlr_calibration.model import MeasurementModel
from cdlr_calibration.simdata import true_parameters

from cdlr_bringup.session import resolve_executable
from cdlr_bringup.testing import ros_env
from cdlr_model.config import DEFAULT_CONFIG_PATH, default_config, load_config
from cdlr_sim.fidelity import draw_true_robot, load_hardware

pytestmark = [pytest.mark.integration]

HARDWARE_SEED = 21
CONTROL_RATE = 125.0        # Hz (see the module docstring)
HOLD = 2.0                  # s per pose
SPEED = 0.2                 # m/s mean speed of a move (the shipped plan: 0.1)
MIN_POSES = 6
# (pose, validation) in visiting order from the homing pose (0.25, 0.84, 0.5): short moves
VISITS = [((0.31, 0.84, 0.40), False), ((0.22, 0.67, 0.46), True), ((0.31, 0.50, 0.40), False),
          ((0.19, 0.50, 0.52), False), ((0.19, 0.84, 0.64), False), ((0.28, 1.01, 0.58), True),
          ((0.31, 1.18, 0.64), False), ((0.19, 1.18, 0.40), False)]


def short_plan() -> ExcitationPlan:
    """A subset of default_plan()'s poses, each with the default plan's fit / validation role."""
    full = default_plan()
    poses = np.array([p for p, _ in VISITS])
    validation = np.array([v for _, v in VISITS])
    index = [int(np.argmin(np.linalg.norm(full.poses - p, axis=1))) for p in poses]
    assert np.allclose(full.poses[index], poses) and np.array_equal(full.validation[index], validation)
    return ExcitationPlan(poses, validation, hold=HOLD, speed=SPEED)


def _rms(a) -> float:
    return float(np.sqrt(np.mean(np.square(a))))


@pytest.mark.timeout(240)
def test_a_short_calibration_session_through_the_graph_calibrates_the_robot(tmp_path, domain_id, capsys):
    plan = short_plan()
    session = tmp_path / 'calibration_short.yaml'
    session.write_text(session_text(plan, session.name), encoding='utf-8')
    bag, summary = tmp_path / 'calib_bag', tmp_path / 'summary.json'
    cmd = [resolve_executable('cdlr_bringup', 'graph'), str(session), '--quiet', '--record', str(bag),
           '--summary-json', str(summary), '--set', f'cdlr_driver.hardware_seed={HARDWARE_SEED}',
           '--set', f'/**.control_rate={CONTROL_RATE}']
    run = subprocess.run(cmd, env=ros_env(domain_id), capture_output=True, text=True, timeout=200)
    assert run.returncode == 0, run.stdout + run.stderr
    s = json.loads(summary.read_text(encoding='utf-8'))
    assert not s['estop'] and not s['brake'], s['stop_reason']
    assert s['samples'] == round(plan.duration * CONTROL_RATE) + 1 and s['sim_time_s'] > plan.duration - 0.01
    robot = recorded_robot(str(bag))                 # the recorder got the controller's robot file
    assert robot is not None and robot.node == 'cdlr_fsmva' and robot.file == DEFAULT_CONFIG_PATH

    out = tmp_path / 'robot_calibrated.yaml'
    code = cli.main([str(bag), '--out', str(out), '--min-poses', str(MIN_POSES)])
    cap = capsys.readouterr()
    assert code == 0, cap.err
    assert 'warning' not in cap.err, cap.err
    report = yaml.safe_load((tmp_path / 'robot_calibrated.report.yaml').read_text(encoding='utf-8'))
    # the robot the bag says its session ran on was checked against --robot (the packaged nominal file)
    nominal = default_config()
    assert report['robot'] == {'file': DEFAULT_CONFIG_PATH, 'fingerprint': nominal.fingerprint(),
                               'checked': 'the bag was recorded with it'}
    # every hold found; the plan's 2 validation poses kept out of the fit
    assert report['poses'] == MIN_POSES, report['notes']
    assert any("8 holds found; 2 validation poses (the excitation plan's validation poses)" in n
               for n in report['notes']), report['notes']
    # the fit poses' closure: the nominal model misses by millimetres (the true robot differs), the fit closes it
    before, after = report['residuals_before_rms'], report['residuals_after_rms']
    assert before['length'] > 3e-3 and after['length'] < min(1e-4, before['length'] / 50), (before, after)
    assert after['force'] < before['force'] / 3, (before, after)
    # the 2 validation poses (not in the fit): encoder-only position and statics, nominal -> calibrated
    v = report['validation']
    assert v['poses'] == 2
    assert v['nominal']['position_rms'] > 3e-3, v
    assert v['calibrated']['position_rms'] < min(5e-4, v['nominal']['position_rms'] / 10), v
    assert v['calibrated']['force_rms'] < v['nominal']['force_rms'] / 2, v

    # the robot file: loads with a calibration section, and its values moved from the nominal ones
    # towards the driver's true robot (a calibrate that wrote the nominal values back would fail here)
    cal = load_config(str(out))
    assert cal.calibration is not None
    truth = true_parameters(draw_true_robot(nominal, load_hardware('realistic'), HARDWARE_SEED),
                            MeasurementModel(nominal), report['time_origin'])
    drum_nominal = _rms(nominal.drum_radius - truth['drum_radius'])
    drum_calibrated = _rms(np.asarray(cal.calibration.drum_radii) - truth['drum_radius'])
    assert drum_nominal > 3e-4 and drum_calibrated < drum_nominal / 10, (drum_nominal, drum_calibrated)
    anchor_nominal = _rms(np.asarray(nominal.pulleys) - truth['anchor'])
    anchor_calibrated = _rms(np.asarray(cal.pulleys) - truth['anchor'])
    assert anchor_calibrated < anchor_nominal / 1.5, (anchor_nominal, anchor_calibrated)
    assert not np.allclose(cal.calibration.load_cell_gain, 1.0)
