"""The closed-loop evaluation: controllers, metrics, JSON shape and command line."""
from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from plow_slip_ros.cli.evaluate import format_table
from plow_slip_ros.cli.main import main
from plow_slip_ros.tools.controllers import AgOpenGPSIntegral, quaternion_from_roll_yaw
from plow_slip_ros.tools.evaluate import (
    CONTROLLERS, ControllerSettings, evaluate, make_processor)
from plow_slip_ros.sim import get_scenario
from plow_slip_ros.sim.draft import DepthChange
from plow_slip_ros.sim.driver import ABLine, PurePursuit
from plow_slip_ros.sim.sensors import Measurement

METRICS = ('rms_cross_track', 'peak_cross_track', 'steering_activity')
SPEED = 2.0  # [m/s], above AgOpenGPS's 2.5 km/h


def measurement(**kw: float) -> Measurement:
    values = dict(t=0.0, x=0.0, y=0.0, heading=0.0, roll=0.0, u=SPEED, v=0.0, yaw_rate=0.0,
                  gyro_z=0.0, force_x=0.0, force_y=0.0, torque_z=0.0, draft=0.0,
                  steering_angle=0.0, track_speed_ratio=0.0)
    values.update(kw)
    return Measurement(**values)


def integral(**kw) -> AgOpenGPSIntegral:
    return AgOpenGPSIntegral(PurePursuit(ABLine(), 4.0), **kw)


@pytest.fixture(scope='module')
def short_run() -> dict:
    """One scenario, 30 s, in two worker processes."""
    return evaluate(['wheeled_furrow'], duration=30.0, seed=1, workers=2)


# -- AgOpenGPS's integral, as a unit ---------------------------------------------------
def test_integral_winds_against_the_error_and_clamps() -> None:
    ctl = integral()
    values = [ctl.guidance_cycle(0.5, SPEED) for _ in range(300)]   # 0.5 m right of the line
    assert values[0] == pytest.approx(-0.02 * 0.2 * 0.5)             # e = 0.2 x_e, 0.02 g e
    assert all(-0.2 <= v < 0.0 for v in values)
    assert values[-1] == -0.2
    mirror = integral()
    assert [mirror.guidance_cycle(-0.5, SPEED) for _ in range(300)] == [-v for v in values]


def test_integral_gating_deadband_wrong_way_and_gain() -> None:
    slow = integral()
    slow.integral = 0.1
    slow.guidance_cycle(0.5, 2.4 / 3.6)                  # below 2.5 km/h: decays
    assert slow.integral == pytest.approx(0.095)
    dead = integral()
    for _ in range(50):
        dead.guidance_cycle(0.019, SPEED)                # inside the 2 cm dead band
    assert dead.integral == 0.0
    wrong = integral()
    wrong.integral = -0.1                                # steering left while left of the line
    wrong.guidance_cycle(-0.5, SPEED)
    assert wrong.integral == pytest.approx(-0.1 - 0.04 * (0.2 * -0.5))
    off = integral(gain=0.0)
    off.guidance_cycle(0.5, SPEED)
    assert off.integral == 0.0
    manual = integral(autosteer=False)
    manual.integral = 0.1
    manual.guidance_cycle(0.5, SPEED)
    assert manual.integral == pytest.approx(0.095)


def test_integral_derivative_every_sixth_cycle_gates_a_jump() -> None:
    ctl = integral()
    derivatives = []
    for _ in range(12):
        ctl.guidance_cycle(1.0, SPEED)
        derivatives.append(ctl.derivative)
    # counter2++ > 4: the derivative is refreshed on the 6th and the 12th call
    assert derivatives[:5] == [0.0] * 5
    assert derivatives[5] == pytest.approx(2.0 * (1.0 - 0.8 ** 6))
    assert derivatives[6:11] == [derivatives[5]] * 5
    assert derivatives[11] != derivatives[5]
    # |d| >= 0.1 m: the integral decays instead of winding
    before = ctl.integral
    ctl.guidance_cycle(1.0, SPEED)
    assert abs(derivatives[11]) >= 0.1 and ctl.integral == pytest.approx(0.95 * before)


def test_integral_steers_the_tractor_back_to_the_line() -> None:
    """REP 103: 0.3 m right of the line (y < 0) the integral adds left (+) steering."""
    tracker = PurePursuit(ABLine(), 4.0, max_rate=100.0)
    ctl = AgOpenGPSIntegral(PurePursuit(ABLine(), 4.0, max_rate=100.0), guidance_rate=50.0)
    right = measurement(y=-0.3)
    for i in range(100):
        t = 0.02 * i
        plain, with_integral = tracker.command(t, right), ctl.command(t, right)
    assert ctl.integral < 0.0
    assert with_integral > plain > 0.0
    left_of_line = AgOpenGPSIntegral(PurePursuit(ABLine(), 4.0, max_rate=100.0),
                                     guidance_rate=50.0)
    for i in range(100):
        out = left_of_line.command(0.02 * i, measurement(y=0.3))
    assert left_of_line.integral > 0.0 and out < -plain


def test_guidance_rate_sets_the_cycles() -> None:
    ctl = integral(guidance_rate=10.0)
    for i in range(50):                                  # 1 s of 50 Hz driver calls
        ctl.command(0.02 * i, measurement(y=-0.5))
    # 10 cycles: 5 wind with e_n = 0.5 (1 - 0.8^n); the derivative of the 6th gates the rest
    wound = sum(-0.02 * 0.5 * (1.0 - 0.8 ** n) for n in range(1, 6))
    assert ctl.integral == pytest.approx(wound * 0.95 ** 5)


# -- the processor and the scenarios the evaluation uses ---------------------------------
def test_processor_gets_the_simulated_hitch_sensor() -> None:
    sc = get_scenario('wheeled_soil_change')
    p = make_processor(sc)
    assert (p.settings.wrench_sensor_x, p.settings.wrench_sensor_y) == (sc.hitch.x, sc.hitch.y)
    tuned = make_processor(sc, ControllerSettings(node_overrides={'adaptation.gate': 25.0}))
    assert tuned.settings.adaptation_gate == 25.0 != p.settings.adaptation_gate


def test_quaternion_round_trip() -> None:
    qx, qy, qz, qw = quaternion_from_roll_yaw(0.1, 0.7)
    roll = math.atan2(2 * (qw * qx + qy * qz), 1 - 2 * (qx * qx + qy * qy))
    yaw = math.atan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
    assert (roll, yaw) == pytest.approx((0.1, 0.7))


def test_depth_schedule_steps_the_draft_only_where_asked() -> None:
    plow = get_scenario('wheeled_draft_step').plow
    assert plow.depth_changes == (DepthChange(60.0, 1.4, 1.0),)
    base = plow.force(2.0, 1.0, 1.0, 0.0)
    assert plow.force(2.0, 1.0, 1.0, 0.0, position=10.0) == base
    assert plow.force(2.0, 1.0, 1.0, 0.0, position=60.5)[0] == pytest.approx(1.2 * base[0])
    assert plow.force(2.0, 1.0, 1.0, 0.0, position=80.0)[0] == pytest.approx(1.4 * base[0])
    furrow = get_scenario('wheeled_furrow').plow
    assert furrow.force(2.0, 1.1, 0.9, 0.01, position=80.0) == furrow.force(2.0, 1.1, 0.9, 0.01)


# -- closed loop -------------------------------------------------------------------------
def test_json_shape_of_a_short_run(short_run: dict) -> None:
    json.dumps(short_run)
    assert [s['name'] for s in short_run['scenarios']] == ['wheeled_furrow']
    entry = short_run['scenarios'][0]
    assert entry['duration'] == pytest.approx(30.0)
    assert 50.0 < entry['distance'] < 70.0
    assert set(CONTROLLERS) <= set(entry['controllers'])
    for metrics in entry['controllers'].values():
        for name in METRICS:
            assert math.isfinite(metrics[name]) and metrics[name] >= 0.0
        assert metrics['peak_cross_track'] >= metrics['rms_cross_track']
    target = entry['target_met']
    assert isinstance(target['met'], bool)
    assert target['met'] == (target['rms'] and target['peak'] and target['steering_activity'])
    ff = entry['controllers']['feedforward']
    assert ff['processor']['invalid_cycles'] == 0


def test_integral_reduces_the_constant_offset(short_run: dict) -> None:
    """wheeled_furrow pulls right: pure pursuit alone settles right of the line."""
    c = short_run['scenarios'][0]['controllers']
    assert c['tracker']['mean_cross_track'] < -0.05
    assert abs(c['integral']['mean_cross_track']) < 0.6 * abs(c['tracker']['mean_cross_track'])
    assert c['integral']['rms_cross_track'] < c['tracker']['rms_cross_track']


def test_feedforward_reduces_the_steady_error_of_the_furrow(short_run: dict) -> None:
    c = short_run['scenarios'][0]['controllers']
    assert c['feedforward']['rms_cross_track'] < 0.5 * c['tracker']['rms_cross_track']
    assert abs(c['feedforward']['mean_cross_track']) < 0.03


def test_same_seed_same_numbers_whatever_the_workers(short_run: dict) -> None:
    assert evaluate(['wheeled_furrow'], duration=30.0, seed=1, workers=1) == short_run


# -- command line ------------------------------------------------------------------------
def test_table_has_a_line_per_controller(short_run: dict) -> None:
    entry = short_run['scenarios'][0]
    lines = format_table(short_run).splitlines()
    rows = [ln.split() for ln in lines if ln.startswith('wheeled_furrow')]
    assert [r[1] for r in rows] == list(entry['controllers'])
    ff = entry['controllers']['feedforward']
    row = next(r for r in rows if r[1] == 'feedforward')
    assert float(row[2]) == pytest.approx(ff['rms_cross_track'], abs=5e-5)
    assert sum('target MET' in ln or 'target MISSED' in ln for ln in lines) == 1


def test_cli_json_and_plot(tmp_path: Path, capsys) -> None:
    png = tmp_path / 'xte.png'
    assert main(['evaluate', '--json', '--scenario', 'wheeled_furrow', '--duration', '15',
                 '--plot', str(png)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out['scenarios'][0]['name'] == 'wheeled_furrow'
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert [p.name for p in tmp_path.iterdir()] == ['xte.png']


@pytest.mark.parametrize('argv', [['--scenario', 'no_such_field'], ['--duration', '1'],
                                  ['--duration', 'nan'], ['--duration', 'long'],
                                  ['--plot', ' ']])
def test_cli_bad_input_is_one_line_and_exit_2(argv: list[str], capsys) -> None:
    assert main(['evaluate', *argv]) == 2
    captured = capsys.readouterr()
    assert captured.err.startswith('plow-slip') and captured.err.count('\n') == 1
    assert 'error: ' in captured.err and captured.out == ''
