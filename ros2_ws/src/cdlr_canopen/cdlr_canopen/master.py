"""CanopenBackend: the HardwareBackend on a CAN bus (CiA 402 drives in CST, a CiA 404-style load-cell node).

python canopen does the SDO client, NMT, EMCY consumer, PDO configuration and decoding (RemoteNode per
node, from the shipped EDS). Hand-rolled here, where the library falls short (hardware.md §5): the
CiA 402 state machine (BaseNode402's setter times out at 0.4 s per step and its reset_from_fault does not
check the fault cleared, #261), the heartbeat-loss watchdog (NmtMaster keeps the last time only), the
PDO-silence watchdog, and one lockstep control cycle: RPDOs, SYNC, wait for the TPDOs of that SYNC.

Start-up: NMT reset communication, boot-ups, configuration in PRE-OPERATIONAL by SDO (0x1017 producer
heartbeat, 0x1016 consumer of the master's heartbeat, 0x1006 cycle period, the PDO mappings of the EDS,
0x6060 = 10 CST checked in 0x6061 and 0x6502, 0x6076 rated torque), the master's heartbeat, NMT start,
a first sample by SDO; the drives wait in SWITCH ON DISABLED with their brakes set until release().
"""
from __future__ import annotations

import logging
import math
import threading
import time
from dataclasses import dataclass

import can
import canopen
import numpy as np
from canopen.sdo.exceptions import SdoError

from . import cia402
from .backend import HardwareBackend, HardwareFault, HardwareReading
from .eds import DRIVE_EDS, DRIVE_IDS, LOAD_CELL_CHANNELS, LOAD_CELL_EDS, LOAD_CELL_ID

log = logging.getLogger(__name__)

MASTER_ID = 0x7F                 # chosen: the master's node id, for its heartbeat (0x77F)
POLL = 0.001                     # s, chosen: how often start-up and the state machine look again
MODES = {'cst': cia402.MODE_CST, 'csv': cia402.MODE_CSV}
COMMS_FAULTS = ('heartbeat_lost', 'pdo_timeout', 'bus_off', 'node_rebooted', 'node_left_operational')


class MasterHeartbeat:
    """The master's heartbeat producer (0x700 + MASTER_ID, OPERATIONAL), a thread that survives a
    failing bus and reports each failed send (python-can's cyclic task dies on the first error)."""

    def __init__(self, network: canopen.Network, period: float, on_error):
        self.network, self.period, self.on_error = network, period, on_error
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name='CANopen master heartbeat', daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(self.period):
            try:
                self.network.send_message(0x700 + MASTER_ID, [0x05])
            except (can.CanError, RuntimeError) as exc:
                self.on_error(exc)

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=1.0)


@dataclass(frozen=True)
class BusTiming:
    """Every time of the bus, all chosen (docs/hardware.md)."""
    period: float = 2e-3                 # s: SYNC period = control period; 500 Hz fits 1 Mbit/s (busload)
    heartbeat_producer: float = 0.020    # s: each node's 0x1017
    heartbeat_timeout: float = 0.060     # s: 3 producer periods; a consumer time must exceed the producer [H10]
    master_heartbeat: float = 0.020      # s: the master's heartbeat, consumed by the drives (0x1016)
    tpdo_wait: float = 0.010             # s: how long a step waits for the TPDOs of its SYNC
    pdo_miss_limit: int = 3              # consecutive periods without a node's TPDO -> pdo_timeout
    boot_timeout: float = 2.0            # s: boot-ups and NMT start
    enable_timeout: float = 0.5          # s per drive to reach OPERATION ENABLED (python canopen: 0.8 s)
    rpdo_timeout: float = 0.050          # s: a drive without RPDO for this long brakes itself (0x1400 sub 5)
    sdo_timeout: float = 0.1             # s per SDO request

    def __post_init__(self):
        if not self.heartbeat_timeout > self.heartbeat_producer:
            raise ValueError('heartbeat_timeout must exceed heartbeat_producer (a consumer time must [H10])')
        if not self.rpdo_timeout > self.period + self.tpdo_wait:
            raise ValueError('rpdo_timeout must exceed period + tpdo_wait: one slow period would brake the drives')


# for in-process harnesses and tests on a loaded machine (2 cores shared): a late frame is not a lost one
LENIENT_TIMING = BusTiming(tpdo_wait=0.25, heartbeat_timeout=0.25, rpdo_timeout=0.5, sdo_timeout=1.0)


class CanopenBackend(HardwareBackend):
    """Four CiA 402 cable drives and a load-cell amplifier on one bus (see the module docstring).

    bus: a python-can bus (virtual, socketcan, udp_multicast...). paced: step() waits for the next
    period on the wall clock before its SYNC (False: lockstep, as fast as the bus answers).
    mode: 'cst' (torque: RPDO1 {0x6040, 0x6071}) or 'csv' (the drive's velocity loop on the actuation's
    velocity reference with its torque as the offset: RPDO1 remapped to {0x6040, 0x60FF, 0x60B2}).
    """

    def __init__(self, bus: can.BusABC, *, drive_ids=DRIVE_IDS, load_cell_id=LOAD_CELL_ID, drive_eds=DRIVE_EDS,
                 load_cell_eds=LOAD_CELL_EDS, timing: BusTiming = BusTiming(), paced: bool = False,
                 mode: str = 'cst'):
        if mode not in MODES:
            raise ValueError(f"mode = {mode!r}: expected 'cst' or 'csv'")
        self.timing, self.paced, self.mode = timing, paced, MODES[mode]
        self.network = canopen.Network(bus)
        # the notifier polls every 50 ms and is joined on disconnect, before its bus shuts down (chosen)
        self.network.NOTIFIER_CYCLE, self.network.NOTIFIER_SHUTDOWN_TIMEOUT = 0.05, 0.5
        self.drives = [self.network.add_node(i, drive_eds) for i in drive_ids]
        self.load_cells = self.network.add_node(load_cell_id, load_cell_eds)
        self.nodes = self.drives + [self.load_cells]
        for node in self.nodes:
            node.sdo.RESPONSE_TIMEOUT = timing.sdo_timeout
            node.nmt.add_heartbeat_callback(lambda state, n=node.id: self._on_heartbeat(n, state))
            node.emcy.add_callback(lambda error, n=node.id: self._on_emcy(n, error))
        self._lock = threading.Condition()
        self._faults: list[HardwareFault] = []
        self._heartbeat_seen: dict[int, float] = {}
        self._nmt_state: dict[int, int] = {}
        self._arrivals: dict[int, tuple[float, dict]] = {}     # TPDO COB-ID -> (monotonic, {index<<8|sub: raw})
        self._expected: list[int] = []
        self._misses = {n.id: 0 for n in self.nodes}
        self._heartbeat_task = None
        self._running = False          # NMT OPERATIONAL reached and watched
        self._braked = True
        self._stop_cycles = 0          # braked periods so far: quick stop first, then disable voltage
        self._brake_outputs_pending = False
        self.brake_reason = 'startup'
        self.controlwords = {d.id: cia402.DISABLE_VOLTAGE for d in self.drives}
        self.scale: dict = {}
        self._reading: HardwareReading | None = None
        self._last_sync = None
        self.latencies: list[float] = []        # s: SYNC sent -> last TPDO of it received
        self.sync_intervals: list[float] = []   # s: between consecutive SYNCs
        self._connected = False

    # ---- faults -----------------------------------------------------------------------------------
    def _fault(self, reason: str, node: int, code: int, detail: str) -> None:
        with self._lock:
            if any(f.reason == reason and f.node == node for f in self._faults):
                return
            self._faults.append(HardwareFault(reason, node, code, detail, time.monotonic()))
        log.warning('hardware fault %s node %d code 0x%04X: %s', reason, node, code, detail)

    def _on_emcy(self, node: int, error) -> None:
        if cia402.is_error_reset(error.code):
            return
        self._fault(cia402.emcy_reason(error.code), node, error.code,
                    f'EMCY 0x{error.code:04X} register 0x{error.register:02X} from node {node}')

    def _on_heartbeat(self, node: int, state: int) -> None:
        self._heartbeat_seen[node] = time.monotonic()
        self._nmt_state[node] = state
        if self._running and state == 0:
            self._fault('node_rebooted', node, 0, f'node {node} sent a boot-up while running')
        elif self._running and state != 5:
            self._fault('node_left_operational', node, state, f'node {node} reports NMT state 0x{state:02X}')

    def _on_send_error(self, exc) -> None:
        self._fault('bus_off', 0, 0, f'CAN send failed: {exc}')

    def faults(self) -> list[HardwareFault]:
        with self._lock:
            return list(self._faults)

    # ---- start-up ---------------------------------------------------------------------------------
    def start(self) -> None:
        if not self._connected:
            self.network.connect()
            self._connected = True
        self._running = False
        self._boot_all()
        for node in self.nodes:
            self._configure_communication(node)
        for drive in self.drives:
            self._configure_drive(drive)
        decimals = [self.load_cells.sdo[0x6132][c].raw for c in range(1, LOAD_CELL_CHANNELS + 1)]
        self.scale['tension'] = np.array([10.0 ** -d for d in decimals])
        self._start_operational()
        stuck = [d.id for d in self.drives if not self._to_switch_on_disabled(d)]
        if stuck:
            raise RuntimeError(f'CANopen start-up: drives {stuck} stay in FAULT after a fault reset')
        self._reading = self._sample_by_sdo()
        self._braked, self._stop_cycles, self._last_sync = True, 0, None

    def _boot_all(self) -> None:
        """NMT reset communication of every node, then every boot-up."""
        self._nmt_state.clear()
        if self._heartbeat_task is not None:
            self._heartbeat_task.stop()
            self._heartbeat_task = None
        self.network.nmt.send_command(0x82)
        self._wait_for(lambda: all(self._nmt_state.get(n.id) in (0, 127) for n in self.nodes), 'boot-up')

    def _wait_for(self, condition, what: str) -> None:
        deadline = time.monotonic() + self.timing.boot_timeout
        while not condition():
            if time.monotonic() > deadline:
                missing = [n.id for n in self.nodes if self._nmt_state.get(n.id) is None]
                self._fault('boot_timeout', missing[0] if missing else 0, 0, f'no {what} from nodes {missing}')
                raise RuntimeError(f'CANopen start-up: no {what} within {self.timing.boot_timeout} s '
                                   f'(NMT states {self._nmt_state})')
            time.sleep(POLL)

    def _configure_communication(self, node) -> None:
        """In PRE-OPERATIONAL by SDO: heartbeats both ways, the cycle period, the PDOs of the EDS."""
        t = self.timing
        node.sdo[0x1017].raw = int(round(t.heartbeat_producer * 1000))
        node.sdo[0x1016][1].raw = MASTER_ID << 16 | int(round(t.heartbeat_timeout * 1000))
        node.sdo[0x1006].raw = int(round(t.period * 1e6))
        if 0x1400 in node.object_dictionary:                   # RPDO deadline: event timer on an RPDO
            node.sdo[0x1400][5].raw = int(round(t.rpdo_timeout * 1000))
        for pdo in (node.tpdo, node.rpdo):
            pdo.read(from_od=True)
        if self.mode == cia402.MODE_CSV and node in self.drives:
            rpdo = node.rpdo[1]                                # dynamic mapping: 2 + 4 + 2 bytes
            rpdo.clear()
            for index in (0x6040, 0x60FF, 0x60B2):
                rpdo.add_variable(index)
        for pdo in (node.tpdo, node.rpdo):
            pdo.save()
        for pdo_map in node.tpdo.map.values():
            if pdo_map.enabled and pdo_map.cob_id not in self._expected:
                self._expected.append(pdo_map.cob_id)
                pdo_map.add_callback(self._on_tpdo)

    def _configure_drive(self, drive) -> None:
        supported = drive.sdo[0x6502].raw
        if not supported & (1 << cia402.SUPPORTED_MODE_BIT[self.mode]):
            self._fault('mode_unsupported', drive.id, supported, f'drive {drive.id}: 0x6502 lacks mode {self.mode}')
            raise RuntimeError(f'drive {drive.id} does not support mode {self.mode} (0x6502 = 0x{supported:08X})')
        drive.sdo[0x6060].raw = self.mode
        shown = drive.sdo[0x6061].raw
        if shown != self.mode:
            self._fault('mode_refused', drive.id, shown, f'drive {drive.id}: 0x6061 = {shown} after 0x6060 = '
                        f'{self.mode}')
            raise RuntimeError(f'drive {drive.id} did not switch to mode {self.mode} (0x6061 = {shown})')
        rated = drive.sdo[0x6076].raw / 1000.0                 # mN m -> N m, the base of every per mille
        counts = drive.sdo[0x2000].raw
        self.scale.setdefault('rated_torque', {})[drive.id] = rated
        self.scale.setdefault('max_torque', {})[drive.id] = drive.sdo[0x6072].raw
        self.scale.setdefault('radians_per_count', {})[drive.id] = 2.0 * math.pi / counts
        self.scale.setdefault('velocity_units', {})[drive.id] = drive.sdo[0x2001].raw

    def _start_operational(self) -> None:
        self._heartbeat_task = MasterHeartbeat(self.network, self.timing.master_heartbeat, self._on_send_error)
        self.network.nmt.send_command(0x01)
        self._wait_for(lambda: all(self._nmt_state.get(n.id) == 5 for n in self.nodes), 'OPERATIONAL heartbeat')
        self._misses = {n.id: 0 for n in self.nodes}
        self._running = True

    def _sample_by_sdo(self) -> HardwareReading:
        """The first sample, before any SYNC: 0x6064, 0x606C, 0x6077 and 0x9130 read by SDO."""
        raw = {}
        for d in self.drives:
            raw[d.id] = {0x606400: d.sdo[0x6064].raw, 0x606C00: d.sdo[0x606C].raw, 0x607700: d.sdo[0x6077].raw}
        cells = {0x913000 | c: self.load_cells.sdo[0x9130][c].raw for c in range(1, LOAD_CELL_CHANNELS + 1)}
        return self._decode(raw, cells)

    # ---- the CiA 402 state machine by SDO ---------------------------------------------------------
    def _drive_state(self, drive) -> tuple[str, int]:
        statusword = drive.sdo[0x6041].raw
        return cia402.state_of(statusword), statusword

    def _walk(self, drive, target: str, commands: dict) -> tuple[bool, int]:
        """Write controlwords (commands: state -> controlword) until the drive shows target or times out."""
        deadline = time.monotonic() + self.timing.enable_timeout
        previous = self.controlwords[drive.id]
        while True:
            state, statusword = self._drive_state(drive)
            if state == target:
                return True, statusword
            if time.monotonic() > deadline:
                return False, statusword
            command = commands.get(state, cia402.DISABLE_VOLTAGE)
            if command == cia402.FAULT_RESET and previous & 0x80:
                command = cia402.DISABLE_VOLTAGE               # bit 7 low first: reset acts on the rising edge
            drive.sdo[0x6040].raw = command
            previous = self.controlwords[drive.id] = command
            time.sleep(POLL / 2)

    def _to_switch_on_disabled(self, drive) -> bool:
        ok, statusword = self._walk(drive, 'SWITCH ON DISABLED', {'FAULT': cia402.FAULT_RESET})
        if not ok:
            self._fault('fault_reset_failed', drive.id, statusword,
                        f'drive {drive.id} stays {cia402.state_of(statusword)} after fault reset')
        return ok

    # ---- release, brake, reset --------------------------------------------------------------------
    def release(self, torque=None) -> bool:
        """Enable every drive (holding `torque` N m in 0x6071 or 0x60B2 first, if given), lift the brakes."""
        if self.faults():
            return False
        for k, drive in enumerate(self.drives):
            if torque is not None:
                index = 0x6071 if self.mode == cia402.MODE_CST else 0x60B2
                drive.sdo[index].raw = self._torque_raw(drive.id, float(torque[k]))
                if self.mode == cia402.MODE_CSV:
                    drive.sdo[0x60FF].raw = 0
            ok, statusword = self._walk(drive, 'OPERATION ENABLED', cia402.NEXT_TOWARDS_ENABLED)
            if not ok:
                self._fault('enable_refused', drive.id, statusword, f'drive {drive.id} stays '
                            f'{cia402.state_of(statusword)} (statusword 0x{statusword:04X}) when enabled')
                self.engage_brake('enable_refused')
                self._set_brake_outputs()                      # the drives answer: brake them now
                return False
        for drive in self.drives:
            drive.sdo[0x60FE][1].raw = 0                       # brake output off: the brakes lift
        self.controlwords = {d.id: cia402.ENABLE_OPERATION for d in self.drives}
        self._braked, self._stop_cycles = False, 0
        return True

    def engage_brake(self, reason: str) -> None:
        """Latch the stop: the next period's RPDOs carry quick stop, then the brake outputs are set."""
        if self._braked:
            return
        self._braked, self._stop_cycles, self.brake_reason = True, 0, reason
        self._brake_outputs_pending = True

    def _set_brake_outputs(self) -> None:
        """0x60FE brake bit on every drive that answers, by SDO: after the quick stop went out, since a
        drive that does not answer costs an SDO timeout."""
        self._brake_outputs_pending = False
        if any(f.reason == 'bus_off' for f in self.faults()):
            return
        lost = {f.node for f in self.faults() if f.reason in ('heartbeat_lost', 'pdo_timeout')}
        for drive in self.drives:
            if drive.id in lost:
                continue
            try:
                drive.sdo[0x60FE][1].raw = 1
            except (SdoError, can.CanError) as exc:
                log.warning('drive %d: brake output not confirmed (%s)', drive.id, exc)

    @property
    def braked(self) -> bool:
        return self._braked

    def reset(self) -> bool:
        """Back through the state machine: a full start-up after a communication fault, else the fault
        reset of each drive (checked, unlike python canopen's); braked until release()."""
        comms = any(f.reason in COMMS_FAULTS for f in self.faults())
        try:
            if comms:
                self.start()
            elif not all(self._to_switch_on_disabled(d) for d in self.drives):
                return False
        except (RuntimeError, SdoError, can.CanError) as exc:
            self._fault('reset_failed', 0, 0, str(exc))
            return False
        # a node's frames arrive in order: every EMCY sent before its checked fault reset is in by now
        done = time.monotonic()
        with self._lock:
            self._faults = [f for f in self._faults if f.wall_time > done]
        self._braked, self._stop_cycles = True, 0
        return not self.faults()

    def close(self) -> None:
        try:
            if self._connected and not any(f.reason == 'bus_off' for f in self.faults()):
                self.engage_brake('close')
                self.step(None)
        finally:
            if self._heartbeat_task is not None:
                self._heartbeat_task.stop()
            self._running = False
            if self._connected:
                self.network.disconnect()
            self._connected = False

    # ---- one control period -----------------------------------------------------------------------
    def _torque_raw(self, node_id: int, torque: float) -> int:
        """N m -> 0x6071 per mille of the rated torque (0x6076), clipped to 0x6072."""
        limit = self.scale['max_torque'][node_id]
        return int(np.clip(round(torque / self.scale['rated_torque'][node_id] * 1000.0), -limit, limit))

    def _velocity_raw(self, node_id: int, velocity: float) -> int:
        """rad/s -> 0x60FF in the units of 0x606C (0x2001 per count/s)."""
        raw = round(velocity / self.scale['radians_per_count'][node_id] * self.scale['velocity_units'][node_id])
        return int(np.clip(raw, -2 ** 31, 2 ** 31 - 1))

    def _commands(self, actuation) -> list[dict]:
        """Per drive {RPDO object: raw value} for this period."""
        if actuation is not None and (actuation.velocity is None) != (self.mode == cia402.MODE_CST):
            raise ValueError('a velocity reference needs mode csv, none needs mode cst '
                             f'(this backend runs mode {self.mode})')
        if actuation is None and not self._braked:
            self.engage_brake('step_without_command')
        if self._braked:
            command = cia402.QUICK_STOP if self._stop_cycles == 0 else cia402.DISABLE_VOLTAGE
            self._stop_cycles += 1
            self.controlwords = {d.id: command for d in self.drives}
            zero = {0x6071: 0} if self.mode == cia402.MODE_CST else {0x60FF: 0, 0x60B2: 0}
            return [{0x6040: command, **zero} for _ in self.drives]
        out = []
        for k, d in enumerate(self.drives):
            torque = self._torque_raw(d.id, float(actuation.torque[k]))
            if self.mode == cia402.MODE_CST:
                out.append({0x6040: cia402.ENABLE_OPERATION, 0x6071: torque})
            else:
                out.append({0x6040: cia402.ENABLE_OPERATION, 0x60B2: torque,
                            0x60FF: self._velocity_raw(d.id, float(actuation.velocity[k]))})
        return out

    def step(self, actuation) -> None:
        self._take_pending_faults()
        commands = self._commands(actuation)
        if any(f.reason == 'bus_off' for f in self.faults()):
            self._reading = self._reading._replace(tensions=None)
            return
        self._pace()
        try:
            for drive, command in zip(self.drives, commands):
                rpdo = drive.rpdo[1]
                for index, value in command.items():
                    rpdo[index].raw = value
                rpdo.transmit()
            sent = time.monotonic()
            self.network.sync.transmit()
        except can.CanError as exc:
            self._on_send_error(exc)
            self.engage_brake('bus_off')
            return
        self._collect(sent)
        self._take_pending_faults()
        if self._brake_outputs_pending and self._stop_cycles > 0:
            self._set_brake_outputs()

    def _pace(self) -> None:
        now = time.monotonic()
        if self.paced and self._last_sync is not None:
            wait = self._last_sync + self.timing.period - now
            if wait > 0:
                time.sleep(wait)
                now = time.monotonic()
        if self._last_sync is not None:
            self.sync_intervals.append(now - self._last_sync)
        self._last_sync = now

    def _on_tpdo(self, pdo_map) -> None:
        values = {var.index << 8 | var.subindex: var.raw for var in pdo_map.map}
        with self._lock:
            self._arrivals[pdo_map.cob_id] = (time.monotonic(), values)
            self._lock.notify_all()

    def _collect(self, sent: float) -> None:
        """Wait for the TPDOs of the SYNC sent at `sent`, decode them, count the missing ones."""
        deadline = sent + self.timing.tpdo_wait
        # a node already lost (no TPDO or heartbeat) is not waited for: each period would otherwise wait the
        # whole tpdo_wait, braked, until the reset (a lockstep graph crawled at one period per tpdo_wait)
        awaited = self._awaited_cobs()
        with self._lock:
            while not all(self._arrivals.get(c, (0.0,))[0] >= sent for c in awaited):
                left = deadline - time.monotonic()
                if left <= 0 or not self._lock.wait(left):
                    break
            fresh = {c: v for c, (t, v) in self._arrivals.items() if t >= sent}
            if len(fresh) == len(self._expected):
                self.latencies.append(max(self._arrivals[c][0] for c in fresh) - sent)
        self._count_misses(fresh)
        raw = {d.id: {} for d in self.drives}
        cells: dict = {}
        for drive in self.drives:
            for pdo_map in drive.tpdo.map.values():
                raw[drive.id].update(fresh.get(pdo_map.cob_id, {}))
        for pdo_map in self.load_cells.tpdo.map.values():
            cells.update(fresh.get(pdo_map.cob_id, {}))
        self._reading = self._decode(raw, cells)
        self._check_states(raw)

    def _awaited_cobs(self) -> list[int]:
        lost = {f.node for f in self.faults() if f.reason in ('heartbeat_lost', 'pdo_timeout')}
        if not lost:
            return self._expected
        skip = {m.cob_id for n in self.nodes if n.id in lost for m in n.tpdo.map.values()}
        return [c for c in self._expected if c not in skip]

    def _count_misses(self, fresh: dict) -> None:
        for node in self.nodes:
            cobs = [m.cob_id for m in node.tpdo.map.values() if m.enabled]
            self._misses[node.id] = 0 if all(c in fresh for c in cobs) else self._misses[node.id] + 1
            if self._misses[node.id] >= self.timing.pdo_miss_limit:
                missing = [f'0x{c:03X}' for c in cobs if c not in fresh]
                self._fault('pdo_timeout', node.id, int(missing[0], 16),
                            f'node {node.id}: no TPDO {", ".join(missing)} for {self._misses[node.id]} periods')

    def _decode(self, raw: dict, cells: dict) -> HardwareReading:
        """Per mille, counts and mN -> N m, rad, rad/s, N; a value missing this period keeps the last."""
        last, n = self._reading, len(self.drives)
        theta, omega, torque = ((np.zeros(n), np.zeros(n), np.zeros(n)) if last is None else
                                (last.theta.copy(), last.omega.copy(), last.torque.copy()))
        for k, drive in enumerate(self.drives):
            r, q = raw[drive.id], self.scale['radians_per_count'][drive.id]
            if 0x606400 in r:
                theta[k] = r[0x606400] * q
            if 0x606C00 in r:
                omega[k] = r[0x606C00] / self.scale['velocity_units'][drive.id] * q
            if 0x607700 in r:
                torque[k] = r[0x607700] / 1000.0 * self.scale['rated_torque'][drive.id]
        keys = [0x913000 | c for c in range(1, LOAD_CELL_CHANNELS + 1)]
        tensions = np.array([cells[k] for k in keys]) * self.scale['tension'] if all(k in cells for k in keys) \
            else None
        return HardwareReading(theta, omega, torque, tensions)

    def _check_states(self, raw: dict) -> None:
        for drive in self.drives:
            statusword = raw[drive.id].get(0x604100)
            if statusword is None:
                continue
            state = cia402.state_of(statusword)
            if state in ('FAULT', 'FAULT REACTION ACTIVE'):
                self._fault('drive_fault', drive.id, statusword, f'drive {drive.id} in {state}')
            elif not self._braked and state != 'OPERATION ENABLED':
                self._fault('drive_disabled', drive.id, statusword, f'drive {drive.id} left OPERATION ENABLED: '
                            f'{state}')

    def _take_pending_faults(self) -> None:
        """The heartbeat watchdog, then a brake for any fault not yet braked for."""
        now = time.monotonic()
        for node in self.nodes:
            seen = self._heartbeat_seen.get(node.id)
            if self._running and seen is not None and now - seen > self.timing.heartbeat_timeout:
                self._fault('heartbeat_lost', node.id, 0x8130,
                            f'node {node.id}: no heartbeat for {1e3 * (now - seen):.0f} ms')
        faults = self.faults()
        if faults and not self._braked:
            self.engage_brake(faults[0].reason)

    def read(self) -> HardwareReading:
        return self._reading
