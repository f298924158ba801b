"""ROS 2 node ``plow_slip``: hitch wrench and odometry in, slip steering feed-forward out.

The node only wires parameters, subscriptions, timers and publishers around
:class:`plow_slip_ros.pipeline.processor.SlipProcessor`, which holds all per-cycle logic.

Subscriptions (relative, ``qos_profile_sensor_data``): ``hitch/wrench``
(geometry_msgs/WrenchStamped), ``odom`` (nav_msgs/Odometry), ``imu/data`` (sensor_msgs/Imu),
``joint_states`` (sensor_msgs/JointState). Publications (reliable, depth 10):
``~/steering_correction`` (TwistStamped), ``~/curvature_correction`` and
``~/steering_angle_correction`` (Float64), ``~/predicted_path`` (nav_msgs/Path),
``~/slip_state`` (Float64MultiArray), ``~/markers`` (MarkerArray), ``/diagnostics``.

Run: ``slip_node --ros-args --params-file config/wheeled.yaml``.
"""
from __future__ import annotations

import sys

import rclpy
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import SetParametersResult
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from sensor_msgs.msg import Imu, JointState

from plow_slip_ros.ros import convert as conv
from plow_slip_ros.ros import parameters as ros_params
from plow_slip_ros.ros.player import import_message_type
from plow_slip_ros.errors import ParameterError
from plow_slip_ros.formats.codec import FastCodec
from plow_slip_ros.pipeline.outputs import (
    DIAGNOSTICS_TOPIC, DIAGNOSTICS_TYPE, NODE_NAME, OUTPUTS, output_names)
from plow_slip_ros.pipeline.processor import SlipProcessor
from plow_slip_ros.pipeline.records import CycleOutput

LOG_THROTTLE = 5.0  # [s] between repeated fault log lines


class SlipNode(Node):
    """The slip feed-forward node (see the module docstring)."""

    def __init__(self, **kwargs) -> None:
        """Declare the parameters, build the processor and wire the topics."""
        super().__init__(NODE_NAME, **kwargs)
        ros_params.declare(self)
        params, settings = ros_params.read(self)
        self.processor = SlipProcessor(params, settings)
        self._pending: tuple | None = None
        self.add_on_set_parameters_callback(self._on_set)
        self.add_post_set_parameters_callback(self._post_set)
        out = QoSProfile(depth=10)
        self.codec = FastCodec()     # publishes the very bytes the bag replay writes
        self.outputs = {name: self.create_publisher(import_message_type(row.msgtype),
                                                    f'~/{name}', out)
                        for name, row in OUTPUTS.items()}
        self.pub_diag = self.create_publisher(import_message_type(DIAGNOSTICS_TYPE),
                                              DIAGNOSTICS_TOPIC, out)
        sensor = qos_profile_sensor_data
        self.create_subscription(WrenchStamped, 'hitch/wrench', self._on_wrench, sensor)
        self.create_subscription(Odometry, 'odom', self._on_odom, sensor)
        self.create_subscription(Imu, 'imu/data', self._on_imu, sensor)
        self.create_subscription(JointState, 'joint_states', self._on_joints, sensor)
        self._cycle_timer = None
        self._diag_timer = None
        self._last_fault = ''
        self.last_output: CycleOutput | None = None
        self._make_timers()
        self.get_logger().info(
            f'{params.tractor.kind} tractor, cycle on {settings.cycle_source}, '
            f'feed-forward {settings.feedforward}')

    # -- time and timers ----------------------------------------------------------------
    def _now(self) -> int:
        return self.get_clock().now().nanoseconds

    def _make_timers(self) -> None:
        s = self.processor.settings
        for timer in (self._cycle_timer, self._diag_timer):
            if timer is not None:
                self.destroy_timer(timer)
        self._cycle_timer = self.create_timer(1.0 / s.cycle_rate, self._on_timer)
        self._diag_timer = self.create_timer(s.diagnostics_period, self._on_diagnostics)

    def _on_timer(self) -> None:
        now = self._now()
        p = self.processor
        if p.scheduler.on_timer(now):
            self._publish(p.cycle(now))

    def _on_diagnostics(self) -> None:
        now = self._now()
        self.pub_diag.publish(self.codec.diagnostic_array(now, self.processor.diagnostics(now)))

    # -- inputs -------------------------------------------------------------------------
    def _on_wrench(self, msg: WrenchStamped) -> None:
        now = self._now()
        args = conv.wrench_args(msg)
        p = self.processor
        p.on_wrench(*args, received_ns=now)
        if p.scheduler.after_wrench(args[0]):
            self._publish(p.cycle(now))

    def _on_odom(self, msg: Odometry) -> None:
        self.processor.on_odom(*conv.odom_args(msg), received_ns=self._now())

    def _on_imu(self, msg: Imu) -> None:
        self.processor.on_imu(*conv.imu_args(msg), received_ns=self._now())

    def _on_joints(self, msg: JointState) -> None:
        self.processor.on_joint_state(*conv.joint_args(msg), received_ns=self._now())

    # -- outputs ------------------------------------------------------------------------
    def _publish(self, out: CycleOutput) -> None:
        s = self.processor.settings
        self.last_output = out
        for name in output_names(out):
            self.outputs[name].publish(OUTPUTS[name].encode(self.codec, out, s))
        if out.fault and out.fault != self._last_fault:
            self.get_logger().warning(f'zero correction: {out.fault}',
                                      throttle_duration_sec=LOG_THROTTLE)
        elif not out.fault and self._last_fault:
            self.get_logger().info('valid input again: correction active')
        self._last_fault = out.fault

    # -- parameters ---------------------------------------------------------------------
    def _on_set(self, parameters) -> SetParametersResult:
        p = self.processor
        try:
            self._pending = ros_params.validate(parameters, p.params, p.settings)
        except ParameterError as err:
            self._pending = None
            return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=True)

    def _post_set(self, parameters) -> None:
        if self._pending is None:
            return
        params, settings = self._pending
        self._pending = None
        old = self.processor.settings
        self.processor.set_params(params=params, settings=settings)
        if (old.cycle_rate, old.diagnostics_period) != (settings.cycle_rate,
                                                        settings.diagnostics_period):
            self._make_timers()
        self.get_logger().info('parameters set: ' + ', '.join(
            f'{q.name}={q.value}' for q in parameters))


def main(args: list[str] | None = None) -> int:
    """Entry point of ``slip_node`` (and ``plow-slip node``); returns the exit code."""
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = SlipNode()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ParameterError, ParameterException) as err:
        print(f'slip_node: {err}', file=sys.stderr)
        code = 2
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
