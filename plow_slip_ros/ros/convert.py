"""Conversions between ROS messages and the plain values of the pipeline.

Inputs become tuples of floats and integer nanosecond stamps; a
:class:`~plow_slip_ros.pipeline.processor.CycleOutput` becomes the published messages. Every float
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

from plow_slip_ros.pipeline.outputs import MARKER_NS, marker_specs, output_names
from plow_slip_ros.pipeline.records import (
    NS, SLIP_FIELDS, SOIL_FIELDS, CycleOutput, DiagnosticRecord)


def stamp_ns(stamp: Any) -> int:
    """builtin_interfaces/Time -> integer nanoseconds."""
    return int(stamp.sec) * NS + int(stamp.nanosec)


def to_time(ns: int) -> Time:
    """Integer nanoseconds -> builtin_interfaces/Time."""
    sec, nanosec = divmod(int(ns), NS)
    return Time(sec=sec, nanosec=nanosec)


def quaternion_yaw(qx: float, qy: float, qz: float, qw: float) -> float:
    """Yaw of a unit quaternion (x, y, z, w) [rad]."""
    return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


def yaw_of(q: Any) -> float:
    """Yaw of a geometry_msgs/Quaternion [rad]."""
    return quaternion_yaw(q.x, q.y, q.z, q.w)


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


def markers_msg(out: CycleOutput, frame_id: str) -> MarkerArray:
    """~/markers in base_link from :func:`plow_slip_ros.pipeline.outputs.marker_specs`."""
    arr = MarkerArray()
    for spec in marker_specs(out):
        m = Marker()
        m.header.stamp = to_time(out.stamp_ns)
        m.header.frame_id = frame_id
        m.ns = MARKER_NS
        m.id, m.type, m.action = spec.id, spec.type, spec.action
        m.pose.position.x, m.pose.position.y, m.pose.position.z = spec.position
        m.pose.orientation.w = 1.0
        m.scale.x, m.scale.y, m.scale.z = spec.scale
        m.color.r, m.color.g, m.color.b, m.color.a = spec.color
        m.points = [Point(x=x, y=y, z=z) for x, y, z in spec.points]
        arr.markers.append(m)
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


def cycle_messages(out: CycleOutput, settings: Any) -> list[tuple[str, Any]]:
    """The messages one cycle publishes, as (output name, message), in publishing order.

    The corrections and ~/slip_state go out every cycle, ~/soil_estimate while adaptation
    runs, ~/predicted_path and ~/markers when the processor produced them (it throttles them
    to ``visualization.rate``); :func:`~plow_slip_ros.pipeline.outputs.output_names`
    decides, and the
    bag replay writes the same outputs from :func:`plow_slip_ros.pipeline.outputs.cycle_payloads`.
    """
    base, odom = settings.frames_base_link, settings.frames_odom
    build = {
        'steering_correction': lambda: steering_twist(out, base),
        'curvature_correction': lambda: float64(out.curvature_correction),
        'steering_angle_correction': lambda: float64(out.steering_angle_correction),
        'track_speed_ratio_correction': lambda: float64(out.track_speed_ratio_correction),
        'heading_offset': lambda: float64(out.heading_offset),
        'slip_state': lambda: slip_array(out),
        'soil_estimate': lambda: soil_array(out),
        'predicted_path': lambda: path_msg(out, odom),
        'markers': lambda: markers_msg(out, base),
    }
    return [(name, build[name]()) for name in output_names(out)]
