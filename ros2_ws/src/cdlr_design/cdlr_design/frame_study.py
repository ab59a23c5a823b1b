"""The CDLR frame optimisation as a study: optimise, compare before / after with the
safety library, write the robot YAML the graph runs with, and plot.

Everything the before/after table reports is recomputed with the project's
libraries (cdlr_safety.index.SafetyEvaluator, cdlr_model.statics,
cdlr_model.kinematics) on the validated configuration that is written to the
YAML, with each design's own workspace constants at the library's default
resolution (what the supervisor computes when the graph runs with that file),
and also with the base configuration's constants (the optimiser's fixed
yardstick).
"""
from __future__ import annotations

import datetime
import math
import os
import time

import numpy as np
import yaml

from cdlr_model.config import RobotConfig

from . import optimize
from .frame import FrameEvaluator, FrameSpace, Task


def library_summary(config: RobotConfig, task: Task, elastic_sign: str | None = None, constants=None) -> dict:
    """S_struc / S_index / feasibility / tensions / condition number along the task (library)."""
    from cdlr_model.kinematics import jacobian
    from cdlr_safety.index import SafetyEvaluator
    from cdlr_safety.workspace import workspace_constants
    if constants is None:
        c = workspace_constants(config, elastic_sign=elastic_sign)
        constants = (c.t_min_max, c.sigma_min_max)
    ev = SafetyEvaluator(config, constants, elastic_sign=elastic_sign)
    r = ev.evaluate_pose(task.points, task.speeds)
    s = np.linalg.svd(jacobian(config.pulleys, task.points), compute_uv=False)
    k = s[:, 0] / s[:, 2]
    return {
        's_struc_min': float(np.min(r.s_struc)), 's_struc_mean': float(np.mean(r.s_struc)),
        's_index_min': float(np.min(r.index)), 's_index_mean': float(np.mean(r.index)),
        'feasible_share': float(np.mean(r.feasible)),
        'tension_min': float(np.nanmin(r.t_min_p)), 'tension_max': float(np.nanmax(r.t_max_p)),
        'cond_mean': float(np.mean(k)), 'cond_max': float(np.max(k)),
        't_min_max': float(constants[0]), 'sigma_min_max': float(constants[1]),
        'reasons': {str(x): int(n) for x, n in zip(*np.unique(r.reason, return_counts=True)) if x},
    }


def optimise_frame(space: FrameSpace, task: Task, objective: str = 's_min', *, optimizers=('pso', 'de'),
                   seed: int = 0, penalty: float | None = None, elastic_sign: str | None = None,
                   constants='fixed', pso_kwargs=None, de_kwargs=None, limb=None) -> dict:
    """Run the optimiser(s); returns results, the evaluator and the best design (the first optimizer's).
    limb: a frame.LimbLoad for the limb objectives (frame_limb)."""
    ev = FrameEvaluator(space.base, task.points, task.speeds, elastic_sign=elastic_sign, constants=constants,
                        limb=limb)
    fun = lambda X: ev.objective(objective, space.pulleys(X), penalty)  # noqa: E731
    results = {}
    for name in optimizers:
        kw = (pso_kwargs if name == 'pso' else de_kwargs) or {}
        results[name] = optimize.run(name, fun, space.bounds, seed=seed, **kw)
    x0 = space.vector()
    return dict(evaluator=ev, fun=fun, results=results, base_vector=x0,
                base_objective=float(fun(x0[None])[0]),
                best=np.asarray(results[optimizers[0]].best))


def before_after(space: FrameSpace, task: Task, best, elastic_sign=None) -> dict:
    """Library summaries of the base and the optimised configuration."""
    from cdlr_safety.workspace import workspace_constants
    base = space.base
    new = space.config(best)
    c0 = workspace_constants(base, elastic_sign=elastic_sign)
    fixed = (c0.t_min_max, c0.sigma_min_max)
    return {
        'before': library_summary(base, task, elastic_sign),
        'after': library_summary(new, task, elastic_sign),
        'after_fixed_constants': library_summary(new, task, elastic_sign, constants=fixed),
        'before_fixed_constants': library_summary(base, task, elastic_sign, constants=fixed),
    }


TABLE_ROWS = (
    ('S_struc min / mean (own constants)', 's_struc_min', 's_struc_mean', '{:.4f}'),
    ('S_index min / mean (task speed, own constants)', 's_index_min', 's_index_mean', '{:.4f}'),
    ('feasible share (all T in [T_min, T_max])', 'feasible_share', None, '{:.1%}'),
    ('tension range T^P_min .. T^P_max (N)', 'tension_min', 'tension_max', '{:.1f}'),
    ('condition number of J, mean / max', 'cond_mean', 'cond_max', '{:.3f}'),
    ('T^min_max (N) / sigma^min_max (N/m)', 't_min_max', 'sigma_min_max', '{:.6g}'),
)


def table_markdown(ba: dict) -> str:
    def cell(d, a, b, fmt):
        return fmt.format(d[a]) + ('' if b is None else (' .. ' if 'range' in a or a == 'tension_min' else ' / ')
                                   + fmt.format(d[b]))
    lines = ['| quantity | default frame | optimised frame |', '| --- | --- | --- |']
    for label, a, b, fmt in TABLE_ROWS:
        lines.append(f"| {label} | {cell(ba['before'], a, b, fmt)} | {cell(ba['after'], a, b, fmt)} |")
    lines.append(f"| S_struc min / mean (default frame's constants: the optimiser's yardstick) | "
                 f"{cell(ba['before_fixed_constants'], 's_struc_min', 's_struc_mean', '{:.4f}')} | "
                 f"{cell(ba['after_fixed_constants'], 's_struc_min', 's_struc_mean', '{:.4f}')} |")
    return '\n'.join(lines) + '\n'


def write_robot_yaml(path: str, config: RobotConfig, header: str = '') -> None:
    """The configuration as a robot YAML (loadable by cdlr_model.config.load_config)."""
    data = config.to_dict()
    text = yaml.safe_dump(data, sort_keys=False, default_flow_style=None)
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    with open(path, 'w', encoding='utf-8') as f:
        for line in header.strip().splitlines():
            f.write(f'# {line}\n' if line else '#\n')
        f.write(text)


def landscape(study: dict, space: FrameSpace, variables=(2, 3), n: int = 41) -> dict:
    """Objective over two design variables (indices), the others at the best design."""
    best = np.asarray(study['best'], float)
    b = space.bounds
    i, j = variables
    a = np.linspace(b[i, 0], b[i, 1], n)
    c = np.linspace(b[j, 0], b[j, 1], n)
    A, C = np.meshgrid(a, c, indexing='ij')
    X = np.broadcast_to(best, A.shape + (best.size,)).copy()
    X[..., i], X[..., j] = A, C
    vals = np.concatenate([study['fun'](chunk) for chunk in np.array_split(X.reshape(-1, best.size), 8)])
    return dict(x=a, y=c, values=vals.reshape(A.shape), names=(space.names[i], space.names[j]))


def timing(study: dict, space: FrameSpace, repeats: int = 3, batch: int = 30) -> dict:
    """Evaluations per second of the vectorised objective on random designs (batch of `batch`)."""
    rng = np.random.default_rng(1)
    b = space.bounds
    X = rng.uniform(b[:, 0], b[:, 1], (batch, space.dim))
    study['fun'](X)
    t0 = time.perf_counter()
    for _ in range(repeats):
        study['fun'](X)
    dt = (time.perf_counter() - t0) / repeats
    return {'batch': batch, 'seconds_per_batch': dt, 'evaluations_per_s': batch / dt,
            'task_poses': int(len(study['evaluator'].points))}


def header_text(space, task, objective, result, argv) -> str:
    return '\n'.join([
        'CDLR robot configuration with optimised pulley positions (cdlr_design, issue 12).',
        f"written {datetime.datetime.now().isoformat(timespec='seconds')} by: design {' '.join(argv)}",
        f'task: {task.name} {task.params}',
        f'objective: {objective} = {result.objective:.6g} ({result.method}, seed {result.seed}, '
        f'{result.evaluations} evaluations)',
        f'design variables {space.names} within {space.bounds.tolist()}',
        'Everything else is the base configuration, unchanged.',
    ])


def default_landscape_variables(space: FrameSpace, best, base) -> tuple[int, int]:
    """The two variables that moved most (relative to their range) from the base design."""
    b = space.bounds
    rel = np.abs(np.asarray(best) - np.asarray(base)) / np.maximum(b[:, 1] - b[:, 0], 1e-12)
    order = np.argsort(-rel, kind='stable')
    return int(order[0]), int(order[1])


def finite(x):
    return float(x) if x is not None and math.isfinite(x) else None
