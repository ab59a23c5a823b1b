"""One process for supervisor, controller and driver (cdlr_bringup.compose): the launcher's command list,
its option, and the same lockstep summary as separate processes."""
import argparse
import json
import subprocess
import sys

import pytest

from cdlr_bringup import compose
from cdlr_bringup.launcher import build_parser
from cdlr_bringup.session import resolve_executable
from cdlr_bringup.testing import ros_env

ROS_ARGS = ['--ros-args', '--params-file', '/tmp/p.yaml']
COMMANDS = [('supervisor', ['/x/supervisor', *ROS_ARGS]), ('controller', ['/x/fsmva', *ROS_ARGS]),
            ('viz', ['/x/viz', *ROS_ARGS]), ('driver', ['/x/driver', *ROS_ARGS])]


def test_the_composable_nodes_become_one_process_where_the_last_started():
    out = compose.compose_commands(COMMANDS)
    assert [name for name, _ in out] == ['viz', compose.COMPOSED]      # viz starts up beside it
    assert out[1][1] == [sys.executable, '-m', 'cdlr_bringup.compose', 'supervisor', 'controller', 'driver',
                         *ROS_ARGS]
    assert out[0] == COMMANDS[2]
    pair = compose.compose_commands(COMMANDS, ('driver', 'controller'))
    assert [name for name, _ in pair] == ['supervisor', 'viz', compose.COMPOSED]
    assert pair[2][1][3:5] == ['controller', 'driver']          # start order, not the order asked
    # fewer than two of them in the session: nothing to compose
    assert compose.compose_commands(COMMANDS[2:]) == COMMANDS[2:]


def test_the_launcher_option():
    assert build_parser().parse_args(['s.yaml']).compose is None
    assert build_parser().parse_args(['s.yaml', '--compose']).compose == tuple(compose.COMPOSABLE)
    assert build_parser().parse_args(['s.yaml', '--compose=driver,controller']).compose == ('driver', 'controller')
    for bad in ('driver', 'driver,viz', 'driver,driver'):
        with pytest.raises(argparse.ArgumentTypeError, match='expected two or more of supervisor,controller,driver'):
            compose.compose_arg(bad)


def test_node_names_before_ros_args():
    assert compose.parse_keys(['compose', 'driver', 'supervisor', *ROS_ARGS]) == ['supervisor', 'driver']
    for bad in (['compose', *ROS_ARGS], ['compose', 'viz'], ['compose', 'driver', 'driver']):
        with pytest.raises(ValueError, match='expected distinct names'):
            compose.parse_keys(bad)


def _summary(domain_id, tmp_path, name, *args):
    path = tmp_path / f'{name}.json'
    r = subprocess.run([resolve_executable('cdlr_bringup', 'graph'), *args, '--quiet', '--summary-json', str(path)],
                       capture_output=True, text=True, env=ros_env(domain_id), timeout=240)
    assert r.returncode == 0, r.stderr
    data = json.loads(path.read_text())
    return data.pop('exit_codes'), data


@pytest.mark.integration
@pytest.mark.timeout(400)
@pytest.mark.parametrize('session,variants', [
    # composed and recorded: the bag holds every sample (the launcher waits for the recorder to subscribe
    # to the composed nodes' topics, which appear at once, before the driver steps)
    (('e1_variable.yaml', '--duration', '1.5'),
     {('--compose', '--record', 'BAG'): {'recorder': 0, compose.COMPOSED: 0, 'viz': 0},
      ('--compose=controller,driver',): {'supervisor': 0, compose.COMPOSED: 0, 'viz': 0}}),
    # the prosthetic limb moved from hanging, without the start (the controller's pretension, the supervisor's
    # arming): S_index stops it at once (e-stop, brake, the stop reason)
    (('e1_variable.yaml', '--duration', '0.5', '--preset', 'realistic', '--set', 'cdlr_fsmva.limb_start=false',
      '--set', 'cdlr_safety_supervisor.start_pretension=0.0', '--set', 'cdlr_driver.index_arm_tension=0.0'),
     {('--compose',): {compose.COMPOSED: 0, 'viz': 0},
      ('--compose=controller,driver',): {'supervisor': 0, compose.COMPOSED: 0, 'viz': 0}}),
])
def test_composed_gives_the_summary_of_separate_processes(domain_id, tmp_path, session, variants):
    codes, separate = _summary(domain_id, tmp_path, 'separate', *session)
    assert codes == {'supervisor': 0, 'controller': 0, 'viz': 0, 'driver': 0}
    samples = round(float(session[2]) * 1000) + 1
    assert separate['samples'] == samples
    assert separate['estop'] == ('realistic' in session)
    for i, (options, expected_codes) in enumerate(variants.items()):
        bag = str(tmp_path / f'bag{i}')
        composed_codes, composed = _summary(domain_id, tmp_path, f'composed{i}', *session,
                                            *[bag if o == 'BAG' else o for o in options])
        assert composed_codes == expected_codes, options
        # after an e-stop too: the stop applies from a sample fixed by its place among the samples
        # (cdlr_control.gate), not by when it is served
        assert composed == separate, options
        if 'BAG' in options:
            from cdlr_bag.reader import BagReader
            counts = {name: t.message_count for name, t in BagReader(bag).topics.items()}
            for topic in ('/cdlr/encoders', '/cdlr/tensions', '/cdlr/motor_command', '/cdlr/reference',
                          '/cdlr/commanded_position', '/cdlr/safety/index', '/cdlr/sim/true_position'):
                assert counts.get(topic) == samples, (topic, counts)


@pytest.mark.integration
@pytest.mark.timeout(120)
def test_a_composed_node_refusing_its_parameters_stops_the_graph(domain_id):
    r = subprocess.run([resolve_executable('cdlr_bringup', 'graph'), 'e1_none.yaml', '--quiet', '--compose',
                        '--set', 'cdlr_fsmva.trajectory=waypoints',
                        '--set', 'cdlr_fsmva.trajectory_params={path: /nonexistent/waypoints.csv}'],
                       capture_output=True, text=True, env=ros_env(domain_id), timeout=90)
    assert r.returncode == 1, r.stderr
    assert f"node '{compose.COMPOSED}'" in r.stderr and 'waypoints.csv' in r.stderr, r.stderr
    assert 'Traceback' not in r.stderr + r.stdout
