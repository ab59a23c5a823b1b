"""limb_margins: the tension margins of E1 on the prosthetic limb (issue 18, "prove it with numbers").

Along E1 (cdlr_model.trajectories 'e1': the ankle on the sphere of the limb around the hip),
the cables must hold the cuff (1 kg) and supply the force that swings the limb: the
prosthetic leg of cdlr_sim.leg (10 kg, knee locked, Dempster's split) needs the hip torque
tau = I_hip theta'' + b theta' + m g r_com sin(theta), i.e. tau / L at the ankle along the
swing (cdlr_sim.limb_load: limb_model, e1_wrench). The limb takes every force along itself. For
each pretension floor this prints:

* the constrained distribution (cdlr_model.limb_statics): min / max tension, the highest floor
  the path allows (max-min tension), the limb's compression (the hip's reaction);
* what the supervisor would see: the load cells of the realistic hardware (cdlr_sim.fidelity:
  gain, offset, drift per seed; Gaussian noise; the pulley efficiency, the cells on the drum
  side) applied to those tensions, and S_index (cdlr_safety) along the path: its minimum over
  the seeds against S*, and the lowest measured tension;
* for comparison, today's point-mass distribution (cdlr_model.statics) of the same wrench.

    python -m cdlr_experiments.limb_margins [--floors 10 15 20] [--seeds 20] [--rate 200] [--json]
"""
from __future__ import annotations

import argparse
import json
import math
import sys

import numpy as np

# the limb's load, re-exported (moved to cdlr_sim.limb_load, where cdlr_design uses it too)
from cdlr_sim.limb_load import e1_wrench, limb_model  # noqa: F401

PROG = 'limb_margins'
HIP = (0.25, 0.84, 1.2)          # E1's hip (docs/experiments.md), the leg's default


def e1_path(rate: float = 200.0):
    """(t, X, V, A) of E1 sampled at `rate`."""
    from cdlr_model.trajectories import make_trajectory
    tr = make_trajectory('e1')
    t = np.arange(0.0, tr.duration + 1e-9, 1.0 / rate)
    X, V, A = (np.array(v) for v in zip(*(tr.sample(ti) for ti in t)))
    return t, X, V, A


def measured_tensions(true_robot, cfg, t, X, V, T, noise_seed: int, efficiency: float) -> np.ndarray:
    """The load cells' readings of tensions T along the path (the sensor model of cdlr_sim.sensors.LoadCell)."""
    from cdlr_model.kinematics import unit_vectors
    u, _ = unit_vectors(cfg.pulleys, X)
    dL = -np.einsum('nij,nj->ni', u, V)
    drum_side = T * np.where(dL < 0, 1.0 / efficiency, efficiency)       # hauling in: the drum pulls through the sheave
    rng = np.random.default_rng(noise_seed)
    noise = rng.standard_normal(T.shape) * cfg.sensors.tension_noise_std
    return (true_robot.load_cell_gain * drum_side + true_robot.load_cell_offset
            + true_robot.load_cell_drift * t[:, None] + noise)


def floor_margins(cfg, limb, t, X, V, w, floor: float, evaluator, robots, efficiency) -> dict:
    """The numbers of one floor: the distribution's margins and the supervisor's view over the seeds."""
    from cdlr_model.limb_statics import limb_tensions_at
    r = limb_tensions_at(cfg, X, limb['hip'], limb['length'], w, floor, t_min=min(floor, cfg.tension_min))
    speed = np.linalg.norm(V, axis=1)
    s_true = evaluator.evaluate(X, r.tensions, speed).index
    s_min, t_meas_min, below = [], [], 0
    for k, tr in enumerate(robots):
        Tm = measured_tensions(tr, cfg, t, X, V, r.tensions, 1000 + k, efficiency)
        s = evaluator.evaluate(X, Tm, speed).index
        s_min.append(float(np.min(s)))
        t_meas_min.append(float(np.min(Tm)))
        below += int(np.any(s < cfg.estop_threshold))
    reasons = {str(k): int(v) for k, v in zip(*np.unique(r.reason, return_counts=True))}
    return {'floor': floor, 'floor_met_share': float(np.mean(r.floor_met)), 'reasons': reasons,
            'tension_min': float(np.min(r.tensions)), 'tension_max': float(np.max(r.tensions)),
            'max_min_tension_min': float(np.min(r.max_min_tension)),
            'compression_min': float(np.min(r.compression)), 'compression_max': float(np.max(r.compression)),
            'along_limb_max': float(np.max(r.along_limb)),
            's_index_true_min': float(np.min(s_true)),
            's_index_measured_min': float(np.min(s_min)), 's_index_measured_median_of_min': float(np.median(s_min)),
            'seeds_below_s_star': below, 'seeds': len(robots),
            'measured_tension_min': float(np.min(t_meas_min))}


def analyse(floors=(10.0, 15.0, 20.0), seeds: int = 20, rate: float = 200.0, patient_force=None) -> dict:
    """Every floor's margins along E1, the point-mass distribution beside them."""
    from cdlr_model.config import default_config
    from cdlr_model.statics import distribute_tensions
    from cdlr_safety.index import SafetyEvaluator
    from cdlr_sim.fidelity import draw_true_robot, load_hardware
    cfg = default_config()
    limb = limb_model()
    t, X, V, A = e1_path(rate)
    w = e1_wrench(limb, X, V, A, cfg.gravity, patient_force)
    hw = load_hardware('realistic')
    robots = [draw_true_robot(cfg, hw, seed=k, mass=limb['cuff_mass']) for k in range(seeds)]
    efficiency = float(hw['friction']['pulley_efficiency']) ** int(hw['friction']['sheaves'])
    ev = SafetyEvaluator(cfg)
    free = distribute_tensions(cfg, X, -w)
    rows = [floor_margins(cfg, limb, t, X, V, w, float(f), ev, robots, efficiency) for f in floors]
    sensors = hw['sensors']
    return {'limb': {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in limb.items()},
            'perpendicular_force_max': float(np.max(np.linalg.norm(
                w - np.sum(w * (limb['hip'] - X), axis=1)[:, None] * (limb['hip'] - X)
                / np.sum((limb['hip'] - X) ** 2, axis=1)[:, None], axis=1))),
            'point_mass': {'feasible_share': float(np.mean(free.feasible)),
                           'tension_min': float(np.nanmin(free.tensions)),
                           'tension_max': float(np.nanmax(free.tensions))},
            'load_cells': {'offset': sensors['load_cell_offset'], 'gain_error': sensors['load_cell_gain_error'],
                           'drift_std': sensors['load_cell_drift'], 'noise_std': cfg.sensors.tension_noise_std,
                           'pulley_efficiency': efficiency},
            's_star': cfg.estop_threshold, 'floors': rows, 'rate': rate, 'duration': float(t[-1])}


def format_report(res: dict) -> str:
    lc, pm = res['load_cells'], res['point_mass']
    lines = [f"E1 on the prosthetic limb ({res['limb']['mass']:.1f} kg, COM {res['limb']['com']:.3f} m, "
             f"L {res['limb']['length']:.5f} m), {res['duration']:.1f} s at {res['rate']:g} Hz; the cables' "
             f"force perpendicular to the limb up to {res['perpendicular_force_max']:.1f} N",
             f"point-mass distribution of the same wrench: feasible on {100 * pm['feasible_share']:.0f} % of the "
             f"path, tensions {pm['tension_min']:.1f}..{pm['tension_max']:.1f} N",
             f"load cells: offset +-{lc['offset']:g} N, gain +-{100 * lc['gain_error']:g} %, drift "
             f"{lc['drift_std']:g} N/s (sigma), noise {lc['noise_std']:g} N RMS, sheave efficiency "
             f"{lc['pulley_efficiency']:g}; S* = {res['s_star']:g}",
             'floor N | T min..max N | highest floor N | compression N | S_index min true / measured (worst seed) '
             '| seeds below S* | measured T min N']
    for r in res['floors']:
        lines.append(f"{r['floor']:5.1f} | {r['tension_min']:5.1f}..{r['tension_max']:5.1f} | "
                     f"{r['max_min_tension_min']:6.1f} | {r['compression_min']:5.1f}..{r['compression_max']:5.1f} | "
                     f"{r['s_index_true_min']:.4f} / {r['s_index_measured_min']:.4f} | "
                     f"{r['seeds_below_s_star']}/{r['seeds']} | {r['measured_tension_min']:5.1f}")
    return '\n'.join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog=PROG, description=__doc__.split('\n')[0])
    ap.add_argument('--floors', type=float, nargs='+', default=[10.0, 15.0, 20.0], help='pretension floors (N)')
    ap.add_argument('--seeds', type=int, default=20, help='hardware seeds of the load-cell errors')
    ap.add_argument('--rate', type=float, default=200.0, help='samples per second along E1')
    ap.add_argument('--patient-force', type=float, nargs=3, default=None, metavar=('FX', 'FY', 'FZ'),
                    help='a constant force on the cuff besides the limb (N); default none')
    ap.add_argument('--json', action='store_true', help='print the numbers as JSON')
    args = ap.parse_args(argv)
    if args.seeds < 1 or not (args.rate > 0 and math.isfinite(args.rate)):
        ap.error('--seeds must be >= 1 and --rate > 0')
    res = analyse(args.floors, args.seeds, args.rate, args.patient_force)
    print(json.dumps(res, indent=1) if args.json else format_report(res))
    return 0


if __name__ == '__main__':
    sys.exit(main())
