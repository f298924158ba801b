"""The command filter: its contract without ROS (known answers) and over real DDS.

Without ROS (:func:`filter_command`, a pure function): the feed-forward V kappa_c is added to
angular.z, bounded by ``command_filter.max_added_yaw_rate`` and ramped by
``command_filter.added_yaw_rate_rate`` (a 48x step of the correction on a speed step grows by
rate x dt per command); a stop and reverse commands pass unchanged, bit for bit; a NaN or an
infinity in any field is refused (not forwarded, never corrected, status ERROR).

Over DDS: a stand-in path tracker publishes geometry_msgs/Twist at ~20 Hz into ``cmd_vel_in``
of a slip node renamed ``tractor_slip`` (``command_filter.type: twist``) that gets valid
wrench and odometry (test/dds_probe.py): every command comes out once on ``cmd_vel_out``, in
order, with the tracker's fields and angular.z = the tracker's + V x curvature_correction;
stop, reverse and non-finite commands follow the contract; a speed step is ramped; nothing is
republished without a new command; with the wrench stopped the commands pass through
unchanged, bit for bit, and the ``tractor_slip: command filter`` status says so.
"""
import math
from dataclasses import replace

import pytest

from dds_probe import SPEED, ProbeRig, as_tuple, same_bits, slip_parameters
from ros_domain import allocate
from plow_slip_ros.pipeline.command_filter import (
    UNBOUNDED, CommandLimits, command_filter_status, filter_command, ramped)
from plow_slip_ros.pipeline.records import CycleOutput, Level

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: I100
from rclpy.parameter import Parameter
from std_msgs.msg import Float64

from plow_slip_ros.ros.node import SlipNode

DOMAIN = allocate('test_command_filter')
NAME = 'tractor_slip'
MS = 1_000_000    # [ns]

OUT = CycleOutput(stamp_ns=0, valid=True, fault='', speed=2.0, yaw_rate_correction=0.02,
                  lateral_velocity_correction=0.0, curvature_correction=0.01,
                  steering_angle_correction=0.03, track_speed_ratio_correction=0.0,
                  heading_offset=0.0, feedforward='exact', clamped=False,
                  rate_limited=False, solver_status='ok', slip=None, path=None,
                  markers=None, roll=0.0, measured_steering_angle=None, diagnostics=())


# -- without ROS: known answers -------------------------------------------------------------
def test_filter_arithmetic_without_ros():
    f = filter_command((1.5, 0.0, 0.0), (0.0, 0.0, 0.1), OUT, 0, 100 * MS, 0.5,
                       limits=UNBOUNDED)
    assert f.filtering and f.forwarded and f.linear == (1.5, 0.0, 0.0)
    assert f.angular[2] == 0.1 + 0.02 and f.added_yaw_rate == 0.02 and not f.bounded
    assert f.received_ns == 100 * MS        # forwarded on receipt: the input's own time
    stale = filter_command((1.5, 0.0, 0.0), (0.0, 0.0, 0.1), OUT, 0, 600 * MS, 0.5)
    assert not stale.filtering and stale.angular == (0.0, 0.0, 0.1) and 'old' in stale.reason
    bad = filter_command((1.5, 0.0, 0.0), (0.0, 0.0, 0.1),
                         replace(OUT, valid=False, fault='wrench stale'), 0, 0, 0.5)
    assert not bad.filtering and bad.angular == (0.0, 0.0, 0.1) and 'wrench' in bad.reason
    assert not filter_command((1.0, 0, 0), (0, 0, 0), None, None, 0, 0.5).filtering
    back = filter_command((1.5, 0.0, 0.0), (0.0, 0.0, 0.1), OUT, 100 * MS, 0, 0.5)
    assert not back.filtering and 'future' in back.reason       # the clock went back


@pytest.mark.parametrize('command, why', [
    (((0.0, 0.0, 0.0), (0.0, 0.0, 0.0)), 'stop'),
    (((-0.0, 0.0, 0.0), (0.0, 0.0, -0.0)), 'stop'),
    (((0.0, 0.0, 0.0), (0.0, 0.0, 0.3)), 'stop'),              # a turn on the spot
    (((-1.2, 0.01, 0.0), (0.0, 0.0, 0.05)), 'reversing'),
    (((-1e-9, 0.0, 0.0), (0.0, 0.0, 0.0)), 'reversing'),
])
def test_stop_and_reverse_pass_unchanged_bit_for_bit(command, why):
    linear, angular = command
    previous = filter_command((2.0, 0, 0), (0, 0, 0), OUT, 0, 50 * MS, 0.5, limits=UNBOUNDED)
    f = filter_command(linear, angular, OUT, 0, 100 * MS, 0.5, previous=previous)
    assert f.forwarded and not f.filtering and f.added_yaw_rate == 0.0
    assert same_bits(f.linear + f.angular, linear + angular)
    assert why in f.reason
    status = command_filter_status(NAME, 'hw', f, 100 * MS, 0.5)
    assert status.level is Level.OK and status.message == f'passing through: {f.reason}'
    # the ramp starts again from zero after it
    nxt = filter_command((2.0, 0, 0), (0, 0, 0), OUT, 0, 150 * MS, 0.5, previous=f,
                         limits=CommandLimits(1.0, 0.1))
    assert nxt.added_yaw_rate == pytest.approx(0.1 * 0.05, abs=1e-15)


@pytest.mark.parametrize('field', range(6))
@pytest.mark.parametrize('bad', [math.nan, math.inf, -math.inf])
def test_a_non_finite_command_is_refused(field, bad):
    values = [2.0, 0.0, 0.0, 0.0, 0.0, 0.1]
    values[field] = bad
    previous = filter_command((2.0, 0, 0), (0, 0, 0.1), OUT, 0, 50 * MS, 0.5, limits=UNBOUNDED)
    f = filter_command(tuple(values[:3]), tuple(values[3:]), OUT, 0, 100 * MS, 0.5,
                       previous=previous)
    assert not f.forwarded and not f.filtering and f.added_yaw_rate == 0.0
    assert f.refused == 1 and f.last_refused_ns == 100 * MS and 'non-finite' in f.reason
    assert f.ramp == previous.ramp          # the ramp goes on from the last forwarded one
    status = command_filter_status(NAME, 'hw', f, 100 * MS, 0.5)
    assert status.level is Level.ERROR and 'refused 1 non-finite' in status.message
    # the next finite command is filtered again; the status stays ERROR for the hold
    ok = filter_command((2.0, 0, 0), (0, 0, 0.1), OUT, 0, 150 * MS, 0.5, previous=f,
                        limits=UNBOUNDED)
    assert ok.forwarded and ok.filtering and ok.refused == 1
    assert command_filter_status(NAME, 'hw', ok, 150 * MS, 0.5,
                                 refusal_hold=1.0).level is Level.ERROR
    later = filter_command((2.0, 0, 0), (0, 0, 0.1), OUT, 0, 1200 * MS, 2.0, previous=ok,
                           limits=UNBOUNDED)
    assert command_filter_status(NAME, 'hw', later, 1200 * MS, 0.5,
                                 refusal_hold=1.0).level is Level.OK


def test_the_added_yaw_rate_is_bounded():
    big = replace(OUT, yaw_rate_correction=0.5)
    f = filter_command((2.0, 0, 0), (0, 0, 0.1), big, 0, 0, 0.5,
                       limits=CommandLimits(0.2, 0.0))
    assert f.added_yaw_rate == 0.2 and f.angular[2] == 0.1 + 0.2 and f.bounded
    f = filter_command((2.0, 0, 0), (0, 0, 0.1), replace(OUT, yaw_rate_correction=-0.5), 0, 0,
                       0.5, limits=CommandLimits(0.2, 0.0))
    assert f.added_yaw_rate == -0.2
    assert CommandLimits().max_added_yaw_rate == 0.2        # the table's default


def test_a_speed_step_is_ramped_not_jumped():
    """V kappa_c steps 48x (0.05 -> 2.4 m/s): the added yaw rate grows 0.005 per 50 ms."""
    limits = CommandLimits(0.2, 0.1)
    kappa = 0.02
    f = None
    t = 0
    for _ in range(40):                      # 2 s at 0.05 m/s: settled at 0.001
        t += 50 * MS
        f = filter_command((0.05, 0, 0), (0, 0, 0), replace(OUT, yaw_rate_correction=0.05 *
                                                            kappa), 0, t, 10.0, previous=f,
                           limits=limits)
    assert f.added_yaw_rate == pytest.approx(0.001, rel=1e-12)
    added = []
    for _ in range(12):
        t += 50 * MS
        f = filter_command((2.4, 0, 0), (0, 0, 0), replace(OUT, yaw_rate_correction=2.4 *
                                                           kappa), 0, t, 10.0, previous=f,
                           limits=limits)
        added.append(f.added_yaw_rate)
    expected = [min(0.001 + 0.005 * (k + 1), 0.048) for k in range(12)]
    assert added == pytest.approx(expected, abs=1e-12)
    assert added[-1] == pytest.approx(0.048) and not f.bounded
    # towards zero at once (withdrawing is never delayed); through zero ramped again
    t += 50 * MS
    f = filter_command((2.4, 0, 0), (0, 0, 0), replace(OUT, yaw_rate_correction=0.01), 0, t,
                       10.0, previous=f, limits=limits)
    assert f.added_yaw_rate == 0.01 and not f.bounded
    t += 50 * MS
    f = filter_command((2.4, 0, 0), (0, 0, 0), replace(OUT, yaw_rate_correction=-0.03), 0, t,
                       10.0, previous=f, limits=limits)
    assert f.added_yaw_rate == pytest.approx(-0.005, abs=1e-15) and f.bounded


def test_the_ramp_restarts_from_zero():
    limits = CommandLimits(0.2, 0.1)
    assert ramped(0.05, None, 10 * MS, limits) == 0.0                  # the first command
    assert ramped(0.05, (20 * MS, 0.04), 10 * MS, limits) == 0.0       # the clock went back
    assert ramped(0.05, (0, 0.04), 50 * MS, limits) == pytest.approx(0.045)
    assert ramped(0.05, (0, 0.04), 50 * MS, CommandLimits(0.2, 0.0)) == 0.05   # no ramp
    # a long gap: the last added value is no base (it restarts at zero, dt = 0)
    assert ramped(0.05, (0, 0.04), 10_000 * MS, CommandLimits(0.2, 0.1, max_gap=0.5)) == 0.0


# -- over DDS ----------------------------------------------------------------------------
class Rig(ProbeRig):
    """The node (command filter twist, bare arithmetic first), a probe tracker + sensors."""

    def __init__(self):
        params = slip_parameters({
            'command_filter.type': 'twist', 'diagnostics.period': 0.2,
            'timeout.wrench': 1.0, 'timeout.odom': 2.0, 'cycle.rate': 50.0,
            'limits.curvature_rate': 0.0, 'limits.steering_angle_rate': 0.0,
            'adaptation.enabled': False, 'command_filter.max_added_yaw_rate': 10.0,
            'command_filter.added_yaw_rate_rate': 0.0})
        super().__init__(DOMAIN, lambda context: SlipNode(
            context=context, parameter_overrides=params,
            cli_args=['--ros-args', '-r', f'__node:={NAME}']), probe_name='tracker')
        self.curvatures = []
        self.probe.create_subscription(Float64, f'/{NAME}/curvature_correction',
                                       lambda m: self.curvatures.append(m.data), self.reliable)
        self.diagnostics = self.listen(DiagnosticArray, '/diagnostics')
        self.status = self.listen(DiagnosticArray, f'/{NAME}/correction_status')
        self.wait_connected('/cmd_vel_out', f'/{NAME}/curvature_correction', '/diagnostics')

    def filter_status(self, msg):
        return next((s for s in msg.status if s.name == f'{NAME}: command filter'), None)

    def next_filter_status(self, **kw):
        """The command filter's status of a /diagnostics message published from now on."""
        count = len(self.diagnostics)
        self.spin_until(lambda: len(self.diagnostics) > count, what='/diagnostics', **kw)
        return self.filter_status(self.diagnostics[-1])

    def settle_valid(self):
        self.spin_until(lambda: self.node.last_output is not None and
                        self.node.last_output.valid, sensors=True, what='a valid cycle')

    def echoed(self):
        """Commands sent and their outs, matched by linear.y (the command's index)."""
        self.drain([self.node.pub_cmd], (self.out,))
        return {int(o.linear.y): o for o in self.out}


@pytest.fixture(scope='module')
def rig():
    r = Rig()
    yield r
    r.close()


def test_the_filter_adds_the_feedforward_and_passes_through_on_a_fault(rig):
    r = rig
    # no command yet: STALE; every status named after the node
    r.spin_until(lambda: r.diagnostics and r.filter_status(r.diagnostics[-1]) is not None,
                 what='the command filter status')
    first = r.diagnostics[-1]
    assert r.filter_status(first).level == DiagnosticStatus.STALE
    assert r.filter_status(first).message == 'no command'
    assert {s.name for s in first.status} >= {f'{NAME}: inputs', f'{NAME}: correction'}
    assert not any(s.name.startswith('plow_slip:') for s in first.status)

    # valid wrench and odometry, then the tracker at ~20 Hz
    r.settle_valid()
    r.spin_until(lambda: len(r.out) >= 30, sensors=True, commands=True, what='30 commands')
    r.drain([r.node.pub_cmd], (r.out,))
    assert r.status and r.status[-1].status[0].name == NAME
    assert [o.linear.y for o in r.out] == [s.linear.y for s in r.sent]   # one out each, in order
    for sent, out in zip(r.sent, r.out):
        assert out.linear.x == sent.linear.x == SPEED    # the speed untouched
        assert (out.linear.y, out.linear.z, out.angular.x, out.angular.y) == \
            (sent.linear.y, sent.linear.z, sent.angular.x, sent.angular.y)
    # V x curvature_correction of a published cycle (the cycle's message may come later)
    added = [out.angular.z - sent.angular.z for sent, out in zip(r.sent, r.out)]
    assert all(a != 0.0 for a in added)
    r.spin_until(lambda: all(min(abs(a - SPEED * c) for c in r.curvatures) < 1e-12
                             for a in added), sensors=True, what='the cycles of the commands')
    st = r.next_filter_status(sensors=True, commands=True)
    assert st.level == DiagnosticStatus.OK and st.message == 'filtering'

    # the wrench stops: the watchdog faults the correction, it holds and fades (fail soft),
    # then commands pass through exactly
    r.spin_until(lambda: r.node.last_output.failsoft == 'zero', commands=True,
                 what='the correction faded to zero')
    start = len(r.sent)                  # sent from now on: processed after the fade
    r.spin_until(lambda: len(r.out) >= start + 10, commands=True, what='10 commands')
    r.drain([r.node.pub_cmd], (r.out,))
    for sent, out in zip(r.sent[start:], r.out[start:]):
        assert same_bits(as_tuple(out), as_tuple(sent))
    st = r.next_filter_status()
    assert st.level == DiagnosticStatus.WARN and st.message.startswith('passing through: ')
    assert 'wrench' in st.message
    r.spin_until(lambda: r.status[-1].status[0].level == DiagnosticStatus.ERROR,
                 what='correction_status ERROR')
    assert 'wrench' in r.status[-1].status[0].message


def test_stop_reverse_and_non_finite_commands_over_dds(rig):
    r = rig
    r.settle_valid()
    r.spin_until(lambda: r.node.last_command is not None and r.node.last_command.filtering,
                 sensors=True, commands=True, what='a filtered command')
    r.echoed()
    start = len(r.sent)
    cases = [(0.0, 0.0), (-1.5, 0.05), (SPEED, math.nan), (math.inf, 0.0), (SPEED, 0.02),
             (0.0, -0.0), (-math.inf, 0.1), (-0.7, 0.0), (SPEED, 0.01)]
    done = {}
    for vx, wz in cases:
        r.spin_until(lambda: r.node.last_output.valid, sensors=True, what='a valid cycle')
        r.send_command(vx, wz)
        k = len(r.sent) - 1
        r.spin_until(lambda: r.node.last_command.linear[1] == k, sensors=True,
                     what='the command at the node')
        done[k] = r.node.last_command
    st = r.next_filter_status(sensors=True)
    assert st.level == DiagnosticStatus.ERROR and 'refused 3 non-finite' in st.message
    outs = r.echoed()
    for k, (vx, wz) in enumerate(cases, start=start):
        sent, f = r.sent[k], done[k]
        if not (math.isfinite(vx) and math.isfinite(wz)):
            assert k not in outs and not f.forwarded    # refused: never forwarded
        elif vx <= 0.0:
            assert same_bits(as_tuple(outs[k]), as_tuple(sent))   # unchanged, bit for bit
            assert not f.filtering and ('stop' in f.reason or 'revers' in f.reason)
        else:
            assert f.filtering and outs[k].angular.z == sent.angular.z + f.added_yaw_rate
            assert f.added_yaw_rate != 0.0                        # the feed-forward added
    assert [k for k in sorted(outs) if k >= start] == [
        k for k, (vx, wz) in enumerate(cases, start=start)
        if math.isfinite(vx) and math.isfinite(wz)]
    # the filter is OK again once the hold is over
    r.spin_until(lambda: r.filter_status(r.diagnostics[-1]).level == DiagnosticStatus.OK,
                 sensors=True, commands=True, what='the command filter OK again')


def test_a_speed_step_is_ramped_over_dds(rig):
    """Odometry 0.05 -> 2.4 m/s: each command adds at most rate x (its out - the last sent)."""
    r = rig
    rate = 0.1
    r.node.set_parameters([Parameter('command_filter.added_yaw_rate_rate', value=rate),
                           Parameter('command_filter.max_added_yaw_rate', value=0.2)])
    clock = r.probe.get_clock()
    sent_at, got_at = {}, {}

    def step(speed, n, settled=False):
        r.speed = speed
        for i in range(n):
            if settled and i >= 2 and not r.node.last_command.bounded:
                return                       # the ramp is over: the full value added
            r.spin_until(lambda: r.node.last_output is not None and r.node.last_output.valid
                         and r.node.last_output.speed == pytest.approx(speed, rel=0.05),
                         sensors=True, what=f'a cycle at {speed} m/s')
            sent_at[len(r.sent)] = clock.now().nanoseconds
            r.send_command(speed, 0.0)
            k = len(r.sent) - 1
            r.spin_until(lambda: any(int(o.linear.y) == k for o in r.out[-5:]),
                         sensors=True, what='the command back')
            got_at[k] = clock.now().nanoseconds
    try:
        step(0.05, 15)
        first = len(r.sent)
        step(2.4, 500, settled=True)
    finally:
        r.speed = SPEED
    outs = r.echoed()
    added = {k: outs[k].angular.z - r.sent[k].angular.z for k in range(first - 1, len(r.sent))}
    assert abs(added[first - 1]) < 0.01     # 0.05 m/s x kappa_c
    last = added[len(r.sent) - 1]            # 2.4 m/s: the full value, reached after the ramp
    assert abs(last) > 10 * abs(added[first - 1]) and not r.node.last_command.bounded
    for k in range(first, len(r.sent)):
        grow = abs(added[k]) - abs(added[k - 1])
        assert grow <= rate * (got_at[k] - sent_at[k - 1]) / 1e9 + 1e-12, (k, added)
        assert abs(added[k]) <= 0.2
    r.node.set_parameters([Parameter('command_filter.added_yaw_rate_rate', value=0.0),
                           Parameter('command_filter.max_added_yaw_rate', value=10.0)])


def test_nothing_is_republished_without_a_command(rig):
    """The filter forwards on receipt only: cycles and timers go on, no out without an in."""
    r = rig
    r.settle_valid()
    outs = r.echoed()
    count = len(r.out)
    assert sorted(outs) == [k for k, t in enumerate(r.sent)
                            if all(math.isfinite(v) for v in as_tuple(t))]
    done = r.node.processor.last_cycle_ns
    r.spin_until(lambda: r.node.processor.last_cycle_ns >= done + 500 * MS, sensors=True,
                 what='0.5 s of cycles')
    r.drain([r.node.pub_cmd], (r.out,))
    assert len(r.out) == count
