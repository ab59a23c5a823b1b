"""The safety chain over real DDS: index falls below S*, the supervisor latches the
e-stop, the driver brakes, the limb stays put; reset refused while unsafe and
accepted once safe; loss of motor commands brakes within the timeout."""
import json
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64
from std_srvs.srv import Trigger

import cdlr_common as rc
from cdlr_bringup.testing import GraphRun

pytestmark = [pytest.mark.integration, pytest.mark.timeout(240)]

START = [0.25, 0.84, 0.37992]
# Toward the side wall x = 0.5 at mid-length: the tension distribution degrades
# and S_index falls through 0.01 near x = 0.41 m (offline index).
TOWARD_WALL = {'times': [0.0, 0.5, 4.5], 'points': [START, START, [0.49, 0.84, 0.5]]}
HOLD = {'trajectory': 'hold', 'trajectory_params': json.dumps({'position': START, 'duration': 600.0})}
TOPICS = {rc.TRUE_POSITION: PointStamped, rc.SAFETY_INDEX: Float64, rc.SAFETY_DIAGNOSTICS: DiagnosticArray}
LATCHED = {rc.ESTOP: Bool, rc.BRAKE: Bool}


def last_safety_kv(g):
    msgs = g.messages[rc.SAFETY_DIAGNOSTICS]
    return {v.key: v.value for v in msgs[-1].status[0].values} if msgs else {}


def latest(g, topic):
    msgs = g.messages[topic]
    return msgs[-1].data if msgs else None


def test_index_below_threshold_latches_stop_brakes_and_holds_the_limb(domain_id):
    overrides = {
        'cdlr_driver': {'duration': 6.0},
        'cdlr_fsmva': {'trajectory': 'waypoints', 'trajectory_params': json.dumps(TOWARD_WALL),
                       'admittance.mode': 'none'},
        'cdlr_safety_supervisor': {'reset_min_safe_time': 0.5},
    }
    with GraphRun(domain_id, 'e1_variable.yaml', overrides, topics=TOPICS, latched_topics=LATCHED) as g:
        assert g.spin_until(lambda: latest(g, rc.ESTOP) is True, 120), g.logs()
        assert g.spin_until(lambda: latest(g, rc.BRAKE) is True, 10), g.logs()
        kv = last_safety_kv(g)
        g.spin_until(lambda: last_safety_kv(g).get('stop_condition'), 5)
        kv = last_safety_kv(g)
        assert kv['estop'] == 'true'
        assert kv['stop_condition'] == 'index_below_threshold', kv
        assert float(kv['stop_value']) < 0.01
        index = np.array([m.data for m in g.messages[rc.SAFETY_INDEX]])
        assert index.min() < 0.01 < index[0]
        # reset is refused while the state is unsafe
        response = g.call(Trigger, rc.SAFETY_RESET)
        assert not response.success and 'refused' in response.message, response.message
        code = g.wait_finished(120)
    assert code == 0, g.logs()
    # the limb stays where the stop caught it: drums locked, no fall
    stop_t = float(kv['stop_time'])
    P = np.array([(m.point.x, m.point.y, m.point.z) for m in g.messages[rc.TRUE_POSITION]])
    t = np.array([rc.stamp_to_ns(m.header.stamp) * 1e-9 for m in g.messages[rc.TRUE_POSITION]])
    after = P[t >= stop_t]
    assert len(after) > 500
    drift = np.linalg.norm(after - after[0], axis=1).max()
    print(f'stop at t={stop_t:.3f} s, x={after[0][0]:.4f} m; drift after the stop {drift * 1e3:.3f} mm')
    assert drift < 5e-3
    settled = np.linalg.norm(after[-200:] - after[-1], axis=1).max()
    assert settled < 1e-4                      # at rest, not creeping
    assert after[0][0] < 0.45                  # stopped well before the wall


def test_transient_fault_stop_is_reset_only_after_safe_time(domain_id):
    """A burst of NaN tensions stops the robot; once data is sane again and has
    been safe long enough the reset is accepted and the driver releases."""
    overrides = {'/**': {'control_rate': 500.0}, 'cdlr_driver': {'clock_mode': 'wall', 'heartbeat_timeout': 0.5},
                 'cdlr_fsmva': {'lockstep': False, 'use_sim_time': False, **HOLD},
                 'cdlr_safety_supervisor': {'reset_min_safe_time': 4.0, 'use_sim_time': False, 'lockstep': False,
                                            'sync_mode': 'latest'}}
    with GraphRun(domain_id, 'e1_variable.yaml', overrides, topics=TOPICS, latched_topics=LATCHED) as g:
        assert g.spin_until(lambda: len(g.messages[rc.SAFETY_INDEX]) > 200, 60), g.logs()
        assert latest(g, rc.ESTOP) is False
        bad = g.probe.create_publisher(JointState, rc.TENSIONS, rc.CONTROL_QOS)
        g.spin_for(0.5)
        # the burst lasts until the stop (at most 5 s): the supervisor acts on the newest tension sample
        # only, so on a loaded machine the driver's next sample may replace a NaN one before it is taken
        burst_end = time.monotonic() + 5.0
        while latest(g, rc.ESTOP) is not True and time.monotonic() < burst_end:
            m = JointState(name=list(rc.CABLE_NAMES), effort=[float('nan')] * 4)
            m.header.stamp = g.probe.get_clock().now().to_msg()
            bad.publish(m)
            g.spin_for(0.005)
        assert g.spin_until(lambda: latest(g, rc.ESTOP) is True, 10), g.logs()
        assert g.spin_until(lambda: latest(g, rc.BRAKE) is True, 10), g.logs()
        g.spin_until(lambda: last_safety_kv(g).get('stop_condition'), 5)
        assert last_safety_kv(g)['stop_condition'] == 'non_finite_input'
        # the burst's tail may still be in the supervisor's queue (a loaded run refused the reset as 'still
        # unsafe (non_finite_input)'): wait until its newest verdict is sane, then the safe time is what is short
        assert g.spin_until(lambda: last_safety_kv(g).get('violations') == '', 10), g.logs()
        response = g.call(Trigger, rc.SAFETY_RESET)
        assert not response.success, response.message      # not safe for long enough yet
        assert 'required' in response.message, response.message
        g.spin_for(4.5)
        response = g.call(Trigger, rc.SAFETY_RESET)
        assert response.success, response.message
        assert g.spin_until(lambda: latest(g, rc.ESTOP) is False, 10)
        assert g.spin_until(lambda: latest(g, rc.BRAKE) is False, 10), g.logs()


# The mechanism, with margin for the suite's load: on four workers while the VM's host was slow, the
# controller (a Python process at 500 Hz of wall time) once left a 51.7 ms gap right after its start, and a
# 50 ms watchdog braked before the kill. How fast the shipped 40 ms braked a dead controller is the kill
# benchmark's figure (docs/safety.md), not this test's.
COMMAND_TIMEOUT = 0.15


def test_loss_of_motor_commands_brakes_within_the_timeout(domain_id, tmp_path):
    stats_file = str(tmp_path / 'driver_stats.json')
    overrides = {'/**': {'control_rate': 500.0},
                 'cdlr_driver': {'clock_mode': 'wall', 'command_timeout': COMMAND_TIMEOUT, 'heartbeat_timeout': 0.5,
                                 'stats_file': stats_file},
                 'cdlr_fsmva': {'lockstep': False, 'use_sim_time': False, **HOLD},
                 'cdlr_safety_supervisor': {'use_sim_time': False, 'sync_mode': 'latest', 'lockstep': False}}
    topics = {**TOPICS, rc.DRIVER_DIAGNOSTICS: DiagnosticArray, rc.MOTOR_COMMAND: JointState}
    with GraphRun(domain_id, 'e1_variable.yaml', overrides, topics=topics, latched_topics=LATCHED) as g:
        assert g.spin_until(lambda: len(g.messages[rc.MOTOR_COMMAND]) > 500, 60), g.logs()
        # the latched brake state reaches the probe on its own discovery, not with the commands
        g.spin_until(lambda: latest(g, rc.BRAKE) is not None, 10)
        assert latest(g, rc.BRAKE) is False, g.logs()
        t_kill_ns = time.time_ns()
        g.procs['controller'].kill()
        n_cmd = len(g.messages[rc.MOTOR_COMMAND])
        assert g.spin_until(lambda: latest(g, rc.BRAKE) is True, 5), g.logs()

        def brake_reasons():
            # the probe may still be behind on the diagnostics (it takes five 500 Hz streams in Python)
            last = g.latest(rc.DRIVER_DIAGNOSTICS)
            return {v.key: v.value for v in last.status[0].values}.get('brake_reasons', '') if last else ''
        g.spin_until(lambda: 'command_timeout' in brake_reasons(), 15)
        assert 'command_timeout' in brake_reasons(), g.logs()
        P = np.array([(m.point.x, m.point.y, m.point.z) for m in g.messages[rc.TRUE_POSITION][-300:]])
        assert np.linalg.norm(P - P[-1], axis=1).max() < 5e-3
    # the driver's own instant of the brake (its stats, written at shutdown), not the probe's receipt: the
    # probe takes five 500 Hz streams in Python and lags behind them by seconds on a loaded machine
    with open(stats_file, encoding='utf-8') as f:
        stats = json.load(f)
    latency = (stats['marks']['brake_command_timeout_wall_ns'] - t_kill_ns) * 1e-9
    # the watchdog does not count any of the driver's own stalls (late wake-ups), so their sum over the run bounds
    # what they add (a clean-clone run on four workers while the host was slow: 578 ms, with 183 stalls of 5.6 ms
    # mean, 1.02 s in all, where the longest alone, 24.7 ms, was the bound before)
    own = stats.get('own_stall_ms', {})
    stalled = own.get('n', 0) * own.get('mean', 0.0) * 1e-3
    print(f'controller killed -> driver braked after {latency * 1e3:.1f} ms (command_timeout '
          f'{COMMAND_TIMEOUT * 1e3:.0f} ms; the '
          f"driver's own stalls {stalled * 1e3:.1f} ms in all); last command seen by the probe #{n_cmd}")
    # the watchdog itself: COMMAND_TIMEOUT of wall time (its own stalls not counted), judged at the next period
    assert stats['brake']['command_timeout']['value'] <= COMMAND_TIMEOUT + 0.004, stats['brake']
    # wall time: kill -9 is asynchronous and the count starts at the last command received, a generous bound
    # (the benchmark reports the distribution). Right after a peer is killed the middleware can stall the
    # driver itself for seconds (measured 2.7 s under the suite's load: Fast DDS's shared-memory transport,
    # docs/realtime.md); the driver's own stall is not the watchdog's to shorten
    assert 0.0 < latency < 0.5 + stalled
