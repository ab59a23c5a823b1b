"""The CANopen backend against four simulated CiA 402 drives and the load-cell node on a virtual bus.

No hardware: python-can's virtual interface, one channel per test. The master runs lockstep (one SYNC
per step, as fast as the simulated bus answers) unless a test says otherwise.
"""
import time
import uuid
from types import SimpleNamespace

import can
import numpy as np
import pytest

from cdlr_canopen import cia402
from cdlr_canopen.cia402_sim import Cia402Simulation, SwitchableBus, build_robot
from cdlr_canopen.master import BusTiming, CanopenBackend

pytestmark = pytest.mark.timeout(60)

# On a loaded test machine (2 cores, other suites) a late frame must not be taken for a lost one: a step
# waits up to 0.25 s for its TPDOs (default 10 ms), a heartbeat may be 0.25 s late (60 ms); the drives'
# RPDO deadline (50 ms) outlasts the master's wait for the missing TPDOs (3 x 0.25 s); an SDO answer may
# take 1 s (0.1 s: 'No SDO response received' in a fixture's start-up on a loaded run)
TIMING = BusTiming(tpdo_wait=0.25, heartbeat_timeout=0.25, rpdo_timeout=1.0, sdo_timeout=1.0)


def started_pair(timing):
    """(sim, master, master_bus): simulation and master on a fresh virtual channel, master started."""
    channel = f'cdlr-{uuid.uuid4().hex[:8]}'
    robot = build_robot('realistic', hardware_seed=3, seed=1)
    sim = Cia402Simulation(can.Bus(interface='virtual', channel=channel), robot)
    master_bus = SwitchableBus(can.Bus(interface='virtual', channel=channel))
    master = CanopenBackend(master_bus, timing=timing)
    master.start()
    yield sim, master, master_bus
    master_bus.off = False
    master.close()
    sim.close()


@pytest.fixture
def bus_pair():
    yield from started_pair(TIMING)


def torque_actuation(torque):
    return SimpleNamespace(torque=np.asarray(torque, dtype=float), velocity=None)


def released(sim, master):
    assert master.release(sim.robot.plant.holding_torque()), master.faults()
    return torque_actuation(sim.robot.plant.holding_torque())


def test_start_up_reaches_operation_enabled_and_back_to_braked(bus_pair):
    sim, master, _ = bus_pair
    assert master.braked and master.faults() == []
    assert [d.state for d in sim.drives] == ['SWITCH ON DISABLED'] * 4 and sim.all_braked_since() is not None
    assert all(d.node.nmt.state == 'OPERATIONAL' for d in sim.drives)
    assert all(d.mode == cia402.MODE_CST for d in sim.drives)
    assert master.read().tensions is not None
    hold = released(sim, master)
    assert [d.state for d in sim.drives] == ['OPERATION ENABLED'] * 4 and not master.braked
    assert sim.all_braked_since() is None
    for _ in range(20):
        master.step(hold)
    assert master.faults() == [] and sim.sync_count == 20
    master.engage_brake('test_stop')
    master.step(None)
    assert [d.state for d in sim.drives] == ['QUICK STOP ACTIVE'] * 4 and sim.all_braked_since() is not None
    master.step(None)
    assert [d.state for d in sim.drives] == ['SWITCH ON DISABLED'] * 4
    assert master.release() and [d.state for d in sim.drives] == ['OPERATION ENABLED'] * 4


def quantised(torque, rated):
    return np.round(np.asarray(torque) / rated * 1000.0) / 1000.0 * rated


def test_torque_commands_move_the_drums_as_the_plant_driven_directly(bus_pair):
    """The same robot (seeds) stepped directly with the per-mille torques gives the same encoder counts,
    velocities and load-cell values as the one behind the bus."""
    sim, master, _ = bus_pair
    direct = build_robot('realistic', hardware_seed=3, seed=1)
    direct.sensors.encoders.sample(0.0, direct.plant.state.theta)
    direct.sensors.load_cells.sample(0.0, direct.load_cell_input)
    rated, dt = direct.nominal.motor_torque_limit, TIMING.period
    hold = direct.plant.holding_torque()
    released(sim, master)
    q = direct.sensors.encoders.quantum
    worst = np.zeros(3)
    for k in range(1, 301):
        torque = hold + 0.4 * np.sin(2 * np.pi * k * dt * np.array([1.0, 1.5, 2.0, 2.5]))
        master.step(torque_actuation(torque))
        direct.step(dt, quantised(torque, rated), None, brake=False)
        _, omega = direct.sensors.encoders.sample(k * dt, direct.plant.state.theta)
        tensions = direct.sensors.load_cells.sample(k * dt, direct.load_cell_input)
        reading = master.read()
        np.testing.assert_array_equal(reading.theta, direct.sensors.encoders.counts(direct.plant.state.theta) * q)
        worst = np.maximum(worst, [np.max(np.abs(reading.omega - omega)) / q,
                                   np.max(np.abs(reading.tensions - tensions)),
                                   np.max(np.abs(reading.torque - direct.plant.applied_torque))])
    assert master.faults() == []
    assert worst[0] <= 0.5e-3 + 1e-9           # velocity: 1/1000 count/s (0x2001)
    assert worst[1] <= 0.5e-3 + 1e-9           # tension: 1 mN (0x6132 = 3 decimals)
    assert worst[2] <= 0.5e-3 * rated + 1e-9   # torque actual: 0.1 % of rated
    assert np.max(np.abs(direct.plant.state.theta - sim.robot.plant.state.theta)) == 0.0


def test_unquantised_torque_stays_within_the_bus_quantisation(bus_pair):
    """Against the plant driven with the exact torques: the per-mille torque moves the drums by little."""
    sim, master, _ = bus_pair
    direct = build_robot('realistic', hardware_seed=3, seed=1)
    dt, hold = TIMING.period, direct.plant.holding_torque()
    released(sim, master)
    for k in range(1, 301):
        torque = hold + 0.4 * np.sin(2 * np.pi * k * dt * np.array([1.0, 1.5, 2.0, 2.5]))
        master.step(torque_actuation(torque))
        direct.step(dt, torque, None, brake=False)
    error = np.abs(direct.plant.state.theta - sim.robot.plant.state.theta)
    assert np.max(error) < 3 * direct.sensors.encoders.quantum, error


# ---- faults: each ends in braked drums, a named reason, a measured time ------------------------------
def step_until_braked(sim, master, hold, injected_at, limit=1.0):
    """Step until every simulated drive has its brake engaged; the seconds from injected_at to that."""
    while time.monotonic() - injected_at < limit:
        master.step(hold)
        braked_at = sim.all_braked_since()
        if braked_at is not None and master.braked:
            return braked_at - injected_at
    raise AssertionError(f'not braked within {limit} s: {[d.state for d in sim.drives]}, {master.faults()}')


def reasons(master):
    return {(f.reason, f.node) for f in master.faults()}


def test_heartbeat_loss_brakes_with_its_reason_and_reset_restarts(bus_pair):
    sim, master, _ = bus_pair
    hold = released(sim, master)
    injected = time.monotonic()
    sim.silence_heartbeat(2)
    seconds = step_until_braked(sim, master, hold, injected)
    assert ('heartbeat_lost', 2) in reasons(master) and master.brake_reason == 'heartbeat_lost'
    assert seconds < TIMING.heartbeat_timeout + TIMING.heartbeat_producer + 0.05, seconds
    assert not master.release()                                  # not before a reset
    sim.restore_heartbeat(2)
    assert master.reset(), master.faults()
    assert master.release() and [d.state for d in sim.drives] == ['OPERATION ENABLED'] * 4
    for _ in range(5):
        master.step(hold)
    assert master.faults() == []


@pytest.mark.parametrize('code, reason', [(0x2310, 'over_current'), (0x8611, 'following_error')])
def test_emcy_brakes_with_its_named_reason_and_code(bus_pair, code, reason):
    sim, master, _ = bus_pair
    hold = released(sim, master)
    injected = time.monotonic()
    sim.inject_emcy(3, code)
    seconds = step_until_braked(sim, master, hold, injected)
    fault = next(f for f in master.faults() if f.reason == reason)
    assert (fault.node, fault.code) == (3, code) and master.brake_reason == reason
    assert seconds < 0.05, seconds
    assert sim.drive(3).state == 'FAULT'
    assert master.reset(), master.faults()                       # fault reset, checked
    assert sim.drive(3).state == 'SWITCH ON DISABLED' and sim.drive(3).error_code == 0
    assert master.release() and [d.state for d in sim.drives] == ['OPERATION ENABLED'] * 4


def test_a_drive_that_refuses_to_enable_keeps_every_drum_braked(bus_pair):
    sim, master, _ = bus_pair
    sim.drive(4).refuse_enable = True
    started = time.monotonic()
    assert not master.release(sim.robot.plant.holding_torque())
    seconds = time.monotonic() - started
    fault = next(f for f in master.faults() if f.reason == 'enable_refused')
    assert fault.node == 4 and cia402.state_of(fault.code) == 'SWITCHED ON'
    assert master.braked and sim.all_braked_since() is not None
    assert seconds < TIMING.enable_timeout + 0.2
    master.step(None)
    assert all(d.state != 'OPERATION ENABLED' for d in sim.drives)
    sim.drive(4).refuse_enable = False
    assert master.reset() and master.release()


def test_a_tpdo_that_stops_arriving_brakes_after_the_miss_limit(bus_pair):
    sim, master, _ = bus_pair
    hold = released(sim, master)
    injected = time.monotonic()
    sim.muted_tpdos.add(1)
    seconds = step_until_braked(sim, master, hold, injected)
    fault = next(f for f in master.faults() if f.reason == 'pdo_timeout')
    assert fault.node == 1 and fault.code in (0x181, 0x281)
    assert seconds < (TIMING.pdo_miss_limit + 1) * (TIMING.tpdo_wait + 0.02), seconds
    # braked, the master keeps stepping without waiting for the lost node (it waited tpdo_wait each period)
    t0 = time.monotonic()
    for _ in range(5):
        master.step(hold)
    assert time.monotonic() - t0 < 2 * TIMING.tpdo_wait, time.monotonic() - t0
    assert master.read().tensions is not None       # the load-cell node still answers
    sim.muted_tpdos.clear()
    assert master.reset() and master.release()


def test_a_master_that_stops_stepping_is_braked_by_the_drives_rpdo_deadline(bus_pair):
    """The driver hangs (its heartbeat thread still runs): each drive misses its RPDO, EMCY 0x8250, FAULT."""
    sim, master, _ = bus_pair
    hold = released(sim, master)
    master.step(hold)
    stopped = time.monotonic()
    # each drive's deadline runs from its last RPDO's arrival, which precedes step()'s return by the TPDO
    # wait (a loaded clean-clone run: 15 ms, so timing from `stopped` read 0.985 s)
    last_rpdo = max(d.rpdo_seen for d in sim.drives)
    assert last_rpdo <= stopped
    while sim.all_braked_since() is None and time.monotonic() - stopped < 2.0:
        time.sleep(0.001)
    seconds = sim.all_braked_since() - last_rpdo
    assert all(d.state == 'FAULT' and d.error_code == 0x8250 for d in sim.drives)
    assert TIMING.rpdo_timeout < seconds < TIMING.rpdo_timeout + 0.2, seconds
    master.step(hold)
    assert ('rpdo_timeout', 1) in reasons(master) and master.braked
    assert master.reset() and master.release()


def test_bus_off_brakes_through_the_drives_own_deadlines(bus_pair):
    sim, master, master_bus = bus_pair
    hold = released(sim, master)
    master.step(hold)
    injected = time.monotonic()
    master_bus.off = True                      # sends fail, nothing arrives: the master is off the bus
    master.step(hold)
    assert ('bus_off', 0) in reasons(master) and master.braked
    while sim.all_braked_since() is None and time.monotonic() - injected < 1.0:
        time.sleep(0.001)
    seconds = sim.all_braked_since() - injected
    # whichever deadline a drive reaches first: the master's heartbeat or its own RPDO
    assert all(d.state == 'FAULT' and d.error_code in (0x8130, 0x8250) for d in sim.drives)
    assert seconds < TIMING.master_heartbeat + min(TIMING.heartbeat_timeout, TIMING.rpdo_timeout) + 0.05, seconds
    master_bus.off = False
    assert master.reset(), master.faults()
    assert master.release() and [d.state for d in sim.drives] == ['OPERATION ENABLED'] * 4


def test_csv_mode_runs_the_drives_velocity_loop_as_the_plants_servo():
    """mode='csv': RPDO1 remapped to {0x6040, 0x60FF, 0x60B2}; the drums move as the plant stepped directly
    with the same (quantised) torque offsets and velocity references."""
    channel = f'cdlr-{uuid.uuid4().hex[:8]}'
    sim = Cia402Simulation(can.Bus(interface='virtual', channel=channel), build_robot('realistic', hardware_seed=3,
                                                                                       seed=1))
    master = CanopenBackend(can.Bus(interface='virtual', channel=channel), timing=TIMING, mode='csv')
    try:
        master.start()
        assert all(d.mode == cia402.MODE_CSV for d in sim.drives)
        direct = build_robot('realistic', hardware_seed=3, seed=1)
        rated, dt, hold = direct.nominal.motor_torque_limit, TIMING.period, direct.plant.holding_torque()
        q = direct.sensors.encoders.quantum
        theta0 = sim.robot.plant.state.theta.copy()
        assert master.release(hold)
        for k in range(1, 201):
            velocity = 0.5 * np.sin(2 * np.pi * k * dt * np.array([1.0, -1.0, 1.0, -1.0]))
            master.step(SimpleNamespace(torque=hold, velocity=velocity))
            velocity_q = np.round(velocity / q * 1000.0) / 1000.0 * q
            direct.step(dt, quantised(hold, rated), velocity_q, brake=False)
        assert master.faults() == []
        np.testing.assert_array_equal(direct.plant.state.theta, sim.robot.plant.state.theta)
        assert np.max(np.abs(sim.robot.plant.state.theta - theta0)) > q      # the drums moved (counts)
    finally:
        master.close()
        sim.close()


def test_sample_at_sync_reports_the_state_one_period_older():
    """Real-drive timing: the TPDOs of SYNC k carry the state at that SYNC, before the period k runs."""
    channel = f'cdlr-{uuid.uuid4().hex[:8]}'
    sim = Cia402Simulation(can.Bus(interface='virtual', channel=channel), build_robot('realistic', hardware_seed=3,
                                                                                       seed=1), sample_at_sync=True)
    master = CanopenBackend(can.Bus(interface='virtual', channel=channel), timing=TIMING)
    try:
        master.start()
        hold = torque_actuation(sim.robot.plant.holding_torque() + 0.5)
        assert master.release(hold.torque)
        q = sim.encoder.quantum
        before = sim.encoder.counts(sim.robot.plant.state.theta) * q
        for k in range(1, 31):
            master.step(hold)
            np.testing.assert_array_equal(master.read().theta, before)
            assert sim.wait_for_sync(k, timeout=5.0)        # the TPDOs went out before the period ran
            before = sim.encoder.counts(sim.robot.plant.state.theta) * q
        assert master.faults() == []
    finally:
        master.close()
        sim.close()
