"""Conversions between rclpy messages and the plain values of the pipeline.

Inputs become tuples of floats and integer nanosecond stamps through the ROS-free
:mod:`plow_slip_ros.formats.msg_args` (re-exported here for the node); the outputs are
published as the CDR bytes of :data:`plow_slip_ros.pipeline.outputs.OUTPUTS` (no rclpy
message is built for them).
"""
from __future__ import annotations

from builtin_interfaces.msg import Time

from plow_slip_ros.formats.cdr import NS
from plow_slip_ros.formats.msg_args import (
    imu_args, joint_args, odom_args, stamp_ns, wrench_args)

__all__ = ['imu_args', 'joint_args', 'odom_args', 'stamp_ns', 'to_time', 'wrench_args']


def to_time(ns: int) -> Time:
    """Integer nanoseconds -> builtin_interfaces/Time."""
    sec, nanosec = divmod(int(ns), NS)
    return Time(sec=sec, nanosec=nanosec)
