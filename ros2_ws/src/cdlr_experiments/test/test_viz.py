"""The viz node over DDS: what RViz and Foxglove get on /cdlr/markers, live and in a recorded bag.

Two kinds of test:
* the viz node alone (wall clock), fed by the probe: fake tensions, encoder angles, S_index, an
  e-stop and a leg pose - deterministic checks of colours, slack, text, e-stop reaction, the leg;
* the real graph (lockstep, simulated time) with the viz node: the display rate in simulated
  time, the cuff where the robot is, the live S_index; a recorded session bag decodes with the
  two independent readers (rosbags, mcap-ros2-support).
"""
import re
import subprocess
import time

import numpy as np
import pytest
from geometry_msgs.msg import Pose, PoseArray
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64
from visualization_msgs.msg import Marker, MarkerArray

import cdlr_common as rc
from cdlr_bringup.nodes import CORE_NODES
from cdlr_bringup.session import resolve_executable
from cdlr_bringup.testing import ros_env
from cdlr_model.config import load_config
from cdlr_model.kinematics import Kinematics
from cdlr_viz import scene

pytestmark = [pytest.mark.integration, pytest.mark.timeout(240)]

CFG = load_config()
KIN = Kinematics(CFG)
P0 = np.array([0.25, 0.84, 0.45])
RATE = 30.0
WALL = {'cdlr_viz': {'use_sim_time': False}}      # the viz node alone follows the wall clock


def frame(msg: MarkerArray) -> dict:
    """(ns, id) -> Marker of one MarkerArray (ADD actions only)."""
    return {(m.ns, m.id): m for m in msg.markers if m.action == Marker.ADD}


def rgba(m):
    return (m.color.r, m.color.g, m.color.b, m.color.a)


def is_red(m):
    return m.color.r == pytest.approx(scene.RED[0]) and m.color.g == pytest.approx(scene.RED[1], abs=1e-6) \
        and all(c.r == pytest.approx(scene.RED[0]) and c.g == pytest.approx(scene.RED[1], abs=1e-6) for c in m.colors)


def stamp(msg):
    m = msg.markers[0]
    return m.header.stamp.sec + m.header.stamp.nanosec * 1e-9


def _sensors(g, tensions, P=P0, s_index=0.0485, subscribers=1):
    """The samples the driver and the supervisor would publish (once the viz node has subscribed, unless
    subscribers=0)."""
    enc = JointState(name=list(rc.MOTOR_NAMES), position=[float(v) for v in KIN.drum_angles(P)],
                     velocity=[0.0] * 4, effort=[0.0] * 4)
    ten = JointState(name=list(rc.CABLE_NAMES), effort=[float(v) for v in tensions])
    g.publish(rc.ENCODERS, enc, subscribers=subscribers)
    g.publish(rc.TENSIONS, ten, subscribers=subscribers)
    g.publish(rc.SAFETY_INDEX, Float64(data=s_index), subscribers=subscribers)


def _until(g, send, predicate, timeout=15.0):
    """Send (the probe's fake samples) every 0.2 s until a /cdlr/markers message satisfies predicate; returns it.
    The viz node's subscriptions are best effort: a single sample sent as they match may be lost."""
    deadline = time.monotonic() + timeout
    while True:
        send()
        try:
            return g.await_message(rc.MARKERS, predicate, timeout=0.2)
        except AssertionError:
            if time.monotonic() > deadline:
                raise


def _viz_alone(cdlr_graph):
    g = cdlr_graph('e1_none.yaml', WALL, topics={rc.MARKERS: MarkerArray},
                   latched_topics={rc.MARKERS_STATIC: MarkerArray}, nodes=('viz',))
    g.await_message(rc.MARKERS, timeout=30)
    return g


def test_cable_colours_follow_the_measured_tensions_and_slack_is_drawn_slack(cdlr_graph):
    g = _viz_alone(cdlr_graph)
    for T in ([10.0, 100.0, 300.0, 500.0], [450.0, 30.0, 0.2, 60.0]):
        want = [scene.tension_color(t, CFG.tension_min, CFG.tension_max) for t in T]

        def drawn(msg, T=T):
            f = frame(msg)
            # a frame drawn before the tensions arrived has cables but no labels yet: not this one
            return all(('cables', i) in f and ('tension_labels', i) in f for i in range(4)) and \
                all(f[('tension_labels', i)].text.startswith(f'T{i + 1} {T[i]:.0f} N') for i in range(4))
        f = frame(_until(g, lambda T=T: _sensors(g, T), drawn))
        for i in range(4):
            cable = f[('cables', i)]
            b = CFG.pulleys[i]
            pts = np.array([(p.x, p.y, p.z) for p in cable.points])
            np.testing.assert_allclose(pts[0], b, atol=1e-9)
            np.testing.assert_allclose(pts[-1], P0, atol=2e-3)        # the cuff, from the encoder kinematics
            if T[i] < 1.0:                                             # slack: red and dashed
                assert is_red(cable) and len(pts) > 2 and len(pts) % 2 == 0
                assert 'SLACK' in f[('tension_labels', i)].text
            else:
                assert rgba(cable) == pytest.approx(want[i], abs=1e-6) and len(pts) == 2
    # the static geometry is latched: frame edges and pulleys, lifetime 0 (forever)
    # latched: it arrives once the probe has matched the viz node's publisher, which a slow discovery round
    # can delay past the frames above (None on a clean-clone run)
    assert g.spin_until(lambda: g.latest(rc.MARKERS_STATIC) is not None, 10.0), g.logs()
    static = frame(g.latest(rc.MARKERS_STATIC))
    assert set(static) == set(scene.STATIC_KEYS)
    assert all(m.lifetime.sec == 0 and m.lifetime.nanosec == 0 for m in static.values())


SCHEDULING_SLACK = 0.2     # s


def test_text_shows_the_live_s_index_and_the_scene_turns_red_within_one_display_period(cdlr_graph):
    g = _viz_alone(cdlr_graph)
    T = [50.0, 60.0, 70.0, 80.0]
    _until(g, lambda: _sensors(g, T, s_index=0.0123), lambda m: 'S_index 0.0123 ' in frame(m)[('status', 0)].text)
    _until(g, lambda: _sensors(g, T, s_index=0.5), lambda m: 'S_index 0.5000 ' in frame(m)[('status', 0)].text)
    assert not any(is_red(m) for m in frame(g.latest(rc.MARKERS)).values())
    # e-stop (latched, as the supervisor publishes it)
    n_before = len(g.messages[rc.MARKERS])
    t_pub = time.time()
    g.publish(rc.ESTOP, Bool(data=True), qos=rc.LATCHED_QOS)
    red = g.await_message(rc.MARKERS, lambda m: all(is_red(x) for x in frame(m).values()), timeout=10)
    assert 'E-STOP' in frame(red)[('status', 0)].text
    # the node draws the e-stop at once (its e-stop tap is polled between display ticks): the red frame
    # was built within one display period of the e-stop (alone: 6 of 6 runs), plus what a second test
    # worker's graph on the other core can delay a poll (82 and 97 ms seen on clean-clone CI runs)
    assert stamp(red) - t_pub < 1.0 / RATE + SCHEDULING_SLACK, stamp(red) - t_pub
    # and every frame built after the red one is red (judged from the red frame itself: a frame built
    # within the slack, before the red one, was not red on a clean-clone CI run, and that is the delay above)
    g.spin_for(3.0 / RATE + 0.1)
    after = g.messages[rc.MARKERS][n_before:]
    late = [m for m in after if stamp(m) > stamp(red) and not all(is_red(x) for x in frame(m).values())]
    assert not late
    g.publish(rc.ESTOP, Bool(data=False), qos=rc.LATCHED_QOS)
    g.await_message(rc.MARKERS, lambda m: not is_red(frame(m)[('frame', 0)]), timeout=10)


def test_leg_drawn_while_its_topic_is_present_ids_stable_deleteall_once_lifetimes_set(cdlr_graph):
    g = _viz_alone(cdlr_graph)
    hip, knee, ankle = [0.25, 0.84, 0.95], [0.25, 0.55, 0.72], list(P0)
    leg = PoseArray(poses=[Pose(), Pose(), Pose()])
    leg.header.frame_id = rc.BASE_FRAME
    for pose, p in zip(leg.poses, (hip, knee, ankle)):
        pose.position.x, pose.position.y, pose.position.z = p
    f = frame(_until(g, lambda: (_sensors(g, [50.0, 60.0, 70.0, 80.0]), g.publish(rc.SIM_LEG, leg)),
                     lambda m: ('leg', 0) in frame(m)))
    pts = np.array([(p.x, p.y, p.z) for p in f[('leg', 0)].points])
    np.testing.assert_allclose(pts, [hip, knee, knee, ankle])                 # thigh and shank
    assert len(f[('leg', 1)].points) == 2                                     # hip and knee
    # no new leg pose: after data_timeout (1 s) the leg is deleted explicitly
    gone = g.await_message(rc.MARKERS, lambda m: any(x.ns == 'leg' and x.action == Marker.DELETE
                                                     for x in m.markers), timeout=10)
    assert ('leg', 0) not in frame(gone)
    msgs = g.messages[rc.MARKERS]
    # DELETEALL once, first; every added marker has a lifetime; a key keeps its type; frame cdlr_base
    assert msgs[0].markers[0].action == Marker.DELETEALL
    assert sum(x.action == Marker.DELETEALL for m in msgs for x in m.markers) == 1
    for m in msgs:
        for x in m.markers:
            assert x.header.frame_id == rc.BASE_FRAME
            if x.action == Marker.ADD:
                assert scene.LAYOUT[(x.ns, x.id)] == x.type
                assert x.lifetime.sec + x.lifetime.nanosec * 1e-9 == pytest.approx(2.0)
    # the display rate (wall clock here)
    t = np.array([stamp(m) for m in msgs])
    assert np.median(np.diff(t)) == pytest.approx(1.0 / RATE, rel=0.15)


def test_nobody_watching_closes_the_subscriptions_and_a_new_viewer_opens_them(cdlr_graph):
    g = cdlr_graph('e1_none.yaml', {'cdlr_viz': {'use_sim_time': False, 'idle_release': 0.5}}, nodes=('viz',))
    T = [50.0, 60.0, 70.0, 80.0]
    _sensors(g, T)
    enc = g.publishers[rc.ENCODERS]

    def released():                                      # samples flow: the run has started, nobody watches
        _sensors(g, T, subscribers=0)
        return enc.get_subscription_count() == 0
    assert g.spin_until(released, 20), 'the viz node kept its encoder tap'
    frames = []
    g.probe.create_subscription(MarkerArray, rc.MARKERS, frames.append, 10)
    assert g.spin_until(lambda: enc.get_subscription_count() == 1, 20), 'a viewer did not reopen the taps'

    def drawn():
        _sensors(g, T, subscribers=0)
        return any(('cables', 0) in frame(m) for m in frames)
    assert g.spin_until(drawn, 20)
    assert frames[0].markers[0].action == Marker.DELETEALL


def _index_values(msgs):
    return np.array([m.data for m in msgs])


def test_markers_follow_the_running_graph_at_the_display_rate_of_simulated_time(cdlr_graph):
    from geometry_msgs.msg import PointStamped
    g = cdlr_graph('e1_none.yaml', {'cdlr_driver': {'duration': 3.0}},
                   topics={rc.MARKERS: MarkerArray, rc.TRUE_POSITION: PointStamped, rc.SAFETY_INDEX: Float64},
                   nodes=(*CORE_NODES, 'viz'), compose=True)      # the core in one process, viz apart
    assert g.wait_finished(timeout=180) == 0
    msgs = g.messages[rc.MARKERS]
    t = np.array([stamp(m) for m in msgs])
    # a state edge (the drums released at t = 0, an e-stop) draws at once: a second frame may share a stamp
    assert np.all(np.diff(t) >= 0)
    t = np.unique(t)
    # 30 Hz of simulated time, whatever the lockstep speed on this machine
    assert 3.0 * RATE - 3 <= len(t) <= 3.0 * RATE + 3, len(t)
    assert np.median(np.diff(t)) == pytest.approx(1.0 / RATE, rel=0.05)
    truth = {rc.stamp_to_ns(m.header.stamp): (m.point.x, m.point.y, m.point.z)
             for m in g.messages[rc.TRUE_POSITION]}
    dt_ns = 1_000_000
    index = _index_values(g.messages[rc.SAFETY_INDEX])
    checked = 0
    for m in msgs[1:]:
        f = frame(m)
        if ('cuff', 0) not in f:
            continue
        k = int(round(stamp(m) * 1e9 / dt_ns))
        # the cuff is drawn where the robot is (encoder kinematics of the newest sample: within a few steps)
        near = [truth[j * dt_ns] for j in range(k - 5, k + 1) if j * dt_ns in truth]
        c = f[('cuff', 0)].pose.position
        assert min(np.linalg.norm(np.array(p) - (c.x, c.y, c.z)) for p in near) < 1e-3
        # the text shows the live S_index: a value the supervisor published for a sample of this moment (the
        # graph may step on while the frame is built: the window runs 30 samples ahead)
        s = float(re.search(r'S_index (\d\.\d{4})', f[('status', 0)].text).group(1))
        window = index[max(0, k - 5):k + 30]
        assert np.min(np.abs(window - s)) <= 5e-5, (s, window)
        checked += 1
    assert checked >= len(msgs) - 5


def test_a_recorded_session_bag_holds_decodable_markers(domain_id, tmp_path):
    bag = tmp_path / 'bag'
    r = subprocess.run([resolve_executable('cdlr_bringup', 'graph'), 'e2_groupA.yaml', '--duration', '2',
                        '--record', str(bag), '--quiet'], capture_output=True, text=True,
                       env=ros_env(domain_id), timeout=200)
    assert r.returncode == 0, r.stdout + r.stderr
    assert 'samples: ' in r.stdout and 'e-stop: no' in r.stdout      # the launcher's summary, as without viz
    from mcap_ros2.reader import read_ros2_messages
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    frames = []
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        conns = [c for c in reader.connections if c.topic == rc.MARKERS]
        assert conns and conns[0].msgtype == 'visualization_msgs/msg/MarkerArray'
        for conn, _, raw in reader.messages(connections=conns):
            frames.append(reader.deserialize(raw, conn.msgtype))
        static = [c for c in reader.connections if c.topic == rc.MARKERS_STATIC]
        assert static and static[0].msgcount == 1
    assert 2.0 * RATE - 3 <= len(frames) <= 2.0 * RATE + 3
    assert frames[0].markers[0].action == Marker.DELETEALL
    last = {(m.ns, m.id): m for m in frames[-1].markers}
    assert {('elastic', i) for i in range(4)} <= set(last)            # group A: the springs are drawn
    assert 'S_index 0.0' in last[('status', 0)].text
    mcap_frames = [m.ros_msg for f in sorted(bag.glob('*.mcap'))
                   for m in read_ros2_messages(str(f), topics=[rc.MARKERS])]
    assert len(mcap_frames) == len(frames)
    for a, b in zip(frames, mcap_frames):
        ids = lambda arr: [(m.ns, m.id, m.type, m.action) for m in arr.markers]  # noqa: E731
        assert ids(a) == ids(b)
        assert a.markers[-1].text == b.markers[-1].text
        pa = [(p.x, p.y, p.z) for m in a.markers for p in m.points]
        pb = [(p.x, p.y, p.z) for m in b.markers for p in m.points]
        assert pa == pb
    # the experiment report renders what the bag holds: a 3D snapshot and a small GIF
    from cdlr_experiments.analysis import analyze_bag
    from cdlr_experiments.report import write_run_report
    res, ser = analyze_bag(str(bag), with_series=True)
    assert res['markers']['frames'] == len(frames) and res['markers']['rate_hz'] == pytest.approx(RATE, rel=0.05)
    res['name'] = 'run'
    md = open(write_run_report(res, ser, str(tmp_path / 'report'), animation=True)).read()
    assert '![3D scene at t = ' in md and '(run_scene.png)' in md and '(run_scene.gif)' in md
    assert (tmp_path / 'report' / 'run_scene.gif').stat().st_size < 400_000
