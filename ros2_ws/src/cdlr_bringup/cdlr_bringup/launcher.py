"""Start the whole CDLR graph from one session file and stop it cleanly: `ros2 run cdlr_bringup graph`.

Starts each node's installed executable exactly as `ros2 run` resolves it
(ament index prefix + lib/<pkg>/<exe>), passes the session file's node
sections as a standard ROS 2 parameter file, watches the session over DDS
(tracking error against the simulation truth, S_index range, stops) and
prints a summary. A node that exits during start-up or the run stops the
graph: the launcher repeats the node's last output and exits non-zero.

Session files: see cdlr_bringup.session (installed in share/cdlr_bringup/config);
the same file runs with `ros2 launch cdlr_bringup session.launch.py session:=FILE`.
"""
from __future__ import annotations

import argparse
import os
import signal
import sys
import tempfile
import time

from cdlr_bag import transport

from .compose import COMPOSABLE, COMPOSED, compose_arg, compose_commands
from .monitor import SessionMonitor, print_summary, write_summary
from .nodes import NODES, start_order
from .processes import ProcessGroup
from .session import (
    LaunchError,
    apply_overrides,
    check_session,
    load_session,
    prepare_driver,
    prepare_recorder,
    resolve_executable,
    session_path,
    write_params,
)

RECORDER = 'recorder'
EXIT_NODE_FAILED = 1
EXIT_INTERRUPTED = 130


def build_commands(graph: dict, params_file: str) -> list[tuple[str, list[str]]]:
    """(name, argv) of every process of the session, in start order."""
    commands = []
    if graph['record']:
        commands.append((RECORDER, [resolve_executable('cdlr_bag', 'record'), '-o', graph['record'],
                                    *[str(a) for a in graph['record_args']]]))
    for spec in start_order(graph['nodes']):
        commands.append((spec.key, [resolve_executable(spec.package, spec.executable),
                                    '--ros-args', '--params-file', params_file]))
    return commands


def supervise(procs: ProcessGroup, wall_timeout: float, finished: str | None) -> None:
    """Wait until `finished` (the driver) exits with 0; any other exit, or a timeout, is an error."""
    t0 = time.monotonic()
    while True:
        if finished is not None and procs.children[finished].returncode == 0:
            return
        # the driver may end between the line above and this one: its exit 0 is the normal end, not a failure
        failed = procs.exited(expected={finished} if finished is not None else frozenset())
        if failed:
            raise LaunchError('; '.join(c.describe_exit() for c in failed) + '\nstopping the graph')
        if wall_timeout and time.monotonic() - t0 > wall_timeout:
            raise LaunchError(f'the session did not finish within {wall_timeout:.0f} wall seconds; stopping the graph')
        time.sleep(0.05)


def positive_seconds(text: str) -> float:
    """argparse type of --duration: a finite number of seconds > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not a number of seconds') from None
    if not (value > 0 and value < float('inf')):
        raise argparse.ArgumentTypeError(f'{text!r}: expected a finite number of seconds > 0')
    return value


def domain_id_arg(text: str) -> int:
    """argparse type of --domain: a ROS_DOMAIN_ID (0..232 on Linux with Fast DDS's default ports)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not an integer') from None
    if not 0 <= value <= 232:
        raise argparse.ArgumentTypeError(f'{value}: a ROS_DOMAIN_ID is 0..232')
    return value


def choose_domain(requested: int | None, environ=os.environ) -> tuple[int, str]:
    """(ROS_DOMAIN_ID, how it was chosen) of this session.

    --domain N, else an explicitly set ROS_DOMAIN_ID, joins that domain (to watch it with RViz,
    Foxglove or `ros2 topic echo`); otherwise the session takes a domain that no other graph on this
    machine holds (cdlr_bag.domains: a lock file per id, held until this process ends), so two sessions
    started side by side never see each other.
    """
    if requested is not None:
        return requested, '--domain'
    if environ.get('ROS_DOMAIN_ID', '').strip():
        try:
            return domain_id_arg(environ['ROS_DOMAIN_ID'].strip()), 'ROS_DOMAIN_ID'
        except argparse.ArgumentTypeError as exc:
            raise LaunchError(f'ROS_DOMAIN_ID={environ["ROS_DOMAIN_ID"]!r}: {exc}') from None
    from cdlr_bag.domains import allocate_domain_id
    return allocate_domain_id(), 'reserved'


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog='graph', description=__doc__.split('\n\n')[0])
    ap.add_argument('session', help='session YAML file, or the name of an installed one (e.g. e1_none.yaml)')
    ap.add_argument('--duration', type=positive_seconds, help='override graph.duration (s, > 0)')
    ap.add_argument('--domain', type=domain_id_arg, metavar='N',
                    help='join ROS_DOMAIN_ID N (to watch the session); default: $ROS_DOMAIN_ID if set, '
                         'else a domain of this session alone')
    ap.add_argument('--record', metavar='BAG_DIR', help='record the session to this bag directory')
    ap.add_argument('--set', action='append', default=[], metavar='NODE.PARAM=VALUE',
                    help="override a node parameter, e.g. --set cdlr_fsmva.admittance.mode=small ('/**.x=1' for all)")
    ap.add_argument('--summary-json', help='write the summary as JSON here')
    ap.add_argument('--series', metavar='FILE.npz', help='save the collected time series here (NumPy .npz)')
    ap.add_argument('--compose', nargs='?', const=tuple(COMPOSABLE), type=compose_arg, metavar='NODE,NODE',
                    help='lockstep: run these nodes (default supervisor,controller,driver) in one process '
                         '(cdlr_bringup.compose; the same results, no process isolation: docs/sessions.md)')
    ap.add_argument('--quiet', action='store_true', help="don't forward the nodes' log output")
    ap.add_argument('--write-params', metavar='FILE.yaml',
                    help='write the parameter file the nodes would get (preset applied, checked) and exit: '
                         'start a node by hand with `--ros-args --params-file FILE.yaml`')
    ap.add_argument('--preset', choices=('ideal', 'paper', 'realistic'),
                    help="the true robot and patient (docs/fidelity.md): ideal (ideal hardware, 10 N on the point "
                         "mass), paper (realistic hardware, 10 N on the point mass), realistic (realistic hardware, "
                         "the prosthetic limb in the cuff); default: the session's graph.preset")
    return ap


def run(argv=None) -> int:
    args = build_parser().parse_args(argv)
    graph, params = checked_session(args)
    if args.write_params:
        write_params(params, args.write_params)
        print(f'graph: wrote {args.write_params}; start a node by hand with: ros2 run <package> <executable> '
              f'--ros-args --params-file {args.write_params}', file=sys.stderr)
        return 0
    join_domain(args.domain)
    summary, procs, error, code = run_graph(graph, params, quiet=args.quiet, series=args.series,
                                           compose=args.compose)
    if error is None or summary.get('samples'):
        print_summary(summary)
    path = args.summary_json or graph['summary_json']
    if path:
        write_summary(summary, path)
    if error is not None:
        print(f'graph: {error}', file=sys.stderr)
        return code
    return report_exits(procs, summary['exit_codes'], code)


def checked_session(args) -> tuple[dict, dict]:
    """The session's graph section and node parameters, with the command line applied, every value checked
    (LaunchError before anything starts) and the driver told how many monitors subscribe."""
    graph, params = load_session(session_path(args.session), preset=args.preset)
    if args.duration is not None:
        graph['duration'] = args.duration
    if args.record:
        graph['record'] = args.record
    apply_overrides(params, args.set)
    check_session(graph, params, 'session ' + args.session)
    # the monitor subscribes to the truth; a recorder to everything
    prepare_driver(graph, params, sensor_monitors=int(bool(graph['record'])),
                   truth_monitors=1 + int(bool(graph['record'])))
    prepare_recorder(graph, params)     # the bag names the robot the session ran on
    return graph, params


def join_domain(requested: int | None) -> int:
    """Set ROS_DOMAIN_ID and the transport (cdlr_bag.transport) for the monitor here and every node
    started below, and say how to join them."""
    domain, how = choose_domain(requested)
    try:
        chosen = transport.transport_env()
    except transport.TransportError as exc:
        raise LaunchError(str(exc)) from None
    transport.apply(os.environ, chosen[transport.ENV_VAR])
    os.environ['ROS_DOMAIN_ID'] = str(domain)
    why = {'--domain': 'from --domain', 'ROS_DOMAIN_ID': 'from $ROS_DOMAIN_ID',
           'reserved': 'reserved for this session alone'}[how]
    print(f'graph: ROS_DOMAIN_ID {domain} ({why}), transport {chosen[transport.ENV_VAR]}; to watch the session '
          f'from another shell: export ROS_DOMAIN_ID={domain} {transport.inline(chosen)}', file=sys.stderr, flush=True)
    return domain


def run_graph(graph: dict, params: dict, quiet: bool = False, series: str | None = None,
              compose: tuple[str, ...] = ()):
    """Start the nodes in order, supervise them to the end of the run, stop them all.

    Returns (summary with the exit codes, the process group, the LaunchError or None, the exit code)."""
    duration = float(graph['duration'])
    wall_timeout = graph['wall_timeout'] or (20 * duration + 60 if duration > 0 else 0)
    with tempfile.TemporaryDirectory(prefix='cdlr_graph_') as tmp:
        commands = build_commands(graph, write_params(params, f'{tmp}/params.yaml'))
        if compose:
            commands = compose_commands(commands, compose)
        monitor = SessionMonitor()
        procs = ProcessGroup()
        echo = None if quiet else sys.stdout
        error = None
        code = 0
        try:
            def monitor_ready():
                monitor.wait_for_publishers(graph['nodes'], float(graph['startup_timeout']),
                                            check=lambda: supervise_startup(procs))
                if compose and RECORDER in procs.children:
                    # composed, the driver's and its peers' topics appear at once: the recorder, which
                    # subscribes as it discovers them, has them all before the driver steps (without
                    # this: 2812 of 3001 samples of the controller's topics in a bag)
                    session_nodes = [NODES[k].node_name for k in graph['nodes']]
                    monitor.wait_for_recorder(dict(commands)[RECORDER][1:], session_nodes,
                                              float(graph['startup_timeout']), check=lambda: supervise_startup(procs))
                monitor.subscribe_truth()       # the lockstep driver steps once its truth has its monitors

            for name, cmd in commands:
                if name == 'driver':
                    monitor_ready()
                procs.start(name, cmd, echo=echo)
                if name == COMPOSED:            # the driver is inside: it waits for the truth subscription
                    monitor_ready()
                if name == RECORDER:
                    time.sleep(1.0)    # let it subscribe before the first message
            monitor.subscribe_truth()           # a graph without a driver
            supervise(procs, wall_timeout, next((n for n in ('driver', COMPOSED) if n in procs.children), None))
            if RECORDER in procs.children:
                time.sleep(0.3)        # let the last messages reach the recorder (its queue is not ours to see)
            else:
                monitor.wait_quiet(0.05, 0.3)   # the last messages in flight to the monitor: ~ms on the loopback
        except LaunchError as exc:
            error, code = exc, EXIT_NODE_FAILED
        except KeyboardInterrupt:
            code = EXIT_INTERRUPTED
        finally:
            codes = procs.stop_all()
            summary = monitor.summary()
            if series:
                monitor.save_series(series)
            monitor.close()
    summary['exit_codes'] = codes
    return summary, procs, error, code


def report_exits(procs: ProcessGroup, codes: dict, code: int) -> int:
    """Name a node that had to be killed or ended with an error; the session's exit code."""
    bad = {n: c for n, c in codes.items() if c not in (0, None)}
    for name, child in procs.children.items():
        if child.killed_after is not None:
            print(f'graph: node {name!r} did not stop within {child.killed_after:g} s of SIGINT and was killed; '
                  f'its last output:\n{child.tail(30)}', file=sys.stderr)
        elif child.teardown_hung:
            print(f'graph: warning: node {name!r} finished its work, but rclpy\'s teardown (destroy_node, '
                  f'shutdown) hung; it ended itself (SIGALRM, cdlr_common.node.bound_teardown), counted as a '
                  f'clean exit. Its threads\' stacks:\n{child.tail(30)}', file=sys.stderr)
    if bad and code == 0:
        print(f'graph: node exit codes {bad}', file=sys.stderr)
        return EXIT_NODE_FAILED
    return code


def supervise_startup(procs: ProcessGroup) -> None:
    """During start-up every started process must still be running."""
    failed = procs.exited()
    if failed:
        raise LaunchError('; '.join(c.describe_exit() for c in failed) + '\nstopping the graph')


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def main(argv=None) -> int:
    # Ctrl-C and SIGTERM (a supervisor, `kill`) both stop the graph cleanly and print the summary;
    # installed explicitly because a background job may inherit SIGINT ignored
    signal.signal(signal.SIGINT, _interrupt)
    signal.signal(signal.SIGTERM, _interrupt)
    try:
        return run(argv)
    except LaunchError as exc:
        print(f'graph: {exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED


if __name__ == '__main__':
    raise SystemExit(main())
