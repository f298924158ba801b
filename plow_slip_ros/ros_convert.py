"""Conversions between ROS messages and the plain values of :mod:`plow_slip_ros.processing`.

Inputs become tuples of floats and integer nanosecond stamps; a
:class:`~plow_slip_ros.processing.CycleOutput` becomes the published messages. Every float
handed to a message goes through ``float()`` (rclpy rejects ints and numpy scalars).
"""
from __future__ import annotations

import math
from typing import Any

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, PoseStamped, TwistStamped
from nav_msgs.msg import Path
from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension
from visualization_msgs.msg import Marker, MarkerArray

from plow_slip_ros.processing import NS, SLIP_FIELDS, SOIL_FIELDS, CycleOutput, DiagnosticRecord

MARKER_NS = 'plow_slip'
FORCE_SCALE = 1e-4  # [m/N] marker arrow length per newton


def stamp_ns(stamp: Any) -> int:
    """builtin_interfaces/Time -> integer nanoseconds."""
    return int(stamp.sec) * NS + int(stamp.nanosec)


def to_time(ns: int) -> Time:
    """Integer nanoseconds -> builtin_interfaces/Time."""
    sec, nanosec = divmod(int(ns), NS)
    return Time(sec=sec, nanosec=nanosec)


def yaw_of(q: Any) -> float:
    """Yaw of a geometry_msgs/Quaternion [rad]."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def wrench_args(msg: Any) -> tuple:
    """geometry_msgs/WrenchStamped -> (stamp_ns, frame_id, fx, fy, fz, tx, ty, tz)."""
    f, t = msg.wrench.force, msg.wrench.torque
    return (stamp_ns(msg.header.stamp), msg.header.frame_id, f.x, f.y, f.z, t.x, t.y, t.z)


def odom_args(msg: Any) -> tuple:
    """nav_msgs/Odometry -> (stamp_ns, frame_id, child_frame_id, x, y, yaw, vx, vy, wz)."""
    p, tw = msg.pose.pose, msg.twist.twist
    return (stamp_ns(msg.header.stamp), msg.header.frame_id, msg.child_frame_id, p.position.x,
            p.position.y, yaw_of(p.orientation), tw.linear.x, tw.linear.y, tw.angular.z)


def imu_args(msg: Any) -> tuple:
    """sensor_msgs/Imu -> (stamp_ns, frame_id, qx, qy, qz, qw, wz)."""
    q = msg.orientation
    return (stamp_ns(msg.header.stamp), msg.header.frame_id, q.x, q.y, q.z, q.w,
            msg.angular_velocity.z)


def joint_args(msg: Any) -> tuple:
    """sensor_msgs/JointState -> (stamp_ns, names, positions)."""
    return (stamp_ns(msg.header.stamp), list(msg.name), list(msg.position))


def steering_twist(out: CycleOutput, frame_id: str) -> TwistStamped:
    """~/steering_correction: angular.z = -V kappa, linear.y = -V sin(psi), linear.x = V."""
    msg = TwistStamped()
    msg.header.stamp = to_time(out.stamp_ns)
    msg.header.frame_id = frame_id
    msg.twist.linear.x = float(out.speed)
    msg.twist.linear.y = float(out.lateral_velocity_correction)
    msg.twist.angular.z = float(out.yaw_rate_correction)
    return msg


def float64(value: float) -> Float64:
    """std_msgs/Float64."""
    return Float64(data=float(value))


def labelled_array(labels: tuple[str, ...], values) -> Float64MultiArray:
    """A Float64MultiArray whose dim[0].label lists the fields (comma-separated)."""
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=','.join(labels), size=len(labels),
                                          stride=len(labels))]
    msg.layout.data_offset = 0
    msg.data = [float(v) for v in values]
    return msg


def slip_array(out: CycleOutput) -> Float64MultiArray:
    """~/slip_state: the :data:`SLIP_FIELDS` with dim[0].label listing them."""
    return labelled_array(SLIP_FIELDS, out.slip_array)


def soil_array(out: CycleOutput) -> Float64MultiArray:
    """~/soil_estimate: the :data:`SOIL_FIELDS` of the side-difference estimate."""
    assert out.soil is not None
    return labelled_array(SOIL_FIELDS, out.soil.as_tuple())


def path_msg(out: CycleOutput, frame_id: str) -> Path:
    """~/predicted_path in the odometry frame (empty when there is no valid prediction)."""
    msg = Path()
    msg.header.stamp = to_time(out.stamp_ns)
    msg.header.frame_id = frame_id
    if out.path is None:
        return msg
    poses = []
    for x, y, th in zip(out.path.x, out.path.y, out.path.theta):
        ps = PoseStamped()
        ps.header = msg.header
        ps.pose.position.x = float(x)
        ps.pose.position.y = float(y)
        ps.pose.orientation.z = float(math.sin(th / 2))
        ps.pose.orientation.w = float(math.cos(th / 2))
        poses.append(ps)
    msg.poses = poses
    return msg


def _marker(out: CycleOutput, frame_id: str, mid: int, kind: int) -> Marker:
    m = Marker()
    m.header.stamp = to_time(out.stamp_ns)
    m.header.frame_id = frame_id
    m.ns = MARKER_NS
    m.id = mid
    m.type = kind
    m.action = Marker.ADD
    m.pose.orientation.w = 1.0
    m.color.a = 1.0
    return m


def _arrow(out, frame_id, mid, start, force, rgb) -> Marker:
    m = _marker(out, frame_id, mid, Marker.ARROW)
    m.points = [Point(x=float(start[0]), y=float(start[1]), z=0.3),
                Point(x=float(start[0] + FORCE_SCALE * force[0]),
                      y=float(start[1] + FORCE_SCALE * force[1]), z=0.3)]
    m.scale.x, m.scale.y, m.scale.z = 0.05, 0.1, 0.15
    m.color.r, m.color.g, m.color.b = (float(c) for c in rgb)
    return m


def markers_msg(out: CycleOutput, frame_id: str) -> MarkerArray:
    """~/markers in base_link: the hitch force, the pole, the turn circle, side frictions.

    Ids: hitch force arrow 0, pole 1, turn circle of C 2, friction resultant of the left 3
    and the right 4 side; the pole and the circle are deleted when the motion is straight.
    """
    arr = MarkerArray()
    md = out.markers
    if md is None:
        return arr
    arr.markers.append(_arrow(out, frame_id, 0, md.hitch_point, md.hitch_force, (1, 0, 0)))
    pole = _marker(out, frame_id, 1, Marker.SPHERE)
    if md.pole is None:
        pole.action = Marker.DELETE
    else:
        pole.pose.position.x, pole.pose.position.y = float(md.pole[0]), float(md.pole[1])
        pole.scale.x = pole.scale.y = pole.scale.z = 0.3
        pole.color.r, pole.color.g, pole.color.b = 1.0, 1.0, 0.0
    arr.markers.append(pole)
    circle = _marker(out, frame_id, 2, Marker.LINE_STRIP)
    if md.turn_centre is None:
        circle.action = Marker.DELETE
    else:
        cx, cy = md.turn_centre
        r = md.turn_radius
        circle.points = [Point(x=float(cx + r * math.cos(2 * math.pi * i / 90)),
                               y=float(cy + r * math.sin(2 * math.pi * i / 90)))
                         for i in range(91)]
        circle.scale.x = 0.05
        circle.color.g, circle.color.b = 1.0, 1.0
    arr.markers.append(circle)
    for i, sf in enumerate(md.side_forces):
        arr.markers.append(_arrow(out, frame_id, 3 + i, (sf.x, sf.y), (sf.fx, sf.fy),
                                  (0, 1, 0)))
    return arr


def diagnostics_msg(records: tuple[DiagnosticRecord, ...], stamp: int) -> DiagnosticArray:
    """/diagnostics from the processor's records."""
    msg = DiagnosticArray()
    msg.header.stamp = to_time(stamp)
    for r in records:
        msg.status.append(DiagnosticStatus(
            level=bytes([int(r.level)]), name=r.name, message=r.message,
            hardware_id=r.hardware_id,
            values=[KeyValue(key=k, value=v) for k, v in r.values]))
    return msg
