"""The CANopen fault table's ROS-free core (cdlr_experiments.canopen_faults) and the two faults of the master
on the driver's hardware in-process (no DDS: test_canopen_graph.py runs them through the graph)."""
import json
import time

import numpy as np
import pytest

from cdlr_experiments import canopen_faults as cf


def _stats(reasons, injection):
    return {'brake': {r: {'value': 2, 'time': 1.0} for r in reasons}, 'counters': {'fault_drive_sim_t': 1.002},
            'hardware': {'name': 'cdlr_canopen', 'injection': injection}}


def test_every_fault_drive_value_is_in_the_table_and_the_overrides_name_timing_and_stats():
    from cdlr_driver.hardware import DRIVE_FAULTS
    assert set(cf.FAULTS) == set(DRIVE_FAULTS) - {''}
    lenient = cf.driver_overrides('bus_off', 'lenient', '/tmp/s.json')
    assert lenient == {'cdlr_driver': {'duration': 0.0, 'diagnostics_rate': 50.0, 'stats_file': '/tmp/s.json'}}
    overrides = cf.driver_overrides('refuse_enable', 'default', 'x')
    default = overrides['cdlr_driver']
    assert default['canopen.tpdo_wait'] == 0.010 and default['canopen.heartbeat_timeout'] == 0.060
    assert default['canopen.rpdo_timeout'] == 0.050 and default['clock_mode'] == 'wall' and not default['lockstep']
    assert not overrides['cdlr_fsmva']['lockstep'] and not overrides['cdlr_safety_supervisor']['lockstep']
    assert default['fault.drive'] == 'refuse_enable' and default['fault.drive_node'] == 4      # at start-up
    custom = cf.driver_overrides('pdo_stop', {'canopen.tpdo_wait': 0.25}, 'x')['cdlr_driver']
    assert custom['canopen.tpdo_wait'] == 0.25 and 'fault.drive' not in custom
    with pytest.raises(ValueError, match='one of'):
        cf.driver_overrides('cable_break', 'lenient', 'x')
    assert cf.drive_deadline({'canopen.heartbeat_timeout': 0.5, 'canopen.rpdo_timeout': 5.0}) == pytest.approx(0.8)


def test_a_row_names_the_reason_and_the_time_to_all_drums_braked():
    injection = {'fault': 'bus_off', 'node': 0, 'wall_time': 100.0, 'all_braked_wall_time': 100.061,
                 'to_all_braked_ms': 61.0,
                 'first_fault': {'reason': 'bus_off', 'node': 0, 'wall_time': 100.001, 'to_fault_ms': 1.0}}
    row = cf.table_row('bus_off', 'default', _stats(['bus_off', 'heartbeat_lost', 'awaiting_heartbeat'], injection),
                       'index_below_threshold', True)
    assert row['named'] and row['driver_reasons'] == ['bus_off', 'heartbeat_lost']
    assert row['first_fault'] == 'bus_off' and row['to_all_braked_ms'] == 61.0 and not row['braked_throughout']
    assert row['injected_sim_t'] == 1.002 and cf.row_problems(row) == []
    table = cf.markdown([row])
    assert '| bus_off | default | bus_off | bus_off (0) | 1.0 | 61.0 | index_below_threshold |' in table


def test_the_problems_of_a_row():
    none = cf.table_row('master_stall', 'lenient', _stats(['heartbeat_timeout'], None))
    assert not none['named'] and not none['all_braked'] and none['first_fault'] is None
    assert len(cf.row_problems(none)) == 2 and 'NOT rpdo_timeout (heartbeat_timeout)' in cf.markdown([none])
    refused = {'fault': 'refuse_enable', 'node': 4, 'wall_time': 100.0, 'all_braked_wall_time': 99.0,
               'to_all_braked_ms': -1000.0, 'first_fault': None}
    row = cf.table_row('refuse_enable', 'lenient', _stats(['enable_refused'], refused))
    assert row['braked_throughout'] and cf.row_problems(row) == [] and 'braked throughout' in cf.markdown([row])
    early = cf.table_row('over_current', 'lenient', _stats(['over_current'], refused))   # braked before it
    assert cf.row_problems(early) == ['all braked -1000.0 ms after the injection']


def test_the_command_refuses_an_unknown_fault(capsys):
    assert cf.main(['--faults', 'bus_off,cable_break']) == 2
    assert 'cable_break' in capsys.readouterr().err


@pytest.mark.timeout(60)
@pytest.mark.parametrize('fault, first', [('bus_off', 'bus_off'), ('master_stall', 'rpdo_timeout')])
def test_the_masters_faults_brake_every_simulated_drum_and_the_report_times_it(fault, first):
    """On the driver's CanopenHardware with the simulated drives in this process: bus_off (the drives'
    consumer of the master's heartbeat brakes them) and master_stall (their RPDO deadline)."""
    from cdlr_driver.core import Actuation
    from cdlr_driver.hardware import CanopenSettings, apply_period, open_canopen, start_robot
    from cdlr_model.config import load_config
    robot = start_robot(load_config(), [0.25, 0.84, 0.37992], substep=2e-4, servo_velocity_gain=1.2)
    settings = CanopenSettings(tpdo_wait=0.1, heartbeat_timeout=0.25, rpdo_timeout=0.5, sdo_timeout=1.0)
    hw = open_canopen(settings, 2e-3, 1.2, robot)
    try:
        hold = Actuation(hw.holding_torque(), None)
        for _ in range(10):
            apply_period(hw, hold, 'x')
        assert not hw.braked and hw.report().get('injection') is None
        hw.set_fault('drive', fault, 0.0)
        deadline = time.monotonic() + 5.0
        while hw.all_braked is None and time.monotonic() < deadline:     # bus-off: steps return at once
            apply_period(hw, None if hw.faults() else hold, 'hardware_fault')
            time.sleep(settings.tpdo_wait / 10)
        report = hw.report()
    finally:
        hw.close()
    json.dumps(report)                                      # the stats file takes it as it is
    injection = report['injection']
    assert injection['fault'] == fault and injection['node'] == 0 and hw.braked
    assert injection['first_fault']['reason'] == first
    deadline = 1e3 * (settings.heartbeat_timeout if fault == 'bus_off' else settings.rpdo_timeout)
    assert 0.5 * deadline < injection['to_all_braked_ms'] < 2.0 * deadline, injection
    assert np.isfinite(injection['all_braked_wall_time'])
