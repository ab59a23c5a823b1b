"""FsmvaController: the whole ROS-free FSMVA controller (control.md).

One call per control period:

    command, status = ctrl.step(t, theta_meas, omega_meas, tensions_meas,
                                tracker=None, s_index=None, s_index_age=None)

1. reference X_d(tau), X_d', X_d'' from the trajectory (tau = reference time,
   which starts at the first step and is time-shifted by freeze/resume);
2. position estimate: forward kinematics of the encoders (cable stretch
   corrected with the measured tensions), minus the tracker correction;
3. interaction force F_hat (force_estimator.py);
4. admittance: dX, dX', dX'' (admittance.py; mode detector, variable law,
   stale S_index -> S = 0 and flagged);
5. X_c = X_d + dX; the inner loop is aimed at X_c + c, where c is the optical
   tracker's outer position correction (a slow, clamped integrator of
   X_c(t_m) - P_tracker(t_m) at the tracker's measurement times t_m;
   off by default) that removes kinematic calibration errors;
6. T_ff = min-variance tension distribution holding m (X_c'' - g) - F_hat
   (F_hat only with force_feedforward);
7. theta_d = IK(X_c + c), with the cable stretch T_ff / k compensated,
   theta_d', theta_d''; fuzzy sliding mode (sliding_mode.py) ->
   torque command, velocity reference.

Command semantics for the driver (docs/controller.md): apply

    tau = sat(command.torque + servo_velocity_gain * (command.velocity_reference - omega))

in the drive's velocity loop at the plant rate, with
servo_velocity_gain = ctrl.servo_velocity_gain (J_m K = 1.2 N·m·s/rad by
default); velocity_reference None (servo_split = False) means pure torque
mode. command.angle_reference is theta_d (for logging / a position-mode drive).

freeze() (e-stop): stop integrating, hold the reference; the command becomes
the holding torque r T_meas with velocity_reference 0 (the driver brakes
anyway). resume(t): the reference time is shifted so that the reference
continues from where it froze, and the reference speed is ramped in over
resume_ramp_time (reference position and velocity both continuous).
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field, replace
from operator import attrgetter
from typing import Any, Mapping, Optional

import numpy as np

from cdlr_model.kinematics import EncoderPoseEstimator, Kinematics, cable_lengths, default_home
from cdlr_model.limb_statics import (
    InternalForceLoop,
    PretensionLoop,
    along_limb_resultant,
    distribute_limb_tensions,
    limb_direction,
)
from cdlr_model.statics import cable_geometry, distribute_tensions
from cdlr_model.trajectories import Trajectory, make_trajectory
from cdlr_model.validation import ParameterSpec, ValidationError, check_fields, prefixed

from .admittance import ADMITTANCE_PARAMETERS, AdmittanceController, AdmittanceParams, validate_admittance_params
from .force_estimator import ACCEL_SOURCES, FILTER_ORDERS, ForceEstimator
from .presets import CONFIGURATIONS, PRESETS, admittance_preset
from .pretension_start import READY, PretensionStart, PretensionStartParams, StartDecision, TensionRamp
from .sliding_mode import SLIDING_MODE_PARAMETERS, FuzzySlidingMode, SlidingModeParams, validate_sliding_mode_params

ADMITTANCE_CONFIGURATIONS = CONFIGURATIONS + ('custom',)


@dataclass(frozen=True)
class ControllerParams:
    """Top-level parameters (flat names, as on the ROS node; the field admittance is 'admittance.mode')."""
    control_rate: float = 1000.0          # Hz; dt = 1 / control_rate
    trajectory: str = 'e1'                # cdlr_model.trajectories.make_trajectory name
    admittance: str = 'none'              # admittance.mode: none | small | medium | large | variable | custom
    admittance_preset: str = 'paper'      # paper | recommended
    force_feedforward: bool = True        # subtract F_hat in T_ff
    force_cutoff: float = 5.0             # Hz, low-pass of F_hat
    force_accel_cutoff: float = 10.0      # Hz, filtered differentiator for P''
    force_accel_source: str = 'measured'  # measured | reference | none
    force_filter_order: int = 2           # 1 or 2 cascaded first-order sections at force_cutoff
    stretch_compensation: bool = True     # theta_d from the stretched cable length
    tracker_correction: bool = False      # optical outer position correction
    tracker_gain: float = 5.0             # 1/s, integrator gain of the correction
    tracker_max: float = 0.02             # m, clamp of each correction component
    tracker_timeout: float = 0.1          # s, longest gap integrated between two samples
    resume_ramp_time: float = 0.5         # s, reference speed ramp after resume()
    fk_iterations: int = 1                # Gauss-Newton iterations per step (warm start)
    force_tare_time: float = 0.0          # s: tare F_hat over the first this long (0 = off)
    friction_compensation: float = 0.0    # N m: Coulomb feed-forward tau_c tanh(theta_d' / w) (0 = off)
    friction_velocity: float = 0.05       # rad/s: w of the friction feed-forward
    pulley_kinematics: bool = False       # IK over pulleys of config.pulley_radius (cdlr_model.pulleys)
    limb_length: float = 0.0              # m, hip to cuff of a limb hinged at limb_hip; 0 = no limb (a free point)
    limb_hip: tuple = (0.25, 0.84, 1.2)   # m, the hip joint centre (E1's)
    limb_floor: float = 25.0              # N, pretension floor of every cable with a limb (docs/safety.md)
    limb_cuff_mass: float = 1.0           # kg, with a limb: what the cables carry of their own (the cuff, weighed)
    limb_pretension_gain: float = 1e-3    # m/(N s), the loop of the pretension on the measured tensions
    limb_pretension_max: float = 0.03     # m, clamp of the commanded offset along the limb
    limb_pretension_ramp: float = 1.0     # s, the floor ramps from the first measured tensions over this
    limb_internal_gain: float = 5e-4      # m/(N s), the loop of the internal force (null vector n)
    limb_internal_max: float = 0.002      # m, clamp of its cable-length offset
    limb_home_at_start: bool = True       # with a limb: the first step homes the encoders at the start pose
    limb_start: bool = True               # with a limb: pretension from hanging before any motion (torque mode)
    limb_start_margin: float = 3.0        # N, pretensioned = every measured tension >= limb_floor - this
    limb_start_dwell: float = 0.5         # s, ... for this long before the reference starts
    limb_start_timeout: float = 5.0       # s from the first sample, else the start fails (no more commands)
    limb_start_ramp: float = 1.0          # s, the torque-mode ramp from the hanging tensions to the plan


_DEFAULT = ControllerParams()

# The flat (ROS) name of a ControllerParams field where it differs from the field: a name beside
# admittance.M, admittance.B, ... must not be 'admittance' itself (ros2 param dump nests on the dots).
FLAT_NAMES = {'admittance': 'admittance.mode'}
_FIELD_OF = {flat: f for f, flat in FLAT_NAMES.items()}
# Retired parameter names -> their successors: passing one is refused naming the new name.
RENAMED_PARAMETERS = {'admittance': 'admittance.mode'}

# Every ControllerParams field (by its field name): default, allowed values, whether it may change while running.
CONTROLLER_PARAMETERS = (
    ParameterSpec('control_rate', _DEFAULT.control_rate, 'control rate (Hz); dt = 1 / control_rate', lo=0.0,
                  hi=1e5, lo_open=True),
    ParameterSpec('trajectory', _DEFAULT.trajectory, 'reference trajectory: e1, e2, waypoints or hold '
                  '(cdlr_model.trajectories.make_trajectory); its arguments in trajectory_params'),
    ParameterSpec('admittance', _DEFAULT.admittance, 'outer-loop configuration (the training mode is '
                  'admittance.forced_mode): none (X_c = X_d), small, medium, large (fixed, from admittance_preset), '
                  "variable (the law), custom (fixed, admittance.M/B/K)",
                  choices=ADMITTANCE_CONFIGURATIONS, dynamic=True),
    ParameterSpec('admittance_preset', _DEFAULT.admittance_preset, 'values of small/medium/large/variable: '
                  "paper (the paper's tables at face value) or recommended (well damped)", choices=PRESETS,
                  dynamic=True),
    ParameterSpec('force_feedforward', _DEFAULT.force_feedforward, 'subtract F_hat in the feed-forward tensions',
                  dynamic=True),
    ParameterSpec('force_cutoff', _DEFAULT.force_cutoff, 'low-pass of F_hat (Hz)', lo=0.0, hi=1e4, lo_open=True,
                  dynamic=True),
    ParameterSpec('force_accel_cutoff', _DEFAULT.force_accel_cutoff, "bandwidth of the differentiator giving P'' "
                  'for F_hat (Hz)', lo=0.0, hi=1e4, lo_open=True),
    ParameterSpec('force_accel_source', _DEFAULT.force_accel_source, "P'' in F_hat: measured (differentiated "
                  "estimate), reference (X_c''), none (quasi-static)", choices=ACCEL_SOURCES),
    ParameterSpec('force_filter_order', _DEFAULT.force_filter_order, 'cascaded first-order sections of the F_hat '
                  'low-pass', choices=FILTER_ORDERS),
    ParameterSpec('stretch_compensation', _DEFAULT.stretch_compensation, 'theta_d from the stretched cable length',
                  dynamic=True),
    ParameterSpec('tracker_correction', _DEFAULT.tracker_correction, 'optical outer position correction',
                  dynamic=True),
    ParameterSpec('tracker_gain', _DEFAULT.tracker_gain, 'integrator gain of the tracker correction (1/s)',
                  lo=0.0, hi=1e3, dynamic=True),
    ParameterSpec('tracker_max', _DEFAULT.tracker_max, 'clamp of each tracker correction component (m)', lo=0.0,
                  hi=1.0, dynamic=True),
    ParameterSpec('tracker_timeout', _DEFAULT.tracker_timeout, 'longest gap integrated between two tracker '
                  'samples (s)', lo=0.0, hi=10.0, lo_open=True, dynamic=True),
    ParameterSpec('resume_ramp_time', _DEFAULT.resume_ramp_time, 'reference speed ramp after a resume (s)', lo=0.0,
                  hi=60.0, dynamic=True),
    ParameterSpec('fk_iterations', _DEFAULT.fk_iterations, 'Gauss-Newton iterations of the encoder kinematics '
                  'per step', lo=1, hi=20),
    ParameterSpec('force_tare_time', _DEFAULT.force_tare_time, 'force-sensor tare: the admittance sees F_hat '
                  'minus its mean over the first this long of the run (the limb at rest in the cuff; zero '
                  'meanwhile), s; 0 = off', lo=0.0, hi=60.0),
    ParameterSpec('friction_compensation', _DEFAULT.friction_compensation, 'drum Coulomb friction feed-forward '
                  "tau_c tanh(theta_d' / friction_velocity) (N m, the identified tau_c); 0 = off", lo=0.0, hi=10.0,
                  dynamic=True),
    ParameterSpec('friction_velocity', _DEFAULT.friction_velocity, 'smoothing speed of the friction feed-forward '
                  '(rad/s)', lo=0.0, hi=100.0, lo_open=True, dynamic=True),
    ParameterSpec('pulley_kinematics', _DEFAULT.pulley_kinematics, 'inverse kinematics over swivelling pulleys '
                  'of radius geometry.pulley_radius (cdlr_model.pulleys; the encoder pose estimate stays the point '
                  'model). A calibrated robot file (its calibration section): pulleys always, IK and pose estimate'),
    ParameterSpec('limb_length', _DEFAULT.limb_length, 'a limb hinged at limb_hip carries the cuff: its length, '
                  'hip centre to cuff (m, as measured on the patient); 0 = no limb (the free point mass). With a '
                  'limb the tensions use the 2-D null space with a pretension along the limb (cdlr_model.'
                  'limb_statics) and the admittance sees the force perpendicular to the limb', lo=0.0, hi=3.0),
    ParameterSpec('limb_hip', _DEFAULT.limb_hip, 'the hip joint centre (m, frame coordinates; E1\'s '
                  'x0, y0, z0 by default), used when limb_length > 0', lo=-10.0, hi=10.0),
    ParameterSpec('limb_floor', _DEFAULT.limb_floor, 'with a limb: the lowest tension of every cable (N). 25 N: '
                  'the least floor with which E1 ran through in closed loop on the shipped drive for every one of '
                  'hardware seeds 1-10 (python -m cdlr_experiments.limb_e1: 15 N 0 of 5, 20 N 5 of 10, 25 and '
                  '30 N 10 of 10; held out, seeds 11-20: 8 of 10); statically 15 N would do (limb_margins; '
                  'docs/safety.md)', lo=0.0,
                  hi=500.0, dynamic=True),
    ParameterSpec('limb_cuff_mass', _DEFAULT.limb_cuff_mass, 'with a limb: the mass the cables carry of their '
                  "own, the cuff's (kg, weighed; cdlr_sim.leg's 1 kg): the force estimate and the feed-forward use "
                  "it instead of the robot file's point mass, so F_hat is the leg's push on the cuff (the hip's "
                  'reaction along the limb included, which the distribution leaves to the limb). The sliding-mode '
                  "law keeps the robot file's inertia", lo=0.0, hi=100.0, lo_open=True),
    ParameterSpec('limb_pretension_gain', _DEFAULT.limb_pretension_gain, 'with a limb: gain of the loop that '
                  'moves the commanded point along the limb until the measured pretension is the planned one '
                  '(m/(N s)); 0 = open loop', lo=0.0, hi=1.0, dynamic=True),
    ParameterSpec('limb_pretension_max', _DEFAULT.limb_pretension_max, 'with a limb: clamp of that offset (m)',
                  lo=0.0, hi=0.2, dynamic=True),
    ParameterSpec('limb_pretension_ramp', _DEFAULT.limb_pretension_ramp, 'with a limb: the floor ramps from the '
                  'lowest tension measured at the first step to limb_floor over this time (s); 0 = a step',
                  lo=0.0, hi=60.0),
    ParameterSpec('limb_internal_gain', _DEFAULT.limb_internal_gain, 'with a limb: gain of the loop that '
                  'shortens the cables along the null vector n until the measured internal force is the '
                  'planned one (m/(N s)); 0 = off', lo=0.0, hi=1.0, dynamic=True),
    ParameterSpec('limb_internal_max', _DEFAULT.limb_internal_max, 'with a limb: clamp of that cable-length '
                  'offset (m)', lo=0.0, hi=0.05, dynamic=True),
    ParameterSpec('limb_home_at_start', _DEFAULT.limb_home_at_start, 'with a limb: the first step takes the '
                  'measured drum angles as those of the start pose (the limb hangs there): the encoders\' home '
                  'lengths are re-referenced so the position loop does not start saturated by the model\'s '
                  'length errors (pulley wrap, calibration)'),
    ParameterSpec('limb_start', _DEFAULT.limb_start, 'with a limb: the start procedure before any motion '
                  '(cdlr_control.pretension_start): the drives in torque mode wind the cables from hanging to '
                  'the plan at the start pose, the reference held until every measured tension has stayed above '
                  'limb_floor - limb_start_margin for limb_start_dwell; a failure (timeout, over-tension, a '
                  'cable slack after it was up, a non-finite reading) ends the commands, and the driver brakes'),
    ParameterSpec('limb_start_margin', _DEFAULT.limb_start_margin, 'with a limb: the start counts a cable as '
                  'pretensioned at limb_floor minus this (N; the load cells\' offset 2 N + 1 N noise)', lo=0.0,
                  hi=100.0),
    ParameterSpec('limb_start_dwell', _DEFAULT.limb_start_dwell, 'with a limb: every cable pretensioned this '
                  'long (s) before the reference starts', lo=0.0, hi=60.0),
    ParameterSpec('limb_start_timeout', _DEFAULT.limb_start_timeout, 'with a limb: the start fails if not '
                  'pretensioned within this time of the first sample (s)', lo=0.0, hi=600.0, lo_open=True),
    ParameterSpec('limb_start_ramp', _DEFAULT.limb_start_ramp, 'with a limb: the start ramps the tensions from '
                  'the first measured ones to the plan over this time (s)', lo=0.0, hi=60.0),
)

# The controller's whole parameter table, in the flat dotted names of set_parameters() and of
# the fsmva node's ROS parameters. dynamic = may change while running; the others are fixed
# for a run (set_parameters() takes them too: they act from the next reset()).
PARAMETERS: tuple[ParameterSpec, ...] = (
    *(s.renamed(FLAT_NAMES[s.name]) if s.name in FLAT_NAMES else s for s in CONTROLLER_PARAMETERS),
    *prefixed('admittance.', ADMITTANCE_PARAMETERS),
    *prefixed('smc.', SLIDING_MODE_PARAMETERS),
    ParameterSpec('trajectory_params', {}, 'keyword arguments of the trajectory, a mapping (a JSON/YAML string '
                  'on ROS), e.g. {"times": [0, 4], "points": [[0.25, 0.84, 0.38], [0.3, 0.84, 0.45]]} or '
                  '{"path": "file.csv"} for waypoints'),
)
_SPECS = {s.name: s for s in PARAMETERS}


def validate_controller_params(p: ControllerParams) -> ControllerParams:
    """Raise ValidationError (a ValueError) naming the offending field; returns p."""
    check_fields(p, CONTROLLER_PARAMETERS)
    return p


def _unknown(key: Any) -> ValidationError:
    """'admittance.active.M9: unknown parameter; known under admittance.active.: M0, alpha, ...'."""
    if key in RENAMED_PARAMETERS:
        new = RENAMED_PARAMETERS[key]
        return ValidationError(f'{key}: unknown parameter, renamed to {new} (set {new} instead)', str(key))
    text = f'{key}: unknown parameter'
    if isinstance(key, str) and '.' in key:
        group = key.rsplit('.', 1)[0] + '.'
        known = [n[len(group):] for n in _SPECS if n.startswith(group)]
        if known:
            text += f"; known under {group}: {', '.join(known)}"
    return ValidationError(text, str(key))


def _within(prefix: str, exc: ValidationError) -> ValidationError:
    """An error of a sub-parameter set under its dotted prefix ('smc.' + 'K = ...')."""
    return ValidationError(f'{prefix}{exc}', prefix + (exc.field or ''))


@dataclass(frozen=True)
class _LimbDistribution:
    """What the step reads of a tension distribution, for the limb's (statics.TensionDistribution's fields)."""
    tensions: np.ndarray
    feasible: np.ndarray
    null_vector: np.ndarray   # the free point's null vector n (the second column of the limb's null basis)
    limb: Any                 # the LimbTensions


@dataclass
class Command:
    """What the driver applies (see module docstring)."""
    stamp: float                               # time of the sensor sample it was computed from
    torque: np.ndarray                         # (4,) feed-forward torque, N m
    velocity_reference: Optional[np.ndarray]   # (4,) drum speed reference, rad/s; None = torque mode
    angle_reference: np.ndarray                # (4,) theta_d, rad
    servo_velocity_gain: float                 # N m s/rad the drive applies to (vref - omega)
    hold: bool = False                         # True while frozen (holding torque, brake expected)


@dataclass
class Status:
    t: float
    t_ref: float                 # reference (trajectory) time
    X_d: np.ndarray
    X_c: np.ndarray              # X_d + dX (where the limb should be)
    X_cmd: np.ndarray            # X_c + tracker correction (what the inner loop is aimed at)
    dX: np.ndarray
    dV: np.ndarray
    F_hat: np.ndarray
    P_est: np.ndarray
    mode: str
    M_d: np.ndarray
    B_d: np.ndarray
    K_d: np.ndarray
    S: float                     # S_index used by the law (0 if stale)
    s_stale: bool
    s: np.ndarray                # sliding variables (4,)
    eps: np.ndarray              # switching gains (4,)
    T_ff: np.ndarray             # feed-forward tensions (4,)
    feasible: bool               # tension distribution feasible at X_cmd
    correction: np.ndarray       # tracker correction c (3,)
    saturated: bool              # admittance bound active
    frozen: bool
    trajectory: Any = field(default=None, repr=False, compare=False)
    limb_compression: float = math.nan   # with a limb: the planned compression of the limb (N)
    pretension_offset: float = 0.0       # with a limb: the commanded point's offset toward the hip (m)

    @property
    def phase(self) -> str:
        """Phase label of the trajectory at t_ref (computed on access)."""
        return '' if self.trajectory is None else str(self.trajectory.phase(self.t_ref))


def parameter_names() -> list[str]:
    """Every key set_parameters() accepts (the names of PARAMETERS)."""
    return [s.name for s in PARAMETERS]


class FsmvaController:
    """The FSMVA controller (see module docstring).

    FsmvaController(config, params=None, trajectory=None, trajectory_params=None,
                    reference_lengths=None, start_time=None)

    params: a mapping of flat parameter names (parameter_names(); PARAMETERS
        declares each: default, allowed values, description), e.g.
        {'admittance.mode': 'variable', 'smc.phi': 0.5, 'admittance.dx_max': 0.03}.
    trajectory: a cdlr_sim Trajectory (overrides params['trajectory']).
    trajectory_params: keyword arguments of make_trajectory (also settable as
        the parameter 'trajectory_params').
    reference_lengths: L_i0 of the encoders (default: lengths at default_home,
        as the plant and cdlr_model.kinematics).
    start_time: when the reference starts (default: the first step's t).
    """

    def __init__(self, config, params: Mapping[str, Any] | None = None, trajectory: Trajectory | None = None,
                 trajectory_params: Mapping[str, Any] | None = None, reference_lengths=None,
                 start_time: float | None = None):
        self.config = config
        self.b = np.array(config.pulleys, dtype=float)
        self._b = [tuple(float(v) for v in row) for row in self.b]
        cal = config.calibration
        # a calibrated robot file (config.calibration): a radius per drum, the identified reference
        # lengths, measured over the swivelling pulleys whose anchors it holds (pulley kinematics always)
        self.calibrated = cal is not None
        self.r = float(config.drum_radius) if cal is None else np.array(cal.drum_radii, dtype=float)
        self._r = [float(v) for v in np.broadcast_to(self.r, (4,))]
        self.ea = float(config.cable_ea)
        self.m = float(config.total_mass)
        self.g = np.asarray(config.gravity_vector, dtype=float)
        if reference_lengths is None and cal is not None:
            reference_lengths = cal.reference_lengths
        self.L0 = (cable_lengths(self.b, default_home(config)) if reference_lengths is None
                   else np.asarray(reference_lengths, dtype=float))
        self._L0 = [float(v) for v in self.L0]
        self._pulley_frames = None
        if config.pulley_radius > 0:
            from cdlr_model.pulleys import PulleySet, pulley_frames, pulley_lengths
            self._pulley_frames = np.repeat(pulley_frames(config.pulley_entry), 4, axis=0)
            self._pulley_set = PulleySet(self.b, self._pulley_frames, config.pulley_radius)
            base = self.L0 if cal is not None else pulley_lengths(self.b, self._pulley_frames, config.pulley_radius,
                                                                  default_home(config))
            self._L0_pulley_base = [float(v) for v in base]
            self._L0_pulley = list(self._L0_pulley_base)
        self.params = ControllerParams()
        self.adm_overrides: dict[str, Any] = {}
        self.adm_params = admittance_preset('none')
        self.smc_params = SlidingModeParams()
        self._trajectory_params = dict(trajectory_params or {})
        self._pending_trajectory = None
        self.smc = None
        self._apply(dict(params or {}), initial=True)
        if self.smc_params.servo_velocity_gain is None:
            # resolve the drive gain once: the driver configures its velocity loop from it
            self.smc_params = replace(self.smc_params,
                                      servo_velocity_gain=float(config.motor_inertia) * self.smc_params.K)
        if trajectory is not None:
            self.trajectory = trajectory
        self.start_time = start_time
        self.reset()

    # ------------------------------------------------------------------ parameters
    def _resolve(self, changes: Mapping[str, Any]):
        """Validated (top, adm, smc, overrides, traj_params) for a set of changes, or ValidationError."""
        top = {}
        smc = {}
        overrides = dict(self.adm_overrides)
        traj_params = dict(self._trajectory_params)
        for key, value in changes.items():
            spec = _SPECS.get(key) if isinstance(key, str) else None
            if spec is None:
                raise _unknown(key)
            value = spec.check(value)
            if key == 'trajectory_params':
                traj_params = value
            elif key in _FIELD_OF:                    # admittance.mode: the top-level configuration
                top[_FIELD_OF[key]] = value
            elif key.startswith('smc.'):
                smc[key[len('smc.'):]] = value
            elif key.startswith('admittance.'):
                overrides[key[len('admittance.'):]] = value
            else:
                top[key] = tuple(value) if key == 'limb_hip' else value
        new_top = replace(self.params, **top) if top else self.params
        validate_controller_params(new_top)
        adm = self._build_admittance(new_top, overrides)
        new_smc = replace(self.smc_params, **smc) if smc else self.smc_params
        try:
            validate_sliding_mode_params(new_smc)
        except ValidationError as exc:
            raise _within('smc.', exc) from None
        return new_top, adm, new_smc, overrides, traj_params

    @staticmethod
    def _build_admittance(top: ControllerParams, overrides: Mapping[str, Any]) -> AdmittanceParams:
        """The preset of top.admittance (admittance.mode) with the (validated) other admittance.* overrides."""
        base = admittance_preset('none' if top.admittance == 'custom' else top.admittance, top.admittance_preset)
        kw: dict[str, Any] = {}
        laws = {'active': base.active, 'passive': base.passive}
        for sub, value in overrides.items():
            if '.' in sub:
                mode, f = sub.split('.')
                laws[mode] = replace(laws[mode], **{f: value})
            else:
                kw[sub] = value
        kw['active'], kw['passive'] = laws['active'], laws['passive']
        if top.admittance == 'custom':
            kw['kind'] = 'fixed'
        try:
            return validate_admittance_params(replace(base, **kw))
        except ValidationError as exc:
            raise _within('admittance.', exc) from None

    def _apply(self, changes: Mapping[str, Any], initial: bool = False) -> None:
        top, adm, smc, overrides, traj_params = self._resolve(changes)
        traj_changed = initial or top.trajectory != self.params.trajectory or traj_params != self._trajectory_params
        if traj_changed:
            try:
                traj = make_trajectory(top.trajectory, **traj_params)
            except (ValueError, TypeError) as exc:
                if traj_params:
                    raise ValidationError(f'trajectory_params = {traj_params!r} (trajectory {top.trajectory!r}): '
                                          f'{exc}', 'trajectory_params') from None
                raise ValidationError(f'trajectory = {top.trajectory!r}: {exc}', 'trajectory') from None
        self.params, self.adm_params, self.smc_params = top, adm, smc
        self.adm_overrides, self._trajectory_params = overrides, traj_params
        self.dt = 1.0 / top.control_rate
        if traj_changed:
            self.trajectory = traj
        if not initial:
            self.admittance.set_params(adm)
            self.smc.set_params(smc)
            self.estimator.set_cutoff(self.dt, top.force_cutoff)

    def set_parameters(self, changes: Mapping[str, Any]) -> None:
        """Validated run-time change (all or nothing); raises ValidationError (a ValueError) naming the parameter.

        Admittance changes are applied bumplessly (state kept, rate-limited).
        control_rate cannot change at run time, nor (after the first step)
        smc.servo_split and smc.servo_velocity_gain; a trajectory change is
        validated now and takes effect at the next reset() (the running
        reference is never swapped under the limb), as do the other
        parameters PARAMETERS does not mark dynamic (the estimator's and the
        encoder kinematics' settings, admittance.initial_mode).
        """
        changes = dict(changes)
        if 'control_rate' in changes and changes['control_rate'] != self.params.control_rate:
            raise ValidationError('control_rate: cannot change while running (build a new controller)',
                                  'control_rate')
        for key in ('smc.servo_split', 'smc.servo_velocity_gain'):
            if self.steps > 0 and key in changes and changes[key] != getattr(self.smc_params, key[4:]):
                raise ValidationError(f'{key}: cannot change while running (the drive configures its velocity '
                                      f'loop from it); build a new controller and restart the driver', key)
        if 'trajectory' in changes or 'trajectory_params' in changes:
            running = self.trajectory
            self._apply(changes)
            self._pending_trajectory = self.trajectory
            self.trajectory = running
        else:
            self._apply(changes)

    def get_parameters(self) -> dict:
        """Current values of every parameter_names() key (admittance.* as in effect: preset and overrides)."""
        out = {}
        for spec in PARAMETERS:
            name = spec.name
            if name == 'trajectory_params':
                out[name] = dict(self._trajectory_params)
            elif name in _FIELD_OF:
                out[name] = getattr(self.params, _FIELD_OF[name])
            elif name.startswith('smc.'):
                out[name] = getattr(self.smc_params, name[len('smc.'):])
            elif name.startswith('admittance.'):
                out[name] = attrgetter(name[len('admittance.'):])(self.adm_params)
            elif name == 'limb_hip':
                out[name] = list(self.params.limb_hip)      # a vector parameter reads back as a list
            else:
                out[name] = getattr(self.params, name)
        return out

    @property
    def servo_velocity_gain(self) -> float:
        """Gain (N m s/rad) the drive applies to (velocity_reference - omega); 0 in torque mode."""
        return self.smc.servo_velocity_gain

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Back to the start of the trajectory (call with the plant at its start pose)."""
        if self._pending_trajectory is not None:
            self.trajectory = self._pending_trajectory
            self._pending_trajectory = None
        p = self.params
        self.admittance = AdmittanceController(self.adm_params, self.dt)
        if self.smc is None:
            self.smc = FuzzySlidingMode(self.config, self.smc_params, self.dt)
        else:
            self.smc.set_params(self.smc_params)
        self.smc.reset()
        P0 = self.trajectory.initial_position
        self.encoder_position = EncoderPoseEstimator(Kinematics(self.config, reference_lengths=self.L0), P0,
                                                     iterations=p.fk_iterations, cable_ea=self.config.cable_ea)
        # a limb on a hip: the cables carry the cuff; the leg is the patient, whose push F_hat estimates
        self.m = p.limb_cuff_mass if p.limb_length > 0.0 else float(self.config.total_mass)
        self.estimator = ForceEstimator(self.config, self.dt, p.force_cutoff, p.force_accel_cutoff,
                                        p.force_accel_source, mass=self.m, order=p.force_filter_order)
        self.correction = np.zeros(3)
        self._tare_sum = np.zeros(3)
        self._tare_n = 0
        self._tare = None                # the F_hat bias once the tare window is over
        self._xc_history: deque = deque(maxlen=max(16, int(1.0 / self.dt)))
        self._last_tracker_time = None
        self.frozen = False
        self._t0 = None                  # time at reference time 0
        self._tau = 0.0                  # reference time
        self._rate = 1.0                 # d tau / dt (resume ramp)
        self._last_t = None
        self._last_acc_c = None
        # a limb hinged at a hip carries the cuff (limb_length > 0): its pretension loop and last plan
        self.limb_on = p.limb_length > 0.0
        self._hip = np.array(p.limb_hip, dtype=float)
        self.pretension = PretensionLoop(p.limb_pretension_gain, p.limb_pretension_max)
        self.internal = InternalForceLoop(p.limb_internal_gain, p.limb_internal_max)
        self._limb_plan = None           # the last LimbTensions (its along_limb is the planned pretension)
        self._limb_start_floor = None    # the lowest measured tension at the first step (the ramp's start)
        self._home_shift = None          # (4,) m added to the home lengths by limb_home_at_start
        self._L0 = [float(v) for v in self.L0]
        if self._pulley_frames is not None:
            self._L0_pulley = list(self._L0_pulley_base)
        # the start on a limb (limb_start): from hanging to pretensioned before the reference starts
        self.start_check = PretensionStart(self._start_params()) if self.limb_on and p.limb_start else None
        self.start_ramp: TensionRamp | None = None
        self.start_decision: StartDecision | None = None   # the latest; READY once E1 runs
        self.last_command: Command | None = None
        self.last_status: Status | None = None
        self.steps = 0

    def freeze(self) -> None:
        """E-stop: stop integrating, hold the reference (resume() continues from here)."""
        self.frozen = True

    def resume(self, t: float | None = None) -> None:
        """Continue after a freeze without a jump: the reference resumes from where it froze.

        The reference time is shifted (it did not advance while frozen) and its
        rate ramps from 0 to 1 over resume_ramp_time, so the reference position
        and velocity are continuous.
        """
        if not self.frozen:
            return
        self.frozen = False
        self._rate = 0.0 if self.params.resume_ramp_time > 0 else 1.0
        self.smc.reset()
        if t is not None:
            self._last_t = float(t)

    # ------------------------------------------------------------------ the step
    def _advance_reference_time(self, t: float) -> None:
        if self._t0 is None:
            self._t0 = t if self.start_time is None else float(self.start_time)
            self._tau = t - self._t0
            self._last_t = t
            return
        dt = t - self._last_t if self._last_t is not None else 0.0
        self._last_t = t
        if dt <= 0.0:
            return
        ramp = self.params.resume_ramp_time
        if self._rate < 1.0 and ramp > 0:
            r0 = self._rate
            self._rate = min(1.0, r0 + dt / ramp)
            self._tau += 0.5 * (r0 + self._rate) * dt
        else:
            self._rate = 1.0
            self._tau += dt

    def _reference(self):
        pos, vel, acc = self.trajectory.sample(self._tau)
        rho = self._rate
        if rho < 1.0:
            rho_dot = 1.0 / self.params.resume_ramp_time
            acc = rho * rho * acc + rho_dot * vel
            vel = rho * vel
        return pos, vel, acc

    def _hold_command(self, t, tensions_meas) -> Command:
        last = self.last_command
        T = np.maximum(np.asarray(tensions_meas, dtype=float), 0.0)
        angle = last.angle_reference.copy() if last is not None else np.zeros(4)
        vref = np.zeros(4) if self.smc.params.servo_split else None
        return Command(stamp=t, torque=self.r * T, velocity_reference=vref, angle_reference=angle,
                       servo_velocity_gain=self.servo_velocity_gain, hold=True)

    def _tracker_update(self, tracker) -> None:
        """Outer position correction from tracker samples [(t_meas, P)] or one (t_meas, P)."""
        if tracker is None:
            return
        samples = tracker
        if isinstance(tracker, tuple) and len(tracker) == 2 and np.ndim(tracker[1]) == 1:
            samples = [tracker]
        p = self.params
        for t_m, P_m in samples:
            P_m = np.asarray(P_m, dtype=float)
            if P_m.shape != (3,) or not np.all(np.isfinite(P_m)):
                continue
            Xc_m = self._xc_at(float(t_m))
            if Xc_m is None:
                continue
            if self._last_tracker_time is None:
                gap = 0.0
            else:
                gap = min(max(0.0, float(t_m) - self._last_tracker_time), p.tracker_timeout)
            self._last_tracker_time = float(t_m)
            if p.tracker_correction and gap > 0.0:
                self.correction = np.clip(self.correction + p.tracker_gain * gap * (Xc_m - P_m),
                                          -p.tracker_max, p.tracker_max)

    def _xc_at(self, t_m: float):
        """X_c at a past time (linear interpolation in the history), None if outside it."""
        h = self._xc_history
        if not h or t_m < h[0][0] - 1e-9 or t_m > h[-1][0] + 1e-9:
            return None
        for k in range(len(h) - 1, -1, -1):
            if h[k][0] <= t_m + 1e-12:
                if k == len(h) - 1:
                    return h[k][1]
                t0, x0 = h[k]
                t1, x1 = h[k + 1]
                w = 0.0 if t1 <= t0 else (t_m - t0) / (t1 - t0)
                return x0 + w * (x1 - x0)
        return h[0][1]

    def step(self, t: float, theta_meas, omega_meas, tensions_meas, tracker=None,
             s_index: float | None = None, s_index_age: float | None = None) -> tuple[Command, Status]:
        """One control period.

        t: time of the sensor sample (s). theta_meas, omega_meas: (4,) drum
        angles (rad) and speeds (rad/s). tensions_meas: (4,) N. tracker: None,
        one (t_meas, P) or a list of them (the samples that became available).
        s_index: latest S_index in [0, 1] (None if none yet); s_index_age: its
        age (s) at t. Returns (Command, Status).

        The steps of the module docstring, in order: reference, position
        estimate, interaction force, admittance update (X_c = X_d + dX),
        feed-forward tensions, motor references theta_d = IK(X_c + c), and the
        fuzzy sliding-mode torque (sliding surface s, fuzzy gain eps, torque).
        """
        t = float(t)
        theta = np.asarray(theta_meas, dtype=float)
        omega = np.asarray(omega_meas, dtype=float)
        tens = self.config.measured_tensions(tensions_meas)   # load-cell gain/offset when calibrated
        if self.start_decision is not None and self.start_decision.failed:
            return None, self.last_status                     # a failed start commands nothing more
        if self.frozen:
            return self._frozen_step(t, tens)
        if self.start_check is not None:
            held = self._start_step(t, theta, tens)
            if held is not None:
                return held
        self._advance_reference_time(t)
        self.steps += 1
        Xd, Vd, Ad = self._reference()
        P_est = self._position_estimate(theta, tens, tracker)
        F_hat = self.estimator.update(P_est, tens, self._last_acc_c)
        out = self._admittance_update(self._limb_perpendicular(F_hat, P_est) if self.limb_on else F_hat, Vd,
                                      s_index, s_index_age)
        Xc, Vc, Ac = self._commanded_motion(t, Xd, Vd, Ad, out)
        Xcmd = Xc + self.correction
        if self.limb_on:
            Xcmd = self._pretension_offset(Xcmd, P_est, tens)
        T_ff, dist = self._feedforward_tensions(Xcmd, Vc, Ac, F_hat)
        Tl = T_ff.tolist()
        theta_d, theta_d_dot, theta_d_ddot, jac = self._motor_references(Xcmd, Vc, Ac, Tl)
        if self.limb_on and self._home_shift is None and self.params.limb_home_at_start:
            theta_d = self._home_at_start(theta_d, theta, Xcmd)
        if self.limb_on and self.internal.offset != 0.0:
            # the internal-force loop: cables shortened by psi n (dtheta = -dL / r)
            n = self._limb_plan.null_basis[:, 1]
            if np.all(np.isfinite(n)):
                theta_d = theta_d + (self.internal.offset / self.r) * n
        torque, vref, s, eps = self._sliding_mode_torque(theta_d, theta_d_dot, theta_d_ddot, theta, omega, Tl,
                                                         jac, dist)
        cmd = Command(stamp=t, torque=torque, velocity_reference=vref, angle_reference=theta_d,
                      servo_velocity_gain=self.servo_velocity_gain)
        st = Status(t=t, t_ref=self._tau, X_d=Xd, X_c=Xc, X_cmd=Xcmd, dX=out.dX, dV=out.dV, F_hat=F_hat,
                    P_est=P_est, mode=out.mode, M_d=out.M, B_d=out.B, K_d=out.K, S=out.S, s_stale=out.s_stale,
                    s=s, eps=eps, T_ff=T_ff, feasible=bool(dist.feasible), correction=self.correction.copy(),
                    saturated=out.saturated, frozen=False, trajectory=self.trajectory)
        if self.limb_on:
            st.limb_compression = float(self._limb_plan.compression)
            st.pretension_offset = self.pretension.offset
        self.last_command, self.last_status = cmd, st
        return cmd, st

    def _frozen_step(self, t: float, tens: np.ndarray) -> tuple[Command, Status | None]:
        """While frozen: the holding torque, the last status marked frozen, nothing integrated."""
        self._last_t = t
        cmd = self._hold_command(t, tens)
        self.last_command = cmd
        st = replace(self.last_status, t=t, frozen=True) if self.last_status is not None else None
        self.last_status = st
        return cmd, st

    def _position_estimate(self, theta: np.ndarray, tens: np.ndarray, tracker) -> np.ndarray:
        """P_est: the encoders' forward kinematics (stretch corrected) minus the tracker correction c."""
        self._tracker_update(tracker)
        P_fk, _ = self.encoder_position.update(theta, tensions=tens)
        return P_fk - self.correction

    def _admittance_force(self, F_hat: np.ndarray) -> np.ndarray:
        """The force the admittance sees: F_hat, minus its tare once force_tare_time is set."""
        p = self.params
        F_adm = F_hat
        if p.force_tare_time > 0:
            # force-sensor tare: the limb rests in the cuff at the start; its static load is not an interaction
            if self._tare is None:
                if self._tau < p.force_tare_time:
                    self._tare_sum += F_hat
                    self._tare_n += 1
                    F_adm = np.zeros(3)
                else:
                    self._tare = self._tare_sum / max(1, self._tare_n)
            if self._tare is not None:
                F_adm = F_hat - self._tare
        return F_adm

    def _admittance_update(self, F_hat: np.ndarray, Vd: np.ndarray, s_index, s_index_age):
        """The admittance update: M_d dX'' + B_d dX' + K_d dX = F (admittance.py, the variable law from S)."""
        return self.admittance.step(self._tau, self._admittance_force(F_hat), Vd, s_index, s_index_age)

    def _commanded_motion(self, t: float, Xd, Vd, Ad, out):
        """X_c = X_d + dX and its derivatives (recorded for the tracker correction and F_hat's P'')."""
        Xc = Xd + out.dX
        Vc = Vd + out.dV
        Ac = Ad + out.dA
        self._last_acc_c = Ac
        self._xc_history.append((t, Xc))
        return Xc, Vc, Ac

    def _feedforward_tensions(self, Xcmd: np.ndarray, Vc: np.ndarray, Ac: np.ndarray, F_hat: np.ndarray):
        """T_ff: the min-variance tensions holding m (X_c'' - g) - F_hat at X_cmd; (T_ff, the distribution)."""
        F_ext = self.m * self.g - self.m * Ac
        if self.params.force_feedforward:
            F_ext = F_ext + F_hat
        if self.limb_on:
            dist = self._limb_tensions(Xcmd, F_ext)
        else:
            dist = distribute_tensions(self.config, Xcmd, F_ext, dP=Vc)
        T_ff = dist.tensions
        if not np.all(np.isfinite(T_ff)):
            T_ff = np.full(4, self.config.tension_min)
        T_ff = np.maximum(T_ff, 0.0)
        return T_ff, dist

    # ------------------------------------------------------------------ the start on a limb (limb_start)
    def _start_params(self) -> PretensionStartParams:
        p, cfg = self.params, self.config
        try:
            return PretensionStartParams(floor=min(p.limb_floor, cfg.tension_max), margin=p.limb_start_margin,
                                         dwell=p.limb_start_dwell, timeout=p.limb_start_timeout,
                                         t_max=min(float(cfg.tension_max), max(100.0, 2.0 * p.limb_floor)))
        except ValueError as exc:      # e.g. limb_floor - limb_start_margin below the slack level
            raise ValidationError(f'limb_start_margin / limb_start_dwell / limb_start_timeout: {exc}',
                                  'limb_start_margin') from None

    def _start_step(self, t: float, theta: np.ndarray, tens: np.ndarray):
        """While the start holds: (the torque-mode Command, Status); failed: (None, Status); ready: None."""
        d = self.start_check.update(t, tens)
        P0 = np.asarray(self.trajectory.initial_position, dtype=float)
        if self.start_ramp is None and not d.failed:
            plan = self._limb_tensions(P0, self.m * self.g).tensions    # what E1's first step distributes
            if not np.all(np.isfinite(plan)):
                d = self.start_check.fail('plan', f'no limb distribution at the start pose {P0.tolist()} '
                                           f'(limb_floor {self.params.limb_floor:g} N)', d.lowest)
            else:
                self.start_ramp = TensionRamp(plan, self.r, ramp=self.params.limb_start_ramp)
        self.start_decision = d
        if d.state == READY:
            self.start_check = None            # E1 starts now: its reference time 0 is this sample
            return None
        if d.failed:
            self.last_command, self.last_status = None, self._start_status(t, P0, tens, 'start_failed')
            return None, self.last_status
        torque = self.start_ramp.torque(t, tens)
        cmd = Command(stamp=t, torque=torque, velocity_reference=None, angle_reference=theta.copy(),
                      servo_velocity_gain=self.servo_velocity_gain)
        st = self._start_status(t, P0, self.start_ramp.reference(t), 'pretension')
        self.last_command, self.last_status = cmd, st
        return cmd, st

    def _start_status(self, t: float, P0: np.ndarray, T_ref: np.ndarray, mode: str) -> Status:
        z3, nan3 = np.zeros(3), np.full(3, math.nan)
        return Status(t=t, t_ref=0.0, X_d=P0, X_c=P0, X_cmd=P0, dX=z3, dV=z3, F_hat=z3, P_est=P0, mode=mode,
                      M_d=nan3, B_d=nan3, K_d=nan3, S=math.nan, s_stale=False, s=np.zeros(4), eps=np.zeros(4),
                      T_ff=T_ref, feasible=True, correction=self.correction.copy(), saturated=False, frozen=False,
                      trajectory=self.trajectory)

    # ------------------------------------------------------------------ a limb on a hip (cdlr_model.limb_statics)
    def _limb_perpendicular(self, F: np.ndarray, P: np.ndarray) -> np.ndarray:
        """F without its component along the limb at P: the limb is rigid there, nothing to comply with."""
        e, _ = limb_direction(P, self._hip)
        if not np.all(np.isfinite(e)):
            return F
        return F - float(np.dot(F, e)) * e

    def _pretension_offset(self, Xcmd: np.ndarray, P_est: np.ndarray, tens: np.ndarray) -> np.ndarray:
        """X_cmd moved toward the hip by the pretension loop (planned vs measured resultant along the limb)."""
        p = self.params
        loop = self.pretension
        loop.gain, loop.max_offset = p.limb_pretension_gain, p.limb_pretension_max
        e, _ = limb_direction(Xcmd, self._hip)
        if not np.all(np.isfinite(e)):
            return Xcmd
        if self._limb_plan is not None:
            u, _, _ = cable_geometry(self.b, P_est)
            loop.update(float(self._limb_plan.along_limb), float(along_limb_resultant(u, e, tens)), self.dt)
            inner = self.internal
            inner.gain, inner.max_offset = p.limb_internal_gain, p.limb_internal_max
            inner.update(self._limb_plan.null_basis[:, 1], self._limb_plan.tensions, tens, self.dt)
        elif self._limb_start_floor is None:
            self._limb_start_floor = max(0.0, float(np.min(tens))) if np.all(np.isfinite(tens)) else 0.0
        return Xcmd + loop.offset * e

    def _home_at_start(self, theta_d: np.ndarray, theta: np.ndarray, Xcmd: np.ndarray) -> np.ndarray:
        """Home the encoders at the start pose: home lengths shifted so that theta_d = theta now; returns theta."""
        if not np.all(np.isfinite(theta)):
            return theta_d
        shift = self.r * (theta - theta_d)
        self._home_shift = shift
        self._L0 = [a + b for a, b in zip(self._L0, shift.tolist())]
        if self._pulley_frames is not None:
            self._L0_pulley = [a + b for a, b in zip(self._L0_pulley, shift.tolist())]
        p = self.params
        self.encoder_position = EncoderPoseEstimator(Kinematics(self.config, reference_lengths=self.L0 + shift), Xcmd,
                                                     iterations=p.fk_iterations, cable_ea=self.config.cable_ea)
        return theta.copy()

    def _limb_floor_now(self) -> float:
        """limb_floor, ramped in from the first measured tensions over limb_pretension_ramp."""
        p = self.params
        floor = min(p.limb_floor, self.config.tension_max)
        start = self._limb_start_floor
        if p.limb_pretension_ramp <= 0.0 or start is None or self._tau >= p.limb_pretension_ramp:
            return floor
        return start + (floor - start) * max(0.0, self._tau) / p.limb_pretension_ramp

    def _limb_tensions(self, Xcmd: np.ndarray, F_ext: np.ndarray):
        """The constrained distribution at X_cmd; a result with .tensions, .feasible and the free null vector."""
        p, cfg = self.params, self.config
        u, _, _ = cable_geometry(self.b, Xcmd)
        floor = self._limb_floor_now()
        res = distribute_limb_tensions(u, Xcmd, self._hip, p.limb_length, -F_ext, floor,
                                       min(floor, cfg.tension_min), cfg.tension_max)
        self._limb_plan = res
        return _LimbDistribution(res.tensions, res.feasible, res.null_basis[:, 1], res)

    def _motor_references(self, Xcmd: np.ndarray, Vc: np.ndarray, Ac: np.ndarray, Tl: list):
        """theta_d = IK(X_cmd) with the stretch T_ff / EA compensated, theta_d', theta_d'', and J (plain floats).

        Returns (theta_d (4,) array, theta_d' list, theta_d'' list, the Jacobian rows -u_i).
        """
        p = self.params
        xc, yc, zc = Xcmd.tolist()
        vx, vy, vz = Vc.tolist()
        ax, ay, az = Ac.tolist()
        v2 = vx * vx + vy * vy + vz * vz
        ea, L0 = self.ea, self._L0
        theta_d, theta_d_dot, theta_d_ddot, jac = [0.0] * 4, [0.0] * 4, [0.0] * 4, []
        stretch = p.stretch_compensation
        pulley = (p.pulley_kinematics or self.calibrated) and self._pulley_frames is not None
        if pulley:
            Lp, up, bp = self._pulley_set.geometry(xc, yc, zc)
            L0 = self._L0_pulley
        for i in range(4):
            if pulley:
                # L over the pulley; u toward the exit point; the free segment's curvature term
                L = Lp[i]
                ux, uy, uz = up[i]
                Lf = L - self.config.pulley_radius * bp[i]
            else:
                bx, by, bz = self._b[i]
                dx, dy, dz = bx - xc, by - yc, bz - zc
                L = math.sqrt(dx * dx + dy * dy + dz * dz)
                ux, uy, uz = dx / L, dy / L, dz / L
                Lf = L
            udv = ux * vx + uy * vy + uz * vz
            Ldd = -(ux * ax + uy * ay + uz * az) + (v2 - udv * udv) / Lf
            l_d = L * ea / (ea + Tl[i]) if stretch else L
            r = self._r[i]
            theta_d[i] = (L0[i] - l_d) / r
            theta_d_dot[i] = udv / r
            theta_d_ddot[i] = -Ldd / r
            jac.append((-ux, -uy, -uz))
        return np.array(theta_d), theta_d_dot, theta_d_ddot, jac

    def _sliding_mode_torque(self, theta_d: np.ndarray, theta_d_dot: list, theta_d_ddot: list, theta: np.ndarray,
                             omega: np.ndarray, Tl: list, jac: list, dist):
        """The inner loop (sliding_mode.py): (torque, velocity reference, s, eps).

        The sliding surface s = K e + e' (e = theta_d - theta), the fuzzy gain
        eps = xi_u + fuz(s, s') and the torque J_m (theta_d'' + eps sat(s / Phi))
        + B_m theta_d' + r T_ff (+ J_m K e' without the servo split), then the
        optional Coulomb friction feed-forward tau_c tanh(theta_d' / w).
        """
        smc = self.smc
        torque, vref, s, eps = smc.compute(theta_d.tolist(), theta_d_dot, theta_d_ddot,
                                           theta.tolist(), omega.tolist(), Tl,
                                           jacobian=np.array(jac) if smc.params.inertia == 'full' else None,
                                           null_vector=dist.null_vector.tolist() if smc.params.K_i > 0 else None)
        p = self.params
        if p.friction_compensation > 0:
            fc, iw = p.friction_compensation, 1.0 / p.friction_velocity
            torque = np.asarray(torque, dtype=float) + fc * np.tanh(np.asarray(theta_d_dot) * iw)
        return torque, vref, s, eps

    @property
    def reference_time(self) -> float:
        return self._tau

    @property
    def mode_switches(self) -> int:
        return self.admittance.detector.switches
