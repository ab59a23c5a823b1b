"""``experiments``: run the reference experiments through the real graph, analyse the bags, report.

    experiments run [NAME ...|all|e1|e2] --out DIR [--duration-scale F] [--quick] [--jobs 1|2] [--separate]
                    [--no-animation]
    experiments analyze BAG_DIR [--experiment e1|e2] [--json F] [--report DIR]
    experiments report DIR [--reanalyze] [--no-animation]   # (re)write the reports from DIR/metrics/*.json and the bags
    experiments list

``run`` starts, per experiment, the graph launcher (``cdlr_bringup graph SESSION --record``) as a
subprocess in its own ROS_DOMAIN_ID (LOCALHOST discovery), lockstep simulated time, one bag per
run in DIR/bags/NAME; then every metric is computed from that bag by the same code as
``analyze`` (:mod:`.analysis`), written to DIR/metrics/NAME.json, and reported in
DIR/report/NAME.md (+ PNG plots) and DIR/report/summary.md.  A failed run is reported and the
others go on; the exit code is 1 if any run failed.  Progress (runs, simulated time) comes from
the driver's diagnostics (rc.DRIVER_DIAGNOSTICS, 10 Hz, ``sim_time``).
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import threading
import time

from . import catalog
from .analysis import AnalysisError, analyze_bag, sanitize

QUICK_DURATION = {'e1': 3.0, 'e2': 6.0}
# Lockstep runs on a shared machine: the supervisor's sensor watchdog and the driver's lockstep
# heartbeat wait are in WALL seconds while simulated time stands still between steps; at their
# defaults (0.1 s, 0.5 s) a loaded machine trips them (seen: e2_groupA 'stale_encoders' at 26.9 s
# under load 11 on 2 cores).  Relaxed like cdlr_experiments.fault_benchmark; --strict-timeouts keeps the
# defaults.  Index-based stops (S_index < S*) and every hard limit are unchanged.
LOCKSTEP_SETS = ('cdlr_safety_supervisor.sensor_timeout=2.0', 'cdlr_driver.lockstep_wait_timeout=2.0')


def graph_executable() -> str:
    from cdlr_bringup.session import resolve_executable
    return resolve_executable('cdlr_bringup', 'graph')


class _Progress:
    """Simulated time of a running graph, from the driver's diagnostics (own rclpy context)."""

    def __init__(self, domain_id: int):
        self.sim_time = 0.0
        self.busy = None          # True: our namespace's topics already on this domain before our graph started
        self._ready = threading.Event()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, args=(domain_id,), daemon=True)
        self._thread.start()

    def _run(self, domain_id):
        try:
            import rclpy
            from diagnostic_msgs.msg import DiagnosticArray
            from rclpy.executors import SingleThreadedExecutor

            import cdlr_common as rc
            ctx = rclpy.Context()
            rclpy.init(context=ctx, domain_id=domain_id)
            node = rclpy.create_node(f'cdlr_experiments_progress_{domain_id}', context=ctx)

            def cb(msg):
                for st in msg.status:
                    for kv in st.values:
                        if kv.key == 'sim_time':
                            try:
                                self.sim_time = float(kv.value)
                            except ValueError:
                                pass
            node.create_subscription(DiagnosticArray, rc.DRIVER_DIAGNOSTICS, cb, 10)
            ex = SingleThreadedExecutor(context=ctx)
            ex.add_node(node)
            t0 = time.monotonic()
            while time.monotonic() - t0 < 1.5 and not self._stop.is_set():
                ex.spin_once(timeout_sec=0.1)
            # another graph on this domain: a topic of our namespace someone publishes (our own
            # subscription is in the graph too, so a topic name alone would always count as busy)
            self.busy = any(n.startswith(rc.NS + '/') and node.count_publishers(n) > 0
                            for n, _ in node.get_topic_names_and_types())
            self._ready.set()
            while not self._stop.is_set():
                ex.spin_once(timeout_sec=0.2)
            ex.shutdown()
            node.destroy_node()
            ctx.try_shutdown()
        except Exception:   # noqa: BLE001 - progress is cosmetic; the run goes on without it
            pass
        finally:
            self._ready.set()

    def domain_busy(self, timeout: float = 10.0) -> bool:
        self._ready.wait(timeout)
        return bool(self.busy)

    def close(self):
        self._stop.set()
        self._thread.join(timeout=5)


class Run:
    def __init__(self, exp: catalog.Experiment, out: str, duration: float, domain_id: int,
                 extra_sets: tuple = LOCKSTEP_SETS, preset: str | None = 'ideal', compose: bool = True):
        self.exp, self.out, self.duration, self.domain_id = exp, out, duration, domain_id
        self.preset = preset
        self.compose = compose
        self.extra_sets = tuple(extra_sets)
        self.bag = os.path.join(out, 'bags', exp.name)
        self.log = os.path.join(out, 'logs', exp.name + '.log')
        self.status = 'pending'
        self.error = ''
        self.wall = 0.0
        self.metrics = None
        self.progress = None

    def command(self) -> list:
        cmd = [graph_executable(), catalog.session_path(self.exp), '--duration', f'{self.duration:g}',
               '--record', self.bag, '--quiet',
               '--summary-json', os.path.join(self.out, 'logs', self.exp.name + '.summary.json')]
        if self.preset:
            cmd += ['--preset', self.preset]
        if self.compose:    # lockstep: the same bag as separate processes (test_compose.py), one process is faster
            cmd += ['--compose']
        for s in (*self.extra_sets, *self.exp.sets):
            cmd += ['--set', s]
        return cmd

    def execute(self) -> None:
        from cdlr_bringup.testing import ros_env
        self.status = 'running'
        t0 = time.monotonic()
        os.makedirs(os.path.dirname(self.log), exist_ok=True)
        os.makedirs(os.path.dirname(self.bag), exist_ok=True)
        if os.path.exists(self.bag):
            shutil.rmtree(self.bag)
        self.progress = _Progress(self.domain_id)
        for _ in range(5):     # another graph (a teammate's test) on this domain would mix into our bag
            if not self.progress.domain_busy():
                break
            self.progress.close()
            self.domain_id = _domain_ids(1)[0]
            self.progress = _Progress(self.domain_id)
        try:
            with open(self.log, 'w', encoding='utf-8') as logf:
                proc = subprocess.run(self.command(), env=ros_env(self.domain_id), stdout=logf,
                                      stderr=subprocess.STDOUT, timeout=30 * self.duration + 180)
            if proc.returncode != 0:
                raise RuntimeError(f'graph exited with code {proc.returncode} (log: {self.log})')
            self.status = 'analysing'
            self.metrics = analyze_bag(self.bag, self.exp.kind)
            self.metrics.update(name=self.exp.name, label=self.exp.label, requested_duration_s=self.duration)
            self.status = 'done'
        except subprocess.TimeoutExpired:
            self.status, self.error = 'failed', f'timed out (log: {self.log})'
        except (RuntimeError, AnalysisError, OSError) as exc:
            self.status, self.error = 'failed', str(exc)
        finally:
            self.progress.close()
            self.wall = time.monotonic() - t0
        if self.metrics is not None:
            self.metrics['wall_s'] = self.wall
            os.makedirs(os.path.join(self.out, 'metrics'), exist_ok=True)
            with open(os.path.join(self.out, 'metrics', self.exp.name + '.json'), 'w', encoding='utf-8') as f:
                json.dump(sanitize(self.metrics), f, indent=1)

    def line(self) -> str:
        if self.status == 'running' and self.progress:
            return f'{self.exp.name} {self.progress.sim_time:5.1f}/{self.duration:g} s'
        return f'{self.exp.name} {self.status}'


def _stop_text(stop: dict) -> str:
    return f", STOP {stop.get('condition', '')} at {stop.get('time', float('nan')):.2f} s" if stop['estop'] else ''


def _domain_ids(n):
    from cdlr_bag.domains import allocate_domain_id
    return [allocate_domain_id() for _ in range(n)]


def run_experiments(exps, out: str, duration_scale: float = 1.0, quick: bool = False, jobs: int = 1,
                    report: bool = True, stream=sys.stdout, durations: dict | None = None,
                    strict_timeouts: bool = False, preset: str | None = 'ideal', compose: bool = True,
                    animation: bool = True) -> list[Run]:
    """Run, analyse and report; returns the Run objects (status, metrics, error).

    compose: supervisor, controller and driver in one process (`graph --compose`; lockstep gives the same
    results as separate processes, docs/sessions.md); False: each its own process.

    preset: the true robot and patient of every run (cdlr_sim.presets; default ideal: the catalog
    reproduces the papers' set-ups as documented in docs/experiments.md; None: each session's own).

    animation: False writes the reports without their GIFs.
    """
    os.makedirs(out, exist_ok=True)
    runs = []
    ids = _domain_ids(len(exps))
    for exp, dom in zip(exps, ids):
        dur = exp.duration * duration_scale
        if quick:
            dur = min(dur, QUICK_DURATION[exp.kind])
        if durations and exp.name in durations:
            dur = durations[exp.name]
        runs.append(Run(exp, out, dur, dom, () if strict_timeouts else LOCKSTEP_SETS, preset=preset,
                        compose=compose))
    jobs = max(1, min(2, jobs))
    pending = list(runs)
    active: list = []
    t0 = time.monotonic()
    tty = hasattr(stream, 'isatty') and stream.isatty()
    last_print = 0.0
    while pending or active:
        while pending and len(active) < jobs:
            r = pending.pop(0)
            th = threading.Thread(target=r.execute, daemon=True)
            th.start()
            active.append((r, th))
        for r, th in list(active):
            if not th.is_alive():
                active.remove((r, th))
                done = sum(1 for x in runs if x.status in ('done', 'failed'))
                msg = (f'[{done}/{len(runs)}] {r.exp.name}: {r.status} in {r.wall:.0f} s wall'
                       + (f' - {r.error}' if r.error else
                          f" - RMSE {r.metrics['truth']['all']['rmse_mm']:.3f} mm, "
                          f"S_index min {r.metrics.get('s_index', {}).get('min', float('nan')):.4f}"
                          + _stop_text(r.metrics['stop'])))
                print(('\r' if tty else '') + msg + ' ' * 20, file=stream, flush=True)
        now = time.monotonic()
        if active and (tty or now - last_print > 10):
            done = sum(1 for x in runs if x.status in ('done', 'failed'))
            sim_done = sum(x.duration for x in runs if x.status in ('done', 'failed'))
            sim_now = sim_done + sum(min(r.progress.sim_time, r.duration) if r.progress else 0 for r, _ in active)
            total = sum(x.duration for x in runs)
            frac = sim_now / total if total else 1
            bar = '#' * int(20 * frac) + '-' * (20 - int(20 * frac))
            text = (f'[{bar}] runs {done}/{len(runs)}  sim {sim_now:6.1f}/{total:g} s  wall {now - t0:5.0f} s  | '
                    + ' | '.join(r.line() for r, _ in active))
            print(('\r' + text) if tty else text, end='' if tty else '\n', file=stream, flush=True)
            last_print = now
        time.sleep(0.5)
    if tty:
        print(file=stream)
    if report:
        from .report import write_reports
        path = write_reports(out, runs=runs, animation=animation)
        print(f'reports: {path}', file=stream)
    return runs


def _cmd_run(args) -> int:
    try:
        exps = catalog.resolve(args.names)
    except KeyError as exc:
        print(f'experiments: {exc.args[0]}', file=sys.stderr)
        return 2
    runs = run_experiments(exps, args.out, args.duration_scale, args.quick, args.jobs, report=not args.no_report,
                           strict_timeouts=args.strict_timeouts, preset=args.preset or None,
                           compose=not args.separate, animation=not args.no_animation)
    failed = [r for r in runs if r.status != 'done']
    for r in failed:
        print(f'FAILED {r.exp.name}: {r.error}', file=sys.stderr)
    return 1 if failed else 0


def _cmd_analyze(args) -> int:
    try:
        res, ser = analyze_bag(args.bag, args.experiment, with_series=True)
    except AnalysisError as exc:
        print(f'experiments analyze: {exc}', file=sys.stderr)
        return 1
    res['name'] = os.path.basename(os.path.normpath(args.bag))
    text = json.dumps(sanitize(res), indent=1)
    if args.json:
        with open(args.json, 'w', encoding='utf-8') as f:
            f.write(text)
    if args.report:
        from .report import write_run_report
        print(f"report: {write_run_report(res, ser, args.report, animation=True)}")
    from .report import headline
    print(headline(res))
    if not args.json and not args.report:
        print(text)
    return 0


def _cmd_report(args) -> int:
    from .report import write_reports
    print(f'reports: {write_reports(args.dir, reanalyze=args.reanalyze, animation=not args.no_animation)}')
    return 0


def _cmd_list(args) -> int:
    for e in catalog.CATALOG.values():
        print(f'{e.name:14s} {e.duration:5.1f} s  {e.session} {" ".join(e.sets)}  - {e.description}')
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='experiments', description=__doc__.split('\n\n')[0])
    sub = ap.add_subparsers(dest='cmd', required=True)
    p = sub.add_parser('run', help='run experiments through the real graph, analyse, report')
    p.add_argument('names', nargs='*', default=['all'], help='experiment names, e1, e2 or all (default)')
    p.add_argument('--out', required=True, help='output directory (bags/, metrics/, report/, logs/)')
    p.add_argument('--duration-scale', type=float, default=1.0, help='scale every duration (e.g. 0.2)')
    p.add_argument('--quick', action='store_true', help=f'short runs: at most {QUICK_DURATION} s')
    p.add_argument('--jobs', type=int, default=1, choices=(1, 2), help='runs at a time (2 cores: at most 2)')
    p.add_argument('--no-report', action='store_true', help='skip the Markdown/PNG reports')
    p.add_argument('--no-animation', action='store_true', help='reports without the GIFs (faster)')
    p.add_argument('--preset', default='ideal', choices=('ideal', 'paper', 'realistic', ''),
                   help="true robot and patient of every run (docs/fidelity.md; default ideal, '' = each session's)")
    p.add_argument('--strict-timeouts', action='store_true',
                   help='keep the wall-clock watchdog defaults (sensor_timeout 0.1 s, lockstep_wait_timeout 0.5 s)')
    p.add_argument('--separate', action='store_true',
                   help='each node its own process (default: supervisor, controller and driver composed in one, '
                        'the same results in lockstep: docs/sessions.md)')
    p.set_defaults(func=_cmd_run)
    p = sub.add_parser('analyze', help='metrics of any recorded bag (same code path as run)')
    p.add_argument('bag', help='bag directory (metadata.yaml + .mcap) or .mcap file')
    p.add_argument('--experiment', choices=('e1', 'e2'), help='default: inferred from the reference path')
    p.add_argument('--json', help='write the metrics here')
    p.add_argument('--report', metavar='DIR', help='write a Markdown report with plots into DIR')
    p.set_defaults(func=_cmd_analyze)
    p = sub.add_parser('report', help='(re)write the reports of a run directory')
    p.add_argument('dir')
    p.add_argument('--reanalyze', action='store_true', help='recompute metrics/*.json from the bags first')
    p.add_argument('--no-animation', action='store_true', help='without the GIFs (faster)')
    p.set_defaults(func=_cmd_report)
    p = sub.add_parser('list', help='the catalog')
    p.set_defaults(func=_cmd_list)
    args = ap.parse_args(argv)
    return args.func(args)


if __name__ == '__main__':
    raise SystemExit(main())
