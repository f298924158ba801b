"""Hand-written little-endian CDR: decoders of the node's inputs, encoders of its outputs.

The bag replay hot path, wrapped by :class:`plow_slip_ros.formats.codec.FastCodec`. Each
decoder takes the serialised bytes (with the 4-byte encapsulation header) and returns plain
values, without building message objects. Alignment is relative to the byte after the
encapsulation header (XCDR1). Anything else (big-endian data, a malformed buffer) raises
:class:`CdrError`; callers then fall back to rosbags' generic deserialiser, which is the
reference these decoders and encoders are tested against
(:class:`~plow_slip_ros.formats.codec.RosbagsCodec`). Encoders zero every padding byte, so the
same values always give the same bytes.
"""
from __future__ import annotations

import struct
from functools import lru_cache
from itertools import chain

_I32 = struct.Struct('<iI')
_U32 = struct.Struct('<I')
_F64x3 = struct.Struct('<3d')
_F64x4 = struct.Struct('<4d')
_F64x6 = struct.Struct('<6d')
_F64x7 = struct.Struct('<7d')
NS = 1_000_000_000  # [ns/s] of builtin_interfaces/Time


class CdrError(ValueError):
    """The buffer is not the little-endian CDR of the expected type."""


def _header(buf: bytes) -> tuple[int, str, int]:
    """Return the stamp [ns], frame_id and the offset after the header (in the CDR body)."""
    if len(buf) < 16 or buf[1] != 1:
        raise CdrError('not little-endian CDR')
    sec, nsec = _I32.unpack_from(buf, 4)
    (n,) = _U32.unpack_from(buf, 12)
    end = 16 + n
    if n == 0 or end > len(buf):
        raise CdrError('bad string length')
    frame = buf[16:end - 1].decode('utf-8')
    return sec * NS + nsec, frame, end - 4


def _align(off: int, n: int) -> int:
    return (off + n - 1) // n * n


def _string(buf: bytes, off: int) -> tuple[str, int]:
    off = _align(off, 4)
    (n,) = _U32.unpack_from(buf, off + 4)
    start = off + 8
    end = start + n
    if n == 0 or end > len(buf):
        raise CdrError('bad string length')
    return buf[start:end - 1].decode('utf-8'), end - 4


def _fits(buf: bytes, end: int) -> None:
    """Refuse a buffer longer than its type (``end``: body offset after the last field).

    As rosbags does: at most 3 bytes of padding may follow, so a payload of another, larger
    type (an Odometry on a wrench topic) is not read as this one.
    """
    if len(buf) > end + 4 + 3:
        raise CdrError(f'{len(buf) - end - 4} bytes after the message')


def wrench_stamped(buf: bytes) -> tuple[int, str, tuple[float, ...]]:
    """geometry_msgs/WrenchStamped -> (stamp_ns, frame_id, (fx, fy, fz, tx, ty, tz))."""
    stamp, frame, off = _header(buf)
    off = _align(off, 8)
    try:
        values = _F64x6.unpack_from(buf, off + 4)
    except struct.error as err:
        raise CdrError(str(err)) from err
    _fits(buf, off + 6 * 8)
    return stamp, frame, values


def odometry(buf: bytes) -> tuple[int, str, str, tuple[float, ...], tuple[float, ...]]:
    """nav_msgs/Odometry -> (stamp_ns, frame, child, (x, y, z, qx, qy, qz, qw), twist 6)."""
    stamp, frame, off = _header(buf)
    try:
        child, off = _string(buf, off)
        off = _align(off, 8)
        pose = _F64x7.unpack_from(buf, off + 4)
        off += 7 * 8 + 36 * 8
        twist = _F64x6.unpack_from(buf, off + 4)
    except struct.error as err:
        raise CdrError(str(err)) from err
    _fits(buf, off + 6 * 8 + 36 * 8)
    return stamp, frame, child, pose, twist


def imu(buf: bytes) -> tuple[int, str, tuple[float, ...], tuple[float, ...]]:
    """sensor_msgs/Imu -> (stamp_ns, frame, (qx, qy, qz, qw), angular velocity (x, y, z))."""
    stamp, frame, off = _header(buf)
    off = _align(off, 8)
    try:
        q = _F64x4.unpack_from(buf, off + 4)
        off += 4 * 8 + 9 * 8
        w = _F64x3.unpack_from(buf, off + 4)
    except struct.error as err:
        raise CdrError(str(err)) from err
    _fits(buf, off + 3 * 8 + 9 * 8 + 3 * 8 + 9 * 8)
    return stamp, frame, q, w


def joint_state(buf: bytes) -> tuple[int, str, tuple[str, ...], tuple[float, ...],
                                     tuple[float, ...]]:
    """sensor_msgs/JointState -> (stamp_ns, frame, names, positions, velocities)."""
    stamp, frame, off = _header(buf)
    try:
        off = _align(off, 4)
        (count,) = _U32.unpack_from(buf, off + 4)
        off += 4
        names = []
        for _ in range(count):
            name, off = _string(buf, off)
            names.append(name)
        arrays = []
        for _ in range(3):          # position, velocity, effort (skipped, but it must be there)
            off = _align(off, 4)
            (n,) = _U32.unpack_from(buf, off + 4)
            off += 4
            if n:
                off = _align(off, 8)
            arrays.append(struct.unpack_from(f'<{n}d', buf, off + 4) if len(arrays) < 2
                          else ())
            off += 8 * n
        if off + 4 > len(buf):
            raise CdrError('joint state cut short')
    except struct.error as err:
        raise CdrError(str(err)) from err
    _fits(buf, off)
    return stamp, frame, tuple(names), arrays[0], arrays[1]


# -- encoders of the node's outputs (bag replay hot path) ---------------------------------
class CdrWriter:
    """Little-endian XCDR1 writer: alignment relative to the body after the 4-byte header."""

    def __init__(self) -> None:
        """Start with the encapsulation header (CDR_LE)."""
        self.buf = bytearray(b'\x00\x01\x00\x00')

    def _align(self, n: int) -> None:
        pad = (-(len(self.buf) - 4)) % n
        if pad:
            self.buf += b'\x00' * pad

    def u32(self, value: int) -> None:
        """Append a uint32."""
        self._align(4)
        self.buf += _U32.pack(value)

    def time(self, stamp_ns: int) -> None:
        """Append a builtin_interfaces/Time."""
        self._align(4)
        sec, nsec = divmod(int(stamp_ns), NS)
        self.buf += _I32.pack(sec, nsec)

    def string(self, text: str) -> None:
        """Append text: its length with the terminating NUL, then the bytes."""
        raw = text.encode('utf-8') + b'\x00'
        self.u32(len(raw))
        self.buf += raw

    def f64s(self, *values: float) -> None:
        """Append float64 values (aligned to 8)."""
        self._align(8)
        self.buf += struct.pack(f'<{len(values)}d', *values)

    def f64_sequence(self, values) -> None:
        """Append a float64[] sequence."""
        self.u32(len(values))
        if len(values):
            self.f64s(*values)

    def header(self, stamp_ns: int, frame_id: str) -> None:
        """Append a std_msgs/Header."""
        self.time(stamp_ns)
        self.string(frame_id)

    def octet(self, value: int) -> None:
        """Append a byte / uint8 / bool."""
        self.buf.append(value)

    def getvalue(self, pad: bool = True) -> bytes:
        """The serialised message, its end padded to 4 bytes unless ``pad`` is False.

        The padding is what the cycle outputs have always carried (and the shipped replay
        bags hold); rosbags' serialiser, like rclpy's, stops at the last byte, which is what
        the diagnostics carry. Deserialisers ignore the trailing bytes.
        """
        if pad:
            self._align(4)
        return bytes(self.buf)


def encode_twist_stamped(stamp_ns: int, frame_id: str, linear, angular) -> bytes:
    """geometry_msgs/TwistStamped."""
    w = CdrWriter()
    w.header(stamp_ns, frame_id)
    w.f64s(*linear, *angular)
    return w.getvalue()


_CDR_LE = b'\x00\x01\x00\x00'
_F64 = struct.Struct('<d')


def encode_float64(value: float) -> bytes:
    """std_msgs/Float64: the header, then the value at body offset 0 (aligned)."""
    return _CDR_LE + _F64.pack(value)


@lru_cache(maxsize=64)
def _labelled_array_head(labels: tuple[str, ...]) -> tuple[bytes, struct.Struct]:
    """All of a Float64MultiArray with one dimension per label before its data; the packer."""
    n = len(labels)
    w = CdrWriter()
    w.u32(n)
    for label in labels:
        w.string(label)
        w.u32(1)
        w.u32(1)
    w.u32(0)
    w.u32(n)
    if n:
        w._align(8)
    return bytes(w.buf), struct.Struct(f'<{n}d')


def encode_labelled_array(labels, values) -> bytes:
    """std_msgs/Float64MultiArray with one dimension (size 1, stride 1) per labelled value.

    The bytes before the data depend only on the labels (cached); the data ends 8-aligned,
    so no end padding follows.
    """
    labels = tuple(labels)
    if len(labels) != len(values):
        raise ValueError(f'{len(labels)} labels for {len(values)} values')
    head, pack = _labelled_array_head(labels)
    return head + pack.pack(*values)


def encode_path(stamp_ns: int, frame_id: str, xs, ys, qz, qw) -> bytes:
    """nav_msgs/Path of planar poses (z = 0, orientation (0, 0, qz, qw)), the path's header.

    The first PoseStamped is written field by field (its alignment depends on where it
    starts); every later one starts 8-aligned and has one fixed layout, so they are packed
    at once as a numpy record array.
    """
    import numpy as np
    w = CdrWriter()
    w.header(stamp_ns, frame_id)
    n = len(xs)
    w.u32(n)
    if n == 0:
        return w.getvalue()
    poses = np.zeros((n, 7))
    poses[:, 0], poses[:, 1] = xs, ys
    poses[:, 5], poses[:, 6] = qz, qw
    w.header(stamp_ns, frame_id)
    w.f64s(*poses[0])
    if n > 1:
        frame = frame_id.encode('utf-8') + b'\x00'
        pad = (-(12 + len(frame))) % 8
        fields = [('sec', '<i4'), ('nsec', '<u4'), ('len', '<u4'), ('frame', f'S{len(frame)}')]
        if pad:
            fields.append(('pad', f'V{pad}'))
        fields.append(('pose', '<f8', (7,)))
        rec = np.zeros(n - 1, dtype=np.dtype(fields))
        sec, nsec = divmod(int(stamp_ns), NS)
        rec['sec'], rec['nsec'], rec['len'] = sec, nsec, len(frame)
        rec['frame'] = frame
        rec['pose'] = poses[1:]
        w.buf += rec.tobytes()
    return w.getvalue()


def encode_marker_array(stamp_ns: int, frame_id: str, ns: str, markers) -> bytes:
    """visualization_msgs/MarkerArray of :class:`plow_slip_ros.formats.codec.MarkerSpec` items.

    Fields not in the spec keep their defaults (identity orientation apart from the spec's,
    zero lifetime, no colours, texture, uv coordinates, text or mesh).
    """
    w = CdrWriter()
    w.u32(len(markers))
    for m in markers:
        w.header(stamp_ns, frame_id)
        w.string(ns)
        w._align(4)
        w.buf += struct.pack('<3i', m.id, m.type, m.action)
        w.f64s(m.position[0], m.position[1], m.position[2], 0.0, 0.0, 0.0, 1.0)
        w.f64s(*m.scale)
        w._align(4)
        w.buf += struct.pack('<4f', *m.color)
        w.buf += struct.pack('<iI', 0, 0)          # lifetime
        w.octet(0)                                 # frame_locked
        w.u32(len(m.points))
        if m.points:
            w._align(8)
            w.buf += struct.pack(f'<{3 * len(m.points)}d', *chain.from_iterable(m.points))
        w.buf += _MARKER_TAIL     # the offset is 4-aligned here: the tail's bytes are fixed
    return w.getvalue()


def _marker_tail() -> bytes:
    """The default fields after a Marker's points, written from a 4-aligned offset."""
    w = CdrWriter()
    w.u32(0)                                   # colors
    w.string('')                               # texture_resource
    w.header(0, '')                            # texture.header
    w.string('')                               # texture.format
    w.u32(0)                                   # texture.data
    w.u32(0)                                   # uv_coordinates
    w.string('')                               # text
    w.string('')                               # mesh_resource
    w.string('')                               # mesh_file.filename
    w.u32(0)                                   # mesh_file.data
    w.octet(0)                                 # mesh_use_embedded_materials
    return bytes(w.buf[4:])


_MARKER_TAIL = _marker_tail()


def encode_diagnostic_array(stamp_ns: int, statuses) -> bytes:
    """diagnostic_msgs/DiagnosticArray (no frame) of statuses with the DiagnosticStatus fields.

    ``statuses`` items have ``level`` (an int 0-3), ``name``, ``message``, ``hardware_id``
    and ``values`` ((key, value) string pairs). No end padding: these bytes equal rosbags'
    serialiser's, which wrote the diagnostics of the shipped replay bags.
    """
    w = CdrWriter()
    w.header(stamp_ns, '')
    w.u32(len(statuses))
    for st in statuses:
        w.octet(int(st.level))
        w.string(st.name)
        w.string(st.message)
        w.string(st.hardware_id)
        w.u32(len(st.values))
        for key, value in st.values:
            w.string(key)
            w.string(value)
    return w.getvalue(pad=False)
