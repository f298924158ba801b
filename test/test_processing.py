"""Tests of the ROS-free per-cycle layer (no rclpy import here)."""
import math
from dataclasses import replace
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings as hsettings, strategies as st

from plow_slip_ros.errors import ParameterError
from plow_slip_ros.pipeline.config import load_params
from plow_slip_ros.pipeline.inputs import OdomSample, RejectReason, WrenchSample
from plow_slip_ros.pipeline.records import (
    LARGE, NS, SLIP_FIELDS, FaultReason, FeedforwardMode, Level, SolverStatus)
from plow_slip_ros.pipeline.settings import Settings
from plow_slip_ros.pipeline.processor import SlipProcessor


CONFIG = Path(__file__).resolve().parent.parent / 'config'
T0 = 100 * NS  # [ns]
DT = 10_000_000  # [ns] 100 Hz
DRAFT = 12000.0  # [N]
Q0 = (0.0, 0.0, 0.0, 1.0)  # the identity orientation (x, y, z, w)


@pytest.fixture(scope='module')
def wheeled():
    return load_params(CONFIG / 'wheeled.yaml')


@pytest.fixture(scope='module')
def symmetric(wheeled):
    """The wheeled preset with equal soils and no roll: only the hitch offset turns it."""
    left = {k: v for k, v in wheeled.to_flat().items() if k.startswith('soil.left.')}
    return wheeled.replace(**{k.replace('left', 'right'): v for k, v in left.items()},
                           **{'field.roll': 0.0})


def feed(proc, n, *, start=0, fx=-DRAFT, fy=0.0, tz=0.0, speed=2.0, frame='hitch',
         steering=None):
    """Run n cycles at 100 Hz of wrench plus odometry at 50 Hz; returns the last output.

    ``steering``: also joint states at 50 Hz with this measured control.
    """
    out = None
    for i in range(start, start + n):
        now = T0 + i * DT
        if i % 2 == 0:
            proc.on_odom(now, 'odom', 'base_link', 1.0, 2.0, *Q0, speed, 0.0, 0.0,
                         received_ns=now)
            if steering is not None:
                proc.on_joint_state(now, [proc.settings.steering_joint], [steering],
                                    received_ns=now)
        proc.on_wrench(now, frame, fx, fy, 0.0, 0.0, 0.0, tz, received_ns=now)
        out = proc.cycle(now, with_diagnostics=True)
    return out


#: The feed's odometry carries no yaw rate, so adaptation would (rightly) learn a bias that
#: cancels the model's turn; tests of the model-based correction run without it.
MODEL_ONLY = Settings(adaptation_enabled=False)


def unlimited(**kw):
    kw.setdefault("visualization_rate", 0.0)  # a path and markers every cycle
    kw.setdefault("adaptation_enabled", False)  # the model alone (the feed has no yaw rate)
    return Settings(limits_curvature_rate=0.0, limits_steering_angle_rate=0.0, **kw)


def level(out, task):
    return next(d.level for d in out.diagnostics if d.name == f'plow_slip: {task}')


def assert_zero(out):
    """A fault cycle: zero, or held / faded by the fail soft (tested in test_failsoft.py)."""
    assert not out.valid and out.fault
    assert out.failsoft in ('holding', 'fading', 'zero')
    if out.failsoft == 'zero':
        assert out.curvature_correction == 0.0
        assert out.steering_angle_correction == 0.0
        assert out.yaw_rate_correction == 0.0
        assert out.lateral_velocity_correction == 0.0
    assert out.path is None
    assert all(math.isfinite(v) for v in out.slip_array)


def test_no_rclpy_import():
    code = 'import sys, plow_slip_ros.pipeline.processor; sys.exit("rclpy" in sys.modules)'
    assert subprocess.run([sys.executable, '-c', code]).returncode == 0


@pytest.mark.parametrize('y_k, sign', [(-0.3, -1.0), (0.3, 1.0)])
def test_offset_draft_signs(symmetric, y_k, sign):
    """A draft right of C (y_K < 0) turns the tractor right: kappa < 0, correction > 0."""
    proc = SlipProcessor(symmetric, unlimited(wrench_sensor_y=y_k, feedforward='first_order'))
    out = feed(proc, 20)
    assert out.valid and out.solver_status is SolverStatus.OK
    kappa = out.slip.kappa
    assert math.copysign(1.0, kappa) == sign and abs(kappa) > 1e-4
    assert out.curvature_correction == pytest.approx(-kappa)
    assert out.yaw_rate_correction == pytest.approx(-2.0 * kappa)
    assert math.copysign(1.0, out.yaw_rate_correction) == -sign
    assert out.speed == 2.0
    assert out.lateral_velocity_correction == pytest.approx(-2.0 * math.sin(out.slip.psi))
    wheelbase = symmetric.wheels.wheelbase
    assert out.steering_angle_correction == pytest.approx(-math.atan(wheelbase * kappa))
    # path from the odometry pose (1, 2, 0), bending to the side of the turn
    assert (out.path.x[0], out.path.y[0]) == pytest.approx((1.0, 2.0))
    assert out.path.s[-1] == pytest.approx(30.0)
    assert math.copysign(1.0, out.path.y[-1] - 2.0) == sign
    assert out.path.y[-1] - 2.0 == pytest.approx(kappa * 30.0 ** 2 / 2, rel=0.05, abs=0.05)
    assert out.stamp_ns == T0 + 19 * DT


def test_centred_draft_straight_on_symmetric_tractor(symmetric):
    out = feed(SlipProcessor(symmetric, unlimited()), 5)
    assert abs(out.slip.kappa) < 1e-9
    assert out.slip.rho == LARGE or abs(out.slip.rho) >= 1e8
    assert all(math.isfinite(v) for v in out.slip_array)


def test_exact_feedforward_close_to_first_order(wheeled):
    exact = feed(SlipProcessor(wheeled, unlimited()), 10)
    first = feed(SlipProcessor(wheeled, unlimited(feedforward='first_order')), 10)
    assert exact.feedforward is FeedforwardMode.EXACT
    assert first.feedforward is FeedforwardMode.FIRST_ORDER
    assert exact.steering_angle_correction > 0.0 and first.steering_angle_correction > 0.0
    assert exact.steering_angle_correction == pytest.approx(first.steering_angle_correction,
                                                            rel=0.5)


def test_tracked_has_no_steering_angle():
    settings = unlimited(wrench_sensor_x=-1.6, wrench_sensor_y=-0.36)
    proc = SlipProcessor(load_params(CONFIG / 'tracked.yaml'), settings)
    out = feed(proc, 5, fx=-15000.0)
    assert out.valid and out.steering_angle_correction == 0.0
    assert out.curvature_correction > 0.0 and out.track_speed_ratio_correction != 0.0


def test_wrench_sensor_yaw_rotates_force(symmetric):
    """A sensor yawed by 90 deg sees the draft along -y."""
    a = feed(SlipProcessor(symmetric, unlimited(wrench_sensor_y=-0.3)), 5)
    b = feed(SlipProcessor(symmetric, unlimited(wrench_sensor_y=-0.3,
                                                wrench_sensor_yaw=math.pi / 2)),
             5, fx=0.0, fy=DRAFT)
    assert b.markers.hitch_force == pytest.approx(a.markers.hitch_force, abs=1e-9)
    assert b.slip.kappa == pytest.approx(a.slip.kappa, rel=1e-6)


BAD_WRENCH = {   # case -> (the bad fields, the rejection's reason)
    'nan': (dict(fx=math.nan), RejectReason.NON_FINITE),
    'inf': (dict(tz=math.inf), RejectReason.NON_FINITE),
    'absurd force': (dict(fx=-11 * 4000 * 9.80665), RejectReason.FORCE_LIMIT),
    'absurd torque': (dict(tz=1e7), RejectReason.TORQUE_LIMIT),
    'frame': (dict(frame='base_link'), RejectReason.WRONG_FRAME),
}


@pytest.mark.parametrize('case', BAD_WRENCH)
def test_bad_wrench_gives_zero_then_recovers(wheeled, case):
    proc = SlipProcessor(wheeled, MODEL_ONLY)
    good = feed(proc, 50)
    assert good.valid and good.curvature_correction > 0.0
    fields, reason = BAD_WRENCH[case]
    kw = {'fx': -DRAFT, 'fy': 0.0, 'tz': 0.0, 'frame': 'hitch', **fields}
    now = T0 + 50 * DT
    assert not proc.on_wrench(now, kw['frame'], kw['fx'], kw['fy'], 0.0, 0.0, 0.0, kw['tz'],
                              received_ns=now)
    bad = proc.cycle(now, with_diagnostics=True)
    assert_zero(bad)
    assert bad.fault_reason is FaultReason.INPUT_REJECTED
    assert proc.inputs['wrench'].rejection.reason is reason
    assert level(bad, 'inputs') == Level.WARN
    again = feed(proc, 1, start=51)
    assert again.valid and again.curvature_correction > 0.0
    assert level(again, 'inputs') == Level.WARN  # the discard is recent
    assert 'discarded' in next(d.message for d in again.diagnostics
                               if d.name == 'plow_slip: inputs')


def test_future_wrench_stamp_faults(wheeled):
    proc = SlipProcessor(wheeled, MODEL_ONLY)
    feed(proc, 50)
    now = T0 + 50 * DT
    assert not proc.on_wrench(T0 + 200 * DT, 'hitch', -DRAFT, 0.0, 0.0, 0.0, 0.0, 0.0,
                              received_ns=now)
    out = proc.cycle(now, with_diagnostics=True)
    assert_zero(out)
    assert out.fault_reason is FaultReason.INPUT_REJECTED
    assert proc.inputs['wrench'].rejection.reason is RejectReason.STAMP_IN_FUTURE
    assert feed(proc, 1, start=51).valid  # the future stamp did not block later ones


@pytest.mark.parametrize('case, stamp', [(RejectReason.DUPLICATED_STAMP, 49),
                                         (RejectReason.STAMP_OUT_OF_ORDER, 40)])
def test_stale_wrench_copies_are_counted_not_faulted(wheeled, case, stamp):
    """A copy as old as the newest accepted wrench is rejected; that wrench stays current."""
    proc = SlipProcessor(wheeled, MODEL_ONLY)
    feed(proc, 50)
    now = T0 + 50 * DT
    assert not proc.on_wrench(T0 + stamp * DT, 'hitch', -DRAFT, 0.0, 0.0, 0.0, 0.0, 0.0,
                              received_ns=now)
    assert proc.inputs['wrench'].discarded == 1
    assert proc.inputs['wrench'].last_discard.reason is case
    out = proc.cycle(now, with_diagnostics=True)
    assert out.valid and out.curvature_correction > 0.0
    assert level(out, 'inputs') == Level.WARN    # the discard shows
    # only copies from now on: the newest wrench ages and the output goes to zero
    late = T0 + 50 * DT + 6 * NS // 10
    assert not proc.on_wrench(T0 + 49 * DT, 'hitch', -DRAFT, 0.0, 0.0, 0.0, 0.0, 0.0,
                              received_ns=late)
    stale = proc.cycle(late, with_diagnostics=True)
    assert_zero(stale)
    assert stale.fault_reason is FaultReason.INPUT_STALE and stale.fault.startswith('wrench')


@pytest.mark.parametrize('args, reason', [
    (('odom', 'base_link', 0.0, 0.0, *Q0, math.nan, 0.0, 0.0), RejectReason.NON_FINITE),
    (('map', 'base_link', 0.0, 0.0, *Q0, 2.0, 0.0, 0.0), RejectReason.WRONG_FRAME),
    (('odom', 'base_link', 0.0, 0.0, *Q0, 300.0, 0.0, 0.0), RejectReason.SPEED_LIMIT),
    (('odom', 'base_link', 0.0, 0.0, *Q0, 2.0, 0.0, 50.0), RejectReason.YAW_RATE_LIMIT),
    (('odom', 'base_link', 0.0, 0.0, 0.0, 0.0, math.inf, -math.inf, 2.0, 0.0, 0.0),
     RejectReason.NON_FINITE),
    (('odom', 'base_link', 0.0, 0.0, 0.0, 0.0, 3.0, 3.0, 2.0, 0.0, 0.0),
     RejectReason.QUATERNION_NORM),
    (('odom', 'base_link', 0.0, 0.0, 0.0, 0.0, 0.0, 0.98, 2.0, 0.0, 0.0),
     RejectReason.QUATERNION_NORM),
])
def test_bad_odom(wheeled, args, reason):
    proc = SlipProcessor(wheeled, MODEL_ONLY)
    feed(proc, 20)
    now = T0 + 20 * DT
    assert not proc.on_odom(now, *args, received_ns=now)
    proc.on_wrench(now, 'hitch', -DRAFT, 0.0, 0.0, 0.0, 0.0, 0.0, received_ns=now)
    out = proc.cycle(now, with_diagnostics=True)
    assert_zero(out)
    assert out.fault_reason is FaultReason.INPUT_REJECTED and out.fault.startswith('odom')
    assert proc.inputs['odom'].rejection.reason is reason
    assert out.speed == 0.0


def test_missing_and_stale_inputs(wheeled):
    proc = SlipProcessor(wheeled, MODEL_ONLY)
    first = proc.cycle(T0, with_diagnostics=True)
    assert_zero(first)
    assert first.fault_reason is FaultReason.INPUT_MISSING and first.fault.startswith('wrench')
    assert level(first, 'inputs') == Level.STALE
    assert level(first, 'solver') == Level.STALE
    proc.on_wrench(T0, 'hitch', -DRAFT, 0.0, 0.0, 0.0, 0.0, 0.0, received_ns=T0)
    no_odom = proc.cycle(T0, with_diagnostics=True)
    assert_zero(no_odom)
    assert no_odom.fault_reason is FaultReason.INPUT_MISSING and no_odom.fault.startswith('odom')
    assert feed(proc, 10, start=1).valid
    # the odometry goes silent: stale after 0.1 s
    last = T0 + 10 * DT
    for i in range(11, 40):
        now = T0 + i * DT
        proc.on_wrench(now, 'hitch', -DRAFT, 0.0, 0.0, 0.0, 0.0, 0.0, received_ns=now)
        out = proc.cycle(now, with_diagnostics=True)
        assert out.valid == ((now - last) <= 0.1 * NS)
    assert_zero(out)
    assert out.fault_reason is FaultReason.INPUT_STALE and out.fault.startswith('odom')
    assert level(out, 'inputs') == Level.STALE
    # the wrench goes silent: the watchdog is due after 0.5 s and the cycle is zero
    now = T0 + 39 * DT
    early = proc.tick(now + 4 * DT)   # the watchdog is not due yet: only the fail soft ticks
    assert early is None or early.failsoft in ('holding', 'fading')
    feed(proc, 1, start=40)
    late = proc.cycle(T0 + 40 * DT + 6 * NS // 10, with_diagnostics=True)
    assert_zero(late)
    assert late.fault_reason is FaultReason.INPUT_STALE and late.fault.startswith('wrench')
    # the watchdog ticks a zero cycle once no cycle ran for longer than timeout.wrench
    # (the fail soft's hold ran from the odometry's expiry, 0.1 s after its last sample, so
    # the fade may already have ended on this tick: then the watchdog counts from it)
    base = T0 + 40 * DT + 6 * NS // 10
    early = proc.tick(base + 49 * DT)
    assert early is None or early.failsoft in ('holding', 'fading', 'zero')
    if early is not None:
        base += 49 * DT
    watchdog = proc.tick(base + 51 * DT)
    assert watchdog is not None and watchdog.fault_reason is FaultReason.INPUT_STALE


def test_solver_limit_exceeded(wheeled):
    proc = SlipProcessor(wheeled, MODEL_ONLY)
    assert feed(proc, 5).valid
    out = feed(proc, 30, start=5, fx=-30000.0)  # beyond the friction capacity, below 10 G
    assert_zero(out)
    assert out.solver_status is SolverStatus.LIMIT_EXCEEDED
    assert level(out, 'solver') == Level.ERROR
    assert level(out, 'traction') == Level.ERROR
    assert feed(proc, 200, start=35).valid  # the filter brings the load back


def test_low_traction_margin_warns(wheeled):
    out = feed(SlipProcessor(wheeled, Settings(diagnostics_traction_margin_warn=0.9)), 5)
    assert out.valid and level(out, 'traction') == Level.WARN
    out = feed(SlipProcessor(wheeled, MODEL_ONLY), 5)
    assert level(out, 'traction') == Level.OK


def test_clamping(wheeled):
    out = feed(SlipProcessor(wheeled, unlimited(limits_curvature=0.001,
                                                limits_steering_angle=0.002)), 5)
    assert out.valid and out.clamped
    assert out.curvature_correction == 0.001
    assert out.steering_angle_correction == 0.002
    assert out.yaw_rate_correction == pytest.approx(2.0 * 0.001)
    assert level(out, 'correction') == Level.WARN


def test_rate_limiting(wheeled):
    rate_c, rate_s = 0.05, 0.2
    proc = SlipProcessor(wheeled, Settings(limits_curvature_rate=rate_c,
                                           limits_steering_angle_rate=rate_s,
                                           adaptation_enabled=False))
    target = feed(SlipProcessor(wheeled, unlimited()), 100)
    previous = (0.0, 0.0)
    for i in range(100):
        out = feed(proc, 1, start=i)
        dt = DT / NS if i else 0.0
        assert abs(out.curvature_correction - previous[0]) <= rate_c * dt + 1e-15
        assert abs(out.steering_angle_correction - previous[1]) <= rate_s * dt + 1e-15
        previous = (out.curvature_correction, out.steering_angle_correction)
    assert out.rate_limited or out.curvature_correction == pytest.approx(
        target.curvature_correction)
    # a fault holds the correction (fail soft); the ramp goes on from the held value
    proc.on_wrench(T0 + 100 * DT, 'hitch', math.nan, 0, 0, 0, 0, 0, received_ns=T0 + 100 * DT)
    held = proc.cycle(T0 + 100 * DT, with_diagnostics=True)
    assert_zero(held)
    assert held.failsoft == 'holding' and held.curvature_correction == previous[0]
    ramp = feed(proc, 1, start=101).curvature_correction
    assert abs(ramp - previous[0]) <= rate_c * DT / NS + 1e-15   # no step back to 0


def test_wrench_filter(wheeled):
    """A step of the draft passes a first-order low-pass with tau = 0.05 s."""
    proc = SlipProcessor(wheeled, unlimited())
    feed(proc, 10, fx=-10000.0)
    out = feed(proc, 5, start=10, fx=-14000.0)  # 5 samples of 10 ms after the step
    expected = -14000.0 + 4000.0 * math.exp(-0.05 / 0.05)
    assert out.markers.hitch_force[0] == pytest.approx(expected, rel=1e-9)


def test_imu_roll_quantised(wheeled):
    proc = SlipProcessor(wheeled, unlimited(use_imu_roll=True, filter_roll_time_constant=0.0))
    builds = proc.model_builds
    for i, roll in enumerate([0.05, 0.052, 0.054, 0.07]):
        now = T0 + i * DT
        q = (math.sin(roll / 2), 0.0, 0.0, math.cos(roll / 2))
        assert proc.on_imu(now, 'imu_link', *q, 0.0, received_ns=now)
        out = feed(proc, 1, start=i)
        assert out.valid
    assert proc.model_builds == builds + 2  # 0.05 and 0.07; 0.052, 0.054 within 0.005 rad
    assert out.roll == pytest.approx(0.07)
    assert not proc.on_imu(T0 + 5 * DT, 'base_link', 0.0, 0.0, 0.0, 1.0, 0.0)
    out = feed(proc, 20, start=10)  # the IMU is stale: back to the preset roll
    assert out.roll == wheeled.field.roll
    assert level(out, 'inputs') == Level.STALE


def test_joint_state_steering(wheeled):
    proc = SlipProcessor(wheeled, MODEL_ONLY)
    assert not proc.on_joint_state(T0, ['other'], [0.1])
    assert proc.on_joint_state(T0, ['other', 'front_steering_joint'], [0.0, 0.05])
    assert feed(proc, 1).measured_steering_angle == 0.05
    assert not proc.on_joint_state(T0 + DT, ['front_steering_joint'], [math.nan])


def test_set_params_soil_rebuilds_model(wheeled):
    proc = SlipProcessor(wheeled, unlimited())
    before = feed(proc, 5)
    proc.set_params(params=wheeled.replace(**{'soil.right.mu_x': 0.75, 'soil.right.mu_y': 0.75}))
    after = feed(proc, 1, start=5)
    assert proc.model.params.soil_right.mu_x == 0.75
    assert after.valid and after.slip.kappa != before.slip.kappa


def test_determinism(wheeled):
    def run():
        proc = SlipProcessor(wheeled, MODEL_ONLY)
        rng = np.random.default_rng(7)
        outs = []
        for i in range(60):
            now = T0 + i * DT
            proc.on_odom(now, 'odom', 'base_link', 0.02 * i, 0.0, *Q0, 2.0, 0.0, 0.0,
                         received_ns=now)
            fx = -DRAFT + 500.0 * rng.standard_normal() if i != 30 else math.nan
            proc.on_wrench(now, 'hitch', fx, 100.0, 0.0, 0.0, 0.0, 50.0, received_ns=now)
            outs.append(proc.cycle(now, with_diagnostics=True))
        return outs
    a, b = run(), run()
    for x, y in zip(a, b):
        assert x.slip_array == y.slip_array
        assert (x.curvature_correction, x.steering_angle_correction, x.fault) == (
            y.curvature_correction, y.steering_angle_correction, y.fault)
        assert (x.path is None) == (y.path is None)
        if x.path is not None:
            assert np.array_equal(x.path.x, y.path.x) and np.array_equal(x.path.y, y.path.y)
        assert x.diagnostics == y.diagnostics


@hsettings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.floats(allow_nan=True, allow_infinity=True, width=32),
                          st.floats(-5e3, 5e3), st.floats(-1e4, 1e4)), min_size=1, max_size=8))
def test_outputs_never_nan(fxs):
    proc = SlipProcessor(load_params(CONFIG / 'wheeled.yaml'), Settings())
    for i, (fx, fy, tz) in enumerate(fxs):
        now = T0 + i * DT
        proc.on_odom(now, 'odom', 'base_link', 0.0, 0.0, *Q0, 2.0, 0.0, 0.0, received_ns=now)
        proc.on_wrench(now, 'hitch', fx, fy, 0.0, 0.0, 0.0, tz, received_ns=now)
        out = proc.cycle(now, with_diagnostics=True)
        values = [out.curvature_correction, out.steering_angle_correction,
                  out.yaw_rate_correction, out.lateral_velocity_correction, out.speed,
                  *out.slip_array]
        assert all(math.isfinite(v) for v in values)
        assert len(out.slip_array) == len(SLIP_FIELDS)


def test_settings_validation():
    s = Settings.from_flat({'timeout.wrench': 1.0, 'use_sim_time': True})
    assert s.timeout_wrench == 1.0
    assert Settings.from_flat(s.to_flat()) == s
    with pytest.raises(ParameterError, match='unknown'):
        Settings.from_flat({'timeout.wrnch': 1.0})
    with pytest.raises(ParameterError, match='outside'):
        Settings.from_flat({'limits.steering_angle': 2.0})
    with pytest.raises(ParameterError, match='one of'):
        Settings.from_flat({'cycle.source': 'bag'})
    with pytest.raises(ParameterError, match='true or false'):
        Settings.from_flat({'use_imu_roll': 1})
    assert Settings.from_flat({'soil.left.mu_x': 0.3}, strict=False) == Settings()


def _truth_run(proc, truth, load, n, *, steer=0.0, seed=0, start=0):
    """Feed n 20 Hz cycles of a tractor that follows the ``truth`` model exactly (V_t = 2 m/s)
    with noisy odometry; returns the last output."""
    from plow_slip_ros.model import SlipModel
    rng = np.random.default_rng(seed)
    state = SlipModel(truth).solve(load, steering_angle=steer)
    vt = 2.0
    u, v = vt * (1 - state.longitudinal_slip), vt * state.lateral_slip
    w = vt * state.yaw_rate_per_speed
    out = None
    for i in range(start, start + n):
        now = T0 + i * 50_000_000
        proc.on_odom(now, 'odom', 'base_link', 0.0, 0.0, *Q0, u, v + rng.normal(0, 0.005),
                     w + rng.normal(0, 0.003), received_ns=now)
        proc.on_joint_state(now, ['front_steering_joint'], [steer], received_ns=now)
        proc.on_wrench(now, 'hitch', load.force[0], load.force[1], 0.0, 0.0, 0.0,
                       load.torque, received_ns=now)
        out = proc.cycle(now, with_diagnostics=True)
    return out, state


def test_adaptation_learns_the_side_difference(wheeled, symmetric):
    """The model knows neither the furrow soil nor the tilt; the estimator makes up for both."""
    from plow_slip_ros.model import HitchLoad, SlipModel
    truth = wheeled
    believed = symmetric
    load = HitchLoad.plow(truth, DRAFT)
    load = HitchLoad(load.force, (-1.2, 0.0), load.moment_about_c - (-1.2 * load.force[1]))
    settings = Settings(limits_curvature_rate=0.0, limits_steering_angle_rate=0.0,
                        wrench_sensor_x=-1.2, filter_wrench_time_constant=0.0)
    adapted, state = _truth_run(SlipProcessor(believed, settings), truth, load, 400)
    fixed, _ = _truth_run(SlipProcessor(believed, replace(settings, adaptation_enabled=False)),
                          truth, load, 400)
    assert adapted.valid and adapted.soil is not None and adapted.soil.updates > 300
    assert fixed.soil is None
    err_adapted = abs(adapted.slip.kappa - state.curvature)
    err_fixed = abs(fixed.slip.kappa - state.curvature)
    assert err_adapted < 0.1 * abs(state.curvature) < err_fixed
    # the feed-forward uses the estimate: close to the truth's exact inversion
    truth_ff = SlipModel(truth).solve(load, feedforward=True).steering_angle
    assert adapted.steering_angle_correction == pytest.approx(truth_ff, rel=0.1)
    assert abs(fixed.steering_angle_correction - truth_ff) > 0.2 * abs(truth_ff)
    # the estimate comes with its covariance, finite and positive
    assert adapted.soil.lateral_force_std > 0.0 and adapted.soil.yaw_moment_std > 0.0
    assert all(math.isfinite(v) for v in adapted.soil.as_tuple())


def test_adaptation_gated_below_min_speed(wheeled):
    proc = SlipProcessor(wheeled, Settings(adaptation_min_speed=3.0))
    out = feed(proc, 20, steering=0.0)     # 2 m/s: below the gate
    assert out.soil is not None and out.soil.updates == 0
    assert 'speed' in out.soil.reason


def test_adaptation_suspended_without_a_control_input(wheeled):
    """No measured control: no update, the unadapted feed-forward, a WARN that says why."""
    adapted = feed(SlipProcessor(wheeled, Settings(adaptation_min_speed=0.1)), 60)
    fixed = feed(SlipProcessor(wheeled, Settings(adaptation_enabled=False)), 60)
    assert adapted.soil is not None and adapted.soil.updates == 0
    assert adapted.soil.lateral_force_bias == 0.0 and adapted.soil.yaw_moment_bias == 0.0
    assert adapted.steering_angle_correction == fixed.steering_angle_correction
    assert adapted.curvature_correction == fixed.curvature_correction
    proc = SlipProcessor(wheeled, Settings(adaptation_min_speed=0.1))
    feed(proc, 60)
    record = {d.name: d for d in proc.diagnostics(T0 + 60 * DT)}['plow_slip: adaptation']
    assert record.level == Level.WARN and 'no control input' in record.message
    # with the control measured, the same run adapts
    measured = feed(SlipProcessor(wheeled, Settings(adaptation_min_speed=0.1)), 60,
                    steering=0.0)
    assert measured.soil.updates > 0


def test_measured_steering_enters_the_model(wheeled):
    """Steering left reduces the predicted right turn; the slip's own curvature is corrected."""
    from plow_slip_ros.model import HitchLoad
    load = HitchLoad((-DRAFT, 0.0), (-1.2, 0.0))
    s = unlimited(wrench_sensor_x=-1.2)
    straight, _ = _truth_run(SlipProcessor(wheeled, s), wheeled, load, 5)
    steered, _ = _truth_run(SlipProcessor(wheeled, s), wheeled, load, 5, steer=0.05)
    assert steered.slip.kappa > straight.slip.kappa
    # the exact feed-forward does not depend on the current steering
    assert steered.steering_angle_correction == pytest.approx(
        straight.steering_angle_correction, rel=1e-6)


def test_tracked_correction_is_a_belt_speed_ratio(tracked):
    from plow_slip_ros.model import HitchLoad, SlipModel
    proc = SlipProcessor(tracked, unlimited(wrench_sensor_x=-1.6,
                                            steering_joint='track_speed_ratio'))
    out = feed(proc, 5, fy=0.0, tz=-0.36 * DRAFT)
    assert out.valid and out.steering_angle_correction == 0.0
    load = HitchLoad((-DRAFT, 0.0), (-1.6, 0.0), -0.36 * DRAFT)
    expected = SlipModel(tracked).solve(load, feedforward=True).track_speed_ratio
    assert out.track_speed_ratio_correction == pytest.approx(expected, rel=1e-6)
    assert out.track_speed_ratio_correction > 0.0   # a turn right is cancelled by turning left


def test_adaptation_diagnostics(wheeled, symmetric):
    from plow_slip_ros.model import HitchLoad
    load = HitchLoad((-DRAFT, 0.0), (-1.2, 0.0), 0.2 * DRAFT)
    s = Settings(wrench_sensor_x=-1.2)
    out, _ = _truth_run(SlipProcessor(symmetric, s), wheeled, load, 40)
    rec = next(d for d in out.diagnostics if d.name == 'plow_slip: adaptation')
    assert rec.level == Level.OK and rec.message == 'estimating'
    assert dict(rec.values)['updates'] == str(int(out.soil.updates))
    tight = replace(s, adaptation_max_bias=0.001)
    out, _ = _truth_run(SlipProcessor(symmetric, tight), wheeled, load, 40)
    rec = next(d for d in out.diagnostics if d.name == 'plow_slip: adaptation')
    assert rec.level == Level.WARN and 'bound' in rec.message
    off = SlipProcessor(symmetric, replace(s, adaptation_enabled=False))
    out, _ = _truth_run(off, wheeled, load, 3)
    rec = next(d for d in out.diagnostics if d.name == 'plow_slip: adaptation')
    assert rec.level == Level.OK and rec.message == 'disabled'


def test_draft_only_sensing_uses_the_plow_geometry(wheeled):
    """Draft pins measure F_x only: the load is the paper's plow force at the plow point."""
    from plow_slip_ros.model import HitchLoad
    plow = HitchLoad.plow(wheeled, 14000.0)
    pl = wheeled.plow
    full = Settings(adaptation_enabled=False, wrench_sensor_x=pl.x, wrench_sensor_y=pl.y)
    draft = replace(full, wrench_sensor_kind='draft_only')
    a = feed(SlipProcessor(wheeled, full), 30, fx=plow.force[0], fy=plow.force[1])
    b = feed(SlipProcessor(wheeled, draft), 30, fx=plow.force[0], fy=plow.force[1])
    # a lateral force the draft pins cannot see changes nothing
    c = feed(SlipProcessor(wheeled, draft), 30, fx=plow.force[0], fy=plow.force[1] + 3000.0,
             tz=500.0)
    assert a.valid and b.valid and c.valid
    assert b.slip.kappa == pytest.approx(a.slip.kappa, rel=1e-6, abs=1e-9)
    assert c.slip.kappa == b.slip.kappa
    d = feed(SlipProcessor(wheeled, full), 30, fx=plow.force[0], fy=plow.force[1] + 3000.0)
    assert d.slip.kappa != pytest.approx(a.slip.kappa, rel=1e-3)


def test_residual_observer_adds_the_unexplained_curvature(wheeled):
    """A measured motion the model does not explain is corrected once observed.

    Steering 0 and a measured curvature kappa + extra: the control the tractor needs is
    -atan(l (kappa + extra)), the observer's r = c_meas - c_k - c_ff adds what the model's
    c_ff lacks; the measured drift (v_y = 0: none) replaces the model's in the heading offset.
    """
    base = Settings(adaptation_enabled=False, limits_curvature_rate=0.0,
                    limits_steering_angle_rate=0.0)
    observed = replace(base, observer_time_constant=0.05)
    extra = 0.01   # [1/m] more left turn than the model predicts
    outs, procs = {}, {}
    for name, settings in (('off', base), ('on', observed)):
        proc = procs[name] = SlipProcessor(wheeled, settings)
        out = feed(proc, 2, steering=0.0)
        kappa = out.slip.kappa
        for i in range(2, 200):
            now = T0 + i * DT
            if i % 2 == 0:
                proc.on_odom(now, 'odom', 'base_link', 1.0, 2.0, 0.0, 0.0, 0.0, 1.0, 2.0, 0.0,
                             2.0 * (kappa + extra), received_ns=now)
                proc.on_joint_state(now, ['front_steering_joint'], [0.0], received_ns=now)
            proc.on_wrench(now, 'hitch', -DRAFT, 0.0, 0.0, 0.0, 0.0, 0.0, received_ns=now)
            out = proc.cycle(now)
        outs[name] = out
    wheelbase = wheeled.wheels.wheelbase
    on, off = outs['on'], outs['off']
    assert on.steering_angle_correction == pytest.approx(
        -math.atan(wheelbase * (kappa + extra)), rel=1e-6)
    residual = on.steering_angle_correction - off.steering_angle_correction
    assert residual < -0.5 * math.atan(wheelbase * extra)     # turns right, by about extra
    # the observer's own part of it (the model's c_ff is the same with and without)
    assert procs['on'].observer_residual[0] == pytest.approx(residual, rel=1e-9)
    assert procs['off'].observer_residual == (0.0, 0.0)
    assert on.curvature_correction == pytest.approx(
        off.curvature_correction + math.tan(residual) / wheelbase, rel=1e-6)
    # v_y exactly 0 (wheel odometry) is no drift measurement: the model's heading offset stays
    assert abs(off.heading_offset) > 1e-3 and on.heading_offset == off.heading_offset


def test_residual_observer_lags_the_control_by_the_relaxation_length(wheeled):
    """A steering step the yaw rate does not follow: with sigma the residual grows as the
    control lagged by sigma/V does (smaller at first), and settles where it settles without.

    Steering 0 for 10 cycles, then 0.02 rad with the measured yaw rate unchanged; tau tiny,
    so r follows its input: r = LP_T(c_meas - c_ff) - c_k(omega/V).
    """
    base = Settings(adaptation_enabled=False, limits_curvature_rate=0.0,
                    limits_steering_angle_rate=0.0, observer_time_constant=1e-6,
                    filter_steering_time_constant=0.0)
    sigma, speed = 0.5, 2.0
    runs = {}
    for name, settings in (('plain', base),
                           ('lagged', replace(base, observer_relaxation_length=sigma))):
        proc = SlipProcessor(wheeled, settings)
        out = feed(proc, 2, steering=0.0)
        kappa = out.slip.kappa
        outs = []
        for i in range(2, 300):
            now = T0 + i * DT
            steer = 0.0 if i < 10 else 0.02
            proc.on_odom(now, 'odom', 'base_link', 1.0, 2.0, 0.0, 0.0, 0.0, 1.0, speed, 0.0,
                         speed * kappa, received_ns=now)
            proc.on_joint_state(now, ['front_steering_joint'], [steer], received_ns=now)
            proc.on_wrench(now, 'hitch', -DRAFT, 0.0, 0.0, 0.0, 0.0, 0.0, received_ns=now)
            outs.append(proc.cycle(now).steering_angle_correction)
        runs[name] = outs
    plain, lagged = runs['plain'], runs['lagged']   # outs[j] is cycle i = j + 2
    jump = plain[20] - plain[5]
    assert jump == pytest.approx(0.02, rel=1e-3)
    # the 11th cycle from the step (i = 20): the lag has passed 1 - exp(-0.11 s V / sigma)
    assert lagged[18] - lagged[5] == pytest.approx(
        jump * (1.0 - math.exp(-0.11 * speed / sigma)), rel=1e-3)
    assert lagged[-1] == pytest.approx(plain[-1], abs=1e-6)


def test_residual_observer_starts_from_the_model_and_needs_the_control_for_r(wheeled):
    """The first observed cycle adds nothing; without joint_states r holds at 0 while the
    drift part still moves the heading offset to the measured drift atan2(v_y, v_x)."""
    settings = unlimited(observer_time_constant=1.0, observer_drift_time_constant=0.05)
    first = feed(SlipProcessor(wheeled, settings), 1, fy=2000.0, steering=0.0)
    alone = feed(SlipProcessor(wheeled, unlimited()), 1, fy=2000.0, steering=0.0)
    assert first.steering_angle_correction == alone.steering_angle_correction
    drift = 0.004    # [rad] measured: the tractor's course is 0.004 rad left of its heading
    outs = {}
    for name, s in (('model', unlimited()), ('observed', settings)):
        proc = SlipProcessor(wheeled, s)
        for i in range(60):
            now = T0 + i * DT
            if i % 2 == 0:
                proc.on_odom(now, 'odom', 'base_link', 1.0, 2.0, *Q0, 2.0 * math.cos(drift),
                             2.0 * math.sin(drift), 0.0, received_ns=now)
            proc.on_wrench(now, 'hitch', -DRAFT, 2000.0, 0.0, 0.0, 0.0, 0.0, received_ns=now)
            outs[name] = proc.cycle(now)
    model, observed = outs['model'], outs['observed']
    assert observed.steering_angle_correction == model.steering_angle_correction
    assert abs(model.heading_offset + drift) > 1e-3
    assert observed.heading_offset == pytest.approx(-drift, abs=1e-4)


# -- the orientation rule (odometry and IMU alike) --------------------------------------------
def test_odom_orientation_is_normalised_within_the_tolerance(wheeled):
    """(0, 0, 3, 3) is 90 deg but not a unit quaternion: rejected; scaled by 1.005: 90 deg."""
    from plow_slip_ros.pipeline.inputs import (
        QUATERNION_NORM_TOLERANCE, OdomSample, check_quaternion, quaternion_yaw)
    s = math.sqrt(0.5)
    assert check_quaternion((0.0, 0.0, 3.0, 3.0)) is not None
    assert 'norm 4.243' in str(check_quaternion((0.0, 0.0, 3.0, 3.0)))
    near = (0.0, 0.0, 1.005 * s, 1.005 * s)
    assert check_quaternion(near) is None
    assert quaternion_yaw(near) == pytest.approx(math.pi / 2, abs=1e-15)
    # raw: atan2(2 w z, 1 - 2 z^2) of the unnormalised one is not 90 deg
    assert abs(math.atan2(2 * near[2] * near[3], 1 - 2 * near[2] ** 2) - math.pi / 2) > 1e-3
    edge = 1.0 + QUATERNION_NORM_TOLERANCE
    assert check_quaternion((0.0, 0.0, 0.0, edge * 0.999)) is None
    assert check_quaternion((0.0, 0.0, 0.0, edge * 1.001)) is not None
    for q in [(0.0, 0.0, math.inf, -math.inf), (math.nan, 0.0, 0.0, 1.0)]:
        assert check_quaternion(q).reason.value == 'NaN or Inf'
    # a unit quaternion's yaw keeps its bits (the replayed bags' odometry)
    for yaw in np.linspace(-3.0, 3.0, 13):
        q = (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))
        raw = math.atan2(2.0 * (q[3] * q[2] + q[0] * q[1]), 1.0 - 2.0 * (q[1] ** 2 + q[2] ** 2))
        assert quaternion_yaw(q) == raw
    # the processor keeps the normalised orientation of an accepted sample
    proc = SlipProcessor(wheeled, unlimited())
    feed(proc, 10)
    now = T0 + 10 * DT
    assert proc.on_odom(now, 'odom', 'base_link', 1.0, 2.0, *near, 2.0, 0.0, 0.0,
                        received_ns=now)
    proc.on_wrench(now, 'hitch', -DRAFT, 0.0, 0.0, 0.0, 0.0, 0.0, received_ns=now)
    out = proc.cycle(now)
    assert out.valid
    assert math.atan2(out.path.y[1] - out.path.y[0], out.path.x[1] - out.path.x[0]) == \
        pytest.approx(math.pi / 2, abs=0.05)
    assert OdomSample(now, 'odom', 'base_link', 0, 0, near, 0, 0, 0).yaw == \
        pytest.approx(math.pi / 2, abs=1e-15)


@pytest.mark.parametrize('q', [(0.0, 0.0, math.inf, -math.inf), (0.0, 0.0, 3.0, 3.0),
                               (0.0, 0.0, math.nan, 1.0), (0.0, 0.0, 0.0, 0.0)])
def test_bad_odom_orientation_gives_zero(wheeled, q):
    """Only invalid orientations: the odometry goes stale, the correction is exactly 0."""
    proc = SlipProcessor(wheeled, MODEL_ONLY)
    feed(proc, 20)
    for i in range(20, 60):
        now = T0 + i * DT
        assert not proc.on_odom(now, 'odom', 'base_link', 1.0, 2.0, *q, 2.0, 0.0, 0.0,
                                received_ns=now)
        proc.on_wrench(now, 'hitch', -DRAFT, 0.0, 0.0, 0.0, 0.0, 0.0, received_ns=now)
        out = proc.cycle(now, with_diagnostics=True)
        assert_zero(out)
        assert out.fault.startswith('odom')
        assert level(out, 'inputs') != Level.OK


def test_imu_uses_the_same_orientation_rule(wheeled):
    proc = SlipProcessor(wheeled, MODEL_ONLY)
    assert not proc.on_imu(T0, 'imu_link', 0.0, 0.0, 0.0, 0.95, 0.0, received_ns=T0)
    assert 'norm 0.95' in str(proc.inputs['imu'].rejection)
    assert not proc.on_imu(T0 + DT, 'imu_link', 0.0, 0.0, 0.0, 1.0, math.inf,
                           received_ns=T0 + DT)
    assert proc.on_imu(T0 + 2 * DT, 'imu_link', 0.0, 0.0, 0.0, 1.005, 0.0,
                       received_ns=T0 + 2 * DT)


# -- the cycle-rate cap ---------------------------------------------------------------------
def drive(proc, messages):
    """(stamp_ns, received_ns) wrenches as the node handles them; the cycles' outputs."""
    outs = []
    odom = None
    for stamp, received in messages:
        if odom is None or received - odom >= 2 * DT:
            assert proc.feed(OdomSample(received, 'odom', 'base_link', 1.0, 2.0, Q0, 2.0, 0.0,
                                        0.0), received) is None
            odom = received
        out = proc.feed(WrenchSample(stamp, 'hitch', (-DRAFT, 0.0, 0.0), (0.0, 0.0, 0.0)),
                        received)
        if out is not None:
            outs.append(out)
    return outs


def test_back_stamped_copies_do_not_make_cycles_due(wheeled):
    """After each valid 100 Hz wrench a copy stamped 1 s back: 20 Hz of valid cycles."""
    proc = SlipProcessor(wheeled, Settings(adaptation_enabled=False, cycle_rate=20.0))
    messages = []
    for i in range(200):
        now = T0 + i * DT
        messages += [(now, now), (now - NS, now + DT // 2)]
    outs = drive(proc, messages)
    assert len(outs) == 40                     # 2 s at 20 Hz
    assert all(o.valid and o.curvature_correction > 0.0 for o in outs[1:])
    assert proc.inputs['wrench'].discarded == 200


def test_rate_cap_holds_against_any_stamps(wheeled):
    """Stamps racing ahead (accepted up to input.max_future) cannot beat the received clock."""
    from plow_slip_ros.pipeline.scheduler import CATCH_UP
    rate = 20.0
    proc = SlipProcessor(wheeled, Settings(adaptation_enabled=False, cycle_rate=rate,
                                           input_max_future=3600.0))
    spacing = 0.9 * NS / rate
    # 1 kHz of wrenches, each stamped one cycle spacing after the last, for 3 s
    messages = [(T0 + int(k * spacing), T0 + k * NS // 1000) for k in range(3000)]
    outs = drive(proc, messages)
    assert len(outs) >= 2 and proc.capped > 0
    # the burst is bounded, and over time one cycle per 0.9 / rate of received time
    times = sorted(proc_times(outs, messages))
    burst = 1 + int(CATCH_UP * NS / spacing)
    for start in times:
        window = [t for t in times if start <= t < start + NS]
        assert len(window) <= burst + rate / 0.9 + 1
    assert len(times) <= 3.0 * rate / 0.9 + burst + 1


def proc_times(outs, messages):
    """Received times of the cycles (the outputs' stamps are the wrenches')."""
    by_stamp = dict(messages)
    return [by_stamp[o.stamp_ns] for o in outs]


def test_wrenches_on_time_always_cycle(wheeled):
    """Spacing >= 0.9 / rate on both clocks, even with late deliveries: every one cycles."""
    rate = 100.0
    proc = SlipProcessor(wheeled, Settings(adaptation_enabled=False, cycle_rate=rate))
    rng = np.random.default_rng(3)
    messages, late, received = [], 0, 0
    for i in range(500):
        stamp = T0 + i * DT
        if i % 50 == 25:
            late = int(0.2 * NS)                 # a 0.2 s hold-up, then a burst
        late = max(0, late - DT)
        # delivered in order (one writer), 0-2 ms late, and in a burst after the hold-up
        received = max(received, stamp + late + int(rng.uniform(0, 2e6)))
        messages.append((stamp, received))
    outs = drive(proc, messages)
    assert len(outs) == 500 and proc.capped == 0


# -- frames: base_link is not C (tractor.cog.*) --------------------------------------------
def frame_run(params, cog, n=80):
    """Cycles of one motion of C, its odometry and wrench mounting given in a base_link
    whose origin is at ``-cog`` from C (C's position in base_link: ``cog``)."""
    cx, cy = cog
    s = Settings(tractor_cog_x=cx, tractor_cog_y=cy, wrench_sensor_x=-1.35 + cx,
                 wrench_sensor_y=0.0 + cy, visualization_rate=0.0)
    proc = SlipProcessor(params, s)
    vx_c, vy_c, wz = 2.0, -0.02, 0.01
    outs = []
    for i in range(n):
        now = T0 + i * DT
        t = i * DT / NS
        yaw = 0.3 + wz * t
        x_c, y_c = 5.0 + vx_c * t * math.cos(yaw), -3.0 + vx_c * t * math.sin(yaw)
        c, sn = math.cos(yaw), math.sin(yaw)
        x_b, y_b = x_c - (c * cx - sn * cy), y_c - (sn * cx + c * cy)   # p_B = p_C - R r_BC
        vx_b, vy_b = vx_c + wz * cy, vy_c - wz * cx                     # v_B = v_C - w x r
        proc.on_odom(now, 'odom', 'base_link', x_b, y_b, 0.0, 0.0, math.sin(yaw / 2),
                     math.cos(yaw / 2), vx_b, vy_b, wz, received_ns=now)
        proc.on_joint_state(now, [s.steering_joint], [0.02], received_ns=now)
        proc.on_wrench(now, 'hitch', -DRAFT, 400.0, 0.0, 0.0, 0.0, 600.0, received_ns=now)
        outs.append(proc.cycle(now))
    return outs


def test_base_link_at_the_rear_axle_gives_the_corrections_of_c(wheeled):
    """base_link 0.9 m behind C (and 0.05 m right): the same corrections, C's same path."""
    at_c = frame_run(wheeled, (0.0, 0.0))
    rear = frame_run(wheeled, (0.9, 0.05))
    approx = dict(rel=1e-6, abs=1e-12)
    for a, b in zip(at_c, rear):
        assert a.valid and b.valid
        for name in ('curvature_correction', 'steering_angle_correction',
                     'yaw_rate_correction', 'lateral_velocity_correction', 'heading_offset',
                     'speed'):
            assert getattr(b, name) == pytest.approx(getattr(a, name), **approx), name
        assert b.soil.as_tuple() == pytest.approx(a.soil.as_tuple(), rel=1e-6, abs=1e-9)
        # the path is C's, in odom; the markers are in base_link: shifted by +cog
        np.testing.assert_allclose(b.path.x, a.path.x, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(b.path.y, a.path.y, rtol=1e-9, atol=1e-9)
        assert b.markers.hitch_point == pytest.approx(
            (a.markers.hitch_point[0] + 0.9, a.markers.hitch_point[1] + 0.05), abs=1e-12)
        for sa, sb in zip(a.markers.side_forces, b.markers.side_forces):
            assert (sb.x, sb.y) == pytest.approx((sa.x + 0.9, sa.y + 0.05), abs=1e-12)
    assert a.soil.updates > 10 and abs(a.curvature_correction) > 1e-4


def test_base_link_not_at_c_without_cog_is_off(wheeled):
    """The same base_link inputs with tractor.cog left at 0: the corrections differ (the
    failure the parameters remove)."""
    s = Settings(wrench_sensor_x=-1.35 + 0.9, wrench_sensor_y=0.05, visualization_rate=0.0)
    assert s.cog == (0.0, 0.0)
    # moment arm 0.9 m short: a clearly different correction
    wrong = SlipProcessor(wheeled, s)
    for i in range(40):
        now = T0 + i * DT
        wrong.on_odom(now, 'odom', 'base_link', 0.0, 0.0, *Q0, 2.0, 0.0, 0.0, received_ns=now)
        wrong.on_wrench(now, 'hitch', -DRAFT, 400.0, 0.0, 0.0, 0.0, 600.0, received_ns=now)
        out_wrong = wrong.cycle(now)
    right = SlipProcessor(wheeled, replace(s, tractor_cog_x=0.9, tractor_cog_y=0.05))
    for i in range(40):
        now = T0 + i * DT
        right.on_odom(now, 'odom', 'base_link', 0.0, 0.0, *Q0, 2.0, 0.0, 0.0, received_ns=now)
        right.on_wrench(now, 'hitch', -DRAFT, 400.0, 0.0, 0.0, 0.0, 600.0, received_ns=now)
        out_right = right.cycle(now)
    assert abs(out_wrong.curvature_correction - out_right.curvature_correction) > \
        0.05 * abs(out_right.curvature_correction)


def test_cog_parameters_are_the_nodes_in_the_tractor_group(tmp_path):
    """tractor.cog.* are node parameters in a model group: a file with them is read, they
    go to the settings, and the split knows them."""
    from plow_slip_ros.formats.params_file import (
        MODEL_GROUPS, NODE_PARAMETERS_IN_MODEL_GROUPS, split_parameters)
    from plow_slip_ros.pipeline.config import load_node_config
    from plow_slip_ros.pipeline.settings import NODE_PARAMETER_SPECS
    assert set(NODE_PARAMETERS_IN_MODEL_GROUPS) == {
        n for n in NODE_PARAMETER_SPECS if n.split('.', 1)[0] in MODEL_GROUPS}
    text = (CONFIG / 'wheeled.yaml').read_text().replace(
        '        x: 0.0                # is at C', '        x: 0.9                # is at C')
    assert text != (CONFIG / 'wheeled.yaml').read_text()
    path = tmp_path / 'rear.yaml'
    path.write_text(text)
    _, settings = load_node_config(path)
    assert settings.cog == (0.9, 0.0)
    model, node = split_parameters({'tractor.cog.x': 0.9, 'tractor.mass': 4000.0})
    assert model == {'tractor.mass': 4000.0} and node == {'tractor.cog.x': 0.9}


def test_input_rate_below_the_expected_warns(wheeled):
    """input.wrench.expected_rate 20 Hz: 10 Hz over a diagnostics period WARNs, 20 Hz not;
    0 does not monitor; the statuses carry the processor's name."""
    def run(expected, every):
        proc = SlipProcessor(wheeled, Settings(input_wrench_expected_rate=expected,
                                               adaptation_enabled=False), name='tractor')
        records = []
        for i in range(300):          # 3 s at 100 Hz; a wrench every `every` ticks
            now = T0 + i * DT
            if i % 2 == 0:
                proc.on_odom(now, 'odom', 'base_link', 0.0, 0.0, *Q0, 2.0, 0.0, 0.0,
                             received_ns=now)
            if i % every == 0:
                proc.on_wrench(now, 'hitch', -DRAFT, 0.0, 0.0, 0.0, 0.0, 0.0, received_ns=now)
            proc.cycle(now)
            if i % 100 == 99:         # the diagnostics timer, once a second
                records.append({d.name: d for d in proc.diagnostics(now)}['tractor: inputs'])
        return records
    slow = run(20.0, 10)              # 10 Hz
    assert slow[0].level == Level.OK and 'rate' not in slow[0].message   # first period
    assert slow[-1].level == Level.WARN and 'wrench rate 10.0 Hz below' in slow[-1].message
    assert ('wrench.rate', '10.00') in slow[-1].values
    fast = run(20.0, 5)               # 20 Hz
    assert fast[-1].level == Level.OK and ('wrench.rate', '20.00') in fast[-1].values
    off = run(0.0, 10)
    assert off[-1].level == Level.OK and not any(k == 'wrench.rate' for k, _ in off[-1].values)


def test_commanded_control_feeds_the_adaptation_without_joint_states(wheeled):
    """No joint_states: the adaptation is suspended, unless a fresh applied command gives the
    control (atan(l omega / V))."""
    from plow_slip_ros.model.estimator import EstimateStatus
    proc = SlipProcessor(wheeled, Settings())
    feed(proc, 20)
    assert proc.estimator.estimate.status is EstimateStatus.NO_CONTROL
    assert not proc.on_command(T0, 0.0, 0.1)          # a standstill gives no curvature
    for i in range(20, 60):
        now = T0 + i * DT
        assert proc.on_command(now, 2.0, 0.01)
        feed(proc, 1, start=i)
    est = proc.estimator.estimate
    assert est.status is not EstimateStatus.NO_CONTROL and est.updates > 0


def test_the_observer_drift_part_and_the_adaptation_are_refused_together():
    """Both fit the model to the measured drift: one or the other, named in one line."""
    with pytest.raises(ParameterError, match='observer.time_constant.*adaptation.enabled'):
        Settings(observer_time_constant=2.0, adaptation_enabled=True)
    assert Settings(observer_time_constant=2.0, adaptation_enabled=False).observer_time_constant
    assert Settings(observer_time_constant=2.0, observer_drift_time_constant=0.0,
                    adaptation_enabled=True).adaptation_enabled


# -- the drive protocol: feed, tick, a sink ------------------------------------------------
def test_feed_and_tick_drive_the_pipeline_like_the_node(wheeled):
    """Samples and timer ticks through a Driver: the scheduler's cycles, into the sink."""
    from plow_slip_ros.pipeline.scheduler import TimerEvent
    from plow_slip_ros.pipeline.sinks import Driver, MemorySink
    proc = SlipProcessor(wheeled, Settings(adaptation_enabled=False, cycle_rate=20.0))
    sink = MemorySink(keep=True)
    driver = Driver(proc, sink)
    # 1 s of wrench and odometry at 100 Hz, the cycle timer ticking with them
    for i in range(100):
        now = T0 + i * DT
        assert driver.sample(OdomSample(now, 'odom', 'base_link', 1.0, 2.0, Q0, 2.0, 0.0, 0.0),
                             now) is None            # only a wrench runs a cycle
        out = driver.sample(WrenchSample(now, 'hitch', (-DRAFT, 0.0, 0.0), (0.0, 0.0, 0.0)),
                            now)
        assert (out is not None) == (i % 5 == 0)     # at most cycle.rate: every 5th
        assert driver.timer(TimerEvent.CYCLE, now) is None    # the watchdog is not due
    assert sink.cycles == len(sink.outputs) == 20
    assert all(o.valid for o in sink.outputs)
    assert all(o.curvature_correction > 0.0 for o in sink.outputs[1:])   # ramping up from 0
    # silence: the watchdog's tick faults the correction once timeout.wrench passed
    late = T0 + 95 * DT + 6 * NS // 10
    out = driver.timer(TimerEvent.CYCLE, late)
    assert out is sink.last and not out.valid
    # fail soft: the hold started when the odometry expired (0.1 s after its last sample,
    # T0 + 1.09 s) and ended 0.3 s later, so at T0 + 1.55 s the correction fades
    assert out.fault_reason is FaultReason.INPUT_STALE and out.failsoft == 'fading'
    assert 0.0 < out.curvature_correction < sink.outputs[-2].curvature_correction
    assert driver.timer(TimerEvent.DIAGNOSTICS, late) is None and sink.cycles == 21
    assert any(r.name == 'plow_slip: inputs' and r.level == Level.STALE
               for r in sink.last_diagnostics)


# -- the input table -----------------------------------------------------------------------
def test_input_settings_come_from_the_table_by_port():
    from plow_slip_ros.pipeline.ports import IMU, PORTS, WRENCH
    s = Settings(timeout_imu=0.2, qos_wrench_depth=7.0, input_odom_expected_rate=50.0)
    assert s.input(IMU.name).timeout == 0.2 and s.input(WRENCH.name).depth == 7
    assert s.expected_rate('odom') == 50.0 and s.expected_rate('imu') == 20.0  # default
    # required: a fault of the wrench or the odometry zeroes the correction; the IMU only
    # with use_imu_roll (in the diagnostics)
    assert [p.name for p in PORTS if s.input(p.name).required] == ['wrench', 'odom']
    assert Settings(use_imu_roll=True).input(IMU.name).required
    # a typo is an error, never a silent "not monitored"
    with pytest.raises(KeyError):
        s.expected_rate('wrenchh')
    with pytest.raises(ParameterError, match='timeout.wrenchh'):
        s.get('timeout.wrenchh')


def test_the_processor_keeps_one_stream_per_port_in_the_diagnostics_order(wheeled):
    from plow_slip_ros.pipeline.ports import PORTS
    proc = SlipProcessor(wheeled, MODEL_ONLY)
    assert list(proc.inputs) == [p.name for p in PORTS]
    snap = proc.snapshot(T0)
    assert [i.name for i in snap.inputs] == [p.name for p in PORTS]
    assert [i.required for i in snap.inputs] == [True, True, False, False]
