"""Simulated CDLR hardware driver: `ros2 run cdlr_driver driver`.

Integrates the cdlr_sim plant, publishes encoders, tensions and the optical
tracker from the sensor models, applies motor commands through a simulated
servo drive, and brakes (locks the drums) on e-stop, on an unsafe heartbeat,
and when commands or the supervisor's heartbeat stop arriving.

Two clock modes: `wall` (real time, absolute-deadline loop) and `sim`
(publishes /clock; with `lockstep` the plant advances one control period only
when the controller's command for the previous sensor sample and the
supervisor's heartbeat for it have arrived, so runs are deterministic and may
run faster than real time).

This node is a shell: every decision (command validation, watchdogs, brake,
reset, exclusive inputs, the lockstep gate) is made by core.DriverCore, when to
step by loop.DriverLoop, and the plant and sensors are hardware.SimulatedHardware;
here are the parameters, the ROS interfaces and the message conversion.
"""
from __future__ import annotations

import json
import os
import time
from dataclasses import replace

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PointStamped, Pose, PoseArray, WrenchStamped
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64, Float64MultiArray
from std_srvs.srv import Trigger

import cdlr_common as rc
from cdlr_common import fastcdr, inprocess, profiling
from cdlr_sim.patient_params import HARDWARE_PARAMS, hardware_from_params, patient_from_params, patient_params
from cdlr_sim.sensors import ideal_sensor_config

from .core import DriverCore, DriverSettings, InputPublishers
from .faults import NAN_TARGETS
from .hardware import (
    DRIVE_FAULTS,
    CanopenSettings,
    SimBackend,
    SimulatedHardware,
    apply_period,
    open_canopen,
    start_robot,
)
from .loop import DriverLoop, LoopIO, LoopSettings

PARAMS = [
    *rc.ROBOT_PARAMS,
    *rc.REALTIME_PARAMS,
    rc.Param('clock_mode', 'wall', 'wall: real time; sim: publish /clock', choices=('wall', 'sim')),
    rc.Param('backend', 'sim', 'the hardware: sim (the simulated robot) or canopen (CiA 402 drives and a load-cell '
             'node on a CAN bus, cdlr_canopen; docs/hardware.md)', choices=('sim', 'canopen')),
    rc.Param('canopen.interface', 'virtual', 'canopen: virtual (the simulated drives in this process, the robot of '
             'the hardware preset), loopback (cdlr_canopen.cia402_sim in another process, UDP on 127.0.0.1) or '
             'socketcan (a CAN adapter, vcan)', choices=('virtual', 'loopback', 'socketcan')),
    rc.Param('canopen.channel', '', "canopen: the bus channel (socketcan: can0 when ''; virtual: '' = a fresh one)"),
    rc.Param('canopen.port', 0, 'canopen loopback: the UDP port of this end on 127.0.0.1', lo=0, hi=65535),
    rc.Param('canopen.peer_port', 0, 'canopen loopback: the UDP port of the simulated drives (cia402_sim --port)',
             lo=0, hi=65535),
    rc.Param('canopen.eds', '', "canopen: the drives' EDS/DCF file ('' = cdlr_canopen/data/cdlr_cable_drive.eds)"),
    rc.Param('canopen.load_cell_eds', '', "canopen: the load-cell node's EDS ('' = "
             'cdlr_canopen/data/cdlr_load_cells.eds)'),
    rc.Param('canopen.mode', 'auto', 'canopen: cst (torque), csv (the drive\'s velocity loop on the command\'s '
             'velocity reference, the torque as offset), auto: csv when servo_velocity_gain > 0',
             choices=('auto', 'cst', 'csv')),
    rc.Param('canopen.tpdo_wait', 0.010, 'canopen: wall s a period waits for the TPDOs of its SYNC', lo=1e-4,
             hi=60.0),
    rc.Param('canopen.heartbeat_timeout', 0.060, 'canopen: wall s without a node\'s heartbeat (produced every '
             '20 ms) before heartbeat_lost', lo=0.021, hi=60.0),
    rc.Param('canopen.rpdo_timeout', 0.050, 'canopen: wall s without an RPDO before a drive brakes itself (0x1400 '
             'sub 5); must exceed the period + tpdo_wait, and in lockstep the longest wait for a command',
             lo=0.001, hi=65.0),
    rc.Param('canopen.sdo_timeout', 0.1, 'canopen: wall s per SDO request (start-up, the drives\' state machine, '
             'the brake outputs)', lo=0.001, hi=60.0),
    rc.Param('lockstep', True, 'sim mode: advance only when the command for the last sample arrived'),
    rc.Param('realtime_factor', 1.0, 'sim mode without lockstep: simulated s per wall s (0 = as fast as possible)',
             lo=0.0, hi=1000.0),
    rc.Param('control_rate', 1000.0, 'plant step and encoder rate (Hz)', lo=10.0, hi=10000.0),
    rc.Param('tension_rate', 0.0, 'tension publish rate (Hz); 0 = control_rate', lo=0.0, hi=10000.0),
    rc.Param('tracker_rate', 0.0, 'optical tracker rate (Hz); 0 = robot config value', lo=0.0, hi=10000.0),
    rc.Param('substep', 2.0e-4, 'plant integrator substep (s)', lo=1e-6, hi=1e-2),
    rc.Param('seed', 0, 'seed of every sensor noise source', lo=0, hi=2 ** 31 - 1),
    rc.Param('sensor_noise', True, 'false: ideal sensors (no noise, no dropouts; quantisation kept)'),
    rc.Param('initial_position', [0.25, 0.84, 0.37992], 'start pose of P (m); the plant starts at rest there'),
    rc.Param('servo_velocity_gain', 1.2, 'drive velocity-loop gain (N m s/rad) on the command velocity reference',
             lo=0.0, hi=100.0),
    rc.Param('command_timeout', 0.04, 'brake when no valid motor command for this long (s on the driver\'s clock; '
             'wall: counted from the first sample the controller has not answered, a stall of the driver itself '
             'not counted; sim: simulated s since the last command, lockstep\'s lockstep_wait_timeout judges '
             "first); 40 ms: a dead controller braked within 50 ms on the loopback-only transport (docs/safety.md); "
             'CDLR_TRANSPORT=shm stalls publishers for 333 ms, set 0.5 there',
             lo=0.001, hi=60.0),
    rc.Param('heartbeat_timeout', 0.04, 'brake when a published sample has waited this long for its safety '
             "index (s, counted from the first unanswered sample, a stall of the driver itself not counted; 40 ms: "
             'a dead supervisor braked within 50 ms on the loopback-only transport, docs/safety.md); 0 disables',
             lo=0.0, hi=60.0),
    rc.Param('brake_on_index_below', None, "brake when the heartbeat S_index is below this; unset: the robot "
             "config's stop threshold S* (safety.estop_threshold), resolved at start; <= 0 disables",
             lo=-1.0, hi=1.0, kind='number', optional=True),
    rc.Param('index_arm_tension', 0.0, 'a start from hanging (a limb on a hip): brake_on_index_below applies once '
             'every published tension has stayed at or above this (N, 50 ms low-pass) for index_arm_dwell, '
             "as the supervisor's start_pretension (the same samples: in lockstep both arm at the same one); "
             '0 = from the first heartbeat', lo=0.0, hi=1000.0),
    rc.Param('index_arm_dwell', 0.5, 'with index_arm_tension: every cable up this long (s)', lo=0.0, hi=60.0),
    rc.Param('index_arm_timeout', 6.0, 'with index_arm_tension: not pretensioned within this time of the first '
             'sample (s): the index rule applies from then on', lo=0.0, hi=600.0),
    rc.Param('lockstep_wait_timeout', 0.5,
             'lockstep: wall seconds to wait for the command and heartbeat of a sample before braking; '
             'any clock: at the end of the run (duration), the longest wait for the last sample\'s answers',
             lo=0.001, hi=600.0),
    rc.Param('wait_for_peers', True, 'lockstep: start stepping only once controller and supervisor are connected'),
    rc.Param('min_sensor_subscribers', 2, 'lockstep: start once this many nodes subscribe to encoders and tensions '
             '(controller + supervisor, plus any recorder)', lo=0, hi=100),
    rc.Param('min_truth_subscribers', 0, f'lockstep: start once this many nodes subscribe to {rc.TRUE_POSITION} '
             '(a monitor, a recorder)', lo=0, hi=100),
    *HARDWARE_PARAMS,
    *patient_params('none', leg=True),
    rc.Param('leg_rate', 50.0, f'publish rate of {rc.LEG} with the leg patient (Hz)', lo=0.1, hi=10000.0),
    rc.Param('duration', 0.0, 'stop after this much simulated time (s); 0 = run until SIGINT', lo=0.0, hi=1e7),
    rc.Param('stats_file', '', 'write timing statistics (JSON) here at shutdown'),
    rc.Param('wall_spin_margin', 3.0e-4, 'wall clock: the last this many s before each deadline are polled '
             'instead of slept (sleep wake-up latency); with realtime.priority 0.1 ms is enough', lo=0.0, hi=0.01),
    rc.Param('wall_margin', 'auto', 'wall clock: in the spin margin, poll the callbacks (poll) or busy-wait (busy); '
             'auto: poll with a realtime.priority (the e-stop path), busy-wait without (polling costs a loop '
             'under normal scheduling throughput)', choices=('auto', 'poll', 'busy')),
    rc.Param('stats_warmup', 0.0, 'wall clock: leave the first this many wall s (start-up) out of the timing '
             'statistics', lo=0.0, hi=3600.0),
    rc.Param('diagnostics_rate', 10.0, 'driver diagnostics rate (Hz)', lo=0.1, hi=100.0),
    rc.Param('command_reject_factor', 2.0, 'reject a torque command above this x the motor torque limit '
             '(garbage); between 1x and this it is saturated by the drive and counted', lo=1.0, hi=1e6),
    rc.Param('command_velocity_max', 200.0, 'reject a command whose drum velocity reference exceeds this (rad/s)',
             lo=0.0, hi=1e6, lo_open=True),
    rc.Param('exclusive_inputs', True, 'brake when more than one node publishes motor commands (motor_command and '
             'torque_command together) or the S_index heartbeat: a second commander, or a bag replayed onto a '
             'live robot'),
    rc.Param('exclusive_check_periods', 5,
             'check the publisher counts every this many control periods (~60 us a check)',
             lo=1, hi=100000),
    # fault injection (docs/faults.md); all dynamic
    rc.Param('fault.drive_node', 1, 'fault injection, canopen virtual: the simulated drive (node id) fault.drive '
             'acts on', lo=1, hi=4, dynamic=True),
    rc.Param('fault.drive', '', 'fault injection, canopen virtual: the simulated drive fault.drive_node stops its '
             'heartbeat, sends an EMCY (over_current, following_error), refuses to enable or stops its TPDOs '
             '(pdo_stop); or the master: its bus goes off (bus_off: sends fail, nothing received; the drives '
             'brake by their own deadlines), or it stops stepping for 2 x canopen.rpdo_timeout (master_stall: '
             'the driver thread hangs once, the heartbeat runs on; each drive brakes by its RPDO deadline)',
             choices=DRIVE_FAULTS, dynamic=True),
    rc.Param('fault.cable_break', 0, 'fault injection: 1..4 breaks that cable (0 = none)', lo=0, hi=4, dynamic=True),
    rc.Param('fault.tracker_occlusion', False, 'fault injection: no optical tracker messages', dynamic=True),
    rc.Param('fault.tracker_freeze', False, 'fault injection: the tracker repeats its last value', dynamic=True),
    rc.Param('fault.encoder_freeze', False, 'fault injection: published encoder values stop changing',
             dynamic=True),
    rc.Param('fault.nan_burst', '', 'fault injection: NaN values on this sensor topic for fault.nan_burst_duration',
             choices=NAN_TARGETS, dynamic=True),
    rc.Param('fault.nan_burst_duration', 0.05, 'fault injection: NaN burst length (sensor s)', lo=0.001, hi=600.0,
             dynamic=True),
]
FAULT_PREFIX = 'fault.'


RUN_END_ACK_TIMEOUT = 0.5   # s the driver waits, at most, for every reader to acknowledge the end of its run


class DriverNode(Node):
    """The ROS shell of DriverCore (core.py) and SimulatedHardware (hardware.py)."""

    def __init__(self):
        super().__init__('cdlr_driver')
        p = rc.declare_parameters(self, PARAMS)
        rc.install_parameter_guard(self, PARAMS, on_change=self._on_parameters)
        self.p = p
        self.config = rc.load_robot_config(p)
        settings = DriverSettings.from_params(p, rc.MOTOR_NAMES, self.config.motor_torque_limit,
                                              self.config.estop_threshold)
        self.sim = settings.sim_clock
        self.lockstep = settings.lockstep
        self.dt = settings.period
        if p['index_arm_tension'] > 0 and not p['index_arm_timeout'] > p['index_arm_dwell']:
            raise rc.ParameterError(f"parameter 'index_arm_timeout' = {p['index_arm_timeout']}: must be longer "
                                    f"than index_arm_dwell ({p['index_arm_dwell']} s)", 'index_arm_timeout')
        if p['substep'] > self.dt:
            raise rc.ParameterError(f"parameter 'substep' = {p['substep']}: must not exceed the control period "
                                    f'{self.dt}')
        tracker_rate = p['tracker_rate'] or self.config.sensors.tracker_rate
        sensor_cfg = replace(self.config.sensors, tracker_rate=tracker_rate)
        if not p['sensor_noise']:
            sensor_cfg = ideal_sensor_config(sensor_cfg)
        P0 = p['initial_position']
        hardware, patient = hardware_from_params(p), patient_from_params(p)
        try:
            # the true robot (cdlr_sim.fidelity) with its sensors, command path and patient
            robot = start_robot(self.config, P0, substep=p['substep'], servo_velocity_gain=p['servo_velocity_gain'],
                                hardware=hardware, hardware_seed=p['hardware_seed'], seed=p['seed'],
                                sensors=sensor_cfg, patient=patient)
        except ValueError as exc:
            raise rc.ParameterError(f"parameter 'initial_position' = {list(P0)}: {exc}") from None
        self.hardware = self._open_hardware(p, robot)
        self.leg = self.hardware.robot.leg if self.hardware.robot is not None else None
        self.leg_every = max(1, round(p['control_rate'] / p['leg_rate']))
        self.hardware_name = hardware.preset if self.hardware.robot is not None else 'external'
        self._apply_startup_faults(p)

        q = rc.CONTROL_QOS
        # the streams a composed controller or supervisor reads are also handed over in process
        self.pub_enc = inprocess.publisher(self, JointState, rc.ENCODERS, q)
        self.pub_ten = inprocess.publisher(self, JointState, rc.TENSIONS, q)
        self.pub_opt = inprocess.publisher(self, PointStamped, rc.OPTICAL_POSITION, q)
        self.pub_true = self.create_publisher(PointStamped, rc.TRUE_POSITION, q)
        self.pub_leg = self.create_publisher(PoseArray, rc.LEG, q)
        self.pub_brake = inprocess.publisher(self, Bool, rc.BRAKE, rc.LATCHED_QOS)     # composed: in its order too
        self.pub_run_ended = self.create_publisher(Bool, rc.DRIVER_RUN_ENDED, rc.LATCHED_QOS)
        self.pub_run_ended.publish(Bool(data=False))
        self.pub_diag = self.create_publisher(DiagnosticArray, rc.DRIVER_DIAGNOSTICS, rc.STATUS_QOS)
        self.pub_clock = self.create_publisher(Clock, rc.CLOCK, rc.CLOCK_QOS) if self.sim else None
        self.core = DriverCore(settings, self.hardware.holding_torque(),
                               start_ns=0 if self.sim else self.get_clock().now().nanoseconds,
                               input_publishers=self._input_publishers,
                               name_publishers=self._name_publishers,
                               publish_brake=lambda stopped: self.pub_brake.publish(Bool(data=stopped)),
                               logger=self.get_logger())
        # the hot streams as CDR bytes (cdlr_common.fastcdr; the same bytes rclpy would write)
        self.fast = fastcdr.ENABLED
        self.enc_encoders = fastcdr.JointStateEncoder(rc.MOTOR_NAMES)
        self.enc_tensions = fastcdr.JointStateEncoder(rc.CABLE_NAMES)
        # the e-stop first: the supervisor publishes it before the heartbeat, the EventsExecutor serves in arrival
        # order, and CDLR_EXECUTOR=single serves ready subscriptions in creation order, so it is applied first
        inprocess.subscribe_flag(self, rc.ESTOP, inprocess.combined_flag(self.on_estop), rc.LATCHED_QOS)
        fastcdr.subscribe(self, JointState, rc.MOTOR_COMMAND, fastcdr.decode_joint_state, self.on_motor_command, q,
                          on_error=lambda buf: self.core._reject('command_size'))
        self.create_subscription(Float64MultiArray, rc.TORQUE_COMMAND, self.on_torque_command, q)
        if self.fast:
            inprocess.subscribe_raw(self, Float64, rc.SAFETY_INDEX, self.on_heartbeat_raw, q)
        else:
            self.create_subscription(Float64, rc.SAFETY_INDEX, self.on_heartbeat, q)
        self.create_subscription(WrenchStamped, rc.PATIENT_FORCE, self.on_patient_force, q)
        self.create_service(Trigger, rc.DRIVER_RESET, self.on_reset)
        self.core.publish_brake(self.core.brake.stopped)
        self.diag_every = max(1, round(p['control_rate'] / p['diagnostics_rate']))
        self.loop_settings = LoopSettings.from_params(p, self.dt)
        self.events = 0                  # input callbacks run (the wall loop drains pending ones)
        self.get_logger().info(
            f"driver ready: {p['clock_mode']} clock{' lockstep' if self.lockstep else ''}, "
            f"{p['control_rate']:.0f} Hz, substep {p['substep'] * 1e3:.2f} ms, tracker {tracker_rate:.0f} Hz, "
            f"elastic group {self.config.elastic_group_name}, start {list(P0)}, hardware {self.hardware_name}, "
            f"patient {p['patient_type']}")

    def _apply_startup_faults(self, p: dict) -> None:
        """The fault.* parameters given at start-up (the burst and the drive fault last: they act at once)."""
        last = (FAULT_PREFIX + 'nan_burst', FAULT_PREFIX + 'drive')
        try:
            for k, v in p.items():
                if k.startswith(FAULT_PREFIX) and k not in last and v:
                    self.hardware.set_fault(k[len(FAULT_PREFIX):], v, 0.0)
            for k in last:
                if p[k]:
                    self.hardware.set_fault(k[len(FAULT_PREFIX):], p[k], 0.0)
        except ValueError as exc:
            self.hardware.close()
            raise rc.ParameterError(f'parameter {exc}') from None

    def _open_hardware(self, p: dict, robot):
        """The backend of parameter `backend`: the simulated robot (SimBackend), or the CANopen master
        (with interface virtual, the simulated drives in this process with this robot as their physics)."""
        if p['backend'] == 'sim':
            tension_every = max(1, round(p['control_rate'] / p['tension_rate'])) if p['tension_rate'] else 1
            return SimBackend(SimulatedHardware(robot, tension_every=tension_every), self.dt,
                              clock=lambda: (self.core.elapsed, self.core.step_index))
        settings = CanopenSettings.from_params(p)
        if settings.interface == 'loopback' and not (settings.port and settings.peer_port):
            raise rc.ParameterError("parameter 'canopen.interface' = 'loopback': needs canopen.port and "
                                    'canopen.peer_port (those of cia402_sim --peer-port and --port)')
        for name in ('eds', 'load_cell_eds'):
            path = p[f'canopen.{name}']
            if path and not os.path.isfile(path):
                raise rc.ParameterError(f"parameter 'canopen.{name}' = {path!r}: no such file")
        try:
            settings.timing(self.dt)
        except ValueError as exc:
            raise rc.ParameterError(f"parameter 'canopen.rpdo_timeout' = {settings.rpdo_timeout}: {exc}") from None
        if p['tension_rate'] or p['control_rate'] > 500.0:
            self.get_logger().warning('backend canopen: the load cells come every period (tension_rate ignored); '
                                      'above 500 Hz the bus of 1345 bits a period does not fit 1 Mbit/s')
        try:
            hardware = open_canopen(settings, self.dt, p['servo_velocity_gain'],
                                    robot if settings.interface == 'virtual' else None)
        except (RuntimeError, OSError) as exc:       # no drives on that bus, a port in use, a missing adapter
            raise rc.ParameterError(f"parameter 'backend' = 'canopen' on {settings.interface}: bring-up failed: "
                                    f'{exc}') from None
        self.get_logger().info(f'backend canopen: {settings.interface} bus, mode '
                               f"{'csv' if hardware.csv else 'cst'}, drives started (braked)")
        return hardware

    # ---- inputs ------------------------------------------------------------
    def on_motor_command(self, msg: JointState):
        self.events += 1
        self.core.motor_command(msg.name, msg.effort, msg.velocity, rc.stamp_to_ns(msg.header.stamp))

    def on_torque_command(self, msg: Float64MultiArray):
        self.events += 1
        self.core.torque_command(msg.data)

    def on_heartbeat(self, msg: Float64):
        self.events += 1
        self.core.heartbeat(msg.data)

    def on_heartbeat_raw(self, buf: bytes):
        self.events += 1
        self.core.heartbeat(fastcdr.read_float64(buf))

    def on_estop(self, latched: bool):
        self.events += 1
        self.core.estop(latched)

    def on_patient_force(self, msg: WrenchStamped):
        self.events += 1
        f = msg.wrench.force
        self.core.patient_force((f.x, f.y, f.z))

    def on_reset(self, request, response):
        response.success, response.message = self.core.reset(hardware_reset=self._hardware_reset)
        return response

    def _hardware_reset(self) -> tuple[bool, str]:
        """The backend's reset back through the drives' state machine (braked until the next command)."""
        if self.hardware.reset():
            return True, ''
        return False, '; '.join(f'{f.reason} (node {f.node})' for f in self.hardware.faults()) or 'refused'

    def _on_parameters(self, changes):
        """Run-time changes of the (validated) dynamic fault.* parameters."""
        t = self.core.elapsed
        for name, value in changes.items():
            if name.startswith(FAULT_PREFIX):
                fault = name[len(FAULT_PREFIX):]
                try:
                    self.hardware.set_fault(fault, value, t)
                except ValueError as exc:
                    raise rc.ParameterError(f'parameter {exc}') from None
                self.p[name] = value
                self.core.stats.mark(f'fault_{fault}_wall_ns', time.time_ns())
                self.core.stats.counters.setdefault(f'fault_{fault}_sim_t', t)
                self.get_logger().warning(f'FAULT injected: {name} = {value!r} at t={t:.4f} s')

    def _command_publishers(self) -> int:
        return self.count_publishers(rc.MOTOR_COMMAND) + self.count_publishers(rc.TORQUE_COMMAND)

    def _input_publishers(self) -> InputPublishers:
        return InputPublishers(self._command_publishers(), self.count_publishers(rc.SAFETY_INDEX))

    def _name_publishers(self, reason: str) -> list[str]:
        """Every publisher of the topics of a shared-input stop: 'topic: /namespace/node (gid ...)'."""
        topics = {'multiple_commanders': (rc.MOTOR_COMMAND, rc.TORQUE_COMMAND),
                  'multiple_heartbeat_publishers': (rc.SAFETY_INDEX,)}.get(reason, ())
        return [f'{topic}: {describe_endpoint(info)}' for topic in topics
                for info in self.get_publishers_info_by_topic(topic)]

    # ---- the loop ----------------------------------------------------------
    def publish_sensors(self):
        """One sensor sample out, each sensor as soon as it is sampled: the tracker first (it refers to an
        earlier instant), tensions, encoders (the readers' trigger), then what only analysis reads
        (simulation truth, /clock), off the control loop's critical path."""
        core, hw = self.core, self.hardware
        t = core.elapsed
        t_ns = core.t_ns
        with profiling.section('compute sensors'):
            tracker = hw.tracker_samples(t)
        for t_meas, P_meas in tracker:
            stamp_ns = core.t0_ns + int(round(t_meas * 1e9))
            x, y, z = P_meas.tolist()
            if self.fast:
                self.pub_opt.publish(fastcdr.encode_point_stamped(stamp_ns, rc.BASE_FRAME, x, y, z))
            else:
                self.pub_opt.publish(_point_stamped(stamp_ns, x, y, z))
        with profiling.section('compute sensors'):
            reading = hw.read()
        tensions = reading.tensions
        if tensions is not None:
            core.tensions_published(t, tensions)
            if self.fast:
                self.pub_ten.publish(self.enc_tensions.encode(t_ns, (), (), tensions.tolist()))
            else:
                ten = JointState(name=list(rc.CABLE_NAMES), effort=tensions.tolist())
                rc.ns_to_stamp(t_ns, ten.header.stamp)
                self.pub_ten.publish(ten)
        position, velocity, effort = reading.theta.tolist(), reading.omega.tolist(), reading.torque.tolist()
        truth = hw.true_position()
        if self.fast:
            self.pub_enc.publish(self.enc_encoders.encode(t_ns, position, velocity, effort))
            core.sample_published()
            if truth is not None:
                x, y, z = truth.tolist()
                self.pub_true.publish(fastcdr.encode_point_stamped(t_ns, rc.BASE_FRAME, x, y, z))
            if self.pub_clock is not None:
                self.pub_clock.publish(fastcdr.encode_clock(t_ns))
        else:
            enc = JointState(name=list(rc.MOTOR_NAMES), position=position, velocity=velocity, effort=effort)
            rc.ns_to_stamp(t_ns, enc.header.stamp)
            self.pub_enc.publish(enc)
            core.sample_published()
            if truth is not None:
                self.pub_true.publish(_point_stamped(t_ns, *truth.tolist()))
            if self.pub_clock is not None:
                clock = Clock()
                rc.ns_to_stamp(t_ns, clock.clock)
                self.pub_clock.publish(clock)
        if self.leg is not None and core.step_index % self.leg_every == 0:
            self.publish_leg(t_ns)

    def publish_leg(self, t_ns: int):
        """The leg patient's hip, knee and ankle (PoseArray, frame cdlr_base, identity orientations)."""
        msg = PoseArray()
        rc.ns_to_stamp(t_ns, msg.header.stamp)
        msg.header.frame_id = rc.BASE_FRAME
        for point in self.leg.positions():
            pose = Pose()
            pose.position.x, pose.position.y, pose.position.z = (float(v) for v in point)
            pose.orientation.w = 1.0
            msg.poses.append(pose)
        self.pub_leg.publish(msg)

    def advance(self, now_ns=None):
        """Apply the current command (or the brake) for one control period."""
        core = self.core
        actuation = core.begin_period(now_ns)
        hw = self.hardware
        hw.external_force = core.external_patient_force
        with profiling.section('compute plant'):
            apply_period(hw, actuation, core.stop_reason())
        core.hardware_faults(hw.faults())
        core.end_period()
        profiling.step()
        if core.step_index % self.diag_every == 0:
            self.publish_diagnostics()

    def spin(self, executor, should_stop, serve=None):
        """Run the loop of the clock mode (loop.DriverLoop decides when to step) on this executor; `serve(timeout)`
        serves one round of callbacks (default: the executor's spin_once; composed: the in-process bus's first)."""
        if serve is None:
            def serve(timeout):
                executor.spin_once(timeout_sec=timeout)
        io = LoopIO(serve=serve, events=lambda: self.events,
                    advance=self.advance, publish=self.publish_sensors,
                    now_ns=lambda: self.get_clock().now().nanoseconds, sensor_readers=self._sensor_readers,
                    end_run=self.announce_run_end)
        DriverLoop(self.core, self.loop_settings, io).run(should_stop)

    def announce_run_end(self):
        """The run is over (DriverLoop): latched on topics.DRIVER_RUN_ENDED, and in a last diagnostics message.

        The node is destroyed soon after: the announcement is waited for until every reader has acknowledged
        it (RUN_END_ACK_TIMEOUT at most), or a reader whose copy was lost on the loopback never gets the
        repair (a clean-clone run: a probe received the latched False but not the True)."""
        self.pub_run_ended.publish(Bool(data=True))
        self.publish_diagnostics()
        from rclpy.duration import Duration
        if not self.pub_run_ended.wait_for_all_acked(Duration(nanoseconds=int(RUN_END_ACK_TIMEOUT * 1e9))):
            self.get_logger().warning(f'run end not acknowledged by every reader within {RUN_END_ACK_TIMEOUT} s')

    def _sensor_readers(self) -> tuple[int, int, int]:
        return (self.pub_enc.get_subscription_count(), self.pub_ten.get_subscription_count(),
                self.pub_true.get_subscription_count())

    # ---- reporting ---------------------------------------------------------
    def publish_diagnostics(self):
        d = self.core.diagnostics(self.hardware.faults_active())
        stamp = self.get_clock().now().to_msg() if not self.sim else \
            rc.ns_to_stamp(self.core.t_ns, DiagnosticArray().header.stamp)
        level = DiagnosticStatus.ERROR if d.braked else DiagnosticStatus.OK
        self.pub_diag.publish(rc.diagnostic_array('cdlr_driver', self.hardware.name, level, d.message, d.values, stamp))

    def close(self):
        self.hardware.close()
        path = self.p['stats_file']
        if path:
            with open(path, 'w', encoding='utf-8') as f:
                json.dump({**self.core.report(), 'hardware': self.hardware.report()}, f, indent=1)


def _point_stamped(stamp_ns: int, x: float, y: float, z: float) -> PointStamped:
    m = PointStamped()
    m.header.frame_id = rc.BASE_FRAME
    rc.ns_to_stamp(stamp_ns, m.header.stamp)
    m.point.x, m.point.y, m.point.z = x, y, z
    return m


def describe_endpoint(info) -> str:
    """A publisher as `ros2 topic info -v` names it: its node and its endpoint GID."""
    node = '/'.join(p for p in (info.node_namespace.strip('/'), info.node_name) if p)
    gid = '.'.join(f'{b:02x}' for b in bytes(info.endpoint_gid)[:16])
    return f'/{node} (gid {gid})'


def main(argv=None):
    return rc.run_node('driver', DriverNode, argv)


if __name__ == '__main__':
    raise SystemExit(main())
