"""The live node without a control input, over real DDS on simulated time.

Contract: with adaptation on and nothing telling the node the applied control (no steering
joint on joint_states, no forwarded command), the adaptation is suspended: the published
steering angle correction is the unadapted feed-forward (the same inputs through the node
with ``adaptation.enabled: False``) and /diagnostics says WARN 'suspended: no control input'.
The odometry turns (yaw rate 0.05 rad/s at 2 m/s) unlike the model, so an adapting estimator
moves the correction: the run with the steering joint measured shows it does.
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
from rclpy.qos import QoSProfile, qos_profile_sensor_data  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64  # noqa: E402

from plow_slip_ros.formats.params_file import read_parameter_file  # noqa: E402
from plow_slip_ros.pipeline.outputs import DIAGNOSTICS_TOPIC, OUTPUTS  # noqa: E402
from plow_slip_ros.ros.convert import to_time  # noqa: E402
from plow_slip_ros.ros.node import SlipNode  # noqa: E402
from ros_domain import allocate  # noqa: E402

CONFIG = Path(__file__).resolve().parent.parent / 'config'
DOMAIN = allocate('test_node_no_control')
T0 = 1000 * 10**9          # [ns] simulated start time
DT = 20_000_000            # [ns] 50 Hz inputs
STEPS = 25
DRAFT = 12000.0            # [N]
LATERAL = 1500.0           # [N] hitch side force
SPEED = 2.0                # [m/s] above adaptation.min_speed
YAW_RATE = 0.05            # [rad/s] not the model's: an adapting estimator would learn a bias
DIAG_PERIOD = 0.05         # [s]
TIMEOUT = 30.0             # [s] wall clock, generous under load
JOINT = 'front_steering_joint'
CORRECTION = OUTPUTS['steering_angle_correction'].topic
ADAPTATION = 'plow_slip: adaptation'


class Harness:
    """SlipNode on sim time and a probe (clock, inputs, outputs) in a private context."""

    def __init__(self, adaptation):
        flat = read_parameter_file(CONFIG / 'wheeled.yaml')
        flat.update({'use_sim_time': True, 'adaptation.enabled': adaptation,
                     'steering_joint': JOINT, 'diagnostics.period': DIAG_PERIOD,
                     # one cycle per wrench, no rate limit: every cycle shows its own value
                     'cycle.rate': 1000.0, 'limits.curvature_rate': 0.0,
                     'limits.steering_angle_rate': 0.0, 'visualization.rate': 0.0})
        self.context = Context()
        rclpy.init(context=self.context, domain_id=DOMAIN)
        self.node = SlipNode(context=self.context,
                             parameter_overrides=[Parameter(k, value=v)
                                                  for k, v in flat.items()])
        self.probe = rclpy.create_node('probe', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.executor.add_node(self.probe)
        self.corrections, self.diagnostics = [], []
        self.probe.create_subscription(Float64, CORRECTION,
                                       lambda m: self.corrections.append(m.data), 50)
        self.probe.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC,
                                       self.diagnostics.append, 50)
        sensor = qos_profile_sensor_data
        self.pub_clock = self.probe.create_publisher(Clock, '/clock', QoSProfile(depth=1))
        self.pub_wrench = self.probe.create_publisher(WrenchStamped, '/hitch/wrench', sensor)
        self.pub_odom = self.probe.create_publisher(Odometry, '/odom', sensor)
        self.pub_joints = self.probe.create_publisher(JointState, '/joint_states', sensor)
        pubs = (self.pub_clock, self.pub_wrench, self.pub_odom, self.pub_joints)
        self.spin_until(lambda: all(p.get_subscription_count() > 0 for p in pubs)
                        and self.node.count_subscribers(CORRECTION) > 0
                        and self.node.count_subscribers(DIAGNOSTICS_TOPIC) > 0)

    def spin_until(self, predicate, timeout=TIMEOUT):
        """Spin the executor until ``predicate()`` holds; fail after ``timeout`` seconds."""
        end = time.monotonic() + timeout
        while not predicate():
            assert time.monotonic() < end, 'timed out waiting'
            self.executor.spin_once(timeout_sec=0.01)

    def tick(self, ns):
        """Publish /clock at ``ns`` and wait until the node's clock reads it."""
        self.pub_clock.publish(Clock(clock=to_time(ns)))
        self.spin_until(lambda: self.node.get_clock().now().nanoseconds == ns)

    def step(self, stamp, joints):
        """One set of inputs stamped ``stamp``; returns the correction the probe received."""
        inputs = self.node.processor.inputs
        self.tick(stamp)
        o = Odometry()
        o.header.stamp = to_time(stamp)
        o.header.frame_id, o.child_frame_id = 'odom', 'base_link'
        o.pose.pose.orientation.w = 1.0
        o.twist.twist.linear.x, o.twist.twist.angular.z = SPEED, YAW_RATE
        self.pub_odom.publish(o)
        # DDS does not order deliveries across topics: the wrench (the cycle) goes last
        self.spin_until(lambda: inputs['odom'].stamp_ns == stamp)
        if joints:
            j = JointState(name=[JOINT], position=[0.0])
            j.header.stamp = to_time(stamp)
            self.pub_joints.publish(j)
            self.spin_until(lambda: inputs['joint_states'].stamp_ns == stamp)
        w = WrenchStamped()
        w.header.stamp = to_time(stamp)
        w.header.frame_id = 'hitch'
        w.wrench.force.x, w.wrench.force.y = -DRAFT, LATERAL
        n = len(self.corrections)
        self.pub_wrench.publish(w)
        # the cycle runs in the wrench callback (the watchdog may have run one before)
        self.spin_until(lambda: inputs['wrench'].stamp_ns == stamp)
        out = self.node.last_output
        assert out.stamp_ns == stamp and out.valid and not out.clamped, out.fault
        self.spin_until(lambda: len(self.corrections) > n
                        and self.corrections[-1] == out.steering_angle_correction)
        return self.corrections[-1]

    def run(self, joints=False):
        """STEPS steps; the published corrections and the adaptation status after the last."""
        values = [self.step(T0 + i * DT, joints) for i in range(STEPS)]
        last = T0 + (STEPS - 1) * DT
        self.tick(last + int(DIAG_PERIOD * 10**9))

        def fresh():
            return [s for arr in self.diagnostics
                    if arr.header.stamp.sec * 10**9 + arr.header.stamp.nanosec > last
                    for s in arr.status if s.name == ADAPTATION]
        self.spin_until(fresh)
        return values, fresh()[-1]

    def close(self):
        """Shut the executor, both nodes and the context down."""
        self.executor.shutdown()
        self.probe.destroy_node()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


def run(adaptation, joints=False):
    """One node from start to shutdown: its corrections and its last adaptation status."""
    h = Harness(adaptation)
    try:
        return h.run(joints)
    finally:
        h.close()


@pytest.fixture(scope='module')
def unadapted():
    """The reference: the same inputs through the node with adaptation.enabled False."""
    values, status = run(False)
    assert status.level == DiagnosticStatus.OK and status.message == 'disabled'
    assert all(math.isfinite(v) for v in values) and values[-1] != 0.0
    return values


def test_no_control_input_suspends_the_adaptation(unadapted):
    """Adaptation on, no control input: the unadapted correction and a WARN that says why."""
    values, status = run(True)
    assert not any(math.isnan(v) for v in values)
    assert values == pytest.approx(unadapted, rel=0.0, abs=1e-9)
    assert status.level == DiagnosticStatus.WARN
    assert status.message.startswith('suspended: no control input'), status.message
    assert {kv.key: kv.value for kv in status.values}['updates'] == '0'


def test_measured_steering_adapts(unadapted):
    """The counterpart: with the steering joint measured the same inputs move the correction."""
    values, status = run(True, joints=True)
    assert not any(math.isnan(v) for v in values)
    assert status.level == DiagnosticStatus.OK and status.message == 'estimating', \
        status.message
    assert int({kv.key: kv.value for kv in status.values}['updates']) > 0
    assert abs(values[-1] - unadapted[-1]) > 1e-3
