"""Standard ROS 2 launch file (Jazzy installs with `launch_ros`) running a session as `graph` does:

    ros2 launch cdlr_bringup session.launch.py session:=e1_variable.yaml [duration:=5.0] [record:=bags/x] [domain:=N]

Reads the session file through cdlr_bringup.session (the same checks, the
same `graph:` options: duration, nodes, record), starts the nodes of the
node table with its parameters, the recorder if asked, and the session monitor
(`ros2 run cdlr_bringup monitor`, which prints the summary when the session
ends). Its nodes get the ROS_DOMAIN_ID `graph` would choose (cdlr_bringup.launcher.choose_domain):
domain:=N, else the environment's ROS_DOMAIN_ID when set, else one reserved for this launch alone; and
the project's transport (cdlr_bag.transport, CDLR_TRANSPORT), as `graph` sets it.
When the driver finishes (its duration) or any node exits, the whole
launch shuts down; the temporary parameter file is removed at shutdown.
"""
import os
import shutil
import tempfile
from argparse import ArgumentTypeError

from launch import LaunchDescription
from launch.actions import (
    DeclareLaunchArgument,
    EmitEvent,
    ExecuteProcess,
    LogInfo,
    OpaqueFunction,
    RegisterEventHandler,
    SetEnvironmentVariable,
)
from launch.event_handlers import OnProcessExit, OnShutdown
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from cdlr_bag import transport
from cdlr_bringup.launcher import choose_domain, domain_id_arg, positive_seconds
from cdlr_bringup.nodes import start_order
from cdlr_bringup.session import (
    LaunchError,
    check_session,
    load_session,
    prepare_driver,
    prepare_recorder,
    resolve_executable,
    session_path,
    write_params,
)


def _session(context):
    name = LaunchConfiguration('session').perform(context)
    graph, params = load_session(session_path(name))
    duration = LaunchConfiguration('duration').perform(context)
    if duration:
        try:
            graph['duration'] = positive_seconds(duration)
        except ArgumentTypeError as exc:
            raise LaunchError(f'launch argument duration:={duration}: {exc}') from None
    record = LaunchConfiguration('record').perform(context)
    if record:
        graph['record'] = record
    check_session(graph, params, 'session ' + name)
    domain = _domain(LaunchConfiguration('domain').perform(context))
    prepare_driver(graph, params, sensor_monitors=int(bool(graph['record'])),
                   truth_monitors=1 + int(bool(graph['record'])))
    prepare_recorder(graph, params)              # the bag names the robot the session ran on
    tmp = tempfile.mkdtemp(prefix='cdlr_launch_')
    params_file = write_params(params, os.path.join(tmp, 'params.yaml'))

    chosen = transport.transport_env()           # the project's transport, as graph sets it (install.md)
    if 'FASTRTPS_DEFAULT_PROFILES_FILE' not in chosen:
        os.environ.pop('FASTRTPS_DEFAULT_PROFILES_FILE', None)
    actions = [SetEnvironmentVariable('ROS_DOMAIN_ID', str(domain)),       # before any process starts
               *[SetEnvironmentVariable(k, v) for k, v in chosen.items()],
               LogInfo(msg=f'cdlr session: ROS_DOMAIN_ID {domain}, transport {chosen[transport.ENV_VAR]}; '
                           f'to watch it: export ROS_DOMAIN_ID={domain} {transport.inline(chosen)}'),
               RegisterEventHandler(OnShutdown(on_shutdown=[
                   OpaqueFunction(function=lambda _ctx: shutil.rmtree(tmp, ignore_errors=True))]))]
    if graph['record']:
        actions.append(ExecuteProcess(cmd=[resolve_executable('cdlr_bag', 'record'), '-o', graph['record'],
                                           *[str(a) for a in graph['record_args']]],
                                      name='recorder', output='screen'))
    actions.append(ExecuteProcess(cmd=[resolve_executable('cdlr_bringup', 'monitor')]
                                  + (['--summary-json', graph['summary_json']] if graph['summary_json'] else []),
                                  name='monitor', output='screen', sigterm_timeout='10'))
    for spec in start_order(graph['nodes']):
        node = Node(package=spec.package, executable=spec.executable, name=spec.node_name,
                    parameters=[params_file], output='screen')
        actions += [node, RegisterEventHandler(OnProcessExit(target_action=node, on_exit=_on_exit(spec)))]
    return actions


def _domain(requested: str) -> int:
    """The session's ROS_DOMAIN_ID; a reserved one stays held until `ros2 launch` exits."""
    try:
        return choose_domain(domain_id_arg(requested) if requested else None)[0]
    except ArgumentTypeError as exc:
        raise LaunchError(f'launch argument domain:={requested}: {exc}') from None


def _on_exit(spec):
    """What ends the session: the driver finishing (its duration), or any node exiting early."""
    def on_exit(event, context):
        if context.is_shutdown:          # already stopping (Ctrl-C, or an earlier exit): not a new cause
            return None
        if spec.key == 'driver' and event.returncode == 0:
            return [LogInfo(msg='cdlr session: session finished; shutting down'),
                    EmitEvent(event=Shutdown(reason='session finished'))]
        # as `graph` does: stop every process and exit non-zero (an exception raised in an event
        # handler is the only way LaunchService.run(), and so `ros2 launch`, returns 1)
        raise RuntimeError(f'cdlr session: node {spec.key} ({spec.executable}) exited with code '
                           f'{event.returncode}; stopping the session')
    return on_exit


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument('session', default_value='e1_variable.yaml',
                              description='session YAML file (a path, or the name of an installed one)'),
        DeclareLaunchArgument('duration', default_value='', description='override graph.duration (s)'),
        DeclareLaunchArgument('record', default_value='', description='record the session to this bag directory'),
        DeclareLaunchArgument('domain', default_value='',
                              description='ROS_DOMAIN_ID to join (default: $ROS_DOMAIN_ID if set, '
                                          'else one of its own)'),
        OpaqueFunction(function=_session),
    ])
