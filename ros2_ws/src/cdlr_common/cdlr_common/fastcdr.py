"""The project's one CDR codec: ROS 2 messages written and read as serialized bytes with `struct`.

rclpy converts every message between its Python object and a C struct (attribute by attribute,
with type checks on each array assignment) before and after the DDS serialization. Where that
cost matters, the project handles the CDR bytes itself:

* the 1 kHz streams of the control loop: the nodes publish the bytes (`Publisher.publish(bytes)`,
  rclpy's raw publish) and subscribe with `raw=True` (:func:`subscribe`);
* the viz node takes its inputs as bytes, reads only the fields it draws and writes its
  MarkerArray straight from NumPy arrays (:func:`encode_marker_array`);
* the experiment analysis reads the recorded bags (cdlr_experiments.analysis).

The bytes written are rclpy's (every message here is tested against rclpy.serialization in
test/test_fastcdr.py), so every other reader - the recorder, a `ros2 topic echo`, the test
probe - sees ordinary messages.

Layout (XCDR1, plain types): a 4-byte encapsulation header (00 01 00 00 little endian, what Fast
DDS writes; 00 00 00 00 big endian), then every primitive aligned to its size relative to the
first byte after that header; strings are uint32 length (with the NUL) + bytes + NUL, sequences
uint32 count + elements, nested structs their fields in order. :class:`Writer` writes either
endianness (little by default) with zero padding (rclpy leaves its padding uninitialised);
:class:`Reader` reads both.

The hot messages are written with one precompiled `struct` each, and read the same way once their
layout is known: a stream's frame_id and names are the same bytes in every message, so after its
first message (read in full) they are recognised by a byte comparison and only the stamp and the
values are unpacked (a few microseconds instead of ~20 for a JointState).

Decoding returns light views with the attributes rclpy's messages have (`header.stamp.sec`,
`.nanosec`, `header.frame_id`, `name`, `position`, ...). Bytes the codec cannot read (another
encapsulation, a short buffer, a bad string) raise :class:`FastCodecError`; on a raw
subscription they go to rclpy's own deserialize_message, and a message neither can read is
dropped by the caller as malformed. CDLR_FAST_CODEC=0 turns the fast path of the control nodes
off (every hot stream then uses rclpy messages) - for comparison.
"""
from __future__ import annotations

import os
import struct

import numpy as np

ENABLED = os.environ.get('CDLR_FAST_CODEC', '1') != '0'
ENCAP_LE = b'\x00\x01\x00\x00'
ENCAP_BE = b'\x00\x00\x00\x00'
_PAD = b'\x00' * 8
_MARKER_ADD = 0               # visualization_msgs/Marker.ADD
MAX_JOINT_NAMES = 4096        # a JointState with more names goes to rclpy (a guard against garbage counts)


class FastCodecError(ValueError):
    """The codec cannot read these bytes (a raw subscription falls back to rclpy)."""


# ---- writing -----------------------------------------------------------------------
class Writer:
    """CDR into a bytearray, little endian unless `big_endian`; padding is zero, and with `pads` a list the
    writer records where it padded (a byte-for-byte comparison with rclpy skips those)."""

    __slots__ = ('b', 'pads', 'e')

    def __init__(self, pads: list | None = None, big_endian: bool = False):
        self.b = bytearray(ENCAP_BE if big_endian else ENCAP_LE)
        self.pads = pads
        self.e = '>' if big_endian else '<'

    def align(self, n: int) -> None:
        r = (len(self.b) - 4) % n
        if r:
            if self.pads is not None:
                self.pads.extend(range(len(self.b), len(self.b) + n - r))
            self.b += _PAD[:n - r]

    def u8(self, v: int) -> None:
        self.b.append(v)

    def u32(self, v: int) -> None:
        self.align(4)
        self.b += struct.pack(self.e + 'I', v)

    def i32s(self, *v: int) -> None:
        self.align(4)
        self.b += struct.pack(f'{self.e}{len(v)}i', *v)

    def f32s(self, *v: float) -> None:
        self.align(4)
        self.b += struct.pack(f'{self.e}{len(v)}f', *v)

    def f64s(self, *v: float) -> None:
        self.align(8)
        self.b += struct.pack(f'{self.e}{len(v)}d', *v)

    def time(self, stamp_ns: int) -> None:
        """builtin_interfaces/Time of integer nanoseconds (sec int32, nanosec uint32)."""
        sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
        self.align(4)
        self.b += struct.pack(self.e + 'iI', sec, nsec)

    def string(self, s: str) -> None:
        data = s.encode('utf-8')
        self.u32(len(data) + 1)
        self.b += data
        self.b.append(0)

    def header(self, stamp_ns: int, frame_id: str) -> None:
        """std_msgs/Header."""
        self.time(stamp_ns)
        self.string(frame_id)

    def f64_seq(self, values) -> None:
        """sequence<double>: count, then the values (aligned only when there are any)."""
        self.u32(len(values))
        if len(values):
            self.f64s(*values)

    def f64_array(self, a: np.ndarray) -> None:
        """A sequence of structs of float64 (geometry_msgs/Point[]) from an (n, k) array: count, then the values."""
        self.u32(len(a))
        if len(a):
            self.align(8)
            self.b += np.ascontiguousarray(a, dtype=self.e + 'f8').tobytes()

    def f32_array(self, a: np.ndarray) -> None:
        """A sequence of structs of float32 (std_msgs/ColorRGBA[]) from an (n, k) array."""
        self.u32(len(a))
        if len(a):
            self.b += np.ascontiguousarray(a, dtype=self.e + 'f4').tobytes()

    def bytes(self) -> bytes:
        return bytes(self.b)


# ---- reading -----------------------------------------------------------------------
class Reader:
    """Reads CDR fields in order, either endianness; FastCodecError on a short or bad buffer (never
    struct.error)."""

    __slots__ = ('b', 'p', 'e')

    def __init__(self, data):
        if len(data) < 4 or data[0] != 0 or data[1] > 1:
            raise FastCodecError('not plain CDR (encapsulation 00 00 or 00 01)')
        self.b, self.p, self.e = data, 4, '<' if data[1] else '>'

    def _take(self, fmt: str, size: int, align: int) -> tuple:
        p = self.p + (-(self.p - 4)) % align
        end = p + size
        if end > len(self.b):
            raise FastCodecError('truncated CDR message')
        self.p = end
        return struct.unpack_from(self.e + fmt, self.b, p)

    def u8(self) -> int:
        if self.p >= len(self.b):
            raise FastCodecError('truncated CDR message')
        v = self.b[self.p]
        self.p += 1
        return v

    def u32(self) -> int:
        return self._take('I', 4, 4)[0]

    def i32(self) -> int:
        return self._take('i', 4, 4)[0]

    def time(self) -> tuple[int, int]:
        """builtin_interfaces/Time as (sec, nanosec)."""
        return self._take('iI', 8, 4)

    def stamp_ns(self) -> int:
        sec, nsec = self.time()
        return sec * 1_000_000_000 + nsec

    def _string_bytes(self):
        n = self.u32()
        p = self.p
        if n == 0 or p + n > len(self.b) or self.b[p + n - 1] != 0:
            raise FastCodecError('bad CDR string')
        self.p = p + n
        return self.b[p:p + n - 1]

    def string(self) -> str:
        try:
            return bytes(self._string_bytes()).decode('utf-8')
        except UnicodeDecodeError as exc:
            raise FastCodecError(f'bad CDR string: {exc}') from None

    def skip_string(self) -> None:
        self._string_bytes()

    def f64s(self, n: int) -> tuple:
        if n == 0:
            return ()
        return self._take(f'{n}d', 8 * n, 8)

    def f64_seq(self) -> tuple:
        """sequence<double>."""
        return self.f64s(self.u32())

    def header(self) -> 'Header':
        """std_msgs/Header."""
        sec, nsec = self.time()
        return Header(sec, nsec, self.string())


# ---- views (the attributes of rclpy's messages that the readers use) ---------------
class Stamp:
    __slots__ = ('sec', 'nanosec')

    def __init__(self, sec: int, nanosec: int):
        self.sec, self.nanosec = sec, nanosec


class Header:
    __slots__ = ('stamp', 'frame_id')

    def __init__(self, sec: int, nanosec: int, frame_id: str):
        self.stamp = Stamp(sec, nanosec)
        self.frame_id = frame_id


class JointStateView:
    __slots__ = ('header', 'name', 'position', 'velocity', 'effort')


class Point:
    __slots__ = ('x', 'y', 'z')

    def __init__(self, x, y, z):
        self.x, self.y, self.z = x, y, z


class PointStampedView:
    __slots__ = ('header', 'point')


class KeyValueView:
    __slots__ = ('key', 'value')

    def __init__(self, key: str, value: str):
        self.key, self.value = key, value


class DiagnosticStatusView:
    """diagnostic_msgs/DiagnosticStatus (level as an int, where rclpy has a one-byte bytes)."""
    __slots__ = ('level', 'name', 'message', 'hardware_id', 'values')


class DiagnosticArrayView:
    __slots__ = ('header', 'status')


# ---- encoding ----------------------------------------------------------------------
def encode_joint_state(stamp_ns: int, names, position=(), velocity=(), effort=(), frame_id: str = '',
                       big_endian: bool = False) -> bytes:
    """sensor_msgs/JointState."""
    w = Writer(big_endian=big_endian)
    w.header(stamp_ns, frame_id)
    w.u32(len(names))
    for n in names:
        w.string(n)
    for seq in (position, velocity, effort):
        w.f64_seq(seq)
    return w.bytes()


class JointStateEncoder:
    """JointState bytes for a fixed list of names (the header and names are laid out once)."""

    def __init__(self, names, frame_id: str = ''):
        self.names = tuple(names)
        self.frame_id = frame_id
        # what follows the 8-byte stamp does not depend on the values: lay out frame_id + names once
        w = Writer()
        w.time(0)
        w.string(frame_id)
        w.u32(len(self.names))
        for n in self.names:
            w.string(n)
        self._after_stamp = bytes(w.b[len(ENCAP_LE) + 8:])

        self._structs = {}             # (len(position), len(velocity), len(effort)) -> struct.Struct

    def _struct(self, counts: tuple) -> struct.Struct:
        fmt = [f'<4siI{len(self._after_stamp)}s']
        offset = 8 + len(self._after_stamp)        # relative to the first byte after the encapsulation
        for n in counts:
            offset = _pad_to(fmt, offset, 4) + 4
            fmt.append('I')
            if n:
                offset = _pad_to(fmt, offset, 8) + 8 * n
                fmt.append(f'{n}d')
        packer = self._structs[counts] = struct.Struct(''.join(fmt))
        return packer

    def encode(self, stamp_ns: int, position=(), velocity=(), effort=()) -> bytes:
        counts = (len(position), len(velocity), len(effort))
        packer = self._structs.get(counts) or self._struct(counts)
        sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
        return packer.pack(ENCAP_LE, sec, nsec, self._after_stamp, counts[0], *position, counts[1], *velocity,
                           counts[2], *effort)


def _pad_to(fmt: list, offset: int, align: int) -> int:
    """Append the zero padding that aligns `offset` to `align` to a struct format; the aligned offset."""
    pad = -offset % align
    if pad:
        fmt.append(f'{pad}x')
    return offset + pad


_STAMPED = {}          # (frame_id, number of float64) -> struct.Struct of a Header followed by the values


def _stamped_struct(frame_id: str, n: int) -> struct.Struct:
    """Little-endian CDR of a Header (stamp, frame_id) followed by n float64 (PointStamped: 3, WrenchStamped: 6)."""
    packer = _STAMPED.get((frame_id, n))
    if packer is None:
        size = len(frame_id.encode('utf-8')) + 1
        fmt = [f'<4siII{size}s']                  # the NUL comes from struct's zero fill of 's'
        _pad_to(fmt, 12 + size, 8)
        fmt.append(f'{n}d')
        packer = _STAMPED[(frame_id, n)] = struct.Struct(''.join(fmt))
    return packer


def encode_point_stamped(stamp_ns: int, frame_id: str, x: float, y: float, z: float,
                         big_endian: bool = False) -> bytes:
    """geometry_msgs/PointStamped."""
    if not big_endian:
        sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
        frame = frame_id.encode('utf-8')
        return _stamped_struct(frame_id, 3).pack(ENCAP_LE, sec, nsec, len(frame) + 1, frame, x, y, z)
    w = Writer(big_endian=big_endian)
    w.header(stamp_ns, frame_id)
    w.f64s(x, y, z)
    return w.bytes()


def encode_wrench_stamped(stamp_ns: int, frame_id: str, force, torque=(0.0, 0.0, 0.0)) -> bytes:
    """geometry_msgs/WrenchStamped."""
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    frame = frame_id.encode('utf-8')
    return _stamped_struct(frame_id, 6).pack(ENCAP_LE, sec, nsec, len(frame) + 1, frame, *force, *torque)


_FLOAT64 = struct.Struct('<4sd')
_CLOCK = struct.Struct('<4siI')


def encode_float64(value: float) -> bytes:
    """std_msgs/Float64."""
    return _FLOAT64.pack(ENCAP_LE, value)


def encode_clock(stamp_ns: int) -> bytes:
    """rosgraph_msgs/Clock."""
    return _CLOCK.pack(ENCAP_LE, *divmod(int(stamp_ns), 1_000_000_000))


_NO_POINTS = np.zeros((0, 3))
_NO_COLORS = np.zeros((0, 4), dtype=np.float32)


def encode_marker_array(specs, frame_id: str, stamp_ns: int, lifetime: float, pads: list | None = None) -> bytes:
    """visualization_msgs/MarkerArray of marker descriptions (cdlr_viz.scene.MarkerSpec: ns, id, type, action,
    position, scale, color, points, colors, text), as rclpy's cdlr_viz.messages.to_marker_array +
    serialize_message would write it (orientation identity; texture, uv_coordinates, mesh fields empty;
    frame_locked false)."""
    w = Writer(pads)
    life_sec = int(lifetime)
    life_nsec = int(round((lifetime - life_sec) * 1e9))
    w.u32(len(specs))
    for s in specs:
        w.header(stamp_ns, frame_id)
        w.string(s.ns)
        w.i32s(s.id, s.type, s.action)
        add = s.action == _MARKER_ADD
        if add:
            w.f64s(*s.position, 0.0, 0.0, 0.0, 1.0, *s.scale)      # pose (position, orientation), scale
            w.f32s(*s.color)
            w.i32s(life_sec)
            w.u32(life_nsec)
        else:                             # rclpy leaves the defaults of a DELETE / DELETEALL
            w.f64s(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)
            w.f32s(0.0, 0.0, 0.0, 0.0)
            w.i32s(0)
            w.u32(0)
        w.u8(0)                           # frame_locked
        w.f64_array(s.points if add and s.points is not None else _NO_POINTS)
        w.f32_array(s.colors if add and s.colors is not None else _NO_COLORS)
        w.string('')                      # texture_resource
        w.i32s(0)
        w.u32(0)
        w.string('')                      # texture.header
        w.string('')                      # texture.format
        w.u32(0)                          # texture.data
        w.u32(0)                          # uv_coordinates
        w.string(s.text if add else '')
        w.string('')                      # mesh_resource
        w.string('')                      # mesh_file.filename
        w.u32(0)                          # mesh_file.data
        w.u8(0)                           # mesh_use_embedded_materials
    return w.bytes()


# ---- decoding ----------------------------------------------------------------------
# The layouts seen so far: a stream's frame_id and joint names are the same bytes in every message, so
# once read in full they are recognised by comparing bytes (bytes.startswith) and only the stamp and
# the values are unpacked. Bounded: a source whose bytes keep changing (rclpy leaves its padding
# uninitialised) is read in full every time, never slower than before.
MAX_LAYOUTS = 16
_S_STAMP = struct.Struct('<iI')
_S_U32 = struct.Struct('<I')
_F64_STRUCTS = {}          # n -> struct.Struct('<nd')
_JOINT_LAYOUTS = []        # (bytes from the frame_id's length to the last name, frame_id, names)
_POINT_LAYOUTS = []        # (the frame_id's length and bytes, frame_id, offset of the point)


def forget_layouts() -> None:
    """Forget the layouts learned so far (tests: the next message of each is read in full)."""
    _JOINT_LAYOUTS.clear()
    _POINT_LAYOUTS.clear()


def _f64_struct(n: int) -> struct.Struct:
    packer = _F64_STRUCTS.get(n)
    if packer is None:
        packer = _F64_STRUCTS[n] = struct.Struct(f'<{n}d')
    return packer


def decode_joint_state(buf) -> JointStateView:
    """sensor_msgs/JointState."""
    if type(buf) is bytes and buf.startswith(ENCAP_LE):
        for prefix, frame_id, names in _JOINT_LAYOUTS:
            if buf.startswith(prefix, 12):
                return _joint_state_values(buf, 12 + len(prefix), frame_id, names)
    r = Reader(buf)
    m = JointStateView()
    m.header = r.header()
    n = r.u32()
    if n > MAX_JOINT_NAMES:
        raise FastCodecError('too many names')
    m.name = [r.string() for _ in range(n)]
    names_end = r.p
    m.position = r.f64_seq()
    m.velocity = r.f64_seq()
    m.effort = r.f64_seq()
    if r.e == '<' and type(buf) is bytes and len(_JOINT_LAYOUTS) < MAX_LAYOUTS:
        _JOINT_LAYOUTS.append((buf[12:names_end], m.header.frame_id, tuple(m.name)))
    return m


def _joint_state_values(buf: bytes, p: int, frame_id: str, names: tuple) -> JointStateView:
    """The stamp and the three sequences of a JointState whose frame_id and names end at `p`."""
    m = JointStateView()
    sec, nsec = _S_STAMP.unpack_from(buf, 4)
    m.header = Header(sec, nsec, frame_id)
    m.name = list(names)
    seqs = []
    size = len(buf)
    for _ in range(3):
        p += -(p - 4) % 4
        if p + 4 > size:
            raise FastCodecError('truncated CDR message')
        n = _S_U32.unpack_from(buf, p)[0]
        p += 4
        if n:
            p += -(p - 4) % 8
            if p + 8 * n > size:
                raise FastCodecError('truncated CDR message')
            seqs.append(_f64_struct(n).unpack_from(buf, p))
            p += 8 * n
        else:
            seqs.append(())
    m.position, m.velocity, m.effort = seqs
    return m


def decode_point_stamped(buf) -> PointStampedView:
    """geometry_msgs/PointStamped."""
    if type(buf) is bytes and buf.startswith(ENCAP_LE):
        for prefix, frame_id, at in _POINT_LAYOUTS:
            if buf.startswith(prefix, 12):
                if len(buf) < at + 24:
                    raise FastCodecError('truncated CDR message')
                m = PointStampedView()
                sec, nsec = _S_STAMP.unpack_from(buf, 4)
                m.header = Header(sec, nsec, frame_id)
                m.point = Point(*_f64_struct(3).unpack_from(buf, at))
                return m
    r = Reader(buf)
    m = PointStampedView()
    m.header = r.header()
    frame_end = r.p
    m.point = Point(*r.f64s(3))
    if r.e == '<' and type(buf) is bytes and len(_POINT_LAYOUTS) < MAX_LAYOUTS:
        _POINT_LAYOUTS.append((buf[12:frame_end], m.header.frame_id, r.p - 24))
    return m


def decode_float64(buf) -> float:
    """std_msgs/Float64."""
    if type(buf) is bytes and len(buf) >= 12 and buf.startswith(ENCAP_LE):
        return _FLOAT64.unpack_from(buf)[1]
    return Reader(buf).f64s(1)[0]


def decode_bool(buf) -> bool:
    """std_msgs/Bool."""
    return Reader(buf).u8() != 0


def decode_clock_ns(buf) -> int:
    """rosgraph_msgs/Clock -> ns."""
    return Reader(buf).stamp_ns()


def decode_pose_positions(buf) -> tuple[str, list[tuple]]:
    """geometry_msgs/PoseArray -> (frame_id, [position (x, y, z) of each pose])."""
    r = Reader(buf)
    frame = r.header().frame_id
    return frame, [r.f64s(7)[:3] for _ in range(r.u32())]


def decode_diagnostic_array(buf) -> DiagnosticArrayView:
    """diagnostic_msgs/DiagnosticArray, every status and value."""
    r = Reader(buf)
    m = DiagnosticArrayView()
    m.header = r.header()
    m.status = []
    for _ in range(r.u32()):
        st = DiagnosticStatusView()
        st.level = r.u8()
        st.name, st.message, st.hardware_id = r.string(), r.string(), r.string()
        st.values = [KeyValueView(r.string(), r.string()) for _ in range(r.u32())]
        m.status.append(st)
    return m


def diagnostic_values(buf, keys, status: int = 0) -> dict:
    """The values of `keys` in status number `status` of a diagnostic_msgs/DiagnosticArray; reads no further
    than needed (it stops when all are found: the controller state puts its mode first)."""
    want = set(keys)
    r = Reader(buf)
    r.header()
    out = {}
    for i in range(r.u32()):
        r.u8()                               # level
        r.skip_string()                      # name
        r.skip_string()                      # message
        r.skip_string()                      # hardware_id
        for _ in range(r.u32()):
            k = r.string()
            if i == status and k in want:
                out[k] = r.string()
                if len(out) == len(want):
                    return out
            else:
                r.skip_string()
        if i == status:
            return out
    return out


def decode_marker_array_stamp(buf) -> Stamp | None:
    """The header stamp of the first marker of a visualization_msgs/MarkerArray (None when it is empty)."""
    r = Reader(buf)
    if not r.u32():
        return None
    return Stamp(*r.time())


def read_float64(buf) -> float:
    """A std_msgs/Float64's value: fast, else through rclpy, else NaN (an unreadable value)."""
    try:
        return decode_float64(buf)
    except FastCodecError:
        from rclpy.serialization import deserialize_message
        from std_msgs.msg import Float64
        try:
            return float(deserialize_message(buf, Float64).data)
        except Exception:          # noqa: BLE001
            return float('nan')


# ---- raw subscriptions -------------------------------------------------------------
def raw_callback(msg_type, decode, callback, on_error=None):
    """A raw-subscription callback: fast decode, else rclpy's deserialization, else on_error(bytes)."""
    from rclpy.serialization import deserialize_message

    def cb(buf):
        try:
            msg = decode(buf)
        except FastCodecError:
            try:
                msg = deserialize_message(buf, msg_type)
            except Exception:          # noqa: BLE001 - unreadable bytes: malformed, never reaches the node
                if on_error is not None:
                    on_error(buf)
                return
        callback(msg)
    return cb


def subscribe(node, msg_type, topic: str, decode, callback, qos, on_error=None):
    """A subscription that hands `callback` fast views (raw CDR), or rclpy messages when disabled; in a composed
    process a stream its nodes publish comes in process (cdlr_common.inprocess)."""
    if not ENABLED:
        return node.create_subscription(msg_type, topic, callback, qos)
    from . import inprocess
    return inprocess.subscribe_raw(node, msg_type, topic, raw_callback(msg_type, decode, callback, on_error), qos)


def subscribe_sensor_streams(node, on_encoders, on_tensions, on_tracker, sensor_qos, tracker_qos,
                             rejected: dict) -> None:
    """The driver's three sensor streams (encoders and tensions with `sensor_qos`, the optical tracker with
    `tracker_qos`) as fast views; bytes that neither codec reads are counted in rejected[stream]."""
    from geometry_msgs.msg import PointStamped
    from sensor_msgs.msg import JointState

    from .topics import ENCODERS, OPTICAL_POSITION, TENSIONS

    def count(stream):
        def on_error(_buf):
            rejected[stream] = rejected.get(stream, 0) + 1
        return on_error
    subscribe(node, JointState, ENCODERS, decode_joint_state, on_encoders, sensor_qos, count('encoders'))
    subscribe(node, JointState, TENSIONS, decode_joint_state, on_tensions, sensor_qos, count('tensions'))
    subscribe(node, PointStamped, OPTICAL_POSITION, decode_point_stamped, on_tracker, tracker_qos,
              count('optical_position'))
