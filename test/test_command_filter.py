"""The command filter over real DDS: a tracker's cmd_vel_in -> cmd_vel_out with the feed-forward.

A stand-in path tracker publishes geometry_msgs/Twist at 20 Hz into ``cmd_vel_in`` of a slip
node renamed ``tractor_slip`` (``command_filter.type: twist``) that gets valid wrench and
odometry: every command comes out on ``cmd_vel_out`` with the tracker's linear.x and
angular.z = the tracker's + V x curvature_correction. With the wrench stopped the commands pass
through unchanged, bit for bit, and the ``tractor_slip: command filter`` status says so. The
statuses and ``~/correction_status`` are named after the node. Plus the filter's arithmetic
without ROS.
"""
import math
import os
import time
from pathlib import Path

import pytest

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

import rclpy  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
from geometry_msgs.msg import Twist, WrenchStamped  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import QoSProfile, qos_profile_sensor_data  # noqa: E402
from std_msgs.msg import Float64  # noqa: E402

from ros_domain import allocate  # noqa: E402
from plow_slip_ros.formats.params_file import read_parameter_file  # noqa: E402
from plow_slip_ros.pipeline.command_filter import filter_command  # noqa: E402
from plow_slip_ros.ros.convert import to_time  # noqa: E402
from plow_slip_ros.ros.node import SlipNode  # noqa: E402

CONFIG = Path(__file__).resolve().parent.parent / 'config'
DOMAIN = allocate('test_command_filter')
NAME = 'tractor_slip'
SPEED = 2.0                              # [m/s] odometry
TRACKER_RATE = 20.0                      # [Hz]


class Rig:
    """The node, a probe (sensors + tracker) on one executor, a private context and domain."""

    def __init__(self):
        self.context = Context()
        rclpy.init(context=self.context, domain_id=DOMAIN)
        flat = read_parameter_file(CONFIG / 'wheeled.yaml')
        flat.update({'command_filter.type': 'twist', 'diagnostics.period': 0.2,
                     'timeout.wrench': 0.3, 'timeout.odom': 1.0, 'cycle.rate': 50.0,
                     'limits.curvature_rate': 0.0, 'limits.steering_angle_rate': 0.0,
                     'adaptation.enabled': False})
        self.node = SlipNode(context=self.context,
                             parameter_overrides=[Parameter(k, value=v)
                                                  for k, v in flat.items()],
                             cli_args=['--ros-args', '-r', f'__node:={NAME}'])
        self.probe = rclpy.create_node('tracker', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.executor.add_node(self.probe)
        self.sent: list[Twist] = []
        self.out: list[Twist] = []
        self.curvatures: list[float] = []
        self.diagnostics: list[DiagnosticArray] = []
        self.status: list[DiagnosticArray] = []
        reliable = QoSProfile(depth=50)
        self.probe.create_subscription(Twist, '/cmd_vel_out', self.out.append, reliable)
        self.probe.create_subscription(Float64, f'/{NAME}/curvature_correction',
                                       lambda m: self.curvatures.append(m.data), reliable)
        self.probe.create_subscription(DiagnosticArray, '/diagnostics',
                                       self.diagnostics.append, reliable)
        self.probe.create_subscription(DiagnosticArray, f'/{NAME}/correction_status',
                                       self.status.append, reliable)
        self.pub_cmd = self.probe.create_publisher(Twist, '/cmd_vel_in', reliable)
        self.pub_wrench = self.probe.create_publisher(WrenchStamped, '/hitch/wrench',
                                                      qos_profile_sensor_data)
        self.pub_odom = self.probe.create_publisher(Odometry, '/odom', qos_profile_sensor_data)
        self.tracker = None
        self.last_sensors = 0.0
        self.spin_until(lambda: self.pub_cmd.get_subscription_count() > 0 and
                        self.pub_wrench.get_subscription_count() > 0 and
                        self.pub_odom.get_subscription_count() > 0 and
                        self.node.count_subscribers('/cmd_vel_out') > 0 and
                        self.node.count_subscribers(f'/{NAME}/curvature_correction') > 0)

    def start_tracker(self):
        """A stand-in tracker: Twist at 20 Hz, speed 2 m/s, a yaw rate that changes."""
        def tick():
            t = Twist()
            t.linear.x = SPEED
            t.angular.z = 0.01 * math.sin(len(self.sent) * 0.3) + 0.001 * len(self.sent)
            self.sent.append(t)
            self.pub_cmd.publish(t)
        self.tracker = self.probe.create_timer(1.0 / TRACKER_RATE, tick)

    def spin_until(self, predicate, timeout=15.0, sensors=False):
        end = time.monotonic() + timeout
        while not predicate():
            assert time.monotonic() < end, 'timed out waiting'
            if sensors and time.monotonic() - self.last_sensors >= 0.02:   # ~50 Hz
                self.last_sensors = time.monotonic()
                self.send_sensors()
            self.executor.spin_once(timeout_sec=0.01)

    def send_sensors(self):
        """Odometry and a hitch wrench stamped now (a draft right of C: a correction)."""
        now = self.node.get_clock().now().nanoseconds
        o = Odometry()
        o.header.stamp = to_time(now)
        o.header.frame_id, o.child_frame_id = 'odom', 'base_link'
        o.pose.pose.orientation.w = 1.0
        o.twist.twist.linear.x = SPEED
        self.pub_odom.publish(o)
        odom = self.node.processor.inputs['odom']
        end = time.monotonic() + 5.0
        while odom.stamp_ns != now and time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.005)
        w = WrenchStamped()
        w.header.stamp = to_time(now)
        w.header.frame_id = 'hitch'
        w.wrench.force.x, w.wrench.force.y, w.wrench.torque.z = -12000.0, 300.0, 500.0
        self.pub_wrench.publish(w)

    def filter_status(self, msg):
        return next((s for s in msg.status if s.name == f'{NAME}: command filter'), None)

    def close(self):
        self.executor.shutdown()
        self.probe.destroy_node()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


@pytest.fixture(scope='module')
def rig():
    r = Rig()
    yield r
    r.close()


def test_the_filter_adds_the_feedforward_and_passes_through_on_a_fault(rig):
    r = rig
    # no command yet: STALE; every status named after the node
    r.spin_until(lambda: r.diagnostics and r.filter_status(r.diagnostics[-1]) is not None)
    first = r.diagnostics[-1]
    assert r.filter_status(first).level == DiagnosticStatus.STALE
    assert r.filter_status(first).message == 'no command'
    assert {s.name for s in first.status} >= {f'{NAME}: inputs', f'{NAME}: correction'}
    assert not any(s.name.startswith('plow_slip:') for s in first.status)

    # valid wrench and odometry, then the tracker at 20 Hz
    r.spin_until(lambda: r.node.last_output is not None and r.node.last_output.valid,
                 sensors=True)
    r.start_tracker()
    r.spin_until(lambda: len(r.out) >= 30, sensors=True)
    assert r.status and r.status[-1].status[0].name == NAME
    n = len(r.out)
    assert n <= len(r.sent)                 # one out per command, in order
    for sent, out in zip(r.sent[:n], r.out):
        assert out.linear.x == sent.linear.x == SPEED    # the speed untouched
        assert (out.linear.y, out.linear.z, out.angular.x, out.angular.y) == \
            (sent.linear.y, sent.linear.z, sent.angular.x, sent.angular.y)
        added = out.angular.z - sent.angular.z
        assert added != 0.0
        # V x curvature_correction of a published cycle
        assert min(abs(added - SPEED * c) for c in r.curvatures) < 1e-12
    r.spin_until(lambda: r.filter_status(r.diagnostics[-1]).level == DiagnosticStatus.OK,
                 sensors=True)
    assert r.filter_status(r.diagnostics[-1]).message == 'filtering'
    # cmd_vel_out at the tracker's rate: one out per command (no wall-clock check)
    r.spin_until(lambda: len(r.out) == len(r.sent), sensors=True)

    # the wrench stops: the watchdog faults the correction, it holds and fades (fail soft),
    # then commands pass through exactly
    r.spin_until(lambda: r.node.last_output.failsoft == 'zero')
    start = len(r.out)
    r.spin_until(lambda: len(r.out) >= start + 10)
    n = len(r.out)
    for sent, out in zip(r.sent[start:n], r.out[start:n]):
        assert (out.linear.x, out.linear.y, out.linear.z, out.angular.x, out.angular.y,
                out.angular.z) == (sent.linear.x, sent.linear.y, sent.linear.z,
                                   sent.angular.x, sent.angular.y, sent.angular.z)
    count = len(r.diagnostics)
    r.spin_until(lambda: len(r.diagnostics) > count)
    st = r.filter_status(r.diagnostics[-1])
    assert st.level == DiagnosticStatus.WARN and st.message.startswith('passing through: ')
    assert 'wrench' in st.message
    cs = r.status[-1].status[0]
    assert cs.level == DiagnosticStatus.ERROR and 'wrench' in cs.message


def test_filter_arithmetic_without_ros():
    from plow_slip_ros.pipeline.records import CycleOutput
    out = CycleOutput(stamp_ns=0, valid=True, fault='', speed=2.0, yaw_rate_correction=0.02,
                      lateral_velocity_correction=0.0, curvature_correction=0.01,
                      steering_angle_correction=0.03, track_speed_ratio_correction=0.0,
                      heading_offset=0.0, feedforward='exact', clamped=False,
                      rate_limited=False, solver_status='ok', slip=None, path=None,
                      markers=None, roll=0.0, measured_steering_angle=None, diagnostics=())
    f = filter_command((1.5, 0.0, 0.0), (0.0, 0.0, 0.1), out, 0, 100_000_000, 0.5)
    assert f.filtering and f.linear == (1.5, 0.0, 0.0) and f.angular[2] == 0.1 + 0.02
    stale = filter_command((1.5, 0.0, 0.0), (0.0, 0.0, 0.1), out, 0, 600_000_000, 0.5)
    assert not stale.filtering and stale.angular == (0.0, 0.0, 0.1) and 'old' in stale.reason
    from dataclasses import replace
    bad = filter_command((1.5, 0.0, 0.0), (0.0, 0.0, 0.1),
                         replace(out, valid=False, fault='wrench stale'), 0, 0, 0.5)
    assert not bad.filtering and bad.angular == (0.0, 0.0, 0.1) and 'wrench' in bad.reason
    assert not filter_command((1.0, 0, 0), (0, 0, 0), None, None, 0, 0.5).filtering
