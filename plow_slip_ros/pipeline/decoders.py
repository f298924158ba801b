"""CDR bytes -> the frozen input samples: one decoder per message type, from one registry.

:data:`DECODERS` maps each input message type of :data:`~plow_slip_ros.pipeline.ports.PORTS`
to its :class:`Decoder`: the fast path reads the little-endian CDR with the hand-written
readers of :mod:`plow_slip_ros.formats.cdr` and builds the sample at once; a payload those
refuse (big-endian, malformed, bad UTF-8) goes to the reference deserialiser (rosbags'
typestore, :meth:`plow_slip_ros.formats.codec.RosbagsCodec.deserialize`) and the sample is
read from the message by the ROS field names. The node (raw subscriptions), the bag replay and
the batch decode with :class:`SampleDecoder`, so live and offline share every step from the
bytes on.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

from plow_slip_ros.formats import cdr
from plow_slip_ros.pipeline.inputs import ImuSample, JointStateSample, OdomSample, WrenchSample
from plow_slip_ros.pipeline.ports import (
    IMU_TYPE, JOINT_STATE_TYPE, ODOMETRY_TYPE, PORTS, WRENCH_TYPE, Sample)

#: Errors of a payload that is not a message of the expected type (any decoder).
DECODE_ERRORS = (ValueError, IndexError, KeyError, AttributeError, TypeError)


def stamp_ns(stamp: Any) -> int:
    """builtin_interfaces/Time -> integer nanoseconds (sec * 1e9 + nanosec)."""
    return int(stamp.sec) * cdr.NS + int(stamp.nanosec)


# -- the fast path: hand-written CDR -------------------------------------------------------
def _fast_wrench(data: bytes) -> WrenchSample:
    stamp, frame, w = cdr.wrench_stamped(data)
    return WrenchSample(stamp, frame, w[:3], w[3:])


def _fast_odom(data: bytes) -> OdomSample:
    stamp, frame, child, pose, twist = cdr.odometry(data)
    return OdomSample(stamp, frame, child, pose[0], pose[1], pose[3:7], twist[0], twist[1],
                      twist[5])


def _fast_imu(data: bytes) -> ImuSample:
    stamp, frame, q, w = cdr.imu(data)
    return ImuSample(stamp, frame, q, w[2])


def _fast_joints(data: bytes) -> JointStateSample:
    stamp, _, names, positions, velocities = cdr.joint_state(data)
    return JointStateSample(stamp, names, positions, velocities)


# -- from a message object (rosbags or rclpy), by the ROS field names ---------------------
def wrench_of(msg: Any) -> WrenchSample:
    """geometry_msgs/WrenchStamped -> :class:`WrenchSample`."""
    f, t = msg.wrench.force, msg.wrench.torque
    return WrenchSample(stamp_ns(msg.header.stamp), msg.header.frame_id, (f.x, f.y, f.z),
                        (t.x, t.y, t.z))


def odom_of(msg: Any) -> OdomSample:
    """nav_msgs/Odometry -> :class:`OdomSample` (the orientation as it came)."""
    p, tw = msg.pose.pose, msg.twist.twist
    q = p.orientation
    return OdomSample(stamp_ns(msg.header.stamp), msg.header.frame_id, msg.child_frame_id,
                      p.position.x, p.position.y, (q.x, q.y, q.z, q.w), tw.linear.x,
                      tw.linear.y, tw.angular.z)


def imu_of(msg: Any) -> ImuSample:
    """sensor_msgs/Imu -> :class:`ImuSample`."""
    q = msg.orientation
    return ImuSample(stamp_ns(msg.header.stamp), msg.header.frame_id, (q.x, q.y, q.z, q.w),
                     msg.angular_velocity.z)


def joints_of(msg: Any) -> JointStateSample:
    """sensor_msgs/JointState -> :class:`JointStateSample` (names, positions, velocities)."""
    return JointStateSample(stamp_ns(msg.header.stamp), tuple(msg.name),
                            tuple(float(v) for v in msg.position),
                            tuple(float(v) for v in msg.velocity))


@dataclass(frozen=True)
class Decoder:
    """The decoder of one message type: the fast CDR path and the reading of a message."""

    msgtype: str
    fast: Callable[[bytes], Sample]
    of_message: Callable[[Any], Sample]


#: THE decoder registry: message type -> :class:`Decoder`.
DECODERS: Mapping[str, Decoder] = MappingProxyType({d.msgtype: d for d in (
    Decoder(WRENCH_TYPE, _fast_wrench, wrench_of),
    Decoder(ODOMETRY_TYPE, _fast_odom, odom_of),
    Decoder(IMU_TYPE, _fast_imu, imu_of),
    Decoder(JOINT_STATE_TYPE, _fast_joints, joints_of),
)})
assert set(DECODERS) == {p.msgtype for p in PORTS}, 'an input without its decoder'


def sample_texts(sample: Sample) -> tuple[str, ...]:
    """The frame ids (odometry: and the child frame; joint states: the names) of a sample."""
    if isinstance(sample, JointStateSample):
        return sample.names
    if isinstance(sample, OdomSample):
        return (sample.frame_id, sample.child_frame_id)
    return (sample.frame_id,)


class SampleDecoder:
    """Bytes of an input message -> its frozen sample (fast path, then the reference).

    ``reference``: ``(data, msgtype) -> message`` for what the fast readers refuse (e.g.
    :meth:`plow_slip_ros.formats.bag.BagReader.deserializer`, which names the bag in its
    errors); rosbags' ROS 2 Jazzy typestore by default, made on first use.
    """

    def __init__(self, reference: Callable[[bytes, str], Any] | None = None) -> None:
        """Use ``reference`` for the payloads the fast readers refuse."""
        self._reference = reference

    @property
    def reference(self) -> Callable[[bytes, str], Any]:
        """The reference deserialiser."""
        if self._reference is None:
            from plow_slip_ros.formats.codec import RosbagsCodec
            self._reference = RosbagsCodec().deserialize
        return self._reference

    def __call__(self, msgtype: str, data: bytes) -> Sample:
        """The sample of ``data``, a message of ``msgtype`` (a key of :data:`DECODERS`).

        Raises:
            ValueError, IndexError, ...: (:data:`DECODE_ERRORS`) the payload is not such a
                message (from the reference deserialiser).
        """
        decoder = DECODERS[msgtype]
        try:
            return decoder.fast(data)
        except (cdr.CdrError, UnicodeDecodeError):
            return decoder.of_message(self.reference(data, msgtype))
