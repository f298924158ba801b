"""Fast decoders of the node's input messages from little-endian CDR (bag replay hot path).

Each decoder takes the serialised bytes (with the 4-byte encapsulation header) and returns the
plain values the processing layer takes, without building message objects. Alignment is
relative to the byte after the encapsulation header (XCDR1). Anything else (big-endian data,
a malformed buffer) raises :class:`CdrError`; callers then fall back to rosbags' generic
deserialiser, which is the reference these decoders are tested against.
"""
from __future__ import annotations

import struct

_I32 = struct.Struct('<iI')
_U32 = struct.Struct('<I')
_F64x3 = struct.Struct('<3d')
_F64x4 = struct.Struct('<4d')
_F64x6 = struct.Struct('<6d')
_F64x7 = struct.Struct('<7d')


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
    return sec * 1_000_000_000 + nsec, frame, end - 4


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


def wrench_stamped(buf: bytes) -> tuple[int, str, tuple[float, ...]]:
    """geometry_msgs/WrenchStamped -> (stamp_ns, frame_id, (fx, fy, fz, tx, ty, tz))."""
    stamp, frame, off = _header(buf)
    off = _align(off, 8)
    try:
        return stamp, frame, _F64x6.unpack_from(buf, off + 4)
    except struct.error as err:
        raise CdrError(str(err)) from err


def odometry(buf: bytes) -> tuple[int, str, str, tuple[float, ...], tuple[float, ...]]:
    """nav_msgs/Odometry -> (stamp_ns, frame, child, (x, y, z, qx, qy, qz, qw), twist 6)."""
    stamp, frame, off = _header(buf)
    child, off = _string(buf, off)
    off = _align(off, 8)
    try:
        pose = _F64x7.unpack_from(buf, off + 4)
        off += 7 * 8 + 36 * 8
        twist = _F64x6.unpack_from(buf, off + 4)
    except struct.error as err:
        raise CdrError(str(err)) from err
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
    return stamp, frame, q, w


def joint_state(buf: bytes) -> tuple[int, str, tuple[str, ...], tuple[float, ...]]:
    """sensor_msgs/JointState -> (stamp_ns, frame, names, positions)."""
    stamp, frame, off = _header(buf)
    try:
        off = _align(off, 4)
        (count,) = _U32.unpack_from(buf, off + 4)
        off += 4
        names = []
        for _ in range(count):
            name, off = _string(buf, off)
            names.append(name)
        off = _align(off, 4)
        (npos,) = _U32.unpack_from(buf, off + 4)
        off += 4
        if npos:
            off = _align(off, 8)
        pos = struct.unpack_from(f'<{npos}d', buf, off + 4)
    except struct.error as err:
        raise CdrError(str(err)) from err
    return stamp, frame, tuple(names), pos


DECODERS = {
    'geometry_msgs/msg/WrenchStamped': wrench_stamped,
    'nav_msgs/msg/Odometry': odometry,
    'sensor_msgs/msg/Imu': imu,
    'sensor_msgs/msg/JointState': joint_state,
}
