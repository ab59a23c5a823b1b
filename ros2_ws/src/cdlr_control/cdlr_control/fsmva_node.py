"""FSMVA controller node: `ros2 run cdlr_control fsmva`.

A thin ROS shell around cdlr_control.controller.FsmvaController (the
ROS-free rule class, as ros2_controllers separates the admittance rule from its
controller): it pairs each encoder sample with the tension sample of the same
stamp, feeds them with the tracker samples and the latest S_index to the
controller, and publishes the motor command stamped with the sensor sample it
was computed from. When the controller starts, freezes and resumes, and which
S_index each lockstep step waits for, is decided by cdlr_control.gate.ControlGate
(ROS-free too); the node converts the messages and applies its verdicts. Every controller parameter (the library's table
controller.PARAMETERS) is a ROS parameter of the same dotted name (e.g.
`admittance.mode`, `smc.phi`, `admittance.active.alpha`), declared and guarded by
the shared cdlr_common helpers like the node's own: validated at start, the
dynamic ones changeable while running, the others refused naming them.
"""
from __future__ import annotations

import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped, WrenchStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

import cdlr_common as rc
from cdlr_common import fastcdr, inprocess, profiling

from .controller import PARAMETERS, RENAMED_PARAMETERS, FsmvaController
from .gate import FREEZE, ControlGate

NODE_PARAMS = [
    *rc.ROBOT_PARAMS,
    *rc.REALTIME_PARAMS,
    rc.Param('lockstep', False, 'deterministic lockstep: wait for the S_index of the previous sample'),
    rc.Param('wait_for_index', True, 'lockstep: wait for S_index at all (false when running without supervisor)'),
    rc.Param('sync_mode', 'exact', 'exact: pair encoders and tensions with equal stamps; latest',
             choices=('exact', 'latest')),
    rc.Param('status_rate', 50.0, 'controller_state rate (Hz)', lo=0.1, hi=1000.0),
    rc.Param('publish_references', True, f'publish {rc.REFERENCE}, commanded_position, interaction_force'),
]


def controller_params(config) -> list[rc.Param]:
    """The controller's parameters (cdlr_control.controller.PARAMETERS) as ROS parameters.

    Their defaults are the library's for this robot (smc.servo_velocity_gain = J_m K).
    """
    defaults = FsmvaController(config).get_parameters()
    return [rc.Param.from_spec(spec, default=defaults[spec.name]) for spec in PARAMETERS]


def refuse_renamed_parameters(node) -> None:
    """ParameterError for a value given under a retired name (-p admittance:=small): ROS would ignore it."""
    given = getattr(node, '_parameter_overrides', {})     # rclpy's -p / --params-file / parameter_overrides
    for old, new in RENAMED_PARAMETERS.items():
        if old in given:
            raise rc.ParameterError(f"parameter '{old}': unknown parameter, renamed to '{new}' (set {new} instead)",
                                    old)


class FsmvaNode(Node):
    def __init__(self, **node_options):
        super().__init__('cdlr_fsmva', **node_options)
        refuse_renamed_parameters(self)
        p = rc.declare_parameters(self, NODE_PARAMS)
        self.p = p
        self.config = rc.load_robot_config(p)
        ctrl_params = controller_params(self.config)
        values = rc.declare_parameters(self, ctrl_params)
        # only what differs from the library's defaults, so e.g. admittance.mode:=small keeps its preset's M, B, K
        overrides = {q.name: values[q.name] for q in ctrl_params if values[q.name] != q.default}
        try:
            self.ctrl = FsmvaController(self.config, overrides)
        except ValueError as exc:           # a combination, e.g. a passive law below the floors
            raise rc.parameter_error(exc) from None
        rc.install_parameter_guard(self, NODE_PARAMS + ctrl_params, self.on_controller_change)

        self.dt = 1.0 / float(self.ctrl.params.control_rate)
        # start (after the S_index heartbeat), freeze (e-stop, brake) and the lockstep pairing
        self.gate = ControlGate(lockstep=p['lockstep'], wait_for_index=p['wait_for_index'], dt=self.dt)
        self.tracker_buf = []
        self.rejected = {'encoders': 0, 'tensions': 0, 'optical_position': 0, 'safety_index': 0}
        self.status_every = max(1, round(1.0 / (self.dt * p['status_rate'])))
        self.step_cost = []
        self.start_failure_logged = False

        q = rc.CONTROL_QOS
        # Real time acts on the newest sample only (a backlog is stale data); lockstep needs every one.
        sensor_q = q if p['lockstep'] else rc.LATEST_QOS
        self.pub_cmd = inprocess.publisher(self, JointState, rc.MOTOR_COMMAND, q)     # composed: in process too
        self.pub_ref = self.create_publisher(PointStamped, rc.REFERENCE, q)
        self.pub_xc = self.create_publisher(PointStamped, rc.COMMANDED_POSITION, q)
        self.pub_force = self.create_publisher(WrenchStamped, rc.INTERACTION_FORCE, q)
        self.pub_state = self.create_publisher(DiagnosticArray, rc.CONTROLLER_STATE, rc.STATUS_QOS)
        self.sync = rc.StampSync(self.on_sample, exact=p['sync_mode'] == 'exact')
        # the e-stop before the S_index, the brake after the sensor streams: the order in which their
        # publishers send them, for an executor that serves ready subscriptions in creation order (gate.py)
        inprocess.subscribe_flag(self, rc.ESTOP, self.on_estop, rc.LATCHED_QOS)
        # the hot streams as CDR bytes (cdlr_common.fastcdr; the same bytes rclpy would write)
        self.fast = fastcdr.ENABLED
        self.enc_command = fastcdr.JointStateEncoder(rc.MOTOR_NAMES)
        fastcdr.subscribe_sensor_streams(self, self.on_encoders, self.on_tensions, self.on_tracker, sensor_q, q,
                                         self.rejected)
        if self.fast:
            inprocess.subscribe_raw(self, Float64, rc.SAFETY_INDEX,
                                    lambda b: self.on_index_value(fastcdr.read_float64(b)), q)
        else:
            self.create_subscription(Float64, rc.SAFETY_INDEX, self.on_index, q)
        inprocess.subscribe_flag(self, rc.BRAKE, self.on_brake, rc.LATCHED_QOS)
        self._update_freeze()
        params = self.ctrl.get_parameters()
        self.get_logger().info(
            f"fsmva ready: trajectory {params['trajectory']}, admittance {params['admittance.mode']} "
            f"({params['admittance_preset']}), {params['control_rate']:.0f} Hz, servo gain "
            f"{self.ctrl.servo_velocity_gain:.3g} N m s/rad{', lockstep' if p['lockstep'] else ''}")

    def on_controller_change(self, changes: dict) -> None:
        """Run-time change of dynamic controller parameters (the guard has checked each)."""
        self.ctrl.set_parameters(changes)
        self.get_logger().info(f'parameters changed: {changes}')

    # ---- inputs ------------------------------------------------------------
    def on_encoders(self, msg: JointState):
        if not rc.joint_state_shape_ok(msg, rc.MOTOR_NAMES, 'position', 'velocity') \
                or not (rc.all_finite(msg.position) and rc.all_finite(msg.velocity)):
            self.rejected['encoders'] += 1
            return
        self.gate.encoder_arrived()
        self.sync.push_primary(msg)

    def on_tensions(self, msg: JointState):
        if not rc.joint_state_shape_ok(msg, rc.CABLE_NAMES, 'effort') or not rc.all_finite(msg.effort):
            self.rejected['tensions'] += 1
            return
        self.sync.push_secondary(msg)

    def on_tracker(self, msg: PointStamped):
        sample = rc.tracker_point(msg)
        if sample is None:
            self.rejected['optical_position'] += 1
            return
        self.tracker_buf.append(sample)

    def on_index(self, msg: Float64):
        self.on_index_value(msg.data)

    def on_index_value(self, value: float):
        if not self.gate.index_arrived(value):
            self.rejected['safety_index'] += 1
        if self.gate.awaiting_start:
            self._update_freeze()
        self._drain()

    def on_estop(self, latched: bool, path: str = 'dds'):
        self.gate.set_estop(latched, path)
        self._update_freeze()

    def on_brake(self, braked: bool, path: str = 'dds'):
        self.gate.set_brake(braked, path)
        self._update_freeze()

    def _update_freeze(self):
        change = self.gate.transition(self.ctrl.frozen)
        if change is None:
            return
        if change.action == FREEZE:
            self.ctrl.freeze()
        else:
            self.ctrl.resume(self.gate.last_t)
        log = self.get_logger()
        # rclpy keys a logging call site to one severity: a warning and an info need two call sites
        if change.warning:
            log.warning(change.message)
        else:
            log.info(change.message)

    def on_sample(self, enc: JointState, ten: JointState):
        self.gate.push((enc, ten))
        self._drain()

    def _drain(self):
        while (sample := self.gate.next_sample()) is not None:
            self.compute(*sample)

    # ---- the control step --------------------------------------------------
    def compute(self, enc: JointState, ten: JointState):
        c0 = time.perf_counter()
        t = rc.stamp_to_ns(enc.header.stamp) * 1e-9
        tracker, self.tracker_buf = self.tracker_buf, []
        index, age = self.gate.index_for_step(t)
        if self.gate.paired:
            self._update_freeze()         # a stop that applies from this sample on (gate.py)
        with profiling.section('compute controller'):
            cmd, status = self.ctrl.step(t, enc.position, enc.velocity, ten.effort, tracker=tracker or None,
                                         s_index=index, s_index_age=age)
        self.gate.step_done()
        profiling.step()
        stamp_ns = rc.stamp_to_ns(enc.header.stamp)
        if cmd is None:
            self._start_failed()
        else:
            self._publish_command(stamp_ns, cmd)
        if status is not None:
            if self.p['publish_references']:
                self._point(self.pub_ref, stamp_ns, status.X_d)
                self._point(self.pub_xc, stamp_ns, status.X_c)
                fx, fy, fz = status.F_hat.tolist()
                if self.fast:
                    self.pub_force.publish(fastcdr.encode_wrench_stamped(stamp_ns, rc.BASE_FRAME, (fx, fy, fz)))
                else:
                    w = WrenchStamped()
                    rc.ns_to_stamp(stamp_ns, w.header.stamp)
                    w.header.frame_id = rc.BASE_FRAME
                    w.wrench.force.x, w.wrench.force.y, w.wrench.force.z = fx, fy, fz
                    self.pub_force.publish(w)
            if self.gate.processed % self.status_every == 0:
                self.publish_state(stamp_ns, status)
        self.step_cost.append(time.perf_counter() - c0)
        if len(self.step_cost) > 5000:
            self.step_cost = self.step_cost[-1000:]

    def _publish_command(self, stamp_ns: int, cmd) -> None:
        effort = cmd.torque.tolist()
        velocity = [] if cmd.velocity_reference is None else cmd.velocity_reference.tolist()
        position = cmd.angle_reference.tolist()
        if self.fast:
            self.pub_cmd.publish(self.enc_command.encode(stamp_ns, position, velocity, effort))
        else:
            out = JointState(name=list(rc.MOTOR_NAMES), position=position, velocity=velocity, effort=effort)
            rc.ns_to_stamp(stamp_ns, out.header.stamp)
            self.pub_cmd.publish(out)

    def _start_failed(self) -> None:
        """The limb's start failed (FsmvaController.start_decision): no command from now on, said once."""
        if self.start_failure_logged:
            return
        self.start_failure_logged = True
        d = self.ctrl.start_decision
        self.get_logger().error(f'limb start failed ({d.reason}): {d.detail}; no more motor commands: the '
                                f'driver brakes on its command watchdog')

    def _point(self, pub, stamp_ns: int, X):
        x, y, z = X.tolist()
        if self.fast:
            pub.publish(fastcdr.encode_point_stamped(stamp_ns, rc.BASE_FRAME, x, y, z))
            return
        m = PointStamped()
        rc.ns_to_stamp(stamp_ns, m.header.stamp)
        m.header.frame_id = rc.BASE_FRAME
        m.point.x, m.point.y, m.point.z = x, y, z
        pub.publish(m)

    def publish_state(self, stamp_ns: int, s):
        kv = {'mode': s.mode, 'phase': str(s.phase), 'frozen': str(s.frozen).lower(),
              'S_index_used': f'{s.S:.6g}', 'S_index_stale': str(s.s_stale).lower(),
              'feasible': str(bool(s.feasible)).lower(), 'admittance_saturated': str(bool(s.saturated)).lower(),
              't_ref': f'{s.t_ref:.6f}'}
        for i, a in enumerate('xyz'):
            kv[f'M_d_{a}'] = f'{float(s.M_d[i]):.6g}'
            kv[f'B_d_{a}'] = f'{float(s.B_d[i]):.6g}'
            kv[f'K_d_{a}'] = f'{float(s.K_d[i]):.6g}'
            kv[f'dX_{a}'] = f'{float(s.dX[i]):.6g}'
            kv[f'F_hat_{a}'] = f'{float(s.F_hat[i]):.6g}'
        for i in range(4):
            kv[f's_{i + 1}'] = f'{float(s.s[i]):.6g}'
            kv[f'eps_{i + 1}'] = f'{float(s.eps[i]):.6g}'
            kv[f'T_ff_{i + 1}'] = f'{float(s.T_ff[i]):.6g}'
        cost = np.array(self.step_cost[-500:]) * 1e3
        kv['step_cost_ms_p50'] = f'{np.percentile(cost, 50):.4f}'
        kv['step_cost_ms_p99'] = f'{np.percentile(cost, 99):.4f}'
        d = self.ctrl.start_decision
        if d is not None:
            kv['limb_start'] = d.state if not d.failed else f'failed: {d.reason}: {d.detail}'
        kv.update({f'rejected_{k}': str(v) for k, v in self.rejected.items()})
        st = DiagnosticStatus(name='cdlr_fsmva', hardware_id='cdlr',
                              level=DiagnosticStatus.WARN if (s.frozen or s.s_stale) else DiagnosticStatus.OK,
                              message='frozen' if s.frozen else f'{s.mode} ({s.phase})')
        st.values = [KeyValue(key=k, value=v) for k, v in kv.items()]
        arr = DiagnosticArray()
        rc.ns_to_stamp(stamp_ns, arr.header.stamp)
        arr.status = [st]
        self.pub_state.publish(arr)


def main(argv=None):
    return rc.run_node('fsmva', FsmvaNode, argv)


if __name__ == '__main__':
    raise SystemExit(main())
