"""The kill benchmark's graph-free steps: the wall-clock overrides, the transport option, the summary
(the graph runs are `python -m cdlr_experiments.benchmarks.kill`)."""
import pytest

from cdlr_experiments.benchmarks import kill


def test_the_watchdog_option_sets_every_watchdog_and_every_node_runs_on_wall_time():
    ov = kill.overrides(0.05, '/tmp/s.json')
    assert ov['cdlr_driver'] == {'clock_mode': 'wall', 'stats_file': '/tmp/s.json', 'command_timeout': 0.05,
                                 'heartbeat_timeout': 0.05}
    assert ov['cdlr_safety_supervisor']['sensor_timeout'] == ov['cdlr_safety_supervisor']['controller_timeout'] == 0.05
    assert ov['cdlr_fsmva'] == {'lockstep': False, 'use_sim_time': False}
    assert 'command_timeout' not in kill.overrides(None, 'x')['cdlr_driver']        # the nodes' defaults


def test_the_transport_option_sets_the_transport_of_this_process_and_its_nodes(monkeypatch):
    from cdlr_bag import transport
    from cdlr_bringup.testing import ros_env
    monkeypatch.setattr(kill.os, 'environ', dict(kill.os.environ))
    kill.use_transport('shm')
    assert kill.os.environ['CDLR_TRANSPORT'] == 'shm' and ros_env(5)['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    kill.use_transport('udp-loopback')
    assert kill.os.environ[transport.PROFILE_VAR] == transport.profile_path()


def test_summary_per_victim_leaves_spurious_stops_out_of_the_latencies():
    runs = [{'victim': 'fsmva', 'latency_ms': float(v), 'spurious': None, 'reason': 'command_timeout',
             'supervisor_stop': 'controller_silent', 'supervisor_ms': 60.0} for v in range(50, 70)]
    runs.append({'victim': 'fsmva', 'latency_ms': None, 'spurious': 'braked before the kill', 'reason': 'estop',
                 'supervisor_stop': 'stale_encoders', 'supervisor_ms': None})
    s = kill.summarize(runs)
    assert s['fsmva']['kills'] == 21 and s['fsmva']['spurious'] == 1 and s['fsmva']['measured'] == 20
    assert s['fsmva']['p50_ms'] == pytest.approx(59.5) and s['fsmva']['max_ms'] == 69.0
    assert s['fsmva']['reasons'] == ['command_timeout', 'estop'] and s['supervisor']['kills'] == 0


def test_periods_without_the_peer_from_the_first_stop_after_the_kill():
    start_hold = {'reason': 'awaiting_first_command', 'latch_wall_ns': 10, 'applied_step': 0,
                  'last_command_step': 0, 'last_heartbeat_step': 0}
    stop = {'reason': 'command_timeout', 'latch_wall_ns': 200, 'applied_step': 1046,
            'last_command_step': 1000, 'last_heartbeat_step': 1045}
    assert kill.periods_without_peer([start_hold, stop], 'fsmva', 100) == 46
    assert kill.periods_without_peer([start_hold, stop], 'supervisor', 100) == 1
    assert kill.periods_without_peer([start_hold], 'fsmva', 100) is None          # no stop after the kill
    assert kill.periods_without_peer([{**stop, 'applied_step': None}], 'fsmva', 100) is None   # not applied yet
    runs = [{'victim': 'fsmva', 'latency_ms': 50.0, 'periods': p, 'spurious': None, 'reason': 'command_timeout',
             'supervisor_stop': '', 'supervisor_ms': None} for p in (40, 45, 50)]
    s = kill.summarize(runs)['fsmva']
    assert s['periods_p50'] == 45.0 and s['periods_max'] == 50
