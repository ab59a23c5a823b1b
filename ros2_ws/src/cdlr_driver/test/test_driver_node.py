"""The driver node as a shell: messages in, the core's decisions out (in-process rclpy, no peers, no spin).

What the node adds to the core is conversion and wiring; these run its callbacks and its period
directly, in seconds. The behaviour between processes is the DDS tests' (cdlr_experiments).
"""
import json
import math

import pytest

pytestmark = pytest.mark.timeout(60)


@pytest.fixture
def make_node(domain_id):
    import rclpy
    nodes = []

    def make(**params):
        args = ['--ros-args']
        for k, v in {'clock_mode': 'sim', 'lockstep': False, **params}.items():
            args += ['-p', f'{k}:={json.dumps(v) if not isinstance(v, str) else v}']
        rclpy.init(args=args, domain_id=domain_id)
        from cdlr_driver.driver_node import DriverNode
        node = DriverNode()
        nodes.append(node)
        return node

    yield make
    for node in nodes:
        node.destroy_node()
    if rclpy.ok():
        rclpy.shutdown()


def motor_command(effort, velocity=(), stamp_ns=0, names=('motor_1', 'motor_2', 'motor_3', 'motor_4')):
    from sensor_msgs.msg import JointState
    msg = JointState(name=list(names), effort=[float(v) for v in effort], velocity=[float(v) for v in velocity])
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    return msg


def test_messages_reach_the_core_and_periods_apply_its_decisions(make_node, tmp_path):
    from geometry_msgs.msg import WrenchStamped
    from std_msgs.msg import Float64, Float64MultiArray
    from std_srvs.srv import Trigger
    stats = tmp_path / 'stats.json'
    node = make_node(stats_file=str(stats), diagnostics_rate=100.0, heartbeat_timeout=10.0)   # wall s: no load flake
    core = node.core
    node.publish_sensors()
    node.advance()
    assert set(core.brake.reasons) == {'awaiting_first_command', 'awaiting_first_heartbeat'}
    node.on_motor_command(motor_command([1.0, 2.0, 3.0, 4.0], [0.0] * 4, stamp_ns=core.t_ns))
    node.on_heartbeat(Float64(data=0.5))
    assert not core.brake.engaged and list(core.cmd_velocity) == [0.0] * 4
    node.on_torque_command(Float64MultiArray(data=[math.nan] * 4))
    node.on_motor_command(motor_command([1.0] * 3))
    wrench = WrenchStamped()
    wrench.wrench.force.z = math.inf
    node.on_patient_force(wrench)
    assert {k: v for k, v in core.rejected.items() if v} == {'command_nonfinite': 1, 'command_size': 1,
                                                             'patient_force': 1}
    for _ in range(15):
        node.on_heartbeat(Float64(data=0.5))
        node.on_torque_command(Float64MultiArray(data=[5.0] * 4))
        node.advance()
        node.publish_sensors()
    assert core.step_index == 16 and core.elapsed == pytest.approx(0.016) and not core.brake.engaged
    node.on_estop(True)
    node.advance()
    response = node.on_reset(Trigger.Request(), Trigger.Response())
    assert response.success
    assert response.message == 'driver watchdog latches cleared; still braked by the supervisor e-stop'
    node.on_estop(False)
    assert not core.brake.engaged
    node.close()
    report = json.loads(stats.read_text())
    assert report['steps'] == 17 and report['rejected']['command_nonfinite'] == 1
    assert report['brake'] == {} and 'brake_wall_ns' in report['marks']


def test_fault_parameters_reach_the_hardware(make_node):
    from rclpy.parameter import Parameter
    node = make_node(**{'fault.tracker_freeze': True})
    assert node.hardware.faults_active() == ['tracker_freeze']
    result = node.set_parameters([Parameter('fault.cable_break', value=2)])
    assert result[0].successful and 'cable_break=2' in node.hardware.faults_active()
    assert 'fault_cable_break_wall_ns' in node.core.stats.marks
    assert not node.set_parameters([Parameter('fault.cable_break', value=7)])[0].successful


def test_settings_follow_the_parameters(make_node):
    node = make_node(control_rate=500.0, lockstep=True, command_timeout=0.007, exclusive_inputs=False)
    s = node.core.settings
    assert s.period_ns == 2_000_000 and s.lockstep and s.sim_clock
    assert s.command_timeout == 0.007 and not s.exclusive_inputs and s.motor_torque_limit == 30.0


def test_the_index_threshold_follows_the_robot_configs_stop_threshold(make_node):
    node = make_node(robot_overrides="'{safety: {estop_threshold: 0.02}}'")
    assert node.core.settings.brake_on_index_below == 0.02 == node.config.estop_threshold


CANOPEN = {'backend': 'canopen', 'control_rate': 500.0, 'heartbeat_timeout': 10.0, 'canopen.tpdo_wait': 1.0,
           'canopen.heartbeat_timeout': 0.3, 'canopen.rpdo_timeout': 5.0, 'canopen.sdo_timeout': 1.0}


def run_periods(node, n):
    from std_msgs.msg import Float64
    core = node.core
    for _ in range(n):
        node.on_motor_command(motor_command(core.cmd_torque, [0.0] * 4, stamp_ns=core.t_ns))
        node.on_heartbeat(Float64(data=0.5))
        node.publish_sensors()
        node.advance()


def test_canopen_backend_a_silent_drive_brakes_with_heartbeat_lost_and_the_reset_restarts_the_bus(make_node):
    import time

    from rclpy.parameter import Parameter
    from std_srvs.srv import Trigger
    node = make_node(**CANOPEN)
    assert node.hardware.name == 'cdlr_canopen' and node.hardware.braked
    run_periods(node, 10)
    assert not node.core.brake.engaged and not node.hardware.braked
    assert node.set_parameters([Parameter('fault.drive_node', value=3)])[0].successful
    assert node.set_parameters([Parameter('fault.drive', value='heartbeat_stop')])[0].successful
    deadline = time.monotonic() + 5.0
    while 'heartbeat_lost' not in node.core.brake.reasons and time.monotonic() < deadline:
        run_periods(node, 1)
        time.sleep(0.01)
    assert node.core.brake.reasons['heartbeat_lost'].value == 3 and node.hardware.braked
    assert 'heartbeat_lost@3' in node.hardware.faults_active()
    response = node.on_reset(Trigger.Request(), Trigger.Response())
    assert not response.success and 'heartbeat_lost (node 3)' in response.message   # still silent
    node.hardware.simulation.restore_heartbeat(3)
    response = node.on_reset(Trigger.Request(), Trigger.Response())
    assert response.success, response.message
    run_periods(node, 5)
    assert not node.core.brake.engaged and not node.hardware.braked


def test_drive_faults_need_the_canopen_backend(make_node):
    from rclpy.parameter import Parameter
    node = make_node()
    assert not node.set_parameters([Parameter('fault.drive', value='over_current')])[0].successful


def test_the_loopback_bus_needs_its_ports(make_node):
    import cdlr_common as rc
    with pytest.raises(rc.ParameterError, match='canopen.port'):
        make_node(backend='canopen', **{'canopen.interface': 'loopback'})


def test_the_run_end_is_waited_for_until_every_reader_acknowledged_it(make_node):
    node = make_node()
    calls = []
    real = node.pub_run_ended

    class Spy:
        def publish(self, msg):
            calls.append(('publish', msg.data))
            real.publish(msg)

        def wait_for_all_acked(self, timeout):
            calls.append(('acked', timeout.nanoseconds))
            return real.wait_for_all_acked(timeout)

    node.pub_run_ended = Spy()
    node.announce_run_end()
    from cdlr_driver.driver_node import RUN_END_ACK_TIMEOUT
    assert calls == [('publish', True), ('acked', int(RUN_END_ACK_TIMEOUT * 1e9))]
    node.close()
