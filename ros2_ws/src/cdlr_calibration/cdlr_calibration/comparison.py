"""The controller comparison on the calibrated robot: nominal vs calibrated model over hardware seeds (issue 18 part 6).

    python -m cdlr_calibration.comparison --seeds 1 3 11 --cache DIR [--dev 1 3] [--patients ...]
        [--admittances ...] [--duration S] [--json F] [--markdown F] [--workers 1] [--calibrated SEED=FILE ...]

E1 on the realistic true robot of each hardware seed (in-process, cdlr_experiments.closed_loop;
sensor seed = hardware seed), for every patient x admittance x model: the controller and the
S_index evaluator (readings corrected by the model's load cells) on the nominal robot file and
on the one calibrated for that seed, the plant the same true robot. The calibrated model is the
in-process calibration of cdlr_calibration.seeds (the default excitation on that true robot,
cached in DIR as seed_N.npz, then the fit), or a robot file given with --calibrated SEED=FILE.

Patients: 'stand_in', the main job's 10 N (cdlr_sim.patient.ConstantForce((0, 0, -10)), the
controller's parameters as the main job's: no force tare), and the leg models of
cdlr_experiments.patient_study (PATIENTS, its controller parameters: force_tare_time 0.2 s).
The per-run metrics are patient_study.run_metrics (tracking against X_d, cuff force, mode
switches, S_index range, the supervisor's stop: reported, not executed), and here how long its
causes last: the share of the S_index samples below S* and of the control periods with a cable
below 1 N true tension, and whether a cause is met after the first START_S = 0.1 s (the
patient's load lands on the cuff at t = 0, a start transient of the in-process harness).
The table gives mean +- SD over the seeds; the JSON every run.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time

import numpy as np

from cdlr_experiments.patient_study import ADMITTANCES
from cdlr_experiments.patient_study import PATIENTS as LEG_PATIENTS

STAND_IN = 'stand_in'
PATIENTS = (STAND_IN,) + tuple(LEG_PATIENTS)
MODELS = ('nominal', 'calibrated')
STAND_IN_FORCE = (0.0, 0.0, -10.0)
FIXED = ('small', 'medium', 'large')
SLACK_N = 1.0             # N: a slack cable, as patient_study.run_metrics judges it
START_S = 0.1             # s: the start transient (the patient's load landing on the cuff at t = 0)


def calibrated_models(seeds, cache: str | None, files: dict | None = None, log=None) -> dict:
    """seed -> {'config': the calibrated robot's dict, 'source': ..., 'validation_mm': (nominal, calibrated)}."""
    from cdlr_model.config import default_config, load_config

    from .output import calibrated_config_dict
    from .pipeline import calibrate_recording
    from .seeds import recording_for
    config, files, out = default_config(), dict(files or {}), {}
    for s in seeds:
        if s in files:
            out[s] = {'config': load_config(files[s]).to_dict(), 'source': f'robot file {files[s]}',
                      'validation_mm': None}
            continue
        t0 = time.perf_counter()
        fit = calibrate_recording(recording_for(s, cache, config), config)
        v = fit.validation
        out[s] = {'config': calibrated_config_dict(config, fit), 'source': 'in-process calibration (seeds.py)',
                  'validation_mm': (v['nominal']['position_rms'] * 1e3, v['calibrated']['position_rms'] * 1e3)
                  if v else None}
        if log:
            log(f'seed {s}: calibrated in {time.perf_counter() - t0:.0f} s')
    return out


def run_spec(spec: dict) -> dict:
    """One E1 run: spec has seed, model ('nominal' / 'calibrated'), config (the calibrated dict or None),
    patient, admittance, duration."""
    out = {k: spec[k] for k in ('seed', 'model', 'patient', 'admittance')}
    out.update(status='ok', reason='')
    t0 = time.perf_counter()
    try:
        from cdlr_experiments.closed_loop import run_closed_loop
        from cdlr_experiments.patient_study import controller_params, make_patient, run_metrics
        from cdlr_model.config import config_from_dict, default_config
        from cdlr_sim.patient import ConstantForce

        from .seeds import _s_index_on
        nominal = default_config()
        model = nominal if spec['config'] is None else config_from_dict(spec['config'])
        if spec['patient'] == STAND_IN:
            leg, patient, params = None, ConstantForce(STAND_IN_FORCE), {'admittance.mode': spec['admittance']}
        else:
            leg = patient = make_patient(spec['patient'])
            params = controller_params(spec['admittance'])
        res = run_closed_loop('e1', params, duration=spec['duration'], config=model, plant_config=nominal,
                              hardware='realistic', hardware_seed=spec['seed'], seed=spec['seed'],
                              patient=patient, s_index=_s_index_on(model))
        out.update(run_metrics(res, model.estop_threshold, leg))
        out['would_stop'] = out['stops'] != 'no'
        judged = np.isfinite(res.S_index)      # how long the stop's causes last (run_metrics: whether at all)
        out['below_s_star_fraction'] = float(np.mean(res.S_index[judged] < model.estop_threshold))
        out['slack_fraction'] = float(np.mean(res.tensions_min < SLACK_N))
        out['slack_fraction_per_cable'] = [float(v) for v in np.mean(res.tensions < SLACK_N, axis=0)]
        cause = (judged & (res.S_index < model.estop_threshold)) | (res.tensions_min < SLACK_N)
        k = np.flatnonzero(cause)
        out['first_stop_s'] = float(res.t[k[0]]) if k.size else None
        k = np.flatnonzero(cause & (res.t >= START_S))
        out['first_stop_after_start_s'] = float(res.t[k[0]]) if k.size else None
    except Exception as exc:          # noqa: BLE001
        out.update(status='failed', reason=f'{type(exc).__name__}: {exc}')
    out['wall_s'] = time.perf_counter() - t0
    print(f"seed {out['seed']} {out['patient']} {out['admittance']} {out['model']}: "
          f"{'RMSE %.2f mm' % out['rmse_mm'] if out['status'] == 'ok' else out['reason']} "
          f"({out['wall_s']:.0f} s)", file=sys.stderr, flush=True)
    return out


def specs_for(seeds, models: dict, patients, admittances, duration) -> list[dict]:
    return [{'seed': s, 'model': m, 'config': models[s]['config'] if m == 'calibrated' else None,
             'patient': p, 'admittance': a, 'duration': duration}
            for s in seeds for p in patients for a in admittances for m in MODELS]


# ---------------------------------------------------------------------------- the tables
def _index(runs) -> dict:
    return {(r['seed'], r['patient'], r['admittance'], r['model']): r for r in runs if r['status'] == 'ok'}


def _ms(values, fmt='.2f') -> str:
    v = [x for x in values if x is not None and not (isinstance(x, float) and math.isnan(x))]
    if not v:
        return '-'
    if len(v) == 1:
        return format(v[0], fmt)
    return f'{np.mean(v):{fmt}} +- {np.std(v, ddof=1):{fmt}}'


def _pct(fractions) -> str:
    return _ms([100.0 * x for x in fractions], '.0f')


def _after_start(row) -> str:
    """Seeds that would stop after the start transient, and the range of the first such time."""
    t = [x for x in row['first_stop_after_start_s'] if x is not None]
    text = f"{row['would_stop_after_start']}/{len(row['seeds'])}"
    if t:
        text += f' ({min(t):.2f} s)' if min(t) == max(t) else f' ({min(t):.2f}-{max(t):.2f} s)'
    return text


def _switches(row) -> str:
    """The number of mode switches per seed and the range of the first one's time."""
    text = ', '.join(str(k) for k in row['mode_switches']) or '-'
    first = [x for x in row['first_switch_s'] if x is not None]
    if not first:
        return text
    span = f'{first[0]:.2f}' if min(first) == max(first) else f'{min(first):.2f}-{max(first):.2f}'
    return f'{text} (first {span} s)'


def summary_rows(runs, seeds, patients, admittances) -> list[dict]:
    """Per patient x admittance x model: the metrics over the seeds (lists, in the order of seeds)."""
    ix, rows = _index(runs), []
    for p in patients:
        for a in admittances:
            for m in MODELS:
                rs = [ix.get((s, p, a, m)) for s in seeds]
                ok = [r for r in rs if r]
                row = {'patient': p, 'admittance': a, 'model': m, 'seeds': [s for s, r in zip(seeds, rs) if r]}
                for k in ('rmse_mm', 'mean_mm', 'max_mm', 'active_mean_mm', 'passive_mean_mm', 'force_rms_N',
                          'force_peak_N', 'F_hat_rms_N', 's_index_min', 's_index_max', 'min_tension_N',
                          'below_s_star_fraction', 'slack_fraction'):
                    row[k] = [r[k] for r in ok]
                row['would_stop'] = sum(r['would_stop'] for r in ok)
                row['would_stop_after_start'] = sum(r['first_stop_after_start_s'] is not None for r in ok)
                row['first_stop_after_start_s'] = [r['first_stop_after_start_s'] for r in ok]
                row['mode_switches'] = [len(r['mode_switches_s']) for r in ok]
                row['first_switch_s'] = [r['mode_switches_s'][0] if r['mode_switches_s'] else None for r in ok]
                rows.append(row)
    return rows


QUESTIONS = ('paper_order', 'reversed_order', 'all_admittances_below_none', 'variable_below_none',
             'variable_below_best_fixed', 'variable_active_below_passive')


def _answers(r: dict, asks: dict) -> dict:
    """The QUESTIONS asked (asks[q]) of one seed's runs r (admittance -> run), as 0 / 1."""
    e = {a: x['rmse_mm'] for a, x in r.items()}
    out = {}
    if asks['paper_order']:
        out['paper_order'] = e['small'] > e['medium'] > e['large']
        out['reversed_order'] = e['small'] < e['medium'] < e['large']
    if asks['all_admittances_below_none']:
        out['all_admittances_below_none'] = all(v < e['none'] for a, v in e.items() if a != 'none')
    if asks['variable_below_none']:
        out['variable_below_none'] = e['variable'] < e['none']
    if asks['variable_below_best_fixed']:
        out['variable_below_best_fixed'] = e['variable'] < min(e[a] for a in FIXED)
    if asks['variable_active_below_passive']:
        out['variable_active_below_passive'] = r['variable']['active_mean_mm'] < r['variable']['passive_mean_mm']
    return {q: int(bool(v)) for q, v in out.items()}


def findings(runs, seeds, patients, admittances) -> list[dict]:
    """Per patient x model, counted over the seeds: the questions fidelity.md's uncalibrated table answered.

    A question whose admittances were not run is None; 'seeds' counts the seeds with every admittance run."""
    ix, out, adm = _index(runs), [], set(admittances)
    asks = {'paper_order': set(FIXED) <= adm, 'reversed_order': set(FIXED) <= adm,
            'all_admittances_below_none': 'none' in adm and len(adm) > 1,
            'variable_below_none': {'none', 'variable'} <= adm,
            'variable_below_best_fixed': {'variable', *FIXED} <= adm,
            'variable_active_below_passive': 'variable' in adm}
    for p in patients:
        for m in MODELS:
            f = {'patient': p, 'model': m, 'seeds': 0, 'runs': 0, 'would_stop': 0, 'best': []}
            f.update({q: 0 if asks[q] else None for q in QUESTIONS})
            for s in seeds:
                r = {a: ix[(s, p, a, m)] for a in admittances if (s, p, a, m) in ix}
                f['runs'] += len(r)
                f['would_stop'] += sum(x['would_stop'] for x in r.values())
                if len(r) != len(admittances):
                    continue
                f['seeds'] += 1
                e = {a: x['rmse_mm'] for a, x in r.items()}
                f['best'].append(min(e, key=e.get))
                for q, yes in _answers(r, asks).items():
                    f[q] += yes
            out.append(f)
    return out


def markdown(runs, seeds, patients, admittances, models: dict, meta: dict, dev=()) -> str:
    dev = set(dev)
    L = [f"E1 ({meta['duration']:g} s) on the realistic true robot, hardware seeds "
         f"{', '.join(str(s) + (' (seen in development)' if s in dev else '') for s in seeds)}; "
         f"mean +- SD over the {len(seeds)} seeds (sample SD); the controller and the S_index evaluator on "
         'the nominal robot file and on the calibrated one of each seed, the plant the true robot.', '',
         '| patient | admittance | RMSE nominal (mm) | RMSE calibrated (mm) | mean active / passive, nominal (mm) | '
         'mean active / passive, calibrated (mm) | cuff force RMS nominal / calibrated (N) | '
         'S_index min nominal / calibrated | time below S* nominal / calibrated (%) | '
         'a cable slack nominal / calibrated (% of time) | would stop (seeds) nominal / calibrated | '
         f'after the first {START_S:g} s: would stop (seeds), first at (s), nominal / calibrated | '
         'mode switches per seed: nominal / calibrated |', '|' + ' --- |' * 13]
    rows = summary_rows(runs, seeds, patients, admittances)
    by = {(r['patient'], r['admittance'], r['model']): r for r in rows}
    for p in patients:
        for a in admittances:
            n, c = by[(p, a, 'nominal')], by[(p, a, 'calibrated')]
            if not n['seeds'] and not c['seeds']:
                L.append(f'| {p} | {a} | FAILED |' + ' |' * 10)
                continue
            sw = ' / '.join(_switches(r) for r in (n, c))
            L.append(f"| {p} | {a} | {_ms(n['rmse_mm'])} | {_ms(c['rmse_mm'])} | {_ms(n['active_mean_mm'])} / "
                     f"{_ms(n['passive_mean_mm'])} | {_ms(c['active_mean_mm'])} / {_ms(c['passive_mean_mm'])} | "
                     f"{_ms(n['force_rms_N'], '.1f')} / {_ms(c['force_rms_N'], '.1f')} | "
                     f"{_ms(n['s_index_min'], '.4f')} / {_ms(c['s_index_min'], '.4f')} | "
                     f"{_pct(n['below_s_star_fraction'])} / {_pct(c['below_s_star_fraction'])} | "
                     f"{_pct(n['slack_fraction'])} / {_pct(c['slack_fraction'])} | "
                     f"{n['would_stop']}/{len(n['seeds'])} / {c['would_stop']}/{len(c['seeds'])} | "
                     f"{_after_start(n)} / {_after_start(c)} | {sw} |")
    L += ['', f'Counted over the {len(seeds)} seeds (RMSE against X_d; "paper order": small > medium > large):', '',
          '| patient | model | paper order | reversed order | every admittance below none | variable below none | '
          'variable below the best fixed | variable: active mean below passive | best admittance per seed | '
          'runs that would stop |', '|' + ' --- |' * 10]
    for f in findings(runs, seeds, patients, admittances):
        cells = ' | '.join('-' if f[q] is None else f"{f[q]}/{f['seeds']}" for q in QUESTIONS)
        L.append(f"| {f['patient']} | {f['model']} | {cells} | {', '.join(f['best']) or '-'} | "
                 f"{f['would_stop']}/{f['runs']} |")
    ix = _index(runs)
    L += ['', 'RMSE (mm) per seed, nominal -> calibrated:', '',
          '| hardware seed | seen in development | validation poses: encoder RMS nominal -> calibrated (mm) | '
          'patient | ' + ' | '.join(admittances) + ' |', '|' + ' --- |' * (4 + len(admittances))]
    for s in seeds:
        v = models[s]['validation_mm']
        vtxt = f'{v[0]:.2f} -> {v[1]:.3f}' if v else models[s]['source']
        for p in patients:
            cells = []
            for a in admittances:
                n, c = ix.get((s, p, a, 'nominal')), ix.get((s, p, a, 'calibrated'))
                cells.append(f"{n['rmse_mm']:.2f} -> {c['rmse_mm']:.2f}" if n and c else 'FAILED')
            L.append(f"| {s} | {'yes' if s in dev else 'no'} | {vtxt} | {p} | " + ' | '.join(cells) + ' |')
    failed = [r for r in runs if r['status'] != 'ok']
    if failed:
        L += ['', 'Failed runs:'] + [f"- seed {r['seed']} {r['patient']} {r['admittance']} {r['model']}: "
                                     f"{r['reason']}" for r in failed]
    return '\n'.join(L) + '\n'


def _seed_file(text: str) -> tuple[int, str]:
    seed, sep, path = text.partition('=')
    if not sep or not path:
        raise argparse.ArgumentTypeError(f'{text!r}: expected SEED=FILE')
    return int(seed), path


def _names(text: str, allowed, what: str) -> list[str]:
    names = [x for x in text.replace(',', ' ').split() if x]
    bad = [x for x in names if x not in allowed]
    if bad or not names:
        raise argparse.ArgumentTypeError(f'{what} {bad or text!r}: choose from {", ".join(allowed)}')
    return names


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='python -m cdlr_calibration.comparison', description=__doc__.split('\n')[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument('--seeds', type=int, nargs='+', required=True, help='hardware seeds')
    ap.add_argument('--dev', type=int, nargs='*', default=[], help='seeds looked at during development')
    ap.add_argument('--cache', default=None, help='directory of the cached excitation recordings (seed_N.npz)')
    ap.add_argument('--patients', nargs='+', default=list(PATIENTS), help=f'from {", ".join(PATIENTS)}')
    ap.add_argument('--admittances', nargs='+', default=list(ADMITTANCES), help=f'from {", ".join(ADMITTANCES)}')
    ap.add_argument('--duration', type=float, default=None, help='simulated s (default the E1 cycle, 14.6 s)')
    ap.add_argument('--calibrated', type=_seed_file, nargs='*', default=[], metavar='SEED=FILE',
                    help='a calibrated robot file for that seed instead of the in-process calibration')
    ap.add_argument('--json', default=None)
    ap.add_argument('--markdown', default=None)
    ap.add_argument('--workers', type=int, default=1)
    args = ap.parse_args(argv)
    try:
        patients = _names(' '.join(args.patients), PATIENTS, 'patients')
        admittances = _names(' '.join(args.admittances), ADMITTANCES, 'admittances')
    except argparse.ArgumentTypeError as exc:
        ap.error(str(exc))
    from cdlr_experiments.parallel import map_tasks

    def log(msg):
        print(msg, file=sys.stderr, flush=True)
    t0 = time.perf_counter()
    models = calibrated_models(args.seeds, args.cache, dict(args.calibrated), log)
    specs = specs_for(args.seeds, models, patients, admittances, args.duration)
    log(f'{len(specs)} runs of E1 on {args.workers} worker(s)')
    runs = map_tasks(run_spec, specs, workers=args.workers)
    meta = {'duration': args.duration if args.duration is not None else 14.6, 'seeds': args.seeds,
            'dev': args.dev, 'patients': patients, 'admittances': admittances, 'workers': args.workers,
            'elapsed_s': time.perf_counter() - t0, 'runs_wall_s': float(sum(r['wall_s'] for r in runs)),
            'calibration': {s: {k: v for k, v in m.items() if k != 'config'} for s, m in models.items()}}
    text = markdown(runs, args.seeds, patients, admittances, models, meta, args.dev)
    print(text)
    if args.markdown:
        with open(args.markdown, 'w', encoding='utf-8') as f:
            f.write(text)
    if args.json:
        with open(args.json, 'w', encoding='utf-8') as f:
            json.dump({'meta': meta, 'runs': runs,
                       'summary': summary_rows(runs, args.seeds, patients, admittances),
                       'findings': findings(runs, args.seeds, patients, admittances)}, f, indent=1, default=str)
    log(f'{len(runs)} runs in {meta["elapsed_s"]:.0f} s')
    return 1 if any(r['status'] != 'ok' for r in runs) else 0


if __name__ == '__main__':
    sys.exit(main())
