"""The CDLR frame for a cuff on a limb hinged at a hip (issue 18 part 5): the limb's load along
E1, the optimisation with it (objective limb_s_min by default, limb_floor for headroom only;
cdlr_design.frame), and the before / after numbers from the project's libraries.

The wrench is cdlr_sim.limb_load's (the prosthetic leg of cdlr_sim.leg: 10 kg, knee
locked, Dempster's split; the 1 kg cuff): at each E1 point the cables must supply the cuff's
weight and inertia plus tau / L along the swing, tau = I_hip theta'' + b theta' + m g r_com
sin(theta). The limb takes every force along itself. The before / after table recomputes,
on the validated configurations, the constrained distribution with cdlr_model.limb_statics
(the controller's limb plan: the least pretension keeping every cable at the floor) and
S_struc / S_index of those tensions with cdlr_safety.index.SafetyEvaluator, the design's own
workspace constants (what the supervisor, which is not told about the limb, computes from the
load cells) and, for S_struc, the default frame's (the optimiser's fixed yardstick).
"""
from __future__ import annotations

import numpy as np

from cdlr_model.config import RobotConfig

from .frame import LIMB_FLOOR, FrameSpace, LimbLoad, Task


def split_limb_length(length: float, l_thigh: float, l_calf: float) -> tuple[float, float]:
    """(thigh, calf) scaled to sum to `length` (m), their ratio kept."""
    length = float(length)
    if not (length > 0.0 and np.isfinite(length)):
        raise ValueError(f'limb length = {length!r}: expected a positive number (m)')
    k = length / (float(l_thigh) + float(l_calf))
    return float(l_thigh) * k, float(l_calf) * k


def limb_load(task: Task, config: RobotConfig, floor: float = LIMB_FLOOR) -> LimbLoad:
    """The prosthetic limb's load along an E1 task (its hip, thigh and calf), as LimbLoad."""
    from cdlr_sim.limb_load import e1_wrench, limb_model
    if task.name != 'e1' or task.velocities is None or task.accelerations is None:
        raise ValueError(f'task {task.name!r}: the limb load is E1\'s swing about the hip (use an E1 task)')
    p = task.params
    limb = limb_model({'hip': list(map(float, p['hip'])), 'thigh_length': float(p['l_thigh']),
                       'shank_length': float(p['l_calf'])})
    w = e1_wrench(limb, task.points, task.velocities, task.accelerations, config.gravity)
    params = {k: (v.tolist() if isinstance(v, np.ndarray) else float(v)) for k, v in limb.items()}
    params.update(thigh=float(p['l_thigh']), calf=float(p['l_calf']))
    return LimbLoad(hip=np.asarray(limb['hip'], float), length=float(limb['length']), wrench=w,
                    floor=float(floor), params=params)


def optimise_frame(space: FrameSpace, task: Task, limb: LimbLoad, objective: str = 'limb_s_min', **kw) -> dict:
    """frame_study.optimise_frame with the limb given to the evaluator (the same returned dict)."""
    from .frame_study import optimise_frame as optimise
    return optimise(space, task, objective, limb=limb, **kw)


def limb_summary(config: RobotConfig, task: Task, limb: LimbLoad, elastic_sign: str | None = None,
                 yardstick=None) -> dict:
    """The limb's numbers along the task for one configuration (libraries only); S_struc also with the
    constants `yardstick` (T^min_max, sigma^min_max) if given."""
    from cdlr_model.limb_statics import limb_tensions_at
    from cdlr_safety.index import SafetyEvaluator
    from cdlr_safety.workspace import workspace_constants

    from .frame_study import library_summary
    r = limb_tensions_at(config, task.points, limb.hip, limb.length, limb.wrench, limb.floor,
                         t_min=min(limb.floor, config.tension_min))
    c = workspace_constants(config, elastic_sign=elastic_sign)
    s = SafetyEvaluator(config, (c.t_min_max, c.sigma_min_max), elastic_sign=elastic_sign).evaluate(
        task.points, r.tensions, task.speeds)
    s_fixed = s if yardstick is None else SafetyEvaluator(config, yardstick, elastic_sign=elastic_sign).evaluate(
        task.points, r.tensions, task.speeds)
    ks = int(np.argmin(s.s_struc))
    t = r.max_min_tension
    k = int(np.argmin(np.where(np.isfinite(t), t, -np.inf)))
    return {
        'highest_floor_min': float(np.min(np.where(np.isfinite(t), t, -np.inf))),
        'highest_floor_mean': float(np.mean(t)),
        'highest_floor_min_at': task.points[k].tolist(),
        'highest_floor_min_at_t': None if task.times is None else float(task.times[k]),
        'floor_met_share': float(np.mean(r.floor_met)), 'feasible_share': float(np.mean(r.feasible)),
        'tension_min': float(np.nanmin(r.tensions)), 'tension_max': float(np.nanmax(r.tensions)),
        'compression_min': float(np.nanmin(r.compression)), 'compression_max': float(np.nanmax(r.compression)),
        's_struc_min': float(np.min(s.s_struc)), 's_struc_mean': float(np.mean(s.s_struc)),
        's_struc_min_at_t': None if task.times is None else float(task.times[ks]),
        's_struc_min_cable': int(s.weakest_cable[ks]) + 1,
        's_index_min': float(np.min(s.index)),
        's_struc_min_yardstick': float(np.min(s_fixed.s_struc)),
        't_min_max': float(c.t_min_max), 'sigma_min_max': float(c.sigma_min_max),
        'point_mass_s_struc_min': library_summary(config, task, elastic_sign, (c.t_min_max, c.sigma_min_max))[
            's_struc_min'],
        'reasons': {str(x): int(n) for x, n in zip(*np.unique(r.reason, return_counts=True)) if x},
    }


def before_after(space: FrameSpace, task: Task, limb: LimbLoad, best, elastic_sign=None) -> dict:
    from cdlr_safety.workspace import workspace_constants
    c0 = workspace_constants(space.base, elastic_sign=elastic_sign)
    fixed = (c0.t_min_max, c0.sigma_min_max)
    return {'before': limb_summary(space.base, task, limb, elastic_sign, fixed),
            'after': limb_summary(space.config(best), task, limb, elastic_sign, fixed)}


TABLE_ROWS = (
    ('highest floor t* along the task, worst / mean (N)', 'highest_floor_min', 'highest_floor_mean', '{:.1f}'),
    ('share of the task with every cable at the floor (T <= T_max)', 'floor_met_share', None, '{:.1%}'),
    ('feasible share (T_min <= T <= T_max)', 'feasible_share', None, '{:.1%}'),
    ("the limb plan's tensions min .. max (N)", 'tension_min', 'tension_max', '{:.1f}'),
    ("the limb's compression min .. max (N)", 'compression_min', 'compression_max', '{:.1f}'),
    ('S_struc min / mean of the limb plan (own constants)', 's_struc_min', 's_struc_mean', '{:.4f}'),
    ('S_index min of the limb plan (task speed, own constants)', 's_index_min', None, '{:.4f}'),
    ("S_struc min of the limb plan (default frame's constants: the optimiser's yardstick)",
     's_struc_min_yardstick', None, '{:.4f}'),
    ('S_struc min, point mass under the analysis force (own constants)', 'point_mass_s_struc_min', None, '{:.4f}'),
)


def table_markdown(ba: dict, floor: float = LIMB_FLOOR) -> str:
    def cell(d, a, b, fmt):
        if b is None:
            return fmt.format(d[a])
        return fmt.format(d[a]) + (' .. ' if a.endswith('_min') and 'floor' not in a and 's_' not in a
                                   else ' / ') + fmt.format(d[b])
    lines = [f'| the cuff on the limb (floor {floor:g} N) | default frame | optimised frame |', '| --- | --- | --- |']
    for label, a, b, fmt in TABLE_ROWS:
        lines.append(f"| {label} | {cell(ba['before'], a, b, fmt)} | {cell(ba['after'], a, b, fmt)} |")
    return '\n'.join(lines) + '\n'
