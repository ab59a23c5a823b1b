"""The graph on the driver's CANopen backend (issue 21, docs/hardware.md): the E1 session through simulated
CiA 402 drives on a virtual bus in the driver process gives the summary of the same session on the simulated
robot, within what the bus quantises; a drive that stops its heartbeat brakes the drums with that reason.
"""
import json
import subprocess

import pytest

import cdlr_common as rc
from cdlr_bringup.session import resolve_executable
from cdlr_bringup.testing import ros_env
from cdlr_experiments.fault_benchmark import kv_of, set_driver_parameters

pytestmark = [pytest.mark.integration, pytest.mark.timeout(300)]
SESSION = 'e1_canopen.yaml'
DURATION = '1.5'


def _summary(domain_id, tmp_path, name, *sets):
    out = tmp_path / f'{name}.json'
    args = [resolve_executable('cdlr_bringup', 'graph'), SESSION, '--duration', DURATION, '--quiet',
            '--domain', str(domain_id), '--summary-json', str(out)]
    for item in sets:
        args += ['--set', item]
    proc = subprocess.run(args, capture_output=True, text=True, env=ros_env(domain_id), timeout=240)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    summary = json.loads(out.read_text())
    summary.pop('exit_codes')
    return summary


def _close(a, b, tol, where=''):
    """Every number of a and b within tol (absolute), the rest equal."""
    if isinstance(a, dict):
        assert a.keys() == b.keys(), where
        for k in a:
            _close(a[k], b[k], tol, f'{where}.{k}')
    elif isinstance(a, list):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            _close(x, y, tol, f'{where}[{i}]')
    elif isinstance(a, float):
        assert abs(a - b) <= tol, f'{where}: {a} vs {b} (tolerance {tol})'
    else:
        assert a == b, where


def test_e1_through_the_bus_gives_the_summary_of_the_sim_backend(domain_id, tmp_path):
    bus = _summary(domain_id, tmp_path, 'canopen')
    sim = _summary(domain_id, tmp_path, 'sim', 'cdlr_driver.backend=sim')
    print(json.dumps({'canopen': bus, 'sim': sim}, indent=1))
    assert sim['samples'] == bus['samples'] == 751 and not bus['brake'] and not bus['estop']
    # the bus's quantisation (0.1 % of the rated 30 N m: 0.03 N m, 0.75 N of cable tension; velocities to
    # 1/1000 count/s, tensions to 1 mN) moves the true position by hundredths of a millimetre (measured:
    # 0.015 mm at most over 2 s); the tolerances below are that with a margin, not a derived bound
    _close(bus['tracking_vs_reference'], sim['tracking_vs_reference'], 0.05, 'tracking_vs_reference')
    _close(bus['tracking_vs_commanded'], sim['tracking_vs_commanded'], 0.05, 'tracking_vs_commanded')
    _close(bus['s_index'], sim['s_index'], 0.003, 's_index')
    for name, (lo, hi) in bus['admittance_range'].items():
        slo, shi = sim['admittance_range'][name]
        assert abs(lo - slo) <= 0.005 * abs(slo) and abs(hi - shi) <= 0.005 * abs(shi), name
    for key in ('sim_time_s', 'estop', 'brake', 'stop_reason', 'mode_switches', 'driver'):
        assert bus[key] == sim[key], key


def test_the_launcher_refuses_a_backend_it_does_not_know(domain_id):
    proc = subprocess.run([resolve_executable('cdlr_bringup', 'graph'), SESSION, '--domain', str(domain_id),
                           '--set', 'cdlr_driver.backend=ethercat', '--set', 'cdlr_driver.canopen.interface=udp'],
                          capture_output=True, text=True, env=ros_env(domain_id), timeout=60)
    assert proc.returncode != 0 and 'backend' in proc.stderr, proc.stderr


def _start_graph(cdlr_graph, **driver):
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Bool
    return cdlr_graph(SESSION, {'cdlr_driver': {'duration': 0.0, 'diagnostics_rate': 50.0, **driver}},
                      topics={rc.ENCODERS: JointState, rc.TENSIONS: JointState,
                              rc.DRIVER_DIAGNOSTICS: DiagnosticArray},
                      latched_topics={rc.BRAKE: Bool})


def _await_reason(g, reason, node):
    """The latched brake, then diagnostics naming the reason (value: the node) and the fault."""
    g.await_message(rc.BRAKE, lambda m: m.data is True, timeout=30.0)
    diag = g.await_message(rc.DRIVER_DIAGNOSTICS, lambda m: f'{reason} (value {node}' in kv_of(m)['brake_reasons'],
                           timeout=30.0)
    values = kv_of(diag)
    assert values['brake'] == 'true' and f'{reason}@{node}' in values['faults_active'], values
    return values


@pytest.mark.parametrize('fault, reason', [('heartbeat_stop', 'heartbeat_lost'), ('over_current', 'over_current'),
                                           ('pdo_stop', 'pdo_timeout')])
def test_a_drive_fault_brakes_the_drums_with_its_named_reason(cdlr_graph, fault, reason):
    # a missing TPDO costs each period the whole tpdo_wait (2 s in the session): shorter here. The over-current
    # reset is the drive's: the driver's own S_index brake is off there, as the braked robot's index sinks below
    # S* at a wall time of its own (a clean-clone run reset at S_index 0.00922 and was refused for it, rightly)
    driver = {'canopen.tpdo_wait': 0.25} if fault == 'pdo_stop' else \
        {'brake_on_index_below': 0.0} if fault == 'over_current' else {}
    g = _start_graph(cdlr_graph, **driver)
    g.await_message(rc.BRAKE, lambda m: m.data is False, timeout=60.0)       # released: the drives enabled
    g.await_message(rc.ENCODERS, lambda m: m.header.stamp.sec >= 1, timeout=120.0)
    set_driver_parameters(g, {'fault.drive_node': 2, 'fault.drive': fault})
    _await_reason(g, reason, 2)
    if fault == 'over_current':
        # the reset service goes through the backend's reset (the drive's checked fault reset): the hardware's
        # reasons clear; the supervisor's e-stop (the braked robot's S_index fell below S*) is the supervisor's
        from std_srvs.srv import Trigger
        response = g.call(Trigger, rc.DRIVER_RESET, timeout=30.0)
        assert response.success and 'over_current' in response.message, response.message
        diag = g.await_message(rc.DRIVER_DIAGNOSTICS, lambda m: 'over_current' not in kv_of(m)['brake_reasons'],
                               timeout=30.0)
        values = kv_of(diag)
        assert values['faults_active'] == '' and 'drive_fault' not in values['brake_reasons'], values


def test_a_drive_that_refuses_to_enable_keeps_the_drums_braked(cdlr_graph):
    g = _start_graph(cdlr_graph, **{'fault.drive_node': 4, 'fault.drive': 'refuse_enable'})
    _await_reason(g, 'enable_refused', 4)


# the session's timing but shorter deadlines: the stall hangs for 2 x rpdo_timeout (10 s at the session's 5 s);
# the RPDO deadline must exceed period + tpdo_wait (BusTiming)
BUS_FAULT_TIMING = {'canopen.tpdo_wait': 0.25, 'canopen.heartbeat_timeout': 0.5, 'canopen.rpdo_timeout': 1.0}


@pytest.mark.parametrize('fault, first', [('bus_off', 'bus_off'), ('master_stall', 'rpdo_timeout')])
def test_a_bus_fault_brakes_every_drum_by_the_drives_own_deadlines(cdlr_graph, tmp_path, fault, first):
    """bus_off: the master names it, the drives brake by their consumer of its heartbeat (0.5 s here);
    master_stall: each drive brakes by its RPDO deadline (1 s here), the master names rpdo_timeout after."""
    from cdlr_experiments.canopen_faults import run_fault
    row = run_fault(cdlr_graph, fault, BUS_FAULT_TIMING, stats_file=str(tmp_path / 'driver_stats.json'),
                    fault_at=0.5)
    print(json.dumps(row, indent=1))
    values = row['diagnostics']
    assert row['named'] and values['brake'] == 'true' and f"{row['reason']}@" in values['faults_active'], values
    assert row['first_fault'] == first, row
    deadline = 1e3 * BUS_FAULT_TIMING['canopen.heartbeat_timeout' if fault == 'bus_off' else 'canopen.rpdo_timeout']
    # from the injection to the last drive's brake: its own deadline (less the time since its last frame), in
    # the stall before the driver thread woke (2 x rpdo_timeout)
    assert row['all_braked'] and 0.5 * deadline < row['to_all_braked_ms'] < 2.0 * deadline, row
