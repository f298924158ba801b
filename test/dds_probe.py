"""The DDS test rig shared by the node tests: a slip node and a probe node on one executor.

A :class:`ProbeRig` owns a private rclpy context on a domain of its own (``ros_domain``), the
node under test, a probe node (the sensors, a stand-in tracker, the listeners) and one
single-threaded executor that spins both. Everything waits on conditions with generous
deadlines (:data:`DEADLINE`): a loaded 2-core machine may take seconds to discover, deliver or
run a callback, so nothing here counts messages in a time window or sleeps a fixed time.
"""
from __future__ import annotations

import math
import os
import time
from pathlib import Path
from typing import Callable

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

import rclpy  # noqa: E402
from geometry_msgs.msg import Twist, WrenchStamped  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.duration import Duration  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import QoSProfile, qos_profile_sensor_data  # noqa: E402

from plow_slip_ros.formats.params_file import read_parameter_file  # noqa: E402
from plow_slip_ros.ros.convert import to_time  # noqa: E402

CONFIG = Path(__file__).resolve().parent.parent / 'config'
DEADLINE = 60.0          # [s] the longest wait for any condition
SPEED = 2.0              # [m/s] the odometry's speed
SENSOR_PERIOD = 0.02     # [s] wrench and odometry at ~50 Hz
COMMAND_PERIOD = 0.05    # [s] the tracker at ~20 Hz
WRENCH = (-12000.0, 300.0, 500.0)   # fx, fy [N], tz [N m]: a draft right of C, a correction


def slip_parameters(overrides: dict) -> list[Parameter]:
    """The wheeled preset with ``overrides``, as parameter overrides of a node."""
    flat = read_parameter_file(CONFIG / 'wheeled.yaml')
    flat.update(overrides)
    return [Parameter(k, value=v) for k, v in flat.items()]


def as_tuple(t: Twist) -> tuple[float, ...]:
    """The six fields of a Twist."""
    return (t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y, t.angular.z)


def same_bits(a: tuple[float, ...], b: tuple[float, ...]) -> bool:
    """Field for field the same double (NaN equal to NaN, 0.0 not equal to -0.0)."""
    return all(math.copysign(1.0, x) == math.copysign(1.0, y) and
               (x == y or (math.isnan(x) and math.isnan(y))) for x, y in zip(a, b))


class ProbeRig:
    """The node ``make_node(context)`` and a probe node on one executor (see the module)."""

    def __init__(self, domain: int, make_node: Callable[[Context], object],
                 probe_name: str = 'probe', depth: int = 100) -> None:
        """Start the context, the node and the probe with its sensor and command publishers."""
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = make_node(self.context)
        self.probe = rclpy.create_node(probe_name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.executor.add_node(self.probe)
        self.reliable = QoSProfile(depth=depth)
        self.sent: list[Twist] = []
        self.out: list[Twist] = self.listen(Twist, '/cmd_vel_out')
        self.pub_cmd = self.probe.create_publisher(Twist, '/cmd_vel_in', self.reliable)
        self.pub_wrench = self.probe.create_publisher(WrenchStamped, '/hitch/wrench',
                                                      qos_profile_sensor_data)
        self.pub_odom = self.probe.create_publisher(Odometry, '/odom', qos_profile_sensor_data)
        self.last_sensors = 0.0
        self.last_command = 0.0
        self.speed = SPEED           # of the odometry spin_until(sensors=True) sends

    # -- waiting ------------------------------------------------------------------------
    def spin_until(self, predicate: Callable[[], bool], timeout: float = DEADLINE, *,
                   sensors: bool = False, commands: bool = False,
                   what: str = 'a condition') -> None:
        """Spin until ``predicate()``; with sensors (~50 Hz) and/or commands (~20 Hz) sent.

        Raises AssertionError after ``timeout`` [s] (a generous deadline, not a measurement).
        """
        end = time.monotonic() + timeout
        while not predicate():
            assert time.monotonic() < end, f'timed out after {timeout:g} s waiting for {what}'
            now = time.monotonic()
            if sensors and now - self.last_sensors >= SENSOR_PERIOD:
                self.last_sensors = now
                self.send_sensors(self.speed)
            if commands and now - self.last_command >= COMMAND_PERIOD:
                self.last_command = now
                self.send_command()
            self.executor.spin_once(timeout_sec=0.005)

    def wait_connected(self, *topics_heard: str) -> None:
        """Until the node subscribes to the probe's publishers and publishes ``topics_heard``.

        The node's publishers must also have matched the probe's subscriptions (discovery
        is done both ways), so nothing published afterwards is lost to it.
        """
        def ready() -> bool:
            return all(p.get_subscription_count() > 0 for p in (
                self.pub_cmd, self.pub_wrench, self.pub_odom)) and \
                all(self.node.count_subscribers(t) > 0 for t in topics_heard)
        self.spin_until(ready, what='discovery')

    def drain(self, publishers=(), lists: tuple[list, ...] = ()) -> None:
        """Deliver everything already published: acknowledged, then taken by the probe.

        ``publishers`` are the node's reliable publishers: each is waited on until every
        reader acknowledged its messages (they are then in the probe's queues); the
        executor then spins until the ``lists`` the probe fills stop growing over 20 spins
        that had nothing to do (so no message of before this call arrives later), and until
        every finite command sent came back on ``cmd_vel_out`` (when ``self.out`` is among
        them; a non-finite one is refused).
        """
        end = time.monotonic() + DEADLINE
        for pub in publishers:
            while not pub.wait_for_all_acked(Duration(seconds=0.05)):
                assert time.monotonic() < end, 'timed out waiting for acknowledgements'
                self.executor.spin_once(timeout_sec=0.0)
        if any(lst is self.out for lst in lists):
            expected = sum(all(math.isfinite(v) for v in as_tuple(t)) for t in self.sent)
            self.spin_until(lambda: len(self.out) >= expected, what='the commands back')
        quiet = 0
        while quiet < 20:
            before = sum(len(lst) for lst in lists)
            self.executor.spin_once(timeout_sec=0.001)
            quiet = quiet + 1 if sum(len(lst) for lst in lists) == before else 0
            assert time.monotonic() < end, 'timed out draining'

    # -- the probe's traffic ------------------------------------------------------------
    def listen(self, msgtype, topic: str) -> list:
        """A reliable subscription of the probe; the list it appends to."""
        heard: list = []
        self.probe.create_subscription(msgtype, topic, heard.append, self.reliable)
        return heard

    def send_command(self, vx: float = SPEED, wz: float | None = None,
                     vy: float | None = None) -> Twist:
        """One tracker command; default: speed 2 m/s, a yaw rate that changes.

        linear.y is the command's index (a field the filter never touches), so each out
        names its command.
        """
        k = len(self.sent)
        t = Twist()
        t.linear.x = vx
        t.linear.y = float(k) if vy is None else vy
        t.angular.z = 0.01 * math.sin(k * 0.3) + 1e-3 * k if wz is None else wz
        self.sent.append(t)
        self.pub_cmd.publish(t)
        return t

    def send_sensors(self, speed: float = SPEED, wrench=WRENCH) -> int:
        """Odometry and a hitch wrench stamped with the node's clock now; the stamp [ns]."""
        now = self.node.get_clock().now().nanoseconds
        o = Odometry()
        o.header.stamp = to_time(now)
        o.header.frame_id, o.child_frame_id = 'odom', 'base_link'
        o.pose.pose.orientation.w = 1.0
        o.twist.twist.linear.x = speed
        self.pub_odom.publish(o)
        w = WrenchStamped()
        w.header.stamp = to_time(now)
        w.header.frame_id = 'hitch'
        w.wrench.force.x, w.wrench.force.y, w.wrench.torque.z = wrench
        self.pub_wrench.publish(w)
        return now

    def close(self) -> None:
        """Destroy both nodes and shut the context down."""
        self.executor.shutdown()
        self.probe.destroy_node()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)
