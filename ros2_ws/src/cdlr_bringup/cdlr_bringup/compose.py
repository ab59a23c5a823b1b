"""Several nodes of the graph in one process: `graph SESSION --compose`, or
`python -m cdlr_bringup.compose supervisor controller driver --ros-args --params-file FILE`.

The same node classes as their own executables (cdlr_safety's SupervisorNode, cdlr_control's
FsmvaNode, cdlr_driver's DriverNode), built in one rclpy context and added to one executor; the
driver's loop spins it, so a lockstep step runs the driver, the controller and the supervisor in
one thread with no process hand-over. The control loop's streams between the composed nodes (the
sensor samples, the command, the S_index, and the e-stop and brake flags in their order among them:
loop_streams) are handed over in process as CDR bytes (cdlr_common.inprocess: no executor pass per
message); every message also goes through rmw and Fast DDS, so every other reader (a supervisor
apart, the launcher's monitor, a recorder, RViz) sees the same topics; the rest (/clock, the
diagnostics, ...) goes through DDS only. What it gives up is process isolation: a node
that crashes or hangs takes the others with it, and one node's run-time load delays the others.
For lockstep runs (deterministic: the same summary as separate processes, tested in
test_compose.py); a wall-clock robot keeps the supervisor in a process of its own.
"""
from __future__ import annotations

import importlib
import sys
import time

# The nodes that can be composed, in start order (the driver last: in lockstep it steps once its
# peers are connected), as (module, class).
COMPOSABLE = {
    'supervisor': ('cdlr_safety.supervisor_node', 'SupervisorNode'),
    'controller': ('cdlr_control.fsmva_node', 'FsmvaNode'),
    'driver': ('cdlr_driver.driver_node', 'DriverNode'),
}
COMPOSED = 'composed'          # the process's name in the launcher (exit codes, errors)
PROGRAM = 'compose'
FINAL_SERVE = 0.1              # wall s of callbacks after the driver's run (the peers' last answers)


def composable(keys, chosen=tuple(COMPOSABLE)) -> list[str]:
    """The keys of `keys` that are in `chosen` and composable, in start order (at least two, else none)."""
    keys = [k for k in COMPOSABLE if k in keys and k in chosen]
    return keys if len(keys) >= 2 else []


def compose_arg(text: str) -> tuple[str, ...]:
    """argparse type of the launcher's --compose: comma-separated node keys, at least two composable ones."""
    keys = tuple(k.strip() for k in text.split(',') if k.strip())
    unknown = [k for k in keys if k not in COMPOSABLE]
    if unknown or len(set(keys)) < 2:
        import argparse
        raise argparse.ArgumentTypeError(f'{text!r}: expected two or more of {",".join(COMPOSABLE)}')
    return keys


def composed_command(keys, ros_args) -> list[str]:
    """The argv of one process running the nodes `keys` (in start order) with these --ros-args."""
    return [sys.executable, '-m', 'cdlr_bringup.compose', *keys, *ros_args]


def compose_commands(commands: list[tuple[str, list[str]]], chosen=tuple(COMPOSABLE)) -> list[tuple[str, list[str]]]:
    """The launcher's (name, argv) list with its composable nodes (of `chosen`) replaced by one composed
    process, started where the last of them was (their --ros-args are the same parameter file): a node
    started between them (viz) starts up while the composed one does, instead of after it while its
    lockstep driver waits for that node's subscription."""
    keys = composable([name for name, _ in commands], chosen)
    if not keys:
        return commands
    ros_args = next(cmd[cmd.index('--ros-args'):] for name, cmd in commands if name in keys)
    out = []
    for name, cmd in commands:
        if name == keys[-1]:
            out.append((COMPOSED, composed_command(keys, ros_args)))
        elif name not in keys:
            out.append((name, cmd))
    return out


def loop_streams(keys) -> list[str]:
    """The control loop's streams the nodes `keys` publish: between composed nodes they go in process."""
    from cdlr_common import topics
    published = {'supervisor': (topics.ESTOP, topics.SAFETY_INDEX), 'controller': (topics.MOTOR_COMMAND,),
                 'driver': (topics.ENCODERS, topics.TENSIONS, topics.OPTICAL_POSITION, topics.BRAKE)}
    return [t for key in keys for t in published[key]]


def build_node(key: str):
    module, cls = COMPOSABLE[key]
    return getattr(importlib.import_module(module), cls)()


def parse_keys(argv: list[str]) -> list[str]:
    """The node keys before --ros-args; ValueError naming an unknown one or a repeated one."""
    keys = argv[1:argv.index('--ros-args')] if '--ros-args' in argv else argv[1:]
    unknown = [k for k in keys if k not in COMPOSABLE]
    if unknown or not keys or len(set(keys)) != len(keys):
        raise ValueError(f'nodes {keys}: expected distinct names out of {list(COMPOSABLE)}')
    return [k for k in COMPOSABLE if k in keys]


def main(argv: list[str] | None = None) -> int:
    """run_node (cdlr_common.node) for several nodes: init, build them in start order, one executor,
    the driver's loop (or a plain spin without a driver), shut down cleanly; SIGINT/SIGTERM end it."""
    import rclpy

    from cdlr_common import ParameterError, inprocess, make_executor, profiling, realtime
    from cdlr_common.node import install_stop_signals, shut_down
    argv = sys.argv if argv is None else argv
    if {'-h', '--help'} & set(argv[1:argv.index('--ros-args') if '--ros-args' in argv else None]):
        print(f'usage: python -m cdlr_bringup.compose NODE [NODE ...] --ros-args --params-file FILE\n'
              f'NODE: {" ".join(COMPOSABLE)}\n\n{__doc__}')
        return 0
    try:
        keys = parse_keys(argv)
        rclpy.init(args=argv, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    except Exception as exc:        # noqa: BLE001 - unknown node names, unparsable --ros-args
        print(f'{PROGRAM}: {exc}', file=sys.stderr)
        return 2
    stop = install_stop_signals()            # as run_node's
    nodes, executor, code = {}, None, 0
    profiler = profiling.enable(PROGRAM)
    try:
        inprocess.activate(loop_streams(keys))
        for key in keys:
            nodes[key] = build_node(key)
        executor = make_executor()
        for node in nodes.values():
            executor.add_node(node)
            if profiler is not None:
                profiler.instrument_node(node)
        driver = nodes.get('driver')
        if driver is not None and not driver.lockstep:
            driver.get_logger().warning(f'composed with {keys[:-1]} on a {driver.p["clock_mode"]} clock without '
                                        f'lockstep: their callbacks share the driver loop\'s thread')
        # process-wide (priority, affinity, gc.freeze): the values of the node that paces the process
        realtime.apply(nodes[keys[-1]].p, nodes[keys[-1]].get_logger())
        if profiler is not None:
            executor = profiler.wrap_executor(executor)
        # a flag, not rclpy.ok() per call: the loop asks ~20 times a step (~2.5 us each)
        rclpy.get_default_context().on_shutdown(lambda: stop.update(flag=True))
        spin(nodes, executor, lambda: stop['flag'])
    except ParameterError as exc:
        print(f'{PROGRAM}: {exc}', file=sys.stderr)
        code = 2
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        pass
    finally:
        if profiler is not None and nodes:
            profiler.write()
        shut_down(executor, nodes.values())
    return code


def spin(nodes: dict, executor, should_stop) -> None:
    """The driver's loop serves every node's callbacks (the in-process streams first); after its run ends,
    the peers' last answers."""
    from cdlr_common import inprocess

    def serve(timeout):
        inprocess.serve(executor, timeout)
    driver = nodes.get('driver')
    if driver is None:
        while not should_stop():
            serve(0.05)
        return
    driver.spin(executor, should_stop, serve)
    until = time.monotonic() + FINAL_SERVE
    while not should_stop() and time.monotonic() < until:
        serve(0.01)


if __name__ == '__main__':
    raise SystemExit(main())
