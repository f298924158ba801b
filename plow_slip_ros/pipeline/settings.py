# Copyright 2026 plow_slip_ros maintainers
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.
"""The node's own parameters: one table (name, default, unit, range) and the checked settings.

:data:`NODE_PARAMETER_SPECS` is the one home of every node parameter's default; the fields of
:class:`Settings` take their defaults from it. The model's parameters are
:data:`plow_slip_ros.model.PARAMETER_SPECS`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from functools import cached_property
from typing import Any, Literal, Mapping

from plow_slip_ros.errors import ParameterError
from plow_slip_ros.model.estimator import EstimatorSettings
from plow_slip_ros.model.params import ParameterSpec
from plow_slip_ros.pipeline.ports import BY_NAME, PORTS

CycleSource = Literal['wrench', 'timer']
FeedforwardMode = Literal['exact', 'first_order']
WrenchSensorKind = Literal['full', 'draft_only']
CommandFilterType = Literal['none', 'twist', 'twist_stamped']
QosReliability = Literal['reliable', 'best_effort']


# -- node parameters ----------------------------------------------------------------------
#: [Hz] Default ``input.<name>.expected_rate``: the lowest rate of a usable sensor, about a
#: fifth of the simulated bags' (wrench and IMU 100 Hz, odometry and joint states 50 Hz):
#: the wrench drives the cycle (cycle.rate 20 Hz), odometry below 10 Hz makes the speed and
#: yaw rate late by more than a tenth of a second (timeout.odom 0.1 s).
EXPECTED_RATES = {'wrench': 20.0, 'odom': 10.0, 'imu': 20.0, 'joint_states': 10.0}
#: The node's own parameters (the model's are :data:`plow_slip_ros.model.PARAMETER_SPECS`).
_S = ParameterSpec
NODE_PARAMETER_SPECS: dict[str, ParameterSpec] = {s.name: s for s in [
    _S('cycle.source', 'wrench', '', "what triggers a cycle: 'wrench' (wrench messages, at "
       "most cycle.rate; deterministic for replay) or 'timer' (cycle.rate)",
       choices=('wrench', 'timer')),
    _S('cycle.rate', 20.0, 'Hz', "cycle rate: the timer's with cycle.source 'timer', the "
       "largest rate of wrench-driven cycles with 'wrench' (and the watchdog's rate)",
       1.0, 1000.0),
    _S('prediction.horizon', 30.0, 'm', 'path length of the predicted path', 0.0, 1000.0),
    _S('prediction.spacing', 0.5, 'm', 'spacing of the predicted path poses', 0.01, 100.0),
    _S('timeout.wrench', 0.5, 's', 'hitch wrench older than this is stale', 0.001, 60.0),
    _S('timeout.odom', 0.1, 's', 'odometry older than this is stale', 0.001, 60.0),
    _S('timeout.imu', 0.05, 's', 'IMU data older than this is stale', 0.001, 60.0),
    _S('timeout.joint_states', 0.1, 's', 'joint states older than this are stale', 0.001, 60.0),
    _S('filter.wrench_time_constant', 0.05, 's', 'time constant of the first-order low-pass '
       'on the hitch wrench (0: no filter)', 0.0, 60.0),
    _S('filter.roll_time_constant', 0.5, 's', 'time constant of the low-pass on the IMU roll',
       0.0, 600.0),
    _S('filter.steering_time_constant', 0.1, 's', 'time constant of the low-pass on the '
       'measured steering angle (0: no filter)', 0.0, 60.0),
    _S('filter.roll_rebuild_threshold', 0.005, 'rad', 'the model is rebuilt when the filtered '
       'IMU roll moves further than this from the roll in use', 0.0, 0.5),
    _S('limits.curvature', 0.1, '1/m', 'largest |curvature correction|', 0.0, 10.0),
    _S('limits.steering_angle', 0.35, 'rad', 'largest |steering angle correction|', 0.0, 0.7),
    _S('limits.curvature_rate', 0.05, '1/(m s)', 'largest rate of change of the curvature '
       'correction (0: not rate limited)', 0.0, 100.0),
    _S('limits.steering_angle_rate', 0.2, 'rad/s', 'largest rate of change of the steering '
       'angle correction (0: not rate limited)', 0.0, 100.0),
    _S('failsoft.hold_time', 0.3, 's', 'on a fault the correction holds its last valid value '
       'this long, then fades to zero at the rate limits', 0.0, 10.0),
    _S('failsoft.fade_time', 0.5, 's', 'fade time of a correction without a rate limit (rate '
       '0) and of the heading offset, lateral velocity and belt ratio', 0.001, 10.0),
    _S('input.max_force_factor', 10.0, '1', 'a hitch force above this times the weight (or a '
       'torque above it times weight x 1 m) is rejected as absurd', 1.0, 1000.0),
    _S('input.max_speed', 30.0, 'm/s', 'odometry speeds above this are rejected', 0.1, 1000.0),
    _S('input.max_yaw_rate', 5.0, 'rad/s', 'yaw rates above this are rejected', 0.1, 1000.0),
    _S('input.max_future', 0.5, 's', 'stamps further than this ahead of the clock are '
       'rejected', 0.0, 3600.0),
    _S('time.jump_back_tolerance', 0.5, 's', 'the node clock or an input stream\'s stamps '
       'going back further than this (a bag looped with --clock, a simulator reset, '
       'use_sim_time switched) is a time jump: the inputs, filters, observer, fail-soft and '
       'scheduler restart on the new time base, and the correction is zero until valid input '
       'returns', 0.001, 3600.0),
    _S('time.clock_stop_timeout', 1.0, 's', 'the ROS clock standing still this long on the '
       'steady clock (a paused or dead /clock with use_sim_time) withdraws the correction '
       'through the fail-soft fade, diagnostics ERROR \'clock stopped\'', 0.01, 3600.0),
    _S('frames.odom', 'odom', '', 'fixed frame of the odometry pose and the predicted path'),
    _S('frames.base_link', 'base_link', '', 'body frame: odometry child frame, frame of the '
       'corrections and markers'),
    _S('frames.hitch', 'hitch', '', 'frame the hitch wrench must be expressed in'),
    _S('frames.imu', 'imu_link', '', "frame the IMU data must be in ('' accepts any)"),
    _S('steering_joint', 'front_steering_joint', '', 'the joint of joint_states whose '
       'position is the applied control: the front steering angle [rad] (wheeled) or the belt '
       'speed ratio eps [1] (crawler; e.g. from the sprocket speeds, (w_r - w_l)/(w_r + w_l)). '
       'Without it the adaptation is suspended. Not used when control_joints.right and '
       '.left are set'),
    _S('control_joints.right', '', '', "with control_joints.left: the joints of joint_states "
       "that give the applied control instead of steering_joint (both or neither; '': "
       "steering_joint). Wheeled: the right front steering joint, the control is the "
       'bicycle-equivalent angle of the two positions (Ackermann mean, README). Crawler: '
       'the right sprocket joint, the control is the belt speed ratio of the two '
       'velocities (w_r - w_l)/(w_r + w_l)'),
    _S('control_joints.left', '', '', 'the left front steering joint (wheeled) or left '
       'sprocket joint (crawler), with control_joints.right'),
    _S('use_imu_roll', False, '', 'take field.roll from the IMU orientation (filtered, '
       'quantised); field.roll is the fallback while the IMU is stale'),
    _S('tractor.cog.x', 0.0, 'm', "position of the centre of mass C in base_link, + ahead "
       "(base_link at the rear axle: wheels.cog_to_rear_axle). The odometry and "
       "wrench_sensor.* are in base_link, the model's geometry (hitch.*, plow.*, wheels.*) in "
       "C: the node moves the odometry twist and pose and the sensor mounting to C",
       -15.0, 15.0),
    _S('tractor.cog.y', 0.0, 'm', 'position of the centre of mass C in base_link, + left',
       -5.0, 5.0),
    _S('wrench_sensor.x', -1.2, 'm', 'wrench sensor origin in base_link (the hitch point K '
       'of the load); the node takes the load point from here, not from hitch.x',
       -15.0, 15.0),
    _S('wrench_sensor.y', 0.0, 'm', 'wrench sensor origin in base_link (the node\'s load '
       'point, not hitch.y)', -5.0, 5.0),
    _S('wrench_sensor.yaw', 0.0, 'rad', 'yaw of the wrench sensor frame in base_link',
       -math.pi, math.pi),
    _S('wrench_sensor.kind', 'full', '', "what the hitch sensor measures: 'full' (a hitch "
       "dynamometer: Fx, Fy, Tz) or 'draft_only' (lower-link draft pins: Fx only; the lateral "
       'force and its moment then follow from the plow geometry plow.*, and the adaptation '
       'absorbs the rest)', choices=('full', 'draft_only')),
    _S('observer.time_constant', 0.0, 's', 'time constant of the residual observer: the '
       'low-passed control the tractor needs beyond the model (the measured control minus '
       'the no-slip control of the measured yaw rate minus the feed-forward) is added to '
       'the correction (0: off)', 0.0, 60.0),
    _S('observer.drift_time_constant', 0.05, 's', 'time constant of the residual observer '
       'of the drift angle, with observer.time_constant > 0: the published heading offset '
       'is the measured drift (course over ground minus heading) below 1/tau, the model\'s '
       'above (0: off; an odometry with v_y exactly 0, wheel odometry, leaves it unchanged)',
       0.0, 60.0),
    _S('observer.relaxation_length', 0.0, 'm', 'relaxation length sigma of the tyres (the '
       'distance over which their lateral force builds up, 0.5-1 m for large agricultural '
       'tyres): the residual observer compares the yaw rate with the control lagged by '
       'sigma/V, as the tractor yaws, so that its steering transients are not taken for '
       'slip (0: no lag)', 0.0, 5.0),
    _S('observer.actuator_model', False, '', 'the residual observer subtracts the '
       'feed-forward as the actuator has applied it (the node\'s steering filter, then '
       'actuator.dead_time, actuator.time_constant, actuator.rate_limit and the steering '
       'low-pass filter.steering_time_constant; docs/model.md §8a) instead of as computed: '
       'a feed-forward step is then not taken for slip and cancelled before it acts'),
    _S('actuator.dead_time', 0.0, 's', 'dead time of the steering actuator (command to '
       'measured steering): valve, bus and controller cycle (identified from the command '
       'and joint_states by plow_slip_ros.tools.actuator_fit)', 0.0, 2.0),
    _S('actuator.time_constant', 0.0, 's', 'first-order lag of the steering actuator (0: '
       'none)', 0.0, 10.0),
    _S('actuator.rate_limit', 0.0, 'rad/s', 'largest rate of the steering actuator (belt '
       'speed ratio: 1/s; 0: not limited)', 0.0, 100.0),
    _S('identification.enabled', False, '', 'identify online what the tractor needs beyond '
       'the kinematic control as a + b (D - D_c) of the slow draft D (recursive least '
       'squares with forgetting, docs/model.md §8b) and use the confidence-weighted slope '
       'b in the control feed-forward instead of the model\'s draft dependence; needs the '
       'residual observer (observer.time_constant > 0) for the offset'),
    _S('identification.time_constant', 1.0, 's', 'low-pass of the draft and of the '
       'measured need (their slow part), and the period of the updates', 0.05, 60.0),
    _S('identification.forgetting_time', 120.0, 's', 'forgetting time of the recursive '
       'least squares: of the plowing time, since nothing is forgotten while no update '
       'runs (headland, plow out)', 1.0, 1e6),
    _S('identification.min_draft', 2000.0, 'N', 'no update below this slow draft (the plow '
       'out of the ground is no evidence; the estimate is kept)', 0.0, 1e6),
    _S('identification.max_need_rate', 0.01, 'rad/s', 'no update while the slow need moves '
       'faster (steady control only; belt speed ratio: 1/s)', 0.0, 10.0),
    _S('identification.excitation_time', 10.0, 's', 'window (time constant) of the slow '
       "draft's variance, the excitation", 0.1, 600.0),
    _S('identification.min_draft_std', 200.0, 'N', 'no update while the standard deviation '
       'of the slow draft over identification.excitation_time is below this (no excitation: '
       'the slope would wind up)', 0.0, 1e6),
    _S('identification.need_noise', 0.004, 'rad', 'standard deviation of one slow need '
       'sample about a + b (D - D_c) (belt speed ratio: 1)', 1e-6, 1.0),
    _S('identification.offset_prior_std', 0.02, 'rad', 'prior standard deviation of the '
       'offset a (belt speed ratio: 1)', 1e-6, 10.0),
    _S('identification.slope_prior_std', 5e-6, 'rad/N', "prior standard deviation of the "
       "slope b about the model's (secant) slope: a weak prior (belt speed ratio: 1/N)",
       1e-12, 1.0),
    _S('identification.offset_rate', 0.002, 'rad/sqrt(s)', 'random walk of the offset a: '
       'the soil moves the need without the draft, and an offset that follows it keeps '
       'that out of the slope (belt speed ratio: 1/sqrt(s))', 0.0, 1.0),
    _S('identification.estimate_file', '', '', 'a saved draft-sensitivity estimate (one '
       'per field: plow_slip_ros.pipeline.identification.save_estimate writes one) to start '
       "from instead of the model's slope ('': none; a bad file is refused)"),
    _S('feedforward', 'exact', '', "steering feed-forward: 'exact' (solve for the control "
       "that makes k = 0, docs/model.md §8; first order if it fails) or 'first_order'",
       choices=('exact', 'first_order')),
    _S('visualization.rate', 10.0, 'Hz', 'largest rate of ~/predicted_path and ~/markers '
       '(0: every cycle); the corrections and ~/slip_state go out every cycle', 0.0, 1000.0),
    _S('diagnostics.period', 1.0, 's', 'period of /diagnostics', 0.05, 60.0),
    _S('diagnostics.traction_margin_warn', 0.15, '1', 'WARN below this traction margin',
       0.0, 1.0),
    _S('diagnostics.hardware_id', '', '', "hardware_id of the diagnostic statuses: the "
       "device they are about, the hitch sensor ('': frames.hitch, the hitch sensor's "
       'frame)'),
    *(_S(port.expected_rate_parameter, EXPECTED_RATES[port.name], 'Hz', f'expected rate of '
         f'{port.topic}: WARN in the inputs status when fewer than 0.8 x this arrived over '
         'the last diagnostics period, once it was received (0: not monitored)',
         0.0, 10000.0) for port in PORTS),
    _S('command_filter.type', 'none', '', "the command filter: 'none' (off), 'twist' or "
       "'twist_stamped' (geometry_msgs message of cmd_vel_in and cmd_vel_out): cmd_vel_out "
       'is cmd_vel_in with the yaw-rate feed-forward V x curvature_correction added to '
       'angular.z (bounded and ramped: command_filter.max_added_yaw_rate, '
       'command_filter.added_yaw_rate_rate), linear.x untouched; stop and reverse commands '
       '(linear.x <= 0) and commands while the correction is not valid pass unchanged; '
       'non-finite commands are refused (not forwarded, ERROR)',
       choices=('none', 'twist', 'twist_stamped')),
    _S('qos.outputs.depth', 10, '1', 'history depth of the output publishers (the '
       "corrections, ~/correction_status, cmd_vel_out, /diagnostics)", 1, 10000),
    _S('qos.outputs.reliability', 'reliable', '', "reliability of the output publishers: "
       "'reliable' or 'best_effort'", choices=('reliable', 'best_effort')),
    _S('qos.cmd_vel_in.depth', 10, '1', 'history depth (keep last) of the cmd_vel_in '
       'subscription of the command filter: commands queued while the node is held up',
       1, 10000),
    _S('qos.cmd_vel_in.reliability', 'reliable', '', "reliability of the cmd_vel_in "
       "subscription: 'reliable' (matches reliable publishers only, as Nav2's and "
       "teleop's) or 'best_effort' (matches every publisher)",
       choices=('reliable', 'best_effort')),
    _S('command_filter.timeout', 0.5, 's', 'a command older than this is stale: the filter '
       'status says no command, and the commanded control (the adaptation\'s control input '
       'while joint_states is stale) is no longer used', 0.001, 60.0),
    _S('command_filter.max_added_yaw_rate', 0.2, 'rad/s', 'largest |yaw rate| the command '
       'filter adds to angular.z (the default: limits.curvature 0.1 1/m at 2 m/s)', 0.0, 10.0),
    _S('command_filter.added_yaw_rate_rate', 0.1, 'rad/s^2', 'largest growth of the added '
       '|yaw rate| per second, from zero after a pass-through (towards zero it is not '
       'limited); the default: limits.curvature_rate 0.05 1/(m s) at 2 m/s (0: no ramp)',
       0.0, 100.0),
    _S('adaptation.enabled', True, '', 'estimate the lumped side-difference bias online '
       '(docs/model.md §10) and use it in the prediction and the feed-forward'),
    _S('adaptation.min_speed', 0.5, 'm/s', 'no estimator update below this speed', 0.0, 30.0),
    _S('adaptation.max_steering_rate', 0.05, 'rad/s', 'no update while the steering moves '
       'faster (the model is quasi-static)', 0.0, 10.0),
    _S('adaptation.force_rate', 0.01, '1/sqrt(s)', 'random walk of F_b/G (forgetting of '
       'changing soil)', 0.0, 1.0),
    _S('adaptation.moment_rate', 0.01, '1/sqrt(s)', 'random walk of M_b/(G B/2)', 0.0, 1.0),
    _S('adaptation.curvature_noise', 0.002, '1/m', 'std of the measured curvature omega/V',
       1e-6, 1.0),
    _S('adaptation.drift_noise', 0.004, 'rad', 'std of the measured drift angle', 1e-6, 1.0),
    _S('adaptation.gate', 16.0, '1', 'largest Mahalanobis distance^2 of an accepted '
       'innovation', 0.1, 1e6),
    _S('adaptation.gate_persistence', 5, '1', 'gated updates in a row that mean the soil '
       'changed: the estimate is then re-opened (covariance back to the prior)', 1, 1000000),
    _S('adaptation.max_bias', 0.5, '1', 'bound on |F_b|/G and |M_b|/(G B/2)', 0.0, 1.0),
    _S('adaptation.max_curvature_error', 0.1, '1/m', 'no update unless the measured '
       'curvature omega/V is within this of the no-slip curvature of the measured control '
       '(steering and yaw rate physically consistent); the control must also lie within its '
       'range (0.7 rad, belt ratio 0.5)', 0.0, 10.0),
    *(row for port in PORTS for row in (
        _S(port.depth_parameter, 50, '1', f'history depth (keep last) of '
           f'the {port.topic} subscription: messages queued while the node is held up '
           '(scheduling, a garbage collection) are all processed up to this many',
           1, 10000),
        _S(port.reliability_parameter, 'best_effort', '', f'reliability of the {port.topic} '
           "subscription: 'best_effort' (matches every publisher, as "
           "qos_profile_sensor_data) or 'reliable' (matches reliable publishers only; "
           'they resend what was lost)', choices=('best_effort', 'reliable')))),
]}
del _S

#: Defaults by attribute name (``timeout.wrench`` -> ``timeout_wrench``): the table is their home.
_DEFAULTS: dict[str, Any] = {n.replace('.', '_'): s.default for n, s in
                             NODE_PARAMETER_SPECS.items()}

#: Names that may appear among a node's parameters without belonging to either table.
FOREIGN_PARAMETERS = ('use_sim_time', 'start_type_description_service')

#: [1] Largest prediction.horizon / prediction.spacing: poses of ~/predicted_path per cycle
#: (2000 poses are ~160 kB a message; the presets use 60).
MAX_PATH_POSES = 2000


@dataclass(frozen=True)
class InputSettings:
    """The parameters of one input (a row of :data:`PORTS`), from :meth:`Settings.input`."""

    timeout: float          # [s] timeout.<name>
    depth: int              # qos.<name>.depth
    reliability: str        # qos.<name>.reliability
    expected_rate: float    # [Hz] input.<name>.expected_rate (0: not monitored)
    required: bool          # its fault zeroes the correction, or required_by is on


@dataclass(frozen=True)
class Settings:
    """The node's own parameters (:data:`NODE_PARAMETER_SPECS`), checked, SI units."""

    cycle_source: CycleSource = _DEFAULTS['cycle_source']
    cycle_rate: float = _DEFAULTS['cycle_rate']
    prediction_horizon: float = _DEFAULTS['prediction_horizon']
    prediction_spacing: float = _DEFAULTS['prediction_spacing']
    timeout_wrench: float = _DEFAULTS['timeout_wrench']
    timeout_odom: float = _DEFAULTS['timeout_odom']
    timeout_imu: float = _DEFAULTS['timeout_imu']
    timeout_joint_states: float = _DEFAULTS['timeout_joint_states']
    filter_wrench_time_constant: float = _DEFAULTS['filter_wrench_time_constant']
    filter_roll_time_constant: float = _DEFAULTS['filter_roll_time_constant']
    filter_steering_time_constant: float = _DEFAULTS['filter_steering_time_constant']
    filter_roll_rebuild_threshold: float = _DEFAULTS['filter_roll_rebuild_threshold']
    limits_curvature: float = _DEFAULTS['limits_curvature']
    limits_steering_angle: float = _DEFAULTS['limits_steering_angle']
    limits_curvature_rate: float = _DEFAULTS['limits_curvature_rate']
    limits_steering_angle_rate: float = _DEFAULTS['limits_steering_angle_rate']
    failsoft_hold_time: float = _DEFAULTS['failsoft_hold_time']
    failsoft_fade_time: float = _DEFAULTS['failsoft_fade_time']
    input_max_force_factor: float = _DEFAULTS['input_max_force_factor']
    input_max_speed: float = _DEFAULTS['input_max_speed']
    input_max_yaw_rate: float = _DEFAULTS['input_max_yaw_rate']
    input_max_future: float = _DEFAULTS['input_max_future']
    time_jump_back_tolerance: float = _DEFAULTS['time_jump_back_tolerance']
    time_clock_stop_timeout: float = _DEFAULTS['time_clock_stop_timeout']
    frames_odom: str = _DEFAULTS['frames_odom']
    frames_base_link: str = _DEFAULTS['frames_base_link']
    frames_hitch: str = _DEFAULTS['frames_hitch']
    frames_imu: str = _DEFAULTS['frames_imu']
    steering_joint: str = _DEFAULTS['steering_joint']
    control_joints_right: str = _DEFAULTS['control_joints_right']
    control_joints_left: str = _DEFAULTS['control_joints_left']
    use_imu_roll: bool = _DEFAULTS['use_imu_roll']
    tractor_cog_x: float = _DEFAULTS['tractor_cog_x']
    tractor_cog_y: float = _DEFAULTS['tractor_cog_y']
    wrench_sensor_x: float = _DEFAULTS['wrench_sensor_x']
    wrench_sensor_y: float = _DEFAULTS['wrench_sensor_y']
    wrench_sensor_yaw: float = _DEFAULTS['wrench_sensor_yaw']
    wrench_sensor_kind: WrenchSensorKind = _DEFAULTS['wrench_sensor_kind']
    observer_time_constant: float = _DEFAULTS['observer_time_constant']
    observer_drift_time_constant: float = _DEFAULTS['observer_drift_time_constant']
    observer_relaxation_length: float = _DEFAULTS['observer_relaxation_length']
    observer_actuator_model: bool = _DEFAULTS['observer_actuator_model']
    actuator_dead_time: float = _DEFAULTS['actuator_dead_time']
    actuator_time_constant: float = _DEFAULTS['actuator_time_constant']
    actuator_rate_limit: float = _DEFAULTS['actuator_rate_limit']
    identification_enabled: bool = _DEFAULTS['identification_enabled']
    identification_time_constant: float = _DEFAULTS['identification_time_constant']
    identification_forgetting_time: float = _DEFAULTS['identification_forgetting_time']
    identification_min_draft: float = _DEFAULTS['identification_min_draft']
    identification_max_need_rate: float = _DEFAULTS['identification_max_need_rate']
    identification_excitation_time: float = _DEFAULTS['identification_excitation_time']
    identification_min_draft_std: float = _DEFAULTS['identification_min_draft_std']
    identification_need_noise: float = _DEFAULTS['identification_need_noise']
    identification_offset_prior_std: float = _DEFAULTS['identification_offset_prior_std']
    identification_slope_prior_std: float = _DEFAULTS['identification_slope_prior_std']
    identification_offset_rate: float = _DEFAULTS['identification_offset_rate']
    identification_estimate_file: str = _DEFAULTS['identification_estimate_file']
    feedforward: FeedforwardMode = _DEFAULTS['feedforward']
    visualization_rate: float = _DEFAULTS['visualization_rate']
    diagnostics_period: float = _DEFAULTS['diagnostics_period']
    diagnostics_traction_margin_warn: float = _DEFAULTS['diagnostics_traction_margin_warn']
    diagnostics_hardware_id: str = _DEFAULTS['diagnostics_hardware_id']
    input_wrench_expected_rate: float = _DEFAULTS['input_wrench_expected_rate']
    input_odom_expected_rate: float = _DEFAULTS['input_odom_expected_rate']
    input_imu_expected_rate: float = _DEFAULTS['input_imu_expected_rate']
    input_joint_states_expected_rate: float = _DEFAULTS['input_joint_states_expected_rate']
    command_filter_type: CommandFilterType = _DEFAULTS['command_filter_type']
    qos_outputs_depth: int = _DEFAULTS['qos_outputs_depth']
    qos_outputs_reliability: QosReliability = _DEFAULTS['qos_outputs_reliability']
    qos_cmd_vel_in_depth: int = _DEFAULTS['qos_cmd_vel_in_depth']
    qos_cmd_vel_in_reliability: QosReliability = _DEFAULTS['qos_cmd_vel_in_reliability']
    command_filter_timeout: float = _DEFAULTS['command_filter_timeout']
    command_filter_max_added_yaw_rate: float = _DEFAULTS['command_filter_max_added_yaw_rate']
    command_filter_added_yaw_rate_rate: float = _DEFAULTS['command_filter_added_yaw_rate_rate']
    adaptation_enabled: bool = _DEFAULTS['adaptation_enabled']
    adaptation_min_speed: float = _DEFAULTS['adaptation_min_speed']
    adaptation_max_steering_rate: float = _DEFAULTS['adaptation_max_steering_rate']
    adaptation_force_rate: float = _DEFAULTS['adaptation_force_rate']
    adaptation_moment_rate: float = _DEFAULTS['adaptation_moment_rate']
    adaptation_curvature_noise: float = _DEFAULTS['adaptation_curvature_noise']
    adaptation_drift_noise: float = _DEFAULTS['adaptation_drift_noise']
    adaptation_gate: float = _DEFAULTS['adaptation_gate']
    adaptation_gate_persistence: int = _DEFAULTS['adaptation_gate_persistence']
    adaptation_max_bias: float = _DEFAULTS['adaptation_max_bias']
    adaptation_max_curvature_error: float = _DEFAULTS['adaptation_max_curvature_error']
    qos_wrench_depth: int = _DEFAULTS['qos_wrench_depth']
    qos_wrench_reliability: str = _DEFAULTS['qos_wrench_reliability']
    qos_odom_depth: int = _DEFAULTS['qos_odom_depth']
    qos_odom_reliability: str = _DEFAULTS['qos_odom_reliability']
    qos_imu_depth: int = _DEFAULTS['qos_imu_depth']
    qos_imu_reliability: str = _DEFAULTS['qos_imu_reliability']
    qos_joint_states_depth: int = _DEFAULTS['qos_joint_states_depth']
    qos_joint_states_reliability: str = _DEFAULTS['qos_joint_states_reliability']

    def __post_init__(self) -> None:
        """Cross-parameter checks that keep one cycle bounded.

        Raises:
            ParameterError: only one of ``control_joints.right`` / ``.left`` set, or both
                the same joint.
            ParameterError: ``prediction.horizon / prediction.spacing`` above
                :data:`MAX_PATH_POSES` (the predicted path would be too long to compute and
                send every cycle); or the residual observer with its drift part
                (``observer.time_constant`` and ``observer.drift_time_constant`` > 0) and
                ``adaptation.enabled`` together: both fit the model to the measured drift
                and fight (on the field draft-step pass, seed 101, τ = 2 s: 11.1 cm RMS at
                C with both, 2.4 cm without the drift part or without the adaptation),
                so the observer replaces the adaptation; or ``identification.enabled``
                without the residual observer (``observer.time_constant`` 0): the
                identified feed-forward keeps only the draft's part, the observer carries
                the offset.
        """
        right, left = self.control_joints_right, self.control_joints_left
        if bool(right) != bool(left):
            raise ParameterError('control_joints.right' if not right else 'control_joints.left',
                                 'set both control_joints.right and .left, or neither '
                                 '(steering_joint is then the control)')
        if right and right == left:
            raise ParameterError('control_joints.left', f'{left!r} is also control_joints.right:'
                                 ' name the left and the right joint')
        poses = self.prediction_horizon / self.prediction_spacing
        if poses > MAX_PATH_POSES:
            raise ParameterError('prediction.horizon', (
                f'{self.prediction_horizon:.6g} m over prediction.spacing '
                f'{self.prediction_spacing:.6g} m is {poses:.6g} poses, more than '
                f'{MAX_PATH_POSES}: shorten the horizon or widen the spacing'))
        if self.observer_time_constant > 0.0 and self.observer_drift_time_constant > 0.0 \
                and self.adaptation_enabled:
            raise ParameterError('observer.time_constant', (
                'the residual observer with its drift part replaces the online adaptation '
                '(both fit the model to the measured drift and fight): set '
                'adaptation.enabled false, or observer.drift_time_constant 0'))
        if self.identification_enabled and self.observer_time_constant <= 0.0:
            raise ParameterError('identification.enabled', (
                'the identified feed-forward carries the draft\'s part only, the residual '
                'observer the offset: set observer.time_constant > 0'))

    @property
    def cog(self) -> tuple[float, float]:
        """C's position in base_link (``tractor.cog.x``, ``tractor.cog.y``) [m]."""
        return (self.tractor_cog_x, self.tractor_cog_y)

    @property
    def hardware_id(self) -> str:
        """The diagnostics' hardware_id: ``diagnostics.hardware_id``, else ``frames.hitch``."""
        return self.diagnostics_hardware_id or self.frames_hitch

    def get(self, name: str) -> Any:
        """The value of the node parameter ``name`` (``timeout.wrench``).

        Raises:
            ParameterError: ``name`` is not a node parameter (a typo is an error, never a
                default).
        """
        if name not in NODE_PARAMETER_SPECS:
            raise ParameterError(name, 'unknown parameter')
        return getattr(self, self.attribute(name))

    def input(self, name: str) -> InputSettings:
        """The settings of the input ``name`` (a row of :data:`PORTS`).

        Built once per :class:`Settings` (they are frozen; a change is a new instance), so
        the cycle's look-ups cost a dict access.

        Raises:
            KeyError: ``name`` is not an input.
        """
        return self._inputs[name]

    @cached_property
    def _inputs(self) -> dict[str, InputSettings]:
        """:meth:`input` of every row of :data:`PORTS`, by name."""
        return {port.name: InputSettings(float(self.get(port.timeout_parameter)),
                                         int(self.get(port.depth_parameter)),
                                         self.get(port.reliability_parameter),
                                         float(self.get(port.expected_rate_parameter)),
                                         port.is_required(self))
                for port in BY_NAME.values()}

    def expected_rate(self, input_name: str) -> float:
        """``input.<name>.expected_rate`` [Hz] of an input (0: not monitored)."""
        return self.input(input_name).expected_rate

    def estimator_settings(self) -> EstimatorSettings:
        """The estimator's tuning from the adaptation.* parameters."""
        return EstimatorSettings(
            min_speed=self.adaptation_min_speed,
            max_steering_rate=self.adaptation_max_steering_rate,
            force_std_rate=self.adaptation_force_rate,
            moment_std_rate=self.adaptation_moment_rate,
            curvature_std=self.adaptation_curvature_noise,
            drift_std=self.adaptation_drift_noise, gate=self.adaptation_gate,
            gate_persistence=int(self.adaptation_gate_persistence),
            max_force=self.adaptation_max_bias, max_moment=self.adaptation_max_bias,
            max_curvature_error=self.adaptation_max_curvature_error)

    @staticmethod
    def attribute(name: str) -> str:
        """Attribute of a parameter name: ``timeout.wrench`` -> ``timeout_wrench``."""
        return name.replace('.', '_')

    @classmethod
    def from_flat(cls, values: Mapping[str, Any], base: Settings | None = None, *,
                  strict: bool = True) -> Settings:
        """Build from ``{'timeout.wrench': 0.5, ...}``; missing names come from ``base``.

        Args:
            values: flat parameter names and values.
            base: the settings to start from (default: the table defaults).
            strict: raise on names that are neither node parameters nor
                :data:`FOREIGN_PARAMETERS`; else skip them (e.g. model names).

        Raises:
            ParameterError: unknown name (strict), wrong type or out of range.
        """
        changes: dict[str, Any] = {}
        for name, value in values.items():
            spec = NODE_PARAMETER_SPECS.get(name)
            if spec is None:
                if strict and name not in FOREIGN_PARAMETERS:
                    raise ParameterError(name, 'unknown parameter')
                continue
            changes[cls.attribute(name)] = spec.check(value)
        return replace(base if base is not None else cls(), **changes)

    def to_flat(self) -> dict[str, Any]:
        """The settings under their parameter names."""
        return {name: getattr(self, self.attribute(name)) for name in NODE_PARAMETER_SPECS}


assert {f.name for f in fields(Settings)} == {
    Settings.attribute(n) for n in NODE_PARAMETER_SPECS}, 'Settings and its table differ'
assert all(n in NODE_PARAMETER_SPECS for p in PORTS for n in (*p.parameters, *(
    (p.required_by,) if p.required_by else ()))), 'an input parameter missing from the table'
