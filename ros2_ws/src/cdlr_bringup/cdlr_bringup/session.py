"""Session files: a standard ROS 2 parameter file plus a `graph:` section for the launcher.

    graph:                       # the launcher's options (GRAPH_DEFAULTS)
      duration: 14.6
    /**:                         # parameters of every node
      ros__parameters: {...}
    cdlr_driver:                 # one section per node (its ROS node name, nodes.NODES)
      ros__parameters: {...}

The graph launcher (`ros2 run cdlr_bringup graph`), the launch file and the
test harness all read a session through this module, so they start the same
graph with the same parameters.
"""
from __future__ import annotations

import copy
import math
import os

import yaml

from cdlr_common.topics import NS

from .nodes import DEFAULT_NODES, NODES, lockstep_subscribers

GRAPH_DEFAULTS = {
    'duration': 0.0,          # simulated seconds (sim clock) or wall seconds; 0 = until Ctrl-C
    'nodes': list(DEFAULT_NODES),
    'record': '',             # bag directory ('' = no recording)
    'record_args': ['-e', f'^{NS}/', '--compression', 'zstd'],   # arguments of `ros2 run cdlr_bag record`
    'startup_timeout': 60.0,  # wall s for the graph to start stepping
    'wall_timeout': 0.0,      # wall s for the whole run (0 = 20x duration + 60)
    'summary_json': '',       # write the summary here
    'preset': '',             # ideal | paper | realistic: the true robot and patient (cdlr_sim.presets); '' = none
}
ALL_NODES = '/**'


class LaunchError(RuntimeError):
    """A session that cannot start; the message says what to fix."""


def resolve_executable(package: str, executable: str) -> str:
    """The path `ros2 run <package> <executable>` would run."""
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix
    try:
        prefix = get_package_prefix(package)
    except PackageNotFoundError:
        raise LaunchError(f"package '{package}' not found in the ament index "
                          f"(AMENT_PREFIX_PATH); did you build and source the workspace?") from None
    path = os.path.join(prefix, 'lib', package, executable)
    if not os.access(path, os.X_OK):
        raise LaunchError(f"executable '{executable}' of package '{package}' not found at {path}")
    return path


def session_dir() -> str:
    """The installed session files (share/cdlr_bringup/config)."""
    from ament_index_python.packages import get_package_share_directory
    return os.path.join(get_package_share_directory('cdlr_bringup'), 'config')


def session_path(name: str) -> str:
    """A session file: a path as given, or the name of an installed one (e.g. 'e1_none.yaml')."""
    if os.path.isabs(name) or os.path.exists(name):
        return name
    return os.path.join(session_dir(), name)


def load_session(path: str, preset: str | None = None) -> tuple[dict, dict]:
    """(graph options, ROS parameter sections) of a session file; every key is checked.

    preset: the true robot and patient (cdlr_sim.presets), overriding the file's graph.preset;
    its driver parameters fill in what the file's driver section does not set itself.
    """
    try:
        with open(path, encoding='utf-8') as f:
            data = yaml.safe_load(f) or {}
    except FileNotFoundError:
        raise LaunchError(f'session file not found: {path}') from None
    except yaml.YAMLError as exc:
        raise LaunchError(f'session file {path} is not valid YAML: {exc}') from None
    if not isinstance(data, dict):
        raise LaunchError(f'session file {path}: expected a mapping at the top level')
    graph_section = data.pop('graph', None) or {}
    if not isinstance(graph_section, dict):
        raise LaunchError(f'session file {path}: graph: expected a mapping')
    graph = {**copy.deepcopy(GRAPH_DEFAULTS), **graph_section}
    unknown = set(graph) - set(GRAPH_DEFAULTS)
    if unknown:
        raise LaunchError(f'session file {path}: unknown graph option(s) {sorted(unknown)}; '
                          f'known: {sorted(GRAPH_DEFAULTS)}')
    for name in graph['nodes']:
        if name not in NODES:
            raise LaunchError(f"session file {path}: graph.nodes has unknown node '{name}'; known: {list(NODES)}")
    check_sections(data, f'session file {path}')
    if preset is not None:
        graph['preset'] = preset
    if graph['preset']:
        apply_preset(data, graph['preset'], f'session file {path}')
    return graph, data


def apply_preset(params: dict, name: str, where: str = 'preset') -> None:
    """Fill the node sections with a preset's parameters (those a section does not set itself)."""
    from cdlr_sim.presets import PRESETS, preset_parameters
    if name not in PRESETS:
        raise LaunchError(f"{where}: preset '{name}' unknown; known: {', '.join(PRESETS)}")
    for node, values in preset_parameters(name).items():
        section = params.setdefault(node, {}).setdefault('ros__parameters', {})
        for key, value in values.items():
            section.setdefault(key, value)


def check_sections(params: dict, where: str) -> None:
    """Every section is '/**' or a node of the table, and holds ros__parameters (a mapping)."""
    known = [ALL_NODES] + [spec.node_name for spec in NODES.values()]
    for key, section in params.items():
        if key not in known:
            raise LaunchError(f"{where}: unknown section '{key}'; known: graph, {', '.join(known)}")
        if not isinstance(section, dict) or not isinstance(section.get('ros__parameters'), dict) \
                or set(section) != {'ros__parameters'}:
            raise LaunchError(f"{where}: section '{key}' must hold exactly one mapping 'ros__parameters'")


def set_parameter(params: dict, node: str, name: str, value) -> None:
    params.setdefault(node, {}).setdefault('ros__parameters', {})[name] = value


def apply_overrides(params: dict, items: list[str]) -> None:
    """`--set NODE.PARAM=VALUE` items (VALUE parsed as YAML; NODE '/**' for every node)."""
    for item in items:
        key, sep, raw = item.partition('=')
        node, dot, name = key.partition('.')      # node names have no dots; parameter names may (smc.phi)
        if not sep or not dot or not name:
            raise LaunchError(f"--set {item!r}: expected NODE.PARAM=VALUE, e.g. cdlr_fsmva.admittance.mode=small")
        try:
            value = yaml.safe_load(raw)
        except yaml.YAMLError as exc:
            raise LaunchError(f'--set {item!r}: value is not valid YAML: {exc}') from None
        set_parameter(params, node, name, value)
    check_sections(params, '--set')


def session_parameter(params: dict, node: str, name: str, default=None):
    """A parameter as a node will see it (its own section over '/**')."""
    value = (params.get(ALL_NODES, {}).get('ros__parameters', {}) or {}).get(name, default)
    return (params.get(node, {}).get('ros__parameters', {}) or {}).get(name, value)


def prepare_driver(graph: dict, params: dict, sensor_monitors: int = 0, truth_monitors: int = 0) -> None:
    """The driver's share of the graph options: the duration, and (lockstep) how many subscribers
    to wait for before the first sample, counting the nodes of the session and the monitors
    (a recorder, a summary monitor, a test probe). Values set in the session are kept."""
    driver = NODES['driver'].node_name
    duration = float(graph['duration'])
    if duration > 0:
        set_parameter(params, driver, 'duration', duration)
    section = params.setdefault(driver, {}).setdefault('ros__parameters', {})
    for name, value in lockstep_subscribers(graph['nodes'], sensor_monitors, truth_monitors).items():
        section.setdefault(name, value)


# Whose robot file a recording names: the first of these in the session (the model it ran on).
ROBOT_IDENTITY_NODES = ('controller', 'supervisor', 'driver')


def robot_identity(graph: dict, params: dict) -> dict[str, str]:
    """The robot the session runs on, as a bag's custom_data (cdlr_calibration.bagdata.recorded_robot reads
    it): the robot file of its controller (else its supervisor, else its driver) loaded as that node loads
    it - the file (absolute), its robot_overrides if any, the fingerprint (cdlr_model.config) and the whole
    configuration (JSON). {} for a session without such a node. After check_session."""
    import json

    import cdlr_common as rc
    from cdlr_model.config import resolve_config_path

    from .validation import node_values
    key = next((k for k in ROBOT_IDENTITY_NODES if k in graph['nodes']), None)
    if key is None:
        return {}
    node = NODES[key].node_name
    values = node_values(params, node)
    config = rc.load_robot_config(values)
    identity = {'robot.node': node,
                'robot.file': os.path.abspath(resolve_config_path(values['robot_config'] or None)),
                'robot.fingerprint': config.fingerprint(),
                'robot.config': json.dumps(config.to_dict(), sort_keys=True, separators=(',', ':'))}
    if values['robot_overrides']:
        identity['robot.overrides'] = str(values['robot_overrides'])
    return identity


def prepare_recorder(graph: dict, params: dict) -> None:
    """With a recording: the robot identity into graph['record_args'] as `--custom-data` items (into the
    session's own --custom-data when it gives one). After check_session."""
    if not graph['record']:
        return
    items = [f'{k}={v}' for k, v in robot_identity(graph, params).items()]
    args = [str(a) for a in graph['record_args']]
    if items and '--custom-data' in args:
        at = args.index('--custom-data') + 1
        args[at:at] = items
    elif items:
        args += ['--custom-data', *items]
    graph['record_args'] = args


def check_session(graph: dict, params: dict, where: str = 'session') -> None:
    """Refuse, before any node starts, what a node would refuse or silently ignore (cdlr_bringup.validation):
    the duration, unknown parameter names, values of the wrong type or out of range, and what the
    parameters build (robot and hardware configuration, patient, start pose)."""
    from .validation import SessionParameterError, check_parameters, check_what_the_parameters_build
    duration = graph['duration']
    if isinstance(duration, bool) or not isinstance(duration, (int, float)) or not math.isfinite(duration) \
            or duration < 0:
        raise LaunchError(f'{where}: graph.duration = {duration!r}: expected a finite number of seconds >= 0 '
                          f'(0 = until Ctrl-C)')
    names = [NODES[key].node_name for key in graph['nodes']]
    try:
        check_parameters(params, names)
        check_what_the_parameters_build(params, names)
    except SessionParameterError as exc:
        raise LaunchError(f'{where}: {exc}') from None


def write_params(params: dict, path: str) -> str:
    with open(path, 'w', encoding='utf-8') as f:
        yaml.safe_dump(params, f)
    return path
