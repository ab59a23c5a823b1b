"""In-process closed-loop simulation (no ROS): Plant + SensorSuite + FsmvaController.

    result = run_closed_loop(experiment='e1', controller_params={'admittance.mode': 'small'},
                             rate=1000.0, delay=0.001, duration=4.0)
    result.stats()           # error of the TRUE position vs X_d, overall and per phase

Timing: at every control instant t_k = k / rate the sensors are sampled
(quantised encoders with their velocity observer, noisy load cells, the
optical tracker with its rate / latency / dropouts), the controller computes a
command stamped t_k, and the plant applies it from t_k + delay on (the
previous command stays on until then: a sensor-to-actuator delay, split
exactly inside the plant step). The drive's velocity loop runs inside the
plant at its substep rate with the controller's servo_velocity_gain. The
patient force is evaluated at the start of every plant chunk and held over it.

The plant starts at rest at the trajectory's start pose in static equilibrium
under gravity plus the patient force at t = 0 (the limb already rests on the
cuff) with the min-variance tensions; `plant_config` may differ from the
controller's `config` (model mismatch: e.g. drum radius, mass).

The S_index is None (stale: the law uses S = 0) unless `s_index` is given: a
constant, a callable s_index(t, P, tensions, V) -> float, or an object with
evaluate(P, tensions, speed).index (cdlr_safety.index.SafetyEvaluator),
evaluated every 1 / s_index_rate seconds from the measured tensions and the
true pose (the supervisor's view), and passed with its age.

CLI: python -m cdlr_experiments.closed_loop --experiment e1 --admittance none|small|medium|large|variable
     --rate 1000 --delay 0.001 [--duration 14.6] [--preset paper|recommended] [--no-split] ...
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time as _time
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from cdlr_control.controller import Command, FsmvaController
from cdlr_model.config import default_config
from cdlr_model.metrics import phase_stats
from cdlr_sim.fidelity import load_hardware
from cdlr_sim.patient import ConstantForce, ZeroForce
from cdlr_sim.robot import SimulatedRobot

E1_FORCE = (0.0, 0.0, -10.0)


@dataclass
class ClosedLoopResult:
    t: np.ndarray              # (N,) control instants
    P: np.ndarray              # (N, 3) true position at t
    V: np.ndarray              # (N, 3) true velocity
    X_d: np.ndarray
    X_c: np.ndarray
    X_cmd: np.ndarray
    F_hat: np.ndarray
    F_patient: np.ndarray
    tensions: np.ndarray       # (N, 4) true tensions at t (at P)
    tensions_measured: np.ndarray  # (N, 4) the load cells' readings at t (drum side, calibration, noise)
    tensions_min: np.ndarray   # (N,) smallest true tension over the period (every plant chunk)
    torque: np.ndarray         # (N, 4) applied motor torque (drive output, last substep)
    torque_command: np.ndarray # (N, 4) controller's torque command
    theta_error: np.ndarray    # (N, 4) theta_d - theta_true
    s: np.ndarray
    eps: np.ndarray
    S: np.ndarray              # S used by the law (0 when stale)
    S_index: np.ndarray        # evaluator output (nan when none)
    mode: np.ndarray           # (N,) str
    phase: np.ndarray          # (N,) str, trajectory phase at the reference time
    t_ref: np.ndarray          # (N,) reference (trajectory) time
    M_d: np.ndarray
    B_d: np.ndarray
    K_d: np.ndarray
    correction: np.ndarray
    feasible: np.ndarray
    info: dict = field(default_factory=dict)

    def stats(self, against: str = 'X_d', t_min: float = 0.0) -> dict:
        """phase_stats of P - X_d (or X_c) for t >= t_min; keys 'all' and each phase."""
        ref = self.X_d if against == 'X_d' else self.X_c
        sel = self.t >= t_min
        return phase_stats(self.P[sel], ref[sel], self.phase[sel])

    @property
    def min_tension(self) -> float:
        return float(np.min(self.tensions_min))

    @property
    def mode_switches(self) -> list[float]:
        m = self.mode
        return [float(self.t[k]) for k in range(1, len(m)) if m[k] != m[k - 1]]

    def chattering(self) -> float:
        """RMS of the step-to-step change of the applied torque (N m), a chattering measure."""
        d = np.diff(self.torque, axis=0)
        return float(np.sqrt(np.mean(d * d))) if len(d) else 0.0


def _s_index_function(s_index):
    if s_index is None:
        return None
    if isinstance(s_index, (int, float)):
        value = float(s_index)
        return lambda t, P, T, V: value
    if hasattr(s_index, 'evaluate'):
        ev = s_index
        return lambda t, P, T, V: float(ev.evaluate(P, T, float(np.linalg.norm(V))).index)
    if callable(s_index):
        return s_index
    raise ValueError(f's_index = {s_index!r}: expected None, a number, a callable or an evaluator')


def run_closed_loop(experiment: str = 'e1', controller_params: Mapping[str, Any] | None = None,
                    rate: float = 1000.0, delay: float = 0.0, duration: float | None = None,
                    config=None, plant_config=None, patient=None, seed: int | None = 0,
                    sensors=None, s_index=None, s_index_rate: float = 200.0, s_index_latency: float = 0.0,
                    trajectory_params: Mapping[str, Any] | None = None, substep: float = 2e-4,
                    freeze_intervals=(), encoder_bandwidth_hz: float = 50.0,
                    velocity_mode: str = 'observer', tracker_enabled: bool = True,
                    progress: bool = False, hardware=None, hardware_seed: int = 0) -> ClosedLoopResult:
    """Run one closed-loop simulation; see the module docstring.

    hardware: the true robot's effects (a cdlr_sim.fidelity.HardwareConfig, a preset name
    'ideal' / 'realistic', or None = ideal); hardware_seed: the seed of its draw.
    patient: a cdlr_sim.patient force model, a force vector, a cdlr_sim.leg.LegPatient, or None.
    """
    config = default_config() if config is None else config
    plant_config = config if plant_config is None else plant_config
    ctrl = _controller(config, experiment, controller_params, rate, trajectory_params)
    traj = ctrl.trajectory
    if duration is None:
        duration = traj.duration
    patient = _patient_model(experiment, patient)
    if not (delay >= 0.0 and math.isfinite(delay)):
        raise ValueError(f'delay = {delay!r}: must be >= 0 s')
    if isinstance(hardware, str):
        hardware = load_hardware(hardware)
    robot = SimulatedRobot(plant_config, traj.initial_position, hardware=hardware, hardware_seed=hardware_seed,
                           seed=seed, sensors=sensors if sensors is not None else config.sensors, substep=substep,
                           servo_velocity_gain=ctrl.servo_velocity_gain, patient=patient,
                           encoder_bandwidth_hz=encoder_bandwidth_hz, velocity_mode=velocity_mode)
    s_feed = _SafetyIndexFeed(_s_index_function(s_index), s_index_rate, s_index_latency)
    freeze_intervals = sorted((float(a), float(b)) for a, b in freeze_intervals)

    dt = 1.0 / rate
    n = int(round(duration * rate))
    log = _Recording(n, dt)
    commands = _CommandPath(robot.plant, delay, ctrl.servo_velocity_gain)
    wall0 = _time.perf_counter()
    ctrl_time = 0.0
    for k in range(n):
        t = log.t[k]
        st = robot.plant.state
        T_true = robot.plant.tensions
        reading = robot.sample(t)
        log.safety_index(k, s_feed.update(t, st, reading.tensions))
        brake = _follow_freeze_windows(ctrl, t, freeze_intervals)
        c0 = _time.perf_counter()
        cmd, status = ctrl.step(t, reading.theta, reading.omega, reading.tensions,
                                reading.optical if tracker_enabled else None, s_feed.value, s_feed.age(t))
        ctrl_time += _time.perf_counter() - c0
        if cmd is None:        # a failed limb start commands nothing more: the driver's watchdog brakes
            brake, cmd = True, _no_command(t)
        lowest_tension = commands.advance(robot, t, dt, cmd, brake, T_true)
        log.record(k, st, T_true, reading, robot, cmd, status, lowest_tension)
        if progress and k % max(1, n // 20) == 0:
            print(f'  t = {t:6.2f} s', file=sys.stderr)
    wall = _time.perf_counter() - wall0
    info = {'experiment': experiment, 'rate': rate, 'delay': delay, 'duration': duration, 'seed': seed,
            'controller_params': ctrl.get_parameters(), 'servo_velocity_gain': ctrl.servo_velocity_gain,
            'wall_time': wall, 'controller_time_per_step': ctrl_time / max(1, n),
            'mode_switch_times': list(ctrl.admittance.detector.switch_times),
            'tracker_samples': robot.sensors.tracker.samples_taken,
            'tracker_dropped': robot.sensors.tracker.samples_dropped}
    return log.result(traj, info)


# ---------------------------------------------------------------------------- the steps of a run
def _no_command(t: float) -> Command:
    """What the drives hold when the controller commands nothing (braked anyway): zero torque."""
    z = np.zeros(4)
    return Command(stamp=t, torque=z, velocity_reference=None, angle_reference=z, servo_velocity_gain=0.0)


def _controller(config, experiment: str, controller_params, rate: float, trajectory_params) -> FsmvaController:
    """The controller under test: its parameters, the experiment's trajectory unless they name one, the rate."""
    params = dict(controller_params or {})
    params.setdefault('trajectory', experiment)
    params['control_rate'] = float(rate)
    if trajectory_params is not None:
        params['trajectory_params'] = dict(trajectory_params)
    return FsmvaController(config, params)


def _patient_model(experiment: str, patient):
    """None: E1's constant 10 N (the paper's set-up), no force otherwise; a vector: that constant force."""
    if patient is None:
        return ConstantForce(E1_FORCE) if experiment.lower() in ('e1', 'flexion_extension') else ZeroForce()
    if isinstance(patient, (tuple, list, np.ndarray)):
        return ConstantForce(tuple(float(v) for v in patient))
    return patient


class _SafetyIndexFeed:
    """The supervisor's view: S_index evaluated every 1 / rate s, delivered `latency` s later.

    value / age(t) are what the controller gets (None while no value has arrived).
    """

    def __init__(self, s_fn, rate: float, latency: float):
        self.s_fn, self.rate, self.latency = s_fn, rate, latency
        self.value, self.time = None, None
        self._next_eval = 0.0
        self._queue: deque = deque()

    def update(self, t, state, tensions) -> float:
        """Evaluate if due, deliver what has arrived by t; returns the newest arrival (nan: none this step)."""
        arrived = math.nan
        if self.s_fn is not None and t >= self._next_eval - 1e-12:
            self._queue.append((t + self.latency, t, float(self.s_fn(t, state.P, tensions, state.V))))
            self._next_eval += 1.0 / self.rate
        while self._queue and self._queue[0][0] <= t + 1e-12:
            _, self.time, self.value = self._queue.popleft()
            arrived = self.value
        return arrived

    def age(self, t):
        return None if self.time is None else t - self.time


def _follow_freeze_windows(ctrl, t, freeze_intervals) -> bool:
    """E-stop windows: freeze the controller inside one, resume it after; True = brake the plant."""
    in_freeze = any(a <= t < b for a, b in freeze_intervals)
    if in_freeze and not ctrl.frozen:
        ctrl.freeze()
    elif not in_freeze and ctrl.frozen:
        ctrl.resume(t)
    return in_freeze


class _CommandPath:
    """Sensor-to-actuator delay: each command acts from its stamp + delay on, the previous one until then."""

    def __init__(self, plant, delay: float, servo_velocity_gain: float):
        self.delay = delay
        # the command in force before the first one arrives: hold the start tensions
        self.torque = plant.initial_torques.copy()
        self.velocity_reference = np.zeros(4) if servo_velocity_gain > 0 else None
        self._pending: deque = deque()

    def advance(self, robot, t, dt: float, cmd, brake: bool, T_true) -> float:
        """Send cmd (stamped t), step the plant over [t, t + dt] switching commands on time; min true tension."""
        plant = robot.plant
        self._pending.append((t + self.delay, cmd))
        t_cur, t_end = t, t + dt
        lo_T = float(np.min(T_true))
        while True:
            if self._pending and self._pending[0][0] < t_end - 1e-12:
                t_sw = self._pending[0][0]
                if t_sw > t_cur + 1e-12:
                    robot.step(t_sw - t_cur, self.torque, self.velocity_reference, brake=brake)
                    lo_T = min(lo_T, float(np.min(plant.tensions)))
                    t_cur = t_sw
                c = self._pending.popleft()[1]
                self.torque = c.torque
                self.velocity_reference = c.velocity_reference
            else:
                robot.step(t_end - t_cur, self.torque, self.velocity_reference, brake=brake)
                break
        return lo_T


class _Recording:
    """The per-step arrays of a run, filled as it goes, and the ClosedLoopResult they make."""

    VECTORS3 = ('P', 'V', 'X_d', 'X_c', 'X_cmd', 'F_hat', 'F_patient', 'correction', 'M_d', 'B_d', 'K_d')
    VECTORS4 = ('tensions', 'tensions_measured', 'torque', 'torque_command', 'theta_error', 's', 'eps')
    STATUS = ('X_d', 'X_c', 'X_cmd', 'F_hat', 'correction', 'M_d', 'B_d', 'K_d', 's', 'eps')

    def __init__(self, n: int, dt: float):
        self.rec = {k: np.zeros((n, 3)) for k in self.VECTORS3}
        self.rec.update({k: np.zeros((n, 4)) for k in self.VECTORS4})
        self.tmin = np.zeros(n)
        self.S_used = np.zeros(n)
        self.S_idx = np.full(n, np.nan)
        self.modes = np.empty(n, dtype=object)
        self.t_ref = np.zeros(n)
        self.feasible = np.zeros(n, dtype=bool)
        self.t = np.arange(n) * dt

    def safety_index(self, k: int, value: float) -> None:
        """The evaluator's output at step k; a step without a new value keeps the previous one."""
        self.S_idx[k] = value
        if k > 0 and np.isnan(self.S_idx[k]):
            self.S_idx[k] = self.S_idx[k - 1]

    def record(self, k: int, st, T_true, reading, robot, cmd, status, lowest_tension: float) -> None:
        """State at t_k, the controller's status computed at t_k, and what the plant did over the period."""
        rec = self.rec
        self.tmin[k] = min(lowest_tension, float(np.min(robot.plant.tensions)))
        rec['P'][k] = st.P
        rec['V'][k] = st.V
        rec['tensions'][k] = T_true
        rec['tensions_measured'][k] = reading.tensions
        rec['torque'][k] = robot.plant.applied_torque
        rec['torque_command'][k] = cmd.torque
        rec['F_patient'][k] = robot.last_force
        if status is not None:
            for name in self.STATUS:
                rec[name][k] = getattr(status, name)
            self.S_used[k] = status.S
            self.modes[k] = status.mode
            self.t_ref[k] = status.t_ref
            self.feasible[k] = status.feasible
        rec['theta_error'][k] = cmd.angle_reference - st.theta

    def result(self, traj, info: dict) -> ClosedLoopResult:
        n = len(self.t)
        phases = np.asarray(traj.phase(self.t_ref)) if n else np.empty(0, dtype=str)
        return ClosedLoopResult(t=self.t, t_ref=self.t_ref, phase=phases.astype(str), mode=self.modes.astype(str),
                                S=self.S_used, S_index=self.S_idx, tensions_min=self.tmin, feasible=self.feasible,
                                info=info, **self.rec)


# ---------------------------------------------------------------------------- CLI
def _format_stats(stats: dict) -> str:
    lines = ['| phase | n | RMSE mm | mean mm | max mm | X rmse/mean/max | Y rmse/mean/max | Z rmse/mean/max |',
             '| --- | --- | --- | --- | --- | --- | --- | --- |']
    for name, s in stats.items():
        if s.n == 0:
            continue
        ax = [f'{s.axis_rmse[i] * 1e3:.3f}/{s.axis_mean[i] * 1e3:.3f}/{s.axis_max[i] * 1e3:.3f}' for i in range(3)]
        lines.append(f'| {name} | {s.n} | {s.rmse * 1e3:.3f} | {s.mean * 1e3:.3f} | {s.max * 1e3:.3f} | '
                     + ' | '.join(ax) + ' |')
    return '\n'.join(lines)


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog='python -m cdlr_experiments.closed_loop',
                                 description='In-process closed-loop FSMVA simulation (no ROS).')
    ap.add_argument('--experiment', default='e1', help='e1 | e2 (trajectory name)')
    ap.add_argument('--admittance', default='none', choices=('none', 'small', 'medium', 'large', 'variable'))
    ap.add_argument('--preset', default='paper', choices=('paper', 'recommended'))
    ap.add_argument('--rate', type=float, default=1000.0, help='control rate (Hz)')
    ap.add_argument('--delay', type=float, default=0.0, help='sensor-to-actuator delay (s)')
    ap.add_argument('--duration', type=float, default=None, help='seconds (default: the whole trajectory)')
    ap.add_argument('--seed', type=int, default=0)
    ap.add_argument('--force', type=float, nargs=3, default=None, metavar=('FX', 'FY', 'FZ'),
                    help='constant patient force (N); default (0, 0, -10) for e1, none otherwise')
    ap.add_argument('--no-split', action='store_true', help='whole law in the controller (no servo velocity loop)')
    ap.add_argument('--phi', type=float, default=None, help='boundary layer (rad/s); 0 = sgn')
    ap.add_argument('--no-fuzzy', action='store_true', help='fixed switching gain instead of the fuzzy one')
    ap.add_argument('--no-force-feedforward', action='store_true')
    ap.add_argument('--tracker-correction', action='store_true', help='optical outer position correction')
    ap.add_argument('--drum-radius-error', type=float, default=0.0,
                    help='relative error of the plant drum radius vs the controller model (e.g. 0.0225)')
    ap.add_argument('--mass-error', type=float, default=0.0, help='relative error of the plant mass')
    ap.add_argument('--s-index', default='safety',
                    help="'safety' (cdlr_safety SafetyEvaluator), 'none' (stale -> S=0) or a constant")
    ap.add_argument('--set', action='append', default=[], metavar='NAME=VALUE',
                    help='extra controller parameter (JSON value), e.g. smc.xi_u=50')
    ap.add_argument('--json', action='store_true', help='print the statistics as JSON')
    return ap


def _plant_config(cfg, args):
    """The plant's config: the controller's, with the requested drum-radius and mass errors."""
    changes = {}
    if args.drum_radius_error:
        changes['drum_radius'] = cfg.drum_radius * (1.0 + args.drum_radius_error)
    if args.mass_error:
        changes['mass'] = cfg.mass * (1.0 + args.mass_error)
    return cfg.with_changes(**changes) if changes else cfg


def _controller_params(args) -> dict[str, Any]:
    params: dict[str, Any] = {'admittance.mode': args.admittance, 'admittance_preset': args.preset}
    if args.no_split:
        params['smc.servo_split'] = False
    if args.phi is not None:
        params['smc.phi'] = args.phi
    if args.no_fuzzy:
        params['smc.fuzzy'] = False
    if args.no_force_feedforward:
        params['force_feedforward'] = False
    if args.tracker_correction:
        params['tracker_correction'] = True
    for item in args.set:
        name, _, value = item.partition('=')
        try:
            params[name] = json.loads(value)
        except json.JSONDecodeError:
            params[name] = value
    return params


def _s_index_source(args, cfg):
    """--s-index: the SafetyEvaluator, None (stale: S = 0) or a constant."""
    if args.s_index == 'safety':
        try:
            from cdlr_safety.index import SafetyEvaluator
            return SafetyEvaluator(cfg)
        except Exception as exc:          # pragma: no cover - safety package missing
            print(f'warning: no SafetyEvaluator ({exc}); S_index stale (S = 0)', file=sys.stderr)
            return None
    if args.s_index != 'none':
        return float(args.s_index)
    return None


def _summary(args, res: ClosedLoopResult, stats: dict, inner: dict) -> dict:
    """What --json prints: the set-up, the error tables, tensions, torque, mode switches, S_index, timing."""
    return {
        'config': {'experiment': args.experiment, 'admittance': args.admittance, 'preset': args.preset,
                   'rate': args.rate, 'delay': args.delay, 'servo_split': not args.no_split},
        'vs_X_d': {k: v.as_mm() for k, v in stats.items()},
        'vs_X_c': {k: v.as_mm() for k, v in inner.items()},
        'min_tension_N': res.min_tension, 'max_abs_torque_Nm': float(np.max(np.abs(res.torque))),
        'chattering_Nm': res.chattering(), 'mode_switch_times_s': res.mode_switches,
        'S_index_range': [float(np.nanmin(res.S_index)), float(np.nanmax(res.S_index))]
        if np.any(np.isfinite(res.S_index)) else None,
        'controller_ms_per_step': res.info['controller_time_per_step'] * 1e3, 'wall_s': res.info['wall_time'],
    }


def _print_summary(summary: dict, stats: dict, inner: dict) -> None:
    c = summary['config']
    print(f"{c['experiment']} admittance={c['admittance']} ({c['preset']}) rate={c['rate']:g} Hz "
          f"delay={c['delay'] * 1e3:g} ms servo_split={c['servo_split']}")
    print('error of the true position vs X_d (desired):')
    print(_format_stats(stats))
    print('inner-loop error of the true position vs X_c (commanded):')
    print(_format_stats(inner))
    print(f"min tension {summary['min_tension_N']:.2f} N, max |torque| {summary['max_abs_torque_Nm']:.2f} N m, "
          f"torque step RMS {summary['chattering_Nm']:.4f} N m")
    print(f"mode switches at {['%.3f' % v for v in summary['mode_switch_times_s']]} s")
    if summary['S_index_range'] is not None:
        print(f"S_index in [{summary['S_index_range'][0]:.4f}, {summary['S_index_range'][1]:.4f}]")
    print(f"controller {summary['controller_ms_per_step']:.3f} ms/step, wall {summary['wall_s']:.1f} s")


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    cfg = default_config()
    plant_cfg = _plant_config(cfg, args)
    params = _controller_params(args)
    s_index = _s_index_source(args, cfg)
    patient = tuple(args.force) if args.force is not None else None
    try:
        res = run_closed_loop(args.experiment, params, rate=args.rate, delay=args.delay, duration=args.duration,
                              config=cfg, plant_config=plant_cfg, patient=patient, seed=args.seed, s_index=s_index)
    except ValueError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    stats = res.stats('X_d')
    inner = res.stats('X_c')
    summary = _summary(args, res, stats, inner)
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        _print_summary(summary, stats, inner)
    return 0


if __name__ == '__main__':
    sys.exit(main())
