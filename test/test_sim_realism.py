"""The realism options of the plant (issue 9), each measured on its own.

Steering actuator (dead time, lag, dead band), GNSS (latency, lever arm, RTK error statistics),
draft (CV, spectral content, plow-in ramp), soil strength variation, tyre relaxation and
cornering stiffness, load transfer, the plow yawing on its hitch, cross slope, draft pins,
determinism. The expected values come from the parameters, not from earlier runs.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.optimize import brentq
from scipy.signal import welch

from plow_slip_ros.sim import FixedSteering, get_scenario, run, scenario_names
from plow_slip_ros.sim.noise import streams
from plow_slip_ros.sim.plant import Actuator, Plant
from plow_slip_ros.sim.scenarios import FIELD_SCENARIOS, WHEELED_40, WHEELED_40_FIELD
from plow_slip_ros.sim.sensors import GnssSpec, SensorSpec, SensorSuite
from plow_slip_ros.sim.soil import SoilVariation

FIELD = 'field_wheeled_furrow'


@pytest.fixture(scope='module')
def field_run():
    """40 s of the wheeled field scenario under its pure pursuit (seed 3)."""
    samples: list = []
    result = run(FIELD, 40.0, 3, on_sample=samples.append)
    return result, samples


# ------------------------------------------------------------------------------- scenarios
def test_field_scenarios_have_realism_and_old_ones_do_not() -> None:
    assert set(FIELD_SCENARIOS) == {n for n in scenario_names() if n.startswith('field_')}
    assert len(FIELD_SCENARIOS) >= 4
    for name in scenario_names():
        sc = get_scenario(name)
        assert sc.realism == (name in FIELD_SCENARIOS), name
    for name in FIELD_SCENARIOS:
        sc = get_scenario(name)
        assert sc.pass_length >= 300.0 and sc.control == 'pure_pursuit'
        assert 2.0 <= sc.plow.lowering_time <= 3.0
        assert sc.pass_duration * 0.9 * sc.track_speed >= sc.pass_length
        assert sc.gnss is not None and sc.soil_variation
        # every field plow yaws on its hitch but the one with its stabilisers locked
        assert (sc.linkage is None) == (name == 'field_wheeled_rigid_plow'), name
        assert 0.01 <= math.tan(abs(sc.cross_slope)) <= 0.05
        act = sc.vehicle.actuator
        assert 0.05 <= act.dead_time <= 0.15 and 0.1 <= act.time_constant <= 0.3
    act = get_scenario(FIELD).vehicle.actuator
    assert math.radians(0.5) <= act.dead_band <= math.radians(1.0)


# -------------------------------------------------------------------------------- actuator
def step_response(act: Actuator, command: float, duration: float, dt: float = 0.002):
    state = act.start(0.0, dt)
    return np.array([state.step(command) for _ in range(int(round(duration / dt)))])


def test_actuator_dead_time_lag_and_dead_band() -> None:
    act = replace(WHEELED_40_FIELD.actuator, hysteresis=0.0)     # play: the next test
    dt, target = 0.002, 0.05
    out = step_response(act, target, 2.0, dt)
    t = (np.arange(out.size) + 1) * dt
    moving = t[np.nonzero(out)[0][0]]
    assert moving == pytest.approx(act.dead_time, abs=2 * dt)
    # First-order lag on the error beyond the dead band (below the rate limit here).
    span = target - act.dead_band
    assert span / act.time_constant < act.max_rate
    t63 = t[np.argmax(out >= 0.632 * span)]
    assert t63 - act.dead_time == pytest.approx(act.time_constant, rel=0.1)
    # It settles a dead band short of the target and stays there.
    assert target - out[-1] == pytest.approx(act.dead_band, abs=1e-4)
    # A command inside the dead band moves nothing.
    assert np.all(step_response(act, 0.8 * act.dead_band, 1.0) == 0.0)
    # The ideal actuator (the shipped scenarios') is the old rate limiter.
    assert WHEELED_40.actuator.is_ideal and not act.is_ideal
    # With the play the wheel settles within the dead band plus half the play.
    full = WHEELED_40_FIELD.actuator
    error = target - step_response(full, target, 2.0, dt)[-1]
    assert full.dead_band <= error <= full.dead_band + full.hysteresis / 2 + 1e-9


def test_actuator_play_reverses_late() -> None:
    act = Actuator(0.6, 0.5, time_constant=0.1, hysteresis=0.02)
    state = act.start(0.0, 0.002)
    for _ in range(1000):
        state.step(0.1)
    top = state.position
    first = [state.step(-0.1) for _ in range(20)]
    # The cylinder first crosses the play: the wheel holds for a while after the reversal.
    assert first[0] == top and first[-1] < top
    with pytest.raises(ValueError):
        Actuator(0.6, 0.5, dead_time=-0.1)


def test_actuator_in_the_run_delays_the_steering() -> None:
    act = get_scenario(FIELD).vehicle.actuator
    result = run(FIELD, 1.0, 1, FixedSteering(0.05))
    steering = result.column('steering_angle')
    started = result.time[np.nonzero(steering)[0][0]]
    assert act.dead_time <= started <= act.dead_time + 0.02 + 1e-9


# ------------------------------------------------------------------------------------ GNSS
def test_gnss_fix_lags_the_truth_by_the_latency(field_run) -> None:
    result, samples = field_run
    gnss = result.scenario.gnss
    ages = np.array([s.measurement.fix_age for s in samples])
    # Sampled at 50 Hz: the age runs from the latency to latency + one fix period.
    assert gnss.latency <= ages.min() <= gnss.latency + 0.02
    assert ages.max() <= gnss.latency + 1.0 / gnss.rate
    assert np.ptp(ages) >= 1.0 / gnss.rate - 0.02
    t = result.time
    x_true = result.pose[:, 0]
    x_meas = np.array([s.measurement.x for s in samples])
    steady = t > 5.0
    # Against the truth of the fix's epoch the error is the RTK error only ...
    x_epoch = np.interp(t - ages, t, x_true)
    assert np.std((x_meas - x_epoch)[steady]) < 0.03
    # ... against the current truth the fix lags by speed x age.
    speed = result.column('speed')
    lag = (x_true - x_meas)[steady]
    assert np.mean(lag) == pytest.approx(np.mean((speed * ages)[steady]), abs=0.02)
    assert np.mean(lag) > 0.1


def test_gnss_antenna_lever_arm_moves_the_raw_fix_with_the_roll(field_run) -> None:
    result, samples = field_run
    h = result.scenario.gnss.antenna_height
    t = result.time
    steady = t > 5.0
    roll = result.column('roll')
    raw = np.array([s.measurement.fix_y for s in samples])
    ages = np.array([s.measurement.fix_age for s in samples])
    y_epoch = np.interp(t - ages, t, result.pose[:, 1])
    offset = (raw - y_epoch)[steady]
    expected = -h * np.sin(roll)[steady]
    assert np.mean(offset) == pytest.approx(np.mean(expected), abs=0.03)
    assert abs(np.mean(expected)) > 0.25                  # 2.8 m x sin(0.12 rad)
    # The reported position of C is roll-compensated with the IMU roll.
    y_meas = np.array([s.measurement.y for s in samples])
    assert abs(np.mean((y_meas - y_epoch)[steady])) < 0.03


def test_rtk_error_std_and_correlation_time() -> None:
    gnss = GnssSpec()
    seconds = 4000.0
    n_fast = int(seconds * 100) + 1
    suite = SensorSuite(SensorSpec(), streams(5), n_fast, n_fast // 2 + 1, 1e4, 'wheeled',
                        gnss)
    dt = 1.0 / gnss.rate
    for column in (0, 1):
        e = suite.gnss_noise[:, column]
        assert np.std(e) == pytest.approx(gnss.rtk_error, rel=0.15)
        lag = int(round(gnss.rtk_correlation_time / dt))
        rho = np.corrcoef(e[:-lag], e[lag:])[0, 1]
        assert rho == pytest.approx(math.exp(-1.0), abs=0.1)
        rho1 = np.corrcoef(e[:-1], e[1:])[0, 1]
        assert -dt / math.log(rho1) == pytest.approx(gnss.rtk_correlation_time, rel=0.2)
    assert 0.01 <= gnss.rtk_error <= 0.02 and 10.0 <= gnss.rtk_correlation_time <= 100.0
    assert 10.0 <= gnss.rate <= 20.0 and 0.02 <= gnss.latency <= 0.1
    assert 2.5 <= gnss.antenna_height <= 3.0


# ----------------------------------------------------------------------------------- draft
def band_cv(draft: np.ndarray, rate: float, lo: float, hi: float) -> float:
    f, p = welch(draft / np.mean(draft), fs=rate, nperseg=256)
    band = (f >= lo) & (f <= hi)
    return math.sqrt(np.sum(p[band]) * (f[1] - f[0]))


def test_draft_cv_and_content_to_5_hz(field_run) -> None:
    result, _ = field_run
    steady = result.time > 5.0
    draft = result.column('draft')[steady]
    assert 0.10 <= np.std(draft) / np.mean(draft) <= 0.20
    assert band_cv(draft, 50.0, 1.0, 5.0) > 0.04
    assert band_cv(draft, 50.0, 2.0, 5.0) > 0.03
    old = run('wheeled_furrow', 40.0, 3)
    old_draft = old.column('draft')[old.time > 5.0]
    assert band_cv(old_draft, 50.0, 2.0, 5.0) < 0.03     # the shipped plant: a 0.4 Hz corner


def test_plow_in_ramp_at_the_headland(field_run) -> None:
    result, _ = field_run
    t, draft = result.time, result.column('draft')
    full = np.mean(draft[(t > 4.0) & (t < 8.0)])
    assert draft[0] == 0.0 and result.column('depth_factor')[0] == 0.0
    assert np.all(draft[t < 0.25] < 0.15 * full)
    reached = t[np.argmax(draft >= 0.9 * full)]
    assert 1.8 <= reached <= 3.0
    # Load transfer to the rear axle comes with the draft.
    rear = result.column('normal_load_rear')
    assert np.mean(rear[(t > 4.0) & (t < 8.0)]) > rear[0] + 0.5 * full * 0.3 / 2.45


def test_soil_strength_variation_amplitude_and_length(field_run) -> None:
    var = SoilVariation()
    field = var.field(np.random.default_rng(1), 0.0, 40000.0)
    g = field.values - 1.0
    assert np.std(g) == pytest.approx(var.std, rel=0.15)
    lag = int(round(var.correlation_length / var.step))
    assert np.corrcoef(g[:-lag], g[lag:])[0, 1] == pytest.approx(math.exp(-1.0), abs=0.1)
    assert 0.2 <= 2.0 * var.std <= 0.3 and 5.0 <= var.correlation_length <= 50.0
    result, _ = field_run
    strength, mu = result.column('soil_strength'), result.column('mu_left')
    assert np.ptp(strength) > 0.1
    assert np.corrcoef(strength, mu)[0, 1] > 0.9


# ------------------------------------------------------------------------------------ tyres
def lateral_per_load(plant: Plant, draft: float, alpha: float, lagged=None):
    frame = plant.frame(0.0, 0.0, 0.0, 0.0, draft, 0.0, 2.2, 0.0)
    u0 = brentq(lambda u: plant.contact(frame, u, 0.0, 0.0)[0] - draft, 1.0, 2.3)
    fy = plant.contact(frame, u0 * math.cos(alpha), -u0 * math.sin(alpha), 0.0, lagged)[1]
    return fy / frame.patch_loads.sum() / alpha, frame, u0


def test_cornering_stiffness_per_unit_load() -> None:
    sc = get_scenario(FIELD)
    field = Plant(sc.vehicle, sc.soils, sc.plow)
    old = Plant(WHEELED_40, sc.soils, sc.plow)
    zero_traction = lateral_per_load(field, 0.0, 0.002)[0]
    assert 2.0 <= zero_traction <= 6.0
    assert 1.0 <= lateral_per_load(field, 12e3, 0.002)[0] < zero_traction
    # The slip velocity law tends to f/delta at free rolling (too stiff): the reason for
    # the displacement law of the field tyres.
    assert lateral_per_load(old, 0.0, 0.002)[0] > 1.3 * zero_traction


def test_relaxation_length_lags_the_lateral_force() -> None:
    sc = get_scenario(FIELD)
    plant = Plant(sc.vehicle, sc.soils, sc.plow)
    alpha = 0.005
    steady, frame, u0 = lateral_per_load(plant, 0.0, alpha)
    u, v = u0 * math.cos(alpha), -u0 * math.sin(alpha)
    lag = frame.patch_lateral @ np.array((u0, 0.0, 0.0))       # straight before the step
    rate = plant.relaxation_rate(u)
    dt = 1e-3
    tau = sc.vehicle.relaxation_length / u
    for _ in range(int(round(tau / dt))):
        lag = lag + dt * rate * (frame.patch_lateral @ np.array((u, v, 0.0)) - lag)
    now = plant.contact(frame, u, v, 0.0, lag)[1] / frame.patch_loads.sum() / alpha
    assert now / steady == pytest.approx(1.0 - math.exp(-1.0), abs=0.03)
    assert plant.contact(frame, u, v, 0.0, frame.patch_lateral @ np.array((u, v, 0.0))) \
        == pytest.approx(plant.contact(frame, u, v, 0.0))
    np.testing.assert_allclose(plant.contact(frame, u, v, 0.1, lag),
                               plant.contact_reference(frame, u, v, 0.1, lag), rtol=1e-9)
    assert 0.5 <= sc.vehicle.relaxation_length <= 1.0


def test_weight_transfer_to_the_rear_axle_under_draft() -> None:
    sc = get_scenario(FIELD)
    plant = Plant(sc.vehicle, sc.soils, sc.plow)
    draft = 12e3
    still, pulling = plant.patch_loads(0.0, 0.0), plant.patch_loads(0.0, draft)
    moved = draft * sc.plow.draft_height / sc.vehicle.wheelbase
    assert pulling[2:].sum() - still[2:].sum() == pytest.approx(moved)
    assert pulling[:2].sum() - still[:2].sum() == pytest.approx(-moved)


# ------------------------------------------------------------------------ plow and hitch
def test_plow_yaws_on_the_hitch_and_pulls_through_the_pivot(field_run) -> None:
    result, _ = field_run
    sc = result.scenario
    link, plow = sc.linkage, sc.plow
    steady = result.time > 8.0
    yaw = result.column('plow_yaw')[steady]
    beta_p = link.side_slip(plow, 0.0)
    assert np.all(np.abs(yaw) <= link.yaw_limit)
    # Straight and steady (ω_p = 0): the pivot's side velocity is K's, u·(ψ − γ) = u·β_p.
    drift = result.column('drift_angle')[steady]
    assert np.mean(yaw) == pytest.approx(np.mean(drift) - beta_p, abs=0.2 * abs(beta_p))
    fx, fy = result.column('hitch_force_x'), result.column('hitch_force_y')
    np.testing.assert_allclose(result.column('hitch_torque_z'),
                               (link.pivot_x - sc.hitch.x) * fy - link.pivot_y * fx, atol=1e-6)
    # The furrow is where the plow is, not where C is.
    a, b = link.arm(plow)
    offset = result.column('plow_cross_track') - result.column('cross_track')
    assert np.mean(offset[steady]) == pytest.approx(b, abs=0.15)
    assert np.ptp(offset[steady]) > 0.005
    fx0, fy0 = link.force(plow, 1e4, 0.0)
    assert (fx0, fy0) == pytest.approx((-1e4, 1e4 * b / abs(a)))


def test_cross_slope_rolls_and_pulls_downhill() -> None:
    base = get_scenario('symmetric_control')
    sloped = replace(base, cross_slope=math.atan(0.04))
    flat, tilted = run(base, 6.0, 2), run(sloped, 6.0, 2)
    assert np.mean(tilted.column('roll')) == pytest.approx(sloped.cross_slope, abs=1e-9)
    assert tilted.pose[-1, 1] < flat.pose[-1, 1] - 0.01
    assert tilted.column('lateral_slip')[-1] < 0.0


# -------------------------------------------------------------------------- measurements
def test_draft_pins_measure_the_longitudinal_force_only(field_run) -> None:
    result, samples = field_run
    spec, d0 = result.scenario.sensors, result.scenario.nominal_draft()
    pins = np.array([s.measurement.draft_pin_x for s in samples])
    error = pins - result.column('hitch_force_x')
    assert np.std(error) == pytest.approx(spec.draft_pin_noise * d0, rel=0.15)
    m = samples[-1].measurement
    assert m.force_y != 0.0 and m.torque_z != 0.0      # the dynamometer is still there


def test_crawler_belt_ratio_is_measured() -> None:
    result = run('field_crawler_offset_plow', 4.0, 2, FixedSteering(0.01))
    ratio = result.column('track_speed_ratio')
    measured = result.sensors.joint
    assert np.std(measured - ratio) == pytest.approx(result.scenario.sensors.speed_ratio_noise,
                                                     rel=0.3)
    assert ratio[-1] == pytest.approx(0.01 - result.scenario.vehicle.actuator.dead_band,
                                      abs=1e-3)


def test_field_runs_are_deterministic_and_prefixes() -> None:
    a, b = run(FIELD, 2.0, 4), run(FIELD, 2.0, 4)
    c, short = run(FIELD, 2.0, 5), run(FIELD, 1.0, 4)
    for name in ('truth', 'extra', 'pose', 'commands'):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    np.testing.assert_array_equal(a.sensors.odom, b.sensors.odom)
    np.testing.assert_array_equal(a.sensors.draft_pin, b.sensors.draft_pin)
    assert not np.array_equal(a.sensors.odom, c.sensors.odom)
    n = short.truth.shape[0]
    np.testing.assert_array_equal(short.extra, a.extra[:n])
    np.testing.assert_array_equal(short.sensors.odom, a.sensors.odom[:n])
