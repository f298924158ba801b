"""Each tractor kind's running gear: its control and the no-slip curvature (docs/model.md §8)."""
import math

import pytest

from plow_slip_ros.model import (HitchLoad, SlipModel, TrackedGear, WheeledGear,
                                 running_gear)
from plow_slip_ros.model.steering import exact_feedforward, first_order

KINDS = ['tracked', 'wheeled']


def test_factory_gives_the_kind_with_its_geometry(tracked, wheeled):
    gear = running_gear(wheeled)
    assert isinstance(gear, WheeledGear) and gear.kind == 'wheeled'
    assert gear.wheelbase == wheeled.wheels.cog_to_front_axle + wheeled.wheels.cog_to_rear_axle
    assert (gear.control_name, gear.unknown) == ('steering_angle', 'steer')
    gear = running_gear(tracked)
    assert isinstance(gear, TrackedGear) and gear.kind == 'tracked'
    assert gear.gauge == tracked.tractor.gauge
    assert (gear.control_name, gear.unknown) == ('track_speed_ratio', 'track')


def test_wheeled_kinematic_curvature_of_a_known_angle():
    # l = 2.5 m: a 10 m radius about the rear axle needs tan(delta_s) = l / R = 0.25
    gear = WheeledGear(wheelbase=2.5)
    assert gear.kinematic_curvature(math.atan(0.25)) == pytest.approx(0.1, rel=1e-14)
    assert gear.kinematic_curvature(0.0) == 0.0
    assert gear.kinematic_curvature(-math.atan(0.25)) == pytest.approx(-0.1, rel=1e-14)
    assert gear.first_order(0.1) == pytest.approx(-math.atan(0.25), rel=1e-14)


def test_tracked_kinematic_curvature_of_a_known_ratio():
    # belts at V_t (1 +- 0.07) 1.4 m apart: omega = 2 * 0.07 V_t / 1.4, kappa = 0.1 1/m
    gear = TrackedGear(gauge=1.4)
    assert gear.kinematic_curvature(0.07) == pytest.approx(0.1, rel=1e-14)
    assert gear.kinematic_curvature(-0.07) == pytest.approx(-0.1, rel=1e-14)
    assert gear.first_order(0.1) == pytest.approx(-0.07, rel=1e-14)


@pytest.mark.parametrize('gear', [WheeledGear(2.45), TrackedGear(1.8)], ids=KINDS[::-1])
@pytest.mark.parametrize('kappa', [-0.2, -1e-3, 1e-4, 0.05, 0.3])
def test_first_order_inverts_the_kinematic_curvature(gear, kappa):
    # the control cancelling kappa has the no-slip curvature -kappa ...
    assert gear.kinematic_curvature(gear.first_order(kappa)) == pytest.approx(-kappa, rel=1e-12)
    # ... and to first order it is -kappa / (d kinematic_curvature / d control at 0)
    h = 1e-6
    slope = (gear.kinematic_curvature(h) - gear.kinematic_curvature(-h)) / (2 * h)
    small = 1e-5 * kappa
    assert gear.first_order(small) == pytest.approx(-small / slope, rel=1e-8)


@pytest.mark.parametrize('kind', KINDS)
def test_control_of_reads_the_kinds_parameter(request, kind):
    params = request.getfixturevalue(kind).replace(**{'control.steering_angle': 0.11,
                                                      'control.track_speed_ratio': 0.03})
    gear = running_gear(params)
    assert gear.control_of(params) == {'wheeled': 0.11, 'tracked': 0.03}[kind]
    assert gear.control_of(params) == params.to_flat()[f'control.{gear.control_name}']


@pytest.mark.parametrize('kind', KINDS)
def test_solve_kwargs_round_trip(request, kind):
    params = request.getfixturevalue(kind)
    gear = running_gear(params)
    load = HitchLoad.plow(params, 10000.0)
    value = {'wheeled': 0.08, 'tracked': 0.02}[kind]
    state = SlipModel(params).solve(load, **gear.solve_kwargs(value))
    assert state.success, state.message
    assert getattr(state, gear.control_name) == value
    # the same as the control given as the parameter
    as_param = params.replace(**{f'control.{gear.control_name}': value})
    assert gear.control_of(as_param) == value
    ref = SlipModel(as_param).solve(load)
    assert ref.curvature == pytest.approx(state.curvature, rel=1e-12)
    assert ref.longitudinal_slip == pytest.approx(state.longitudinal_slip, rel=1e-12)
    # the control turns the tractor the way its no-slip curvature says (less: the gear slips)
    straight = SlipModel(params).solve(load, **gear.solve_kwargs(0.0))
    turn = state.curvature - straight.curvature
    assert 0.0 < turn / gear.kinematic_curvature(value) < 1.0


@pytest.mark.parametrize('kind', KINDS)
def test_feedforward_solves_for_the_gears_unknown(request, kind):
    params = request.getfixturevalue(kind)
    model = SlipModel(params)
    gear = model.gear
    load = HitchLoad.plow(params, 12000.0)
    ff = exact_feedforward(model, load)
    assert ff.success and ff.kind == gear.control_name
    assert ff.state.solver.unknowns[2] == gear.unknown
    assert ff.value == getattr(ff.state, gear.control_name)
    assert abs(ff.state.yaw_rate_per_speed) < 1e-9
    # the first-order control of the uncontrolled curvature turns the same way as the exact
    # one, and the slip makes the exact one larger (the gear does not follow its kinematics)
    kappa0 = model.solve(load).curvature
    assert first_order(params, kappa0) == gear.first_order(kappa0)
    assert ff.value / gear.first_order(kappa0) > 1.0
