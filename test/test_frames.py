"""base_link is not C, over real DDS: a node told ``tractor.cog`` corrects like one at C.

Two slip nodes run side by side (namespaces /at_c and /rear): one whose base_link is at the
centre of mass C, one whose base_link is at the rear axle 0.9 m behind C (``tractor.cog.x =
0.9``), its odometry pose, odometry twist (vy with omega x r) and wrench sensor mounting all
given in that frame. The same motion and load give the same corrections (1e-6 relative), read
from the stamped ``~/correction_status`` of each node.
"""
import math
import os
import time
from pathlib import Path

import pytest

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

import rclpy  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
from geometry_msgs.msg import WrenchStamped  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import QoSProfile  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from ros_domain import allocate  # noqa: E402
from plow_slip_ros.formats.params_file import read_parameter_file  # noqa: E402
from plow_slip_ros.ros.convert import to_time  # noqa: E402
from plow_slip_ros.ros.node import SlipNode  # noqa: E402

CONFIG = Path(__file__).resolve().parent.parent / 'config'
DOMAIN = allocate('test_frames')
COG_X = 0.9                             # [m] C ahead of the rear axle (wheeled preset)
SENSOR_X = -1.35                        # [m] wrench sensor behind C
VX, VY, WZ = 2.0, -0.02, 0.02           # [m/s, m/s, rad/s] C's motion
STEP = 20_000_000                       # [ns] between steps, at least
DEADLINE = 60.0                         # [s] the longest wait for a condition (a loaded host)
RELIABLE = QoSProfile(depth=50)


def parameters(cog_x: float) -> list:
    flat = read_parameter_file(CONFIG / 'wheeled.yaml')
    flat.update({'tractor.cog.x': cog_x, 'wrench_sensor.x': SENSOR_X + cog_x,
                 'cycle.rate': 1000.0, 'visualization.rate': 0.0,
                 'timeout.odom': 2.0, 'timeout.joint_states': 2.0, 'timeout.wrench': 2.0,
                 'limits.curvature_rate': 0.0, 'limits.steering_angle_rate': 0.0,
                 # reliable: a wrench lost on a loaded machine would be a step never answered
                 **{f'qos.{name}.reliability': 'reliable'
                    for name in ('wrench', 'odom', 'joint_states')}})
    return [Parameter(k, value=v) for k, v in flat.items()]


class Pair:
    """The two nodes and a probe on one executor, in a private context and domain."""

    def __init__(self):
        self.context = Context()
        rclpy.init(context=self.context, domain_id=DOMAIN)
        self.nodes = {ns: SlipNode(context=self.context, parameter_overrides=parameters(cog),
                                   cli_args=['--ros-args', '-r', f'__ns:=/{ns}'])
                      for ns, cog in (('at_c', 0.0), ('rear', COG_X))}
        self.probe = rclpy.create_node('frames_probe', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        for node in (*self.nodes.values(), self.probe):
            self.executor.add_node(node)
        self.status = {ns: {} for ns in self.nodes}
        self.pubs = {}
        for ns in self.nodes:
            self.probe.create_subscription(
                DiagnosticArray, f'/{ns}/plow_slip/correction_status',
                lambda m, ns=ns: self.status[ns].__setitem__(
                    m.header.stamp.sec * 10**9 + m.header.stamp.nanosec, m.status[0]), 100)
            self.pubs[ns] = {
                'wrench': self.probe.create_publisher(WrenchStamped, f'/{ns}/hitch/wrench',
                                                      RELIABLE),
                'odom': self.probe.create_publisher(Odometry, f'/{ns}/odom', RELIABLE),
                'joints': self.probe.create_publisher(JointState, f'/{ns}/joint_states',
                                                      RELIABLE)}
        self.spin_until(lambda: all(p.get_subscription_count() > 0 for pubs in
                                    self.pubs.values() for p in pubs.values()) and
                        all(n.count_subscribers(f'/{ns}/plow_slip/correction_status') > 0
                            for ns, n in self.nodes.items()))

    def spin_until(self, predicate, timeout=DEADLINE):
        end = time.monotonic() + timeout
        while not predicate():
            assert time.monotonic() < end, f'timed out after {timeout:g} s'
            self.executor.spin_once(timeout_sec=0.01)

    def step(self, stamp_ns: int, t: float) -> None:
        """C's pose at t, each node's odometry and joint state, then the same wrench."""
        yaw = 0.2 + WZ * t
        c, s = math.cos(yaw), math.sin(yaw)
        x_c, y_c = 4.0 + VX * t * c, -2.0 + VX * t * s
        for ns, node in self.nodes.items():
            cx = node.processor.settings.tractor_cog_x
            o = Odometry()
            o.header.stamp = to_time(stamp_ns)
            o.header.frame_id, o.child_frame_id = 'odom', 'base_link'
            o.pose.pose.position.x, o.pose.pose.position.y = x_c - c * cx, y_c - s * cx
            o.pose.pose.orientation.z, o.pose.pose.orientation.w = \
                math.sin(yaw / 2), math.cos(yaw / 2)
            o.twist.twist.linear.x, o.twist.twist.linear.y = VX, VY - WZ * cx  # v_B = v_C - w x r
            o.twist.twist.angular.z = WZ
            j = JointState()
            j.header.stamp = to_time(stamp_ns)
            j.name, j.position = ['front_steering_joint'], [0.02]
            self.pubs[ns]['odom'].publish(o)
            self.pubs[ns]['joints'].publish(j)
        inputs = [n.processor.inputs for n in self.nodes.values()]
        self.spin_until(lambda: all(i['odom'].stamp_ns == stamp_ns and
                                    i['joint_states'].stamp_ns == stamp_ns for i in inputs))
        w = WrenchStamped()
        w.header.stamp = to_time(stamp_ns)
        w.header.frame_id = 'hitch'
        w.wrench.force.x, w.wrench.force.y, w.wrench.torque.z = -12000.0, 400.0, 600.0
        for ns in self.nodes:
            self.pubs[ns]['wrench'].publish(w)
        self.spin_until(lambda: all(stamp_ns in st for st in self.status.values()))

    def close(self):
        self.executor.shutdown()
        self.probe.destroy_node()
        for node in self.nodes.values():
            node.destroy_node()
        rclpy.shutdown(context=self.context)


def values(status) -> dict:
    return {kv.key: kv.value for kv in status.values}


def test_rear_axle_base_link_corrects_like_base_link_at_c():
    pair = Pair()
    try:
        clock = pair.nodes['at_c'].get_clock()
        t0 = clock.now().nanoseconds
        stamps = []
        for i in range(25):
            # stamped now (never behind the clock by more than a step's delivery, however
            # slow the host), at least STEP after the last
            pair.spin_until(lambda: clock.now().nanoseconds >= t0 + i * STEP)
            stamp = max(clock.now().nanoseconds, stamps[-1] + STEP if stamps else t0)
            stamps.append(stamp)
            pair.step(stamp, (stamp - t0) / 1e9)
        compared = 0
        for stamp in stamps:
            a, b = pair.status['at_c'][stamp], pair.status['rear'][stamp]
            assert a.level == b.level == DiagnosticStatus.OK and a.message == b.message == 'active'
            va, vb = values(a), values(b)
            for key in ('curvature_correction', 'steering_angle_correction',
                        'heading_offset'):
                assert float(vb[key]) == pytest.approx(float(va[key]), rel=1e-6, abs=1e-12)
                compared += 1
        last = values(pair.status['at_c'][stamps[-1]])
        assert abs(float(last['curvature_correction'])) > 1e-4   # a real correction
        soil = [n.processor.estimator.estimate for n in pair.nodes.values()]
        assert soil[0].updates > 5
        assert soil[1].force == pytest.approx(soil[0].force, rel=1e-6, abs=1e-6)
        assert soil[1].moment == pytest.approx(soil[0].moment, rel=1e-6, abs=1e-6)
        assert compared == 3 * len(stamps)
    finally:
        pair.close()
