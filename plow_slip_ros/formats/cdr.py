# Copyright 2026 plow_slip_ros maintainers
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.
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


def float64_multi_array(buf: bytes) -> tuple[tuple[str, ...], tuple[float, ...]]:
    """std_msgs/Float64MultiArray -> (the dimensions' labels, data) (a simulated bag's truth)."""
    if len(buf) < 8 or buf[1] != 1:
        raise CdrError('not little-endian CDR')
    try:
        (count,) = _U32.unpack_from(buf, 4)
        off = 4
        labels = []
        for _ in range(count):
            label, off = _string(buf, off)
            off = _align(off, 4) + 8            # size, stride
            labels.append(label)
        off = _align(off, 4) + 4                # data_offset
        (n,) = _U32.unpack_from(buf, off + 4)
        off += 4
        if n:
            off = _align(off, 8)
        data = struct.unpack_from(f'<{n}d', buf, off + 4)
        off += 8 * n
    except struct.error as err:
        raise CdrError(str(err)) from err
    _fits(buf, off)
    return tuple(labels), data


# -- encoders of the node's outputs (bag replay hot path) ---------------------------------
class CdrWriter:
    """Little-endian XCDR1 writer: alignment relative to the body after the 4-byte header."""

    def __init__(self) -> None:
        """Start with the encapsulation header (CDR_LE)."""
        self.buf = bytearray(b'\x00\x01\x00\x00')

    def _align(self, n: int) -> None:
        pad = -(len(self.buf) - 4) % n
        if pad:
            self.buf += bytes(pad)

    def u32(self, value: int) -> None:
        """Append a uint32."""
        buf = self.buf
        pad = -len(buf) % 4          # the body starts 4 bytes in: the same alignment
        if pad:
            buf += bytes(pad)
        buf += _U32.pack(value)

    def time(self, stamp_ns: int) -> None:
        """Append a builtin_interfaces/Time."""
        self._align(4)
        self.buf += _I32.pack(*divmod(int(stamp_ns), NS))

    def string(self, text: str) -> None:
        """Append text: its length with the terminating NUL, then the bytes."""
        raw = text.encode('utf-8') + b'\x00'
        buf = self.buf
        pad = -len(buf) % 4
        if pad:
            buf += bytes(pad)
        buf += _U32.pack(len(raw))
        buf += raw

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


_CDR_LE = b'\x00\x01\x00\x00'
_F64 = struct.Struct('<d')


def _stamp(stamp_ns: int) -> bytes:
    """The encapsulation header and a builtin_interfaces/Time at body offset 0."""
    return _CDR_LE + _I32.pack(*divmod(int(stamp_ns), NS))


@lru_cache(maxsize=64)
def _after_stamp(frame_id: str, *fields: tuple[str, str | int], phase: int = 0) -> bytes:
    """The fixed bytes after a header's stamp: its frame_id, then ``fields``, aligned.

    ``fields`` (written after the header, in order): ``('string', text)``,
    ``('u32', n)`` or ``('align', n)`` (padding to n). ``phase``: the header's body offset
    modulo 8 (0 or 4; 0 for a message's leading header, which :func:`_stamp` writes), so
    the alignment is the message's.
    """
    w = CdrWriter()
    w.buf += bytes(phase)
    w.header(0, frame_id)
    for kind, value in fields:
        if kind == 'string':
            w.string(str(value))
        elif kind == 'u32':
            w.u32(int(value))
        else:
            w._align(int(value))
    return bytes(w.buf[12 + phase:])


def encode_twist_stamped(stamp_ns: int, frame_id: str, linear, angular) -> bytes:
    """geometry_msgs/TwistStamped: the header, then six float64 (8-aligned, no end padding)."""
    return _stamp(stamp_ns) + _after_stamp(frame_id, ('align', 8)) + _F64x6.pack(*linear, *angular)


def encode_float64(value: float) -> bytes:
    """std_msgs/Float64: the header, then the value at body offset 0 (aligned)."""
    return _CDR_LE + _F64.pack(value)


def check_labels(labels) -> None:
    """Refuse field names that cannot be joined by commas into one label and split back."""
    bad = [label for label in labels if not label or ',' in label]
    if bad:
        raise ValueError(f'field names must be non-empty and hold no comma: {bad!r}')


@lru_cache(maxsize=64)
def _labelled_array_head(labels: tuple[str, ...]) -> tuple[bytes, struct.Struct]:
    """All of a labelled Float64MultiArray before its data (one dimension); the packer."""
    check_labels(labels)
    n = len(labels)
    w = CdrWriter()
    w.u32(1)                      # layout.dim: one dimension
    w.string(','.join(labels))    # its label: the field names in data order
    w.u32(n)                      # size
    w.u32(n)                      # stride
    w.u32(0)                      # data_offset
    w.u32(n)                      # data
    if n:
        w._align(8)
    return bytes(w.buf), struct.Struct(f'<{n}d')


def encode_labelled_array(labels, values) -> bytes:
    """std_msgs/Float64MultiArray of N labelled values: one dimension, size N, stride N.

    ``layout.dim[0].label`` is the field names joined by commas (no name may hold one),
    ``data_offset`` 0. The bytes before the data depend only on the labels (cached); the
    data ends 8-aligned, so no end padding follows.
    """
    labels = tuple(labels)
    if len(labels) != len(values):
        raise ValueError(f'{len(labels)} labels for {len(values)} values')
    head, pack = _labelled_array_head(labels)
    return head + pack.pack(*values)


def encode_joint_state(stamp_ns: int, frame_id: str, names, positions) -> bytes:
    """sensor_msgs/JointState of named values: name, position; velocity and effort empty."""
    n = len(names)
    if n != len(positions):
        raise ValueError(f'{n} names for {len(positions)} values')
    head, pack = _joint_state_layout(frame_id, tuple(names))
    return _stamp(stamp_ns) + head + pack.pack(*positions) + _EMPTY_SEQUENCES


#: velocity and effort, both empty, after the 8-aligned positions (the end then 4-aligned)
_EMPTY_SEQUENCES = bytes(8)


@lru_cache(maxsize=64)
def _joint_state_layout(frame_id: str, names: tuple[str, ...]) -> tuple[bytes, struct.Struct]:
    """All of a JointState after its stamp and before its positions; their packer."""
    n = len(names)
    fields = (('u32', n), *(('string', name) for name in names), ('u32', n))
    return _after_stamp(frame_id, *fields, *((('align', 8),) if n else ())), \
        struct.Struct(f'<{n}d')


def encode_tf_message(transforms) -> bytes:
    """tf2_msgs/TFMessage of :class:`plow_slip_ros.formats.codec.TransformSpec` items.

    Each TransformStamped starts 4-aligned and ends 8-aligned (its seven float64): the
    bytes between its stamp and its values depend only on its frames and that phase.
    """
    parts = [_CDR_LE, _U32.pack(len(transforms))]
    size = 4                      # body offset
    for t in transforms:
        head = _after_stamp(t.parent, ('string', t.child), ('align', 8), phase=size % 8)
        parts += (_I32.pack(*divmod(int(t.stamp_ns), NS)), head,
                  _F64x7.pack(*t.translation, *t.rotation))
        size += 8 + len(head) + 56
    return b''.join(parts)


def encode_path(stamp_ns: int, frame_id: str, xs, ys, qz, qw) -> bytes:
    """nav_msgs/Path of planar poses (z = 0, orientation (0, 0, qz, qw)), the path's header.

    The first PoseStamped follows the pose count (its alignment depends on where it starts);
    every later one starts 8-aligned and has one fixed layout (the header's bytes, then the
    seven float64), so they are packed at once as the rows of a uint64 array (the floats'
    bits copied).
    """
    import numpy as np
    n = len(xs)
    stamp = _I32.pack(*divmod(int(stamp_ns), NS))
    head = _after_stamp(frame_id, ('u32', n))
    if n == 0:
        return _CDR_LE + stamp + head
    first = _after_stamp(frame_id, ('align', 8), phase=(8 + len(head)) % 8)
    poses = np.zeros((n, 7), dtype='<f8')
    poses[:, 0], poses[:, 1] = xs, ys
    poses[:, 5], poses[:, 6] = qz, qw
    parts = [_CDR_LE, stamp, head, stamp, first, poses[0].tobytes()]
    if n > 1:
        header = np.frombuffer(stamp + _after_stamp(frame_id, ('align', 8)), dtype='<u8')
        k = len(header)
        rows = np.empty((n - 1, k + 7), dtype='<u8')
        rows[:, :k] = header
        rows[:, k:] = poses[1:].view('<u8')
        parts.append(rows.tobytes())
    return b''.join(parts)


def encode_marker_array(stamp_ns: int, frame_id: str, ns: str, markers,
                        lifetime_ns: int = 0) -> bytes:
    """visualization_msgs/MarkerArray of :class:`plow_slip_ros.formats.codec.MarkerSpec` items.

    Every marker lives ``lifetime_ns`` (0: until deleted). Fields not in the spec keep their
    defaults (identity orientation apart from the spec's, no colours, texture, uv
    coordinates, text or mesh). A marker's fixed bytes and its packer depend only on the
    frame, the namespace and where it starts (:func:`_marker_layout`).
    """
    life = _I32.pack(*divmod(int(lifetime_ns), NS))
    stamp = _I32.pack(*divmod(int(stamp_ns), NS))
    parts = [_CDR_LE, _U32.pack(len(markers))]
    size = 4                      # body offset
    for m in markers:
        pad = -size % 4           # the header's stamp is 4-aligned
        if pad:
            parts.append(bytes(pad))
            size += pad
        head, fields = _marker_layout(frame_id, ns, size % 8)
        x, y, z = m.position
        parts += (stamp, head, fields.pack(m.id, m.type, m.action, x, y, z, 0.0, 0.0, 0.0, 1.0,
                                           *m.scale, *m.color, life, 0, len(m.points)))
        size += 8 + len(head) + fields.size
        if m.points:              # 8-aligned here
            parts.append(_f64s(3 * len(m.points)).pack(*chain.from_iterable(m.points)))
            size += 24 * len(m.points)
        parts.append(_MARKER_TAIL)  # the offset is 4-aligned here: the tail's bytes are fixed
        size += len(_MARKER_TAIL)
    parts.append(bytes(-size % 4))
    return b''.join(parts)


@lru_cache(maxsize=64)
def _f64s(n: int) -> struct.Struct:
    """The packer of ``n`` float64 (little-endian, no padding)."""
    return struct.Struct(f'<{n}d')


@lru_cache(maxsize=64)
def _marker_layout(frame_id: str, ns: str, phase: int) -> tuple[bytes, struct.Struct]:
    """A Marker whose header starts at body offset ``phase`` modulo 8 (0 or 4).

    (Its bytes after the stamp and before the id: the frame and the namespace; the packer
    of the id, type and action, the pose (position, orientation), the scale, the colour
    (float32), the lifetime (8 bytes), frame_locked and the point count, with the padding
    between them.) The pose starts 8-aligned, so the point count ends 8-aligned.
    """
    head = _after_stamp(frame_id, ('string', ns), ('align', 4), phase=phase)
    pad = -(phase + 8 + len(head) + 12) % 8
    return head, struct.Struct(f'<3i{pad}x7d3d4f8sB3xI')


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
    head = _after_stamp('', ('u32', len(statuses)))
    parts = [_stamp(stamp_ns), head]
    size = 8 + len(head)          # body offset
    for st in statuses:
        parts.append(bytes((int(st.level),)))
        size = _append_strings(parts, size + 1, (st.name, st.message, st.hardware_id))
        pad = -size % 4
        parts.append(bytes(pad) + _U32.pack(len(st.values)))
        size = _append_strings(parts, size + pad + 4,
                               [text for key, value in st.values for text in (key, value)])
    return b''.join(parts)


def _append_strings(parts: list[bytes], size: int, texts) -> int:
    """Append CDR strings at body offset ``size`` to ``parts``; the offset after them.

    Each string as :meth:`CdrWriter.string` writes it: 4-aligned, its length with the
    terminating NUL, the UTF-8 bytes, the NUL.
    """
    for text in texts:
        raw = text.encode('utf-8')
        pad = -size % 4
        parts.append(bytes(pad) + _U32.pack(len(raw) + 1) + raw + b'\x00')
        size += pad + 5 + len(raw)
    return size
