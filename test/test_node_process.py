"""``slip_node`` as its own process, fed over DDS on loopback; clean exit on SIGINT."""
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

import rclpy  # noqa: E402
from geometry_msgs.msg import TwistStamped, WrenchStamped  # noqa: E402
from nav_msgs.msg import Odometry, Path as PathMsg  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import qos_profile_sensor_data  # noqa: E402
from std_msgs.msg import Float64  # noqa: E402

from install_space import executable  # noqa: E402
from plow_slip_ros.ros.convert import to_time  # noqa: E402
from ros_domain import allocate  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
DOMAIN = allocate('test_node_process')
SLIP_NODE = executable('slip_node')


@pytest.fixture
def node_process():
    env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    # adaptation off: the test's odometry has no yaw rate, which adaptation would learn
    proc = subprocess.Popen([str(SLIP_NODE), '--ros-args', '--params-file',
                             str(ROOT / 'config' / 'wheeled.yaml'),
                             '-p', 'adaptation.enabled:=false'], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    yield proc
    if proc.poll() is None:
        proc.kill()
        proc.wait()


def test_process_outputs_and_sigint(node_process):
    context = Context()
    rclpy.init(context=context, domain_id=DOMAIN)
    probe = rclpy.create_node('probe', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(probe)
    got = {'twist': [], 'curvature': [], 'path': []}
    probe.create_subscription(TwistStamped, '/plow_slip/steering_correction',
                              got['twist'].append, 10)
    probe.create_subscription(Float64, '/plow_slip/curvature_correction',
                              got['curvature'].append, 10)
    probe.create_subscription(PathMsg, '/plow_slip/predicted_path', got['path'].append, 10)
    pub_w = probe.create_publisher(WrenchStamped, '/hitch/wrench', qos_profile_sensor_data)
    pub_o = probe.create_publisher(Odometry, '/odom', qos_profile_sensor_data)

    def spin_until(predicate, timeout=20.0):
        end = time.monotonic() + timeout
        while not predicate():
            assert node_process.poll() is None, node_process.stdout.read()
            assert time.monotonic() < end, 'timed out waiting'
            executor.spin_once(timeout_sec=0.01)

    try:
        spin_until(lambda: pub_w.get_subscription_count() > 0
                   and pub_o.get_subscription_count() > 0
                   and probe.count_publishers('/plow_slip/steering_correction') > 0
                   and probe.count_publishers('/plow_slip/predicted_path') > 0)
        stamps = set()
        for i in range(200):
            stamp = probe.get_clock().now().nanoseconds
            o = Odometry()
            o.header.stamp = to_time(stamp)
            o.header.frame_id, o.child_frame_id = 'odom', 'base_link'
            o.pose.pose.orientation.w = 1.0
            o.twist.twist.linear.x = 2.0
            pub_o.publish(o)
            w = WrenchStamped()
            w.header.stamp = to_time(stamp)
            w.header.frame_id = 'hitch'
            w.wrench.force.x = -12000.0
            pub_w.publish(w)
            stamps.add(stamp)
            executor.spin_once(timeout_sec=0.01)
            if got['path'] and len(got['twist']) > 20:
                break
        spin_until(lambda: got['path'] and any(
            t.header.stamp.sec * 10**9 + t.header.stamp.nanosec in stamps
            for t in got['twist']))
        valid = [t for t in got['twist']
                 if t.header.stamp.sec * 10**9 + t.header.stamp.nanosec in stamps]
        # the wheeled preset turns right under a central draft (softer furrow side)
        assert valid[-1].header.frame_id == 'base_link'
        assert valid[-1].twist.angular.z > 0.0 and valid[-1].twist.linear.x == 0.0
        assert max(c.data for c in got['curvature']) > 0.0
        assert got['path'][-1].header.frame_id == 'odom' and got['path'][-1].poses
    finally:
        executor.shutdown()
        probe.destroy_node()
        rclpy.shutdown(context=context)
    node_process.send_signal(signal.SIGINT)
    assert node_process.wait(timeout=15) == 0
