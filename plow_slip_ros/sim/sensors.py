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
"""Sensor models: noise, bias and rates, deterministic from the seed.

Rates: hitch wrench and IMU 100 Hz, odometry, joint states and truth 50 Hz. Every sample is the
true value at the sample instant plus a constant bias (drawn once per run) and noise:

- hitch wrench (frame ``hitch``, aligned with ``base_link``): the force of the implement on
  the tractor, white noise of ``wrench_force_noise``·D₀ (D₀ the scenario's nominal draft) and a
  bias of ``wrench_force_bias``·D₀; torque.z about the hitch point with noise
  ``wrench_torque_noise``·D₀·1 m. force.z is a nominal vertical pull of −0.3·D (not modelled
  otherwise), torque.x/y are noise only.
- odometry (``odom`` → ``base_link``, RTK-GNSS/INS grade): position with white noise plus a
  slow wander (low-pass, 2 s), heading noise; twist (u, v, ω) of C in the planar body frame.
- IMU (``imu_link`` at C, aligned with the tilted body): orientation from roll α and heading
  θ (pitch 0), angular velocity (α̇, ω·sin α, ω·cos α) and specific force
  R_x(α)ᵀ·(a_x, a_y, g) with a_x = u̇ − v·ω, a_y = v̇ + u·ω; gyro and accelerometer biases.
- joint states: the front wheel angle δ_s (wheeled) or the belt speed ratio ε (crawler,
  from the sprocket speeds).
- draft pins (not in the bag, :attr:`Measurement.draft_pin_x`): production tractors measure
  the longitudinal hitch force only, with load pins in the lower links; white noise
  ``draft_pin_noise``·D₀ and a bias ``draft_pin_bias``·D₀.
- GNSS (scenarios with a :class:`GnssSpec`, see there): a delayed RTK fix of the antenna on
  the cab roof, optionally roll-compensated back to C, replaces the odometry pose.
"""
from __future__ import annotations

import math
import operator
from dataclasses import dataclass, fields
from typing import Literal

import numpy as np

from plow_slip_ros.sim.errors import SimParameterError
from plow_slip_ros.sim.noise import gauss_markov_columns, lowpass_noise

FAST_RATE = 100.0  # wrench, IMU [Hz]
SLOW_RATE = 50.0   # odometry, joint states, truth, driver [Hz]
_G = 9.80665  # g [m/s²]
VERTICAL_PULL = 0.3  # force.z = −VERTICAL_PULL·D (nominal, not part of the planar model)


@dataclass(frozen=True)
class SensorSpec:
    """Standard deviations of sensor noise and biases (SI units unless a fraction).

    Attributes:
        wrench_force_noise: White force noise as a fraction of the nominal draft.
        wrench_force_bias: Std of the constant force bias, fraction of the nominal draft.
        wrench_torque_noise: Torque noise, fraction of the nominal draft times 1 m.
        odom_position_noise: White position noise [m].
        odom_position_wander: Std of the slow (2 s) position error [m].
        odom_heading_noise: [rad].
        odom_roll_noise: [rad].
        odom_speed_noise: Noise of u and v [m/s].
        odom_yaw_rate_noise: [rad/s].
        imu_tilt_noise: Roll (and pitch) noise of the orientation [rad].
        imu_yaw_noise: Heading noise of the orientation [rad].
        gyro_noise: [rad/s].
        gyro_bias: Std of the constant gyro bias per axis [rad/s].
        accel_noise: [m/s²].
        accel_bias: Std of the constant accelerometer bias per axis [m/s²].
        steering_noise: Steering angle encoder noise [rad].
        speed_ratio_noise: Belt speed ratio noise [-].
        draft_pin_noise: White noise of the draft pins, fraction of the nominal draft (load
            pins of an electronic hitch control: a few % of full scale; typical value,
            assumed).
        draft_pin_bias: Std of their constant bias, fraction of the nominal draft.
    """

    wrench_force_noise: float = 0.015
    wrench_force_bias: float = 0.005
    wrench_torque_noise: float = 0.015
    odom_position_noise: float = 0.01
    odom_position_wander: float = 0.01
    odom_heading_noise: float = 0.002
    odom_roll_noise: float = 0.002
    odom_speed_noise: float = 0.01
    odom_yaw_rate_noise: float = 0.002
    imu_tilt_noise: float = 0.002
    imu_yaw_noise: float = 0.005
    gyro_noise: float = 0.003
    gyro_bias: float = 0.001
    accel_noise: float = 0.05
    accel_bias: float = 0.02
    steering_noise: float = 0.002
    speed_ratio_noise: float = 0.001
    draft_pin_noise: float = 0.02
    draft_pin_bias: float = 0.01

    def __post_init__(self) -> None:
        """Check that every standard deviation is >= 0."""
        for f in fields(self):
            if getattr(self, f.name) < 0.0:
                raise SimParameterError(f'sensor {f.name} must be >= 0')

    def odom_pose_covariance(self) -> np.ndarray:
        """Row-major 6×6 covariance of (x, y, z, roll, pitch, yaw)."""
        var_xy = self.odom_position_noise ** 2 + self.odom_position_wander ** 2
        return _diag6(var_xy, var_xy, 1.0e-4, self.odom_roll_noise ** 2,
                      self.odom_roll_noise ** 2, self.odom_heading_noise ** 2)

    def odom_twist_covariance(self) -> np.ndarray:
        """Row-major 6×6 covariance of (u, v, w, ω_x, ω_y, ω_z)."""
        var_v = self.odom_speed_noise ** 2
        return _diag6(var_v, var_v, 1.0e-4, 1.0e-4, 1.0e-4, self.odom_yaw_rate_noise ** 2)

    def imu_covariances(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Row-major 3×3 covariances of orientation, angular velocity, linear acceleration."""
        tilt, yaw = self.imu_tilt_noise ** 2, self.imu_yaw_noise ** 2
        gyro = self.gyro_noise ** 2 + self.gyro_bias ** 2
        acc = self.accel_noise ** 2 + self.accel_bias ** 2
        return (np.diag([tilt, tilt, yaw]).ravel(), np.diag([gyro] * 3).ravel(),
                np.diag([acc] * 3).ravel())


def _diag6(*values: float) -> np.ndarray:
    return np.diag(np.array(values, dtype=float)).ravel()


@dataclass(frozen=True)
class GnssSpec:
    """An RTK-GNSS receiver with its antenna on the cab roof (the guidance position).

    A fix of epoch t_e (every 1/``rate`` s) is the true antenna position plus an RTK error
    and arrives ``latency`` later; the driver sees the latest arrived fix. The antenna sits
    ``antenna_height`` above the ground and ``antenna_x`` ahead of C, so a roll α moves the
    fix by −h·sin α sideways (REP 103: α > 0 right side down moves it to the right):

        p_ant = p_C + R(θ)·(x_a, −h·sin α)

    The RTK error per axis is a first-order Gauss-Markov process (std ``rtk_error``,
    correlation time ``rtk_correlation_time``) plus white noise ``white_noise``. Heading:
    ``'dual_antenna'`` (θ plus white noise ``heading_noise``) or ``'course'`` (the direction
    of the antenna's velocity, i.e. θ + ψ with ψ the drift angle, with a velocity noise
    ``course_speed_noise``). With ``roll_compensation`` the reported position of C is
    p_ant − R(θ_m)·(x_a, −h·sin α_m) with the measured heading and the IMU roll at t_e
    (as AgOpenGPS does with its antenna height and roll); otherwise p_ant − R(θ_m)·(x_a, 0).

    Sources: rates, latency and accuracy as in receiver datasheets (u-blox ZED-F9P: RTK up
    to 20 Hz, 0.01 m + 1 ppm CEP; Trimble/NovAtel: RTK 1 cm + 1 ppm RMS, latency < 20-50 ms);
    the issue 9 ranges 10-20 Hz, 20-100 ms, 1-2 cm over 10-100 s; the Gauss-Markov form:
    Gelb (1974), *Applied Optimal Estimation*; correlation time, antenna height 2.8 m and
    heading noise: typical values, assumed.

    Attributes:
        rate: Fix rate [Hz]; 100 Hz / rate must be an integer.
        latency: Fix latency [s], a multiple of 10 ms.
        rtk_error: Std of the correlated error per axis [m].
        rtk_correlation_time: Its correlation time [s].
        white_noise: Std of the white position noise per axis [m].
        antenna_height: h [m].
        antenna_x: x_a [m].
        heading: ``'dual_antenna'`` or ``'course'``.
        heading_noise: Dual antenna heading noise [rad].
        course_speed_noise: Velocity noise per axis for the course [m/s].
        roll_compensation: Report C by removing the roll lever arm with the IMU roll.
    """

    rate: float = 10.0
    latency: float = 0.05
    rtk_error: float = 0.012
    rtk_correlation_time: float = 30.0
    white_noise: float = 0.003
    antenna_height: float = 2.8
    antenna_x: float = 0.0
    heading: Literal['dual_antenna', 'course'] = 'dual_antenna'
    heading_noise: float = 0.002
    course_speed_noise: float = 0.02
    roll_compensation: bool = True

    def __post_init__(self) -> None:
        """Check the ranges and that epochs and latency fall on 100 Hz samples."""
        per = FAST_RATE / self.rate if self.rate > 0.0 else 0.0
        if not (per >= 1.0 and abs(per - round(per)) < 1e-9):
            raise SimParameterError('GNSS rate must divide 100 Hz (e.g. 10, 20, 25, 50 Hz)')
        lag = self.latency * FAST_RATE
        if not (self.latency >= 0.0 and abs(lag - round(lag)) < 1e-6):
            raise SimParameterError('GNSS latency must be a multiple of 10 ms, >= 0')
        for name in ('rtk_error', 'white_noise', 'antenna_height', 'heading_noise',
                     'course_speed_noise'):
            if not getattr(self, name) >= 0.0:
                raise SimParameterError(f'GNSS {name} must be >= 0')
        if not self.rtk_correlation_time > 0.0:
            raise SimParameterError('GNSS correlation time must be > 0 s')
        if self.heading not in ('dual_antenna', 'course'):
            raise SimParameterError("GNSS heading must be 'dual_antenna' or 'course'")

    @property
    def samples_per_epoch(self) -> int:
        """100 Hz samples per fix."""
        return int(round(FAST_RATE / self.rate))

    @property
    def latency_samples(self) -> int:
        """Latency in 100 Hz samples."""
        return int(round(self.latency * FAST_RATE))


#: The kinds of :class:`FaultWindow`.
FAULT_KINDS = ('wrench_dropout', 'solver_failure')


@dataclass(frozen=True)
class FaultWindow:
    """A fault during [start, start + duration) of simulated time.

    ``'wrench_dropout'``: the hitch wrench sensor (and the draft pins) publishes nothing:
    no ``/hitch/wrench`` message in the bag, and a driver keeps seeing the last sample
    before the window (:attr:`Measurement.wrench_age` grows). ``'solver_failure'``: the
    simulator does nothing; the window tells the pipeline side when to inject failures.

    Attributes:
        kind: One of :data:`FAULT_KINDS`.
        start: Start time [s].
        duration: Length [s] (> 0).
    """

    kind: Literal['wrench_dropout', 'solver_failure']
    start: float
    duration: float

    def __post_init__(self) -> None:
        """Check the kind and the window."""
        if self.kind not in FAULT_KINDS:
            raise SimParameterError(f'fault kind must be one of {FAULT_KINDS}, '
                                    f'got {self.kind!r}')
        if not (math.isfinite(self.start) and self.start >= 0.0
                and math.isfinite(self.duration) and self.duration > 0.0):
            raise SimParameterError('a fault window needs a start >= 0 s and a duration > 0 s')

    @property
    def end(self) -> float:
        """The end time, start + duration [s]."""
        return self.start + self.duration

    def covers(self, t: float) -> bool:
        """True when t [s] lies in [start, end)."""
        return self.start <= t < self.end


@dataclass(frozen=True)
class Measurement:
    """The latest noisy sensor values, as a driver sees them at time t.

    Attributes:
        t: Simulated time since the start [s].
        x: Odometry position of C in ``odom`` [m].
        y: Odometry position of C in ``odom`` [m].
        heading: Odometry yaw θ [rad].
        roll: IMU roll α [rad] (REP 103, positive right side down).
        u: Odometry forward velocity [m/s].
        v: Odometry lateral velocity (left) [m/s].
        yaw_rate: Odometry yaw rate ω [rad/s].
        gyro_z: IMU angular velocity about its z axis [rad/s].
        force_x: Hitch force on the tractor, x [N] (draft: negative).
        force_y: Hitch force on the tractor, y [N].
        torque_z: Hitch torque about the hitch point [N·m].
        draft: −force_x [N].
        steering_angle: Measured front wheel angle [rad, + left] (0.0 on a crawler).
        track_speed_ratio: Measured belt speed ratio ε (0.0 on a wheeled tractor), from the
            sprocket speeds (the joint state).
        draft_pin_x: What lower-link draft pins measure: the longitudinal hitch force only
            [N] (negative when pulling), with its own noise and bias. force_x/force_y/
            torque_z are the full dynamometer; the consumer chooses.
        fix_x: The GNSS antenna fix as received (no lever-arm correction) [m]; = x without
            GNSS.
        fix_y: The same, y [m].
        fix_age: t minus the epoch of the fix behind x, y, heading [s] (0 without GNSS).
        wrench_age: t minus the time of the wrench sample (force_*, torque_z, draft_pin_x)
            [s]: 0 while the sensor publishes; during a wrench dropout the last sample
            before it holds and its age grows.
    """

    t: float
    x: float
    y: float
    heading: float
    roll: float
    u: float
    v: float
    yaw_rate: float
    gyro_z: float
    force_x: float
    force_y: float
    torque_z: float
    draft: float
    steering_angle: float
    track_speed_ratio: float
    draft_pin_x: float = 0.0
    fix_x: float = 0.0
    fix_y: float = 0.0
    fix_age: float = 0.0
    wrench_age: float = 0.0

    @property
    def speed(self) -> float:
        """Odometry ground speed √(u² + v²) [m/s]."""
        return math.hypot(self.u, self.v)


@dataclass(frozen=True)
class TruthState:
    """Noise-free values at one instant (the fields of ``/truth/state``, in this order).

    Attributes:
        curvature: Curvature of C's path (ω + ψ̇)/V [1/m], + left.
        longitudinal_slip: δ = 1 − u/V_t [-].
        lateral_slip: ν = v/V_t [-].
        yaw_rate: ω [rad/s].
        speed: V = √(u² + v²) [m/s].
        track_speed: V_t, running gear speed held by the governor [m/s].
        mu_left: Peak friction coefficient Σ τ_max·dA / ΣN under the left side [-].
        mu_right: The same under the right side [-].
        f_left: Rolling resistance coefficient under the left side [-].
        f_right: The same under the right side [-].
        draft: D, the longitudinal plow force [N] (positive).
        steering_angle: Front wheel angle δ_s [rad] (0 on a crawler).
        track_speed_ratio: Belt speed ratio ε (0 on a wheeled tractor).
        roll: α [rad].
        hitch_force_x: F_x on the tractor [N].
        hitch_force_y: F_y on the tractor [N].
        hitch_torque_z: T_z about the hitch point [N·m].
        normal_load_left: Normal load of the left side [N].
        normal_load_right: Normal load of the right side [N].
        shear_modulus_left: K_x of the soil under the left side [m].
        shear_modulus_right: K_x of the soil under the right side [m].
        drift_angle: ψ = atan2(v, u) [rad].
    """

    curvature: float
    longitudinal_slip: float
    lateral_slip: float
    yaw_rate: float
    speed: float
    track_speed: float
    mu_left: float
    mu_right: float
    f_left: float
    f_right: float
    draft: float
    steering_angle: float
    track_speed_ratio: float
    roll: float
    hitch_force_x: float
    hitch_force_y: float
    hitch_torque_z: float
    normal_load_left: float
    normal_load_right: float
    shear_modulus_left: float
    shear_modulus_right: float
    drift_angle: float

    def values(self) -> tuple[float, ...]:
        """The fields in the order of :data:`TRUTH_LABELS` (a row of the truth table)."""
        return _TRUTH_VALUES(self)


#: Field names of ``/truth/state`` (its ``layout.dim[0].label``, comma separated).
TRUTH_LABELS = tuple(f.name for f in fields(TruthState))
_TRUTH_VALUES = operator.attrgetter(*TRUTH_LABELS)


@dataclass(frozen=True)
class ExtraTruth:
    """Further noise-free values at one instant (in memory only, not in the bag).

    Attributes:
        cross_track: Signed offset of C from the scenario's AB line [m], + left of A→B.
        plow_x: The plow's centre of resistance K in ``odom``, x [m] (it cuts the furrow).
        plow_y: The same, y [m].
        plow_cross_track: K's offset from the AB line [m].
        plow_yaw: γ, the plow's yaw relative to the tractor [rad] (0 on a rigid hitch).
        depth_factor: Working depth relative to the set depth (plow-in ramp, schedule and
            variation) [-].
        soil_strength: The strength factor g at C [-] (1 without variation).
        gnss_error_x: RTK error of the fix in use, x [m] (0 without GNSS).
        gnss_error_y: The same, y [m].
        normal_load_front: Front axle load [N] (a crawler: 0).
        normal_load_rear: Rear axle load [N] (a crawler: both tracks).
        contact_force_y: ΣF_y of the running gear [N].
    """

    cross_track: float
    plow_x: float
    plow_y: float
    plow_cross_track: float
    plow_yaw: float
    depth_factor: float
    soil_strength: float
    gnss_error_x: float
    gnss_error_y: float
    normal_load_front: float
    normal_load_rear: float
    contact_force_y: float

    def values(self) -> tuple[float, ...]:
        """The fields in the order of :data:`EXTRA_TRUTH_LABELS`."""
        return _EXTRA_VALUES(self)


#: Further truth columns of :meth:`SimResult.column` (the fields of :class:`ExtraTruth`; in
#: memory only, not in the bag, so the bags' ``/truth/state`` layout stays as it is).
EXTRA_TRUTH_LABELS = tuple(f.name for f in fields(ExtraTruth))
_EXTRA_VALUES = operator.attrgetter(*EXTRA_TRUTH_LABELS)

# Columns of the sensor logs.
WRENCH_COLUMNS = ('force_x', 'force_y', 'force_z', 'torque_x', 'torque_y', 'torque_z')
IMU_COLUMNS = ('qx', 'qy', 'qz', 'qw', 'gyro_x', 'gyro_y', 'gyro_z', 'acc_x', 'acc_y', 'acc_z')
ODOM_COLUMNS = ('x', 'y', 'qx', 'qy', 'qz', 'qw', 'u', 'v', 'yaw_rate')


def quaternion(roll: float, yaw: float) -> tuple[float, float, float, float]:
    """Quaternion (x, y, z, w) of R = R_z(yaw)·R_x(roll) (pitch 0)."""
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    return sr * cy, sr * sy, cr * sy, cr * cy


@dataclass(frozen=True)
class SensorLog:
    """All sensor samples of one run (rows in time order).

    Attributes:
        fast_steps: Simulation step index of each 100 Hz sample.
        slow_steps: Simulation step index of each 50 Hz sample.
        wrench: (n_fast, 6) columns :data:`WRENCH_COLUMNS`.
        imu: (n_fast, 10) columns :data:`IMU_COLUMNS`.
        odom: (n_slow, 9) columns :data:`ODOM_COLUMNS` (noisy).
        joint: (n_slow,) steering angle or belt speed ratio (noisy).
        truth: (n_slow, len(TRUTH_LABELS)).
        truth_odom: (n_slow, 9) columns :data:`ODOM_COLUMNS` (noise-free).
        draft_pin: (n_fast,) draft pin force x [N] (not in the bag).
        gnss: (n_slow, 3) fix x, fix y [m] and fix age [s] of the fix in use (no GNSS: the
            odometry position and age 0).
        wrench_present: (n_fast,) False for the wrench samples of a wrench dropout (not
            published; the row holds what the sensor would have read); None: all present.
    """

    fast_steps: np.ndarray
    slow_steps: np.ndarray
    wrench: np.ndarray
    imu: np.ndarray
    odom: np.ndarray
    joint: np.ndarray
    truth: np.ndarray
    truth_odom: np.ndarray
    draft_pin: np.ndarray | None = None
    gnss: np.ndarray | None = None
    wrench_present: np.ndarray | None = None


class SensorSuite:
    """Samples the sensors from the true state; all noise is drawn up front.

    Args:
        spec: Noise levels.
        rngs: Named generators (see :func:`plow_slip_ros.sim.noise.streams`).
        n_fast: Number of 100 Hz samples.
        n_slow: Number of 50 Hz samples.
        nominal_draft: D₀ [N], scales the wrench noise.
        kind: ``'wheeled'`` (joint = steering angle) or ``'tracked'`` (belt speed ratio).
        gnss: The GNSS receiver (None: the odometry pose is the guidance pose).
        dropouts: Windows in which the wrench sensor (and the draft pins) publish nothing.
    """

    def __init__(self, spec: SensorSpec, rngs: dict[str, np.random.Generator], n_fast: int,
                 n_slow: int, nominal_draft: float, kind: str,
                 gnss: GnssSpec | None = None, dropouts: tuple[FaultWindow, ...] = ()) -> None:
        """Draw the biases and every noise sample of the run."""
        self.spec = spec
        self.kind = kind
        d0 = nominal_draft
        bias = rngs['bias']
        self.wrench_bias = bias.standard_normal(3) * (spec.wrench_force_bias * d0)
        self.gyro_bias = bias.standard_normal(3) * spec.gyro_bias
        self.accel_bias = bias.standard_normal(3) * spec.accel_bias
        self.wrench_noise = rngs['wrench'].standard_normal((n_fast, 6)) * np.array(
            [spec.wrench_force_noise * d0] * 3 + [spec.wrench_torque_noise * d0] * 3)
        imu = rngs['imu'].standard_normal((n_fast, 8))
        self.imu_noise = imu * np.array([spec.imu_tilt_noise, spec.imu_yaw_noise]
                                        + [spec.gyro_noise] * 3 + [spec.accel_noise] * 3)
        dt_slow = 1.0 / SLOW_RATE
        wander = np.stack([lowpass_noise(rngs[name], n_slow, dt_slow, spec.odom_position_wander,
                                         2.0) for name in ('odom_wander_x', 'odom_wander_y')],
                          axis=1)
        self.odom_noise = rngs['odom'].standard_normal((n_slow, 7)) * np.array(
            [spec.odom_position_noise] * 2 + [spec.odom_roll_noise, spec.odom_heading_noise]
            + [spec.odom_speed_noise] * 2 + [spec.odom_yaw_rate_noise])
        self.odom_noise[:, :2] += wander
        joint_std = spec.steering_noise if kind == 'wheeled' else spec.speed_ratio_noise
        self.joint_noise = joint_std * rngs['joint'].standard_normal(n_slow)
        self.wrench = np.zeros((n_fast, 6))
        self.imu = np.zeros((n_fast, 10))
        self.odom = np.zeros((n_slow, 9))
        self.joint = np.zeros(n_slow)
        self.truth = np.zeros((n_slow, len(TRUTH_LABELS)))
        self.truth_odom = np.zeros((n_slow, 9))
        self.fast_steps = np.zeros(n_fast, dtype=np.int64)
        self.slow_steps = np.zeros(n_slow, dtype=np.int64)
        # Draft pins: one draw, bias first, so a longer run extends a shorter one.
        pins = rngs['pins'].standard_normal(n_fast + 1)
        self.pin_bias = float(pins[0]) * spec.draft_pin_bias * d0
        self.pin_noise = pins[1:] * (spec.draft_pin_noise * d0)
        self.draft_pin = np.zeros(n_fast)
        times = np.arange(n_fast) / FAST_RATE
        self.wrench_present = np.ones(n_fast, dtype=bool)
        for window in dropouts:
            self.wrench_present &= ~((times >= window.start) & (times < window.end))
        self.latest_wrench = -1      # the last published wrench sample
        self.gnss_spec = gnss
        self.gnss = np.zeros((n_slow, 3))
        self.gnss_error = np.zeros((n_slow, 2))
        if gnss is not None:
            per = gnss.samples_per_epoch
            n_epochs = (n_fast - 1) // per + 2          # epoch −1 (before t = 0) and 0..
            g = gnss
            self.gnss_noise = gauss_markov_columns(
                rngs['gnss'], n_epochs, 1.0 / g.rate,
                (g.rtk_error, g.rtk_error, g.white_noise, g.white_noise, g.heading_noise,
                 g.course_speed_noise, g.course_speed_noise),
                (g.rtk_correlation_time, g.rtk_correlation_time, 0.0, 0.0, 0.0, 0.0, 0.0))
            # True x, y, θ, u, v, roll and the IMU's roll at every 100 Hz sample.
            self.pose_fast = np.zeros((n_fast, 7))

    def sample_fast(self, i: int, step: int, force_x: float, force_y: float, torque_z: float,
                    draft: float, heading: float, roll: float, roll_rate: float, yaw_rate: float,
                    acc_x: float, acc_y: float) -> None:
        """Record 100 Hz sample i (wrench and IMU) of simulation step ``step``."""
        self.fast_steps[i] = step
        if self.wrench_present[i]:
            self.latest_wrench = i
        wn, wb = self.wrench_noise[i], self.wrench_bias
        self.draft_pin[i] = force_x + self.pin_bias + self.pin_noise[i]
        self.wrench[i] = (force_x + wb[0] + wn[0], force_y + wb[1] + wn[1],
                          -VERTICAL_PULL * draft + wb[2] + wn[2], wn[3], wn[4], torque_z + wn[5])
        n, gb, ab = self.imu_noise[i], self.gyro_bias, self.accel_bias
        q = quaternion(roll + n[0], heading + n[1])
        ca, sa = math.cos(roll), math.sin(roll)
        self.imu[i] = (q[0], q[1], q[2], q[3],
                       roll_rate + gb[0] + n[2],
                       yaw_rate * sa + gb[1] + n[3],
                       yaw_rate * ca + gb[2] + n[4],
                       acc_x + ab[0] + n[5],
                       ca * acc_y + sa * _G + ab[1] + n[6],
                       -sa * acc_y + ca * _G + ab[2] + n[7])

    def record_pose(self, i: int, x: float, y: float, heading: float, u: float, v: float,
                    roll: float) -> None:
        """Keep the true pose of 100 Hz sample i for the delayed GNSS fixes (GNSS only)."""
        self.pose_fast[i] = (x, y, heading, u, v, roll, roll + self.imu_noise[i, 0])

    def gnss_fix(self, i: int) -> tuple[float, float, float, float, float, float, float, float]:
        """The latest fix that has arrived by 100 Hz sample i (see :class:`GnssSpec`).

        Returns:
            (x, y, heading of C as reported, fix x, fix y, age [s], RTK error x, y).
        """
        g = self.gnss_spec
        assert g is not None
        per = g.samples_per_epoch
        epoch = (i - g.latency_samples) // per                # may be −1 (before t = 0)
        row = self.pose_fast[max(epoch * per, 0)]              # the pose is frozen for t < 0
        px, py, th, u, v, roll, roll_imu = row
        n = self.gnss_noise[epoch + 1]
        c, s = math.cos(th), math.sin(th)
        lat = -g.antenna_height * math.sin(roll)
        fix_x = px + c * g.antenna_x - s * lat + n[0] + n[2]
        fix_y = py + s * g.antenna_x + c * lat + n[1] + n[3]
        if g.heading == 'dual_antenna':
            heading = th + n[4]
        else:
            heading = math.atan2(s * u + c * v + n[6], c * u - s * v + n[5])
        cm, sm = math.cos(heading), math.sin(heading)
        lat_m = -g.antenna_height * math.sin(roll_imu) if g.roll_compensation else 0.0
        x_c = fix_x - (cm * g.antenna_x - sm * lat_m)
        y_c = fix_y - (sm * g.antenna_x + cm * lat_m)
        age = (i - epoch * per) / FAST_RATE
        return x_c, y_c, heading, fix_x, fix_y, age, float(n[0]), float(n[1])

    def sample_slow(self, j: int, step: int, x: float, y: float, heading: float, roll: float,
                    u: float, v: float, yaw_rate: float, actuator: float,
                    truth: tuple[float, ...]) -> None:
        """Record 50 Hz sample j (odometry, joint state, truth) of simulation step ``step``.

        With GNSS the odometry pose (position and heading) is the latest arrived fix of
        100 Hz sample 2·j (recorded before), so the bag's ``/odom`` is what the driver saw.
        """
        self.slow_steps[j] = step
        n = self.odom_noise[j]
        if self.gnss_spec is None:
            q = quaternion(roll + n[2], heading + n[3])
            self.odom[j] = (x + n[0], y + n[1], q[0], q[1], q[2], q[3], u + n[4], v + n[5],
                            yaw_rate + n[6])
            self.gnss[j] = (x + n[0], y + n[1], 0.0)
        else:
            x_c, y_c, th_m, fix_x, fix_y, age, ex, ey = self.gnss_fix(2 * j)
            q = quaternion(roll + n[2], th_m)
            self.odom[j] = (x_c, y_c, q[0], q[1], q[2], q[3], u + n[4], v + n[5],
                            yaw_rate + n[6])
            self.gnss[j] = (fix_x, fix_y, age)
            self.gnss_error[j] = (ex, ey)
        self.truth_odom[j] = (x, y, *quaternion(roll, heading), u, v, yaw_rate)
        self.truth[j] = truth
        self.joint[j] = actuator + self.joint_noise[j]

    def measurement(self, i: int, j: int, t: float) -> Measurement:
        """The driver's view: latest 100 Hz sample i and 50 Hz sample j at time t [s].

        The wrench and the draft pins are those of the last published sample (i itself
        unless a dropout silences it; zeros, aged t, when none was published yet).
        """
        o, m = self.odom[j], self.imu[i]
        last = i if self.wrench_present[i] else self.latest_wrench
        if last >= 0:
            w, pin = self.wrench[last], float(self.draft_pin[last])
            age = 0.0 if last == i else t - last / FAST_RATE
        else:
            w, pin, age = np.zeros(6), 0.0, t
        qx, qy, qz, qw = o[2], o[3], o[4], o[5]
        heading = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
        iqx, iqy, iqz, iqw = m[0], m[1], m[2], m[3]
        roll = math.atan2(2.0 * (iqw * iqx + iqy * iqz), 1.0 - 2.0 * (iqx * iqx + iqy * iqy))
        act = float(self.joint[j])
        return Measurement(
            t=t, x=float(o[0]), y=float(o[1]), heading=heading, roll=roll, u=float(o[6]),
            v=float(o[7]), yaw_rate=float(o[8]), gyro_z=float(m[6]), force_x=float(w[0]),
            force_y=float(w[1]), torque_z=float(w[5]), draft=-float(w[0]),
            steering_angle=act if self.kind == 'wheeled' else 0.0,
            track_speed_ratio=act if self.kind == 'tracked' else 0.0,
            draft_pin_x=pin, fix_x=float(self.gnss[j, 0]),
            fix_y=float(self.gnss[j, 1]), fix_age=float(self.gnss[j, 2]), wrench_age=age)

    def log(self, n_fast: int | None = None, n_slow: int | None = None) -> SensorLog:
        """The recorded samples (the first ``n_fast`` / ``n_slow`` of a run stopped early)."""
        f, s = slice(n_fast), slice(n_slow)
        return SensorLog(self.fast_steps[f], self.slow_steps[s], self.wrench[f], self.imu[f],
                         self.odom[s], self.joint[s], self.truth[s], self.truth_odom[s],
                         self.draft_pin[f], self.gnss[s], self.wrench_present[f])
