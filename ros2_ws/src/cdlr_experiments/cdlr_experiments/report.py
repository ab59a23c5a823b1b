"""Markdown reports with PNG plots: per run and a summary, our numbers next to the paper's.

Plots (the papers' Fig. 7-11 analogues): desired vs actual path, per-axis error, cable tensions,
S_index, admittance parameters M_d/B_d/K_d and mode, and for E2 the safety factors over time.
When the bag holds the viz node's markers (cdlr_common.topics.MARKERS): a 3D snapshot of the scene per run and, for one
E1 and one E2 run (ANIMATED), a GIF of the run - both rendered from the recorded markers
(cdlr_viz.render), so they show exactly what the bag holds.
"""
from __future__ import annotations

import glob
import json
import math
import os

import numpy as np

from cdlr_common.topics import MARKERS

from . import catalog
from .analysis import E2_STEP_TIMES, S_STAR, analyze_bag, sanitize

AX = ('x', 'y', 'z')
# the runs that get an animation when present (else the first E1 / E2 run of the report)
ANIMATED = ('e1_variable', 'e2_groupA')
GIF_FRAMES = 40          # at most; 10 frames per second


def _fmt(v, nd=3):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return '-'
    if isinstance(v, float):
        return f'{v:.{nd}f}'
    return str(v)


def _g(d, *keys, default=None):
    for k in keys:
        if not isinstance(d, dict) or k not in d:
            return default
        d = d[k]
    return d


def headline(res: dict) -> str:
    tr = _g(res, 'truth', 'all') or {}
    s = res.get('s_index', {})
    stop = res.get('stop', {})
    line = (f"{res.get('name', res.get('bag'))}: {res['experiment']}, {res['sim_time_s']:.2f} s sim; "
            f"truth-X_d RMSE/mean/max {_fmt(tr.get('rmse_mm'))}/{_fmt(tr.get('mean_mm'))}/{_fmt(tr.get('max_mm'))} mm; "
            f"tracker-X_d RMSE {_fmt(_g(res, 'tracker', 'all', 'rmse_mm'))} mm; "
            f"S_index {_fmt(s.get('min'), 4)}/{_fmt(s.get('mean'), 4)}/{_fmt(s.get('max'), 4)}")
    if not _g(res, 'integrity', 'ok', default=True):
        line = 'INVALID RUN (' + _g(res, 'integrity', 'warning', default='') + ') - ' + line
    if stop.get('estop'):
        line += f"; E-STOP {stop.get('condition', '')} = {stop.get('value', '')} at {_fmt(stop.get('time'), 2)} s"
    elif stop.get('brake'):
        line += f"; BRAKE {stop.get('brake_reasons', '')}"
    return line


# ---------------------------------------------------------------- plots
def _plots(res: dict, ser: dict, outdir: str, name: str) -> list[tuple[str, str]]:
    """The run's PNG plots in outdir: [(file name, caption)], in the report's order."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    files = []
    for plot in (_path_plot, _error_plot, _tension_plot, _sindex_plot, _admittance_plot, _factor_plot):
        made = plot(plt, res, ser)
        if made is None:          # nothing of this kind in the bag
            continue
        fig, tag, caption = made
        fn = f'{name}_{tag}.png'
        fig.tight_layout()
        fig.savefig(os.path.join(outdir, fn), dpi=90)
        plt.close(fig)
        files.append((fn, caption))
    return files


def _path_plot(plt, res, ser):
    """Desired vs actual path in the plane of the motion (y-z for E1, x-y for E2)."""
    ref, true, opt = ser['ref'], ser['true'], ser['opt']
    i, j = (1, 2) if res['experiment'] == 'e1' else (0, 1)
    fig, ax = plt.subplots(figsize=(6, 5))
    ax.plot(ref[:, i] * 1e3, ref[:, j] * 1e3, 'k--', lw=1.5, label='desired X_d')
    ax.plot(true[:, i] * 1e3, true[:, j] * 1e3, 'C0', lw=1, label='actual (sim truth)')
    if len(opt):
        ax.plot(opt[:, i] * 1e3, opt[:, j] * 1e3, 'C1.', ms=1, alpha=0.4, label='optical tracker')
    if len(ser.get('cmd', [])):
        ax.plot(ser['cmd'][:, i] * 1e3, ser['cmd'][:, j] * 1e3, 'C2:', lw=1, label='commanded X_c')
    ax.set_xlabel(f'{AX[i]} (mm)')
    ax.set_ylabel(f'{AX[j]} (mm)')
    ax.axis('equal')
    ax.legend(fontsize=8)
    ax.set_title('desired vs actual path')
    return fig, 'path', 'Desired vs actual path'


def _error_plot(plt, res, ser):
    """Per-axis error: truth - X_d at equal stamps; tracker - X_d interpolated at the tracker's stamps."""
    ref, true, opt = ser['ref'], ser['true'], ser['opt']
    kt = np.round(ser['t_true'] * 1e6).astype(np.int64)
    kr = np.round(ser['t_ref'] * 1e6).astype(np.int64)
    _, ia, ib = np.intersect1d(kt, kr, return_indices=True)
    t = ser['t_true'][ia]
    e = (true[ia] - ref[ib]) * 1e3
    fig, axs = plt.subplots(3, 1, figsize=(8, 6), sharex=True)
    for k in range(3):
        if len(opt):
            o = np.argsort(ser['t_ref'])
            sel = (ser['t_opt'] >= ser['t_ref'].min()) & (ser['t_opt'] <= ser['t_ref'].max())
            eo = (opt[sel, k] - np.interp(ser['t_opt'][sel], ser['t_ref'][o], ref[o, k])) * 1e3
            axs[k].plot(ser['t_opt'][sel], eo, 'C1', lw=0.5, alpha=0.6, label='tracker - X_d')
        axs[k].plot(t, e[:, k], 'C0', lw=1, label='truth - X_d')
        axs[k].set_ylabel(f'e_{AX[k]} (mm)')
        axs[k].grid(alpha=0.3)
    axs[0].legend(fontsize=8, loc='upper right')
    axs[-1].set_xlabel('t (s)')
    return fig, 'error', 'Tracking error per axis'


def _tension_plot(plt, res, ser):
    """The four measured cable tensions (None without tension samples)."""
    if not len(ser['tens']):
        return None
    fig, ax = plt.subplots(figsize=(8, 3.5))
    for c in range(4):
        ax.plot(ser['t_tens'], ser['tens'][:, c], lw=0.8, label=f'cable {c + 1}')
    ax.set_xlabel('t (s)')
    ax.set_ylabel('tension (N)')
    ax.legend(fontsize=8, ncol=4)
    ax.grid(alpha=0.3)
    return fig, 'tensions', 'Cable tensions'


def _sindex_plot(plt, res, ser):
    """S_index against the stop threshold S*, with the path changes and the e-stop (None without an index)."""
    if not len(ser['index']):
        return None
    fig, ax = plt.subplots(figsize=(8, 3.5))
    ax.plot(ser['t_index'], ser['index'], 'C3', lw=0.8, label='S_index (supervisor)')
    ax.axhline(S_STAR, color='k', ls=':', label=f'S* = {S_STAR:g}')
    if res['experiment'] == 'e2':
        for ts in E2_STEP_TIMES:
            if ts <= ser['t_index'][-1]:
                ax.axvline(ts, color='grey', ls='--', lw=0.7)
    else:
        ax.axvline(7.3, color='grey', ls='--', lw=0.7)
    stop = res.get('stop', {})
    if stop.get('estop') and stop.get('time') is not None:
        ax.axvline(stop['time'], color='r', lw=1, label=f"e-stop ({stop.get('condition', '')})")
    ax.set_xlabel('t (s)')
    ax.set_ylabel('S_index')
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return fig, 'sindex', 'Safety index S_index (S_use)'


def _admittance_plot(plt, res, ser):
    """M_d, B_d, K_d per axis and the training mode (None unless the controller state has finite values)."""
    if 'adm' not in ser:
        return None
    tc, adm = ser['t_cstate'], ser['adm']
    if not any(np.isfinite(adm[f'{p}_z']).any() for p in ('M_d', 'B_d', 'K_d')):
        return None
    fig, axs = plt.subplots(4, 1, figsize=(8, 7), sharex=True)
    for k, (p, unit) in enumerate((('M_d', 'kg'), ('B_d', 'N s/m'), ('K_d', 'N/m'))):
        for a in AX:
            axs[k].plot(tc, adm[f'{p}_{a}'], lw=1, label=a)
        axs[k].set_ylabel(f'{p} ({unit})')
        axs[k].grid(alpha=0.3)
    axs[0].legend(fontsize=8, ncol=3)
    modes = ser.get('mode', [])
    axs[3].step(tc, [1 if m == 'active' else 0 for m in modes], where='post')
    axs[3].set_yticks([0, 1], ['passive', 'active'])
    axs[3].set_xlabel('t (s)')
    return fig, 'admittance', 'Admittance parameters M_d, B_d, K_d and training mode'


def _factor_plot(plt, res, ser):
    """E2: the safety performance factors, S_struc and S_use over time (None otherwise)."""
    if res['experiment'] != 'e2' or 'factors' not in ser:
        return None
    tf, fa = ser['t_factors'], ser['factors']
    fig, axs = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for k in ('phi_TP', 'phi_T', 'phi_KP', 'phi_K', 'phi_Pv', 'phi_Ph', 'f_v'):
        axs[0].plot(tf, fa[k], lw=0.8, label=k)
    axs[0].legend(fontsize=7, ncol=4)
    axs[0].set_ylabel('factor')
    axs[1].plot(tf, fa['s_struc'], lw=1, label='S_struc')
    axs[1].plot(tf, fa['index'], lw=1, label='S_use = S_index')
    axs[1].axhline(S_STAR, color='k', ls=':')
    axs[1].legend(fontsize=8)
    axs[1].set_xlabel('t (s)')
    for a in axs:
        a.grid(alpha=0.3)
        for ts in E2_STEP_TIMES:
            if len(tf) and ts <= tf[-1]:
                a.axvline(ts, color='grey', ls='--', lw=0.7)
    return fig, 'factors', 'Safety performance factors over time (supervisor diagnostics, 20 Hz)'


# ---------------------------------------------------------------- tables
def _error_table(res):
    rows = ['| error source | phase | n | RMSE | mean | max | x mean/max | y mean/max | z mean/max |',
            '| --- | --- | --- | --- | --- | --- | --- | --- | --- |']
    for src, title in (('truth', 'truth - X_d'), ('tracker', 'tracker - X_d'), ('truth_vs_commanded', 'truth - X_c')):
        for ph, s in (res.get(src) or {}).items():
            if ph == 'hold' or not s.get('n'):
                continue
            rows.append(f"| {title} | {ph} | {s['n']} | {_fmt(s['rmse_mm'])} | {_fmt(s['mean_mm'])} | {_fmt(s['max_mm'])} | "
                        + ' | '.join(f"{_fmt(s[f'{a}_mean_mm'])}/{_fmt(s[f'{a}_max_mm'])}" for a in AX) + ' |')
    return '\n'.join(rows)


def _paper_rows(res):
    name = res.get('name', '')
    exp = catalog.CATALOG.get(name)
    kind = res['experiment']
    tr = res['truth']
    lines = []
    if kind == 'e1':
        p = exp.paper if exp else {}
        lines += ['| quantity (mm) | ours (truth - X_d) | ours (tracker - X_d) | paper |', '| --- | --- | --- | --- |']
        for key, label in (('rmse_mm', 'RMSE'), ('mean_mm', 'mean error')):
            lines.append(f"| {label} | {_fmt(tr['all'][key])} | {_fmt(_g(res, 'tracker', 'all', key))} | {_fmt(p.get(key), 2)} |")
        for ph in ('active', 'passive'):
            lines.append(f"| mean error, {ph} phase | {_fmt(_g(tr, ph, 'mean_mm'))} | "
                         f"{_fmt(_g(res, 'tracker', ph, 'mean_mm'))} | {_fmt(p.get(f'{ph}_mean_mm'), 2)} |")
        lines.append(f"| X max / X mean | {_fmt(tr['all']['x_max_mm'])} / {_fmt(tr['all']['x_mean_mm'])} | "
                     f"{_fmt(_g(res, 'tracker', 'all', 'x_max_mm'))} / {_fmt(_g(res, 'tracker', 'all', 'x_mean_mm'))} | "
                     f"{_fmt(p.get('x_max_mm'), 2)} / {_fmt(p.get('x_mean_mm'), 2)} |")
    else:
        p = exp.paper if exp else {}
        lines += ['| circle | axis | ours truth mean/max (mm) | ours tracker mean/max (mm) | paper mean/max (mm) |',
                  '| --- | --- | --- | --- | --- |']
        for ph in ('small_circle', 'large_circle'):
            for a in AX:
                pa = _g(p, ph, a)
                lines.append(f"| {ph} | {a} | {_fmt(_g(tr, ph, f'{a}_mean_mm'))}/{_fmt(_g(tr, ph, f'{a}_max_mm'))} | "
                             f"{_fmt(_g(res, 'tracker', ph, f'{a}_mean_mm'))}/{_fmt(_g(res, 'tracker', ph, f'{a}_max_mm'))} | "
                             + (f'{pa[0]:.2f}/{pa[1]:.2f}' if pa else '- (not published)') + ' |')
    return '\n'.join(lines)


def scene_frames(markers, indices) -> dict:
    """{i: specs} for each frame index i: the markers a viewer shows after the recorded MarkerArrays
    0..i (`markers`: the bag's (stamp, serialized MarkerArray) in order; decoded with rclpy)."""
    from rclpy.serialization import deserialize_message
    from visualization_msgs.msg import MarkerArray

    from cdlr_viz.messages import from_marker
    from cdlr_viz.render import MarkerState
    want = sorted(set(indices))
    state, out = MarkerState(), {}
    for i, (_, data) in enumerate(markers[:want[-1] + 1] if want else ()):
        state.apply([from_marker(m) for m in deserialize_message(data, MarkerArray).markers])
        if i in want:
            out[i] = state.current()
    return out


def _snapshot_index(res: dict, markers) -> int:
    """The frame of the snapshot: the first red (e-stop) frame, else the middle of the run."""
    t = np.array([m[0] for m in markers])
    if _g(res, 'stop', 'estop'):
        from rclpy.serialization import deserialize_message
        from visualization_msgs.msg import MarkerArray

        from cdlr_viz.scene import RED
        stop_t = _g(res, 'stop', 'time')
        start = int(np.searchsorted(t, stop_t - 0.5)) if stop_t is not None and math.isfinite(stop_t) else 0
        for i in range(max(0, start), len(markers)):
            arr = deserialize_message(markers[i][1], MarkerArray)
            if any(m.ns == 'frame' and abs(m.color.r - RED[0]) < 1e-6 and m.color.g < 0.1 for m in arr.markers):
                return i
    mid = 0.5 * (np.nanmin(t) + np.nanmax(t))
    return int(np.clip(np.searchsorted(t, mid, side='right') - 1, 0, len(t) - 1))


def _scene_files(res: dict, ser: dict, outdir: str, name: str, animation: bool) -> list[tuple[str, str]]:
    from cdlr_viz import render
    markers = ser.get('markers') or []
    if not markers:
        return []
    files = []
    k = _snapshot_index(res, markers)
    t = markers[k][0]
    fn = f'{name}_scene.png'
    render.snapshot(scene_frames(markers, [k])[k], os.path.join(outdir, fn), f'{name}: t = {t:.2f} s')
    files.append((fn, f'3D scene at t = {t:.2f} s, rendered from the recorded {MARKERS} (what RViz and '
                      'Foxglove show)'))
    if animation and len(markers) > 1:
        step = max(1, int(math.ceil(len(markers) / GIF_FRAMES)))
        idx = list(range(0, len(markers), step))
        frames = scene_frames(markers, idx)
        fn = f'{name}_scene.gif'
        render.animate([(f'{name}: t = {markers[i][0]:.1f} s', frames[i]) for i in idx], os.path.join(outdir, fn),
                       fps=10.0)
        span = markers[idx[-1]][0] - markers[0][0]
        files.append((fn, f'The run from the recorded {MARKERS}: {len(idx)} frames over {span:.1f} s simulated '
                          f'({span / (len(idx) / 10.0):.1f} x real time)'))
    return files


def write_run_report(res: dict, ser: dict, outdir: str, animation: bool = False) -> str:
    os.makedirs(outdir, exist_ok=True)
    name = res.get('name') or os.path.basename(os.path.normpath(res['bag']))
    res = dict(res, name=name)
    plots = _scene_files(res, ser, outdir, name, animation) + _plots(res, ser, outdir, name)
    s = res.get('s_index', {})
    stop = res.get('stop', {})
    md = [f'# {name}', '', headline(res), '',
          f"Bag: `{res['bag']}`; experiment {res['experiment']}; {res['samples']} paired samples, "
          f"{res['sim_time_s']:.2f} s simulated" + (f", {res['wall_s']:.0f} s wall" if res.get('wall_s') else '') + '.', '',
          '## Ours vs the paper', '', _paper_rows(res), '',
          '## Tracking error by source and phase (mm)', '', _error_table(res), '',
          '## Safety', '',
          f"S_index min/mean/max {_fmt(s.get('min'), 4)}/{_fmt(s.get('mean'), 4)}/{_fmt(s.get('max'), 4)} "
          f"(minimum at {_fmt(s.get('t_min'), 2)} s, {s.get('n', 0)} samples).", '']
    if s.get('per_phase'):
        md += ['| phase | S_index min | mean | max |', '| --- | --- | --- | --- |']
        md += [f"| {ph} | {_fmt(v['min'], 4)} | {_fmt(v['mean'], 4)} | {_fmt(v['max'], 4)} |" for ph, v in s['per_phase'].items()]
        md.append('')
    if stop.get('estop'):
        md.append(f"**E-stop**: condition `{stop.get('condition')}` value {stop.get('value')} at t = {_fmt(stop.get('time'), 3)} s"
                  + (f" ({stop.get('detail')})" if stop.get('detail') else '') + '.')
    else:
        md.append('No e-stop.')
    if stop.get('brake'):
        md.append(f"Driver brake: {stop.get('brake_reasons', '')} (t = {_fmt(stop.get('brake_time'), 2)} s).")
    t = res.get('tensions', {})
    if t:
        md += ['', f"Tensions: peak {_fmt(t['max_N'], 1)} N at {_fmt(t['t_max'], 2)} s, minimum {_fmt(t['min_N'], 1)} N at "
               f"{_fmt(t['t_min'], 2)} s (per cable max {', '.join(_fmt(v, 1) for v in t['per_cable_max_N'])} N)."]
    m = res.get('mode')
    if m:
        md += ['', f"Training mode: {m['switches']} switch(es)"
               + (f" at {', '.join(_fmt(x, 2) for x in m['switch_times'])} s" if m['switch_times'] else '') + '.']
        adm = res.get('admittance', {})
        if adm and math.isfinite(adm.get('M_d_z', {}).get('max', math.inf) or math.inf):
            md.append('Admittance ranges: ' + '; '.join(
                f"{p}_{a} {_fmt(adm[f'{p}_{a}']['min'], 0)}..{_fmt(adm[f'{p}_{a}']['max'], 0)}"
                for p in ('M_d', 'B_d', 'K_d') for a in ('z',)) + ' (SI).')
    tr = res.get('trend', {})
    if res['experiment'] == 'e2' and tr:
        md += ['', f"S_use mean on the small circle {_fmt(tr.get('s_small_circle_mean'), 4)}, on the large circle "
               f"{_fmt(tr.get('s_large_circle_mean'), 4)}."]
        for ts, st in tr.get('steps', {}).items():
            md.append(f"- at {ts} s: mean S_index {_fmt(st['before'], 4)} (0.45 s before) -> {_fmt(st['after'], 4)} (after), "
                      f"delta {_fmt(st['delta'], 4)}; transient {_fmt(st['transient'], 5)} = {_fmt(st['ratio'], 2)} x the "
                      f"run's typical {_fmt(tr.get('transient_baseline'), 5)}")
    md += ['', '## Plots', '']
    md += [f'![{c}]({fn})\n\n*{c}*\n' for fn, c in plots]
    path = os.path.join(outdir, f'{name}.md')
    with open(path, 'w', encoding='utf-8') as f:
        f.write('\n'.join(md) + '\n')
    return path


# ---------------------------------------------------------------- summary
def trend_statements(results: dict) -> list[str]:
    """Where we reproduce the papers' trends and where not (computed from the metrics)."""
    out = []
    e1 = {r['label']: r for r in results.values() if r.get('experiment') == 'e1' and r.get('label')}
    fixed = [k for k in ('small', 'medium', 'large') if k in e1]
    if len(fixed) >= 2:
        v = [e1[k]['truth']['all']['rmse_mm'] for k in fixed]
        ok = all(a > b for a, b in zip(v, v[1:]))
        out.append(f"E1 fixed admittances, RMSE {' > '.join(f'{k} {x:.2f}' for k, x in zip(fixed, v))} mm: "
                   + ('**reproduced** (larger admittance, smaller deviation; paper 12.85 > 8.47 > 4.29 mm).' if ok else
                      '**not reproduced** (paper: larger admittance gives smaller deviation).'))
        s = [e1[k]['s_index']['mean'] for k in fixed if 's_index' in e1[k]]
        if s:
            out.append(f"E1 S_index mean across fixed admittances {min(s):.4f}..{max(s):.4f}: "
                       + ('barely changes, as the paper reports.' if (max(s) - min(s)) < 0.1 * max(s)
                          else 'changes by more than 10 %.'))
    if 'variable' in e1:
        r = e1['variable']
        a, p = r['trend']['active_mean_mm'], r['trend']['passive_mean_mm']
        sw = r.get('mode', {})
        out.append(f"E1 variable admittance: {sw.get('switches', 0)} mode switch(es) at "
                   f"{', '.join(f'{x:.2f}' for x in sw.get('switch_times', []))} s (reversal at 7.3 s); "
                   f"mean error active {a:.2f} mm vs passive {p:.2f} mm: "
                   + ('**reproduced** (paper 0.97 < 3.86 mm).' if a < p else
                      '**not reproduced**: the paper has active 0.97 < passive 3.86 mm. In our model the 10 N force '
                      'acts against the much stiffer active-mode admittance (M_d0 30 t, K_d0 10 kN/m) and with the '
                      'more compliant passive one; the deviation is the admittance displacement F/K_d, which is '
                      'governed by the mode bases, not by the sensing/friction effects that dominate the real platform.'))
    if 'none' in e1:
        out.append(f"E1 no admittance: RMSE {e1['none']['truth']['all']['rmse_mm']:.3f} mm vs the paper's 3.87 mm - our "
                   'absolute errors are far smaller everywhere: an ideal rigid model with known parameters, no friction, '
                   'no cable creep or pulley geometry error; only sensor noise, quantisation and latency.')
    e2 = {r['label']: r for r in results.values() if r.get('experiment') == 'e2' and r.get('label')}
    for g, r in sorted(e2.items()):
        tr = r.get('trend', {})
        stop = r.get('stop', {})
        sm, lg = tr.get('s_small_circle_mean'), tr.get('s_large_circle_mean')
        txt = f"E2 group {g} ({r['sim_time_s']:.1f} s)"
        if sm is not None and lg is not None and math.isfinite(sm) and math.isfinite(lg):
            txt += (f": S_use small circle {sm:.4f} vs large {lg:.4f} - "
                    + ('higher on the small circle (**reproduced**)' if sm > lg else 'not higher on the small circle (**not reproduced**)'))
        elif sm is not None and math.isfinite(sm):
            txt += f": S_use small circle {sm:.4f} (large circle not reached)"

        steps = tr.get('steps', {})
        if steps:
            txt += '; steps ' + ', '.join(
                f"{ts} s: mean {st['delta']:+.4f}, transient {st['ratio']:.1f}x typical"
                + (' (jump)' if st['ratio'] > 1.5 else ' (no distinct jump)')
                for ts, st in steps.items())
        if stop.get('estop'):
            txt += (f"; **e-stop at {stop.get('time', float('nan')):.2f} s** ({stop.get('condition')} = {stop.get('value')})"
                    ' - under the physical elastic-element sign the stretched springs make the start of the large circle '
                    'nearly infeasible (S_index < S*); the paper (other sign convention) ran it through')
        out.append(txt + '.')
        sc, lc = _g(r, 'truth', 'small_circle', 'mean_mm'), _g(r, 'truth', 'large_circle', 'mean_mm')
        if sc is not None and lc is not None and not stop.get('estop'):
            out.append(f"E2 group {g}: mean error small circle {sc:.3f} mm vs large {lc:.3f} mm - "
                       + ('smaller on the small circle (**reproduced**).' if sc < lc else 'not smaller on the small circle (**not reproduced**).'))
    if 'A' in e2 and 'B' in e2:
        a, b = e2['A']['s_index']['mean'], e2['B']['s_index']['mean']
        out.append(f"E2 S_index mean group B {b:.4f} vs A {a:.4f}: " + (
            'B lower than A (**reproduced**).' if b < a else
            'B not lower than A (**not reproduced**): with the physical elastic-element sign the stiffer/pretensioned '
            'group B raises the minimum tension (README safety analysis: max T^P_min 90.4 N for B vs 70.4 N for A); '
            'under the paper\'s sign (`--elastic-sign paper`) the order reverses as published.'))
        ea, eb = e2['A']['truth']['all']['mean_mm'], e2['B']['truth']['all']['mean_mm']
        out.append(f"E2 mean error group B {eb:.3f} mm vs A {ea:.3f} mm: "
                   + ('B largest (**reproduced**).' if eb > ea else 'B not larger (**not reproduced**; our position loop '
                                                                     'compensates the spring forces exactly).'))
    return out


def _summary(results: dict, outdir: str, runs=None) -> str:
    md = ['# Reference experiments: summary', '',
          'Every number below is computed from the recorded bag of the run (`experiments analyze` gives the same).',
          'Error "truth" = simulation truth minus desired X_d; "tracker" = optical tracker minus X_d at its stamps.', '']
    failed = [r for r in (runs or []) if r.status != 'done']
    if failed:
        md += ['**Failed runs:** ' + '; '.join(f'{r.exp.name}: {r.error}' for r in failed), '']
    bad = [n for n, r in results.items() if not _g(r, 'integrity', 'ok', default=True)]
    if bad:
        md += ['**Invalid runs (domain collision: another graph published on the same ROS_DOMAIN_ID; '
               'numbers shown but not to be trusted, excluded from the verdicts):** ' + ', '.join(bad), '']
    e1 = [r for r in results.values() if r.get('experiment') == 'e1']
    if e1:
        md += ['## E1 flexion-extension (FSMVA paper)', '',
               '| run | sim s | ours RMSE / mean / max (mm) | ours tracker RMSE / mean (mm) | paper RMSE / mean (mm) | '
               'active / passive mean ours (mm) | paper | S_index min / mean / max | switches | stop |',
               '| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |']
        for r in sorted(e1, key=lambda r: list(catalog.CATALOG).index(r['name']) if r.get('name') in catalog.CATALOG else 99):
            p = catalog.PAPER_E1.get(r.get('label'), {})
            a = r['truth']['all']
            s = r.get('s_index', {})
            md.append(f"| [{r['name']}]({r['name']}.md) | {r['sim_time_s']:.1f} | {_fmt(a['rmse_mm'])} / {_fmt(a['mean_mm'])} / {_fmt(a['max_mm'])} | "
                      f"{_fmt(_g(r, 'tracker', 'all', 'rmse_mm'))} / {_fmt(_g(r, 'tracker', 'all', 'mean_mm'))} | "
                      f"{_fmt(p.get('rmse_mm'), 2)} / {_fmt(p.get('mean_mm'), 2)} | "
                      f"{_fmt(_g(r, 'truth', 'active', 'mean_mm'))} / {_fmt(_g(r, 'truth', 'passive', 'mean_mm'))} | "
                      f"{_fmt(p.get('active_mean_mm'), 2)} / {_fmt(p.get('passive_mean_mm'), 2)} | "
                      f"{_fmt(s.get('min'), 4)} / {_fmt(s.get('mean'), 4)} / {_fmt(s.get('max'), 4)} | "
                      f"{_g(r, 'mode', 'switches', default='-')} | {_stop_txt(r)} |")
        md.append('')
    e2 = [r for r in results.values() if r.get('experiment') == 'e2']
    if e2:
        md += ['## E2 line and circles (BM-CDLR paper)', '',
               '| run | sim s | circle | ours mean/max X, Y, Z (mm) | paper mean/max X, Y, Z (mm) | ours S_use mean / min | stop |',
               '| --- | --- | --- | --- | --- | --- | --- |']
        for r in sorted(e2, key=lambda r: r.get('name', '')):
            p = catalog.PAPER_E2.get(r.get('label'), {})
            for ph, (_a, _b) in (('small_circle', (5, 25)), ('large_circle', (30, 50))):
                tr = _g(r, 'truth', ph)
                ours = ', '.join(f"{_fmt(tr[f'{x}_mean_mm'], 2)}/{_fmt(tr[f'{x}_max_mm'], 2)}" for x in AX) if tr else '- (not reached)'
                pp = ', '.join(f'{p[ph][x][0]:.2f}/{p[ph][x][1]:.2f}' for x in AX) if ph in p else '- (not published)'
                sp = _g(r, 's_index', 'per_phase', ph)
                md.append(f"| [{r['name']}]({r['name']}.md) | {r['sim_time_s']:.1f} | {ph} | {ours} | {pp} | "
                          f"{_fmt(_g(sp, 'mean'), 4)} / {_fmt(_g(sp, 'min'), 4)} | {_stop_txt(r)} |")
        md += ['', 'S_use at the path changes (delta = mean over 0.45 s after minus before; transient = jump size '
               'relative to the run\'s typical fluctuation, > 1.5 counted as a jump):', '',
               '| run | 5 s delta / transient | 25 s | 30 s |', '| --- | --- | --- | --- |']
        for r in sorted(e2, key=lambda r: r.get('name', '')):
            st = _g(r, 'trend', 'steps', default={})
            md.append(f"| {r['name']} | " + ' | '.join(
                f"{_fmt(_g(st, f'{ts:g}', 'delta'), 4)} / {_fmt(_g(st, f'{ts:g}', 'ratio'), 1)}x" for ts in E2_STEP_TIMES) + ' |')
        md.append('')
    md += ['## Where we reproduce the papers and where not', '']
    md += [f'- {s}' for s in trend_statements({n: r for n, r in results.items() if n not in bad})]
    md += ['', 'Why the absolute numbers differ: the simulation is an ideal rigid-cable point-mass model with exactly '
           'known parameters; the controller\'s model equals the plant, so only sensor noise, encoder quantisation, '
           'tracker latency and the admittance displacement remain. The paper\'s errors come from the physical '
           'platform (friction, cable elasticity and creep, pulley geometry, calibration). Compare trends, not digits.', '']
    path = os.path.join(outdir, 'summary.md')
    with open(path, 'w', encoding='utf-8') as f:
        f.write('\n'.join(md) + '\n')
    return path


def _stop_txt(r):
    st = r.get('stop', {})
    if st.get('estop'):
        return f"e-stop {st.get('condition', '')} at {_fmt(st.get('time'), 2)} s"
    if st.get('brake'):
        return f"brake ({st.get('brake_reasons', '')})"
    return 'no'


def write_reports(out: str, runs=None, reanalyze: bool = False, animation: bool = True) -> str:
    """Per-run reports (re-reading each bag for the plots) and the summary, in out/report/.

    reanalyze: recompute each metrics/NAME.json from its bag first (keeping name, label, wall_s).
    animation: False skips the GIFs (the slowest part of a report, several CPU seconds each)."""
    rdir = os.path.join(out, 'report')
    os.makedirs(rdir, exist_ok=True)
    results = {}
    animated = _animated(out, runs) if animation else set()
    for fn in sorted(glob.glob(os.path.join(out, 'metrics', '*.json'))):
        with open(fn, encoding='utf-8') as f:
            res = json.load(f)
        name = res.get('name') or os.path.splitext(os.path.basename(fn))[0]
        if runs is not None and name not in {r.exp.name for r in runs if r.status == 'done'}:
            continue
        bag = os.path.join(out, 'bags', name)
        md = os.path.join(rdir, f'{name}.md')
        if not reanalyze and os.path.exists(md) and os.path.getmtime(md) >= os.path.getmtime(fn):
            results[name] = _denull(res)      # report up to date: only the summary needs it
            continue
        try:
            if reanalyze:
                new, ser = analyze_bag(bag, res['experiment'], with_series=True)
                for k in ('name', 'label', 'wall_s', 'requested_duration_s'):
                    if k in res:
                        new[k] = res[k]
                res = json.loads(json.dumps(sanitize(new)))
                with open(fn, 'w', encoding='utf-8') as f:
                    json.dump(res, f, indent=1)
            else:
                _, ser = analyze_bag(bag, res['experiment'], with_series=True)
            res = _denull(res)
            results[name] = res
            write_run_report(res, ser, rdir, animation=name in animated)
        except Exception as exc:   # noqa: BLE001 - a broken plot must not lose the summary
            print(f'report {name}: {exc}')
    return _summary(results, rdir, runs)


def _animated(out: str, runs=None) -> set:
    """The runs that get a GIF: ANIMATED where present, else the first E1 and the first E2 run."""
    names = []
    for fn in sorted(glob.glob(os.path.join(out, 'metrics', '*.json'))):
        name = os.path.splitext(os.path.basename(fn))[0]
        if runs is None or name in {r.exp.name for r in runs if r.status == 'done'}:
            names.append(name)
    order = list(catalog.CATALOG)
    names.sort(key=lambda n: order.index(n) if n in order else len(order))
    chosen = set()
    for kind, preferred in (('e1', ANIMATED[0]), ('e2', ANIMATED[1])):
        of_kind = [n for n in names if (catalog.CATALOG[n].kind if n in catalog.CATALOG else n[:2]) == kind]
        if of_kind:
            chosen.add(preferred if preferred in of_kind else of_kind[0])
    return chosen


def _denull(o):
    if isinstance(o, dict):
        return {k: _denull(v) for k, v in o.items()}
    if isinstance(o, list):
        return [_denull(v) for v in o]
    return float('nan') if o is None else o


__all__ = ['write_reports', 'write_run_report', 'headline', 'trend_statements', 'sanitize']
