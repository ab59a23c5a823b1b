"""Replaying only the sensor topics of a recorded session into a fresh supervisor
reproduces the recorded S_index and e-stop decision (real graph, real recorder,
real player, real DDS)."""
import json
import os
import subprocess

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from std_msgs.msg import Bool, Float64

import cdlr_common as rc
from cdlr_bringup.session import resolve_executable
from cdlr_bringup.testing import (
    NodeProcess,
    allocate_domain_id,
    probe_node,
    release_domain_id,
    ros_env,
    session_dir,
    spin_until,
)

pytestmark = [pytest.mark.integration, pytest.mark.timeout(300)]

START = [0.25, 0.84, 0.37992]
TOWARD_WALL = json.dumps({'times': [0.0, 0.5, 4.5], 'points': [START, START, [0.49, 0.84, 0.5]]})
SENSORS = [rc.ENCODERS, rc.TENSIONS, rc.OPTICAL_POSITION]


def _read(bag, topics):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    out = {t: [] for t in topics}
    from pathlib import Path
    with AnyReader([Path(bag)], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        conns = [c for c in reader.connections if c.topic in topics]
        for conn, _, raw in reader.messages(connections=conns):
            out[conn.topic].append(reader.deserialize(raw, conn.msgtype))
    return out


def _missed(diagnostics):
    """The supervisor's own count of lockstep samples it never evaluated, from its last diagnostics."""
    kv = {v.key: v.value for v in diagnostics[-1].status[0].values}
    return int(kv['samples_missed'])


def _stop(diagnostics):
    for m in diagnostics:
        kv = {v.key: v.value for v in m.status[0].values}
        if kv.get('estop') == 'true':
            return kv['stop_condition'], float(kv['stop_time'])
    return None


def test_replayed_sensors_reproduce_index_and_estop(tmp_path, domain_id):
    bag = str(tmp_path / 'session')
    rec_domain = domain_id
    cmd = [resolve_executable('cdlr_bringup', 'graph'), os.path.join(session_dir(), 'e1_variable.yaml'), '--quiet',
           '--preset', 'ideal', '--compose',       # the recording's graph in one process: its sensors are replayed
           '--duration', '4.0', '--record', bag,
           '--set', 'cdlr_fsmva.trajectory=waypoints', '--set', f"cdlr_fsmva.trajectory_params='{TOWARD_WALL}'",
           '--set', 'cdlr_fsmva.admittance.mode=none']
    run = subprocess.run(cmd, env=ros_env(rec_domain), capture_output=True, text=True, timeout=200)
    assert run.returncode == 0, run.stdout + run.stderr
    recorded = _read(bag, [rc.SAFETY_INDEX, rc.SAFETY_DIAGNOSTICS, rc.ENCODERS])
    rec_index = np.array([m.data for m in recorded[rc.SAFETY_INDEX]])
    assert len(rec_index) == len(recorded[rc.ENCODERS]) == 4001
    rec_stop = _stop(recorded[rc.SAFETY_DIAGNOSTICS])
    assert rec_stop is not None and rec_stop[0] == 'index_below_threshold', rec_stop
    assert _missed(recorded[rc.SAFETY_DIAGNOSTICS]) == 0

    replay_domain = allocate_domain_id()    # a second reserved domain: the replay must not see the recording's graph
    sup = NodeProcess('cdlr_safety', 'supervisor', replay_domain,
                      # every sample kept until evaluated: the player does not wait for the supervisor (a
                      # loaded clean-clone run lost 241 of 4001 samples in the default 50-deep queues)
                      params={'lockstep': True, 'use_sim_time': True, 'sensor_timeout': 5.0,
                              'sensor_queue_depth': 10000})
    try:
        with probe_node(replay_domain) as probe:
            from rclpy.qos import QoSProfile, ReliabilityPolicy
            got, diags, estop = [], [], []
            probe.create_subscription(Float64, rc.SAFETY_INDEX, lambda m: got.append(m.data),
                                      QoSProfile(depth=20000, reliability=ReliabilityPolicy.RELIABLE))
            probe.create_subscription(DiagnosticArray, rc.SAFETY_DIAGNOSTICS, diags.append, rc.STATUS_QOS)
            probe.create_subscription(Bool, rc.ESTOP, lambda m: estop.append(m.data), rc.LATCHED_QOS)
            assert spin_until(probe, lambda: probe.count_publishers(rc.SAFETY_INDEX) > 0, 30), sup.output()
            play = subprocess.Popen([resolve_executable('cdlr_bag', 'play'), bag, '--topics', *SENSORS,
                                     '--clock', '200', '--wait-for-subscribers', '20', '-q',
                                     # half speed, deep queues on both sides: a starved supervisor must not
                                     # lose samples
                                     '--rate', '0.5', '--qos-depth', '1000'],
                                    env=ros_env(replay_domain), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                    text=True)
            spin_until(probe, lambda: play.poll() is not None, 120)
            assert play.returncode == 0, play.stdout.read()
            spin_until(probe, lambda: len(got) >= len(rec_index), 10)
    finally:
        code = sup.stop()
        release_domain_id(replay_domain)
    assert code == 0, sup.output()
    replayed = np.array(got)
    assert len(replayed) == len(rec_index), (len(replayed), len(rec_index), sup.output()[-2000:])
    # same sensor data, same computation: the same numbers, bit for bit
    assert replayed.tobytes() == rec_index.tobytes()
    assert True in estop
    replay_stop = _stop(diags)
    assert replay_stop == rec_stop, (replay_stop, rec_stop)
    # and the supervisor itself says that it evaluated every sample (a loss is counted, never silent)
    assert _missed(diags) == 0
