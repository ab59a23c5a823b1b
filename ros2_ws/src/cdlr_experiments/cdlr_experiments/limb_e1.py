"""limb_e1: experiment E1 on the prosthetic limb, started from hanging (issue 18, part 5).

The paper's set-up: the 10 kg prosthetic limb, knee locked, hanging from its hip in the
ankle cuff (cdlr_sim.leg, preset realistic: every hardware effect). Each run:

1. the controller's start (limb_start, cdlr_control.pretension_start): the drives in torque
   mode wind every cable from its hanging tension (about 5.3 N) to the limb plan at the
   start pose (cdlr_model.limb_statics, floor limb_floor = 25 N), the reference held, until
   every measured tension has stayed above floor - margin for the dwell; its own checks
   end the commands on a timeout, an over-tension, a cable that slackens after it was up;
2. E1 (the controller with limb_length 0.82008: the 2-D null space, the pretension along
   the limb), from the moment the start is ready, with the drives' velocity loop.

The supervisor's index rule is applied to the measured tensions from the end of the start
(SafetyEvaluator, S_index < S* = e-stop: the run ends there), as its arming does
(start_pretension). Reported per run: the start's outcome and
time, the least true and measured tension and S_index of the start and of E1, the limb's
compression range (the leg's push on the cuff along the limb, from cdlr_sim.leg; the
controller's planned value beside it), the tracking error vs X_d, and the e-stop. `--drive-counts N` gives the
drive's velocity loop an N-count encoder (hardware drive.encoder_counts_per_rev; the
controller still reads robot.yaml's 2000): the what-if of docs/fidelity.md. `--graph` runs
the same through the node graph (preset realistic: the controller's start, the supervisor
armed once pretensioned) and reports the supervisor's summary.

    python -m cdlr_experiments.limb_e1 [--seeds 1 2 3] [--admittance none ...] [--drive-counts N]
                                       [--duration S] [--no-start] [--graph] [--set NAME=VALUE]
                                       [--robot-config FILE] [--json]
"""
from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

PROG = 'limb_e1'
LIMB_LENGTH = 0.82008            # m, thigh 0.42327 + calf 0.39681 (spec experiments.md)
HIP = (0.25, 0.84, 1.2)          # E1's hip
ADMITTANCES = ('none', 'small', 'medium', 'large', 'variable')
S_STAR = 0.01                    # the supervisor's threshold (cdlr_safety)
E1_DURATION = 14.6               # s, one E1 cycle
GRAPH_START_ALLOWANCE = 1.5      # s the graph's session runs longer than E1: the start (1.2-1.3 s in-process)
# the paper's hardware (spec experiments.md, Fig. 7-9): RMSE, mean error (mm)
PAPER = {'none': (3.87, 3.36), 'small': (12.85, 7.81), 'medium': (8.47, 5.26), 'large': (4.29, 2.88),
         'variable': (5.54, 2.65)}


def _robot(hardware_seed: int, drive_counts: int, ctrl, cfg, seed: int = 1):
    from cdlr_sim.fidelity import load_hardware
    from cdlr_sim.leg import LegPatient
    from cdlr_sim.robot import SimulatedRobot
    hw = load_hardware('realistic', {'drive': {'encoder_counts_per_rev': int(drive_counts)}})
    return SimulatedRobot(cfg, ctrl.trajectory.initial_position, hardware=hw, hardware_seed=hardware_seed, seed=seed,
                          sensors=cfg.sensors, servo_velocity_gain=ctrl.servo_velocity_gain,
                          patient=LegPatient({'variant': 'prosthetic'}), encoder_bandwidth_hz=50.0,
                          velocity_mode='observer')


class _Watch:
    """The least true / measured tension and S_index seen, and the first S_index below S*."""

    def __init__(self):
        self.T_true, self.T_meas, self.S, self.below = math.inf, math.inf, math.inf, None
        self.last = None          # the latest S_index (what the supervisor publishes)

    def see(self, t, robot, T_meas, evaluator) -> float:
        st = robot.plant.state
        S = float(evaluator.evaluate(st.P, T_meas, float(np.linalg.norm(st.V))).index)
        self.T_true = min(self.T_true, float(np.min(robot.plant.tensions)))
        self.T_meas = min(self.T_meas, float(np.min(T_meas)))
        self.S = min(self.S, S)
        self.last = S
        if S < S_STAR and self.below is None:
            self.below = float(t)
        return S

    def out(self, prefix: str) -> dict:
        return {f'{prefix}_T_true_min': self.T_true, f'{prefix}_T_meas_min': self.T_meas,
                f'{prefix}_S_min': self.S, f'{prefix}_S_below_at': self.below}


def run_limb_e1(admittance: str = 'none', hardware_seed: int = 1, drive_counts: int = 0,
                duration: float | None = None, start: bool = True, rate: float = 1000.0,
                controller_params: dict | None = None, robot_config: str | None = None, sample_hook=None) -> dict:
    """One run (see the module docstring); a dict of its numbers. controller_params: on top of the limb's;
    robot_config: the controller's and the supervisor's robot file (e.g. robot_calibrated_hw1.yaml; None =
    the nominal one); the true robot is drawn from the nominal file and hardware_seed either way. start: the
    controller's own start (limb_start), as the node runs it; False = E1 from hanging. sample_hook: None, or
    called as sample_hook(t, robot, reading) on every sample, the start's included (e.g. to run the
    supervisor's rules on the sensor readings, cdlr_safety.supervision)."""
    from cdlr_control.controller import FsmvaController
    from cdlr_model.config import default_config, load_config
    from cdlr_safety.index import SafetyEvaluator
    nominal = default_config()
    cfg = nominal if robot_config is None else load_config(robot_config)
    ctrl = FsmvaController(cfg, {'trajectory': 'e1', 'admittance.mode': admittance, 'limb_length': LIMB_LENGTH,
                                 'limb_hip': HIP, 'control_rate': rate, 'limb_start': bool(start),
                                 **(controller_params or {})})
    robot, evaluator, dt = _robot(hardware_seed, drive_counts, ctrl, nominal), SafetyEvaluator(cfg), 1.0 / rate
    n = int(round((ctrl.trajectory.duration if duration is None else duration) * rate))
    start_watch, watch, err, comp, planned = _Watch(), _Watch(), [], [], []
    t, t1 = 0.0, None if ctrl.start_check is not None else 0.0      # t1: when E1 began (the start was ready)
    while len(err) < n:
        reading = robot.sample(t)
        if sample_hook is not None:
            sample_hook(t, robot, reading)
        T_meas = cfg.measured_tensions(reading.tensions)
        if t1 is None:            # the start: the supervisor judges it by its own checks, not S*
            start_watch.see(t, robot, T_meas, evaluator)
        elif watch.see(t - t1, robot, T_meas, evaluator) < S_STAR:
            break
        cmd, st = ctrl.step(t, reading.theta, reading.omega, reading.tensions, reading.optical,
                            None if t1 is None else watch.last, 0.0)
        if cmd is None:
            break                 # the start failed: no more commands (the driver brakes)
        if t1 is None and st.mode != 'pretension':
            t1 = t
        robot.step(dt, cmd.torque, cmd.velocity_reference)
        if t1 is not None:
            err.append(robot.plant.state.P - st.X_d)
            comp.append(limb_compression(robot.patient))
            planned.append(st.limb_compression)
        t += dt
    d = ctrl.start_decision
    out = {'admittance': admittance, 'hardware_seed': hardware_seed, 'drive_counts': drive_counts or 2000,
           'controller_params': dict(controller_params or {}), 'robot_config': robot_config or '',
           'start': 'none' if d is None else d.state, 'start_reason': '' if d is None else d.reason,
           'start_detail': '' if d is None else d.detail, 'start_time': t if t1 is None else t1,
           **start_watch.out('start')}
    if d is not None and d.failed:
        return {**out, 'estop': True, 'estop_reason': f'start: {d.reason}'}
    e = np.linalg.norm(np.array(err), axis=1) if err else np.array([math.nan])
    out.update(watch.out('e1'), estop=watch.below is not None,
               estop_reason='' if watch.below is None else f'S_index < S* at {watch.below:.3f} s of E1',
               e1_time=len(err) * dt, rmse_mm=1e3 * float(np.sqrt(np.mean(e * e))), mean_mm=1e3 * float(np.mean(e)),
               max_mm=1e3 * float(np.max(e)), **_range('compression', comp), **_range('planned_compression', planned))
    return out


def limb_compression(leg) -> float:
    """N: the leg's push on the cuff along the limb, away from the hip (the limb in compression > 0)."""
    hip, _, ankle = leg.positions()
    e = (ankle - hip) / np.linalg.norm(ankle - hip)
    return float(np.dot(leg.last_cuff_force, e))


def _range(name: str, values) -> dict:
    v = np.asarray(values, dtype=float)
    ok = v[np.isfinite(v)]
    return {f'{name}_min': float(ok.min()) if ok.size else math.nan,
            f'{name}_max': float(ok.max()) if ok.size else math.nan}


def run_graph(admittance: str, hardware_seed: int, drive_counts: int = 0, duration: float | None = None,
              log_dir: str | None = None, controller_params: dict | None = None,
              robot_config: str | None = None) -> dict:
    """E1 on the limb through the node graph (preset realistic: the controller's start from hanging, the
    supervisor armed once pretensioned; lockstep); the supervisor's summary. duration: E1's, after the start."""
    from cdlr_bag.domains import allocate_domain_id, release_domain_id
    from cdlr_bringup.session import resolve_executable
    from cdlr_bringup.testing import ros_env
    log_dir = log_dir or tempfile.mkdtemp(prefix='limb_e1_')
    name = f'{admittance}_s{hardware_seed}_c{drive_counts or 2000}'
    summary = os.path.join(log_dir, name + '.json')
    cmd = [resolve_executable('cdlr_bringup', 'graph'), 'e1_none.yaml', '--preset', 'realistic', '--quiet',
           '--summary-json', summary, '--set', f'cdlr_fsmva.admittance.mode={admittance}',
           '--set', f'cdlr_driver.hardware_seed={hardware_seed}',
           '--duration', f'{GRAPH_START_ALLOWANCE + (E1_DURATION if duration is None else duration):g}']
    if robot_config:
        cmd += ['--set', f'cdlr_fsmva.robot_config={robot_config}',
                '--set', f'cdlr_safety_supervisor.robot_config={robot_config}']
    for key, value in (controller_params or {}).items():
        cmd += ['--set', f'cdlr_fsmva.{key}={json.dumps(value)}']
    if drive_counts:
        cmd += ['--set', f'cdlr_driver.hardware_overrides={{drive: {{encoder_counts_per_rev: {int(drive_counts)}}}}}']
    dom, t0 = allocate_domain_id(), time.perf_counter()
    out = {'admittance': admittance, 'hardware_seed': hardware_seed, 'drive_counts': drive_counts or 2000,
           'harness': 'graph'}
    try:
        with open(os.path.join(log_dir, name + '.log'), 'w', encoding='utf-8') as f:
            subprocess.run(cmd, env=ros_env(dom), stdout=f, stderr=subprocess.STDOUT, timeout=1800)
        with open(summary, encoding='utf-8') as f:
            s = json.load(f)
        tr = s['tracking_vs_reference']
        out.update(status='ok', estop=bool(s.get('estop')), estop_reason=s.get('stop_reason') or '',
                   e1_S_min=s['s_index']['min'], rmse_mm=tr['rmse_mm'], mean_mm=tr['mean_mm'], max_mm=tr['max_mm'])
    except Exception as exc:          # noqa: BLE001 - a failed run is reported, the study goes on
        out.update(status='failed', reason=f'{type(exc).__name__}: {exc}')
    finally:
        release_domain_id(dom)
    out['wall_s'] = time.perf_counter() - t0
    return out


def format_table(rows: list[dict]) -> str:
    head = ('| admittance | seed | drive counts | start (s) | start S_index min | E1 T min true / measured (N) | '
            'E1 S_index min | compression (N) | RMSE / mean (mm) | paper RMSE / mean (mm) | e-stop |')
    lines = [head, '|' + ' --- |' * 11]
    for r in rows:
        paper = PAPER[r['admittance']]
        start = (f"{r['start']} {r['start_time']:.2f}" if r.get('start', 'none') != 'none' else '-')
        lines.append(
            f"| {r['admittance']} | {r['hardware_seed']} | {r['drive_counts']} | {start} | "
            f"{_f(r.get('start_S_min'), 4)} | {_f(r.get('e1_T_true_min'))} / {_f(r.get('e1_T_meas_min'))} | "
            f"{_f(r.get('e1_S_min'), 4)} | {_f(r.get('compression_min'))}-{_f(r.get('compression_max'))} | "
            f"{_f(r.get('rmse_mm'))} / {_f(r.get('mean_mm'))} | {paper[0]} / {paper[1]} | "
            f"{'yes: ' + r['estop_reason'] if r.get('estop') else 'no'} |")
    return '\n'.join(lines)


def _f(v, digits: int = 2) -> str:
    return '-' if v is None or (isinstance(v, float) and not math.isfinite(v)) else f'{v:.{digits}f}'


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog=f'python -m cdlr_experiments.{PROG}', description=__doc__.split('\n')[0])
    ap.add_argument('--seeds', type=int, nargs='+', default=[1, 2, 3], help='hardware seeds')
    ap.add_argument('--admittance', nargs='+', choices=ADMITTANCES, default=list(ADMITTANCES), metavar='MODE',
                    help=f"admittances to run: {', '.join(ADMITTANCES)} (default all)")
    ap.add_argument('--drive-counts', type=int, default=0,
                    help="counts/rev of the drive's velocity loop (0 = robot.yaml's 2000)")
    ap.add_argument('--duration', type=float, default=None, help='E1 seconds (default: the whole 14.6 s)')
    ap.add_argument('--no-start', action='store_true', help='no start procedure (limb_start false): E1 from hanging')
    ap.add_argument('--graph', action='store_true', help='through the node graph (preset realistic)')
    ap.add_argument('--robot-config', default=None,
                    help="the controller's and the supervisor's robot file (default: the nominal robot.yaml)")
    ap.add_argument('--set', action='append', default=[], metavar='NAME=VALUE',
                    help='a controller parameter on top of the limb ones (JSON value), e.g. force_feedforward=false')
    ap.add_argument('--json', action='store_true')
    a = ap.parse_args(argv)
    params = {}
    for item in a.set:
        name, sep, value = item.partition('=')
        if not sep:
            ap.error(f'--set {item!r}: expected NAME=VALUE')
        try:
            params[name] = json.loads(value)
        except json.JSONDecodeError:
            params[name] = value
    rows = []
    for seed in a.seeds:
        for adm in a.admittance:
            if a.graph:
                rows.append(run_graph(adm, seed, a.drive_counts, a.duration, controller_params=params,
                                      robot_config=a.robot_config))
            else:
                rows.append(run_limb_e1(adm, seed, a.drive_counts, a.duration, start=not a.no_start,
                                        controller_params=params, robot_config=a.robot_config))
            print(f'{PROG}: {adm} seed {seed}: e-stop {rows[-1].get("estop")}', file=sys.stderr, flush=True)
    print(json.dumps(rows, indent=1) if a.json else format_table(rows))
    return 0


if __name__ == '__main__':
    sys.exit(main())
