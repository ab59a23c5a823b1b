"""Independent safety supervisor: `ros2 run cdlr_safety supervisor`.

Computes S_index from the sensor topics alone (encoder kinematics for P and
its speed, measured cable tensions for the factors; with a calibrated robot
file, its drum radii, reference lengths, pulleys and load-cell gain/offset), never from the
controller's beliefs; publishes it on every sample (the driver's heartbeat),
publishes every factor on diagnostics, and latches /cdlr/estop (reliable,
transient-local) when S_index < S* or a hard limit is crossed; with a limb
on a hip (limb_length > 0), also when the measured tensions overload the limb
or the cuff leaves the limb's length from the hip (supervision.LimbRule). The
reset service refuses while the state is unsafe.

A thin shell: the stop rules and the reset decision are
cdlr_safety.supervision.SafetySupervisor, the wall-clock silence of the sensor
streams is cdlr_safety.watchdog.StreamWatchdog (both ROS-free); the node
converts messages, feeds them in and publishes what comes out.
"""
from __future__ import annotations

import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped
from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64
from std_srvs.srv import Trigger

import cdlr_common as rc
from cdlr_common import fastcdr, inprocess, profiling

from .index import SafetyEvaluator
from .supervision import MissedSamples, SafetySupervisor, SensorReadings, SupervisorLimits
from .watchdog import PERIOD, StreamWatchdog

FACTORS = ('index', 's_struc', 'f_v', 'phi_TP', 'phi_T', 'phi_KP', 'phi_K', 'phi_Pv', 'phi_Ph',
           't_min_p', 't_max_p', 'sigma_min', 'sigma_max')

PARAMS = [
    *rc.ROBOT_PARAMS,
    *rc.REALTIME_PARAMS,
    rc.Param('initial_position', [0.25, 0.84, 0.37992], 'start pose of P (m): first guess of the encoder kinematics'),
    rc.Param('lockstep', False, 'lockstep simulation: evaluate every sample (else only the newest)'),
    rc.Param('sensor_queue_depth', 50, 'lockstep: samples each sensor subscription keeps until evaluated (a '
             'lockstep driver waits for every answer; a bag played into the supervisor does not: as deep as the '
             'bag, so that a starved supervisor evaluates every sample late instead of losing some)',
             lo=1, hi=1000000),
    rc.Param('sync_mode', 'exact', 'exact: pair encoders and tensions with equal stamps; latest: use latest tensions',
             choices=('exact', 'latest')),
    rc.Param('sensor_timeout', 0.5, 'stop when encoders or tensions are silent this long (wall s; above the '
             "middleware's 333 ms publish stalls and the measured stream gaps, docs/realtime.md)",
             lo=0.001, hi=60.0),
    rc.Param('controller_timeout', 0.5, 'stop (controller_silent) when encoder samples have gone this long '
             'without a motor command from the controller (wall s, counted from the first unanswered sample; '
             'watched from its first command on); 0 disables', lo=0.0, hi=60.0),
    rc.Param('slack_threshold', 1.0, 'a measured tension below this is a slack cable (N)', lo=0.0, hi=1000.0),
    rc.Param('tracker_disagreement', 0.003, 'stop when the tracker and the encoder kinematics at the tracker\'s '
             'measurement time differ by more (m)', lo=0.0, hi=10.0),
    rc.Param('tracker_freeze_count', 20, 'stop after this many consecutive identical tracker samples '
             '(frozen tracker; noise makes real samples differ); 0 disables', lo=0, hi=100000),
    rc.Param('tracker_timeout', 0.25, 'stop when no tracker sample for this long (sensor s); 0 disables',
             lo=0.0, hi=60.0),
    rc.Param('reset_min_safe_time', 1.0, 'the state must be safe this long before a reset is accepted (s)',
             lo=0.0, hi=600.0),
    rc.Param('reset_hysteresis', 1.5, 'a reset needs S_index >= this x S*', lo=1.0, hi=100.0),
    rc.Param('start_pretension', 0.0, 'a start from hanging (a limb on a hip): the index and slack rules apply once '
             'every measured tension has stayed at or above this (N, 50 ms low-pass) for start_dwell; before, the '
             "start's checks (not pretensioned within start_timeout, a cable slack after it was up, a non-finite or "
             'over-tension reading) and every other rule; 0 = every rule from the first sample', lo=0.0, hi=1000.0),
    rc.Param('start_dwell', 0.5, 'with start_pretension: every cable pretensioned this long (s)', lo=0.0, hi=60.0),
    rc.Param('start_timeout', 6.0, 'with start_pretension: stop (start_timeout) if not pretensioned within this '
             'time of the first sample (s)', lo=0.0, hi=600.0),
    rc.Param('limb_length', 0.0, 'a limb hinged at limb_hip carries the cuff: its length, hip centre to cuff (m, '
             'as told to the controller); the limb rule stops on limb_overload and limb_length_mismatch, '
             'armed with the index rule (start_pretension); 0 = no limb, the rule is off', lo=0.0, hi=3.0),
    rc.Param('limb_hip', [0.25, 0.84, 1.2], "with a limb: the hip joint centre (m, frame coordinates; E1's)",
             lo=-10.0, hi=10.0),
    rc.Param('limb_max_compression', 80.0, 'with a limb: stop (limb_overload) when the measured tensions load '
             "the limb along its axis with more than this (N: their resultant toward the hip minus the cuff's "
             'weight, one sample). 80 N: E1 on the prosthetic limb (limb_e1, hardware seeds 1-3) reads at most '
             '49 N at a 25 N floor and 53 N at 30 N (true 39 and 48 N: the load cells\' noise and the cable '
             "ringing spread one sample's estimate by -20..+15 N); docs/safety.md", lo=0.0, hi=5000.0),
    rc.Param('limb_length_tolerance', 0.025, 'with a limb: stop (limb_length_mismatch) when |P - hip| from the '
             'encoder kinematics differs from limb_length by more (m). 25 mm: the cuff compresses by '
             'compression / 4 kN/m (20 mm at limb_max_compression), and E1 reads -12.7 to +0.5 mm on the nominal '
             'model at 20-30 N floors (docs/safety.md)', lo=0.0, hi=1.0),
    rc.Param('limb_cuff_mass', 1.0, "with a limb: the cuff's mass (kg); its weight's part along the limb is "
             "taken off the cables' resultant (the controller's limb_cuff_mass)", lo=0.0, hi=100.0),
    rc.Param('estop_republish_period', 1.0, 'republish the e-stop state this often (s)', lo=0.01, hi=60.0),
    rc.Param('diagnostics_rate', 20.0, 'diagnostics rate (Hz)', lo=0.1, hi=1000.0),
]


def supervisor_limits(p: dict) -> SupervisorLimits:
    """The rules' limits from the node's validated parameters; ParameterError naming a bad combination
    (start_pretension vs slack_threshold, start_timeout vs start_dwell, the limb's tolerance vs its length)."""
    limits = SupervisorLimits(slack_threshold=p['slack_threshold'],
                              tracker_disagreement=p['tracker_disagreement'],
                              tracker_timeout=p['tracker_timeout'],
                              tracker_freeze_count=p['tracker_freeze_count'],
                              reset_min_safe_time=p['reset_min_safe_time'],
                              reset_hysteresis=p['reset_hysteresis'],
                              start_pretension=p['start_pretension'], start_dwell=p['start_dwell'],
                              start_timeout=p['start_timeout'],
                              limb_length=p['limb_length'], limb_hip=tuple(p['limb_hip']),
                              limb_max_compression=p['limb_max_compression'],
                              limb_length_tolerance=p['limb_length_tolerance'], limb_cuff_mass=p['limb_cuff_mass'])
    try:
        limits.validate()
    except ValueError as exc:
        raise rc.ParameterError(str(exc), str(exc).split("'")[1] if "'" in str(exc) else None) from None
    return limits


class SupervisorNode(Node):
    def __init__(self):
        super().__init__('cdlr_safety_supervisor')
        p = rc.declare_parameters(self, PARAMS)
        rc.install_parameter_guard(self, PARAMS)
        self.p = p
        self.config = rc.load_robot_config(p)
        self.readings = SensorReadings(self.config, p['initial_position'])
        limits = supervisor_limits(p)
        t0 = time.perf_counter()
        self.evaluator = SafetyEvaluator(self.config, slack_threshold=p['slack_threshold'])
        self.get_logger().info(f'workspace constants ready in {time.perf_counter() - t0:.2f} s')
        self.rules = SafetySupervisor(self.config, self.evaluator, limits)
        self.tracker_P = None
        self.tracker_time = None
        self.rejected = {'encoders': 0, 'tensions': 0, 'optical_position': 0}
        # the wall-clock silence of the sensor streams (the tracker's is a rule on sensor time) and of the
        # controller's answers to the encoder samples (its motor commands)
        answers = {'controller': ('encoders', p['controller_timeout'])} if p['controller_timeout'] > 0 else {}
        timeouts = [p['sensor_timeout'], *(t for _, t in answers.values())]
        self.stream_watchdog = StreamWatchdog(('encoders', 'tensions'), p['sensor_timeout'], answers=answers,
                                              period=min(PERIOD, min(timeouts) / 4))
        self.samples = 0
        # lockstep: the driver's samples that never reached the rules (reported, warned once)
        self.missed = MissedSamples() if p['lockstep'] else None
        self.missed_warned = False
        self.estop_published = None
        self.stop_wall_ns = 0              # wall time the latched condition was observed (e-stop latency benchmark)
        self.last_estop_pub = 0.0

        q = rc.CONTROL_QOS
        # Real time acts on the newest sample only (a backlog is stale data); lockstep needs every one.
        deep = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=p['sensor_queue_depth'],
                          reliability=ReliabilityPolicy.RELIABLE, durability=q.durability)
        sensor_q = deep if p['lockstep'] else rc.LATEST_QOS
        tracker_q = deep if p['lockstep'] else q
        self.pub_index = inprocess.publisher(self, Float64, rc.SAFETY_INDEX, q)       # composed: in process too
        self.pub_diag = self.create_publisher(DiagnosticArray, rc.SAFETY_DIAGNOSTICS, rc.STATUS_QOS)
        self.pub_estop = inprocess.publisher(self, Bool, rc.ESTOP, rc.LATCHED_QOS)    # composed: in its order too
        self.sync = rc.StampSync(self.on_sample, exact=p['sync_mode'] == 'exact')
        # the hot streams as CDR bytes (cdlr_common.fastcdr; the same bytes rclpy would write)
        self.fast = fastcdr.ENABLED
        fastcdr.subscribe_sensor_streams(self, self.on_encoders, self.on_tensions, self.on_tracker, sensor_q,
                                         tracker_q, self.rejected)
        self.create_subscription(Bool, rc.DRIVER_RUN_ENDED, self.on_run_ended, rc.LATCHED_QOS)
        if answers:
            # only its arrival matters: raw bytes, the newest only, best effort (no decoding, no backlog, and
            # no acknowledgements or repairs asked of the controller's reliable writer: a lost command is
            # followed by the next within a period)
            watch_q = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
            inprocess.subscribe_raw(self, JointState, rc.MOTOR_COMMAND, lambda buf: self.stream_arrived('controller'),
                                    watch_q)
        self.last_evaluated = None         # (t, verdict, P, speed) of the last sample, for a diagnostics without one
        self.create_service(Trigger, rc.SAFETY_RESET, self.on_reset)
        self.driver_reset = self.create_client(Trigger, rc.DRIVER_RESET)
        # the stream watchdog measures wall (monotonic) silence, so it runs on a steady clock: with
        # use_sim_time a stalled simulation would stop a sim-time timer, and with it the watchdog
        self.create_timer(self.stream_watchdog.period, self.on_watchdog_tick,
                          clock=RosClock(clock_type=ClockType.STEADY_TIME))
        self.diag_period = 1.0 / p['diagnostics_rate']
        self.last_diag = 0.0
        self.publish_estop(force=True)
        self.get_logger().info(f'supervisor ready: S* = {self.config.estop_threshold}, '
                               f'T^min_max = {self.evaluator.constants.t_min_max:.2f} N, '
                               f'sigma^min_max = {self.evaluator.constants.sigma_min_max:.4g} N/m')

    # ---- inputs ------------------------------------------------------------
    def on_encoders(self, msg: JointState):
        # NaN values pass on to the rules: a broken sensor is a stop, not a dropped message
        if not rc.joint_state_shape_ok(msg, rc.MOTOR_NAMES, 'position', 'velocity'):
            self.rejected['encoders'] += 1
            return
        self.stream_arrived('encoders')
        self.sync.push_primary(msg)

    def on_tensions(self, msg: JointState):
        if not rc.joint_state_shape_ok(msg, rc.CABLE_NAMES, 'effort'):
            self.rejected['tensions'] += 1
            return
        self.stream_arrived('tensions')
        self.sync.push_secondary(msg)

    def stream_arrived(self, stream: str):
        self.stream_watchdog.arrived(stream, time.monotonic())
        self.rules.report_fresh(stream)

    def on_tracker(self, msg: PointStamped):
        sample = rc.tracker_point(msg)
        if sample is None:
            self.rejected['optical_position'] += 1
            if msg.header.frame_id == rc.BASE_FRAME:
                # right frame, NaN/inf value: a broken tracker is a stop, not only a dropped message
                self.rules.tracker_sample(rc.stamp_to_ns(msg.header.stamp) * 1e-9,
                                          (msg.point.x, msg.point.y, msg.point.z))
            return
        self.tracker_time, self.tracker_P = sample
        self.rules.tracker_sample(*sample)

    def on_run_ended(self, msg: Bool):
        """The driver's end of run: from now on the silence of its streams is the end, not a fault."""
        if msg.data == self.rules.run_ended:
            return
        self.rules.run_ended = msg.data
        if msg.data:
            self.stream_watchdog.end_run()
            self.get_logger().info('the driver ended its run: stream silence is no longer a stop')
            if self.last_evaluated is not None:
                self.publish_diagnostics(*self.last_evaluated)
        else:
            self.stream_watchdog.start_run()

    def on_sample(self, enc: JointState, ten: JointState):
        profiling.step()
        with profiling.section('compute safety'):
            return self._evaluate_sample(enc, ten)

    def _evaluate_sample(self, enc: JointState, ten: JointState):
        t_ns = rc.stamp_to_ns(enc.header.stamp)
        t = t_ns * 1e-9
        if self.missed is not None:
            self.missed.add(t_ns)
        P, speed, tensions = self.readings.convert(enc.position, enc.velocity, ten.effort)
        if self.tracker_time is None:
            self.tracker_time = t          # the tracker timeout runs from the first sample
        tracker_fresh = self.tracker_P is not None and (t - self.tracker_time) <= 0.05
        verdict = self.rules.evaluate(t, P, speed, tensions,
                                      tracker_P=self.tracker_P if tracker_fresh else None,
                                      tracker_time=self.tracker_time if self.p['tracker_timeout'] > 0 else None)
        observed_ns = time.time_ns()
        self.samples += 1
        if self.rules.latched and self.estop_published is not True:
            self.stop_wall_ns = observed_ns      # the e-stop latency runs from this observation
        # e-stop first: the driver also brakes on the heartbeat value itself
        self.publish_estop()
        if self.fast:
            self.pub_index.publish(fastcdr.encode_float64(float(verdict.index)))
        else:
            self.pub_index.publish(Float64(data=verdict.index))
        now = time.monotonic()
        self.last_evaluated = (t, verdict, P, speed)
        if now - self.last_diag >= self.diag_period:
            self.last_diag = now
            self.publish_diagnostics(t, verdict, P, speed)

    # ---- outputs -----------------------------------------------------------
    def publish_estop(self, force=False):
        latched = self.rules.latched
        now = time.monotonic()
        if force or latched != self.estop_published or now - self.last_estop_pub > self.p['estop_republish_period']:
            newly = latched and self.estop_published is not True
            if newly and not self.stop_wall_ns:
                self.stop_wall_ns = time.time_ns()      # a latch outside a sample (the stream watchdog)
            self.pub_estop.publish(Bool(data=latched))
            self.estop_published = latched
            self.last_estop_pub = now
            if newly:      # the log after the publish: formatting and /rosout are not on the stop's path
                self.get_logger().error(f'E-STOP latched: {self.rules.stop.as_text()}')

    def publish_diagnostics(self, t, verdict, P, speed):
        st = DiagnosticStatus()
        st.name = 'cdlr_safety'
        st.hardware_id = 'cdlr'
        st.level = DiagnosticStatus.ERROR if self.rules.latched else (
            DiagnosticStatus.OK if verdict.safe else DiagnosticStatus.WARN)
        st.message = self.rules.status(verdict)
        kv = {'time': f'{t:.6f}', 'estop': str(self.rules.latched).lower(),
              'run_ended': str(self.rules.run_ended).lower(),
              'stop_condition': self.rules.stop.condition if self.rules.stop else '',
              'stop_value': f'{self.rules.stop.value:.6g}' if self.rules.stop else '',
              'stop_time': f'{self.rules.stop.time:.6f}' if self.rules.stop else '',
              'stop_detail': self.rules.stop.detail if self.rules.stop else '',
              'stop_wall_ns': str(self.stop_wall_ns) if self.rules.stop else '',
              'violations': ';'.join(f'{c}={v:.6g}' for c, v, _ in verdict.violations),
              'position': ','.join(f'{x:.5f}' for x in P), 'speed': f'{speed:.5f}',
              'samples': str(self.samples), 'tracker_identical': str(self.rules.tracker_identical),
              'tracker_gap': f'{self.rules.tracker_gap:.6g}', 'tracker_gap_max': f'{self.rules.tracker_gap_max:.6g}',
              'start': self.rules.arming_state,
              'armed_at': '' if self.rules.armed_at is None else f'{self.rules.armed_at:.6f}'}
        if self.rules.limb is not None:
            r = self.rules
            kv.update({'limb_compression': f'{r.limb_compression:.6g}',
                       'limb_compression_max': f'{r.limb_compression_max:.6g}',
                       'limb_length_error': f'{r.limb_length_error:.6g}',
                       'limb_length_error_max': f'{r.limb_length_error_max:.6g}',
                       **{f'{c}_count': str(n) for c, n in r.limb_counts.items()}})
        ev = verdict.evaluation
        if ev is not None:
            for name in FACTORS:
                kv[name] = f'{float(getattr(ev, name)):.6g}'
            kv['reason'] = str(getattr(ev, 'reason', ''))
        kv.update({f'rejected_{k}': str(v) for k, v in self.rejected.items()})
        if self.missed is not None:
            kv['samples_missed'] = str(self.missed.missed)
            self.warn_missed()
        st.values = [KeyValue(key=k, value=v) for k, v in kv.items()]
        arr = DiagnosticArray()
        rc.ns_to_stamp(int(t * 1e9), arr.header.stamp)
        arr.status = [st]
        self.pub_diag.publish(arr)

    def warn_missed(self):
        """Say it once when lockstep samples were lost before the rules saw them (never silently)."""
        if self.missed_warned or not self.missed.missed:
            return
        self.missed_warned = True
        self.get_logger().warning(
            f'lockstep: {self.missed.missed} sensor samples between t={self.missed.first_ns * 1e-9:.3f} and '
            f'{self.missed.last_ns * 1e-9:.3f} s never reached the rules (its sensor queues, sensor_queue_depth='
            f'{self.p["sensor_queue_depth"]}, overwritten while it fell behind, or samples missing at the source); '
            f'the count: samples_missed on /cdlr/safety/diagnostics')

    # ---- watchdog and reset ------------------------------------------------
    def on_watchdog_tick(self):
        for silence in self.stream_watchdog.tick(time.monotonic()):
            self.rules.report_stale(silence.stream, silence.age)
            self.publish_estop()

    def on_reset(self, request, response):
        ok, message = self.rules.request_reset()
        response.success = ok
        response.message = message
        if ok:
            self.stop_wall_ns = 0
            self.publish_estop(force=True)
            if self.driver_reset.service_is_ready():
                # the driver refuses on its own if its watchdogs still see a problem
                self.driver_reset.call_async(Trigger.Request())
            self.get_logger().warning(f'reset: {message}')
        else:
            self.get_logger().info(f'reset {message}')
        return response


def main(argv=None):
    return rc.run_node('supervisor', SupervisorNode, argv)


if __name__ == '__main__':
    raise SystemExit(main())
