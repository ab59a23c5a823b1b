"""design: the design-optimisation tool (issue 12).

    design hwrr --design RB RA HF --grid-step DEG --format json      G, G_gci, k_min, k_max, n_poses
    design hwrr --design RB RA HF --pose ALPHA BETA --format json    k at one pose (degrees)
    design hwrr --optimize [--grid-step DEG] [--seed N] --format json  best, objective, evaluations, history
    design hwrr-study --out DIR                                      every reading (docs/design.md)
    design twist                                                     the waist twist device's PAM lengths
    design cdlr --task e1|e2|waypoints|region ... --out DIR          optimise the CDLR frame's pulleys
    design cdlr --task e1 --limb [--hip ..] [--objective limb_s_min]  the same with the cuff on a limb at the hip
    design compare-graph --optimized robot.yaml --session S.yaml     default vs optimised frame, real graph

Reading options of `hwrr` (defaults = the literal reading, see cdlr_design.hwrr):
--arm platform|pivot, --order xyz|zyx, --grid nodes|no-axes|cells,
--aggregate mean|gci|max, --feasibility none|pinv|closure, --feasibility-mode
penalty|mask, --penalty, --limb-mass, --limb-com, --moment MX MY MZ.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

PROG = 'design'


def _json(obj) -> str:
    from cdlr_model.cli import json_safe
    return json.dumps(json_safe(obj), indent=1)


# ------------------------------------------------------------------------ hwrr
def _add_reading_args(p):
    from . import hwrr
    p.add_argument('--arm', choices=hwrr.ARMS, default='platform',
                   help="moment-arm origin of J_B's rows: platform = B_i O_B (eq. 9, default), pivot = O_f B_i")
    p.add_argument('--order', choices=hwrr.ORDERS, default='xyz', help='rotation order: Rx Ry Rz (default) or Rz Ry Rx')
    p.add_argument('--grid', choices=hwrr.GRIDS, default='nodes',
                   help='pose grid: nodes with home dropped (default), no-axes (alpha=0 / beta=0 dropped), cells')
    p.add_argument('--aggregate', choices=hwrr.AGGREGATES, default='mean',
                   help='objective: mean k = G (default), gci = 1/mean(1/k), max k')
    p.add_argument('--feasibility', choices=hwrr.FEASIBILITIES, default='none',
                   help='how F >= 0 enters: none (default), pinv (F = (J^T)^+ M >= 0), closure (some F >= 0)')
    p.add_argument('--feasibility-mode', choices=hwrr.FEASIBILITY_MODES, default='penalty',
                   help='penalty (G over the grid + penalty x infeasible share, default) or mask (G over W)')
    p.add_argument('--penalty', type=float, default=100.0, help='penalty weight (default 100)')
    p.add_argument('--limb-mass', type=float, default=10.0, help='limb mass for M_ext (kg, default 10, chosen)')
    p.add_argument('--limb-com', type=float, default=0.5, help='limb centre of mass below O_f (m, default 0.5)')
    p.add_argument('--platform-thickness', type=float, default=0.0, metavar='HL',
                   help='H_L: platform points H_L along the link from O_B (default 0, the paper leaves it unused)')
    p.add_argument('--moment', type=float, nargs=3, metavar=('MX', 'MY', 'MZ'), default=None,
                   help='constant M_ext (N m) instead of the limb weight')


def _reading(args):
    from . import hwrr
    return hwrr.Reading(arm=args.arm, order=args.order, grid=args.grid, aggregate=args.aggregate,
                        feasibility=args.feasibility, feasibility_mode=args.feasibility_mode,
                        penalty=args.penalty, limb_mass=args.limb_mass, limb_com=args.limb_com,
                        moment=None if args.moment is None else tuple(args.moment),
                        platform_thickness=args.platform_thickness)


def _hwrr(args, parser) -> int:
    from . import hwrr, optimize
    try:
        rd = _reading(args)
    except ValueError as exc:
        parser.error(str(exc))
    design = tuple(args.design) if args.design else hwrr.PAPER_DESIGN
    named = dict(zip(hwrr.VARIABLES, design))
    if args.pose is not None:
        out = hwrr.pose_condition(design, args.pose[0], args.pose[1], rd)
        out['reading'] = rd.as_dict()
        if args.format == 'json':
            print(_json(out))
        else:
            print(f"k(J_B) = {out['k']:.6g} at alpha = {args.pose[0]:g} deg, beta = {args.pose[1]:g} deg, "
                  f"design r_B, R_A, H_f = {design}")
            print(f"singular values {np.round(out['singular_values'], 6).tolist()}, "
                  f"F = (J^T)^+ M_ext = {np.round(out['F_pinv'], 3).tolist()} N")
        return 0
    step = args.grid_step
    try:
        hwrr.pose_grid(step, rd)
    except ValueError as exc:
        parser.error(str(exc))
    if not args.optimize:
        e = hwrr.evaluate_design(design, step, rd)
        out = e.as_dict()
        out['design'] = named
        out['grid_step_deg'] = step
        out['published'] = {'design': list(hwrr.PAPER_DESIGN), 'objective': hwrr.PAPER_OBJECTIVE}
        if args.format == 'json':
            print(_json(out))
        else:
            print(f'HWRR design r_B = {design[0]} m, R_A = {design[1]} m, H_f = {design[2]} m; '
                  f'grid {step:g} deg ({rd.grid}), arm {rd.arm}, order {rd.order}')
            print(f'G = {e.G:.6g} (mean k), G_gci = {e.G_gci:.6g} (1/mean(1/k)), k in [{e.k_min:.6g}, {e.k_max:.6g}], '
                  f'{e.n_poses} poses, {e.n_feasible} in W; objective ({rd.aggregate}, feasibility '
                  f'{rd.feasibility}) = {e.objective:.6g}; published minimum G = {hwrr.PAPER_OBJECTIVE}')
        return 0
    a, b = hwrr.pose_grid(step, rd)
    fun = lambda X: hwrr.objective_values(X, a, b, rd)  # noqa: E731
    methods = ['pso', 'de'] if args.optimizer == 'both' else [args.optimizer]
    res = {}
    for m in methods:
        kw = dict(n_particles=args.particles, iters=args.iters) if m == 'pso' else {}
        res[m] = optimize.run(m, fun, hwrr.BOUNDS, seed=args.seed, **kw)
    main = res[methods[0]]
    ev = hwrr.evaluate_design(main.best, step, rd)
    out = {'best': main.best, 'best_named': dict(zip(hwrr.VARIABLES, main.best)), 'objective': main.objective,
           'evaluations': main.evaluations, 'history': main.history, 'method': main.method,
           'wall_s': main.wall_s, 'evaluations_per_s': main.evaluations_per_s, 'seed': args.seed,
           'settings': main.settings, 'grid_step_deg': step, 'n_poses': int(a.size), 'reading': rd.as_dict(),
           'at_best': {'G': ev.G, 'G_gci': ev.G_gci, 'k_min': ev.k_min, 'k_max': ev.k_max},
           'on_bounds': {n: ('lower' if abs(v - lo) < 1e-9 else 'upper' if abs(v - hi) < 1e-9 else None)
                         for n, v, (lo, hi) in zip(hwrr.VARIABLES, main.best, hwrr.BOUNDS)},
           'published': {'design': list(hwrr.PAPER_DESIGN), 'objective': hwrr.PAPER_OBJECTIVE,
                         'objective_here': float(fun(np.asarray(hwrr.PAPER_DESIGN)[None])[0])}}
    if 'de' in res and main.method != 'de':
        d = res['de']
        out['cross_check'] = d.as_dict()
        out['agreement'] = {'objective_rel_diff': abs(main.objective - d.objective) / max(abs(d.objective), 1e-300),
                            'design_max_abs_diff': float(np.max(np.abs(np.subtract(main.best, d.best))))}
    if args.format == 'json':
        print(_json(out))
    else:
        for m, r in res.items():
            print(f'{m.upper()}: best (r_B, R_A, H_f) = {np.round(r.best, 5).tolist()} m, objective '
                  f'{r.objective:.6g}, {r.evaluations} evaluations in {r.wall_s:.2f} s '
                  f'({r.evaluations_per_s:.0f}/s)')
        print(f"published (0.2, 0.7187, -0.3): objective here {out['published']['objective_here']:.6g} "
              f"(paper: {hwrr.PAPER_OBJECTIVE})")
    return 0


def _hwrr_study(args, parser) -> int:
    from . import hwrr, hwrr_study, plots
    os.makedirs(args.out, exist_ok=True)
    steps = [float(s) for s in args.steps.split(',')]
    opt_steps = [float(s) for s in args.optimize_steps.split(',')] if args.optimize_steps else []
    t0 = time.perf_counter()
    st = hwrr_study.run_study(steps, opt_steps, args.readings.split(',') if args.readings else None,
                              seed=args.seed, log=lambda m: print(m, file=sys.stderr, flush=True))
    st['twist'] = hwrr_study.twist_summary()
    st['elapsed_s'] = time.perf_counter() - t0
    with open(os.path.join(args.out, 'hwrr_study.json'), 'w', encoding='utf-8') as f:
        f.write(_json(st))
    with open(os.path.join(args.out, 'hwrr_study.md'), 'w', encoding='utf-8') as f:
        f.write(hwrr_study.markdown(st))
    if not args.no_plots:
        rd = hwrr.Reading(grid='cells')
        ax = np.arange(-20.0, 20.0 + 1e-9, 1.0)
        A, B = np.meshgrid(np.deg2rad(ax), np.deg2rad(ax), indexing='ij')
        for arm in hwrr.ARMS:
            J, _ = hwrr.jacobian(np.asarray(hwrr.PAPER_DESIGN), A, B, rd.with_changes(arm=arm))
            k = hwrr.condition_numbers(J)
            plots.hwrr_k_map(os.path.join(args.out, f'hwrr_inverse_k_{arm}.png'), ax, ax, k,
                             f'1/k at the published design, arm {arm}, 1 deg')
        series = []
        for r in st['readings']:
            for s, sta in r['stationarity'].items():
                if r['name'] in ('literal', 'gci', 'max', 'pivot', 'closure-penalty', 'no-axes') and \
                        float(s) == opt_steps[-1]:
                    series.append((sta['R_A_scan'], sta['objective_scan'], f"{r['name']} ({s} deg)"))
        if series:
            plots.hwrr_profiles(os.path.join(args.out, 'hwrr_RA_profiles.png'), series, 'R_A (m)',
                                'objective along R_A at r_B = 0.2 m, H_f = -0.3 m')
    print(hwrr_study.markdown(st))
    print(f"study: {st['elapsed_s']:.1f} s; wrote {args.out}/hwrr_study.json, hwrr_study.md")
    return 0


def _twist(args, parser) -> int:
    from . import hwrr
    p = dict(phi_deg=args.phi, sigma_deg=args.sigma, H_b=args.hb, R_c=args.rc, r_d=args.rd, L_s=args.ls, d=args.d)
    H = hwrr.pam_lengths(**p)
    H0 = hwrr.pam_lengths(**p, corrected=False)
    out = {'inputs': p, 'H': H.tolist(), 'H_as_printed': H0.tolist(), 'paper_H1': hwrr.TWIST_PAPER_H1}
    if args.format == 'json':
        print(_json(out))
    else:
        print(f'PAM lengths H_i (eq. 2, misprints corrected): {np.round(H, 5).tolist()} m; '
              f'eq. 1 as printed: {np.round(H0, 5).tolist()} m; paper: H_1 = {hwrr.TWIST_PAPER_H1} m')
    return 0


# ------------------------------------------------------------------------ cdlr
def _task(args, parser):
    from . import frame
    try:
        if args.task == 'e1':
            thigh, calf = args.thigh, args.calf
            if args.limb_length is not None:
                from .frame_limb import split_limb_length
                thigh, calf = split_limb_length(args.limb_length, thigh, calf)
            return frame.e1_task(args.samples or 147, hip=tuple(args.hip), l_thigh=thigh, l_calf=calf,
                                 theta_max_deg=args.hip_angle)
        if args.task == 'e2':
            return frame.e2_task(args.samples or 200, centre=tuple(args.centre), R1=args.radii[0], R2=args.radii[1])
        if args.task == 'waypoints':
            if not args.waypoints:
                parser.error('--task waypoints needs --waypoints FILE.csv (t, x, y, z)')
            return frame.waypoint_task(args.waypoints, args.samples or 200)
        if not args.region:
            parser.error('--task region needs --region X0 X1 Y0 Y1 Z0 Z1')
        r = args.region
        return frame.region_task(((r[0], r[1]), (r[2], r[3]), (r[4], r[5])), args.region_resolution)
    except ValueError as exc:
        parser.error(str(exc))


def _cdlr(args, parser) -> int:
    from cdlr_model.cli import load_config_or_none

    from . import frame, frame_study
    base = load_config_or_none(PROG, args.config)
    if base is None:
        return 2
    if args.group:
        base = base.with_changes(elastic_group=args.group)
    use_limb = args.limb or args.limb_length is not None
    if args.objective is None:
        args.objective = 'limb_s_min' if use_limb else 's_min'
    if args.objective in frame.LIMB_OBJECTIVES and not use_limb:
        parser.error(f'--objective {args.objective} needs the limb: add --limb (or --limb-length L)')
    if use_limb and args.task != 'e1':
        parser.error(f'--limb with --task {args.task}: the limb\'s load is E1\'s swing about --hip (use --task e1)')
    if use_limb and base.elastic is not None:
        parser.error(f'--limb with elastic group {base.elastic_group_name!r}: the limb statics has no elastic '
                     "elements (use --group none)")
    task = _task(args, parser)
    try:
        space = frame.FrameSpace(base, z_range=tuple(args.z_range), move_xy=args.move_xy, dx=args.dx, dy=args.dy)
    except ValueError as exc:
        parser.error(str(exc))
    methods = ['pso', 'de'] if args.optimizer == 'both' else [args.optimizer]
    t0 = time.perf_counter()
    opt_kw = dict(optimizers=methods, seed=args.seed, penalty=args.penalty, elastic_sign=args.elastic_sign,
                  constants=args.constants, pso_kwargs=dict(n_particles=args.particles, iters=args.iters),
                  de_kwargs=dict(maxiter=args.de_maxiter))
    limb = None
    if use_limb:
        from . import frame_limb
        try:
            limb = frame_limb.limb_load(task, base, args.limb_floor)
            st = frame_limb.optimise_frame(space, task, limb, args.objective, **opt_kw)
        except ValueError as exc:
            parser.error(str(exc))
    else:
        st = frame_study.optimise_frame(space, task, args.objective, **opt_kw)
    main = st['results'][methods[0]]
    best_cfg = space.config(main.best)
    ba = frame_study.before_after(space, task, main.best, args.elastic_sign)
    tm = frame_study.timing(st, space)
    out = {'best': main.best, 'best_named': dict(zip(space.names, main.best)), 'objective': main.objective,
           'evaluations': main.evaluations, 'history': main.history, 'method': main.method,
           'wall_s': main.wall_s, 'evaluations_per_s': main.evaluations_per_s,
           'objective_name': args.objective, 'penalty': frame.DEFAULT_PENALTY[args.objective]
           if args.penalty is None else args.penalty, 'base_objective': st['base_objective'],
           'variables': space.names, 'bounds': space.bounds.tolist(), 'pulleys': best_cfg.pulleys.tolist(),
           'base_pulleys': base.pulleys.tolist(), 'task': {'name': task.name, 'n_points': int(len(task.points)),
                                                           **task.params},
           'constants': args.constants, 'elastic_sign': st['evaluator'].elastic_sign,
           'elastic_group': base.elastic_group_name, 'before_after': ba, 'timing': tm,
           'results': {k: v.as_dict() for k, v in st['results'].items()}}
    if limb is not None:
        out['limb'] = {'hip': limb.hip.tolist(), 'length': limb.length, 'floor': limb.floor,
                       'thigh': limb.params['thigh'], 'calf': limb.params['calf'],
                       'leg': {k: limb.params[k] for k in ('mass', 'com', 'inertia', 'damping', 'cuff_mass')},
                       'before_after': frame_limb.before_after(space, task, limb, main.best, args.elastic_sign)}
    if len(methods) == 2:
        p, d = st['results']['pso'], st['results']['de']
        out['agreement'] = {'objective_rel_diff': abs(p.objective - d.objective) / max(abs(d.objective), 1e-300),
                            'design_max_abs_diff': float(np.max(np.abs(np.subtract(p.best, d.best))))}
    if args.out:
        os.makedirs(args.out, exist_ok=True)
        yaml_path = os.path.join(args.out, 'robot_optimized.yaml')
        frame_study.write_robot_yaml(yaml_path, best_cfg,
                                     frame_study.header_text(space, task, args.objective, main, sys.argv[1:]))
        out['robot_yaml'] = os.path.abspath(yaml_path)
        with open(os.path.join(args.out, 'table.md'), 'w', encoding='utf-8') as f:
            f.write(frame_study.table_markdown(ba))
            if limb is not None:
                f.write('\n' + frame_limb.table_markdown(out['limb']['before_after'], limb.floor))
        if not args.no_plots:
            _cdlr_plots(args, space, task, st, main, base, best_cfg, out)
        out['total_wall_s'] = time.perf_counter() - t0
        with open(os.path.join(args.out, 'result.json'), 'w', encoding='utf-8') as f:
            f.write(_json(out))
    out['total_wall_s'] = time.perf_counter() - t0
    if args.format == 'json':
        print(_json(out))
    else:
        print(f'CDLR frame, task {task.name} ({len(task.points)} points), objective {args.objective}, '
              f'variables {space.names}')
        for m, r in st['results'].items():
            print(f'{m.upper()}: objective {r.objective:.6g} (default frame {st["base_objective"]:.6g}), '
                  f'{r.evaluations} evaluations in {r.wall_s:.1f} s ({r.evaluations_per_s:.0f}/s)')
        print('pulleys (m):', np.round(best_cfg.pulleys, 4).tolist())
        print(frame_study.table_markdown(ba))
        if limb is not None:
            print(f'limb: hip {limb.hip.tolist()} m, length {limb.length:.5f} m (thigh {limb.params["thigh"]:.5f} + '
                  f'calf {limb.params["calf"]:.5f}), leg {limb.params["mass"]:g} kg, cuff '
                  f'{limb.params["cuff_mass"]:g} kg, floor {limb.floor:g} N')
            print(frame_limb.table_markdown(out['limb']['before_after'], limb.floor))
        if args.out:
            print(f'wrote {out["robot_yaml"]} and the table / plots in {args.out}')
    return 0


def _cdlr_plots(args, space, task, st, main, base, best_cfg, out):
    from cdlr_safety.sections import section_maps
    from cdlr_safety.workspace import workspace_constants

    from . import frame_study, plots
    plots.convergence(os.path.join(args.out, 'convergence.png'), st['results'],
                      f'{task.name}: objective {args.objective}')
    if args.landscape:
        names = args.landscape.split(',')
        try:
            vi = tuple(space.names.index(n) for n in names)
        except ValueError:
            vi = frame_study.default_landscape_variables(space, main.best, st['base_vector'])
    else:
        vi = frame_study.default_landscape_variables(space, main.best, st['base_vector'])
    land = frame_study.landscape(st, space, vi, n=args.landscape_n)
    bv = st['base_vector']
    plots.landscape(os.path.join(args.out, 'landscape.png'), land, (main.best[vi[0]], main.best[vi[1]]),
                    (bv[vi[0]], bv[vi[1]]), f'{args.objective} over {land["names"][0]}, {land["names"][1]}'
                    ' (others at the optimum)')
    out['landscape_variables'] = list(land['names'])
    # section through the task: z = mean task height for E2 / regions, x = x0 for E1 (y-z plane)
    P = task.points
    if np.ptp(P[:, 2]) < 1e-9:
        sec, val, cols = 'z', float(P[0, 2]), (0, 1)
    elif np.ptp(P[:, 0]) < 1e-9:
        sec, val, cols = 'x', float(P[0, 0]), (1, 2)
    else:
        sec, val, cols = 'z', float(np.mean(P[:, 2])), (0, 1)
    maps, titles, pl = [], [], []
    for cfg, name in ((base, 'default frame'), (best_cfg, 'optimised frame')):
        c = workspace_constants(cfg, elastic_sign=args.elastic_sign)
        maps.append(section_maps(cfg, sec, val, args.map_resolution, elastic_sign=args.elastic_sign, constants=c))
        titles.append(f'{name}, {sec} = {val:.3g} m')
        pl.append(cfg.pulleys[:, list(cols)])
    plots.section_maps_before_after(os.path.join(args.out, 'maps_s_struc.png'), maps, titles,
                                    [P[:, list(cols)]] * 2, pl)
    out['maps_section'] = {'section': sec, 'value': val}


# --------------------------------------------------------------- graph compare
def _compare_graph(args, parser) -> int:
    from . import graph_compare
    return graph_compare.main(args)


# ---------------------------------------------------------------------- parser
def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog=PROG, description=__doc__.split('\n\n')[0],
                                 epilog=__doc__.split('\n\n', 1)[1],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest='command', required=True)
    _add_hwrr_parser(sub)
    _add_hwrr_study_parser(sub)
    _add_twist_parser(sub)
    _add_cdlr_parser(sub)
    _add_compare_graph_parser(sub)
    return ap


def _add_hwrr_parser(sub) -> None:
    h = sub.add_parser('hwrr', help='the waist robot: G / k at a design, or the PSO optimum')
    h.add_argument('--design', type=float, nargs=3, metavar=('RB', 'RA', 'HF'), default=None,
                   help='r_B R_A H_f in m (default: the published optimum 0.2 0.7187 -0.3)')
    h.add_argument('--grid-step', type=float, default=5.0, metavar='DEG',
                   help='pose grid step in degrees over [-20, 20] (default 5)')
    h.add_argument('--pose', type=float, nargs=2, metavar=('ALPHA', 'BETA'), default=None,
                   help='k at one pose (degrees) instead of the grid aggregate')
    h.add_argument('--optimize', action='store_true', help='minimise the objective over the design box')
    h.add_argument('--optimizer', choices=('pso', 'de', 'both'), default='both',
                   help='pso (pyswarms), de (scipy) or both: PSO reported, DE as cross-check (default)')
    h.add_argument('--seed', type=int, default=0)
    h.add_argument('--particles', type=int, default=30)
    h.add_argument('--iters', type=int, default=100)
    h.add_argument('--format', choices=('json', 'table'), default='table')
    _add_reading_args(h)


def _add_hwrr_study_parser(sub) -> None:
    s = sub.add_parser('hwrr-study', help='every reading of the paper: tables and plots for docs/design.md')
    s.add_argument('--out', default='results/design/hwrr')
    s.add_argument('--steps', default='10,5,2,1', help='grid steps (deg) evaluated at the published design')
    s.add_argument('--optimize-steps', default='10,5', help='grid steps (deg) optimised per reading ("" = none)')
    s.add_argument('--readings', default='', help='comma-separated subset (default all)')
    s.add_argument('--seed', type=int, default=0)
    s.add_argument('--no-plots', action='store_true')


def _add_twist_parser(sub) -> None:
    t = sub.add_parser('twist', help='PAM lengths of the waist twist device (eq. 1-2, corrected)')
    for name, default, hl in (('phi', 90.0, 'deg'), ('sigma', 20.0, 'deg'), ('hb', 0.13, 'm'), ('rc', 0.75, 'm'),
                              ('rd', 0.75, 'm'), ('ls', 0.0262, 'm'), ('d', -0.0264, 'm')):
        t.add_argument(f'--{name}', type=float, default=default, help=f'{hl} (default {default}, the paper)')
    t.add_argument('--format', choices=('json', 'table'), default='table')


def _add_cdlr_parser(sub) -> None:
    from . import frame
    c = sub.add_parser('cdlr', help='optimise the CDLR frame (pulley heights, optionally x/y) for a task')
    c.add_argument('--config', default=None, help='base robot YAML (default: the packaged one)')
    c.add_argument('--group', choices=('none', 'A', 'B', 'C'), default=None, help='elastic group (default: config)')
    c.add_argument('--elastic-sign', choices=('physical', 'paper'), default=None,
                   help="elastic sign of the analysis (default: the config's, physical)")
    c.add_argument('--task', choices=('e1', 'e2', 'waypoints', 'region'), default='e1')
    c.add_argument('--samples', type=int, default=None, help='points sampled along a path (e1 147, e2 200)')
    c.add_argument('--hip', type=float, nargs=3, default=(0.25, 0.84, 1.2), metavar=('X', 'Y', 'Z'),
                   help='E1: hip (rotation centre) position of the patient (m)')
    c.add_argument('--thigh', type=float, default=0.42327, help='E1: thigh length (m)')
    c.add_argument('--calf', type=float, default=0.39681, help='E1: calf length to the ankle cuff (m)')
    c.add_argument('--hip-angle', type=float, default=30.0, help='E1: maximum hip flexion (deg)')
    c.add_argument('--limb', action='store_true',
                   help='E1: the cuff on the prosthetic limb hinged at --hip (thigh + calf, knee locked, the leg of '
                        'cdlr_sim.leg): the cables supply only the force across the limb (default objective '
                        'limb_s_min)')
    c.add_argument('--limb-length', type=float, default=None, metavar='L',
                   help='E1: the limb length hip to cuff (m) instead of --thigh + --calf (their ratio kept); '
                        'implies --limb')
    c.add_argument('--limb-floor', type=float, default=frame.LIMB_FLOOR,
                   help=f"with --limb: the floor every cable should keep (N, default {frame.LIMB_FLOOR:g}, the "
                        "controller's limb_floor)")
    c.add_argument('--centre', type=float, nargs=3, default=(0.25, 0.84, 0.5), metavar=('X', 'Y', 'Z'),
                   help='E2: centre of the circles (m)')
    c.add_argument('--radii', type=float, nargs=2, default=(0.05, 0.1), metavar=('R1', 'R2'), help='E2 radii (m)')
    c.add_argument('--waypoints', default=None, help='waypoint CSV (t, x, y, z) for --task waypoints')
    c.add_argument('--region', type=float, nargs=6, default=None, metavar=('X0', 'X1', 'Y0', 'Y1', 'Z0', 'Z1'))
    c.add_argument('--region-resolution', type=float, default=0.05)
    c.add_argument('--objective', choices=frame.OBJECTIVES, default=None,
                   help='s_min (default), s_mean, feasible, cond; with --limb: limb_s_min (default: S_struc min of '
                        "the controller's limb plan) or limb_floor (headroom only: the worst highest floor)")
    c.add_argument('--penalty', type=float, default=None,
                   help='weight of (1 - feasible share) added to the objective (default per objective)')
    c.add_argument('--z-range', type=float, nargs=2, default=(0.76, 0.80), metavar=('ZLO', 'ZHI'),
                   help='slider range of the pulley heights (m, default 0.76 0.80)')
    c.add_argument('--move-xy', action='store_true', help='also optimise the pulleys x/y anchor positions')
    c.add_argument('--dx', type=float, default=0.1, help='x travel of an anchor, +- m (default 0.1)')
    c.add_argument('--dy', type=float, default=0.4, help='y travel of an anchor, +- m (default 0.4)')
    c.add_argument('--constants', choices=('fixed', 'own'), default='fixed',
                   help="phi_T / phi_K normalisation: the default frame's constants (fixed) or each design's own")
    c.add_argument('--optimizer', choices=('pso', 'de', 'both'), default='both')
    c.add_argument('--seed', type=int, default=0)
    c.add_argument('--particles', type=int, default=30)
    c.add_argument('--iters', type=int, default=100)
    c.add_argument('--de-maxiter', type=int, default=100)
    c.add_argument('--out', default=None, help='write robot_optimized.yaml, result.json, table.md, plots here')
    c.add_argument('--no-plots', action='store_true')
    c.add_argument('--landscape', default=None, help='two variables for the landscape plot, e.g. z3,z4')
    c.add_argument('--landscape-n', type=int, default=41)
    c.add_argument('--map-resolution', type=float, default=0.01)
    c.add_argument('--format', choices=('json', 'table'), default='table')


def _add_compare_graph_parser(sub) -> None:
    g = sub.add_parser('compare-graph', help='run a session through the real graph with the default and the '
                                              'optimised frame and compare the summaries')
    g.add_argument('--optimized', required=True, help='robot YAML written by `design cdlr --out`')
    g.add_argument('--session', default='e1_none.yaml',
                   help="session file (a name in cdlr_bringup's config/ or a path; default e1_none.yaml)")
    g.add_argument('--duration', type=float, default=None, help='simulated seconds (default: the session)')
    g.add_argument('--domain-id', type=int, default=None, help='ROS_DOMAIN_ID (default: $ROS_DOMAIN_ID or 77)')
    g.add_argument('--out', default=None, help='write the summaries and comparison.json/.md here')
    g.add_argument('--set', action='append', default=[], help='extra --set for both runs')
    g.add_argument('--format', choices=('json', 'table'), default='table')


def main(argv=None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    sub = {'hwrr': _hwrr, 'hwrr-study': _hwrr_study, 'twist': _twist, 'cdlr': _cdlr,
           'compare-graph': _compare_graph}[args.command]
    sp = ap._subparsers._group_actions[0].choices[args.command]   # for parser.error in the subcommand
    return sub(args, sp)


if __name__ == '__main__':
    raise SystemExit(main())
