"""The slip node over real DDS on loopback: outputs, bad input, parameters, sim time."""
import math
import os
import time
from pathlib import Path

import pytest

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

import rclpy  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
from geometry_msgs.msg import TwistStamped, WrenchStamped  # noqa: E402
from nav_msgs.msg import Odometry, Path as PathMsg  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402
from rclpy.qos import QoSProfile, qos_profile_sensor_data  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from std_msgs.msg import Float64, Float64MultiArray  # noqa: E402
from visualization_msgs.msg import MarkerArray  # noqa: E402

from plow_slip_ros.formats.params_file import read_parameter_file  # noqa: E402
from plow_slip_ros.pipeline import outputs as node_outputs  # noqa: E402
from plow_slip_ros.pipeline.ports import WRENCH  # noqa: E402
from plow_slip_ros.pipeline.records import SOIL_FIELDS, FaultReason  # noqa: E402
from plow_slip_ros.ros.node import SlipNode  # noqa: E402
from plow_slip_ros.ros.convert import message_class, to_time  # noqa: E402
from ros_domain import allocate  # noqa: E402

CONFIG = Path(__file__).resolve().parent.parent / 'config'
DOMAIN = allocate('test_node')
DRAFT = 12000.0  # [N]
#: Every output a wheeled node advertises, with its rclpy class: all are checked over DDS.
OUTPUTS = {row.name: message_class(row.msgtype) for row in node_outputs.outputs_for('wheeled')}
assert OUTPUTS['steering_correction'] is TwistStamped and OUTPUTS['markers'] is MarkerArray
assert OUTPUTS['predicted_path'] is PathMsg and OUTPUTS['slip_state'] is Float64MultiArray
assert OUTPUTS['heading_offset'] is Float64


def overrides(**extra):
    """The wheeled preset, equal soils, no roll, the wrench sensor 0.3 m right of C."""
    flat = read_parameter_file(CONFIG / 'wheeled.yaml')
    for k in list(flat):
        if k.startswith('soil.right.'):
            flat[k] = flat[k.replace('right', 'left')]
    flat.update({'field.roll': 0.0, 'wrench_sensor.y': -0.3, 'diagnostics.period': 0.2,
                 'limits.curvature_rate': 0.0, 'limits.steering_angle_rate': 0.0,
                 # one cycle per wrench message, path and markers every cycle, and the model
                 # alone: the probe's odometry carries no yaw rate to adapt to
                 'cycle.rate': 1000.0, 'visualization.rate': 0.0,
                 'adaptation.enabled': False})
    flat.update(extra)
    return [Parameter(k, value=v) for k, v in flat.items()]


class Harness:
    """Node under test and a probe node on one executor in a private context and domain."""

    def __init__(self, **extra):
        self.context = Context()
        rclpy.init(context=self.context, domain_id=DOMAIN)
        self.node = SlipNode(context=self.context, parameter_overrides=overrides(**extra))
        self.probe = rclpy.create_node('probe', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.executor.add_node(self.probe)
        self.got = {name: [] for name in [*OUTPUTS, 'diagnostics']}
        for name, kind in OUTPUTS.items():
            self.probe.create_subscription(kind, f'/plow_slip/{name}',
                                           lambda m, n=name: self.got[n].append(m), 50)
        self.probe.create_subscription(DiagnosticArray, '/diagnostics',
                                       lambda m: self.got['diagnostics'].append(m), 50)
        self.pub_wrench = self.probe.create_publisher(WrenchStamped, '/hitch/wrench',
                                                      qos_profile_sensor_data)
        self.pub_odom = self.probe.create_publisher(Odometry, '/odom', qos_profile_sensor_data)
        self.pub_clock = self.probe.create_publisher(Clock, '/clock', QoSProfile(depth=1))
        self.spin_until(lambda: self.pub_wrench.get_subscription_count() > 0
                        and self.pub_odom.get_subscription_count() > 0
                        and all(self.probe.count_publishers(f'/plow_slip/{n}') > 0
                                for n in OUTPUTS))
        self.spin_until(lambda: all(
            self.node.count_subscribers(f'/plow_slip/{n}') > 0 for n in OUTPUTS))

    def spin_until(self, predicate, timeout=10.0):
        end = time.monotonic() + timeout
        while not predicate():
            assert time.monotonic() < end, 'timed out waiting'
            self.executor.spin_once(timeout_sec=0.01)

    def spin(self, seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)

    def now_ns(self):
        return self.node.get_clock().now().nanoseconds

    def send(self, stamp_ns, *, fx=-DRAFT, frame='hitch', odom=True, speed=2.0):
        if odom:
            o = Odometry()
            o.header.stamp = to_time(stamp_ns)
            o.header.frame_id = 'odom'
            o.child_frame_id = 'base_link'
            o.pose.pose.position.x, o.pose.pose.position.y = 5.0, -1.0
            o.pose.pose.orientation.w = 1.0
            o.twist.twist.linear.x = speed
            self.pub_odom.publish(o)
            # DDS does not order deliveries across topics: let the odometry arrive first, or
            # under load the wrench overtakes it and the cycle sees the odometry as stale
            odom = self.node.processor.inputs['odom']
            self.spin_until(lambda: odom.stamp_ns is not None and odom.stamp_ns >= stamp_ns)
        w = WrenchStamped()
        w.header.stamp = to_time(stamp_ns)
        w.header.frame_id = frame
        w.wrench.force.x = float(fx)
        self.pub_wrench.publish(w)

    def run(self, n=10, **kw):
        """Send n wrench and odometry pairs stamped with the node clock, wait for n corrections."""
        stamps = []
        for _ in range(n):
            stamps.append(self.now_ns())
            self.send_and_wait(stamps[-1], **kw)
        return stamps

    def send_and_wait(self, stamp_ns, **kw):
        """Send and wait for one more message on each of the three corrections."""
        proc = self.node.processor
        handled = proc.inputs['wrench'].accepted + proc.inputs['wrench'].discarded
        self.send(stamp_ns, **kw)
        self.spin_until(lambda: proc.inputs['wrench'].accepted +
                        proc.inputs['wrench'].discarded > handled)
        self.wait_delivered()

    def wait_delivered(self):
        """Wait until the probe has the node's last published corrections."""
        out = self.node.last_output

        def arrived():
            g = self.got
            if not (g['steering_correction'] and g['curvature_correction']
                    and g['steering_angle_correction']):
                return False
            t = g['steering_correction'][-1].header.stamp
            return (t.sec * 10**9 + t.nanosec == out.stamp_ns
                    and g['curvature_correction'][-1].data == out.curvature_correction
                    and g['steering_angle_correction'][-1].data
                    == out.steering_angle_correction)
        self.spin_until(arrived)

    def close(self):
        self.executor.shutdown()
        self.probe.destroy_node()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


@pytest.fixture
def harness():
    h = Harness()
    yield h
    h.close()


def status(h, task):
    for arr in reversed(h.got['diagnostics']):
        for s in arr.status:
            if s.name == f'plow_slip: {task}':
                return s
    raise AssertionError(f'no status {task}')


@pytest.fixture
def steady_harness():
    """A harness whose inputs stay fresh for 30 s after the last message: no guard cycles
    (the hold and fade of expired inputs) mix in with the last data cycle's outputs."""
    h = Harness(**{'timeout.wrench': 30.0, 'timeout.odom': 30.0})
    yield h
    h.close()


def test_outputs_offset_draft(steady_harness):
    h = steady_harness
    stamps = h.run(10)
    twist = h.got['steering_correction'][-1]
    curvature = h.got['curvature_correction'][-1].data
    steer = h.got['steering_angle_correction'][-1].data
    h.spin_until(lambda: h.got['markers'] and h.got['predicted_path'] and
                 h.got['slip_state'] and len(h.got['diagnostics']) >= 2)
    assert twist.header.frame_id == 'base_link'
    assert twist.header.stamp.sec * 10**9 + twist.header.stamp.nanosec in stamps
    assert twist.twist.linear.x == 0.0   # a correction, not a command: no speed in it
    assert twist.twist.angular.z > 0.0  # draft right of C turns right: steer left
    assert curvature > 0.0
    assert twist.twist.angular.z == pytest.approx(2.0 * curvature)
    assert 0.0 < steer < 0.35
    h.spin_until(lambda: h.got['heading_offset'])
    assert 'track_speed_ratio_correction' not in h.got      # a wheeled tractor has none
    slip = h.got['slip_state'][-1]
    (dim,) = slip.layout.dim         # one dimension: N values, named in order by its label
    assert (dim.size, dim.stride, slip.layout.data_offset) == (9, 9, 0) == (
        len(slip.data), len(slip.data), 0)
    labels = dim.label.split(',')
    assert labels == ['delta', 'nu', 'k', 'kappa', 'rho', 'psi', 'pole_x', 'pole_y',
                      'traction_margin']
    values = dict(zip(labels, slip.data))
    assert all(math.isfinite(v) for v in slip.data)
    assert values['kappa'] == pytest.approx(-curvature)
    # the heading that holds the line is -psi (the observer is off): the same cycle's
    h.spin_until(lambda: len(h.got['heading_offset']) >= len(h.got['slip_state']))
    offsets = [m.data for m in h.got['heading_offset']]
    assert -values['psi'] in offsets and values['psi'] != 0.0
    assert values['rho'] == pytest.approx(1.0 / values['kappa'])
    assert 0.0 < values['delta'] < 0.3 and 0.0 < values['traction_margin'] < 1.0
    path = h.got['predicted_path'][-1]
    assert path.header.frame_id == 'odom' and len(path.poses) == 61
    assert all(p.header.frame_id == 'odom' for p in path.poses)
    assert (path.poses[0].pose.position.x, path.poses[0].pose.position.y) == pytest.approx(
        (5.0, -1.0))
    assert path.poses[-1].pose.position.y < -1.0 - 1.0  # bends to the right
    markers = h.got['markers'][-1].markers
    assert [m.id for m in markers] == [0, 1, 2, 3, 4]
    assert all(m.header.frame_id == 'base_link' and m.ns == 'plow_slip' for m in markers)
    assert markers[0].points[1].x < markers[0].points[0].x  # the draft points backwards
    assert markers[0].points[0].y == pytest.approx(-0.3)
    diag = h.got['diagnostics'][-1]
    assert {s.name for s in diag.status} == {
        'plow_slip: inputs', 'plow_slip: solver', 'plow_slip: traction',
        'plow_slip: correction', 'plow_slip: adaptation', 'plow_slip: clock'}
    assert status(h, 'clock').level == DiagnosticStatus.OK
    assert all(s.hardware_id for s in diag.status)

    def solver_ok():
        return any(s.name == 'plow_slip: solver' and s.level == DiagnosticStatus.OK
                   for arr in h.got['diagnostics'] for s in arr.status)
    # keep the inputs coming until a diagnostics period saw a solve
    end = time.monotonic() + 30.0
    while not solver_ok():
        assert time.monotonic() < end, 'no diagnostics with the solver OK'
        h.run(1)
    # the stamped companion of the Float64 corrections
    h.spin_until(lambda: any(m.header.stamp == twist.header.stamp
                             for m in h.got['correction_status']))
    cs = next(m for m in h.got['correction_status'] if m.header.stamp == twist.header.stamp)
    (st,) = cs.status
    assert st.name == 'plow_slip' and st.level == DiagnosticStatus.OK and st.message == 'active'
    values = {kv.key: kv.value for kv in st.values}
    assert values['valid'] == 'true' and float(values['curvature_correction']) > 0.0
    # ~/correction: the value, its validity and level in one stamped message
    h.spin_until(lambda: any(m.header.stamp == twist.header.stamp for m in h.got['correction']))
    corr = next(m for m in h.got['correction'] if m.header.stamp == twist.header.stamp)
    named = dict(zip(corr.name, corr.position))
    assert corr.header.frame_id == 'base_link'
    assert named['valid'] == 1.0 and named['level'] == st.level[0] == 0
    assert named['curvature_correction'] == float(values['curvature_correction'])
    assert named['steering_angle_correction'] == float(values['steering_angle_correction'])
    assert 'track_speed_ratio_correction' not in named


def test_soil_estimate_over_dds():
    """With the adaptation on, ~/soil_estimate goes out every cycle; no control: no update."""
    h = Harness(**{'adaptation.enabled': True})
    try:
        h.run(3)
        h.spin_until(lambda: len(h.got['soil_estimate']) >= 3)
        soil = h.got['soil_estimate'][-1]
        assert [(d.label, d.size, d.stride) for d in soil.layout.dim] == [
            (','.join(SOIL_FIELDS), len(SOIL_FIELDS), len(SOIL_FIELDS))]
        values = dict(zip(SOIL_FIELDS, soil.data))
        # no joint_states steering: the estimate holds at its prior (no update)
        assert values['updated'] == 0.0 and values['updates'] == 0.0
        assert values['lateral_force_bias'] == 0.0 and values['yaw_moment_bias'] == 0.0
        assert values['lateral_force_std'] > 0.0
        assert h.node.last_output.soil is not None
    finally:
        h.close()


def test_bad_input_zero_correction(harness):
    h = harness
    h.run(5)
    # on a loaded machine a pair may arrive after its timeout (a stale fault, zero): the
    # baseline is the first valid cycle
    for _ in range(50):
        if h.node.last_output.valid:
            break
        h.run(1)
    assert h.node.last_output.valid and h.got['curvature_correction'][-1].data > 0.0
    for kw in ({'fx': math.nan}, {'fx': math.inf}, {'fx': -1e7}, {'frame': 'base_link'}):
        h.run(1, **kw)
        out = h.node.last_output   # a fault: held or faded (fail soft), never a step
        assert not out.valid and out.failsoft in ('holding', 'fading', 'zero')
        assert h.got['curvature_correction'][-1].data == out.curvature_correction
        assert h.got['steering_correction'][-1].twist.angular.z == out.yaw_rate_correction
        slip = h.got['slip_state'][-1].data
        assert all(math.isfinite(v) for v in slip)
    n = len(h.got['diagnostics'])
    h.spin_until(lambda: len(h.got['diagnostics']) > n)
    inputs = status(h, 'inputs')
    # WARN for the discards (STALE too once the odometry stops between the sends)
    assert inputs.level in (DiagnosticStatus.WARN, DiagnosticStatus.STALE)
    assert 'wrench discarded' in inputs.message
    # an out-of-order stamp
    good = h.run(1)[0]
    h.send(good - 10**8, odom=False)
    h.spin_until(lambda: h.node.processor.diagnostics(h.now_ns())[0].values[4][1] !=
                 'none' and 'out of order' in h.node.processor.diagnostics(
                     h.now_ns())[0].message)
    h.run(2)
    assert h.got['curvature_correction'][-1].data > 0.0
    # the inputs go silent: the watchdog publishes a zero correction, diagnostics STALE
    h.spin_until(lambda: h.node.last_output.fault_reason is FaultReason.INPUT_STALE
                 and h.node.last_output.fault.startswith(WRENCH.name)
                 and h.node.last_output.failsoft == 'zero')   # after the hold and fade
    h.wait_delivered()
    assert h.got['steering_angle_correction'][-1].data == 0.0
    assert h.got['curvature_correction'][-1].data == 0.0
    n = len(h.got['diagnostics'])
    h.spin_until(lambda: len(h.got['diagnostics']) > n)
    assert status(h, 'inputs').level == DiagnosticStatus.STALE


def test_live_parameter_change(harness):
    h = harness
    h.run(3)
    before = h.got['curvature_correction'][-1].data
    client = AsyncParameterClient(h.probe, 'plow_slip')
    h.spin_until(lambda: client.services_are_ready())

    def set_(name, value):
        future = client.set_parameters([Parameter(name, value=value)])
        h.spin_until(future.done)
        return future.result().results[0]

    ok = set_('soil.right.mu_x', 0.5)
    assert ok.successful
    assert h.node.processor.params.soil_right.mu_x == 0.5
    assert h.node.processor.model.params.soil_right.mu_x == 0.5
    h.run(3)
    assert h.got['curvature_correction'][-1].data != pytest.approx(before, rel=1e-3)
    bad = set_('wheels.contact_width', 1.9)  # in range, but wider than the gauge
    assert not bad.successful and 'gauge' in bad.reason
    assert h.node.get_parameter('wheels.contact_width').value == 0.40
    assert h.node.processor.params.wheels.contact_width == 0.40
    out_of_range = set_('soil.left.mu_x', 5.0)
    assert not out_of_range.successful and out_of_range.reason
    assert h.node.get_parameter('soil.left.mu_x').value == 0.75
    bad_choice = set_('feedforward', 'bag')
    assert not bad_choice.successful and 'one of' in bad_choice.reason
    read_only = set_('cycle.source', 'timer')   # structural: fixed for the node's life
    assert not read_only.successful and 'read-only' in read_only.reason
    assert set_('limits.curvature', 0.001).successful
    h.run(2)
    assert h.got['curvature_correction'][-1].data == 0.001
    # what `ros2 param set /plow_slip limits.curvature 1` sends: an integer, for a double
    assert set_('limits.curvature', 1).successful
    value = h.node.get_parameter('limits.curvature')
    assert (value.type_, value.value) == (Parameter.Type.DOUBLE, 1.0)
    assert h.node.processor.settings.limits_curvature == 1.0
    wrong = set_('limits.curvature', 'wide')
    assert not wrong.successful and 'type' in wrong.reason
    assert h.node.get_parameter('limits.curvature').value == 1.0


def bare_node(preset: str, **extra):
    """(context, node) of a SlipNode of ``preset`` with ``extra`` overrides, nothing spun."""
    context = Context()
    rclpy.init(context=context, domain_id=DOMAIN)
    flat = read_parameter_file(CONFIG / f'{preset}.yaml')
    flat.update(extra)
    node = SlipNode(context=context,
                    parameter_overrides=[Parameter(k, value=v) for k, v in flat.items()])
    return context, node


@pytest.mark.parametrize('preset', ['wheeled', 'tracked'])
def test_only_the_outputs_of_the_tractor_kind_are_advertised(preset):
    """The topic list over DDS: a wheeled node has no belt ratio, a crawler no steering angle."""
    context, node = bare_node(preset)
    try:
        want = {row.topic: [row.msgtype] for row in node_outputs.outputs_for(preset)}
        topics = {}
        end = time.monotonic() + 30.0
        while not set(want) <= set(topics):
            assert time.monotonic() < end, set(want) - set(topics)
            topics = dict(node.get_topic_names_and_types())
            time.sleep(0.05)
        assert {t: topics[t] for t in want} == want
        other = {'wheeled': 'track_speed_ratio_correction',
                 'tracked': 'steering_angle_correction'}[preset]
        assert f'/plow_slip/{other}' not in topics
        published = {t for t, _ in node.get_publisher_names_and_types_by_node(
            'plow_slip', '/')}
        assert f'/plow_slip/{other}' not in published
        assert set(want) <= published
        assert topics['/plow_slip/correction'] == ['sensor_msgs/msg/JointState']
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def test_typed_parameters_and_the_command_qos():
    """Doubles, integers (the depths), strings; cmd_vel_in's QoS from qos.cmd_vel_in.*."""
    from rcl_interfaces.msg import ParameterType
    from rclpy.qos import ReliabilityPolicy
    context, node = bare_node('wheeled', **{
        'command_filter.type': 'twist', 'qos.cmd_vel_in.reliability': 'best_effort',
        'qos.cmd_vel_in.depth': 3, 'qos.wrench.depth': 20.0, 'cycle.rate': 25})
    try:
        types = {d.name: d.type for d in node.describe_parameters(
            ['cycle.rate', 'qos.wrench.depth', 'qos.outputs.depth', 'frames.odom',
             'use_imu_roll', 'tractor.mass'])}
        assert types == {'cycle.rate': ParameterType.PARAMETER_DOUBLE,
                         'qos.wrench.depth': ParameterType.PARAMETER_INTEGER,
                         'qos.outputs.depth': ParameterType.PARAMETER_INTEGER,
                         'frames.odom': ParameterType.PARAMETER_STRING,
                         'use_imu_roll': ParameterType.PARAMETER_BOOL,
                         'tractor.mass': ParameterType.PARAMETER_DOUBLE}
        assert node.get_parameter('qos.wrench.depth').value == 20      # 20.0 given: an int
        assert node.get_parameter('cycle.rate').value == 25.0          # 25 given: a double
        assert node.processor.settings.input('wrench').depth == 20
        (sub,) = node.get_subscriptions_info_by_topic('/cmd_vel_in')
        assert sub.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT  # (DDS does not
        assert node.processor.settings.qos_cmd_vel_in_depth == 3    # announce the depth)
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def test_use_sim_time():
    h = Harness(use_sim_time=True)
    try:
        t = 1000 * 10**9

        def tick(ns):
            h.pub_clock.publish(Clock(clock=to_time(ns)))
            h.spin_until(lambda: h.now_ns() == ns)

        tick(t)
        for i in range(5):
            stamp = t + i * 10**7
            tick(stamp)
            h.send_and_wait(stamp)
            twist = h.got['steering_correction'][-1]
            assert twist.header.stamp.sec * 10**9 + twist.header.stamp.nanosec == stamp
        assert twist.twist.angular.z > 0.0
        # the clock runs 1 s ahead of the data: the inputs are stale -> zero
        tick(t + 2 * 10**9)
        h.send_and_wait(t + 10**9)
        assert h.got['curvature_correction'][-1].data == 0.0
        assert 'stale' in h.node.processor.diagnostics(h.now_ns())[0].message
    finally:
        h.close()
