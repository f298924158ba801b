"""Fail soft (pipeline/failsoft.py): a fault holds the correction, then fades it to zero."""
from pathlib import Path

import pytest

from plow_slip_ros.pipeline import diagnostics as diag
from plow_slip_ros.pipeline.config import load_params
from plow_slip_ros.pipeline.processor import SlipProcessor
from plow_slip_ros.pipeline.records import NS, FaultReason, Level, SolverStatus
from plow_slip_ros.pipeline.settings import Settings

CONFIG = Path(__file__).resolve().parent.parent / 'config'
T0 = 100 * NS      # [ns]
DT = 10_000_000    # [ns] 100 Hz
DRAFT = 12000.0    # [N]
Q0 = (0.0, 0.0, 0.0, 1.0)
SETTINGS = Settings(adaptation_enabled=False, visualization_rate=0.0, wrench_sensor_y=-0.3,
                    feedforward='first_order')


@pytest.fixture(scope='module')
def params():
    """The wheeled preset with equal soils and no roll: only the hitch offset turns it."""
    p = load_params(CONFIG / 'wheeled.yaml')
    left = {k: v for k, v in p.to_flat().items() if k.startswith('soil.left.')}
    return p.replace(**{k.replace('left', 'right'): v for k, v in left.items()},
                     **{'field.roll': 0.0})


def run(proc, start, n, *, wrench=True, fx=-DRAFT):
    """n cycles at 100 Hz from cycle ``start``: odometry at 50 Hz, the wrench if asked."""
    outs = []
    for i in range(start, start + n):
        now = T0 + i * DT
        if i % 2 == 0:
            proc.on_odom(now, 'odom', 'base_link', 1.0, 2.0, *Q0, 2.0, 0.0, 0.0,
                         received_ns=now)
        if wrench:
            proc.on_wrench(now, 'hitch', fx, 0.0, 0.0, 0.0, 0.0, 0.0, received_ns=now)
        outs.append((now, proc.cycle(now, with_diagnostics=True)))
    return outs


def correction_level(out):
    return next(d for d in out.diagnostics if d.name == 'plow_slip: correction')


def assert_no_step(outs, settings=SETTINGS):
    """|delta| per cycle within the rate limits (a little slack for rounding)."""
    for (t0, a), (t1, b) in zip(outs, outs[1:]):
        dt = (t1 - t0) / NS
        assert abs(b.curvature_correction - a.curvature_correction) <= \
            settings.limits_curvature_rate * dt * (1 + 1e-9) + 1e-15
        assert abs(b.steering_angle_correction - a.steering_angle_correction) <= \
            settings.limits_steering_angle_rate * dt * (1 + 1e-9) + 1e-15


def phases(outs):
    """The run-length sequence of the phases ('' while valid)."""
    seq = []
    for _, out in outs:
        if not seq or seq[-1] != out.failsoft:
            seq.append(out.failsoft)
    return seq


def check_phase_statuses(outs):
    for _, out in outs:
        status = diag.correction_status(out)
        if out.valid:
            assert out.failsoft == ''
            continue
        assert out.failsoft in ('holding', 'fading', 'zero')
        assert status.level is Level.ERROR
        assert status.message.startswith(out.failsoft + ': ')
        record = correction_level(out)
        assert record.level is not Level.OK
        assert record.message.startswith(out.failsoft + ': ')
        if out.failsoft == 'zero':
            assert out.curvature_correction == 0.0 and out.steering_angle_correction == 0.0
            assert out.heading_offset == 0.0 and out.yaw_rate_correction == 0.0


def test_wrench_dropout_holds_fades_then_zero(params):
    proc = SlipProcessor(params, SETTINGS)
    before = run(proc, 0, 400)          # 4 s: the correction ramped up to its value
    last_valid_ns, held = before[-1]
    assert held.valid and abs(held.curvature_correction) > 1e-3
    assert abs(held.heading_offset) > 1e-4
    gap = run(proc, 400, 200, wrench=False)   # a 2 s dropout
    after = run(proc, 600, 400)
    outs = before + gap + after
    assert_no_step(outs)
    assert phases(outs) == ['', 'holding', 'fading', 'zero', '']
    check_phase_statuses(outs)
    # the wrench is fresh for its time-out, then stale
    last_valid_ns, held = [(t, o) for t, o in before + gap if o.valid][-1]
    assert (last_valid_ns - before[-1][0]) / NS == pytest.approx(SETTINGS.timeout_wrench)
    assert all(o.fault_reason is FaultReason.INPUT_STALE for t, o in gap if t > last_valid_ns)
    # holding: exactly the last valid values
    holding = [(t, o) for t, o in gap if o.failsoft == 'holding']
    for _, o in holding:
        assert o.curvature_correction == held.curvature_correction
        assert o.steering_angle_correction == held.steering_angle_correction
        assert o.heading_offset == held.heading_offset
    s = SETTINGS
    timeout, hold = s.timeout_wrench, s.failsoft_hold_time
    assert (holding[-1][0] - last_valid_ns) / NS <= timeout + hold + 1e-9
    # fade at the rate limit: it ends by t_v + T + h + |c0| / rate (and the fixed fade)
    fade = max(abs(held.curvature_correction) / s.limits_curvature_rate,
               abs(held.steering_angle_correction) / s.limits_steering_angle_rate,
               s.failsoft_fade_time)
    first_zero = next(t for t, o in gap if o.failsoft == 'zero')
    assert (first_zero - last_valid_ns) / NS <= timeout + hold + fade + DT / NS + 1e-9
    fading = [o for _, o in gap if o.failsoft == 'fading']
    assert all(abs(o.curvature_correction) < abs(held.curvature_correction) for o in fading)
    # valid again: it ramps from zero at the rate limit
    assert after[-1][1].valid and after[-1][1].failsoft == ''


def test_solver_failure_burst_holds_last_valid_state(params):
    proc = SlipProcessor(params, SETTINGS)
    before = run(proc, 0, 400)
    held = before[-1][1]
    burst = run(proc, 400, 20, fx=-30 * DRAFT)   # 0.2 s beyond the traction limit
    assert all(o.fault_reason is FaultReason.SOLVER_FAILED for _, o in burst)
    assert all(o.solver_status is SolverStatus.LIMIT_EXCEEDED for _, o in burst)
    # shorter than the hold: the last valid values throughout
    assert {o.failsoft for _, o in burst} == {'holding'}
    assert all(o.curvature_correction == held.curvature_correction and
               o.heading_offset == held.heading_offset for _, o in burst)
    longer = run(proc, 420, 150, fx=-30 * DRAFT)   # 1.5 s more: fades out
    after = run(proc, 570, 300)
    outs = before + burst + longer + after
    assert_no_step(outs)
    check_phase_statuses(outs)
    assert phases(outs) == ['', 'holding', 'fading', 'zero', '']


def test_unlimited_rates_fade_over_fade_time(params):
    s = Settings(adaptation_enabled=False, visualization_rate=0.0, wrench_sensor_y=-0.3,
                 feedforward='first_order', limits_curvature_rate=0.0,
                 limits_steering_angle_rate=0.0, failsoft_hold_time=0.2,
                 failsoft_fade_time=0.4)
    proc = SlipProcessor(params, s)
    before = run(proc, 0, 50)
    gap = run(proc, 50, 200, wrench=False)
    last_valid_ns, held = [(t, o) for t, o in before + gap if o.valid][-1]
    assert phases(gap) == ['', 'holding', 'fading', 'zero']
    fading = [(t, o) for t, o in gap if o.failsoft == 'fading']
    for (t0, a), (t1, b) in zip(fading, fading[1:]):   # linear: |c0| / fade_time
        assert abs(b.curvature_correction - a.curvature_correction) == pytest.approx(
            abs(held.curvature_correction) * (t1 - t0) / NS / 0.4, rel=1e-6)
    first_zero = next(t for t, o in gap if o.failsoft == 'zero')
    assert (first_zero - last_valid_ns) / NS <= \
        s.timeout_wrench + 0.2 + 0.4 + DT / NS + 1e-9


def test_fault_before_any_valid_cycle_is_zero(params):
    proc = SlipProcessor(params, SETTINGS)
    out = proc.cycle(T0, with_diagnostics=True)
    assert not out.valid and out.failsoft == 'zero' and out.curvature_correction == 0.0
    assert diag.correction_status(out).message.startswith('zero: ')


def test_future_stamped_odom_stops_being_fresh_at_its_timeout(params):
    """A stamp from the future (within input.max_future) does not stretch the time-out."""
    s = SETTINGS
    proc = SlipProcessor(params, s)
    received = T0
    ahead = int(0.8 * s.input_max_future * NS)
    assert ahead > 0
    assert proc.on_odom(received + ahead, 'odom', 'base_link', 0.0, 0.0, *Q0, 2.0, 0.0, 0.0,
                        received_ns=received)
    odom = proc.inputs['odom']
    timeout = s.input('odom').timeout
    assert odom.status(received + int(timeout * NS), timeout).value == 'ok'
    assert odom.status(received + int(timeout * NS) + 1, timeout).value == 'stale'
    assert odom.age(received) == 0.0


def test_timer_ticks_fade_a_silent_wrench_and_the_command_filter_follows(params):
    """cycle.source wrench: after the watchdog's fault cycle every tick holds or fades."""
    from plow_slip_ros.pipeline.command_filter import (
        UNBOUNDED, command_filter_status, filter_command)
    from plow_slip_ros.pipeline.inputs import OdomSample, WrenchSample
    proc = SlipProcessor(params, SETTINGS)
    outs, last = [], None
    for i in range(400):                       # 4 s of wrench at 100 Hz, odometry at 50 Hz
        now = T0 + i * DT
        if i % 2 == 0:
            proc.feed(OdomSample(now, 'odom', 'base_link', 1.0, 2.0, Q0, 2.0, 0.0, 0.0), now)
        out = proc.feed(WrenchSample(now, 'hitch', (-DRAFT, 0.0, 0.0), (0.0, 0.0, 0.0)), now)
        if out is not None:
            outs.append((now, out))
            last = now
    period = proc.cycle_period_ns
    ticks = []
    for k in range(1, 80):                     # the wrench stops, odometry goes on
        now = last + k * period
        proc.feed(OdomSample(now, 'odom', 'base_link', 1.0, 2.0, Q0, 2.0, 0.0, 0.0), now)
        out = proc.tick(now)
        if out is not None:
            ticks.append((now, out))
    soft = [(t, o) for t, o in ticks if o.failsoft in ('holding', 'fading')]
    assert {o.failsoft for _, o in soft} == {'holding', 'fading'}
    times = [t for t, _ in soft]
    assert all(b - a == period for a, b in zip(times, times[1:]))   # every tick
    assert_no_step(outs[-1:] + ticks)
    assert ticks[-1][1].failsoft == 'zero'
    t, held = soft[0]
    cmd = filter_command((2.0, 0.0, 0.0), (0.0, 0.0, 0.1), held, t, t, 0.5, limits=UNBOUNDED)
    assert cmd.filtering and cmd.added_yaw_rate == held.yaw_rate_correction != 0.0
    status = command_filter_status('plow_slip', 'hw', cmd, t, 1.0)
    assert status.level is Level.WARN and status.message.startswith('filtering (holding: ')
    zero = ticks[-1][1]
    cmd = filter_command((2.0, 0.0, 0.0), (0.0, 0.0, 0.1), zero, ticks[-1][0],
                         ticks[-1][0], 0.5)
    assert not cmd.filtering and cmd.angular == (0.0, 0.0, 0.1)
