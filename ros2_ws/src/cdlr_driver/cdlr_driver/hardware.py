"""The simulated robot behind the driver, ROS-free: plant, sensors, patient model, injected faults.

start_robot builds a cdlr_sim.robot.SimulatedRobot (the true robot of a hardware preset, its
command path and its patient, a force model or the leg in the cuff); SimulatedHardware steps that
object one control period at a time, reads its sensors (the load cells on the drum side) and
applies the injected faults.

SimBackend puts SimulatedHardware behind cdlr_canopen.backend.HardwareBackend (the driver's boundary to
"the hardware"), CanopenHardware puts cdlr_canopen's CiA 402 master there (docs/hardware.md); the driver
node steps either through apply_period.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, fields
from typing import Callable, Sequence

import numpy as np

from cdlr_canopen.backend import HardwareBackend, HardwareFault, HardwareReading
from cdlr_sim.robot import SimulatedRobot

from .core import Actuation
from .faults import FaultModel


def start_robot(config, start_pose: Sequence[float], *, substep: float, servo_velocity_gain: float,
                hardware=None, hardware_seed: int = 0, seed: int = 0, sensors=None, patient=None) -> SimulatedRobot:
    """The true robot (cdlr_sim.fidelity) with its sensors, command path and patient, at rest at start_pose."""
    P0 = np.asarray(start_pose, dtype=float)
    lo = np.array([config.workspace_x[0], config.workspace_y[0], config.workspace_z[0]])
    hi = np.array([config.workspace_x[1], config.workspace_y[1], config.workspace_z[1]])
    if P0.shape != (3,) or np.any(P0 < lo) or np.any(P0 > hi):
        raise ValueError(f'outside the workspace box {lo.tolist()}..{hi.tolist()}')
    # the driver's plant starts in equilibrium under gravity alone (the patient's force acts from the
    # first step on), as it always did: the ideal preset runs bit for bit as before
    return SimulatedRobot(config, P0, hardware=hardware, hardware_seed=hardware_seed, seed=seed, sensors=sensors,
                          substep=substep, servo_velocity_gain=servo_velocity_gain, patient=patient,
                          initial_external_force=np.zeros(3))


class SimulatedHardware:
    """A SimulatedRobot (plant, sensor suite, patient) + fault model, stepped one control period at a time."""

    def __init__(self, robot: SimulatedRobot, tension_every: int = 1):
        self.robot = robot
        self.plant = robot.plant
        self.sensors = robot.sensors
        self.patient = robot.patient
        self.faults = FaultModel()
        self.tension_every = tension_every     # tensions are sampled every this many periods

    def set_fault(self, name: str, value, t: float) -> None:
        """Apply one validated `fault.<name>` change at time t (faults.py)."""
        self.faults.set(name, value, t, self.plant)

    def step(self, dt: float, actuation: Actuation | None, external_force) -> None:
        """One control period: the actuation, or (None) the drums locked; the robot's patient adds its
        own force to external_force (the robot keeps its own time)."""
        if actuation is None:
            self.robot.step(dt, self.plant.applied_torque, None, brake=True, external_force=external_force)
        else:
            self.robot.step(dt, actuation.torque, actuation.velocity, brake=False, external_force=external_force)

    # One sensor at a time, so the shell publishes each as soon as it is sampled (tracker, tensions,
    # encoders): a reader pairing encoders with the latest tensions sees the same interleaving as before.
    def tracker_samples(self, t: float) -> list:
        """The tracker samples [(t_meas, P)] due at t (measured earlier: latency)."""
        self.sensors.tracker.push(t, self.plant.state.P)
        return self.faults.tracker(self.sensors.tracker.pop_due(t), t)

    def tension_sample(self, t: float, step_index: int):
        """(4,) measured tensions, or None when none is due this period (tension_every)."""
        if step_index % self.tension_every:
            return None
        return self.faults.tensions(self.sensors.load_cells.sample(t, self.robot.load_cell_input), t)

    def encoder_sample(self, t: float):
        """(theta, omega): quantised drum angles and velocity estimates."""
        return self.faults.encoders(*self.sensors.encoders.sample(t, self.plant.state.theta), t)


# ---- the hardware boundary (cdlr_canopen.backend.HardwareBackend) ---------------------------------
class SimBackend(HardwareBackend):
    """SimulatedHardware behind the HardwareBackend interface, bit for bit what the driver stepped before.

    The sample is taken at read() (tensions, then encoders, as the shell sampled them), at the time and
    step index `clock()` gives (the core's), and kept until the next step: read() may be called again.
    The sim-only parts (tracker, truth, patient, injected sensor faults) are extras of this class.
    """

    name = 'cdlr_sim_plant'

    def __init__(self, hardware: SimulatedHardware, period: float, clock: Callable[[], tuple[float, int]]):
        self.hardware = hardware
        self.robot = hardware.robot
        self.period = period
        self.clock = clock
        self.external_force = np.zeros(3)        # the patient force the graph adds (N), set by the shell
        self._braked = True
        self._reading: HardwareReading | None = None

    def start(self) -> None:
        """Nothing to bring up: the plant is at rest at its start pose."""

    def release(self, torque=None) -> bool:
        self._braked = False
        return True

    def step(self, actuation) -> None:
        if actuation is None:
            self._braked = True
        self.hardware.step(self.period, actuation, self.external_force)
        self._reading = None

    def read(self) -> HardwareReading:
        if self._reading is None:
            t, step_index = self.clock()
            tensions = self.hardware.tension_sample(t, step_index)
            theta, omega = self.hardware.encoder_sample(t)
            self._reading = HardwareReading(theta, omega, self.hardware.plant.applied_torque.copy(), tensions)
        return self._reading

    def engage_brake(self, reason: str) -> None:
        self._braked = True

    @property
    def braked(self) -> bool:
        return self._braked

    def faults(self) -> list[HardwareFault]:
        return []

    def reset(self) -> bool:
        return True

    def close(self) -> None:
        self._braked = True

    # sim-only extras
    def tracker_samples(self, t: float) -> list:
        return self.hardware.tracker_samples(t)

    def true_position(self):
        return self.hardware.plant.state.P

    def holding_torque(self):
        return self.hardware.plant.holding_torque()

    def set_fault(self, name: str, value, t: float) -> None:
        if name in ('drive', 'drive_node'):              # the simulated drives' faults (backend canopen)
            if name == 'drive' and value:
                raise ValueError(f"fault.drive = {value!r}: needs backend canopen (the simulated drives)")
            return
        self.hardware.set_fault(name, value, t)

    def faults_active(self) -> list[str]:
        return self.hardware.faults.active()

    def report(self) -> dict:
        return {'name': self.name}


def apply_period(hardware: HardwareBackend, actuation, stop_reason: str):
    """One period on the hardware as the core decided it: None brakes (with the core's reason), a command
    first releases braked drums; a refused release keeps them braked (faults() says why).

    Returns what was applied (the actuation, or None)."""
    if actuation is None:
        if not hardware.braked:
            hardware.engage_brake(stop_reason)
    elif hardware.braked and not hardware.release(actuation.torque):
        actuation = None
    hardware.step(actuation)
    return actuation


# ---- the CANopen backend in the driver --------------------------------------------------------------
DRIVE_FAULTS = ('', 'heartbeat_stop', 'over_current', 'following_error', 'refuse_enable', 'pdo_stop', 'bus_off',
                'master_stall')
# fault.drive values that act on the master, not on the drive fault.drive_node: its bus goes off (sends fail,
# nothing is received: cia402_sim.SwitchableBus), or its thread (the driver's) hangs once for
# MASTER_STALL_FACTOR x rpdo_timeout while its heartbeat thread runs on (each drive's RPDO deadline brakes it)
MASTER_FAULTS = ('bus_off', 'master_stall')
MASTER_STALL_FACTOR = 2.0
EMCY_CODES = {'over_current': 0x2310, 'following_error': 0x8611}


@dataclass(frozen=True)
class CanopenSettings:
    """The driver's canopen.* parameters (same names without the prefix)."""
    interface: str = 'virtual'            # virtual (simulated drives in this process) | loopback | socketcan
    channel: str = ''                     # virtual: '' = a fresh channel; socketcan: can0, vcan0
    port: int = 0                         # loopback: this end's UDP port on 127.0.0.1
    peer_port: int = 0                    # loopback: the simulated drives' port
    eds: str = ''                         # drive EDS ('' = the shipped one)
    load_cell_eds: str = ''               # load-cell EDS ('' = the shipped one)
    mode: str = 'auto'                    # cst | csv | auto (csv when servo_velocity_gain > 0)
    tpdo_wait: float = 0.010              # s a period waits for its TPDOs
    heartbeat_timeout: float = 0.060      # s without a node's heartbeat -> heartbeat_lost
    rpdo_timeout: float = 0.050           # s without an RPDO before a drive brakes itself
    sdo_timeout: float = 0.1              # s per SDO request (start-up, state machine, brake outputs)

    @classmethod
    def from_params(cls, params: dict) -> 'CanopenSettings':
        return cls(**{f.name: params[f'canopen.{f.name}'] for f in fields(cls)})

    def timing(self, period: float):
        from cdlr_canopen.master import BusTiming
        return BusTiming(period=period, tpdo_wait=self.tpdo_wait, heartbeat_timeout=self.heartbeat_timeout,
                         rpdo_timeout=self.rpdo_timeout, sdo_timeout=self.sdo_timeout)


class CanopenHardware(HardwareBackend):
    """cdlr_canopen.master.CanopenBackend for the driver, with the simulated drives (Cia402Simulation)
    when they run in this process (interface virtual: their robot gives the tracker and the truth).

    In CSV mode a command without a velocity reference is sent with the last measured velocity as its
    reference (the drive's velocity loop then adds ~nothing: torque mode on a CSV drive).

    bus_switch: the master's bus as a cia402_sim.SwitchableBus (interface virtual), for fault.drive bus_off.
    The first fault.drive injection is timed (wall, time.monotonic, as HardwareFault.wall_time and the
    simulated drives' brakes): when all four simulated drums were braked after it and the first hardware
    fault, looked for once a period only after an injection and only until found (report()).
    """

    name = 'cdlr_canopen'

    def __init__(self, backend, simulation=None, bus_switch=None):
        self.backend = backend
        self.simulation = simulation
        self.bus_switch = bus_switch
        self.robot = simulation.robot if simulation is not None else None
        self.external_force = np.zeros(3)
        self.csv = backend.mode != 10          # cia402.MODE_CST
        self.drive_node = 1                    # fault.drive_node: the simulated drive fault.drive acts on
        self.started = False                   # brought up once: close() brakes through the bus
        self.stall = 0.0                       # s the next step hangs (fault.drive master_stall)
        self.injection: dict | None = None     # the first fault.drive: fault, node, wall_time
        self.all_braked: float | None = None   # monotonic: every simulated drum braked, once after the injection
        self.first_fault = None                # the first HardwareFault once after the injection

    def start(self) -> None:
        self.backend.start()
        self.started = True

    def release(self, torque=None) -> bool:
        return self.backend.release(torque)

    def step(self, actuation) -> None:
        if self.stall:                               # fault.drive master_stall: this thread hangs once
            seconds, self.stall = self.stall, 0.0
            time.sleep(seconds)
        if self.simulation is not None:
            self.simulation.external_force = np.asarray(self.external_force, dtype=float)
        if actuation is not None and self.csv and actuation.velocity is None:
            actuation = actuation._replace(velocity=self.backend.read().omega)
        syncs = self.simulation.sync_count if self.simulation is not None else 0
        self.backend.step(actuation)
        if self.simulation is not None:
            if self.bus_switch is None or not self.bus_switch.off:   # bus-off: no SYNC reached the drives
                # the plant has finished the period (truth consistent)
                self.simulation.wait_for_sync(syncs + 1, timeout=self.backend.timing.tpdo_wait)
            if self.injection is not None and (self.all_braked is None or self.first_fault is None):
                self._note_outcome()

    def _note_outcome(self) -> None:
        """After an injection: when every simulated drum was braked (cia402_sim), the first hardware fault."""
        if self.all_braked is None:
            self.all_braked = self.simulation.all_braked_since()
        if self.first_fault is None:
            faults = self.backend.faults()
            self.first_fault = faults[0] if faults else None

    def read(self) -> HardwareReading:
        return self.backend.read()

    def engage_brake(self, reason: str) -> None:
        self.backend.engage_brake(reason)

    @property
    def braked(self) -> bool:
        return self.backend.braked

    def faults(self) -> list[HardwareFault]:
        return self.backend.faults()

    def reset(self) -> bool:
        return self.backend.reset()

    def close(self) -> None:
        if self.injection is not None and self.simulation is not None:
            self._note_outcome()                     # before close() brakes what is not braked yet
        try:
            if self.started:
                self.backend.close()
            else:                                    # nothing configured to brake through: let go of the bus
                self.backend.network.disconnect()
        finally:
            if self.simulation is not None:
                self.simulation.close()

    # what only the in-process simulated drives have (None / nothing otherwise)
    def tracker_samples(self, t: float) -> list:
        if self.robot is None:
            return []
        tracker = self.robot.sensors.tracker
        tracker.push(t, self.robot.plant.state.P)
        return tracker.pop_due(t)

    def true_position(self):
        return None if self.robot is None else self.robot.plant.state.P

    def holding_torque(self):
        if self.robot is not None:
            return self.robot.plant.holding_torque()
        return self.backend.read().torque

    def set_fault(self, name: str, value, t: float) -> None:
        """fault.drive / fault.drive_node on the simulated drives (in this process); the sensor faults of
        the simulated plant are the sim backend's."""
        if name not in ('drive', 'drive_node'):
            if value and name != 'nan_burst_duration':
                raise ValueError(f"fault.{name} = {value!r}: not on the canopen backend (a sensor fault of the "
                                 'sim backend)')
            return
        if name == 'drive_node':
            self.drive_node = int(value)
            return
        if value and self.simulation is None:
            raise ValueError(f'fault.drive = {value!r}: needs the simulated drives in this process '
                             '(canopen.interface virtual)')
        if not value:
            return
        if value == 'bus_off':
            self.bus_switch.off = True               # the master's sends fail, it hears nothing
        elif value == 'master_stall':
            self.stall = MASTER_STALL_FACTOR * self.backend.timing.rpdo_timeout
        else:
            inject_drive_fault(self.simulation, value, self.drive_node)
        if self.injection is None:
            self.injection = {'fault': value, 'node': 0 if value in MASTER_FAULTS else self.drive_node,
                              'wall_time': time.monotonic()}

    def faults_active(self) -> list[str]:
        return [f'{f.reason}@{f.node}' for f in self.backend.faults()]

    def report(self) -> dict:
        """The bus's timing (wall ms): SYNC -> the last TPDO of it, and between SYNCs; the plant's share; the
        first fault.drive injection and what followed (wall s, time.monotonic; ms after the injection)."""
        out = {'name': self.name, 'faults': [f._asdict() for f in self.backend.faults()]}
        if self.injection is not None:
            out['injection'] = injection_report(self.injection, self.all_braked, self.first_fault)
        series = {'sync_to_last_tpdo_ms': self.backend.latencies, 'sync_interval_ms': self.backend.sync_intervals}
        if self.simulation is not None:
            series['plant_step_ms'] = self.simulation.physics_times
        for key, values in series.items():
            v = np.asarray(values, dtype=float) * 1e3
            out[key] = {'n': int(v.size)} if not v.size else {
                'n': int(v.size), 'median': float(np.median(v)), 'mean': float(v.mean()), 'std': float(v.std()),
                'p99': float(np.percentile(v, 99)), 'max': float(v.max())}
        return out


def injection_report(injection: dict, all_braked: float | None, first_fault) -> dict:
    """The stats file's record of a fault.drive injection: its wall time, when all four simulated drums were
    braked and the first hardware fault (None: not seen), each also in ms after the injection (a negative
    time: already braked before it, e.g. refuse_enable at start-up)."""
    t0 = injection['wall_time']
    out = {**injection, 'all_braked_wall_time': all_braked,
           'to_all_braked_ms': None if all_braked is None else 1e3 * (all_braked - t0), 'first_fault': None}
    if first_fault is not None:
        out['first_fault'] = {'reason': first_fault.reason, 'node': first_fault.node,
                              'wall_time': first_fault.wall_time, 'to_fault_ms': 1e3 * (first_fault.wall_time - t0)}
    return out


def inject_drive_fault(simulation, fault: str, node: int) -> None:
    """One of DRIVE_FAULTS but MASTER_FAULTS (CanopenHardware's) on simulated drive `node`
    (cdlr_canopen.cia402_sim.Cia402Simulation)."""
    if fault == 'heartbeat_stop':
        simulation.silence_heartbeat(node)
    elif fault in EMCY_CODES:
        simulation.inject_emcy(node, EMCY_CODES[fault])
    elif fault == 'refuse_enable':
        simulation.drive(node).refuse_enable = True
    elif fault == 'pdo_stop':
        simulation.muted_tpdos.add(node)
    else:
        raise ValueError(f'fault.drive = {fault!r}: one of {DRIVE_FAULTS}')


def open_canopen(settings: CanopenSettings, period: float, servo_velocity_gain: float,
                 robot=None) -> CanopenHardware:
    """The CANopen backend on its bus, started (drums braked). robot: the simulated drives' physics, for
    interface virtual (they run in this process, on the same virtual channel)."""
    import uuid

    import can

    from cdlr_canopen.cia402_sim import Cia402Simulation, SwitchableBus
    from cdlr_canopen.eds import DRIVE_EDS, LOAD_CELL_EDS
    from cdlr_canopen.master import CanopenBackend

    timing = settings.timing(period)
    mode = settings.mode if settings.mode != 'auto' else ('csv' if servo_velocity_gain > 0 else 'cst')
    simulation = bus_switch = None
    if settings.interface == 'virtual':
        channel = settings.channel or f'cdlr-driver-{uuid.uuid4().hex[:8]}'
        simulation = Cia402Simulation(can.Bus(interface='virtual', channel=channel), robot,
                                      default_period=period)
        bus = bus_switch = SwitchableBus(can.Bus(interface='virtual', channel=channel))    # fault.drive bus_off
    elif settings.interface == 'loopback':
        from cdlr_canopen.loopback_bus import LoopbackBus
        bus = LoopbackBus(settings.port, settings.peer_port)
    else:
        bus = can.Bus(interface=settings.interface, channel=settings.channel or 'can0')
    backend = CanopenBackend(bus, drive_eds=settings.eds or DRIVE_EDS,
                             load_cell_eds=settings.load_cell_eds or LOAD_CELL_EDS, timing=timing, mode=mode)
    hardware = CanopenHardware(backend, simulation, bus_switch)
    try:
        hardware.start()
    except BaseException as exc:
        hardware.close()
        if isinstance(exc, Exception) and not isinstance(exc, RuntimeError):    # an SDO error, a CAN error
            raise RuntimeError(f'CANopen start-up: {type(exc).__name__}: {exc}') from exc
        raise
    return hardware
