"""The control from joint_states without ROS: one joint, two steering joints, two sprockets.

The formulas against the geometry they invert (an ideal Ackermann linkage, the belt speeds of
docs/model.md §2), the settings' checks, the processor's handling (accepted, rejected, held),
and the decoders (the fast CDR path and the reference deserialiser agree on the velocities).
"""
import math
from pathlib import Path

import pytest

from plow_slip_ros.errors import ParameterError
from plow_slip_ros.formats.codec import RosbagsCodec
from plow_slip_ros.model.running_gear import running_gear
from plow_slip_ros.pipeline.config import load_params
from plow_slip_ros.pipeline.decoders import DECODERS, SampleDecoder
from plow_slip_ros.pipeline.inputs import (
    MIN_SPROCKET_SPEED, JointStateSample, RejectReason, ackermann_bicycle_angle,
    belt_speed_ratio, joint_control)
from plow_slip_ros.pipeline.ports import JOINT_STATE_TYPE
from plow_slip_ros.pipeline.processor import SlipProcessor
from plow_slip_ros.pipeline.records import NS
from plow_slip_ros.pipeline.settings import Settings

CONFIG = Path(__file__).resolve().parent.parent / 'config'
L, B = 2.45, 1.4     # the wheeled preset's wheelbase and gauge [m]
T0 = 100 * NS
STEP = NS // 50


def ideal_wheels(delta, wheelbase=L, gauge=B):
    """(right, left) wheel angles of an ideal Ackermann linkage turning at ``delta``."""
    if delta == 0.0:
        return 0.0, 0.0
    radius = wheelbase / math.tan(delta)    # of the centre line, + left
    return (math.atan(wheelbase / (radius + gauge / 2)),
            math.atan(wheelbase / (radius - gauge / 2)))


@pytest.mark.parametrize('delta', [-0.6, -0.3, -0.05, -1e-6, 0.0, 1e-6, 0.05, 0.3, 0.6])
def test_the_ackermann_mean_of_an_ideal_linkage_is_the_bicycle_angle(delta):
    right, left = ideal_wheels(delta)
    assert ackermann_bicycle_angle(right, left, L, B) == pytest.approx(delta, abs=1e-15)
    if delta > 0.0:             # turning left the left wheel is the inner one
        assert left > delta > right
    # the plain mean is off by second order: 2.0e-3 rad at 0.3 rad
    if abs(delta) == 0.3:
        assert abs(0.5 * (right + left) - delta) == pytest.approx(2.02e-3, rel=0.01)


def test_the_ackermann_mean_is_regular_straight_ahead():
    """Noise of opposite signs stays small (the harmonic mean of the tangents would not)."""
    right, left = 0.001, -0.0005
    mean = ackermann_bicycle_angle(right, left, L, B)
    assert abs(mean - 0.00025) < 1e-6
    harmonic = math.atan(2 * math.tan(right) * math.tan(left) / (math.tan(right) +
                                                                 math.tan(left)))
    assert harmonic == pytest.approx(-0.002, rel=1e-3)    # wrong sign, 8x as large
    assert ackermann_bicycle_angle(0.2, 0.2, L, B) == pytest.approx(0.2, abs=0.01)


def test_a_wrong_track_width_cancels_to_first_order():
    """A front track of 1.6 m taken as 1.4 m: 4.1e-5 rad at 0.3 rad (the plain mean 2.6e-3)."""
    right, left = ideal_wheels(0.3, gauge=1.6)
    assert abs(ackermann_bicycle_angle(right, left, L, B) - 0.3) < 5e-5
    assert abs(0.5 * (right + left) - 0.3) > 2.5e-3


def test_no_common_turn_centre():
    """The outer wheel beyond atan(2 l / B) points past the inner side: no turn centre."""
    limit = math.atan(2 * L / B)
    assert ackermann_bicycle_angle(limit + 0.01, 0.0, L, B) is None
    assert ackermann_bicycle_angle(0.0, -(limit + 0.01), L, B) is None
    assert ackermann_bicycle_angle(limit - 0.01, 0.5, L, B) is not None


def test_the_belt_speed_ratio_of_the_sprockets_follows_the_model(tracked):
    """Right belt V_t (1 + eps), left V_t (1 - eps) (docs/model.md §2): eps > 0 turns left."""
    eps = 0.05
    w_t = 10.0                                   # [rad/s] the mean sprocket speed
    assert belt_speed_ratio(w_t * (1 + eps), w_t * (1 - eps)) == pytest.approx(eps, abs=1e-15)
    gear = running_gear(tracked)
    assert gear.kinematic_curvature(belt_speed_ratio(10.5, 9.5)) > 0.0     # turns left
    assert gear.kinematic_curvature(belt_speed_ratio(9.5, 10.5)) < 0.0


def test_settings_take_both_joints_or_neither():
    Settings(control_joints_right='r', control_joints_left='l')
    with pytest.raises(ParameterError, match='control_joints.left'):
        Settings(control_joints_right='r')
    with pytest.raises(ParameterError, match='control_joints.right'):
        Settings(control_joints_left='l')
    with pytest.raises(ParameterError, match='also control_joints.right'):
        Settings(control_joints_right='j', control_joints_left='j')
    assert joint_control('wheeled', 'front_steering_joint', '', '', L, B).joints == (
        'front_steering_joint',)
    assert joint_control('tracked', 's', 'r', 'l', L, B).kind == 'sprockets'
    assert joint_control('wheeled', 's', 'r', 'l', L, B).kind == 'ackermann'


def processor(preset, **settings):
    params = load_params(CONFIG / f'{preset}.yaml')
    return SlipProcessor(params, Settings(filter_steering_time_constant=0.0, **settings))


def test_processor_ackermann_joints():
    proc = processor('wheeled', control_joints_right='fr', control_joints_left='fl')
    right, left = ideal_wheels(0.1)
    # a message without both joints is not this input's: not counted
    assert not proc.on_joint_state(T0, ['fr', 'rear'], [right, 1.0])
    assert proc.inputs['joint_states'].discarded == 0
    assert proc.on_joint_state(T0, ['rear', 'fl', 'fr'], [1.0, left, right])
    assert proc.measured_control == pytest.approx(0.1, abs=1e-15)
    assert not proc.on_joint_state(T0 + STEP, ['fr', 'fl'], [right, math.nan])
    assert proc.inputs['joint_states'].rejection.reason is RejectReason.NON_FINITE
    assert not proc.on_joint_state(T0 + 2 * STEP, ['fr', 'fl', 'fl'], [right, left, left])
    assert proc.inputs['joint_states'].rejection.reason is RejectReason.DUPLICATED_NAME
    assert not proc.on_joint_state(T0 + 3 * STEP, ['fr', 'fl'], [1.5, 0.0])
    assert proc.inputs['joint_states'].rejection.reason is RejectReason.NO_TURN_CENTRE
    assert proc.measured_control == pytest.approx(0.1, abs=1e-15)     # the last accepted
    assert 'Ackermann mean' in proc.joint_control.describe()


def test_processor_sprocket_joints():
    proc = processor('tracked', control_joints_right='rs', control_joints_left='ls')
    t = T0
    assert proc.on_joint_state(t, ['ls', 'rs'], [0.0, 0.0], [9.0, 11.0])
    assert proc.measured_control == pytest.approx(0.1, abs=1e-15)
    # at a standstill: accepted, the control held
    t += STEP
    low = 0.9 * MIN_SPROCKET_SPEED
    assert proc.on_joint_state(t, ['ls', 'rs'], [0.0, 0.0], [low, low])
    assert proc.measured_control == pytest.approx(0.1, abs=1e-15)
    assert proc.inputs['joint_states'].discarded == 0
    # positions only: no velocity to read
    t += STEP
    assert not proc.on_joint_state(t, ['ls', 'rs'], [0.0, 0.0])
    assert proc.inputs['joint_states'].rejection.reason is RejectReason.NO_VELOCITY
    # one belt backwards at more than half the other's speed: |eps| > pi/2
    t += STEP
    assert not proc.on_joint_state(t, ['ls', 'rs'], [0.0, 0.0], [-4.0, 10.0])
    assert proc.inputs['joint_states'].rejection.reason is RejectReason.STEERING_RANGE
    t += STEP
    assert proc.on_joint_state(t, ['ls', 'rs'], [0.0, 0.0], [10.5, 9.5])
    assert proc.measured_control == pytest.approx(-0.05, abs=1e-15)


def test_one_steering_joint_as_before():
    proc = processor('wheeled')
    assert proc.on_joint_state(T0, ['front_steering_joint'], [0.07])
    assert proc.measured_control == 0.07
    assert proc.joint_control.describe() == "'front_steering_joint'"


def test_the_decoders_read_the_velocities():
    import numpy as np
    store = RosbagsCodec().store
    t = store.types
    msg = t[JOINT_STATE_TYPE](
        header=t['std_msgs/msg/Header'](stamp=t['builtin_interfaces/msg/Time'](
            sec=12, nanosec=345), frame_id=''),
        name=['ls', 'rs', 'x'], position=np.array([0.1, 0.2, 0.3]),
        velocity=np.array([9.5, 10.5, 0.0]), effort=np.array([], dtype=float))
    data = bytes(store.serialize_cdr(msg, JOINT_STATE_TYPE))
    fast = DECODERS[JOINT_STATE_TYPE].fast(data)
    assert fast == DECODERS[JOINT_STATE_TYPE].of_message(msg)
    assert fast == JointStateSample(12 * NS + 345, ('ls', 'rs', 'x'), (0.1, 0.2, 0.3),
                                    (9.5, 10.5, 0.0))
    assert SampleDecoder()(JOINT_STATE_TYPE, data).velocity('rs') == 10.5
