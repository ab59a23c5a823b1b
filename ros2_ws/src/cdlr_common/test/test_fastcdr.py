"""The project's one CDR codec (cdlr_common.fastcdr) against rclpy's own serialization, for every message
it writes or reads.

rclpy leaves its alignment padding uninitialised (and pads its buffers to a multiple of 4 bytes), so
the bytes are compared where they are significant - the writer records where it padded - and
through rclpy: what the codec writes, rclpy deserializes to the same message, and what rclpy
serializes, the codec reads as rclpy does. Big-endian input (which rclpy never writes) is checked
against the same message written little endian.
"""
import math
import random
from dataclasses import dataclass, field

import numpy as np
import pytest
from builtin_interfaces.msg import Duration, Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, PointStamped, Pose, PoseArray, WrenchStamped
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, ColorRGBA, Float64
from visualization_msgs.msg import Marker, MarkerArray

from cdlr_common import fastcdr


def _stamp(ns):
    t = Time()
    t.sec, t.nanosec = divmod(ns, 1_000_000_000)
    return t


def _random_text(rng, n_max=11, alphabet='abcdefgh_12'):
    return ''.join(rng.choice(alphabet) for _ in range(rng.randint(0, n_max)))


def _random_names(rng):
    return [_random_text(rng) for _ in range(rng.randint(0, 6))]


def _random_values(rng, n):
    special = [0.0, -0.0, math.inf, -math.inf, math.nan, 1e-308, 1e308]
    return [rng.choice(special) if rng.random() < 0.1 else rng.uniform(-1e3, 1e3) for _ in range(n)]


def _same(a, b):
    return len(a) == len(b) and all((math.isnan(x) and math.isnan(y)) or x == y for x, y in zip(a, b))


def _header_of(v):
    return (v.header.stamp.sec, v.header.stamp.nanosec, v.header.frame_id)


def _assert_joint_states_equal(a, b):
    assert _header_of(a) == _header_of(b)
    assert list(a.name) == list(b.name)
    for f in ('position', 'velocity', 'effort'):
        assert _same(list(getattr(a, f)), list(getattr(b, f)))


def _significant_bytes_equal(ours: bytes, pads: list, ref: bytes) -> None:
    """ours == rclpy's bytes but for the padding (zero in ours) and the padding rclpy may add at the end."""
    assert len(ours) <= len(ref) <= len(ours) + 3
    pad = set(pads)
    diff = [i for i in range(len(ours)) if i not in pad and ours[i] != ref[i]]
    assert not diff, f'bytes differ at {diff[:10]}'
    assert all(ours[i] == 0 for i in pad)


# ---------------------------------------------------------------- the control loop's hot streams
@pytest.mark.parametrize('seed', range(300))
def test_joint_state_bytes_equal_rclpy_and_round_trip(seed):
    rng = random.Random(seed)
    names = _random_names(rng)
    frame = rng.choice(['', 'a', 'cdlr_base', 'xyz1234', 'ünï'])
    ns = rng.randint(0, 2 ** 31 * 10 ** 9 - 1)
    seqs = [_random_values(rng, rng.choice([0, len(names), rng.randint(0, 7)])) for _ in range(3)]
    msg = JointState(name=names, position=seqs[0], velocity=seqs[1], effort=seqs[2])
    msg.header.stamp = _stamp(ns)
    msg.header.frame_id = frame
    ref = serialize_message(msg)
    mine = fastcdr.encode_joint_state(ns, names, *seqs, frame_id=frame)
    assert fastcdr.JointStateEncoder(names, frame).encode(ns, *seqs) == mine
    assert fastcdr.JointStateEncoder(names, frame).encode(ns, *(np.array(s) for s in seqs)) == mine
    _assert_joint_states_equal(deserialize_message(mine, JointState), msg)
    assert len(mine) <= len(ref)
    v = fastcdr.decode_joint_state(ref)
    back = deserialize_message(ref, JointState)
    _assert_joint_states_equal(v, back)
    # the same message big endian reads the same
    _assert_joint_states_equal(fastcdr.decode_joint_state(
        fastcdr.encode_joint_state(ns, names, *seqs, frame_id=frame, big_endian=True)), back)


@pytest.mark.parametrize('seed', range(100))
def test_point_wrench_float_clock_bytes_equal_rclpy(seed):
    rng = random.Random(seed)
    ns = rng.randint(0, 2 ** 31 * 10 ** 9 - 1)
    frame = rng.choice(['', 'cdlr_base', 'not_cdlr_base', 'q'])
    x, y, z, a, b, c = _random_values(rng, 6)
    p = PointStamped()
    p.header.stamp, p.header.frame_id = _stamp(ns), frame
    p.point.x, p.point.y, p.point.z = x, y, z
    ref = serialize_message(p)
    back = deserialize_message(fastcdr.encode_point_stamped(ns, frame, x, y, z), PointStamped)
    assert _header_of(back) == _header_of(p)
    assert _same([back.point.x, back.point.y, back.point.z], [x, y, z])
    for data in (ref, fastcdr.encode_point_stamped(ns, frame, x, y, z, big_endian=True)):
        v = fastcdr.decode_point_stamped(data)
        assert _header_of(v) == (*divmod(ns, 10 ** 9), frame)
        assert _same([v.point.x, v.point.y, v.point.z], [x, y, z])
    w = WrenchStamped()
    w.header.stamp, w.header.frame_id = _stamp(ns), frame
    w.wrench.force.x, w.wrench.force.y, w.wrench.force.z = x, y, z
    w.wrench.torque.x, w.wrench.torque.y, w.wrench.torque.z = a, b, c
    back = deserialize_message(fastcdr.encode_wrench_stamped(ns, frame, (x, y, z), (a, b, c)), WrenchStamped)
    assert _header_of(back) == _header_of(w)
    f, t = back.wrench.force, back.wrench.torque
    assert _same([f.x, f.y, f.z, t.x, t.y, t.z], [x, y, z, a, b, c])
    # no padding in these: the bytes are rclpy's exactly
    assert fastcdr.encode_float64(x) == serialize_message(Float64(data=x))
    assert _same([fastcdr.decode_float64(serialize_message(Float64(data=x)))], [x])
    assert fastcdr.encode_clock(ns) == serialize_message(Clock(clock=_stamp(ns)))
    assert fastcdr.decode_clock_ns(serialize_message(Clock(clock=_stamp(ns)))) == ns


# ---------------------------------------------------------------- what the viz node and the analysis read
def test_bool_and_pose_array_read_as_rclpy_writes_them():
    assert fastcdr.decode_bool(serialize_message(Bool(data=True))) is True
    assert fastcdr.decode_bool(serialize_message(Bool(data=False))) is False
    pa = PoseArray(poses=[Pose(), Pose(), Pose()])
    pa.header.frame_id = 'cdlr_base'
    for i, p in enumerate(pa.poses):
        p.position.x, p.position.y, p.position.z = 0.1 * i, 0.2, 0.3
        p.orientation.x = 0.5
    frame, pts = fastcdr.decode_pose_positions(serialize_message(pa))
    assert frame == 'cdlr_base' and pts == [(0.0, 0.2, 0.3), (0.1, 0.2, 0.3), (0.2, 0.2, 0.3)]
    assert fastcdr.decode_pose_positions(serialize_message(PoseArray())) == ('', [])


def _random_diagnostics(rng):
    alphabet = 'abz_09 .:-üé'
    status = [DiagnosticStatus(level=bytes([rng.randint(0, 3)]), name=_random_text(rng, 9, alphabet),
                               message=_random_text(rng, 20, alphabet), hardware_id=_random_text(rng, 5, alphabet),
                               values=[KeyValue(key=_random_text(rng, 8, alphabet),
                                                value=_random_text(rng, 12, alphabet))
                                       for _ in range(rng.randint(0, 6))])
              for _ in range(rng.randint(0, 4))]
    da = DiagnosticArray(status=status)
    da.header.stamp, da.header.frame_id = _stamp(rng.randint(0, 10 ** 12)), rng.choice(['', 'x'])
    return da


def _write_diagnostics(w, da):
    """The DiagnosticArray field by field with the generic writer (its little-endian bytes are checked)."""
    w.header(da.header.stamp.sec * 10 ** 9 + da.header.stamp.nanosec, da.header.frame_id)
    w.u32(len(da.status))
    for st in da.status:
        w.u8(st.level[0])
        for s in (st.name, st.message, st.hardware_id):
            w.string(s)
        w.u32(len(st.values))
        for kv in st.values:
            w.string(kv.key)
            w.string(kv.value)
    return w.bytes()


def _assert_diagnostics_equal(view, da):
    assert _header_of(view) == _header_of(da)
    assert [(s.level, s.name, s.message, s.hardware_id, [(kv.key, kv.value) for kv in s.values]) for s in view.status] \
        == [(s.level[0], s.name, s.message, s.hardware_id, [(kv.key, kv.value) for kv in s.values]) for s in da.status]


@pytest.mark.parametrize('seed', range(60))
def test_diagnostic_array_reads_as_rclpy_writes_it_in_full_and_in_part(seed):
    rng = random.Random(seed)
    da = _random_diagnostics(rng)
    ref = serialize_message(da)
    _assert_diagnostics_equal(fastcdr.decode_diagnostic_array(ref), da)
    pads = []
    _significant_bytes_equal(_write_diagnostics(fastcdr.Writer(pads), da), pads, ref)
    _assert_diagnostics_equal(fastcdr.decode_diagnostic_array(_write_diagnostics(fastcdr.Writer(big_endian=True), da)),
                              da)
    for i, st in enumerate(da.status):
        keys = [kv.key for kv in st.values]
        found = rng.sample(keys, rng.randint(0, len(keys)))
        for want in (found, found + ['absent']):
            expected = {}
            for kv in st.values:       # a repeated key: its last value before the reader has them all
                if kv.key in want:
                    expected[kv.key] = kv.value
                    if len(expected) == len(set(want)):
                        break
            assert fastcdr.diagnostic_values(ref, want, i) == expected
    assert fastcdr.diagnostic_values(ref, ['a'], len(da.status)) == {}


def test_diagnostic_values_of_the_controller_state():
    values = [KeyValue(key='mode', value='passive'), KeyValue(key='phase', value='2'),
              KeyValue(key='frozen', value='true')]
    da = DiagnosticArray(status=[DiagnosticStatus(level=b'\x01', name='n', message='m', hardware_id='h',
                                                  values=values)])
    data = serialize_message(da)
    assert fastcdr.diagnostic_values(data, ('mode', 'frozen')) == {'mode': 'passive', 'frozen': 'true'}
    assert fastcdr.diagnostic_values(data, ('absent',)) == {}


# ---------------------------------------------------------------- the viz node's MarkerArray
@dataclass
class _Spec:
    """A marker description with cdlr_viz.scene.MarkerSpec's fields (the codec reads only these)."""
    ns: str
    id: int
    type: int
    action: int = Marker.ADD
    points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    colors: np.ndarray | None = None
    color: tuple = (1.0, 1.0, 1.0, 1.0)
    scale: tuple = (1.0, 1.0, 1.0)
    position: tuple = (0.0, 0.0, 0.0)
    text: str = ''


def _marker(s: _Spec, frame_id, stamp, lifetime) -> Marker:
    """The rclpy Marker of a spec, field by field (what cdlr_viz.messages.to_marker builds)."""
    m = Marker()
    m.header.frame_id, m.header.stamp = frame_id, stamp
    m.ns, m.id, m.type, m.action = s.ns, s.id, s.type, s.action
    if s.action != Marker.ADD:
        return m
    m.pose.position = Point(x=s.position[0], y=s.position[1], z=s.position[2])
    m.pose.orientation.w = 1.0
    m.scale.x, m.scale.y, m.scale.z = s.scale
    m.color = ColorRGBA(r=s.color[0], g=s.color[1], b=s.color[2], a=s.color[3])
    m.points = [Point(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in s.points]
    if s.colors is not None:
        m.colors = [ColorRGBA(r=float(c[0]), g=float(c[1]), b=float(c[2]), a=float(c[3])) for c in s.colors]
    m.text = s.text
    sec = int(lifetime)
    m.lifetime = Duration(sec=sec, nanosec=int(round((lifetime - sec) * 1e9)))
    return m


def _random_specs(rng):
    specs = []
    for _i in range(rng.randint(0, 6)):
        action = rng.choice([Marker.ADD, Marker.ADD, Marker.DELETE, Marker.DELETEALL])
        n = rng.randint(0, 5)
        pts = np.array(_random_values(rng, 3 * n)).reshape(n, 3)
        colors = None if rng.random() < 0.5 else np.array([rng.random() for _ in range(4 * n)],
                                                          dtype=np.float32).reshape(n, 4)
        color = tuple(float(np.float32(rng.random())) for _ in range(4))
        specs.append(_Spec(_random_text(rng), rng.randint(0, 9), rng.randint(0, 11), action, pts, colors, color,
                           tuple(_random_values(rng, 3)), tuple(_random_values(rng, 3)),
                           _random_text(rng, 30, 'ab \nT1 N SLACK:.ü')))
    return specs


@pytest.mark.parametrize('seed', range(40))
def test_marker_array_bytes_equal_rclpy_serialization(seed):
    rng = random.Random(seed)
    specs = _random_specs(rng)
    stamp_ns = rng.randint(0, 10 ** 12)
    lifetime = rng.choice([0.0, 2.0, 2.5, 1.333])
    frame = rng.choice(['cdlr_base', ''])
    pads = []
    ours = fastcdr.encode_marker_array(specs, frame, stamp_ns, lifetime, pads)
    ref = serialize_message(MarkerArray(markers=[_marker(s, frame, _stamp(stamp_ns), lifetime) for s in specs]))
    _significant_bytes_equal(ours, pads, ref)
    first = fastcdr.decode_marker_array_stamp(ref)
    if specs:
        assert (first.sec, first.nanosec) == divmod(stamp_ns, 10 ** 9)
    else:
        assert first is None


def test_marker_array_stamp_reads_big_endian():
    w = fastcdr.Writer(big_endian=True)
    w.u32(2)
    w.time(7_300_000_001)
    first = fastcdr.decode_marker_array_stamp(w.bytes())
    assert (first.sec, first.nanosec) == (7, 300_000_001)


# ---------------------------------------------------------------- bytes the codec cannot read
def test_unreadable_bytes_fall_back_then_are_dropped():
    got, bad = [], []
    cb = fastcdr.raw_callback(JointState, fastcdr.decode_joint_state, got.append, bad.append)
    good = serialize_message(JointState(name=['a'], position=[1.0]))
    cb(good)
    assert list(got[-1].name) == ['a'] and list(got[-1].position) == [1.0]
    for junk in (b'', b'\x00\x01\x00\x00\x01', good[:30], b'\x00\x01\x00\x00' + b'\xff' * 40):
        with pytest.raises(fastcdr.FastCodecError):
            fastcdr.decode_joint_state(junk)
        cb(junk)
    assert len(got) == 1 and len(bad) == 4


def test_every_truncation_or_foreign_encapsulation_raises_the_codec_error():
    """A short buffer, a bad string or another encapsulation (XCDR2, parameter list) is FastCodecError
    (a ValueError), never struct.error or IndexError, and never a value; also once the layout is learned
    (the first decode below learns it, the truncations take the learned path)."""
    fastcdr.forget_layouts()
    da = DiagnosticArray(status=[DiagnosticStatus(name='n', values=[KeyValue(key='mode', value='active')])])
    diag = _write_diagnostics(fastcdr.Writer(), da)            # exact lengths: every byte is read
    poses = fastcdr.Writer()
    poses.header(3, 'f')
    poses.u32(1)
    poses.f64s(*range(7))
    stamp = fastcdr.Writer()
    stamp.u32(1)
    stamp.time(5)
    samples = [(fastcdr.decode_diagnostic_array, diag),
               (lambda b: fastcdr.diagnostic_values(b, ['mode']), diag),
               (fastcdr.decode_joint_state, fastcdr.encode_joint_state(3, ['a', 'b'], [1.0, 2.0])),
               (fastcdr.decode_point_stamped, fastcdr.encode_point_stamped(3, 'f', 1.0, 2.0, 3.0)),
               (fastcdr.decode_pose_positions, poses.bytes()),
               (fastcdr.decode_float64, fastcdr.encode_float64(0.5)),
               (fastcdr.decode_clock_ns, fastcdr.encode_clock(5)),
               (fastcdr.decode_bool, b'\x00\x01\x00\x00\x01'),
               (fastcdr.decode_marker_array_stamp, stamp.bytes())]
    for decode, data in samples:
        decode(data)
        for n in range(len(data)):
            with pytest.raises(fastcdr.FastCodecError):
                decode(data[:n])
        for encapsulation in (b'\x00\x03', b'\x00\x07', b'\x01\x01'):
            with pytest.raises(fastcdr.FastCodecError):
                decode(encapsulation + data[2:])
    with pytest.raises(fastcdr.FastCodecError):          # not UTF-8
        fastcdr.decode_point_stamped(fastcdr.encode_point_stamped(3, 'f', 1.0, 2.0, 3.0).replace(b'f', b'\xff'))
    assert math.isnan(fastcdr.read_float64(b'\x00'))


# ---------------------------------------------------------------- the learned layouts of the hot streams
@pytest.mark.parametrize('seed', range(40))
def test_a_learned_layout_reads_as_the_full_decode(seed):
    """After a stream's first message its frame_id and names are recognised by their bytes: the values of
    every later message (other lengths, other stamps) read the same as a full decode, and a message with
    other names or another frame is not taken for it."""
    rng = random.Random(seed)
    fastcdr.forget_layouts()
    names = _random_names(rng)
    frame = rng.choice(['', 'cdlr_base', 'ünï'])
    fastcdr.decode_joint_state(fastcdr.encode_joint_state(1, names, [1.0] * len(names), frame_id=frame))
    fastcdr.decode_point_stamped(fastcdr.encode_point_stamped(1, frame, 1.0, 2.0, 3.0))
    assert len(fastcdr._JOINT_LAYOUTS) == len(fastcdr._POINT_LAYOUTS) == 1
    other_names = names[:-1] + [names[-1] + 'x'] if names else ['a']
    for _ in range(20):
        ns = rng.randint(0, 2 ** 31 * 10 ** 9 - 1)
        seqs = [_random_values(rng, rng.choice([0, len(names), rng.randint(0, 7)])) for _ in range(3)]
        for n, f in ((names, frame), (other_names, frame), (names, frame + 'y')):
            data = fastcdr.encode_joint_state(ns, n, *seqs, frame_id=f)
            _assert_joint_states_equal(fastcdr.decode_joint_state(data), deserialize_message(data, JointState))
            # a bytearray or a memoryview is read in full (the learned path takes bytes only)
            _assert_joint_states_equal(fastcdr.decode_joint_state(bytearray(data)),
                                       deserialize_message(data, JointState))
        x, y, z = _random_values(rng, 3)
        for f in (frame, frame + 'y'):
            data = fastcdr.encode_point_stamped(ns, f, x, y, z)
            v = fastcdr.decode_point_stamped(data)
            assert _header_of(v) == (*divmod(ns, 10 ** 9), f)
            assert _same([v.point.x, v.point.y, v.point.z], [x, y, z])
    assert len(fastcdr._JOINT_LAYOUTS) <= fastcdr.MAX_LAYOUTS and len(fastcdr._POINT_LAYOUTS) <= fastcdr.MAX_LAYOUTS


def test_the_learned_layouts_are_bounded():
    fastcdr.forget_layouts()
    for i in range(3 * fastcdr.MAX_LAYOUTS):
        data = fastcdr.encode_joint_state(i, [f'joint_{i}'], [float(i)])
        assert list(fastcdr.decode_joint_state(data).position) == [float(i)]
    assert len(fastcdr._JOINT_LAYOUTS) == fastcdr.MAX_LAYOUTS
