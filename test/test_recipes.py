"""The consumer recipes of README.md ("Consumer recipes") over real DDS, with stand-ins.

Each recipe runs the node with the parameters and remaps the README gives, and stand-ins of
the consumer's nodes on the topics, types and QoS they have in ROS 2 Jazzy:

- Nav2 (nav2_bringup navigation_launch.py, jazzy): controller_server publishes ``cmd_vel``
  remapped to ``cmd_vel_nav`` (nav2_util::TwistPublisher, depth 1; Twist, or TwistStamped
  with ``enable_stamped_cmd_vel``); velocity_smoother subscribes ``cmd_vel`` (remapped by the
  recipe to ``cmd_vel_ff``, the node's output) and publishes ``cmd_vel_smoothed`` for the
  collision monitor.
- ros2_control's ackermann_steering_controller: ``~/reference`` geometry_msgs/TwistStamped,
  best effort, keep last 1, refused when its stamp is older than ``reference_timeout`` (1 s);
  the joint_state_broadcaster publishes every joint on ``/joint_states``; the steering joints
  front_right_steering_joint / front_left_steering_joint (its test configuration's names).
- a crawler's two sprocket joints on ``/joint_states`` (velocities); the command to
  diff_drive_controller's ``~/cmd_vel`` (TwistStamped, refused older than 0.5 s).
- an AgOpenGPS-style autosteer bridge: PGN 254 (steer data) from AgIO over UDP, the
  set-point corrected with ``~/correction_status``, PGN 254 on to the steer module, UDP on
  127.0.0.1 only.
"""
import math
import os
import socket
import struct
import time
from pathlib import Path

import pytest

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

import rclpy  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import Twist, TwistStamped, WrenchStamped  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64  # noqa: E402

from ros_domain import allocate  # noqa: E402
from plow_slip_ros.formats.params_file import read_parameter_file  # noqa: E402
from plow_slip_ros.ros.convert import to_time  # noqa: E402
from plow_slip_ros.ros.node import SlipNode  # noqa: E402

CONFIG = Path(__file__).resolve().parent.parent / 'config'
DOMAIN = allocate('test_recipes')
NAME = 'plow_slip'
SPEED = 2.0              # [m/s] odometry
COMMAND_YAW_RATE = 0.02  # [rad/s] the tracker's angular.z
TIMEOUT = 60.0           # [s] every wait (a loaded 2-core machine)
#: The Nav2 recipe's remaps (README): the node between controller_server and the smoother.
NAV2_REMAPS = ('cmd_vel_in:=/cmd_vel_nav', 'cmd_vel_out:=/cmd_vel_ff')
RIGHT_STEER, LEFT_STEER = 'front_right_steering_joint', 'front_left_steering_joint'
RIGHT_SPROCKET, LEFT_SPROCKET = 'right_sprocket_joint', 'left_sprocket_joint'


class Rig:
    """The node with a recipe's parameters and remaps, stand-in nodes, one executor."""

    def __init__(self, preset, overrides, remaps=()):
        self.context = Context()
        rclpy.init(context=self.context, domain_id=DOMAIN)
        flat = read_parameter_file(CONFIG / f'{preset}.yaml')
        flat.update({'diagnostics.period': 0.2, 'timeout.wrench': 0.3, 'timeout.odom': 1.0,
                     'cycle.rate': 50.0, 'limits.curvature_rate': 0.0,
                     'limits.steering_angle_rate': 0.0, 'adaptation.enabled': False,
                     **overrides})
        args = ['--ros-args', '-r', f'__node:={NAME}']
        for remap in remaps:
            args += ['-r', remap]
        self.node = SlipNode(context=self.context, cli_args=args,
                             parameter_overrides=[Parameter(k, value=v)
                                                  for k, v in flat.items()])
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.nodes = []
        self.sensors = self.stand_in('sensors')
        self.pub_odom = self.sensors.create_publisher(Odometry, '/odom',
                                                      qos_profile_sensor_data)
        self.pub_wrench = self.sensors.create_publisher(WrenchStamped, '/hitch/wrench',
                                                        qos_profile_sensor_data)
        self.curvatures, self.angles = [], []
        reliable = QoSProfile(depth=100)
        self.sensors.create_subscription(Float64, f'/{NAME}/curvature_correction',
                                         lambda m: self.curvatures.append(m.data), reliable)
        self.sensors.create_subscription(Float64, f'/{NAME}/steering_angle_correction',
                                         lambda m: self.angles.append(m.data), reliable)
        self.sending = False
        self.last_sensors = 0.0

    def stand_in(self, name):
        """A stand-in node ``name`` on the rig's executor."""
        node = rclpy.create_node(name, context=self.context)
        self.executor.add_node(node)
        self.nodes.append(node)
        return node

    def spin_until(self, predicate, what, timeout=TIMEOUT):
        """Spin (sending the sensors while :attr:`sending`) until ``predicate()``."""
        end = time.monotonic() + timeout
        while not predicate():
            assert time.monotonic() < end, f'timed out waiting for {what}'
            if self.sending and time.monotonic() - self.last_sensors >= 0.02:   # ~50 Hz
                self.last_sensors = time.monotonic()
                self.send_sensors()
            self.executor.spin_once(timeout_sec=0.01)

    def send_sensors(self):
        """Odometry at SPEED and a hitch wrench stamped now (a draft right of C)."""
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

    def until_valid(self):
        """Send the sensors until the node's correction is valid."""
        self.sending = True
        self.spin_until(lambda: self.node.last_output is not None and
                        self.node.last_output.valid, 'a valid correction')

    def publishers(self, topic):
        """Names of the nodes publishing on ``topic``."""
        return sorted(i.node_name for i in self.sensors.get_publishers_info_by_topic(topic))

    def close(self):
        self.executor.shutdown()
        for node in self.nodes:
            node.destroy_node()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


@pytest.fixture
def rigs():
    """Rigs made by a test, closed after it."""
    made = []

    def make(*args, **kwargs):
        made.append(Rig(*args, **kwargs))
        return made[-1]
    yield make
    for rig in made:
        rig.close()


def added_is_a_published_feedforward(rig, added):
    """``added`` is V x a curvature correction the node published (the filter's arithmetic)."""
    return added != 0.0 and min(abs(added - SPEED * c) for c in rig.curvatures) < 1e-12


# -- Nav2 ----------------------------------------------------------------------------------
@pytest.mark.parametrize('kind, msg_type', [('twist', Twist), ('twist_stamped', TwistStamped)])
def test_nav2_recipe_filter_between_controller_and_velocity_smoother(rigs, kind, msg_type):
    rig = rigs('wheeled', {'command_filter.type': kind}, NAV2_REMAPS)
    controller = rig.stand_in('controller_server')
    smoother = rig.stand_in('velocity_smoother')
    # nav2_util::TwistPublisher(node, "cmd_vel", 1), remapped to cmd_vel_nav by the launch
    pub = controller.create_publisher(msg_type, '/cmd_vel_nav', QoSProfile(depth=1))
    # the smoother's TwistSubscriber(node, "cmd_vel", QoS(1)), remapped to cmd_vel_ff
    smoothed_in = []
    smoother.create_subscription(msg_type, '/cmd_vel_ff', smoothed_in.append,
                                 QoSProfile(depth=1))
    sent = []

    def tick():
        msg = msg_type()
        twist = msg.twist if kind == 'twist_stamped' else msg
        if kind == 'twist_stamped':
            msg.header.stamp = controller.get_clock().now().to_msg()
            msg.header.frame_id = 'base_link'
        twist.linear.x, twist.angular.z = SPEED, COMMAND_YAW_RATE
        sent.append(msg)
        pub.publish(msg)
    rig.spin_until(lambda: pub.get_subscription_count() == 1 and
                   rig.node.count_subscribers('/cmd_vel_ff') == 1, 'the command topics')
    rig.until_valid()
    controller.create_timer(0.05, tick)     # the controller's 20 Hz
    rig.spin_until(lambda: len(smoothed_in) >= 20, 'corrected commands at the smoother')
    rig.sending = False
    for msg in smoothed_in:
        twist = msg.twist if kind == 'twist_stamped' else msg
        assert twist.linear.x == SPEED                       # the speed untouched
        assert added_is_a_published_feedforward(rig, twist.angular.z - COMMAND_YAW_RATE)
        if kind == 'twist_stamped':                          # the controller's header
            assert msg.header.frame_id == 'base_link'
            assert any(s.header.stamp == msg.header.stamp for s in sent)
    # one publisher on each topic of the chain; nobody else on cmd_vel
    assert rig.publishers('/cmd_vel_nav') == ['controller_server']
    assert rig.publishers('/cmd_vel_ff') == [NAME]
    assert rig.publishers('/cmd_vel') == []
    subs = dict(rig.sensors.get_subscriber_names_and_types_by_node(NAME, '/'))
    assert subs['/cmd_vel_nav'] == [f'geometry_msgs/msg/{msg_type.__name__}']


# -- ros2_control Ackermann steering controller --------------------------------------------
def ackermann_wheel_angles(delta, wheelbase, gauge):
    """(right, left) wheel angles of an ideal Ackermann linkage at bicycle angle ``delta``."""
    radius = wheelbase / math.tan(delta)
    return (math.atan(wheelbase / (radius + gauge / 2)),
            math.atan(wheelbase / (radius - gauge / 2)))


def test_ros2_control_ackermann_recipe(rigs):
    rig = rigs('wheeled', {'command_filter.type': 'twist_stamped',
                           'control_joints.right': RIGHT_STEER,
                           'control_joints.left': LEFT_STEER,
                           'filter.steering_time_constant': 0.0},
               ('cmd_vel_in:=/cmd_vel', 'cmd_vel_out:=/ackermann_steering_controller/reference'))
    params = rig.node.processor.params
    delta = 0.05
    right, left = ackermann_wheel_angles(delta, params.wheels.wheelbase, params.tractor.gauge)
    assert left > delta > right > 0.0
    broadcaster = rig.stand_in('joint_state_broadcaster')
    joints = broadcaster.create_publisher(JointState, '/joint_states', QoSProfile(depth=10))
    controller = rig.stand_in('ackermann_steering_controller')
    reference_timeout = 1.0     # the controller's default [s]
    accepted = []

    def reference_callback(msg):    # SteeringControllersLibrary::reference_callback
        age = controller.get_clock().now().nanoseconds - (
            msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec)
        if age <= reference_timeout * 1e9:
            accepted.append(msg)
    best_effort = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
    controller.create_subscription(TwistStamped, '~/reference', reference_callback,
                                   best_effort)
    tracker = rig.stand_in('tracker')
    cmd = tracker.create_publisher(TwistStamped, '/cmd_vel', QoSProfile(depth=10))
    rig.spin_until(lambda: joints.get_subscription_count() == 1 and
                   cmd.get_subscription_count() == 1 and
                   rig.node.count_subscribers('/ackermann_steering_controller/reference') == 1,
                   'the joint states and the reference topic')

    def broadcast():
        msg = JointState()
        msg.header.stamp = broadcaster.get_clock().now().to_msg()
        msg.name = ['rear_right_wheel_joint', 'rear_left_wheel_joint', RIGHT_STEER, LEFT_STEER]
        msg.position = [1.0, 1.1, right, left]
        msg.velocity = [4.4, 4.4, 0.0, 0.0]
        joints.publish(msg)

    def track():
        msg = TwistStamped()
        msg.header.stamp = tracker.get_clock().now().to_msg()
        msg.header.frame_id = 'base_link'
        msg.twist.linear.x, msg.twist.angular.z = SPEED, COMMAND_YAW_RATE
        cmd.publish(msg)
    broadcaster.create_timer(0.02, broadcast)
    rig.spin_until(lambda: rig.node.processor.measured_control is not None,
                   'the steering joints')
    # the Ackermann mean of the two wheel angles is the bicycle angle
    assert abs(rig.node.processor.measured_control - delta) < 1e-12
    rig.until_valid()
    tracker.create_timer(0.05, track)
    rig.spin_until(lambda: len(accepted) >= 20, 'references the controller accepts')
    rig.sending = False
    for msg in accepted:
        assert msg.twist.linear.x == SPEED and msg.header.frame_id == 'base_link'
        assert added_is_a_published_feedforward(rig, msg.twist.angular.z - COMMAND_YAW_RATE)
    assert rig.publishers('/ackermann_steering_controller/reference') == [NAME]
    assert rig.publishers('/joint_states') == ['joint_state_broadcaster']
    status = rig.node.processor.inputs['joint_states']
    assert status.discarded == 0 and status.accepted > 0


# -- crawler: two sprocket joints ----------------------------------------------------------
def test_crawler_recipe_belt_ratio_from_two_sprockets(rigs):
    rig = rigs('tracked', {'command_filter.type': 'twist_stamped',
                           'control_joints.right': RIGHT_SPROCKET,
                           'control_joints.left': LEFT_SPROCKET,
                           'filter.steering_time_constant': 0.0},
               ('cmd_vel_in:=/cmd_vel', 'cmd_vel_out:=/diff_drive_controller/cmd_vel'))
    broadcaster = rig.stand_in('joint_state_broadcaster')
    joints = broadcaster.create_publisher(JointState, '/joint_states', QoSProfile(depth=10))
    # diff_drive_controller (jazzy): ~/cmd_vel TwistStamped, SystemDefaultsQoS, refused when
    # older than cmd_vel_timeout (0.5 s)
    controller = rig.stand_in('diff_drive_controller')
    accepted = []

    def command_callback(msg):
        age = controller.get_clock().now().nanoseconds - (
            msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec)
        if age < 0.5e9:
            accepted.append(msg)
    controller.create_subscription(TwistStamped, '~/cmd_vel', command_callback,
                                   QoSProfile(depth=10))
    tracker = rig.stand_in('tracker')
    cmd = tracker.create_publisher(TwistStamped, '/cmd_vel', QoSProfile(depth=10))
    rig.spin_until(lambda: joints.get_subscription_count() == 1 and
                   cmd.get_subscription_count() == 1 and
                   rig.node.count_subscribers('/diff_drive_controller/cmd_vel') == 1,
                   'the joint states and command topics')
    speeds = {'w': (10.5, 9.5)}      # [rad/s] right, left
    angle = [0.0, 0.0]

    def broadcast():
        msg = JointState()
        msg.header.stamp = broadcaster.get_clock().now().to_msg()
        w_right, w_left = speeds['w']
        angle[0] += 0.02 * w_right
        angle[1] += 0.02 * w_left
        msg.name = [LEFT_SPROCKET, RIGHT_SPROCKET, 'idler_joint']
        msg.position = [angle[1], angle[0], 0.0]
        msg.velocity = [w_left, w_right, 0.0]
        joints.publish(msg)
    broadcaster.create_timer(0.02, broadcast)
    proc = rig.node.processor

    def control_is(value):
        return proc.measured_control is not None and abs(proc.measured_control - value) < 1e-12
    # (w_r - w_l) / (w_r + w_l): the right belt faster turns left, eps > 0
    rig.spin_until(lambda: control_is(0.05), 'eps = 0.05')
    speeds['w'] = (9.0, 11.0)
    rig.spin_until(lambda: control_is(-0.1), 'eps = -0.1')
    # the command side: the corrected command reaches the controller, accepted
    rig.until_valid()

    def track():
        msg = TwistStamped()
        msg.header.stamp = tracker.get_clock().now().to_msg()
        msg.header.frame_id = 'base_link'
        msg.twist.linear.x, msg.twist.angular.z = SPEED, COMMAND_YAW_RATE
        cmd.publish(msg)
    tracker.create_timer(0.05, track)
    rig.spin_until(lambda: len(accepted) >= 20, 'commands the controller accepts')
    rig.sending = False
    for msg in accepted:
        assert msg.twist.linear.x == SPEED
        assert added_is_a_published_feedforward(rig, msg.twist.angular.z - COMMAND_YAW_RATE)
    # a standstill: the ratio is undefined; the samples are accepted, the control held
    speeds['w'] = (0.0, 0.0)
    before = proc.inputs['joint_states'].accepted
    rig.spin_until(lambda: proc.inputs['joint_states'].accepted >= before + 10,
                   'samples at a standstill')
    assert control_is(-0.1)
    assert proc.inputs['joint_states'].discarded == 0
    assert rig.publishers('/joint_states') == ['joint_state_broadcaster']
    assert rig.publishers('/diff_drive_controller/cmd_vel') == [NAME]


# -- AgOpenGPS-style autosteer bridge ------------------------------------------------------
PGN_HEADER = bytes((0x80, 0x81, 0x7F))
STEER_DATA = 0xFE          # PGN 254, AgIO -> steer module: speed, status, set-point, ...


def pgn254(speed_kmh, setpoint_deg, status=1):
    """A PGN 254 packet as AgIO sends it: 0x80 0x81 0x7F 0xFE, 8 data bytes, CRC.

    Data: speed x 10 [km/h] (uint16 LE), status (bit 0: guidance on), the steer angle
    set-point x 100 [deg, + right] (int16 LE), cross-track byte, two section bytes. The CRC
    is the low byte of the sum of the bytes after the header's first two.
    """
    body = bytes((0x7F, STEER_DATA, 8)) + struct.pack(
        '<HBhBBB', round(speed_kmh * 10), status, round(setpoint_deg * 100), 127, 0, 0)
    return bytes((0x80, 0x81)) + body + bytes((sum(body) & 0xFF,))


def parse_pgn254(packet):
    """(speed [km/h], status, set-point [deg]) of a PGN 254 packet, its CRC checked."""
    assert packet[:3] == PGN_HEADER and packet[3] == STEER_DATA and packet[4] == 8
    assert packet[-1] == sum(packet[2:-1]) & 0xFF, 'CRC'
    speed, status, setpoint, _, _, _ = struct.unpack('<HBhBBB', packet[5:13])
    return speed / 10, status, setpoint / 100


class Bridge:
    """The recipe's bridge: PGN 254 from AgIO, the correction added, on to the steer module.

    The correction is ``steering_angle_correction`` [rad, + left] of the newest
    ``~/correction_status``, applied while it is valid (OK or WARN) or holding / fading
    (the fail-soft values, no step), nothing on 'zero: ...' or when the status is older than
    ``STATUS_TIMEOUT``. AgOpenGPS steers + right in degrees: set-point - degrees(correction).
    """

    STATUS_TIMEOUT = 0.5     # [s]

    def __init__(self, node, module_address):
        self.node = node
        self.status = None       # (received [s], level, message, values)
        self.applied = []        # (set-point in, correction applied)
        node.create_subscription(DiagnosticArray, f'/{NAME}/correction_status',
                                 self.on_status, QoSProfile(depth=10))
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(('127.0.0.1', 0))
        self.sock.setblocking(False)
        self.module = module_address

    def on_status(self, msg):
        s = msg.status[0]
        self.status = (time.monotonic(), s.level, s.message,
                       {kv.key: kv.value for kv in s.values})

    def correction(self):
        if self.status is None or time.monotonic() - self.status[0] > self.STATUS_TIMEOUT:
            return 0.0
        _, _, message, values = self.status
        if values['valid'] == 'true' or message.startswith(('holding:', 'fading:')):
            return float(values['steering_angle_correction'])
        return 0.0

    def poll(self):
        """Forward every PGN 254 waiting on the socket."""
        while True:
            try:
                packet = self.sock.recv(64)
            except BlockingIOError:
                return
            speed, status, setpoint = parse_pgn254(packet)
            c = self.correction()
            self.applied.append((setpoint, c))
            self.sock.sendto(pgn254(speed, setpoint - math.degrees(c), status), self.module)

    def close(self):
        self.sock.close()


def test_agopengps_bridge_recipe(rigs):
    rig = rigs('wheeled', {})
    module = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    agio = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    module.bind(('127.0.0.1', 0))
    module.setblocking(False)
    bridge = Bridge(rig.stand_in('agopengps_bridge'), module.getsockname())
    received = []
    setpoint = 3.5                         # [deg, + right] from AgOpenGPS's guidance

    def exchange():
        """AgIO sends one PGN 254; the bridge forwards; the module's packets are kept."""
        agio.sendto(pgn254(7.2, setpoint), bridge.sock.getsockname())
        for _ in range(50):
            rig.executor.spin_once(timeout_sec=0.001)
            bridge.poll()
            try:
                received.append(parse_pgn254(module.recv(64)))
                return True
            except BlockingIOError:
                pass
        return False
    try:
        rig.spin_until(lambda: rig.node.count_subscribers(f'/{NAME}/correction_status') == 1,
                       'the bridge')
        rig.until_valid()
        rig.spin_until(lambda: bridge.status is not None and bridge.status[3]['valid'] == 'true',
                       'a valid correction status')
        rig.spin_until(lambda: exchange() and len(received) >= 10, 'corrected set-points')
        for (speed, status, out), (sp_in, c) in zip(received, bridge.applied):
            assert (speed, status, sp_in) == (7.2, 1, setpoint)
            assert c != 0.0 and c in rig.angles       # the node's steering_angle_correction
            assert out == round((setpoint - math.degrees(c)) * 100) / 100
        # the sensors stop: the correction holds, fades, then is 'zero': nothing added
        rig.sending = False
        rig.spin_until(lambda: bridge.status[2].startswith('zero:'), 'the fault')
        start = len(received)
        rig.spin_until(lambda: exchange() and len(received) >= start + 5, 'set-points')
        assert all(out == setpoint for _, _, out in received[start:])
        assert all(c == 0.0 for _, c in bridge.applied[start:])
    finally:
        bridge.close()
        module.close()
        agio.close()
