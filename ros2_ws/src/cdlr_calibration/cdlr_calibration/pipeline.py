"""One calibration from a recording: holds -> checked poses -> fit and validation poses -> fit -> validation.

    outcome = calibrate_recording(rec, config)            # raises CalibrationError saying what is missing
    messages = check_robot(recorded_robot(bag), config, robot_file, bag)   # refuses another robot's bag
    outcome.result (estimator.FitResult), outcome.validation, outcome.fit_poses, outcome.validation_poses

Validation poses: when the holds match the excitation plan's poses (within MATCH m; the
default session's plan), its validation poses; otherwise every VALIDATION_EVERY-th hold.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np

from cdlr_model.config import ConfigError, RobotConfig, config_from_dict

from .bagdata import RecordedRobot
from .estimator import CalibrationError, FitOptions, FitResult, fit, validate
from .excitation import ExcitationPlan, default_plan
from .holds import Recording, average_holds, detect_holds
from .model import MeasurementModel, PoseSet

MIN_POSES = 12          # fit poses with every cable taut at least this often (chosen: twice the 6 at which
                        # the residuals, 10 per pose, first outnumber the 36 + 3 per pose unknowns)
MATCH = 0.05            # m: a hold is a plan pose when the tracker is this close to it (chosen: the
                        # nominal model misses the plan by up to ~30 mm; plan poses are >= 0.2 m apart)
VALIDATION_EVERY = 4    # without a plan, every 4th hold validates (chosen)
# Priors on what the statics see poorly (a reading error along the internal-force direction of a pose
# leaves no force residual): the tolerances of spec fidelity.md section 6 (load-cell gain +-1 %, offset
# +-2 N, tracker registration 1 mrad) and hardware.yaml's drift (0.01 N/s, assumed), each as one sigma.
DEFAULT_PRIORS = {'gain': 0.01, 'offset': 2.0, 'drift': 0.01, 'tilt': 0.001}


@dataclass
class Outcome:
    result: FitResult
    validation: dict
    fit_poses: PoseSet
    validation_poses: PoseSet
    model: MeasurementModel
    notes: list = field(default_factory=list)


def check_recording(rec: Recording) -> None:
    """Refuse a recording that lacks a stream (the message names it)."""
    missing = [name for name, t in (('encoders', rec.encoder_time), ('tensions', rec.tension_time),
                                    ('optical tracker', rec.tracker_time)) if np.asarray(t).size == 0]
    if missing:
        raise CalibrationError(f'no samples of the {" and the ".join(missing)}: cannot calibrate')


def _flat(data: dict, prefix: str = '') -> dict:
    out = {}
    for key, value in data.items():
        name = f'{prefix}.{key}' if prefix else str(key)
        if isinstance(value, dict) and value:
            out.update(_flat(value, name))
        else:
            out[name] = value
    return out


def robot_differences(a: dict, b: dict, most: int = 6) -> str:
    """The dotted keys in which two robot files' YAML forms differ ('geometry.pulleys, end_effector.mass')."""
    fa, fb = _flat(a), _flat(b)
    keys = [k for k in sorted(set(fa) | set(fb)) if fa.get(k, '<absent>') != fb.get(k, '<absent>')]
    # a calibration section differs key by key; name it once
    keys = sorted({'calibration' if k.startswith('calibration.') else k for k in keys})
    text = ', '.join(keys[:most])
    return text + (f' and {len(keys) - most} more' if len(keys) > most else '')


def check_robot(recorded: RecordedRobot | None, config: RobotConfig, robot_file: str, bag: str) -> list[str]:
    """Refuse a bag recorded on another robot file than `config` (the nominal file given, at robot_file):
    CalibrationError naming both and the fix. The identity compared is the robot file the session's
    controller ran on (docs/calibration.md). Returns what to tell the user otherwise: a warning when the
    bag does not say (an older bag), a note when the file given is a calibrated one."""
    messages = []
    if config.calibration is not None:
        messages.append(f'note: --robot {robot_file} is a calibrated robot file (it has a calibration section): '
                        f'the fit starts from its geometry and writes a new calibration section in place of its '
                        f'own (the bag\'s readings are raw: nothing is compounded)')
    if recorded is None:
        messages.insert(0, f'warning: bag {bag} does not say which robot file its session ran on (recorded '
                           f'before the session launcher wrote it into the bag\'s custom_data, or by another '
                           f'recorder): the robot could not be checked; make sure --robot ({robot_file}) is the '
                           f'file the session\'s controller ran on')
        return messages
    given = config.fingerprint()
    if recorded.fingerprint == given:
        return messages
    theirs = None
    if recorded.config is not None:
        try:
            theirs = config_from_dict(recorded.config)
        except (ConfigError, ValueError, TypeError, KeyError) as exc:
            messages.insert(0, f'warning: bag {bag} names robot file {recorded.file} (fingerprint '
                               f'{recorded.fingerprint}) in a form this version cannot load ({exc}): the robot '
                               f'could not be checked against --robot {robot_file} (fingerprint {given})')
            return messages
        if theirs.fingerprint() == given:     # the same robot; the fingerprint's form changed since
            return messages
    ran_on = recorded.file + (f" with robot_overrides '{recorded.overrides}'" if recorded.overrides else '')
    differ = f'; they differ in {robot_differences(theirs.to_dict(), config.to_dict())}' if theirs else ''
    if recorded.overrides:
        fix = f'pass --robot a copy of {recorded.file} with those robot_overrides merged in'
    elif os.path.abspath(robot_file) == os.path.abspath(recorded.file):
        fix = (f'{robot_file} has changed since the recording: pass --robot the version it was recorded with '
               f'(fingerprint {recorded.fingerprint})')
    else:
        fix = f'pass --robot {recorded.file} (the file it was recorded with)'
    whose = f"{recorded.node}'s robot_config, " if recorded.node else ''
    raise CalibrationError(f'bag {bag} was recorded with another robot file: its session ran on {ran_on} '
                           f'({whose}fingerprint {recorded.fingerprint}), --robot is {robot_file} (fingerprint '
                           f'{given}){differ}; {fix}')


def split_validation(poses: PoseSet, plan: ExcitationPlan | None) -> tuple[np.ndarray, str]:
    """(validation mask, how it was chosen)."""
    if plan is not None and len(poses):
        d = np.linalg.norm(poses.position[:, None, :] - plan.poses[None], axis=2)
        nearest = np.argmin(d, axis=1)
        if np.all(d[np.arange(len(poses)), nearest] < MATCH):
            return plan.validation[nearest].copy(), 'the excitation plan\'s validation poses'
    mask = np.zeros(len(poses), bool)
    mask[VALIDATION_EVERY - 1::VALIDATION_EVERY] = True
    return mask, f'every {VALIDATION_EVERY}th hold'


def check_poses(poses: PoseSet, min_poses: int = MIN_POSES) -> list[str]:
    """Refuse poses that cannot calibrate every cable; notes on what was left out."""
    if len(poses) < min_poses:
        raise CalibrationError(f'too few static poses: {len(poses)} found, at least {min_poses} needed '
                               f'(holds of >= 1.5 s the tracker sees still)')
    taut = poses.taut.sum(axis=0)
    slack_always = [f'cable {i + 1}' for i in range(4) if taut[i] == 0]
    if slack_always:
        raise CalibrationError(f'{", ".join(slack_always)} slack at every pose (mean reading below the slack '
                               f'threshold): its anchor, drum radius and offset cannot be identified')
    few = [f'cable {i + 1} ({taut[i]})' for i in range(4) if taut[i] < min_poses]
    if few:
        raise CalibrationError(f'too few poses with the cable taut: {", ".join(few)}; at least {min_poses} needed')
    n_slack = int((~poses.taut).sum())
    return [f'{n_slack} cable closures left out (cable slack at that pose)'] if n_slack else []


def calibrate_recording(rec: Recording, config: RobotConfig, plan: ExcitationPlan | None = None,
                        options: FitOptions | None = None, pulley_model: str = 'swivel',
                        min_poses: int = MIN_POSES, priors: dict | None = None) -> Outcome:
    """priors: group -> sigma (None: DEFAULT_PRIORS; {}: none); ignored when options are given."""
    check_recording(rec)
    plan = default_plan() if plan is None else plan
    poses = average_holds(rec, detect_holds(rec))
    val_mask, how = split_validation(poses, plan)
    fit_poses, val_poses = poses.subset(np.flatnonzero(~val_mask)), poses.subset(np.flatnonzero(val_mask))
    notes = check_poses(fit_poses, min_poses)
    notes.append(f'{len(poses)} holds found; {len(val_poses)} validation poses ({how}), not used in the fit')
    model = MeasurementModel(config, pulley_model)
    if options is None:
        options = FitOptions(fixed=('pulley_radius',) if pulley_model == 'point' else (),
                             priors=dict(DEFAULT_PRIORS if priors is None else priors))
    result = fit(model, fit_poses, options)
    validation = validate(model, result.params, model.nominal(), val_poses, result.t0) if len(val_poses) else {}
    return Outcome(result, validation, fit_poses, val_poses, model, notes)
