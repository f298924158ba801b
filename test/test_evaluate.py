"""The closed-loop evaluation: controllers, metrics, JSON shape and command line."""
from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import pytest

import numpy as np

from bench_modules import bench_module
from plow_slip_ros.cli.evaluate import format_table
from plow_slip_ros.cli.main import main
from plow_slip_ros.errors import InputError
from plow_slip_ros.tools import evaluate as ev
from plow_slip_ros.tools.controllers import (
    AgOpenGPSIntegral, SideslipObserver, YawRateObserver, quaternion_from_roll_yaw)
from plow_slip_ros.tools.evaluate import ControllerSettings, make_processor
from plow_slip_ros.tools.tuning import (
    QUICK_STAGES, TUNING_SEEDS, TuningConfig, cached_trials, differences, load_or_tune,
    settings_from, tune)
from plow_slip_ros.sim import get_scenario
from plow_slip_ros.sim.draft import DepthChange
from plow_slip_ros.sim.driver import ABLine, PurePursuit
from plow_slip_ros.sim.sensors import Measurement

SPEED = 2.0  # [m/s], above AgOpenGPS's 2.5 km/h
#: What the shipped tuning (bench/results/evaluate_tuning.json, cache version 3) was not made
#: with since issue 21: the cache version (the feed-forward applies the fail-soft values, the
#: oracle's tool offset), the base settings (the oracle's time constant) and the
#: feed-forwards' observer grids (down to 0.05 s).


def measurement(**kw: float) -> Measurement:
    values = dict(t=0.0, x=0.0, y=0.0, heading=0.0, roll=0.0, u=SPEED, v=0.0, yaw_rate=0.0,
                  gyro_z=0.0, force_x=0.0, force_y=0.0, torque_z=0.0, draft=0.0,
                  steering_angle=0.0, track_speed_ratio=0.0)
    values.update(kw)
    return Measurement(**values)


def integral(**kw) -> AgOpenGPSIntegral:
    return AgOpenGPSIntegral(PurePursuit(ABLine(), 4.0), **kw)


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


# -- the metrics on a synthetic series ----------------------------------------------------
def test_series_metrics_known_answers() -> None:
    along = np.arange(0.0, 100.0, 0.5)                     # 200 samples
    error = np.full(along.size, -0.1)
    error[along == 52.0] = 0.5                              # one spike 2 m after the step
    error[along == 80.0] = 0.9                              # outside every event window
    m = ev.series_metrics(along, error, {'plow_in': 0.0, 'draft_step': 50.0})
    assert m['rms'] == pytest.approx(np.sqrt((198 * 0.01 + 0.25 + 0.81) / 200))
    assert m['p95'] == pytest.approx(0.1)                   # 99 % of |e| are 0.1
    assert m['max'] == pytest.approx(0.9)
    assert m['peak_plow_in'] == pytest.approx(0.1)          # [0, 10] m
    assert m['peak_draft_step'] == pytest.approx(0.5)       # [50, 60] m
    ramp = np.linspace(0.0, 1.0, 11)                        # p95 interpolates
    assert ev.series_metrics(ramp, ramp, {})['p95'] == pytest.approx(0.95)
    assert ev.series_metrics(along, error, {'late': 200.0})['peak_late'] is None
    steering = np.array([0.0, 0.1, -0.1, 0.0, 0.05])        # |d delta| sums to 0.45 rad
    assert ev.steering_activity(steering, 300.0) == pytest.approx(0.45 / 3.0)


def test_events_of_the_scenarios() -> None:
    assert ev.scenario_events(get_scenario('wheeled_draft_step')) == \
        {'plow_in': 0.0, 'draft_step': 60.0}
    assert ev.scenario_events(get_scenario('wheeled_soil_change')) == \
        {'plow_in': 0.0, 'soil_change': 50.0}


def test_targets_compare_with_the_best_peer_per_metric() -> None:
    def entry(rms: float, act: float) -> dict:
        side = {'rms_mean': rms, 'p95': 2 * rms, 'peak_plow_in': rms}
        return {'c': dict(side), 'plow': dict(side), 'activity_per_100m': act}
    out = ev.targets('wheeled', {'integral': entry(0.10, 1.0), 'yaw_observer': entry(0.04, 3.0),
                                 'sideslip_observer': entry(0.05, 2.0),
                                 'feedforward': entry(0.02, 1.5)})
    assert out['rms_plow'] == {'ratio': pytest.approx(0.5), 'limit': 1.0,
                               'best_peer': 'yaw_observer', 'oracle_ratio': None,
                               'oracle_limit': None, 'met': True}
    assert out['steering_activity']['best_peer'] == 'integral'
    assert out['steering_activity']['ratio'] == pytest.approx(1.5)
    assert out['steering_activity']['met'] is None and out['abs_rms_c']['met']
    assert out['met'] is True and 'draft_step_peak_plow' not in out
    worse = ev.targets('wheeled', {'yaw_observer': entry(0.04, 3.0),
                                   'feedforward': entry(0.041, 1.5)})
    assert worse['rms_c']['met'] is False and worse['met'] is False


# -- seeds -------------------------------------------------------------------------------
def test_tuning_and_scored_seeds_are_disjoint() -> None:
    assert not set(TUNING_SEEDS) & set(ev.SCORED_SEEDS)
    ev.check_disjoint((101, 102), (1, 2))
    with pytest.raises(InputError, match='also used for tuning'):
        ev.check_disjoint((101, 2), (1, 2))
    with pytest.raises(InputError, match='also used for tuning'):
        ev.evaluate_runs(['wheeled_furrow'], seeds=(1, 2), length=30.0, tuning_seeds=(2,),
                         controllers=('tracker',), jobs=1)
    with pytest.raises(InputError, match='repeat'):
        ev.check_seeds((1, 1), 'scored')


# -- the peers in closed loop ------------------------------------------------------------
@pytest.mark.parametrize('scenario, peers', [
    ('wheeled_furrow', {'integral': ControllerSettings(integral_gain=0.2),
                        'yaw_observer': ControllerSettings(),
                        'sideslip_observer': ControllerSettings()}),
    ('crawler_offset_plow', {'yaw_observer': ControllerSettings(),
                             'sideslip_observer': ControllerSettings(
                                 sideslip_settling_distance=3.0,
                                 sideslip_observer_gain=0.4)})])
def test_peers_beat_pure_pursuit_alone(scenario: str, peers: dict) -> None:
    rms = {c: ev.run_controller(scenario, c, 1, s, 25.0)['c']['rms']
           for c, s in {'tracker': ControllerSettings(), **peers}.items()}
    for c in peers:
        assert rms[c] < 0.7 * rms['tracker'], rms


def test_yaw_observer_estimates_the_steering_disturbance() -> None:
    """Steady turn with 0.05 rad more steering than the kinematic: d converges to 0.05."""
    tracker = PurePursuit(ABLine(), 4.0)
    obs = YawRateObserver(tracker, time_constant=0.5)
    omega = SPEED * math.tan(0.1) / tracker.wheelbase       # kinematic for 0.1 rad
    for i in range(200):
        obs.update(0.02 * i, measurement(steering_angle=0.15, yaw_rate=omega))
    assert obs.disturbance == pytest.approx(0.05, abs=1e-4)


def test_yaw_observer_lags_the_steering_by_the_relaxation_length() -> None:
    """A steering step of 0.05 rad the yaw rate does not follow (yet), tau = 0: without a
    relaxation length d jumps to 0.05; with sigma, d = 0.05 (1 - exp(-t V / sigma))."""
    tracker = PurePursuit(ABLine(), 4.0)
    omega = SPEED * math.tan(0.1) / tracker.wheelbase       # kinematic for 0.1 rad
    sigma, dt = 0.7, 0.02
    plain = YawRateObserver(tracker, time_constant=0.0)
    lagged = YawRateObserver(tracker, time_constant=0.0, relaxation_length=sigma)
    for obs in (plain, lagged):
        obs.update(0.0, measurement(steering_angle=0.1, yaw_rate=omega))
        assert obs.disturbance == pytest.approx(0.0, abs=1e-12)
    for k in range(1, 40):
        for obs in (plain, lagged):
            obs.update(dt * k, measurement(steering_angle=0.15, yaw_rate=omega))
        assert plain.disturbance == pytest.approx(0.05, abs=1e-12)
        assert lagged.disturbance == pytest.approx(
            0.05 * (1.0 - math.exp(-k * dt * SPEED / sigma)), abs=1e-12)
    with pytest.raises(ValueError, match='relaxation length'):
        YawRateObserver(tracker, relaxation_length=-0.1)


def test_the_relaxation_length_reaches_both_observers() -> None:
    """The preset's observer.relaxation_length (wheeled 0.7 m) or the settings' own."""
    sc = ev.get_scenario('field_wheeled_furrow')
    assert ev.relaxation_length(sc, ControllerSettings()) == 0.7
    assert ev.make_driver('yaw_observer', sc).relaxation_length == 0.7
    own = ControllerSettings(relaxation_length=0.4, observer_time_constant=1.0)
    assert ev.make_driver('yaw_observer', sc, own).relaxation_length == 0.4
    ff = ev.make_driver('feedforward', sc, own)
    assert ff.processor.settings.observer_relaxation_length == 0.4
    crawler = ev.get_scenario('field_crawler_offset_plow')
    assert ev.relaxation_length(crawler, ControllerSettings()) == 0.0


def test_the_draft_pin_feedforward_has_its_own_observer_time_constant() -> None:
    sc = ev.get_scenario('field_wheeled_furrow')
    s = ControllerSettings(observer_time_constant=2.0, draft_only_observer_time_constant=0.0)
    full = ev.make_driver('feedforward', sc, s).processor.settings
    pins = ev.make_driver('feedforward_draft_only', sc, s).processor.settings
    assert full.observer_time_constant == 2.0 and not full.adaptation_enabled
    assert pins.observer_time_constant == 0.0 and pins.adaptation_enabled
    assert pins.wrench_sensor_kind == 'draft_only'
    same = ev.make_driver('feedforward_draft_only', sc, replace(
        s, draft_only_observer_time_constant=None)).processor.settings
    assert same.observer_time_constant == 2.0


def test_sideslip_observer_finds_a_constant_crab() -> None:
    """Pose data of a tractor crabbing at beta = 0.05 rad, wheels straight: both slip 0.05.

    A straight path with delta = 0 and the body at -beta_R to it needs beta_F = beta_R
    (both axles slide sideways alike), which the heading observer finds.
    """
    tracker = PurePursuit(ABLine(), 4.0)
    obs = SideslipObserver(tracker, observer_gain=0.5)
    beta, y = 0.05, 0.0
    for i in range(1500):
        t = 0.02 * i
        y += 0.02 * SPEED * math.sin(beta)                  # heading along the line
        obs.observe(t, measurement(t=t, y=y))
    assert obs.beta_rear == pytest.approx(beta, abs=2e-3)
    assert obs.beta_front == pytest.approx(beta, abs=2e-3)
    b, l_w = obs.beta_rear, tracker.wheelbase                # the law of the docstring
    expected = math.atan(math.tan(b) + l_w / math.cos(b) * math.cos(b) ** 3
                         * -obs.kd * math.tan(b)) - obs.beta_front
    assert obs.law(measurement(y=0.0)) == pytest.approx(expected)
    assert obs.kd == pytest.approx(2.0 / obs.settling_distance)


# -- tuning --------------------------------------------------------------------------------
def test_tuning_picks_the_argmin_of_its_grid() -> None:
    gains = (0.0, 0.3, 1.0)
    config = TuningConfig(scenarios=('wheeled_furrow',), seeds=(101,), length=20.0,
                          stages={'integral': ({'integral_gain': gains},)})
    result = tune(config, jobs=1)
    brute = {g: ev.run_controller('wheeled_furrow', 'integral', 101,
                                  ControllerSettings(integral_gain=g), 20.0)['c']['rms']
             for g in gains}
    entry = result['kinds']['wheeled']['integral']
    assert entry['best'] == {'integral_gain': min(brute, key=brute.get)}
    assert [t['objective'] for t in entry['trials']] == pytest.approx([brute[g] for g in gains])
    assert len(set(brute.values())) == len(gains)           # the grid is not flat


def test_coordinate_descent_starts_from_the_previous_best() -> None:
    stages = {'sideslip_observer': ({'sideslip_settling_distance': (3.0, 9.0)},
                                    {'sideslip_observer_gain': (0.1, 0.4)})}
    config = TuningConfig(scenarios=('wheeled_furrow',), seeds=(101,), length=20.0,
                          stages=stages)
    entry = tune(config, jobs=1)['kinds']['wheeled']['sideslip_observer']
    first, second = entry['trials'][:2], entry['trials'][2:]
    d0 = min(first, key=lambda t: t['objective'])['params']['sideslip_settling_distance']
    assert [t['params']['sideslip_settling_distance'] for t in second] == [d0, d0]
    assert entry['best'] == min(second, key=lambda t: t['objective'])['params']


def test_tool_offsets_are_the_mean_plow_offsets_of_the_tuning_runs() -> None:
    """Every controller's tool offset is its mean plow offset on the tuning seeds at its
    best parameters, and the scored plow error is measured from it (C is untouched)."""
    config = TuningConfig(scenarios=('field_wheeled_furrow',), seeds=(101,), length=20.0,
                          stages={'integral': ({'integral_gain': (0.0, 0.5)},)})
    result = tune(config, jobs=1)
    offsets = result['tool_offsets']['wheeled']
    assert set(offsets) == set(ev.CONTROLLERS)
    best = ControllerSettings(**result['kinds']['wheeled']['integral']['best'])
    raw = {c: ev.run_controller('field_wheeled_furrow', c, 101, best, 20.0)
           for c in ('integral', 'tracker')}
    for c, r in raw.items():
        assert offsets[c] == pytest.approx(r['plow']['mean'])
    assert abs(offsets['tracker']) > 0.002   # the plow sways off y_P on its hitch (plow-in)
    settings = settings_from(result)['wheeled']
    assert settings.tool_offsets == offsets
    scored = ev.run_controller('field_wheeled_furrow', 'tracker', 101, settings, 20.0)
    assert scored['plow']['mean'] == pytest.approx(raw['tracker']['plow']['mean']
                                                   - offsets['tracker'], abs=1e-12)
    assert scored['c'] == raw['tracker']['c']


# -- determinism and the command line ------------------------------------------------------
def test_same_numbers_whatever_the_workers() -> None:
    kw = dict(seeds=(1, 2), length=20.0, controllers=('yaw_observer',))
    assert ev.evaluate(['wheeled_furrow'], jobs=1, **kw) == \
        ev.evaluate(['wheeled_furrow'], jobs=2, **kw)


TINY = ['--scenario', 'wheeled_furrow', '--quick', '--quick-tuning', '--seeds', '1',
        '--length', '20', '--tuning-seeds', '1', '--tuning-length', '20']
CACHED_GAIN = 0.35   # in no grid: it can only come from the cache


def tiny_config() -> TuningConfig:
    """The tuning configuration the command line makes of TINY."""
    return TuningConfig(scenarios=('wheeled_furrow',), seeds=(101,), length=20.0,
                        stages=dict(QUICK_STAGES))


def test_load_or_tune_writes_then_reads_the_cache(tmp_path: Path) -> None:
    cache = tmp_path / 'sub' / 'tuning.json'
    config = TuningConfig(scenarios=('wheeled_furrow',), seeds=(101,), length=20.0,
                          stages={'yaw_observer': ({'yaw_time_constant': (0.5, 2.0)},)})
    first, fresh = load_or_tune(cache, config, jobs=1)
    assert fresh and json.loads(cache.read_text())['entries'] == [first]
    again, fresh = load_or_tune(cache, config, jobs=1)
    assert not fresh and again == first
    other = TuningConfig(scenarios=('wheeled_furrow',), seeds=(102,), length=20.0,
                         stages=config.stages)
    _, fresh = load_or_tune(cache, other, jobs=1)
    assert fresh and len(json.loads(cache.read_text())['entries']) == 2


def test_a_widened_grid_runs_only_its_new_points(tmp_path: Path) -> None:
    """A cached configuration with the same trial key lends its trials: the widened grid's
    tuning equals a fresh one, and only the new point ran (a changed trial key lends none)."""
    cache = tmp_path / 'tuning.json'
    narrow = TuningConfig(scenarios=('wheeled_furrow',), seeds=(101,), length=20.0,
                          stages={'integral': ({'integral_gain': (0.0, 1.0)},)})
    wide = replace(narrow, stages={'integral': ({'integral_gain': (0.0, 0.3, 1.0)},)})
    first, _ = load_or_tune(cache, narrow, jobs=1)
    assert first['reused_trials'] == 0
    widened, fresh = load_or_tune(cache, wide, jobs=1)
    assert fresh and widened['reused_trials'] == 2
    alone = tune(wide, jobs=1)
    assert alone['reused_trials'] == 0
    assert {k: v for k, v in widened.items() if k != 'reused_trials'} == \
        {k: v for k, v in alone.items() if k != 'reused_trials'}
    other = replace(wide, seeds=(102,))
    assert cached_trials(json.loads(cache.read_text())['entries'], other) == {}
    assert len(cached_trials(json.loads(cache.read_text())['entries'], wide)) == 3


@pytest.fixture(scope='module')
def cli_run(tmp_path_factory) -> tuple[Path, dict, str]:
    """The command line on a cache written here (the tuning itself is tested above)."""
    out = tmp_path_factory.mktemp('evaluate')
    png = out / 'xte.png'
    best = {'integral': {'integral_gain': CACHED_GAIN}, 'yaw_observer': {},
            'sideslip_observer': {}, 'feedforward': {'use_heading_offset': True}}
    entry = {'config': tiny_config().key(),
             'kinds': {'wheeled': {c: {'best': b, 'objective': 0.0, 'trials': []}
                                   for c, b in best.items()}}}
    (out / 'tuning.json').write_text(json.dumps({'entries': [entry]}), encoding='utf-8')
    import contextlib
    import io
    buf, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(err):
        assert main(['evaluate', '--json', *TINY, '--out', str(out), '--plot', str(png),
                     '--jobs', '1']) == 0
    return out, json.loads(buf.getvalue()), err.getvalue()


def test_cli_json_plot_and_tuning_cache(cli_run) -> None:
    out, summary, log = cli_run
    assert 'tuning: read from' in log and f'evaluation: {len(ev.CONTROLLERS)} runs in ' in log
    assert sorted(p.name for p in out.iterdir()) == ['tuning.json', 'xte.png']
    entry = summary['scenarios'][0]
    assert entry['name'] == 'wheeled_furrow' and entry['seeds'] == [1]
    assert set(entry['controllers']) == set(ev.CONTROLLERS)
    for m in entry['controllers'].values():
        assert m['c']['p95'] <= m['c']['max'] and m['runs'] == 1
    assert entry['controllers']['feedforward']['processor']['invalid_cycles'] == 0
    tuned = summary['tuning']['wheeled']
    assert entry['settings']['integral_gain'] == CACHED_GAIN
    assert tuned['integral']['best']['integral_gain'] == CACHED_GAIN


def test_evaluation_figure_is_readable(cli_run) -> None:
    """evaluate.png: grouped bars with a legend of every controller, labels and units, the
    feed-forward / best-peer ratio written over the feed-forward's bars."""
    from figure_checks import assert_readable
    from plow_slip_ros.tools import plots
    _, summary, _ = cli_run
    from plow_slip_ros.tools.evaluation_plot import evaluation_figure
    fig = evaluation_figure(summary)
    assert_readable(fig)
    (legend,) = fig.legends
    assert len(legend.get_texts()) == len(ev.CONTROLLERS)
    assert all('missed' not in ax.get_title() for ax in fig.axes)
    assert any(t.get_text().startswith('x') for ax in fig.axes for t in ax.texts)
    assert 'sd over 1 seed' in fig._suptitle.get_text()
    plots.plt.close(fig)


def test_markdown_table_rows_and_targets(cli_run) -> None:
    _, summary, _ = cli_run
    text = format_table(summary)
    assert text.startswith('| scenario | controller |')
    lines = text.splitlines()
    rows = [ln.split(' | ') for ln in lines if ln.startswith('| wheeled_furrow | ')]
    assert [r[1] for r in rows[:len(ev.CONTROLLERS)]] == list(ev.CONTROLLERS)
    ff = summary['scenarios'][0]['controllers']['feedforward']
    row = next(r for r in rows if r[1] == 'feedforward')
    assert float(row[2].split()[0]) == pytest.approx(100 * ff['c']['rms_mean'], abs=0.051)
    entry = summary['scenarios'][0]
    targets = [r for r in rows[len(ev.CONTROLLERS):] if r[1] in ('full', 'draft pins')]
    verdicts = [r[-1].rstrip(' |') for r in targets]
    assert verdicts == ['-' if t['met'] is None else 'met' if t['met'] else 'MISSED'
                        for key in ('targets', 'targets_draft_only')
                        for k, t in entry[key].items() if k != 'met']
    assert {r[1] for r in targets} == {'full', 'draft pins'}
    assert len(rows) == len(ev.CONTROLLERS) + len(targets) + 2   # + the 2 slope rows


def test_a_corrupt_cache_is_one_line_error(tmp_path: Path, capsys) -> None:
    (tmp_path / 'tuning.json').write_text('{not json', encoding='utf-8')
    assert main(['evaluate', *TINY, '--out', str(tmp_path)]) == 2
    assert 'not a tuning cache' in capsys.readouterr().err
    assert (tmp_path / 'tuning.json').read_text(encoding='utf-8') == '{not json'
    with pytest.raises(InputError):
        load_or_tune(tmp_path / 'tuning.json', TuningConfig(seeds=(101,)))


@pytest.mark.parametrize('argv', [['--scenario', 'no_such_field'], ['--length', '1'],
                                  ['--length', 'nan'], ['--seeds', '0'], ['--seeds', 'x'],
                                  ['--plot', ' ']])
def test_cli_bad_input_is_one_line_and_exit_2(argv: list[str], capsys) -> None:
    assert main(['evaluate', *argv, '--out', '/nonexistent-dir-never']) == 2
    captured = capsys.readouterr()
    assert captured.err.startswith('plow-slip') and captured.err.count('\n') == 1
    assert 'error: ' in captured.err and captured.out == ''


def test_the_draft_only_feedforward_reads_the_draft_pins_only() -> None:
    """``feedforward_draft_only`` is the node with ``wrench_sensor.kind: draft_only``."""
    sc = get_scenario('field_wheeled_furrow')
    full = ev.make_driver('feedforward', sc, ControllerSettings(observer_time_constant=1.0))
    pins = ev.make_driver('feedforward_draft_only', sc, ControllerSettings())
    assert full.processor.settings.wrench_sensor_kind == 'full'
    assert full.processor.settings.observer_time_constant == 1.0
    assert pins.processor.settings.wrench_sensor_kind == 'draft_only'
    assert pins.processor.settings.observer_time_constant == 0.0


def test_a_pass_short_of_its_length_fails_a_tuning_trial_not_the_tuning() -> None:
    """A controller that stalls (here: a pass asked to be longer than its time allows) gives
    ``{'short': reached}`` to the tuning, and an InputError to a scored run."""
    sc = get_scenario('wheeled_furrow')
    short = ev.run_tasks([(sc.name, 'tracker', 1, ControllerSettings(), 20.0, False, True)],
                         jobs=1)
    assert 'short' not in short[0]
    import plow_slip_ros.tools.evaluate as module
    margin = module.SPEED_MARGIN
    try:
        module.SPEED_MARGIN = 3.0       # the pass lasts a third of the time it needs
        out = ev.run_controller(sc, 'tracker', 1, ControllerSettings(), 20.0, allow_short=True)
        assert 0.0 < out['short'] < 20.0
        with pytest.raises(InputError, match='reached only'):
            ev.run_controller(sc, 'tracker', 1, ControllerSettings(), 20.0)
    finally:
        module.SPEED_MARGIN = margin


def test_the_observer_replaces_the_adaptation() -> None:
    """With its residual observer the feed-forward runs without the online adaptation (the
    node refuses the two together); without it, the preset's adaptation stays on."""
    sc = get_scenario('field_wheeled_furrow')
    observed = ev.make_processor(sc, ControllerSettings(observer_time_constant=2.0))
    alone = ev.make_processor(sc, ControllerSettings())
    assert not observed.settings.adaptation_enabled and alone.settings.adaptation_enabled
    assert observed.settings.observer_drift_time_constant > 0.0


def test_the_shipped_tuning_is_the_default_configurations() -> None:
    """bench/results/evaluate_tuning.json is the cache of ``bench/evaluate.py``'s tuning.

    Copied to DIR/tuning.json it lets ``bench/evaluate.py --out DIR`` evaluate without the
    hours of tuning; a change of the grids, seeds or settings must retune and replace it.
    """
    path = Path(__file__).resolve().parent.parent / 'bench' / 'results' / 'evaluate_tuning.json'
    (entry,) = json.loads(path.read_text(encoding='utf-8'))['entries']
    stale = differences(entry, TuningConfig())
    assert not stale, ('the shipped tuning is stale, made with another ' + ', '.join(stale) +
                       ': tune with `bench/evaluate.py --out out/bench` (cached points are '
                       'reused) and copy out/bench/tuning.json to '
                       'bench/results/evaluate_tuning.json')
    assert entry['config'] == json.loads(json.dumps(TuningConfig().key()))
    tuned = settings_from(entry)
    assert set(tuned) == {'wheeled', 'tracked'}
    for kind, settings in tuned.items():
        assert set(settings.tool_offsets) == set(ev.CONTROLLERS), kind
        # the draft pins' own tuning: not the dynamometer's, whichever that found
        assert entry['kinds'][kind]['feedforward_draft_only']['best'] == {
            'draft_only_observer_time_constant': settings.draft_only_observer_time_constant,
            'draft_only_identification': settings.draft_only_identification}
        assert entry['kinds'][kind]['feedforward']['best'] == {
            'observer_time_constant': settings.observer_time_constant,
            'use_heading_offset': settings.use_heading_offset,
            'identification': settings.identification}


def test_feedforward_anatomy_splits_the_correction_into_model_and_observer(
        tmp_path, capsys) -> None:
    """bench/feedforward_anatomy.py: the observer's part r of the correction is 0 with the
    observer off and not with it on; the yaw-rate observer's d is a pass of its own; a file
    that is no tuning cache is one line on stderr, exit 2, no figure."""
    anatomy = bench_module('feedforward_anatomy')
    runs = {}
    for tau in (0.0, 0.5):
        cache = tmp_path / f'tuning_{tau}.json'
        best = {'feedforward': {'observer_time_constant': tau},
                'yaw_observer': {'yaw_time_constant': 0.5}}
        entry = {'config': {}, 'kinds': {'wheeled': {c: {'best': b, 'objective': 0.0,
                                                         'trials': []}
                                                     for c, b in best.items()}}}
        cache.write_text(json.dumps({'entries': [entry]}), encoding='utf-8')
        runs[tau] = anatomy.anatomy('field_wheeled_furrow', 1, cache, 30.0)
    off, on = (runs[t]['series']['feedforward'] for t in (0.0, 0.5))
    assert np.all(off['r'][np.isfinite(off['r'])] == 0.0)
    late = on['along'] > 20.0
    assert np.nanmax(np.abs(on['r'][late])) > 1e-4
    assert runs[0.5]['phases']['pass']['c']['mean'] != runs[0.5]['phases']['pass']['d_yaw']['mean']
    bad = tmp_path / 'bad.json'
    bad.write_text('{}', encoding='utf-8')
    png = tmp_path / 'a.png'
    capsys.readouterr()
    assert anatomy.main(['--tuning', str(bad), '--out', str(png), '--length', '30']) == 2
    err = capsys.readouterr().err
    assert not png.exists() and err.count('\n') == 1 and 'not a tuning cache' in err


def test_quick_passes_reach_their_events() -> None:
    """--quick scores each scenario's event: 150 m + its 10 m window + 15 m, else 100 m."""
    assert ev.reaching_length(get_scenario('field_wheeled_soil_change')) == 175.0
    assert ev.reaching_length(get_scenario('field_wheeled_draft_step')) == 175.0
    assert ev.reaching_length(get_scenario('field_crawler_offset_plow')) == 100.0
    for name in ev.DEFAULT_SCENARIOS:
        sc = get_scenario(name)
        for x in ev.scenario_events(sc).values():
            assert x + ev.EVENT_WINDOW < ev.reaching_length(sc)


def test_quick_reads_the_shipped_tuning(tmp_path: Path) -> None:
    """A default scenario is scored with the shipped tuning: nothing is tuned, the log says
    which file, the progress line counts the runs, no tuning.json is written."""
    shipped = Path(__file__).resolve().parent.parent / 'bench' / 'results' / \
        'evaluate_tuning.json'
    (entry,) = json.loads(shipped.read_text(encoding='utf-8'))['entries']
    stale = differences(entry, TuningConfig())
    if stale:   # it would tune for hours; --tuning FILE is tested in test_evaluate_limit
        pytest.skip('the shipped tuning is stale (' + ', '.join(stale) + ')')
    import contextlib
    import io
    buf, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(err):
        assert main(['evaluate', '--quick', '--scenario', 'field_crawler_offset_plow',
                     '--seeds', '1', '--length', '20', '--jobs', '1', '--json',
                     '--out', str(tmp_path)]) == 0
    log = err.getvalue()
    assert 'evaluate_tuning.json (the shipped tuning)' in log, log
    assert f'evaluation: {len(ev.CONTROLLERS)} runs in ' in log
    summary = json.loads(buf.getvalue())
    assert summary['tuning_source'].endswith('evaluate_tuning.json')
    assert not (tmp_path / 'tuning.json').exists()
    tuned = entry['kinds']['tracked']['sideslip_observer']['best']
    settings = summary['scenarios'][0]['settings']
    assert all(settings[k] == v for k, v in tuned.items())


def test_quick_scenario_moves_the_events_into_a_short_pass() -> None:
    """With the simulator's Scenario.with_event_at, a quick pass has its events at 75 m and
    lasts 100 m; the scenario without an event is untouched."""
    crawler = get_scenario('field_crawler_offset_plow')
    assert ev.quick_scenario(crawler) is crawler
    sc = get_scenario('field_wheeled_draft_step')
    if not hasattr(sc, 'with_event_at'):
        assert ev.quick_scenario(sc) is sc
        pytest.skip('this simulator cannot move events (Scenario.with_event_at)')
    moved = ev.quick_scenario(sc)
    assert ev.scenario_events(moved)['draft_step'] == pytest.approx(ev.QUICK_EVENT_X)
    assert ev.reaching_length(moved) == 100.0 and moved.name == sc.name


def test_the_identification_switch_needs_the_observer_and_keeps_old_keys() -> None:
    """identification -> identification.enabled of the feed-forward's processor; refused
    without its residual observer (as the node refuses it); absent from the key when unset."""
    with pytest.raises(ValueError, match='observer_time_constant > 0'):
        ControllerSettings(identification=True)
    with pytest.raises(ValueError, match='draft_only_observer_time_constant > 0'):
        ControllerSettings(observer_time_constant=0.1, identification=True,
                           draft_only_observer_time_constant=0.0)
    plain = ControllerSettings(observer_time_constant=0.1)
    assert 'identification' not in plain.as_dict()
    assert 'draft_only_identification' not in plain.as_dict()
    on = ControllerSettings(observer_time_constant=0.1, identification=True,
                            draft_only_identification=False)
    assert on.as_dict()['identification'] is True
    assert on.as_dict()['draft_only_identification'] is False
    sc = get_scenario('field_wheeled_furrow')
    assert ev.make_processor(sc, on).settings.identification_enabled
    assert not ev.make_processor(sc, plain).settings.identification_enabled
    full = ev.make_driver('feedforward', sc, on)
    pins = ev.make_driver('feedforward_draft_only', sc, on)
    assert full.processor.settings.identification_enabled
    assert not pins.processor.settings.identification_enabled       # its own switch
    assert pins.processor.settings.wrench_sensor_kind == 'draft_only'


def test_a_changed_preset_is_a_new_tuning_configuration(tmp_path) -> None:
    """The feed-forwards run on the preset: its bytes are in the trial key, so a cached tuning
    made on another preset is stale ('presets'), not silently reused."""
    from plow_slip_ros.formats.params_file import preset_path
    mine = tmp_path / 'mine.yaml'
    mine.write_bytes(preset_path('wheeled').read_bytes())
    before = TuningConfig(base=ControllerSettings(preset=str(mine)))
    entry = {'config': json.loads(json.dumps(before.key()))}
    assert differences(entry, before) == []
    text = mine.read_text(encoding='utf-8')
    # what the trials set themselves (the observer's τ) may be written in: not stale
    mine.write_text(text.replace('      time_constant: 0.0      # [s] residual',
                                 '      time_constant: 0.5      # [s] residual', 1),
                    encoding='utf-8')
    assert mine.read_text(encoding='utf-8') != text
    assert differences(entry, before) == []
    # what they read from it is: stale
    mine.write_text(text.replace('relaxation_length: 0.7', 'relaxation_length: 0.8', 1),
                    encoding='utf-8')
    assert differences(entry, before) == ['presets']
    assert TuningConfig().trial_key()['presets'] != before.trial_key()['presets']
