"""Fault injection over the real graph: every fault ends in braked drums with the expected reason.

    python -m cdlr_experiments.fault_benchmark                    # every fault 5 times, table + results/faults.json
    python -m cdlr_experiments.fault_benchmark -n 20 --faults cable_break,encoder_freeze --json out.json

Each run starts supervisor, controller and driver as processes (the
e1_variable session: lockstep simulated time at 1 kHz, the controller
following a slow waypoint path at ~20 mm/s), waits until the loop runs,
injects one fault and records

* fault -> brake: simulated time from the injection (the driver's own mark of
  the accepted SetParameters change, or the probe's last sample for outside
  faults: kill, publish) to the driver's first stop; the wall time too;
* displacement: max |P_true(t) - P_true(t_fault)| over t >= t_fault
  (rc.TRUE_POSITION, simulation truth); for the cable break also the
  displacement of the same break under a zero-delay brake (the physical bound);
* the driver's brake reasons and the supervisor's latched stop condition.

The scenario table (SCENARIOS) is the single definition of the expected
outcome; test_fault_injection.py runs the same function and asserts it.
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import asdict, dataclass, field

import numpy as np

START = [0.25, 0.84, 0.37992]
# slow motion (~20 mm/s) so that a fault hits a moving limb
MOVING = {'times': [0.0, 0.5, 6.0, 11.5, 17.0],
          'points': [START, START, [0.25, 0.74, 0.40], START, [0.25, 0.74, 0.40]]}
# toward the side wall: S_index falls through S* near x = 0.41 m
TOWARD_WALL = {'times': [0.0, 0.5, 4.5], 'points': [START, START, [0.49, 0.84, 0.5]]}

# Lockstep simulated time (1 kHz): the plant advances only when the controller's command and the
# supervisor's heartbeat for the last sample arrived, so a loaded machine (2 shared cores) slows the
# run down but cannot change what the plant experiences; a silent peer brakes after
# lockstep_wait_timeout wall seconds while the simulated time stands still. The supervisor's
# wall-clock stream watchdog is set above that so the driver's own watchdog decides those faults.
OVERRIDES = {
    'cdlr_driver': {'lockstep_wait_timeout': 3.0},
    'cdlr_fsmva': {'admittance.mode': 'none', 'trajectory': 'waypoints', 'trajectory_params': json.dumps(MOVING)},
    'cdlr_safety_supervisor': {'sensor_timeout': 5.0},
}

ANY_STOP = None   # marker: any driver stop reason
SESSION = 'e1_variable.yaml'


@dataclass(frozen=True)
class Scenario:
    name: str
    kind: str                          # param | kill | publish | trajectory
    detail: object = None              # param dict / process key / publish spec
    supervisor: tuple = ()             # accepted supervisor stop conditions ('' = no stop expected)
    driver: tuple | None = ANY_STOP    # accepted driver brake reasons (None: any stop reason)
    brakes: bool | None = True         # None: may brake, then only with the listed driver reasons
    overrides: dict | None = None      # node parameters of this scenario on top of OVERRIDES
    doc: str = ''


SCENARIOS = {s.name: s for s in [
    # which the supervisor sees first depends on the instant of the break (injected at a wall time): the
    # load cell's lag (sensors.LoadCell) or the drum's free run in the encoder pose drops the index
    Scenario('cable_break', 'param', {'fault.cable_break': 2}, ('slack_cable', 'index_below_threshold'),
             ('estop', 'index_below_threshold'), doc='cable 2 force 0 in the plant, its load cell ~0'),
    Scenario('tracker_occlusion', 'param', {'fault.tracker_occlusion': True}, ('stale_optical_position',),
             ('estop',), doc='no tracker messages'),
    Scenario('tracker_freeze', 'param', {'fault.tracker_freeze': True}, ('tracker_freeze', 'tracker_disagreement'),
             ('estop',), doc='tracker repeats its last value'),
    Scenario('encoder_freeze', 'param', {'fault.encoder_freeze': True}, ('tracker_disagreement',), ('estop',),
             doc='published encoder values stop changing'),
    Scenario('nan_encoders', 'param', {'fault.nan_burst_duration': 0.05, 'fault.nan_burst': 'encoders'},
             ('non_finite_input',), doc='50 ms of NaN encoders'),
    Scenario('nan_tensions', 'param', {'fault.nan_burst_duration': 0.05, 'fault.nan_burst': 'tensions'},
             ('non_finite_input',), doc='50 ms of NaN tensions'),
    Scenario('nan_optical_position', 'param',
             {'fault.nan_burst_duration': 0.05, 'fault.nan_burst': 'optical_position'},
             ('non_finite_input',), ('estop',), doc='50 ms of NaN tracker points'),
    # input hygiene alone: the second-publisher guard is off, so the garbage reaches the checks
    Scenario('garbage_command', 'publish', 'garbage', ('',), (), brakes=False,
             overrides={'cdlr_driver': {'exclusive_inputs': False}},
             doc='NaN/inf/1e9/wrong-size/wrong-name JointState and Float64MultiArray commands, 1 s at 500 Hz each '
                 '(exclusive_inputs off)'),
    # the guard looks every exclusive_check_periods (5): the foreign zero-torque commands may act for a
    # few periods first, and the supervisor may see the index drop and stop too
    Scenario('second_commander', 'publish', 'second_commander', ('', 'index_below_threshold'),
             ('multiple_commanders',),
             doc='a second node sends well-formed zero-torque commands on motor_command'),
    # the supervisor's controller watchdog (controller_timeout, 0.5 s wall) sees the dead controller before
    # the driver's lockstep gate gives up on its command (lockstep_wait_timeout, 3 s here)
    Scenario('controller_killed', 'kill', 'controller', ('controller_silent',), ('estop', 'command_timeout'),
             doc='SIGKILL of the fsmva process'),
    Scenario('supervisor_killed', 'kill', 'supervisor', (), ('heartbeat_timeout',),
             doc='SIGKILL of the supervisor process'),
    Scenario('out_of_safe_region', 'trajectory', TOWARD_WALL, ('index_below_threshold',),
             ('index_below_threshold', 'estop'), doc='path pushed toward the side wall'),
    Scenario('burst_driver_inputs', 'publish', 'burst_driver', ('',), ('multiple_commanders',),
             doc='10x rate of malformed motor_command + torque_command for 1 s'),
    # the burst also reaches the controller (it reads the same sensor topics): starved, it may fall silent
    # for longer than controller_timeout, which the supervisor's controller watchdog then names
    Scenario('burst_supervisor_inputs', 'publish', 'burst_supervisor',
             ('', 'stale_encoders', 'stale_tensions', 'controller_silent'),
             ('command_timeout', 'heartbeat_timeout', 'estop'), brakes=None,
             doc='10x rate of malformed encoders, tensions, optical_position for 1 s'),
    # the heartbeat is the controller's and the driver's input: NaN is unreadable, hence unsafe. The burst
    # floods the controller too (it reads the heartbeat): on a loaded machine it may answer no sample for
    # longer than controller_timeout, which the supervisor names (seen once, a clean-clone suite run, 2026-12-25)
    Scenario('burst_heartbeat', 'publish', 'burst_heartbeat', ('', 'controller_silent'),
             ('index_below_threshold', 'multiple_heartbeat_publishers'),
             doc='10x rate of NaN S_index heartbeats on safety/index for 1 s'),
]}


@dataclass
class FaultResult:
    name: str
    braked: bool
    fault_to_brake_ms: float | None          # simulated time (what the plant experiences)
    displacement_mm: float | None
    ideal_brake_displacement_mm: float | None = None   # cable break: the same break with a zero-delay brake
    fault_to_brake_wall_ms: float | None = None
    fault_time: float | None = None
    tracking_error_mm: float | None = None   # max |P_true - X_d| after the fault (non-braking scenarios)
    brake_time: float | None = None
    driver_reasons: dict = field(default_factory=dict)
    supervisor_stop: str = ''
    supervisor_detail: str = ''
    rejected: dict = field(default_factory=dict)
    supervisor_rejected: dict = field(default_factory=dict)
    saturated_commands: int = 0
    max_applied_torque: float = 0.0
    steps: int = 0
    missed_deadlines: float = 0.0
    exit_codes: dict = field(default_factory=dict)
    bag: dict | None = None
    burst_rate_hz: float | None = None
    shared_input_publishers: dict = field(default_factory=dict)   # a shared-input stop: who published
    logs: str = ''

    def ok(self, scenario: Scenario) -> list[str]:
        """Problems with this result against the scenario's expectation ([] = as expected)."""
        problems = []
        stops = {k for k in self.driver_reasons if not k.startswith('awaiting_')}
        if scenario.brakes:
            if not self.braked:
                problems.append('did not brake')
            if scenario.driver is not None and scenario.driver and not stops & set(scenario.driver):
                problems.append(f'driver reasons {sorted(stops)} not in {scenario.driver}')
        elif scenario.brakes is None:
            if stops - set(scenario.driver or ()):
                problems.append(f'driver reasons {sorted(stops)} beyond the allowed {scenario.driver}')
        elif self.braked:
            problems.append(f'braked ({self.driver_reasons}) though it should not')
        if scenario.supervisor and self.supervisor_stop not in scenario.supervisor:
            problems.append(f'supervisor stop {self.supervisor_stop!r} not in {scenario.supervisor}')
        if self.bag is not None and not self.bag.get('complete'):
            problems.append(f"recorder bag incomplete: {self.bag.get('counts')} for {self.bag.get('steps')} steps")
        for key, code in self.exit_codes.items():
            if code not in (0, -9) and not (scenario.kind == 'kill' and key == scenario.detail):
                problems.append(f'{key} exited with {code}')
        return problems


# ---- helpers -------------------------------------------------------------------
def set_driver_parameters(g, values: dict, timeout: float = 10.0):
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter
    client = g.probe.create_client(SetParameters, '/cdlr_driver/set_parameters')
    if not g.spin_until(client.service_is_ready, timeout):
        raise AssertionError('/cdlr_driver/set_parameters not available')
    req = SetParameters.Request()
    req.parameters = [Parameter(k, value=v).to_parameter_msg() for k, v in values.items()]
    fut = client.call_async(req)
    g.spin_until(fut.done, timeout)
    g.probe.destroy_client(client)
    res = fut.result()
    if res is None or not all(r.successful for r in res.results):
        raise AssertionError(f'set_parameters {values} refused: {res}')
    return res


def kv_of(msg) -> dict:
    return {v.key: v.value for v in msg.status[0].values}


def _garbage_messages(rc):
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray
    names = list(rc.MOTOR_NAMES)
    nan, inf = float('nan'), float('inf')
    js = [JointState(name=names, effort=[nan] * 4), JointState(name=names, effort=[1e9, 0.0, 0.0, 0.0]),
          JointState(name=names, effort=[0.0] * 4, velocity=[inf] * 4),
          JointState(name=names, effort=[1.0] * 3), JointState(name=['a', 'b', 'c', 'd'], effort=[1.0] * 4),
          JointState(name=names, effort=[-1e12] * 4), JointState(name=names, effort=[0.0] * 4, velocity=[1e6] * 4)]
    fm = [Float64MultiArray(data=[nan] * 4), Float64MultiArray(data=[1e9] * 4), Float64MultiArray(data=[1.0] * 3),
          Float64MultiArray(data=[-inf, 0.0, 0.0, 0.0]), Float64MultiArray(data=[])]
    return js, fm


def _publish_loop(g, pubs, rate_hz: float, seconds: float) -> float:
    """Publish pubs[i] = (publisher, [messages]) round robin at up to rate_hz each; returns the achieved rate
    (per publisher).

    Paced in 10 ms batches; after a stall of this process the schedule restarts from now instead of catching
    up: a catch-up sent ~20 batches at one instant, 100 garbage commands within 30 ms where 15 were meant,
    which pushed the controller's command out of the driver's 50-deep queue and braked the garbage-command
    scenario on command_timeout (a clean-clone run under load, 2026-12-25)."""
    period = 1.0 / rate_hz
    batch = max(1, int(round(rate_hz * 0.01)))        # 10 ms batches
    t0 = time.monotonic()
    n = 0
    k = 0
    target = t0
    while time.monotonic() - t0 < seconds:
        for pub, msgs in pubs:
            for j in range(batch):
                m = msgs[(k + j) % len(msgs)]
                if hasattr(m, 'header'):
                    m.header.stamp = g.probe.get_clock().now().to_msg()
                pub.publish(m)
        k += batch
        n += batch
        target += batch * period
        if target < time.monotonic():          # behind: the next batch a whole batch period from now, no burst
            target = time.monotonic() + batch * period
        g.spin_until(lambda: time.monotonic() >= target, max(0.0, target - time.monotonic()) + 0.001)  # noqa: B023
    return n / (time.monotonic() - t0)


def read_bag(path: str):
    """{topic: [(log_time_ns, msg)]} of every message in a bag (rosbags AnyReader)."""
    from pathlib import Path

    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    out: dict[str, list] = {}
    with AnyReader([Path(path)], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        for conn, ts, raw in reader.messages():
            out.setdefault(conn.topic, []).append((ts, reader.deserialize(raw, conn.msgtype)))
    return out


def start_recorder(domain_id: int, out_dir: str, topics=None):
    """The recorder (cdlr_bag's `record`) as a process; topics: its topic arguments (default: every
    topic under the project's namespace)."""
    import cdlr_common as rc
    from cdlr_bringup.session import resolve_executable
    from cdlr_bringup.testing import ros_env
    if topics is None:
        topics = ('-e', f'^{rc.NS}/')
    log = open(out_dir + '.log', 'w', encoding='utf-8')
    proc = subprocess.Popen([resolve_executable('cdlr_bag', 'record'), *topics, '-o', out_dir, '-q'],
                            env=ros_env(domain_id), stdout=log, stderr=subprocess.STDOUT)
    proc.log_file = log
    return proc


def stop_recorder(proc, timeout: float = 20.0) -> int:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    proc.log_file.close()
    return proc.returncode


def bag_summary(path: str, steps: int, brake_ns: int | None) -> dict:
    """What the bag holds, checked against the driver's step count."""
    import cdlr_common as rc
    bag = read_bag(path)
    counts = {t: len(v) for t, v in bag.items()}
    # the driver's own samples: a burst scenario records its malformed messages on the same topics
    driver_sample = {rc.ENCODERS: lambda m: tuple(m.name) == rc.MOTOR_NAMES and len(m.position) == 4,
                     rc.TENSIONS: lambda m: tuple(m.name) == rc.CABLE_NAMES and len(m.effort) == 4,
                     rc.TRUE_POSITION: lambda m: m.header.frame_id == rc.BASE_FRAME}
    samples = {t: sum(1 for _, m in bag.get(t, []) if ok(m)) for t, ok in driver_sample.items()}
    enc = [(t, m) for t, m in bag.get(rc.ENCODERS, []) if driver_sample[rc.ENCODERS](m)]
    stamps = np.array([m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for _, m in enc], dtype=np.int64)
    gaps = np.diff(stamps) * 1e-6 if len(stamps) > 1 else np.zeros(0)
    out = {'counts': counts, 'driver_samples': samples, 'steps': steps,
           'max_encoder_gap_ms': float(gaps.max()) if len(gaps) else None,
           'monotonic': bool(np.all(gaps > 0)) if len(gaps) else True,
           'covers_brake': bool(brake_ns is None or (len(stamps) and stamps[-1] >= brake_ns))}
    # complete: every control-rate sample the driver published is in the bag, in order, through the brake
    out['complete'] = bool(all(n == steps + 1 for n in samples.values()) and out['monotonic']
                           and out['covers_brake'] and (out['max_encoder_gap_ms'] or 0.0) <= 1.0 + 1e-6)
    return out


# ---- one run -------------------------------------------------------------------
def run_fault(name: str, domain_id: int, workdir: str, record: bool = False, fault_at: float = 1.5,
              after: float = 0.6, max_after_wall: float = 20.0, preset: str = 'ideal',
              compose: bool = False) -> FaultResult:
    """One run of a scenario; the fault is injected at simulated time fault_at (the limb moving at
    ~15 mm/s), the run goes on for `after` simulated s after the brake (at most max_after_wall
    wall s: a killed peer makes every lockstep step wait lockstep_wait_timeout). `compose`: the graph's
    nodes in one process (cdlr_bringup.compose; not for the kill scenarios)."""
    sc = SCENARIOS[name]
    os.makedirs(workdir, exist_ok=True)
    stats_file = os.path.join(workdir, f'{name}_driver_stats.json')
    overrides = scenario_overrides(sc, stats_file, record)
    bag_dir = os.path.join(workdir, f'{name}_bag')
    if os.path.exists(bag_dir):
        import shutil
        shutil.rmtree(bag_dir)
    recorder = start_recorder(domain_id, bag_dir) if record else None
    try:
        run = _run_graph(sc, domain_id, overrides, recorder, fault_at, after, max_after_wall, preset, compose)
    finally:
        if recorder is not None:
            stop_recorder(recorder)
    with open(stats_file, encoding='utf-8') as f:
        stats = json.load(f)
    res = _fault_result(sc, run, stats, preset)
    if record:
        res.bag = bag_summary(bag_dir, res.steps, None if res.brake_time is None else int(res.brake_time * 1e9))
    return res


def scenario_overrides(sc: Scenario, stats_file: str, record: bool) -> dict:
    """The node parameters of a scenario's run: OVERRIDES, the driver's stats file, the scenario's own."""
    overrides = json.loads(json.dumps(OVERRIDES))
    overrides['cdlr_driver']['stats_file'] = stats_file
    if sc.kind == 'trajectory':
        overrides['cdlr_fsmva']['trajectory_params'] = json.dumps(sc.detail)
    for node, values in (sc.overrides or {}).items():
        overrides.setdefault(node, {}).update(values)
    if record:
        # lockstep starts only once the recorder is subscribed too: the bag must hold every sample
        overrides['cdlr_driver'].update(min_sensor_subscribers=3, min_truth_subscribers=2)
    return overrides


@dataclass
class _GraphRunOutcome:
    """What the probe saw of one run and when the fault was injected (completed from the driver's stats)."""
    messages: dict
    logs: str
    exit_codes: dict
    t_fault_ns: int | None = None          # wall
    t_fault_sim: float | None = None       # simulated s
    burst_rate: float | None = None


def _run_graph(sc: Scenario, domain_id: int, overrides: dict, recorder, fault_at: float, after: float,
               max_after_wall: float, preset: str, compose: bool = False) -> _GraphRunOutcome:
    """Start the graph, wait until it runs, inject the fault at fault_at, run on `after` s past the brake."""
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PointStamped
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Bool, Float64

    import cdlr_common as rc
    from cdlr_bringup.testing import GraphRun

    topics = {rc.TRUE_POSITION: PointStamped, rc.SAFETY_INDEX: Float64, rc.SAFETY_DIAGNOSTICS: DiagnosticArray,
              rc.DRIVER_DIAGNOSTICS: DiagnosticArray, rc.ENCODERS: JointState, rc.REFERENCE: PointStamped}
    latched = {rc.ESTOP: Bool, rc.BRAKE: Bool}
    graph = GraphRun(domain_id, SESSION, overrides, topics=topics, latched_topics=latched, preset=preset,
                     compose=compose)
    stop_threshold = supervisor_stop_threshold(graph.params)

    def recorder_died():
        return recorder is not None and recorder.poll() is not None
    with graph as g:
        if not g.spin_until(lambda: (len(g.messages[rc.SAFETY_INDEX]) > 200 and g.messages[rc.BRAKE]
                            and not _brake_on(g)) or recorder_died(), 90) or recorder_died():
            raise AssertionError(f'{sc.name}: the graph did not start running\n{g.logs()}')
        g.spin_until(lambda: _sim_now(g) >= fault_at, 120)
        if _brake_on(g):
            raise AssertionError(f'{sc.name}: braked before the fault\n{g.logs()}')
        t_fault_ns, t_fault_sim, burst_rate = _inject(g, sc, stop_threshold)
        if sc.brakes:
            g.spin_until(lambda: _brake_on(g), 20)
        t_end = _sim_now(g) + after
        g.spin_until(lambda: _sim_now(g) >= t_end, max_after_wall)
        messages = {k: list(v) for k, v in g.messages.items()}
        logs = g.logs()
    return _GraphRunOutcome(messages, logs, dict(g.exit_codes), t_fault_ns, t_fault_sim, burst_rate)


def _sim_now(g) -> float:
    """The newest simulated time the probe has seen (the truth stream's stamp; 0 before any)."""
    import cdlr_common as rc
    m = g.messages[rc.TRUE_POSITION]
    return (m[-1].header.stamp.sec + m[-1].header.stamp.nanosec * 1e-9) if m else 0.0


def _brake_on(g) -> bool:
    import cdlr_common as rc
    m = g.messages[rc.BRAKE]
    return bool(m) and m[-1].data


def supervisor_stop_threshold(params: dict) -> float:
    """S* of the supervisor in a graph's parameter sections: its robot config's estop_threshold."""
    import cdlr_common as rc
    values = {'robot_config': '', 'robot_overrides': '',
              **params.get('/**', {}).get('ros__parameters', {}),
              **params.get('cdlr_safety_supervisor', {}).get('ros__parameters', {})}
    return rc.load_robot_config(values).estop_threshold


def _inject(g, sc: Scenario, stop_threshold: float):
    """Inject the scenario's fault; (wall ns, simulated s, burst rate) of it as far as the probe knows."""
    import cdlr_common as rc
    t_fault_ns = t_fault_sim = burst_rate = None
    if sc.kind == 'param':
        t_fault_ns = time.time_ns()
        set_driver_parameters(g, sc.detail)
    elif sc.kind == 'kill':
        t_fault_ns = time.time_ns()
        g.procs[sc.detail].proc.send_signal(signal.SIGKILL)
        t_fault_sim = _sim_now(g)
    elif sc.kind == 'trajectory':
        # the fault is the path itself: wait until it drives S_index below S* (or the drums lock)
        g.spin_until(lambda: _brake_on(g) or any(m.data < stop_threshold
                                                 for m in g.messages[rc.SAFETY_INDEX][-50:]), 90)
    elif sc.kind == 'publish':
        t_fault_ns, t_fault_sim = time.time_ns(), _sim_now(g)
        burst_rate = _publish_fault(g, sc.detail)
    return t_fault_ns, t_fault_sim, burst_rate


def _fault_publishers(g, detail: str) -> dict:
    """The probe's publishers of a publish fault, created at the fault: a second publisher is itself the
    fault the driver reacts to."""
    from geometry_msgs.msg import PointStamped
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64, Float64MultiArray

    import cdlr_common as rc
    q, pubs = rc.CONTROL_QOS, {}
    if detail in ('garbage', 'burst_driver', 'second_commander'):
        pubs['js'] = g.probe.create_publisher(JointState, rc.MOTOR_COMMAND, q)
        pubs['fm'] = g.probe.create_publisher(Float64MultiArray, rc.TORQUE_COMMAND, q)
    elif detail == 'burst_heartbeat':
        pubs['idx'] = g.probe.create_publisher(Float64, rc.SAFETY_INDEX, q)
    else:
        pubs['enc'] = g.probe.create_publisher(JointState, rc.ENCODERS, q)
        pubs['ten'] = g.probe.create_publisher(JointState, rc.TENSIONS, q)
        pubs['opt'] = g.probe.create_publisher(PointStamped, rc.OPTICAL_POSITION, q)
    return pubs


def _publish_fault(g, detail: str) -> float | None:
    """Publish a publish fault's messages (1 s); the achieved rate of the bursts (None for the others)."""
    from geometry_msgs.msg import PointStamped
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64, Float64MultiArray

    import cdlr_common as rc
    pubs = _fault_publishers(g, detail)
    if detail == 'garbage':
        js, fm = _garbage_messages(rc)
        _publish_loop(g, [(pubs['js'], js), (pubs['fm'], fm)], 500.0, 1.0)
    elif detail == 'second_commander':
        # well-formed commands: zero torque and zero drum speed (the limb would sag)
        good = JointState(name=list(rc.MOTOR_NAMES), effort=[0.0] * 4, velocity=[0.0] * 4)
        _publish_loop(g, [(pubs['js'], [good])], 500.0, 1.0)
    elif detail == 'burst_driver':
        bad_js = [JointState(name=['m1', 'm2', 'm3', 'm4'], effort=[0.0] * 4)]
        bad_fm = [Float64MultiArray(data=[0.0] * 5)]
        return _publish_loop(g, [(pubs['js'], bad_js), (pubs['fm'], bad_fm)], 5000.0, 1.0)
    elif detail == 'burst_supervisor':
        enc = [JointState(name=['x1', 'x2', 'x3', 'x4'], position=[0.0] * 4, velocity=[0.0] * 4)]
        ten = [JointState(name=list(rc.CABLE_NAMES), effort=[50.0] * 3)]
        opt = [PointStamped()]
        opt[0].header.frame_id = 'not_cdlr_base'
        return _publish_loop(g, [(pubs['enc'], enc), (pubs['ten'], ten), (pubs['opt'], opt)], 5000.0, 1.0)
    elif detail == 'burst_heartbeat':
        return _publish_loop(g, [(pubs['idx'], [Float64(data=float('nan'))])], 5000.0, 1.0)
    return None


# ---- the run's outcome, from the probe's messages and the driver's stats ---------
def _fault_result(sc: Scenario, run: _GraphRunOutcome, stats: dict, preset: str) -> FaultResult:
    import cdlr_common as rc
    counters, marks = stats.get('counters', {}), stats.get('marks', {})
    brake_ns = marks.get('brake_wall_ns')
    stops = {k: v for k, v in stats.get('brake', {}).items() if not k.startswith('awaiting_')}
    brake_sim = min((v['time'] for v in stops.values()), default=None)
    t_fault_ns, t_fault_sim = run.t_fault_ns, run.t_fault_sim
    if sc.kind == 'param':
        t_fault_ns, t_fault_sim = _parameter_fault_instant(sc, counters, marks, t_fault_ns)
    sup = _supervisor_stop(run.messages[rc.SAFETY_DIAGNOSTICS])
    if sc.kind == 'trajectory':
        # the fault is the first sample with S_index < S* (the supervisor's latch)
        t_fault_sim, t_fault_ns = sup['time'], sup['wall_ns']
    # displacement after the fault (simulation truth; wall-mode stamps are wall ns)
    truth = run.messages[rc.TRUE_POSITION]
    P = np.array([(m.point.x, m.point.y, m.point.z) for m in truth])
    tn = np.array([m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in truth], dtype=np.int64)
    disp, P_fault = _displacement_after(P, tn, t_fault_sim)
    track = _tracking_error_after(P, tn, run.messages[rc.REFERENCE], t_fault_sim)
    effort = np.array([m.effort for m in run.messages[rc.ENCODERS] if len(m.effort) == 4] or [[0.0] * 4])
    braked = brake_sim is not None
    res = FaultResult(
        name=sc.name, braked=braked,
        fault_to_brake_ms=(brake_sim - t_fault_sim) * 1e3 if braked and t_fault_sim is not None else None,
        fault_to_brake_wall_ms=(brake_ns - t_fault_ns) * 1e-6 if brake_ns and t_fault_ns else None,
        fault_time=t_fault_sim, brake_time=brake_sim,
        displacement_mm=disp, tracking_error_mm=track, driver_reasons=stats.get('brake', {}),
        supervisor_stop=sup['stop'], supervisor_detail=sup['detail'], rejected=stats.get('rejected', {}),
        supervisor_rejected=sup['rejected'], saturated_commands=int(stats.get('saturated_commands', 0)),
        max_applied_torque=float(np.abs(effort).max()), steps=int(stats.get('steps', 0)),
        missed_deadlines=float(counters.get('missed_deadlines', 0)), exit_codes=run.exit_codes,
        burst_rate_hz=run.burst_rate, shared_input_publishers=stats.get('shared_input_publishers', {}),
        logs=run.logs[-6000:])
    if sc.name == 'cable_break' and P_fault is not None:
        res.ideal_brake_displacement_mm = ideal_brake_displacement(P_fault, sc.detail['fault.cable_break'],
                                                                   preset=preset) * 1e3
    return res


def _parameter_fault_instant(sc: Scenario, counters: dict, marks: dict, t_fault_ns):
    """(wall ns, simulated s) of a parameter fault: the driver's own marks of the accepted change."""
    keys = [k[len('fault.'):] for k in sc.detail]
    walls = [marks[f'fault_{k}_wall_ns'] for k in keys if f'fault_{k}_wall_ns' in marks]
    sims = [counters[f'fault_{k}_sim_t'] for k in keys if f'fault_{k}_sim_t' in counters]
    return (max(walls) if walls else t_fault_ns), (max(sims) if sims else None)


def _supervisor_stop(diagnostics) -> dict:
    """The supervisor's first latched stop (condition, detail, time, wall ns) and its last rejection counts."""
    out = {'stop': '', 'detail': '', 'rejected': {}, 'time': None, 'wall_ns': None}
    for m in diagnostics:
        kv = kv_of(m)
        out['rejected'] = {k[len('rejected_'):]: int(v) for k, v in kv.items() if k.startswith('rejected_')}
        if kv.get('stop_condition') and not out['stop']:
            out['stop'], out['detail'] = kv['stop_condition'], kv.get('stop_detail', '')
            out['time'], out['wall_ns'] = float(kv['stop_time']), int(kv.get('stop_wall_ns') or 0) or None
    return out


def _displacement_after(P, tn, t_fault_sim):
    """(max |P(t) - P(t_fault)| over t >= t_fault in mm, P(t_fault)); (None, None) without a fault time."""
    if t_fault_sim is None or not len(P):
        return None, None
    k0 = int(np.searchsorted(tn, int(round(t_fault_sim * 1e9))))
    if k0 >= len(P):
        return None, None
    P_fault = P[max(0, k0 - 1)]
    return float(np.linalg.norm(P[k0:] - P_fault, axis=1).max()) * 1e3, P_fault


def _tracking_error_after(P, tn, reference, t_fault_sim):
    """max |P - X_d| (mm) over the samples after the fault that have a reference of the same stamp."""
    if t_fault_sim is None or not len(P):
        return None
    ref = {m.header.stamp.sec * 10**9 + m.header.stamp.nanosec: (m.point.x, m.point.y, m.point.z)
           for m in reference}
    t_lo = int(round(t_fault_sim * 1e9))
    errs = [np.linalg.norm(P[k] - ref[int(tk)]) for k, tk in enumerate(tn) if tk >= t_lo and int(tk) in ref]
    return float(max(errs)) * 1e3 if errs else None


def ideal_brake_displacement(P, cable: int, session: str = SESSION, preset: str = 'ideal') -> float:
    """Max displacement (m) of the same cable break at P with every drum locked at the same instant.

    The physical lower bound for any stop (cdlr_sim.plant.braked_cable_break), with the
    session's robot and its constant patient force.
    """
    import yaml

    from cdlr_bringup.testing import session_dir
    from cdlr_model.config import load_config
    from cdlr_sim.plant import braked_cable_break
    with open(os.path.join(session_dir(), session), encoding='utf-8') as f:
        doc = yaml.safe_load(f)
    from cdlr_sim.presets import preset_parameters
    params = {**doc.get('/**', {}).get('ros__parameters', {}),
              **preset_parameters(preset).get('cdlr_driver', {}), **doc['cdlr_driver']['ros__parameters']}
    force = params.get('patient_force') if params.get('patient_type') == 'constant' else None
    return braked_cable_break(load_config(params.get('robot_config') or None), P, cable,
                              external_force=force).max_displacement


# ---- benchmark -----------------------------------------------------------------
def _pct(v, q):
    v = [x for x in v if x is not None]
    return float(np.percentile(v, q)) if v else None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('-n', '--repeat', type=int, default=5)
    ap.add_argument('--faults', default=','.join(SCENARIOS))
    ap.add_argument('--json', default='results/faults.json')
    ap.add_argument('--workdir', default=None)
    ap.add_argument('--record', action='store_true', help='run the recorder in every run and check the bag')
    ap.add_argument('--preset', default='ideal', choices=('ideal', 'paper', 'realistic'),
                    help='true robot and patient (docs/fidelity.md); paper = the realistic hardware with 10 N')
    args = ap.parse_args(argv)
    import tempfile

    from cdlr_bringup.testing import allocate_domain_id
    names = [n for n in args.faults.split(',') if n]
    for n in names:
        if n not in SCENARIOS:
            print(f'unknown fault {n!r}; known: {", ".join(SCENARIOS)}', file=sys.stderr)
            return 2
    workdir = args.workdir or tempfile.mkdtemp(prefix='cdlr_faults_')
    table = {}
    for n in names:
        runs = []
        for k in range(args.repeat):
            r = run_fault(n, allocate_domain_id(), os.path.join(workdir, f'{n}_{k}'), record=args.record,
                          preset=args.preset)
            problems = r.ok(SCENARIOS[n])
            runs.append({**{k2: v for k2, v in asdict(r).items() if k2 != 'logs'}, 'problems': problems})
            print(f'{n} #{k}: brake {r.braked} after {r.fault_to_brake_ms} ms, displacement {r.displacement_mm} mm, '
                  f'supervisor {r.supervisor_stop!r}, driver {sorted(r.driver_reasons)}'
                  + (f'  PROBLEMS {problems}' if problems else ''), flush=True)
        lat = [r['fault_to_brake_ms'] for r in runs]
        disp = [r['displacement_mm'] for r in runs]
        table[n] = {'runs': runs, 'n': len(runs), 'as_expected': sum(not r['problems'] for r in runs),
                    'fault_to_brake_ms_p50': _pct(lat, 50), 'fault_to_brake_ms_p99': _pct(lat, 99),
                    'displacement_mm_max': max([d for d in disp if d is not None], default=None),
                    'ideal_brake_displacement_mm_max': max([r['ideal_brake_displacement_mm'] for r in runs
                                                            if r['ideal_brake_displacement_mm'] is not None],
                                                           default=None),
                    'supervisor_stop': sorted({r['supervisor_stop'] for r in runs}),
                    'bags_complete': sum(bool(r['bag'] and r['bag'].get('complete')) for r in runs),
                    'driver_reasons': sorted({k for r in runs for k in r['driver_reasons']})}
    print()
    print('| fault | as expected | fault->brake p50 / p99 (ms) | max displacement (mm) | zero-delay brake (mm) '
          '| bags complete | supervisor stop | driver reasons |')
    print('| --- | --- | --- | --- | --- | --- | --- | --- |')
    fmt = lambda v: '-' if v is None else f'{v:.1f}'   # noqa: E731
    for n, row in table.items():
        print(f"| {n} | {row['as_expected']}/{row['n']} | {fmt(row['fault_to_brake_ms_p50'])} / "
              f"{fmt(row['fault_to_brake_ms_p99'])} | {fmt(row['displacement_mm_max'])} | "
              f"{fmt(row['ideal_brake_displacement_mm_max'])} | "
              f"{str(row['bags_complete']) + '/' + str(row['n']) if args.record else '-'} | "
              f"{', '.join(x or '-' for x in row['supervisor_stop'])} | {', '.join(row['driver_reasons']) or '-'} |")
    if args.json:
        os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
        with open(args.json, 'w', encoding='utf-8') as f:
            json.dump({'repeat': args.repeat, 'preset': args.preset, 'faults': table}, f, indent=1)
        print(f'\nwrote {args.json}')
    return 0 if all(r['as_expected'] == r['n'] for r in table.values()) else 1


if __name__ == '__main__':
    raise SystemExit(main())
