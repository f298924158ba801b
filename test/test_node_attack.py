"""Bad input over real DDS to a live SlipNode: no NaN out, no correction from garbage, the cap.

Each case streams 25 Hz wrenches, odometry and IMU (12.5 Hz joint states) on a grid of stamps
to a node with ``cycle.rate`` 10 Hz in this process, mixed with one kind of bad message, and
checks every output: all finite, the corrections per second of stamps never above the cap
(cycle.rate / 0.9, the stamp rule's margin, plus the catch-up burst of the scheduler), and
where the bad input is all there is, every correction exactly 0 with the inputs' diagnostics
not OK. Node and probe share one executor; the inputs are reliable (publishers and
``qos.<input>.reliability``), so on a busy machine nothing is lost on the way, and after each
stream everything sent is delivered (acknowledged, then processed, waited on as conditions
with generous deadlines) before the outputs are checked.
"""
import math
import os
import time
from pathlib import Path

import pytest

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

import rclpy  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
from geometry_msgs.msg import TwistStamped, WrenchStamped  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.duration import Duration  # noqa: E402
from rclpy.qos import QoSProfile  # noqa: E402
from sensor_msgs.msg import Imu, JointState  # noqa: E402
from std_msgs.msg import Float64, Float64MultiArray  # noqa: E402

from plow_slip_ros.formats.params_file import read_parameter_file  # noqa: E402
from plow_slip_ros.ros.convert import to_time  # noqa: E402
from plow_slip_ros.pipeline.scheduler import CATCH_UP  # noqa: E402
from plow_slip_ros.ros.node import SlipNode  # noqa: E402
from ros_domain import allocate  # noqa: E402

CONFIG = Path(__file__).resolve().parent.parent / 'config'
DOMAIN = allocate('test_node_attack')
RATE = 10.0          # [Hz] cycle.rate
DT = 40_000_000      # [ns] 25 Hz
SECONDS = 1.5        # [s] of stream per case
DEADLINE = 60.0      # [s] the longest wait for a condition (a loaded host)
NAN, INF = math.nan, math.inf
#: Most corrections in one second: the stamp rule (one per 0.9 / rate) and the burst the
#: received-clock cap lets through after a hold-up (1 + CATCH_UP / (0.9 / rate)).
CAP_PER_SECOND = RATE / 0.9 + 1 + 1 + int(CATCH_UP * RATE / 0.9)


class Attack:
    """A SlipNode and a probe on one executor in a private context (domains 190-199)."""

    def __init__(self, **extra):
        flat = read_parameter_file(CONFIG / 'wheeled.yaml')
        flat.update({'cycle.rate': RATE, 'diagnostics.period': 0.25, 'adaptation.enabled': False,
                     'visualization.rate': 1.0,
                     # time-outs far beyond a loaded host's hold-ups: the attack is on
                     # content and stamps, not on time (a node held up 0.5 s is no fault here)
                     'timeout.odom': 5.0, 'timeout.joint_states': 5.0, 'timeout.imu': 5.0,
                     'timeout.wrench': 5.0,
                     'limits.curvature_rate': 0.0, 'limits.steering_angle_rate': 0.0,
                     'wrench_sensor.y': -0.3,
                     **{f'qos.{name}.reliability': 'reliable'
                        for name in ('wrench', 'odom', 'imu', 'joint_states')}, **extra})
        self.context = Context()
        rclpy.init(context=self.context, domain_id=DOMAIN)
        self.node = SlipNode(context=self.context,
                             parameter_overrides=[Parameter(k, value=v) for k, v in flat.items()])
        self.probe = rclpy.create_node('attack_probe', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.executor.add_node(self.probe)
        self.twists, self.floats, self.arrays, self.diagnostics = [], [], [], []
        sub = self.probe.create_subscription
        sub(TwistStamped, '/plow_slip/steering_correction', self.twists.append, 500)
        sub(Float64, '/plow_slip/curvature_correction', self.floats.append, 500)
        sub(Float64MultiArray, '/plow_slip/slip_state', self.arrays.append, 500)
        sub(DiagnosticArray, '/diagnostics', self.diagnostics.append, 100)
        sensor = QoSProfile(depth=500)     # reliable
        pub = self.probe.create_publisher
        self.pubs = {'wrench': pub(WrenchStamped, '/hitch/wrench', sensor),
                     'odom': pub(Odometry, '/odom', sensor), 'imu': pub(Imu, '/imu/data', sensor),
                     'joints': pub(JointState, '/joint_states', sensor)}
        end = time.monotonic() + DEADLINE
        while not (all(p.get_subscription_count() for p in self.pubs.values()) and
                   self.probe.count_publishers('/plow_slip/steering_correction') and
                   all(self.node.count_subscribers(f'/plow_slip/{t}') for t in (
                       'steering_correction', 'curvature_correction', 'slip_state')) and
                   self.node.count_subscribers('/diagnostics')):
            assert time.monotonic() < end, 'no discovery'
            self.executor.spin_once(timeout_sec=0.01)

    def close(self):
        self.executor.shutdown()
        self.probe.destroy_node()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)

    # -- messages -------------------------------------------------------------------------
    def wrench(self, stamp, fx=-12000.0, fy=0.0, tz=0.0, frame='hitch'):
        w = WrenchStamped()
        w.header.stamp, w.header.frame_id = to_time(stamp), frame
        w.wrench.force.x, w.wrench.force.y, w.wrench.torque.z = fx, fy, tz
        self.pubs['wrench'].publish(w)

    def odom(self, stamp, q=(0.0, 0.0, 0.0, 1.0), vx=2.0, frame='odom', x=5.0):
        o = Odometry()
        o.header.stamp, o.header.frame_id, o.child_frame_id = to_time(stamp), frame, 'base_link'
        o.pose.pose.position.x = x
        p = o.pose.pose.orientation
        p.x, p.y, p.z, p.w = q
        o.twist.twist.linear.x = vx
        self.pubs['odom'].publish(o)

    def imu(self, stamp, wz=0.0, q=(0.0, 0.0, 0.0, 1.0)):
        m = Imu()
        m.header.stamp, m.header.frame_id = to_time(stamp), 'imu_link'
        m.orientation.x, m.orientation.y, m.orientation.z, m.orientation.w = q
        m.angular_velocity.z = wz
        self.pubs['imu'].publish(m)

    def joints(self, stamp, position=0.01):
        m = JointState()
        m.header.stamp = to_time(stamp)
        m.name, m.position = ['front_steering_joint'], [position]
        self.pubs['joints'].publish(m)

    # -- the stream -----------------------------------------------------------------------
    def stream(self, tick, seconds=SECONDS):
        """Call ``tick(self, i, stamp)`` every DT, stamped with the clock; then drain.

        The stamps are those of the clock when sent, kept on a grid of DT while the loop
        keeps time (the shared executor may fall behind on a busy machine).
        """
        base = self.node.get_clock().now().nanoseconds
        start = time.monotonic()
        last = None
        for i in range(int(seconds * 1e9 / DT)):
            while (wait := start + i * DT / 1e9 - time.monotonic()) > 0:
                self.executor.spin_once(timeout_sec=wait)
            stamp = max(base + i * DT, self.node.get_clock().now().nanoseconds)
            stamp = stamp if last is None else max(stamp, last + DT)
            last = stamp
            tick(self, i, stamp)
        self.span = (last - base) / 1e9 + DT / 1e9     # [s] of stamps streamed
        self.drain()
        return base

    def drain(self):
        """Deliver what was sent: the inputs acknowledged and processed, then the outputs.

        Each side's reliable publishers are waited on until every reader acknowledged (the
        messages are in the readers' queues); the executor then spins until 20 spins in a
        row changed nothing (no input taken, no output heard): a few milliseconds, so the
        watchdog (timeout.wrench) adds no cycle of its own.
        """
        end = time.monotonic() + DEADLINE
        for pubs in (self.pubs.values(), self.node.outputs.values()):
            for pub in pubs:
                while not pub.wait_for_all_acked(Duration(seconds=0.05)):
                    assert time.monotonic() < end, 'not acknowledged'
                    self.executor.spin_once(timeout_sec=0.0)
            quiet = 0
            while quiet < 20:
                before = self._progress()
                self.executor.spin_once(timeout_sec=0.001)
                quiet = quiet + 1 if self._progress() == before else 0
                assert time.monotonic() < end, 'never quiet'

    def _progress(self):
        inputs = self.node.processor.inputs.values()
        return (len(self.twists), len(self.floats), len(self.arrays),
                sum(i.accepted + i.discarded for i in inputs))

    def check_outputs(self):
        """No NaN or Inf anywhere; at most RATE corrections in any second of stamps."""
        assert self.twists, 'no correction published'
        for t in self.twists:
            v = (t.twist.linear.x, t.twist.linear.y, t.twist.angular.z)
            assert all(math.isfinite(x) for x in v), v
        assert all(math.isfinite(f.data) for f in self.floats)
        assert all(math.isfinite(x) for a in self.arrays for x in a.data)
        stamps = sorted(t.header.stamp.sec * 10**9 + t.header.stamp.nanosec
                        for t in self.twists)
        most = max(sum(1 for s in stamps if first <= s < first + 10**9) for first in stamps)
        assert most <= CAP_PER_SECOND, f'{most} corrections in one second of stamps'
        return stamps

    def inputs_status(self):
        for array in reversed(self.diagnostics):
            for s in array.status:
                if s.name == 'plow_slip: inputs':
                    return s
        raise AssertionError('no inputs status')


@pytest.fixture
def attack():
    a = Attack()
    yield a
    a.close()


def good_inputs(a, i, stamp, *, odom=True):
    if odom:
        a.odom(stamp, x=5.0 + 0.04 * i)
    if i % 2 == 0:
        a.joints(stamp)
        a.imu(stamp)


def valid_corrections(a):
    """The corrections of the valid cycles: non-zero (the draft is right of C)."""
    return [t.twist.angular.z for t in a.twists if t.twist.angular.z != 0.0]


# -- odometry with a bad orientation: the only odometry there is ----------------------------
@pytest.mark.parametrize('q', [(0.0, 0.0, INF, -INF), (0.0, 0.0, 3.0, 3.0),
                               (NAN, 0.0, 0.0, 1.0), (0.0, 0.0, 0.0, 0.5)])
def test_bad_orientation_only_gives_exact_zero(attack, q):
    def tick(a, i, stamp):
        good_inputs(a, i, stamp, odom=False)
        a.odom(stamp, q=q)
        a.wrench(stamp)
    attack.stream(tick)
    attack.check_outputs()
    assert all(t.twist.angular.z == 0.0 and t.twist.linear.y == 0.0 for t in attack.twists)
    assert all(f.data == 0.0 for f in attack.floats)
    status = attack.inputs_status()
    assert status.level != DiagnosticStatus.OK
    assert 'odom' in status.message
    odom = attack.node.processor.inputs['odom']
    assert odom.accepted == 0 and odom.discarded > 0


# -- stale and future copies of valid wrenches ----------------------------------------------
@pytest.mark.parametrize('copy', ['back-stamped', 'duplicated', 'future', 'wrong frame',
                                  'nan'])
def test_bad_copy_after_each_valid_wrench(attack, copy):
    """Half the wrenches are bad: the valid ones cycle at the cap (120 ms of 40 ms stamps)."""
    def tick(a, i, stamp):
        good_inputs(a, i, stamp)
        a.wrench(stamp)
        if copy == 'back-stamped':
            a.wrench(stamp - 10**9)
        elif copy == 'duplicated':
            a.wrench(stamp)
        elif copy == 'future':
            a.wrench(stamp + 5 * 10**9)
        elif copy == 'wrong frame':
            a.wrench(stamp + DT // 2, frame='base_link')
        else:
            a.wrench(stamp + DT // 2, fx=NAN)
    attack.stream(tick)
    stamps = attack.check_outputs()
    wrench = attack.node.processor.inputs['wrench']
    assert wrench.discarded > 0 and wrench.accepted > 0
    # the valid wrenches keep cycling: one in three received (stamps 60 ms apart) gives a
    # non-zero correction; the bad copies run no cycle and zero nothing
    valid = valid_corrections(attack)
    assert len(valid) >= len(attack.twists) / 2 and len(valid) >= 3
    # the cap over the stamps streamed (SECONDS, or longer when a loaded host fell behind)
    assert len(stamps) <= RATE * max(attack.span, SECONDS) + CAP_PER_SECOND - RATE


@pytest.mark.parametrize('bad', ['imu angular velocity', 'joint position', 'wrench torque',
                                 'odom speed'])
def test_nan_anywhere_never_reaches_an_output(bad):
    a = Attack(**{'use_imu_roll': True})
    try:
        def tick(a, i, stamp):
            q = (0.0, 0.0, 0.0, 1.0)
            a.odom(stamp, vx=NAN if bad == 'odom speed' else 2.0)
            if i % 2 == 0:
                a.joints(stamp, position=NAN if bad == 'joint position' else 0.01)
            a.imu(stamp, wz=NAN if bad == 'imu angular velocity' else 0.0, q=q)
            a.wrench(stamp, tz=NAN if bad == 'wrench torque' else 0.0)
        a.stream(tick, seconds=1.5)
        a.check_outputs()
        name = {'imu angular velocity': 'imu', 'joint position': 'joint_states',
                'wrench torque': 'wrench', 'odom speed': 'odom'}[bad]
        stream = a.node.processor.inputs[name]
        assert stream.accepted == 0 and stream.discarded > 0
        if name in ('wrench', 'odom'):             # required: nothing but zero
            assert all(t.twist.angular.z == 0.0 for t in a.twists)
        if name != 'joint_states':                 # (imu: required with use_imu_roll)
            assert a.inputs_status().level != DiagnosticStatus.OK
    finally:
        a.close()


@pytest.fixture
def far_future():
    a = Attack(**{'input.max_future': 3600.0})
    yield a
    a.close()


def test_future_stamps_racing_ahead_hit_the_cap(far_future):
    """Each wrench stamped one cycle spacing after the last, sent at 1 kHz: capped.

    With ``input.max_future`` an hour every stamp passes its check, so only the cap on the
    received clock holds the cycles down (600 of them without it).
    """
    attack = far_future
    spacing = int(0.9 * 10**9 / RATE)
    base = attack.node.get_clock().now().nanoseconds
    wrench = attack.node.processor.inputs['wrench']
    clock0 = None
    k = 0
    end = time.monotonic() + DEADLINE
    while wrench.accepted < 100:
        assert time.monotonic() < end, f'only {wrench.accepted} wrenches accepted'
        attack.odom(attack.node.get_clock().now().nanoseconds)
        for _ in range(5):                         # as fast as the node takes them
            attack.wrench(base + k * spacing)
            k += 1
        attack.executor.spin_once(timeout_sec=0.002)
        if clock0 is None and wrench.accepted:
            clock0 = attack.node.get_clock().now().nanoseconds
    attack.drain()
    clock1 = attack.node.get_clock().now().nanoseconds     # the received clock ran this long
    assert all(math.isfinite(t.twist.angular.z) for t in attack.twists)
    # every accepted wrench is due by its stamp: only the cap keeps the cycles down
    assert wrench.accepted >= 60
    burst = 1 + int(CATCH_UP * 10**9 / spacing)
    span = (clock1 - clock0) / 1e9
    assert len(attack.twists) <= burst + 1 + span * RATE / 0.9 + 2
    assert attack.node.processor.capped > 0
