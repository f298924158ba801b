"""Input messages -> the plain arguments of the pipeline's ``on_*`` methods, without ROS.

These functions only read attributes by the ROS field names, so they serve rclpy messages (the
node) and rosbags messages (the replay's reference decoder) alike. The arguments are those of
:meth:`~plow_slip_ros.pipeline.processor.SlipProcessor.on_wrench`, ``on_odom``, ``on_imu`` and
``on_joint_state`` (without ``received_ns``).
"""
from __future__ import annotations

from typing import Any

from plow_slip_ros.formats.cdr import NS


def stamp_ns(stamp: Any) -> int:
    """builtin_interfaces/Time -> integer nanoseconds (sec * 1e9 + nanosec)."""
    return int(stamp.sec) * NS + int(stamp.nanosec)


def wrench_args(msg: Any) -> tuple:
    """geometry_msgs/WrenchStamped -> (stamp_ns, frame_id, fx, fy, fz, tx, ty, tz)."""
    f, t = msg.wrench.force, msg.wrench.torque
    return (stamp_ns(msg.header.stamp), msg.header.frame_id, f.x, f.y, f.z, t.x, t.y, t.z)


def odom_args(msg: Any) -> tuple:
    """nav_msgs/Odometry -> (stamp_ns, frame_id, child_frame_id, x, y, qx, qy, qz, qw, vx, vy, wz).

    The orientation goes in as it came: the pipeline checks its norm and takes the yaw.
    """
    p, tw = msg.pose.pose, msg.twist.twist
    q = p.orientation
    return (stamp_ns(msg.header.stamp), msg.header.frame_id, msg.child_frame_id, p.position.x,
            p.position.y, q.x, q.y, q.z, q.w, tw.linear.x, tw.linear.y, tw.angular.z)


def imu_args(msg: Any) -> tuple:
    """sensor_msgs/Imu -> (stamp_ns, frame_id, qx, qy, qz, qw, wz)."""
    q = msg.orientation
    return (stamp_ns(msg.header.stamp), msg.header.frame_id, q.x, q.y, q.z, q.w,
            msg.angular_velocity.z)


def joint_args(msg: Any) -> tuple:
    """sensor_msgs/JointState -> (stamp_ns, names, positions)."""
    return (stamp_ns(msg.header.stamp), list(msg.name), list(msg.position))
