"""The managed (lifecycle) slip node over real DDS: its transitions through lifecycle_msgs.

A probe node drives ``ManagedSlipNode`` (renamed ``managed_slip``, command filter ``twist``)
through configure, activate, deactivate, cleanup, activate again and shutdown by calling its
``~/change_state`` service and reading ``~/get_state``, while it publishes a valid wrench and
odometry at ~50 Hz and a stand-in tracker's Twist on ``cmd_vel_in``. While the node is not
active, every command comes back on ``cmd_vel_out`` unchanged, field for field, and nothing
else of the node is heard (no per-cycle output of the outputs table, no /diagnostics status of
the node); while active, the outputs flow and the commands carry the feed-forward. Plus the
executable's --help and its exit code on a bad parameter file.
"""
import math
import os
import subprocess
import time
from pathlib import Path

import pytest

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

import rclpy  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import Twist, WrenchStamped  # noqa: E402
from lifecycle_msgs.msg import State, Transition  # noqa: E402
from lifecycle_msgs.srv import ChangeState, GetState  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import QoSProfile, qos_profile_sensor_data  # noqa: E402

from install_space import executable  # noqa: E402
from ros_domain import allocate  # noqa: E402
from plow_slip_ros.formats.params_file import read_parameter_file  # noqa: E402
from plow_slip_ros.pipeline.outputs import OUTPUTS  # noqa: E402
from plow_slip_ros.ros.convert import to_time  # noqa: E402
from plow_slip_ros.ros.managed_node import ManagedSlipNode  # noqa: E402
from plow_slip_ros.ros.player import import_message_type  # noqa: E402

CONFIG = Path(__file__).resolve().parent.parent / 'config'
DOMAIN = allocate('test_managed_node')
NAME = 'managed_slip'
SPEED = 2.0          # [m/s]
WINDOW = 1.5         # [s] of traffic per observed state


class Rig:
    """The managed node and a probe (sensors, tracker, lifecycle client) on one executor."""

    def __init__(self):
        self.context = Context()
        rclpy.init(context=self.context, domain_id=DOMAIN)
        flat = read_parameter_file(CONFIG / 'wheeled.yaml')
        flat.update({'command_filter.type': 'twist', 'diagnostics.period': 0.2,
                     'timeout.wrench': 0.3, 'timeout.odom': 1.0, 'cycle.rate': 50.0,
                     'limits.curvature_rate': 0.0, 'limits.steering_angle_rate': 0.0,
                     'visualization.rate': 10.0, 'adaptation.enabled': False})
        self.node = ManagedSlipNode(context=self.context,
                                    parameter_overrides=[Parameter(k, value=v)
                                                         for k, v in flat.items()],
                                    cli_args=['--ros-args', '-r', f'__node:={NAME}'])
        self.probe = rclpy.create_node('lifecycle_probe', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.executor.add_node(self.probe)
        reliable = QoSProfile(depth=100)
        self.heard: dict[str, list] = {}
        for name, row in OUTPUTS.items():
            self.heard[name] = []
            self.probe.create_subscription(import_message_type(row.msgtype), f'/{NAME}/{name}',
                                           self.heard[name].append, reliable)
        self.diagnostics: list[DiagnosticArray] = []
        self.probe.create_subscription(DiagnosticArray, '/diagnostics', self.diagnostics.append,
                                       reliable)
        self.out: list[Twist] = []
        self.probe.create_subscription(Twist, '/cmd_vel_out', self.out.append, reliable)
        self.pub_cmd = self.probe.create_publisher(Twist, '/cmd_vel_in', reliable)
        self.pub_wrench = self.probe.create_publisher(WrenchStamped, '/hitch/wrench',
                                                      qos_profile_sensor_data)
        self.pub_odom = self.probe.create_publisher(Odometry, '/odom', qos_profile_sensor_data)
        self.change = self.probe.create_client(ChangeState, f'/{NAME}/change_state')
        self.get = self.probe.create_client(GetState, f'/{NAME}/get_state')
        self.sent: list[Twist] = []
        self.spin_until(lambda: self.change.service_is_ready() and self.get.service_is_ready()
                        and self.pub_cmd.get_subscription_count() > 0
                        and self.pub_wrench.get_subscription_count() > 0
                        and self.node.count_subscribers('/cmd_vel_out') > 0
                        and self.node.count_subscribers(f'/{NAME}/curvature_correction') > 0)

    def spin_until(self, predicate, timeout=15.0):
        end = time.monotonic() + timeout
        while not predicate():
            assert time.monotonic() < end, 'timed out waiting'
            self.executor.spin_once(timeout_sec=0.01)

    def call(self, client, request):
        future = client.call_async(request)
        self.spin_until(future.done)
        return future.result()

    def transition(self, transition_id):
        """Request a transition; True when the node accepted it."""
        return self.call(self.change, ChangeState.Request(
            transition=Transition(id=transition_id))).success

    def state(self):
        return self.call(self.get, GetState.Request()).current_state.label

    def clear(self):
        for heard in self.heard.values():
            heard.clear()
        self.diagnostics.clear()
        self.out.clear()
        self.sent.clear()

    def traffic(self, seconds=WINDOW):
        """Sensors at ~50 Hz and a tracker command at ~20 Hz for ``seconds``; then drain."""
        self.spin_until(lambda: True)
        end = time.monotonic() + seconds
        last_sensors = last_command = 0.0
        while time.monotonic() < end:
            now = time.monotonic()
            if now - last_sensors >= 0.02:
                last_sensors = now
                self.send_sensors()
            if now - last_command >= 0.05:
                last_command = now
                t = Twist()
                t.linear.x = SPEED
                t.angular.z = 0.01 * math.sin(len(self.sent) * 0.3) + 1e-3 * len(self.sent)
                t.linear.y = 1e-4 * len(self.sent)    # a field the filter never touches
                self.sent.append(t)
                self.pub_cmd.publish(t)
            self.executor.spin_once(timeout_sec=0.005)
        self.spin_until(lambda: len(self.out) >= len(self.sent), timeout=5.0)
        drain = time.monotonic() + 0.3
        while time.monotonic() < drain:
            self.executor.spin_once(timeout_sec=0.01)

    def send_sensors(self):
        now = self.node.get_clock().now().nanoseconds
        o = Odometry()
        o.header.stamp = to_time(now)
        o.header.frame_id, o.child_frame_id = 'odom', 'base_link'
        o.pose.pose.orientation.w = 1.0
        o.twist.twist.linear.x = SPEED
        self.pub_odom.publish(o)
        w = WrenchStamped()
        w.header.stamp = to_time(now)
        w.header.frame_id = 'hitch'
        w.wrench.force.x, w.wrench.force.y, w.wrench.torque.z = -12000.0, 300.0, 500.0
        self.pub_wrench.publish(w)

    def node_statuses(self):
        return [s for msg in self.diagnostics for s in msg.status
                if s.name.startswith(f'{NAME}:')]

    def outputs_heard(self):
        return {name for name, heard in self.heard.items() if heard}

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


def as_tuple(t):
    return (t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y, t.angular.z)


def assert_passive(rig):
    """Nothing but the commands, unchanged and in order."""
    rig.clear()
    rig.traffic()
    assert len(rig.sent) >= 10
    assert [as_tuple(t) for t in rig.out] == [as_tuple(t) for t in rig.sent]
    assert rig.outputs_heard() == set()
    assert rig.node_statuses() == []


def assert_working(rig):
    """The outputs flow, diagnostics too, and the commands carry the feed-forward."""
    rig.clear()
    rig.traffic()
    assert {'steering_correction', 'curvature_correction', 'slip_state',
            'correction_status'} <= rig.outputs_heard()
    assert rig.node_statuses()
    assert len(rig.out) == len(rig.sent)
    changed = [o for o, s in zip(rig.out, rig.sent) if o.angular.z != s.angular.z]
    assert changed, 'no command carried the feed-forward'
    assert all(o.linear.x == s.linear.x and o.linear.y == s.linear.y
               for o, s in zip(rig.out, rig.sent))


def test_unconfigured_it_only_forwards_commands(rig):
    assert rig.state() == 'unconfigured'
    assert not rig.node.active
    assert_passive(rig)


def test_activate_before_configure_is_refused(rig):
    assert not rig.transition(Transition.TRANSITION_ACTIVATE)
    assert rig.state() == 'unconfigured'


def test_configured_it_is_inactive_and_still_only_forwards(rig):
    before = rig.node.processor
    assert rig.transition(Transition.TRANSITION_CONFIGURE)
    assert rig.state() == 'inactive'
    assert rig.node.processor is not before          # built afresh from the parameters
    assert_passive(rig)


def test_active_it_works_as_slip_node(rig):
    assert rig.transition(Transition.TRANSITION_ACTIVATE)
    assert rig.state() == 'active'
    assert_working(rig)


def test_deactivated_it_forwards_again_and_forgets_the_last_cycle(rig):
    assert rig.transition(Transition.TRANSITION_DEACTIVATE)
    assert rig.state() == 'inactive'
    assert rig.node.last_output is None
    assert_passive(rig)


def test_cleanup_then_configure_and_activate_again(rig):
    before = rig.node.processor
    assert rig.transition(Transition.TRANSITION_CLEANUP)
    assert rig.state() == 'unconfigured'
    assert rig.node.processor is not before and rig.node.last_output is None
    assert_passive(rig)
    assert rig.transition(Transition.TRANSITION_CONFIGURE)
    assert rig.transition(Transition.TRANSITION_ACTIVATE)
    assert_working(rig)


def test_shutdown_finalizes_and_forwards(rig):
    assert rig.transition(Transition.TRANSITION_ACTIVE_SHUTDOWN)
    assert rig.state() == 'finalized'
    assert rig.call(rig.get, GetState.Request()).current_state.id == State.PRIMARY_STATE_FINALIZED
    assert_passive(rig)


def test_the_executable_helps_and_refuses_a_bad_file(tmp_path):
    exe = executable('slip_node_managed')
    if not exe.is_file():
        pytest.skip('slip_node_managed is not installed (pip install -e . again)')
    done = subprocess.run([str(exe), '--help'], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0 and 'change_state' in done.stdout
    bad = tmp_path / 'bad.yaml'
    bad.write_text('plow_slip:\n  ros__parameters:\n    tractor: [1, 2\n')
    done = subprocess.run([str(exe), '--ros-args', '--params-file', str(bad)],
                          capture_output=True, text=True, timeout=60,
                          env=dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN)))
    assert done.returncode == 2
    assert len(done.stderr.strip().splitlines()) == 1 and 'bad.yaml' in done.stderr
    assert 'Traceback' not in done.stderr
