"""Faults of time and state of the live node, over real DDS (issue 23).

- the clock jumps back (a bag looped with --clock, a simulator reset): the node restarts on the
  new time base at once (a zero correction, never the old one on cmd_vel_out), diagnostics WARN
  'time jumped back', valid corrections again within one time-out;
- /clock stops while inputs and commands keep coming: diagnostics keep coming (steady timer)
  and say ERROR 'clock stopped'; the correction is withdrawn through the fail-soft fade, whose
  end is bounded on the steady clock; cmd_vel_out then passes unchanged;
- a poisoned estimate (3 s of 0.3 rad steering on straight odometry, the consistency gate
  off): valid corrections again within a few seconds of consistent input;
- a stamp whose nanosec is 4e9 is rejected with its reason.

Every wait is on a condition with a generous deadline; no wall-clock duration is asserted
(the fade's bound is checked on the steady times the node itself used).
"""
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
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from plow_slip_ros.formats.params_file import read_parameter_file  # noqa: E402
from plow_slip_ros.pipeline.inputs import RejectReason  # noqa: E402
from plow_slip_ros.pipeline.outputs import DIAGNOSTICS_TOPIC  # noqa: E402
from plow_slip_ros.pipeline.records import NS, FaultReason  # noqa: E402
from plow_slip_ros.ros.convert import to_time  # noqa: E402
from plow_slip_ros.ros.node import SlipNode  # noqa: E402
from ros_domain import allocate  # noqa: E402

CONFIG = Path(__file__).resolve().parent.parent / 'config'
DOMAIN = allocate('test_node_time')
T0 = 1000 * NS             # [ns] simulated start time
DT = 20_000_000            # [ns] 50 Hz inputs
DRAFT = 12000.0            # [N]
JOINT = 'front_steering_joint'
TIMEOUT = 60.0             # [s] wall clock, generous under load


class Harness:
    """SlipNode on sim time with the command filter, and a probe, in a private context."""

    def __init__(self, *, equal_soils=True, **extra):
        flat = read_parameter_file(CONFIG / 'wheeled.yaml')
        if equal_soils:
            for k in list(flat):
                if k.startswith('soil.right.'):
                    flat[k] = flat[k.replace('right', 'left')]
            flat['field.roll'] = 0.0
        flat.update({'use_sim_time': True, 'wrench_sensor.y': -0.3,
                     'diagnostics.period': 0.1, 'cycle.rate': 50.0,
                     'visualization.rate': 0.0, 'adaptation.enabled': False,
                     'command_filter.type': 'twist', 'steering_joint': JOINT})
        flat.update(extra)
        self.context = Context()
        rclpy.init(context=self.context, domain_id=DOMAIN)
        self.node = SlipNode(context=self.context, parameter_overrides=[
            Parameter(k, value=v) for k, v in flat.items()])
        self.probe = rclpy.create_node('probe', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.executor.add_node(self.probe)
        self.diagnostics, self.cmd_out, self.status = [], [], []
        self.probe.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC,
                                       self.diagnostics.append, 100)
        self.probe.create_subscription(DiagnosticArray, '/plow_slip/correction_status',
                                       self.status.append, 100)
        self.probe.create_subscription(Twist, '/cmd_vel_out', self.cmd_out.append,
                                       QoSProfile(depth=100))
        sensor = qos_profile_sensor_data
        self.pub_clock = self.probe.create_publisher(Clock, '/clock', QoSProfile(depth=1))
        self.pub_wrench = self.probe.create_publisher(WrenchStamped, '/hitch/wrench', sensor)
        self.pub_odom = self.probe.create_publisher(Odometry, '/odom', sensor)
        self.pub_joints = self.probe.create_publisher(JointState, '/joint_states', sensor)
        self.pub_cmd = self.probe.create_publisher(Twist, '/cmd_vel_in', QoSProfile(depth=10))
        pubs = (self.pub_clock, self.pub_wrench, self.pub_odom, self.pub_joints, self.pub_cmd)
        self.spin_until(lambda: all(p.get_subscription_count() > 0 for p in pubs)
                        and self.node.count_subscribers('/cmd_vel_out') > 0
                        and self.node.count_subscribers(DIAGNOSTICS_TOPIC) > 0
                        and self.node.count_subscribers('/plow_slip/correction_status') > 0)
        # every cycle the node publishes, with the steady time it ran at (the node's clock)
        self.cycles = []
        sink = self.node.driver.sink
        cycle = sink.cycle

        def recorded(out, at_ns):
            self.cycles.append((self.node.steady_clock.now().nanoseconds, out))
            cycle(out, at_ns)
        sink.cycle = recorded

    def spin_until(self, predicate, timeout=TIMEOUT):
        end = time.monotonic() + timeout
        while not predicate():
            assert time.monotonic() < end, 'timed out waiting'
            self.executor.spin_once(timeout_sec=0.01)

    def now(self):
        return self.node.get_clock().now().nanoseconds

    def tick(self, ns):
        """Publish /clock at ``ns`` and wait until the node's clock reads it."""
        self.pub_clock.publish(Clock(clock=to_time(ns)))
        self.spin_until(lambda: self.now() == ns)

    def odom(self, stamp, *, wz=0.0):
        o = Odometry()
        o.header.stamp = to_time(stamp)
        o.header.frame_id, o.child_frame_id = 'odom', 'base_link'
        o.pose.pose.orientation.w = 1.0
        o.twist.twist.linear.x, o.twist.twist.angular.z = 2.0, wz
        self.pub_odom.publish(o)

    def wrench(self, stamp, fx=-DRAFT, nanosec=None):
        w = WrenchStamped()
        w.header.stamp = to_time(stamp)
        if nanosec is not None:
            w.header.stamp.nanosec = nanosec
        w.header.frame_id = 'hitch'
        w.wrench.force.x = fx
        self.pub_wrench.publish(w)

    def step(self, stamp, *, steer=None, fx=-DRAFT, clock=True):
        """/clock at ``stamp`` (if ``clock``), odometry (and the steering), then the wrench;
        waits until the node took the wrench; returns the node's last output."""
        inputs = self.node.processor.inputs
        if clock:
            self.tick(stamp)
        self.odom(stamp)
        self.spin_until(lambda: inputs['odom'].stamp_ns == stamp)
        if steer is not None:
            j = JointState(name=[JOINT], position=[steer])
            j.header.stamp = to_time(stamp)
            self.pub_joints.publish(j)
            self.spin_until(lambda: inputs['joint_states'].stamp_ns == stamp)
        wrench = inputs['wrench']
        seen = wrench.accepted + wrench.discarded
        self.wrench(stamp, fx)
        self.spin_until(lambda: wrench.accepted + wrench.discarded > seen)
        return self.node.last_output

    def command(self, wz=0.1):
        """One Twist on cmd_vel_in; waits for its cmd_vel_out and returns it."""
        n = len(self.cmd_out)
        t = Twist()
        t.linear.x, t.angular.z = 2.0, wz
        self.pub_cmd.publish(t)
        self.spin_until(lambda: len(self.cmd_out) > n)
        return self.cmd_out[-1]

    def status_of(self, task, since=0):
        """The newest /diagnostics status ``task`` (of the arrays from index ``since``)."""
        for arr in reversed(self.diagnostics[since:]):
            for s in arr.status:
                if s.name == f'plow_slip: {task}':
                    return s
        return None

    def close(self):
        self.executor.shutdown()
        self.probe.destroy_node()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


@pytest.fixture
def harness(request):
    h = Harness(**getattr(request, 'param', {}))
    yield h
    h.close()


def run_valid(h, start, n, **kw):
    out = None
    for i in range(n):
        out = h.step(start + i * DT, **kw)
    assert out.valid and out.curvature_correction > 0.0, out.fault
    return out


@pytest.mark.parametrize('harness', [{'time.clock_stop_timeout': 30.0,
                                      'timeout.odom': 1.0,
                                      # the added yaw rate unramped: each command adds the
                                      # cycle's feed-forward exactly
                                      'command_filter.added_yaw_rate_rate': 0.0}],
                         indirect=True)
def test_clock_jump_back_restarts_and_recovers(harness):
    h = harness
    valid = run_valid(h, T0, 20)
    cmd = h.command(0.1)                    # filtering: the valid correction is added
    assert cmd.angular.z == pytest.approx(0.1 + valid.yaw_rate_correction)
    assert valid.yaw_rate_correction != 0.0
    # the loop restarts: /clock goes back 100 s
    back = T0 - 100 * NS
    since = len(h.diagnostics)
    h.tick(back)
    p = h.node.processor
    h.spin_until(lambda: p.time_jumps == 1)
    h.spin_until(lambda: h.node.last_output is not None and not h.node.last_output.valid)
    out = h.node.last_output
    assert out.failsoft == 'zero' and out.yaw_rate_correction == 0.0
    assert out.curvature_correction == 0.0
    assert out.fault.startswith('time jumped back 100.'), out.fault
    # correction_status says so, stamped on the new time base
    h.spin_until(lambda: any(m.status[0].message.startswith('zero: time jumped back')
                             for m in h.status))
    # the command passes unchanged: never the last correction of the old time base
    cmd = h.command(0.1)
    assert cmd.angular.z == 0.1
    # /diagnostics: WARN 'time jumped back', never OK 'active' for the correction
    h.spin_until(lambda: h.status_of('clock', since) is not None)
    since = len(h.diagnostics)       # the next one surely after the restart
    h.spin_until(lambda: h.status_of('clock', since) is not None)
    clock = h.status_of('clock', since)
    assert clock.level == DiagnosticStatus.WARN and \
        clock.message.startswith('time jumped back 100.'), clock.message
    assert h.status_of('correction', since).level != DiagnosticStatus.OK
    # recovery on the new time base within one time-out (timeout.wrench, 0.5 s of sim time)
    stamps = [back + (i + 1) * DT for i in range(int(0.5 * NS / DT))]
    outs = [h.step(s) for s in stamps]
    first = next(i for i, o in enumerate(outs) if o.valid)
    assert stamps[first] - back <= 0.5 * NS
    assert outs[-1].valid and p.time_jumps == 1
    assert all(inp.age(h.now()) is None or inp.age(h.now()) >= 0.0
               for inp in p.inputs.values())
    cmd = h.command(0.1)
    assert cmd.angular.z == pytest.approx(0.1 + outs[-1].yaw_rate_correction)


@pytest.mark.parametrize('harness', [{'time.clock_stop_timeout': 1.0}], indirect=True)
def test_a_stopped_clock_withdraws_the_correction_and_diagnostics_go_on(harness):
    h = harness
    s = h.node.processor.settings
    valid = run_valid(h, T0, 20)
    frozen = T0 + 19 * DT
    assert valid.yaw_rate_correction != 0.0
    n_diag = len(h.diagnostics)
    # /clock stops; the sensors and the tracker go on (their stamps from their own clock)
    p = h.node.processor
    stamp = frozen
    end = time.monotonic() + TIMEOUT
    while not (h.node.last_output.failsoft == 'zero'
               and h.node.last_output.fault_reason is FaultReason.CLOCK):
        assert time.monotonic() < end, 'the correction was never withdrawn'
        stamp += DT
        h.odom(stamp)
        h.wrench(stamp)
        h.command(0.1)
        h.executor.spin_once(timeout_sec=0.01)
    assert h.now() == frozen                     # ROS time never moved
    # diagnostics kept coming on the steady clock, and say why
    h.spin_until(lambda: len(h.diagnostics) > n_diag + 3)
    h.spin_until(lambda: getattr(h.status_of('clock', n_diag), 'level', None)
                 == DiagnosticStatus.ERROR)
    since = len(h.diagnostics)
    h.spin_until(lambda: h.status_of('clock', since) is not None)
    assert h.status_of('clock', since).message.startswith('clock stopped')
    assert h.status_of('correction', since).level != DiagnosticStatus.OK
    # the withdrawal went through the fade, and its end is bounded on the steady clock
    phases = [o.failsoft for _, o in h.cycles]
    assert 'fading' in phases and phases[-1] == 'zero'
    hold_from = p._failsoft.hold_from        # (ROS, steady) when the hold started
    fade = max(abs(valid.curvature_correction) / s.limits_curvature_rate,
               abs(valid.steering_angle_correction) / s.limits_steering_angle_rate,
               s.failsoft_fade_time)
    bound = hold_from[1] + round((s.failsoft_hold_time + fade) * NS)
    late = [(t, o) for t, o in h.cycles if t > bound]
    assert all(o.failsoft == 'zero' and o.yaw_rate_correction == 0.0 for _, o in late)
    # ... and no valid cycle once the stop was detected
    stop_seen = next(t for t, o in h.cycles if o.fault_reason is FaultReason.CLOCK)
    assert not any(o.valid for t, o in h.cycles if t >= stop_seen)
    # the commands now pass unchanged
    assert h.command(0.1).angular.z == 0.1
    # the clock runs again: valid corrections return
    out = None
    for i in range(1, 30):
        out = h.step(frozen + i * NS // 10 + 10 * NS)
        if out.valid:
            break
    assert out.valid


@pytest.mark.parametrize('harness', [{'equal_soils': False, 'adaptation.enabled': True,
                                      'adaptation.max_curvature_error': 10.0,
                                      'time.clock_stop_timeout': 30.0,
                                      'timeout.odom': 1.0, 'timeout.joint_states': 1.0,
                                      'wrench_sensor.y': 0.0}], indirect=True)
def test_a_poisoned_estimate_recovers_over_dds(harness):
    h = harness
    fx = -18000.0
    for i in range(50):
        h.step(T0 + i * DT, steer=0.0, fx=fx)
    # 3 s of 0.3 rad steering on straight odometry (the gate off: the estimate is poisoned)
    for i in range(50, 200):
        h.step(T0 + i * DT, steer=0.3, fx=fx)
    p = h.node.processor
    # consistent input again: valid within a few seconds (150 steps of 20 ms = 3 s)
    outs = [h.step(T0 + i * DT, steer=0.0, fx=fx) for i in range(200, 350)]
    first = next(k for k, o in enumerate(outs) if o.valid)
    assert first * DT <= 3 * NS
    assert all(o.valid for o in outs[first + 50:])
    assert p.estimator.reopens >= 1
    since = len(h.diagnostics)
    h.spin_until(lambda: h.status_of('adaptation', since) is not None)
    assert h.status_of('adaptation', since).level != DiagnosticStatus.ERROR


def test_a_non_normalised_stamp_is_rejected(harness):
    h = harness
    run_valid(h, T0, 5)
    wrench = h.node.processor.inputs['wrench']
    seen = wrench.discarded
    stamp = T0 + 5 * DT
    h.tick(stamp)
    h.wrench(T0 - 4 * NS, nanosec=4_000_000_000)    # sec - 4, nanosec 4e9: 'the same' instant
    h.spin_until(lambda: wrench.discarded > seen)
    assert wrench.last_discard.reason is RejectReason.STAMP_NOT_NORMALISED
    assert str(wrench.last_discard) == 'stamp nanosec 4000000000 is not in [0, 1e9)'
