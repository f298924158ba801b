"""Tests of the plant simulator (plow_slip_ros.sim): bags, determinism, physics, drivers.

Where possible the expected values are computed here independently of the simulator: the
Janosi-Hanamoto thrust of a uniformly loaded patch in straight motion, ASAE D497, the tilt
load transfer, mirror symmetry. Durations are short to keep the file fast.
"""
from __future__ import annotations

import math
import re
import sys
from dataclasses import FrozenInstanceError, replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore
from scipy.optimize import brentq

from plow_slip_ros.sim import (
    SCENARIOS, TOPICS, TRUTH_LABELS, ABLine, BagExistsError, Driver, FixedSteering,
    Measurement, PurePursuit, SimParameterError, UnknownScenarioError, get_scenario, run,
    scenario_names, simulate)
from plow_slip_ros.sim.bag import EPOCH_NS
from plow_slip_ros.sim.draft import asae_draft
from plow_slip_ros.sim.plant import GRAVITY, Plant, side_loads
from plow_slip_ros.sim.soil import FieldSoils, SoilChange, SoilStrip

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
SIM_DIR = Path(__file__).resolve().parents[1] / 'plow_slip_ros' / 'sim'


def read_bag(path: Path) -> dict[str, list[tuple[int, object]]]:
    """All messages of a bag by topic: (log time [ns], deserialized message)."""
    out: dict[str, list[tuple[int, object]]] = {}
    with AnyReader([path], default_typestore=TYPESTORE) as reader:
        for conn, stamp, raw in reader.messages():
            out.setdefault(conn.topic, []).append((stamp, reader.deserialize(raw, conn.msgtype)))
    return out


def quiet(name: str):
    """A scenario with every plant noise off and the draft line on the ground."""
    sc = get_scenario(name)
    plow = replace(sc.plow, draft_noise=0.0, depth_noise=0.0, beta_noise=0.0)
    return replace(sc, plow=plow, roll_noise=0.0)


# ------------------------------------------------------------------------------------ bags
@pytest.mark.parametrize('name, joint', [('wheeled_furrow', 'front_steering_joint'),
                                         ('crawler_offset_plow', 'track_speed_ratio')])
def test_bag_roundtrip(tmp_path: Path, name: str, joint: str) -> None:
    duration = 2.0
    summary = simulate(name, duration, 7, tmp_path / 'bag')
    bag = tmp_path / 'bag'
    assert sorted(p.name for p in bag.iterdir()) == ['bag.mcap', 'metadata.yaml']
    assert [p.name for p in tmp_path.iterdir()] == ['bag']          # no temporary left over
    with AnyReader([bag], default_typestore=TYPESTORE) as reader:
        conns = {c.topic: c for c in reader.connections}
        assert {t.name: t.msgtype for t in TOPICS} == {k: c.msgtype for k, c in conns.items()}
        for c in conns.values():
            assert 'reliable' in str(c.ext.offered_qos_profiles).lower()
    msgs = read_bag(bag)
    for spec in TOPICS:
        items = msgs[spec.name]
        assert len(items) == round(spec.rate * duration) + 1 == summary.message_counts[spec.name]
        stamps = np.array([s for s, _ in items])
        assert stamps[0] == EPOCH_NS
        assert np.all(np.diff(stamps) == round(1e9 / spec.rate))
        for stamp, msg in items:
            if hasattr(msg, 'header'):
                assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == stamp
                assert msg.header.frame_id == spec.frame_id
    for _, odom in msgs['/odom'] + msgs['/truth/odom']:
        assert (odom.header.frame_id, odom.child_frame_id) == ('odom', 'base_link')
    _, odom = msgs['/odom'][-1]
    assert odom.pose.covariance[0] > 0.0 and odom.twist.covariance[35] > 0.0
    _, imu = msgs['/imu/data'][0]
    assert imu.orientation_covariance[0] > 0.0
    assert 9.0 < imu.linear_acceleration.z < 10.5
    _, state = msgs['/truth/state'][0]
    assert state.layout.dim[0].label == ','.join(TRUTH_LABELS)
    assert state.layout.dim[0].size == len(state.data) == len(TRUTH_LABELS)
    _, js = msgs['/joint_states'][0]
    assert list(js.name) == [joint] and len(js.position) == 1
    _, truth_odom = msgs['/truth/odom'][-1]
    assert truth_odom.pose.pose.position.x == pytest.approx(summary.final_pose[0], abs=1e-12)


def test_same_seed_identical_bytes_other_seed_differs(tmp_path: Path) -> None:
    paths = {}
    for label, seed in (('a', 3), ('b', 3), ('c', 4)):
        simulate('wheeled_soil_change', 1.5, seed, tmp_path / label / 'bag')
        paths[label] = tmp_path / label / 'bag'
    for f in ('bag.mcap', 'metadata.yaml'):
        assert (paths['a'] / f).read_bytes() == (paths['b'] / f).read_bytes()
    assert (paths['a'] / 'bag.mcap').read_bytes() != (paths['c'] / 'bag.mcap').read_bytes()


def test_shorter_run_is_a_prefix_of_a_longer_one() -> None:
    short, long = run('wheeled_soil_change', 1.0, 5), run('wheeled_soil_change', 2.0, 5)
    n = short.truth.shape[0]
    np.testing.assert_array_equal(short.truth, long.truth[:n])
    np.testing.assert_array_equal(short.sensors.odom, long.sensors.odom[:n])
    np.testing.assert_array_equal(short.sensors.imu, long.sensors.imu[:short.sensors.imu.shape[0]])


def test_existing_output_is_refused_and_untouched(tmp_path: Path) -> None:
    out = tmp_path / 'bag'
    out.mkdir()
    (out / 'keep.txt').write_text('mine')
    with pytest.raises(BagExistsError) as info:
        simulate('symmetric_control', 0.5, 0, out)
    assert isinstance(info.value, FileExistsError)
    assert [p.name for p in out.iterdir()] == ['keep.txt']
    assert [p.name for p in tmp_path.iterdir()] == ['bag']


def test_failure_while_writing_leaves_nothing(tmp_path: Path, monkeypatch) -> None:
    from rosbags.rosbag2 import Writer

    calls = {'n': 0}
    original = Writer.write

    def failing_write(self, connection, timestamp, data):
        calls['n'] += 1
        if calls['n'] > 100:
            raise OSError('disk full (simulated)')
        return original(self, connection, timestamp, data)

    monkeypatch.setattr(Writer, 'write', failing_write)
    with pytest.raises(OSError, match='disk full'):
        simulate('symmetric_control', 1.0, 0, tmp_path / 'bag')
    assert list(tmp_path.iterdir()) == []


def test_unknown_scenario_is_a_value_error_listing_the_names(tmp_path: Path) -> None:
    for call in (lambda: simulate('no_such_field', 1.0, 0, tmp_path / 'x'),
                 lambda: run('no_such_field', 1.0, 0)):
        with pytest.raises(UnknownScenarioError) as info:
            call()
        assert isinstance(info.value, ValueError)
        message = str(info.value)
        assert '\n' not in message and 'no_such_field' in message
        assert all(name in message for name in scenario_names())
    assert not (tmp_path / 'x').exists()


@pytest.mark.parametrize('duration, seed', [(0.0, 0), (-1.0, 0), (math.nan, 0), (1.0, -1),
                                            (1.0, 1.5), (1.0, True)])
def test_bad_duration_or_seed(duration: float, seed: int) -> None:
    with pytest.raises(SimParameterError):
        run('symmetric_control', duration, seed)


def test_unknown_keyword_rejected(tmp_path: Path) -> None:
    with pytest.raises(TypeError):
        simulate('symmetric_control', 1.0, 0, tmp_path / 'x', drivr=None)  # type: ignore


def test_scenarios_md_matches_the_code() -> None:
    text = (SIM_DIR / 'SCENARIOS.md').read_text()
    assert set(re.findall(r'^## `(\w+)`$', text, re.M)) == set(SCENARIOS)
    assert {'crawler_offset_plow', 'wheeled_furrow', 'wheeled_soil_change',
            'symmetric_control'} <= set(SCENARIOS)
    for sc in SCENARIOS.values():
        assert sc.description in text


def test_sim_never_imports_the_model() -> None:
    for path in SIM_DIR.glob('*.py'):
        assert 'plow_slip_ros.model' not in path.read_text().replace(
            ':mod:`plow_slip_ros.model`', ''), path
    before = set(sys.modules)
    run('symmetric_control', 0.1, 0)
    assert not any(m.startswith('plow_slip_ros.model') for m in set(sys.modules) - before)


# --------------------------------------------------------------------------------- physics
def test_symmetric_control_does_not_drift_and_bag_is_small(tmp_path: Path) -> None:
    summary = simulate('symmetric_control', 60.0, 11, tmp_path / 'sym')
    assert summary.bag_bytes < 5e6
    y = np.array([m.pose.pose.position.y for _, m in read_bag(tmp_path / 'sym')['/truth/odom']])
    assert np.max(np.abs(y)) < 0.02
    assert summary.final_pose[0] > 100.0                     # about 2 m/s for 60 s
    assert abs(summary.final_pose[2]) < 1e-3


@pytest.mark.parametrize('name', ['crawler_offset_plow', 'wheeled_furrow'])
def test_offset_units_curve_towards_the_plowed_field(name: str) -> None:
    result = run(name, 10.0, 2, FixedSteering(0.0))
    assert np.mean(result.column('curvature')) < -0.003
    assert np.all(result.column('yaw_rate')[50:] < 0.0)
    x, y, heading = result.pose[-1]
    assert y < -0.5 and heading < -0.05 and x > 15.0


def test_mirrored_unit_mirrors_the_motion() -> None:
    """docs/model.md §11 check 7 for the plant: mirror tractor, soils and loads left-right."""
    sc = quiet('wheeled_furrow')
    mirrored = replace(sc, soils=FieldSoils(sc.soils.right, sc.soils.left), roll=-sc.roll,
                       plow=replace(sc.plow, y=-sc.plow.y, moldboard='left'),
                       hitch=replace(sc.hitch, y=-sc.hitch.y))
    a, b = run(sc, 5.0, 1), run(mirrored, 5.0, 1)
    np.testing.assert_allclose(b.column('curvature'), -a.column('curvature'), atol=1e-9)
    np.testing.assert_allclose(b.column('lateral_slip'), -a.column('lateral_slip'), atol=1e-9)
    np.testing.assert_allclose(b.column('longitudinal_slip'), a.column('longitudinal_slip'),
                               atol=1e-9)
    np.testing.assert_allclose(b.pose[:, 1], -a.pose[:, 1], atol=1e-7)


def janosi_patch_thrust(slip: float, tau_max: float, length: float, width: float,
                        modulus: float) -> float:
    """Wong's closed form for a uniformly loaded patch in straight motion [N].

    F = τ_max·b·L·[1 − K/(δ·L)·(1 − exp(−δ·L/K))]  (j = δ·e along the patch).
    """
    z = slip * length / modulus
    return tau_max * width * length * (1.0 - (1.0 - math.exp(-z)) / z)


@pytest.mark.parametrize('name', ['symmetric_control', 'crawler_offset_plow'])
def test_straight_line_slip_follows_janosi_for_the_draft(name: str) -> None:
    sc = quiet(name)
    # Symmetrise the crawler's plow; keep the line of draft on the ground (no load transfer).
    sc = replace(sc, plow=replace(sc.plow, y=0.0, landside_fraction=1.0, draft_height=0.0))
    vehicle, soil, plow = sc.vehicle, sc.soils.left.base, sc.plow
    weight = vehicle.mass * 9.80665
    if vehicle.kind == 'wheeled':
        front = vehicle.cog_to_rear_axle / (vehicle.cog_to_front_axle + vehicle.cog_to_rear_axle)
        patches = 2 * [(weight * front / 2, vehicle.front_contact_length,
                        vehicle.front_contact_width)] + \
            2 * [(weight * (1 - front) / 2, vehicle.rear_contact_length,
                  vehicle.rear_contact_width)]
    else:
        patches = 2 * [(weight / 2, vehicle.track_length, vehicle.track_width)]
    tan_phi = math.tan(soil.friction_angle)

    def balance(slip: float) -> float:
        thrust = sum(janosi_patch_thrust(slip, soil.cohesion + n / (a * b) * tan_phi, a, b,
                                         soil.shear_modulus_x) for n, a, b in patches)
        speed_kmh = 3.6 * sc.track_speed * (1.0 - slip)
        draft = 0.7 * (652.0 + 5.1 * speed_kmh ** 2) * plow.width * 100.0 * plow.depth
        return thrust - draft - soil.rolling_resistance * weight

    expected = brentq(balance, 1e-6, 0.9)
    result = run(sc, 2.0, 0)
    slip = result.column('longitudinal_slip')
    assert np.ptp(slip) < 1e-8                                # steady from the start
    assert slip.mean() == pytest.approx(expected, rel=0.01)
    assert np.max(np.abs(result.column('curvature'))) < 1e-9


def test_asae_d497_and_tilt_loads_closed_forms() -> None:
    assert asae_draft(7.0 / 3.6, 1.0, 20.0, 1.0) == pytest.approx((652 + 5.1 * 49) * 20)
    left, right = side_loads(1000.0, 1.0, 1.4, math.radians(6.0))
    assert (right - left) / 1000.0 == pytest.approx(0.149, abs=5e-4)   # docs/model.md §11 check 9
    assert left + right == pytest.approx(1000.0 * math.cos(math.radians(6.0)))


def test_soil_changes_along_the_field() -> None:
    strip = get_scenario('wheeled_soil_change').soils.right
    before, after = strip.base, strip.changes[0].soil
    table = strip.table(np.array([0.0, 49.9, 51.5, 53.0, 200.0]))
    assert table[0, 0] == table[1, 0] == before.cohesion
    assert table[2, 0] == pytest.approx(0.5 * (before.cohesion + after.cohesion))
    assert table[3, 0] == table[4, 0] == after.cohesion
    with pytest.raises(SimParameterError):
        SoilStrip(before, (SoilChange(10.0, after, 5.0), SoilChange(12.0, before)))


@settings(max_examples=60, derandomize=True, deadline=None)
@given(u=st.floats(0.0, 3.0), v=st.floats(-0.5, 0.5), w=st.floats(-0.5, 0.5),
       steer=st.floats(-0.5, 0.5), roll=st.floats(-0.15, 0.15),
       name=st.sampled_from(['wheeled_furrow', 'crawler_offset_plow']))
def test_contact_forces_fast_path_and_friction_bound(u, v, w, steer, roll, name) -> None:
    sc = get_scenario(name)
    plant = Plant(sc.vehicle, sc.soils, sc.plow)
    wheeled = sc.kind == 'wheeled'
    frame = plant.frame(0.0, 0.0, 0.3, roll, 10e3, steer if wheeled else 0.0, 2.0,
                        0.0 if wheeled else 0.5 * steer)
    fast = plant.contact(frame, u, v, w)
    ref = plant.contact_reference(frame, u, v, w)
    np.testing.assert_allclose(fast, ref, rtol=1e-9, atol=1e-6)
    bound = frame.strength_area.sum() * max(1.0, frame.lateral) + frame.rolling_load.sum()
    assert math.hypot(fast[0], fast[1]) <= bound * (1 + 1e-12)
    load = frame.patch_loads.sum()
    assert load == pytest.approx(sc.vehicle.mass * GRAVITY * math.cos(roll))


# --------------------------------------------------------------------------------- sensors
def test_sensor_noise_levels_and_gravity() -> None:
    result = run('wheeled_furrow', 8.0, 9)
    log, spec = result.sensors, result.scenario.sensors
    fx_true = result.truth[:, TRUTH_LABELS.index('hitch_force_x')]
    error = log.wrench[::2, 0] - fx_true                   # 100 Hz rows at the 50 Hz instants
    d0 = result.scenario.nominal_draft()
    assert np.std(error) == pytest.approx(spec.wrench_force_noise * d0, rel=0.15)
    position_error = log.odom[:, :2] - result.pose[:, :2]
    assert 0.005 < np.std(position_error) < 0.025          # RTK grade, 1-2 cm
    roll = result.column('roll')
    acc_y = log.imu[::2, 8]
    u, omega = log.truth_odom[:, 6], log.truth_odom[:, 8]
    expected = np.mean(GRAVITY * np.sin(roll) + np.cos(roll) * u * omega)
    assert np.mean(acc_y) == pytest.approx(expected, abs=0.05)
    assert np.mean(roll) == pytest.approx(0.10, abs=0.01)


def test_driver_sees_what_the_bag_records() -> None:
    seen: list = []
    result = run('wheeled_soil_change', 1.0, 4, on_sample=seen.append)
    assert len(seen) == result.time.size
    assert [s.t for s in seen] == pytest.approx(result.time.tolist())
    for j, sample in enumerate(seen):
        assert sample.measurement.x == result.sensors.odom[j, 0]
        assert sample.measurement.steering_angle == result.sensors.joint[j]
        assert sample.command == result.commands[j]
        assert sample.truth.draft == pytest.approx(-sample.measurement.force_x, rel=0.1)


# --------------------------------------------------------------------------------- drivers
def measurement(**kw: float) -> Measurement:
    base = dict(t=0.0, x=0.0, y=0.0, heading=0.0, roll=0.0, u=2.0, v=0.0, yaw_rate=0.0,
                gyro_z=0.0, force_x=-1e4, force_y=0.0, torque_z=0.0, draft=1e4,
                steering_angle=0.0, track_speed_ratio=0.0)
    base.update(kw)
    return Measurement(**base)


def test_driver_protocol_and_measurement_are_plain() -> None:
    m = measurement()
    with pytest.raises(FrozenInstanceError):
        m.x = 1.0  # type: ignore[misc]
    assert m.speed == 2.0
    assert isinstance(FixedSteering(0.1), Driver)
    assert FixedSteering(0.1).command(3.0, m) == 0.1


def test_pure_pursuit_geometry_limits_and_crawler_mapping() -> None:
    line = ABLine(0.0, 0.0, 10.0, 0.0)
    pp = PurePursuit(line, 4.0, 2.45, max_command=0.6, max_rate=0.5)
    m = measurement(y=-1.0)                 # right of the line, heading along it: steer left
    kappa = pp.curvature(m)
    assert kappa == pytest.approx(2.0 * math.sin(math.atan2(1.0, 4.0)) / math.hypot(1.0, 4.0))
    first = pp.command(0.0, m)
    assert first == pytest.approx(math.atan(2.45 * kappa))
    assert pp.command(0.02, measurement(y=+3.0)) == pytest.approx(first - 0.5 * 0.02)
    assert PurePursuit(line, 0.5, 2.45).command(0.0, measurement(y=-5.0)) == 0.6
    crawler = get_scenario('crawler_offset_plow').vehicle
    tracked = PurePursuit.for_vehicle(crawler, line, 4.0)
    assert tracked.command(0.0, m) == pytest.approx(0.5 * kappa * crawler.gauge)
    with pytest.raises(SimParameterError):
        PurePursuit(line, 4.0, kind='tracked')


def test_pure_pursuit_holds_the_ab_line_in_the_symmetric_case() -> None:
    sc = get_scenario('symmetric_control')
    offset = 0.3                                   # start 0.3 m right of the line
    driver = PurePursuit.for_vehicle(sc.vehicle, ABLine(0.0, offset, 1.0, offset), 4.0)
    result = run(sc, 25.0, 2, driver)
    error = result.pose[:, 1] - offset
    assert error[0] == pytest.approx(-offset)
    assert np.max(np.abs(error[result.time > 10.0])) < 0.04
    steering = result.column('steering_angle')
    assert np.max(np.abs(np.diff(steering))) <= sc.vehicle.actuator.max_rate * 0.02 + 1e-12


def test_crawler_pure_pursuit_steers_with_belt_speeds() -> None:
    sc = get_scenario('crawler_offset_plow')
    driver = PurePursuit.for_vehicle(sc.vehicle, ABLine(), 4.0)
    result = run(sc, 20.0, 3, driver)
    ratio = result.column('track_speed_ratio')
    assert np.mean(ratio[-100:]) > 0.005          # right belt faster to counter the plow
    assert abs(result.pose[-1, 1]) < 0.6
    assert abs(result.pose[-1, 2]) < 0.1
