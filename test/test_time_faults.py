"""Faults of time and state (issue 23) in the pipeline: known answers, no ROS.

The clock jumping back, the ROS clock standing still while the steady clock runs, the
time-outs on both clocks, the poisoned estimate, a reversing tractor, non-normalised stamps.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from plow_slip_ros.model.estimator import Estimate, EstimateStatus
from plow_slip_ros.pipeline.config import load_params
from plow_slip_ros.pipeline.decoders import SampleDecoder
from plow_slip_ros.pipeline.inputs import InputStatus, RejectReason, WrenchSample
from plow_slip_ros.pipeline.ports import WRENCH_TYPE
from plow_slip_ros.pipeline.processor import SlipProcessor
from plow_slip_ros.pipeline.records import NS, FaultReason, Level, SolverStatus
from plow_slip_ros.pipeline.settings import Settings

CONFIG = Path(__file__).resolve().parent.parent / 'config'
T0 = 1000 * NS     # [ns]
DT = 10_000_000    # [ns] 100 Hz
DRAFT = 12000.0    # [N]
Q0 = (0.0, 0.0, 0.0, 1.0)
JOINT = 'front_steering_joint'
SETTINGS = Settings(adaptation_enabled=False, visualization_rate=0.0, wrench_sensor_y=-0.3,
                    feedforward='first_order')


@pytest.fixture(scope='module')
def params():
    """The wheeled preset with equal soils and no roll: only the hitch offset turns it."""
    p = load_params(CONFIG / 'wheeled.yaml')
    left = {k: v for k, v in p.to_flat().items() if k.startswith('soil.left.')}
    return p.replace(**{k.replace('left', 'right'): v for k, v in left.items()},
                     **{'field.roll': 0.0})


def inputs(proc, now, *, stamp=None, speed=2.0, wrench=True, odom=True, steady=None):
    """Odometry and a wrench stamped ``stamp`` (default ``now``), received at ``now``.

    ``steady``: the steady clock [ns] told to the processor first. Returns the cycle
    output of the wrench's feed, if one ran.
    """
    stamp = now if stamp is None else stamp
    if steady is not None:
        proc.set_steady_clock(steady)
    out = None
    if odom:
        out = proc.feed(_odom(stamp, speed), now) or out
    if wrench:
        out = proc.feed(WrenchSample(stamp, 'hitch', (-DRAFT, 0.0, 0.0), (0.0, 0.0, 0.0)),
                        now) or out
    return out


def _odom(stamp, speed=2.0, wz=0.0):
    from plow_slip_ros.pipeline.inputs import OdomSample
    return OdomSample(stamp, 'odom', 'base_link', 1.0, 2.0, Q0, speed, 0.0, wz)


def record(records, task):
    return next(r for r in records if r.name == f'plow_slip: {task}')


def run_valid(proc, start_ns, n, *, steady0=None):
    """n steps of 10 ms from ``start_ns`` (steady clock in step if ``steady0``); last output."""
    last = None
    for i in range(n):
        now = start_ns + i * DT
        out = inputs(proc, now, steady=None if steady0 is None else steady0 + i * DT)
        last = out or last
        tick = proc.tick(now)
        last = tick or last
    return last


# -- 1. the clock jumps back ---------------------------------------------------------------
def test_clock_jump_back_restarts_on_the_new_time_base(params):
    proc = SlipProcessor(params, SETTINGS)
    before = run_valid(proc, T0, 200)
    assert before.valid and before.curvature_correction > 1e-3
    back = T0 - 10 * NS     # the bag loops: the clock goes back 11.99 s from T0 + 1.99 s
    t1 = back
    # the first message on the new time base: a zero cycle at once, never the old correction
    out = proc.feed(_odom(t1), t1)
    assert out is not None and not out.valid
    assert out.failsoft == 'zero' and out.curvature_correction == 0.0
    assert out.yaw_rate_correction == 0.0 and out.heading_offset == 0.0
    assert out.fault.startswith('time jumped back 11.990 s (clock)'), out.fault
    assert proc.time_jumps == 1
    # the samples of the new time base are accepted: not 'out of order', no negative age
    odom = proc.inputs['odom']
    assert odom.stamp_ns == t1 and odom.rejection is None
    assert proc.inputs['wrench'].stamp_ns is None
    assert all(inp.age(t1) is None or inp.age(t1) >= 0.0 for inp in proc.inputs.values())
    records = proc.diagnostics(t1)
    clock = record(records, 'clock')
    assert clock.level is Level.WARN and clock.message.startswith('time jumped back 11.990 s')
    assert record(records, 'correction').level is not Level.OK
    # recovery on the new time base within one time-out (it ramps from zero)
    outs = []
    for i in range(0, 100):
        now = t1 + i * DT
        o = inputs(proc, now, odom=i > 0)
        if o is not None:
            outs.append((now, o))
    first_valid = next(t for t, o in outs if o.valid)
    assert (first_valid - t1) / NS <= SETTINGS.timeout_wrench
    assert outs[-1][1].valid and outs[-1][1].curvature_correction > 0.0
    # for a while the clock status says so, then OK
    assert record(proc.diagnostics(t1 + NS), 'clock').level is Level.WARN
    assert record(proc.diagnostics(t1 + 6 * NS), 'clock').level is Level.OK


def test_a_small_step_back_is_no_jump(params):
    """Within time.jump_back_tolerance the old rules hold: a stale copy, no restart."""
    proc = SlipProcessor(params, SETTINGS)
    assert run_valid(proc, T0, 100).valid
    now = T0 + 100 * DT
    assert not proc.on_wrench(now - 3 * NS // 10, 'hitch', -DRAFT, 0, 0, 0, 0, 0,
                              received_ns=now)
    assert proc.time_jumps == 0
    assert proc.inputs['wrench'].last_discard.reason is RejectReason.STAMP_OUT_OF_ORDER


def test_stamps_jumping_back_on_a_steady_clock_restart_after_three(params):
    """The node clock runs on, one input's stamps jump back: a restart after JUMP_CONFIRM."""
    from plow_slip_ros.pipeline.timebase import JUMP_CONFIRM
    s = Settings(adaptation_enabled=False, visualization_rate=0.0, input_max_future=1e3)
    proc = SlipProcessor(params, s)
    assert run_valid(proc, T0, 100).valid
    now = T0 + 100 * DT
    for k in range(JUMP_CONFIRM - 1):        # one or two stray old stamps: stale copies
        assert not proc.on_wrench(now - 5 * NS + k * DT, 'hitch', -DRAFT, 0, 0, 0, 0, 0,
                                  received_ns=now + k * DT)
        assert proc.time_jumps == 0
    k = JUMP_CONFIRM - 1
    assert proc.on_wrench(now - 5 * NS + k * DT, 'hitch', -DRAFT, 0, 0, 0, 0, 0,
                          received_ns=now + k * DT)
    assert proc.time_jumps == 1 and proc.clock.jump.cause == 'wrench stamps'


# -- 2. the ROS clock stops ----------------------------------------------------------------
def test_a_stopped_clock_withdraws_the_correction_through_the_fade(params):
    s = SETTINGS
    proc = SlipProcessor(params, s)
    steady0 = 5 * NS
    last = run_valid(proc, T0, 200, steady0=steady0)
    assert last.valid and last.curvature_correction > 1e-3
    frozen = T0 + 199 * DT                  # ROS time stands still from here
    held = last.curvature_correction
    outs = []
    for k in range(1, 400):                 # 4 s on the steady clock, inputs keep coming
        steady = steady0 + 199 * DT + k * DT
        proc.set_steady_clock(steady)
        # stamps from the sensors' own clock run on (within input.max_future at first)
        proc.feed(_odom(frozen + k * DT), frozen)
        out = proc.guard(frozen)
        if out is not None:
            outs.append((steady, out))
    assert outs, 'the guard never ran a cycle'
    stop = s.time_clock_stop_timeout
    faults = [(t, o) for t, o in outs if not o.valid]
    assert all(o.curvature_correction <= held for _, o in outs)
    # withdrawn: zero by the stop time-out + the hold + the fade, measured on the steady clock
    fade = max(held / s.limits_curvature_rate, abs(last.steering_angle_correction)
               / s.limits_steering_angle_rate, s.failsoft_fade_time)
    zero = next(t for t, o in faults if o.failsoft == 'zero')
    assert (zero - (steady0 + 199 * DT)) / NS <= stop + s.failsoft_hold_time + fade + 0.02
    assert {o.failsoft for _, o in faults} >= {'fading', 'zero'}
    clock = record(proc.diagnostics(frozen), 'clock')
    assert clock.level is Level.ERROR and clock.message.startswith('clock stopped')
    assert record(proc.diagnostics(frozen), 'correction').level is not Level.OK
    assert not proc.correction_fresh(frozen)


def test_an_input_silent_on_the_steady_clock_is_stale(params):
    """ROS time runs at a tenth of real time: the steady clock ends the correction."""
    proc = SlipProcessor(params, SETTINGS)
    steady0 = 5 * NS
    assert run_valid(proc, T0, 100, steady0=steady0).valid
    ros = T0 + 99 * DT
    steady = steady0 + 99 * DT
    proc.set_steady_clock(steady + 50_000_000)       # 50 ms later on the steady clock
    assert proc.correction_fresh(ros + 5_000_000)   # 5 ms of ROS time
    proc.set_steady_clock(steady + 110_000_000)      # 110 ms: beyond timeout.odom (0.1 s)
    assert not proc.correction_fresh(ros + 11_000_000)
    out = proc.guard(ros + 11_000_000)
    assert out is not None and not out.valid and out.fault_reason is FaultReason.INPUT_STALE
    assert out.fault == 'odom stale on the steady clock (0.110 s old)'


# -- 3. never longer than the time-out ----------------------------------------------------
def test_the_correction_expires_at_its_timeout_not_at_the_watchdog(params):
    """Wrench and odometry stop together: invalid at the odometry's 0.1 s, not 0.5 s later."""
    s = Settings(adaptation_enabled=False, visualization_rate=0.0, wrench_sensor_y=-0.3,
                 cycle_rate=20.0)
    proc = SlipProcessor(params, s)
    assert run_valid(proc, T0, 200).valid
    last_input = T0 + 199 * DT
    period = proc.cycle_period_ns
    outs = []
    for k in range(1, 60):                    # the cycle timer ticks on, nothing comes
        now = last_input + k * period
        assert proc.correction_fresh(now) == (now - last_input <= 0.1 * NS)
        out = proc.tick(now)
        if out is not None:
            outs.append((now, out))
    first = outs[0]
    assert not first[1].valid and first[0] - last_input <= 0.1 * NS + period
    # fail-soft: hold + fade end by last input + timeout + hold + fade
    held = [o for _, o in outs if o.failsoft == 'holding']
    assert held and all(o.valid is False for o in held)
    end_hold = max(t for t, o in outs if o.failsoft == 'holding')
    assert (end_hold - last_input) / NS <= s.timeout_odom + s.failsoft_hold_time + 1e-9
    zero = next(t for t, o in outs if o.failsoft == 'zero')
    c0 = held[0]
    fade = max(abs(c0.curvature_correction) / s.limits_curvature_rate,
               abs(c0.steering_angle_correction) / s.limits_steering_angle_rate,
               s.failsoft_fade_time)
    assert (zero - last_input) / NS <= s.timeout_odom + s.failsoft_hold_time + fade + \
        period / NS + 1e-9


def test_future_stamped_odometry_does_not_stretch_the_correction(params):
    """Odometry stamped 0.45 s ahead (input.max_future 0.5 s): invalid 0.1 s after it came."""
    proc = SlipProcessor(params, SETTINGS)
    assert run_valid(proc, T0, 100).valid
    now = T0 + 100 * DT
    ahead = 45 * NS // 100
    assert proc.feed(_odom(now + ahead), now) is None
    proc.feed(WrenchSample(now, 'hitch', (-DRAFT, 0.0, 0.0), (0.0, 0.0, 0.0)), now)
    assert proc.correction_fresh(now + NS // 10)
    assert not proc.correction_fresh(now + NS // 10 + 1)
    assert proc.tick(now + NS // 10 + DT).valid is False


# -- 4. the estimate cannot latch ---------------------------------------------------------
def adaptive(**extra):
    """The wheeled preset as shipped (its soils differ, it has a roll), adaptation on."""
    s = Settings(visualization_rate=0.0, steering_joint=JOINT, **extra)
    return SlipProcessor(load_params(CONFIG / 'wheeled.yaml'), s)


def step(proc, i, steer, *, fx=-18000.0, wz=0.0):
    """One 100 Hz step of odometry, joint states and wrench; the cycle's output."""
    now = T0 + i * DT
    proc.on_odom(now, 'odom', 'base_link', 0.0, 0.0, *Q0, 2.0, 0.0, wz, received_ns=now)
    proc.on_joint_state(now, [JOINT], [steer], received_ns=now)
    proc.on_wrench(now, 'hitch', fx, 0.0, 0.0, 0.0, 0.0, 0.0, received_ns=now)
    return proc.cycle(now, with_diagnostics=True)


def test_a_poisoned_estimate_reopens_and_the_correction_returns(params):
    """The estimate at the bound where the solve fails (the attack's latch): re-opened."""
    proc = adaptive()
    for i in range(100):
        assert step(proc, i, 0.0).valid
    est = proc.estimator
    g, b = est._scale                                   # G, G B / 2
    est.estimate = Estimate(-0.26 * g, -0.5 * b, est.estimate.covariance,   # the attack's
                            status=EstimateStatus.UPDATED)
    load_state = proc.model.solve(proc._load(), bias=est.estimate.bias,
                                  steering_angle=0.0)
    assert not load_state.success                       # the latch: no solve at the estimate
    out = step(proc, 100, 0.0)
    assert out.valid and out.solver_status is SolverStatus.OK
    assert est.reopens == 1 and est.last_reopen.reason.startswith('re-opened: the solve failed')
    assert abs(est.estimate.force) < 0.05 * g and abs(est.estimate.moment) < 0.05 * b
    adaptation = record(out.diagnostics, 'adaptation')
    assert adaptation.level is Level.WARN and adaptation.message.startswith('re-opened')
    for i in range(101, 400):
        assert step(proc, i, 0.0).valid
    assert record(step(proc, 1200, 0.0).diagnostics, 'adaptation').level is Level.OK


def test_poisoning_input_reopens_and_recovers_without_the_gate(params):
    """3 s of 0.3 rad steering, straight odometry, gate off: valid again within 3 s."""
    proc = adaptive(adaptation_max_curvature_error=10.0)
    for i in range(100):
        step(proc, i, 0.0)
    for i in range(100, 400):
        step(proc, i, 0.3)
    outs = [step(proc, i, 0.0) for i in range(400, 700)]
    first = next(k for k, o in enumerate(outs) if o.valid)
    assert first * DT / NS <= 3.0
    assert all(o.valid for o in outs[first + 100:])
    assert proc.estimator.reopens >= 1


def test_the_consistency_gate_keeps_the_estimate(params):
    """The same input with the default gate: the estimator does not move, and says why."""
    proc = adaptive()
    for i in range(100):
        step(proc, i, 0.0)
    before = proc.estimator.estimate
    for i in range(100, 400):
        out = step(proc, i, 0.3)
        assert out.valid
    est = proc.estimator.estimate
    assert (est.force, est.moment) == (before.force, before.moment)
    assert est.status is EstimateStatus.INCONSISTENT
    assert 'yaw rate inconsistent with the control' in est.reason
    adaptation = record(out.diagnostics, 'adaptation')
    assert adaptation.level is Level.WARN and 'inconsistent' in adaptation.message
    # a control beyond its range (0.7 rad) is not taken either
    assert proc.estimator.consistency(2.0, 0.0, 0.8).startswith('control 0.800 beyond')
    assert proc.estimator.consistency(2.0, 2.0 * np.tan(0.1) / 2.45, 0.1) == ''


# -- 5. small ones -------------------------------------------------------------------------
def test_a_reversing_tractor_gets_no_correction(params):
    proc = SlipProcessor(params, SETTINGS)
    assert run_valid(proc, T0, 200).valid
    outs = []
    for i in range(200, 400):
        now = T0 + i * DT
        o = inputs(proc, now, speed=-1.0)
        if o is not None:
            outs.append(o)
    assert all(not o.valid and o.fault_reason is FaultReason.REVERSING for o in outs)
    assert outs[0].fault == 'reversing (v_x -1.00 m/s): no correction backwards'
    assert outs[-1].failsoft == 'zero' and outs[-1].curvature_correction == 0.0
    assert outs[-1].yaw_rate_correction == 0.0
    assert record(proc.diagnostics(T0 + 400 * DT), 'correction').message.startswith(
        'zero: reversing')
    # standstill (0) and forward are not reversing
    o = None
    for i in range(400, 700):
        o = inputs(proc, T0 + i * DT, speed=0.0) or o
    assert o.fault_reason is not FaultReason.REVERSING


@pytest.mark.parametrize('sec, nanosec, why', [
    (8, 4_000_000_000, 'stamp nanosec 4000000000 is not in [0, 1e9)'),
    (8, 1_000_000_000, 'stamp nanosec 1000000000 is not in [0, 1e9)'),
    (-3, 0, 'stamp sec -3 is negative')])
def test_non_normalised_stamps_are_rejected_by_the_decoder_path(params, sec, nanosec, why):
    ts = get_typestore(Stores.ROS2_JAZZY)
    m = ts.types
    msg = m['geometry_msgs/msg/WrenchStamped'](
        m['std_msgs/msg/Header'](m['builtin_interfaces/msg/Time'](sec, nanosec), 'hitch'),
        m['geometry_msgs/msg/Wrench'](m['geometry_msgs/msg/Vector3'](-DRAFT, 0.0, 0.0),
                                      m['geometry_msgs/msg/Vector3'](0.0, 0.0, 0.0)))
    data = bytes(ts.serialize_cdr(msg, WRENCH_TYPE))
    sample = SampleDecoder()(WRENCH_TYPE, data)
    assert sample.stamp_rejection is not None and str(sample.stamp_rejection) == why
    proc = SlipProcessor(params, SETTINGS)
    assert proc.feed(_odom(9 * NS), 9 * NS) is None
    out = proc.feed(sample, 9 * NS)
    assert out is None or not out.valid
    wrench = proc.inputs['wrench']
    assert wrench.accepted == 0 and wrench.discarded == 1
    assert wrench.last_discard.reason is RejectReason.STAMP_NOT_NORMALISED
    assert wrench.status(9 * NS, 0.5) is InputStatus.REJECTED
    good = ts.serialize_cdr(type(msg)(type(msg.header)(
        m['builtin_interfaces/msg/Time'](8, 999_999_999), 'hitch'), msg.wrench), WRENCH_TYPE)
    assert SampleDecoder()(WRENCH_TYPE, bytes(good)).stamp_rejection is None
