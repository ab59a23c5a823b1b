"""patient_study: the FSMVA comparison (no / small / medium / large / variable admittance) with patient models.

E1 on the realistic robot (hardware_seed 1) with the multibody leg in the cuff
(cdlr_sim.leg): the paper's prosthetic limb (knee locked), and a human leg (free knee,
70 kg) that is passive, spastic (stretch reflex) or active (voluntary torque toward an
intended hip angle leading E1 by 0.2 s, or lagging it by 0.2 s). The controller keeps
the nominal robot.yaml (10 kg point mass) and tares its force estimate over the first
0.2 s (force_tare_time: standard practice; without it the hip-carried limb reads as an
88 N push). Per run:

* tracking: true P - X_d (RMSE, mean in the active 0-7.3 s and passive phase), mm;
* interaction force: the true cuff force on the robot (RMS, peak), N, and the estimate F_hat (RMS);
* the training-mode switches of the controller against the patient's actual intent:
  the times the true cuff force changes sign against the motion (F . X_d' > 0: assisting,
  < 0: resisting; with the controller's own 1 N / 2 mm/s dead band), and for the active
  patient the sign changes of its voluntary torque times the hip speed of E1;
* S_index range (cdlr_safety.SafetyEvaluator on the measured tensions, 200 Hz) and stops
  (S_index < S*, a slack cable < 1 N).

In-process (cdlr_experiments.closed_loop), on a local pool or a Dask cluster (--scheduler).

    patient_study [--out results/patients] [--duration 14.6] [--patients ...] [--admittances ...]
                  [--coping] [--workers N] [--scheduler ADDRESS]
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time

import numpy as np

PROG = 'patient_study'
PATIENTS = {
    'prosthetic': {'variant': 'prosthetic'},
    'passive': {'variant': 'human', 'behaviour': 'passive'},
    'spastic': {'variant': 'human', 'behaviour': 'spastic'},
    'active_lead': {'variant': 'human', 'behaviour': 'active', 'intent_lead': 0.2, 'seed': 1},
    'active_lag': {'variant': 'human', 'behaviour': 'active', 'intent_lead': -0.2, 'seed': 1},
}
ADMITTANCES = ('none', 'small', 'medium', 'large', 'variable')
COPING = {'tracker_correction': True, 'friction_compensation': 0.25, 'pulley_kinematics': True}
DEFAULT_OUT = os.path.join('results', 'patients')


def _sign_changes(t, x, band):
    """Times where x changes sign, ignoring |x| < band (a hysteresis of the dead band)."""
    out, state = [], 0
    for ti, xi in zip(t, x):
        s = 1 if xi > band else (-1 if xi < -band else 0)
        if s and state and s != state:
            out.append(float(ti))
        if s:
            state = s
    return out


def controller_params(admittance: str, coping: bool = False) -> dict:
    """The controller parameters of a run: the admittance, the 0.2 s force tare, the coping measures if asked."""
    return {'admittance.mode': admittance, 'force_tare_time': 0.2, **(COPING if coping else {})}


def make_patient(name: str):
    """A fresh cdlr_sim.leg.LegPatient of PATIENTS[name], recording its voluntary torque (history)."""
    from cdlr_sim.leg import LegPatient
    leg = LegPatient(PATIENTS[name])
    leg.history = []
    return leg


def run_metrics(res, estop_threshold: float, leg=None) -> dict:
    """The per-run metrics of a ClosedLoopResult (tracking, force, switches, S_index, stops); see the docstring.

    leg: the LegPatient of the run (its voluntary-intent switches when active), or None (another patient model).
    """
    st = res.stats('X_d')
    F = res.F_patient
    Fn = np.linalg.norm(F, axis=1)
    Vd = np.gradient(res.X_d, res.t, axis=0)
    power = np.einsum('ij,ij->i', F, Vd)
    speed = np.linalg.norm(Vd, axis=1)
    proj = np.where(speed > 0.002, power / np.maximum(speed, 1e-9), 0.0)      # force along the motion
    intent = _sign_changes(res.t, proj, 1.0)
    out = dict(
        rmse_mm=st['all'].rmse * 1e3, mean_mm=st['all'].mean * 1e3, max_mm=st['all'].max * 1e3,
        active_mean_mm=st['active'].mean * 1e3 if 'active' in st else math.nan,
        passive_mean_mm=st['passive'].mean * 1e3 if 'passive' in st and st['passive'].n else math.nan,
        force_rms_N=float(np.sqrt(np.mean(Fn ** 2))), force_peak_N=float(np.max(Fn)),
        F_hat_rms_N=float(np.sqrt(np.mean(np.sum(res.F_hat ** 2, axis=1)))),
        mode_switches_s=[round(v, 3) for v in res.mode_switches],
        force_intent_switches_s=[round(v, 3) for v in intent[:8]],
        s_index_min=float(np.nanmin(res.S_index)), s_index_max=float(np.nanmax(res.S_index)),
        min_tension_N=float(np.min(res.tensions_min)))
    if leg is not None and leg.p['behaviour'] == 'active' and leg.history:
        h = np.array(leg.history)
        from cdlr_model.trajectories import make_trajectory
        tr = make_trajectory('e1')
        vz = np.array([tr.sample(t)[1][1] for t in h[:, 0]])     # the ankle's forward speed ~ hip speed
        out['voluntary_intent_switches_s'] = [round(v, 3) for v in _sign_changes(h[:, 0], h[:, 1] * vz, 0.01)[:8]]
    stops = []
    if out['s_index_min'] < estop_threshold:
        stops.append(f"S_index {out['s_index_min']:.4f} < S*")
    if out['min_tension_N'] < 1.0:
        stops.append(f"slack cable ({out['min_tension_N']:.1f} N)")
    out['stops'] = '; '.join(stops) or 'no'
    return out


def run_one(spec: dict) -> dict:
    out = {'patient': spec['patient'], 'admittance': spec['admittance'], 'status': 'ok', 'reason': ''}
    t0 = time.perf_counter()
    try:
        from cdlr_experiments.closed_loop import run_closed_loop
        from cdlr_model.config import default_config
        from cdlr_safety.index import SafetyEvaluator
        cfg = default_config()
        leg = make_patient(spec['patient'])
        res = run_closed_loop('e1', controller_params(spec['admittance'], spec['coping']), duration=spec['duration'],
                              config=cfg, hardware='realistic', hardware_seed=1, seed=1, patient=leg,
                              s_index=SafetyEvaluator(cfg))
        out.update(run_metrics(res, cfg.estop_threshold, leg))
    except Exception as exc:          # noqa: BLE001
        out.update(status='failed', reason=f'{type(exc).__name__}: {exc}')
    out['wall_s'] = time.perf_counter() - t0
    return out


def markdown(results, meta) -> str:
    L = [f"# FSMVA with patient models: E1 on the realistic robot ({meta['duration']:g} s"
         f"{', coping measures on' if meta['coping'] else ''})", '',
         'Tracking = true P - X_d; force = the true cuff force on the robot; switches: the controller\'s '
         'training-mode switches vs the sign changes of the true force along the motion (the intent '
         'the detector should follow) and, for the active patient, of its voluntary torque x hip speed.', '',
         '| patient | admittance | RMSE (mm) | mean active / passive (mm) | force RMS / peak (N) | F_hat RMS (N) | '
         'mode switches (s) | force-intent switches (s) | voluntary-intent switches (s) | S_index min / max | '
         'stops |', '|' + ' --- |' * 11]
    for r in results:
        if r['status'] != 'ok':
            L.append(f"| {r['patient']} | {r['admittance']} | FAILED: {r['reason']} |" + ' |' * 8)
            continue
        f3 = lambda v: ', '.join(f'{x:.2f}' for x in v) if v else '-'   # noqa: E731
        L.append(f"| {r['patient']} | {r['admittance']} | {r['rmse_mm']:.2f} | {r['active_mean_mm']:.2f} / "
                 f"{r['passive_mean_mm']:.2f} | {r['force_rms_N']:.1f} / {r['force_peak_N']:.1f} | "
                 f"{r['F_hat_rms_N']:.1f} | {f3(r['mode_switches_s'])} | {f3(r['force_intent_switches_s'])} | "
                 f"{f3(r.get('voluntary_intent_switches_s', []))} | {r['s_index_min']:.4f} / {r['s_index_max']:.4f} | "
                 f"{r['stops']} |")
    return '\n'.join(L) + '\n'


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog=PROG, description=__doc__.split('\n\n')[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument('--out', default=DEFAULT_OUT)
    ap.add_argument('--duration', type=float, default=14.6)
    ap.add_argument('--patients', default=','.join(PATIENTS))
    ap.add_argument('--admittances', default=','.join(ADMITTANCES))
    ap.add_argument('--coping', action='store_true', help='tracker correction, friction compensation, pulley IK')
    ap.add_argument('--workers', type=int, default=None)
    ap.add_argument('--scheduler', default=None, help='Dask scheduler address')
    args = ap.parse_args(argv)
    patients = [p for p in args.patients.split(',') if p]
    adms = [a for a in args.admittances.split(',') if a]
    if any(p not in PATIENTS for p in patients) or any(a not in ADMITTANCES for a in adms):
        ap.error(f'patients from {list(PATIENTS)}, admittances from {list(ADMITTANCES)}')
    specs = [{'patient': p, 'admittance': a, 'duration': args.duration, 'coping': args.coping}
             for p in patients for a in adms]
    from .parallel import map_tasks
    print(f'{PROG}: {len(specs)} runs of E1 ({args.duration:g} s) on the realistic robot', flush=True)
    t0 = time.perf_counter()
    results = map_tasks(run_one, specs, workers=args.workers, scheduler=args.scheduler)
    meta = {'duration': args.duration, 'coping': args.coping, 'elapsed_s': time.perf_counter() - t0}
    os.makedirs(args.out, exist_ok=True)
    text = markdown(results, meta)
    with open(os.path.join(args.out, 'patient_study.md'), 'w', encoding='utf-8') as f:
        f.write(text)
    with open(os.path.join(args.out, 'patient_study.json'), 'w', encoding='utf-8') as f:
        json.dump({'meta': meta, 'runs': results}, f, indent=1, default=str)
    print(text)
    return 1 if any(r['status'] != 'ok' for r in results) else 0


if __name__ == '__main__':
    sys.exit(main())
