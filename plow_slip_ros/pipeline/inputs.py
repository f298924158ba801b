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
"""Where samples enter the pipeline: typed, frozen input samples, their checks, their streams.

Each message becomes a frozen sample (:class:`WrenchSample`, :class:`OdomSample`,
:class:`ImuSample`, :class:`JointStateSample`) with integer nanosecond stamps and SI values.
A sample is checked once, here: its stamp against its stream (:meth:`InputStream.check_stamp`)
and its content against the limits (``check``). A rejected sample becomes a
:class:`Rejection` (a :class:`RejectReason` and the text a user reads); the stream counts it
and keeps its last accepted stamp, from which its :class:`InputStatus` (ok, missing, stale,
rejected) follows at any time.
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

from plow_slip_ros.pipeline.records import NS


class InputStatus(enum.Enum):
    """State of one input stream at a time."""

    OK = 'ok'
    MISSING = 'missing'      # nothing accepted yet
    STALE = 'stale'          # the last accepted sample is older than the time-out
    REJECTED = 'rejected'    # the newest sample was rejected (not a stale copy, see below)


class RejectReason(enum.Enum):
    """Why a sample was rejected where it entered."""

    DUPLICATED_STAMP = 'duplicated stamp'
    STAMP_OUT_OF_ORDER = 'stamp out of order'
    STAMP_IN_FUTURE = 'stamp in the future'
    WRONG_FRAME = 'wrong frame'
    NON_FINITE = 'NaN or Inf'
    FORCE_LIMIT = 'absurd force'
    TORQUE_LIMIT = 'absurd torque'
    SPEED_LIMIT = 'speed beyond the limit'
    YAW_RATE_LIMIT = 'yaw rate beyond the limit'
    POSITION_LIMIT = 'position beyond the limit'
    QUATERNION_NORM = 'quaternion not of unit norm'
    NO_POSITION = 'no position for the joint'
    STEERING_RANGE = 'steering angle beyond pi/2'
    DUPLICATED_NAME = 'duplicated joint name'
    NO_VELOCITY = 'no velocity for the sprocket joint'
    NO_TURN_CENTRE = 'steering angles without a common turn centre'
    STAMP_NOT_NORMALISED = 'stamp not normalised'


#: Largest |steering joint position| [rad, or 1 for a belt speed ratio]: a steered wheel at
#: 90 deg rolls across the tractor (tan(delta) is infinite, no curvature follows), and a belt
#: speed ratio of pi/2 already has one belt running backwards at half the other's speed; the
#: model's own control ranges are far inside (0.7 rad, 0.5).
MAX_STEERING = math.pi / 2

#: Rejections of a sample older than (or as old as) the newest accepted one.
STALE_COPY = frozenset({RejectReason.DUPLICATED_STAMP, RejectReason.STAMP_OUT_OF_ORDER})


@dataclass(frozen=True)
class Rejection:
    """A rejected sample: the reason and the text a user reads."""

    reason: RejectReason
    detail: str

    def __str__(self) -> str:
        """The user's text."""
        return self.detail


def finite(*values: float) -> bool:
    """True when every value is finite."""
    isfinite = math.isfinite
    for v in values:
        if not isfinite(v):
            return False
    return True


#: Largest | |q| - 1 | of an accepted orientation quaternion (odometry and IMU); within it the
#: quaternion is normalised, beyond it the sample is rejected.
QUATERNION_NORM_TOLERANCE = 0.01
#: Within this of 1 a norm is taken as exactly 1: the quaternion is used as it came (the yaw
#: and roll of a unit quaternion keep their bits).
_UNIT_NORM = 1e-9

Quaternion = tuple[float, float, float, float]


def quaternion_norm(q: Quaternion) -> float:
    """|q| = sqrt(x^2 + y^2 + z^2 + w^2)."""
    qx, qy, qz, qw = q
    return math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)


def check_quaternion(q: Quaternion) -> Rejection | None:
    """The one rule for orientations: finite, | |q| - 1 | <= QUATERNION_NORM_TOLERANCE."""
    if not finite(*q):
        return Rejection(RejectReason.NON_FINITE, 'NaN or Inf in the orientation quaternion')
    norm = quaternion_norm(q)
    if abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
        return Rejection(RejectReason.QUATERNION_NORM,
                         f'quaternion norm {norm:.4g} is not 1 (tolerance '
                         f'{QUATERNION_NORM_TOLERANCE:g})')
    return None


def normalised(q: Quaternion) -> Quaternion:
    """The quaternion divided by its norm; itself when its norm is within 1e-9 of 1."""
    norm = quaternion_norm(q)
    if abs(norm - 1.0) <= _UNIT_NORM:
        return q
    qx, qy, qz, qw = q
    return (qx / norm, qy / norm, qz / norm, qw / norm)


def quaternion_yaw(q: Quaternion) -> float:
    """Yaw of the normalised q (x, y, z, w) [rad]: atan2(2 (w z + x y), 1 - 2 (y^2 + z^2))."""
    qx, qy, qz, qw = normalised(q)
    return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


def quaternion_roll(q: Quaternion) -> float:
    """Roll of the normalised q [rad]: atan2(2 (w x + y z), 1 - 2 (x^2 + y^2))."""
    qx, qy, qz, qw = normalised(q)
    return math.atan2(2.0 * (qw * qx + qy * qz), 1.0 - 2.0 * (qx * qx + qy * qy))


def yaw_quaternion(yaw: float) -> Quaternion:
    """The unit quaternion of a rotation by ``yaw`` [rad] about z: (0, 0, sin, cos of yaw/2)."""
    return (0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw))


#: Nanoseconds per second: builtin_interfaces/Time's nanosec is below it.
_NANOSEC_LIMIT = 1_000_000_000


def check_time_fields(sec: int, nanosec: int) -> Rejection | None:
    """A header stamp's fields: ``sec >= 0``, ``0 <= nanosec < 1e9`` (a normalised stamp).

    ``sec = s - 4, nanosec = 4e9`` means the same instant as ``sec = s``; no ROS clock makes
    it, so such a stamp is a writer's bug, rejected rather than read as sec + nanosec / 1e9.
    A negative ``sec`` is before 1970 (and before the start of any simulation): no clock of a
    node makes it either. The decoders call it (they see the two fields; the samples hold
    nanoseconds) and put the rejection on the sample (``stamp_rejection``).
    """
    if sec < 0:
        return Rejection(RejectReason.STAMP_NOT_NORMALISED, f'stamp sec {sec} is negative')
    if not 0 <= nanosec < _NANOSEC_LIMIT:
        return Rejection(RejectReason.STAMP_NOT_NORMALISED,
                         f'stamp nanosec {nanosec} is not in [0, 1e9)')
    return None


@dataclass(frozen=True)
class WrenchSample:
    """Hitch wrench ON the tractor in the sensor frame: force [N] and torque [N m]."""

    stamp_ns: int
    frame_id: str
    force: tuple[float, float, float]
    torque: tuple[float, float, float]
    #: set by the decoder when the header stamp's fields are not normalised
    stamp_rejection: Rejection | None = field(default=None, compare=False,
                                              repr=False)

    def check(self, frame: str, max_force: float, factor: float) -> Rejection | None:
        """Frame, finiteness and magnitude: |F| <= factor G, |T| <= factor G x 1 m.

        Args:
            frame: the frame the wrench must be expressed in.
            max_force: factor x weight G [N].
            factor: the factor itself (for the message).
        """
        fx, fy, fz = self.force
        tx, ty, tz = self.torque
        if self.frame_id != frame:
            return Rejection(RejectReason.WRONG_FRAME,
                             f'frame {self.frame_id!r}, expected {frame!r}')
        if not finite(fx, fy, fz, tx, ty, tz):
            return Rejection(RejectReason.NON_FINITE, 'NaN or Inf component')
        if math.sqrt(fx * fx + fy * fy + fz * fz) > max_force:
            return Rejection(RejectReason.FORCE_LIMIT,
                             f'|F| = {math.sqrt(fx * fx + fy * fy + fz * fz):.0f} N exceeds '
                             f'{factor:g} x weight')
        if math.sqrt(tx * tx + ty * ty + tz * tz) > max_force * 1.0:
            return Rejection(RejectReason.TORQUE_LIMIT, f'|T| exceeds {factor:g} x weight x 1 m')
        return None

    def planar_in_base_link(self, yaw: float) -> tuple[float, float, float]:
        """(F_x, F_y, T_z) in the base_link axes of a sensor mounted at ``yaw`` [rad].

        The force is rotated by R(yaw): F_x = c f_x - s f_y, F_y = s f_x + c f_y (c, s the
        cosine and sine of yaw); the torque about z does not change.
        """
        fx, fy, _ = self.force
        c, sn = math.cos(yaw), math.sin(yaw)
        return (c * fx - sn * fy, sn * fx + c * fy, float(self.torque[2]))


@dataclass(frozen=True)
class OdomSample:
    """Odometry: pose of base_link in odom [m, quaternion x, y, z, w], twist in base_link.

    The twist: vx, vy [m/s], wz [rad/s]. The yaw [rad] is that of the normalised orientation
    (:func:`quaternion_yaw`), valid once :meth:`check` passed.
    """

    stamp_ns: int
    frame_id: str
    child_frame_id: str
    x: float
    y: float
    orientation: Quaternion
    vx: float
    vy: float
    wz: float
    #: set by the decoder when the header stamp's fields are not normalised
    stamp_rejection: Rejection | None = field(default=None, compare=False,
                                              repr=False)

    @property
    def yaw(self) -> float:
        """Yaw of the normalised orientation [rad]."""
        return quaternion_yaw(self.orientation)

    def check(self, frame: str, child_frame: str, max_speed: float,
              max_yaw_rate: float) -> Rejection | None:
        """Frames, finiteness, the orientation's norm, speed, yaw rate, |x|, |y| <= 1e7 m."""
        if self.frame_id != frame or self.child_frame_id != child_frame:
            return Rejection(RejectReason.WRONG_FRAME,
                             f'frames {self.frame_id!r} -> {self.child_frame_id!r}, expected '
                             f'{frame!r} -> {child_frame!r}')
        if not finite(self.x, self.y, self.vx, self.vy, self.wz):
            return Rejection(RejectReason.NON_FINITE, 'NaN or Inf component')
        rejection = check_quaternion(self.orientation)
        if rejection is not None:
            return rejection
        speed = math.hypot(self.vx, self.vy)
        if speed > max_speed:
            return Rejection(RejectReason.SPEED_LIMIT,
                             f'speed {speed:.1f} m/s exceeds {max_speed:g} m/s')
        if abs(self.wz) > max_yaw_rate:
            return Rejection(RejectReason.YAW_RATE_LIMIT,
                             f'yaw rate {self.wz:.2f} rad/s exceeds {max_yaw_rate:g} rad/s')
        if abs(self.x) > 1e7 or abs(self.y) > 1e7:
            return Rejection(RejectReason.POSITION_LIMIT, 'position beyond 1e7 m')
        return None


@dataclass(frozen=True)
class ImuSample:
    """IMU orientation (quaternion x, y, z, w) and yaw rate [rad/s]."""

    stamp_ns: int
    frame_id: str
    quaternion: tuple[float, float, float, float]
    yaw_rate: float
    #: set by the decoder when the header stamp's fields are not normalised
    stamp_rejection: Rejection | None = field(default=None, compare=False,
                                              repr=False)

    def check(self, frame: str) -> Rejection | None:
        """Frame ('' accepts any), a finite yaw rate and the orientation (check_quaternion)."""
        if frame and self.frame_id != frame:
            return Rejection(RejectReason.WRONG_FRAME,
                             f'frame {self.frame_id!r}, expected {frame!r}')
        if not finite(self.yaw_rate):
            return Rejection(RejectReason.NON_FINITE, 'NaN or Inf angular velocity')
        return check_quaternion(self.quaternion)

    @property
    def norm(self) -> float:
        """|q|."""
        return quaternion_norm(self.quaternion)

    @property
    def roll(self) -> float:
        """Roll of the normalised quaternion [rad] (:func:`quaternion_roll`)."""
        return quaternion_roll(self.quaternion)


@dataclass(frozen=True)
class JointStateSample:
    """Joint states: names, positions [rad or m] and velocities [rad/s or m/s]."""

    stamp_ns: int
    names: tuple[str, ...]
    positions: tuple[float, ...]
    velocities: tuple[float, ...] = ()
    #: set by the decoder when the header stamp's fields are not normalised
    stamp_rejection: Rejection | None = field(default=None, compare=False,
                                              repr=False)

    def position(self, joint: str) -> float | None:
        """Position of ``joint``; None when the joint is absent or has no position."""
        return self._field(self.positions, joint)

    def velocity(self, joint: str) -> float | None:
        """Velocity of ``joint``; None when the joint is absent or has no velocity."""
        return self._field(self.velocities, joint)

    def _field(self, values: tuple[float, ...], joint: str) -> float | None:
        if joint not in self.names:
            return None
        index = self.names.index(joint)
        return values[index] if index < len(values) else None

    def duplicated_name(self) -> Rejection | None:
        """A name given twice makes the message ambiguous (whose value is it?): rejected."""
        if len(set(self.names)) == len(self.names):
            return None
        seen: set[str] = set()
        twice = next(n for n in self.names if n in seen or seen.add(n))
        return Rejection(RejectReason.DUPLICATED_NAME, f'joint name {twice!r} given twice')

    def check_steering(self, joint: str) -> Rejection | None:
        """Unique joint names; the steering joint's position present, finite, |q| <= pi/2.

        A name given twice makes the message ambiguous (which position is the joint's?), so
        the whole message is rejected. The bound is :data:`MAX_STEERING`.
        """
        rejection = self.duplicated_name()
        if rejection is not None:
            return rejection
        value = self.position(joint)
        if value is None:
            return Rejection(RejectReason.NO_POSITION, 'no position for the steering joint')
        if not finite(value):
            return Rejection(RejectReason.NON_FINITE, 'NaN or Inf position')
        if abs(value) > MAX_STEERING:
            return Rejection(RejectReason.STEERING_RANGE,
                             f'steering angle {value:.2f} rad beyond pi/2')
        return None


#: [rad/s] Below this mean sprocket speed |w_r + w_l| / 2 the belt speed ratio of two
#: sprocket joints is undefined (0 / 0 at a standstill; at 0.1 rad/s a 0.35 m sprocket moves
#: the belt 3.5 cm/s, and one count of a 1000-line encoder sampled at 100 Hz is already
#: 0.6 rad/s): the sample is accepted (the stream stays fresh) and the control keeps its
#: last value.
MIN_SPROCKET_SPEED = 0.1


def ackermann_bicycle_angle(right: float, left: float, wheelbase: float,
                            gauge: float) -> float | None:
    """The bicycle-equivalent steering angle of two front wheel angles [rad, + left].

    Each wheel's angle is turned into the angle of a wheel on the centre line that shares its
    turn centre (wheel at lateral offset -B/2 (right) and +B/2 (left), l the wheelbase):

        delta_r' = atan(l tan d_r / (l - (B/2) tan d_r))
        delta_l' = atan(l tan d_l / (l + (B/2) tan d_l))
        delta    = (delta_r' + delta_l') / 2

    For an ideal Ackermann linkage (cot d_l - cot d_r = -B/l) both are exactly the centre
    line's angle atan(l / R); on a real linkage the mean of the two halves the linkage's error.
    It is the angle ros2_control's steering controllers take for their odometry
    (``SteeringKinematics::update_from_velocity``), regular at 0 (each term is ~d there), so
    noise around straight ahead stays noise, unlike the harmonic mean of the tangents
    2 tan d_l tan d_r / (tan d_l + tan d_r), which is 0 / 0 there. None when a denominator
    is not positive (no common turn centre: the wheel would point beyond the other side's
    pole, |tan d| >= 2 l / B).
    """
    half = 0.5 * gauge
    tr, tl = math.tan(right), math.tan(left)
    den_r, den_l = wheelbase - half * tr, wheelbase + half * tl
    if den_r <= 0.0 or den_l <= 0.0:
        return None
    return 0.5 * (math.atan(wheelbase * tr / den_r) + math.atan(wheelbase * tl / den_l))


def belt_speed_ratio(w_right: float, w_left: float) -> float:
    """Belt speed ratio eps of the two sprocket speeds [rad/s]: (w_r - w_l) / (w_r + w_l).

    docs/model.md §2: the right belt runs V_t (1 + eps), the left V_t (1 - eps) (+ turns
    left, kappa = 2 eps / B), so V_r / V_l = (1 + eps) / (1 - eps); with equal sprocket radii
    the ratio of the belt speeds is that of the sprocket speeds. Both joints positive driving
    forward. The caller keeps |w_r + w_l| / 2 >= :data:`MIN_SPROCKET_SPEED`.
    """
    return (w_right - w_left) / (w_right + w_left)


@dataclass(frozen=True)
class JointControl:
    """Where and how the applied control is read from joint_states.

    From ``steering_joint`` or ``control_joints.right/.left`` (:func:`joint_control`).

    Attributes:
        kind: ``'joint'``: one joint's position is the control, the front steering angle of a
            bicycle (or single steering joint) [rad] or a belt speed ratio a driver publishes
            [1]; ``'ackermann'``: two front steering joints (right, left) give
            :func:`ackermann_bicycle_angle` of their positions; ``'sprockets'``: two sprocket
            joints (right, left) give :func:`belt_speed_ratio` of their velocities.
        joints: the joint names: (name,) or (right, left).
        wheelbase: l [m] (ackermann).
        gauge: B [m] (ackermann).
    """

    kind: str
    joints: tuple[str, ...]
    wheelbase: float = 0.0
    gauge: float = 0.0

    def carried_by(self, sample: JointStateSample) -> bool:
        """True when every joint is named in ``sample`` (other messages are not this input's).

        ros2_control's joint_state_broadcaster sends all the joints of a robot in one
        message, a driver may send its own; one without the control's joints is ignored.
        """
        return all(j in sample.names for j in self.joints)

    def check(self, sample: JointStateSample) -> Rejection | None:
        """Unique names; the joints' positions (velocities for sprockets) finite and in range.

        Steering angles |d| <= pi/2 (:data:`MAX_STEERING`) and, for two, a common turn
        centre; a belt speed ratio |eps| <= pi/2.
        """
        if self.kind == 'joint':
            return sample.check_steering(self.joints[0])
        rejection = sample.duplicated_name()
        if rejection is not None:
            return rejection
        if self.kind == 'sprockets':
            wr, wl = (sample.velocity(j) for j in self.joints)
            if wr is None or wl is None:
                return Rejection(RejectReason.NO_VELOCITY,
                                 'no velocity for the sprocket joints '
                                 f'{self.joints[0]!r}, {self.joints[1]!r}')
            if not finite(wr, wl):
                return Rejection(RejectReason.NON_FINITE, 'NaN or Inf sprocket velocity')
            if abs(wr + wl) < 2.0 * MIN_SPROCKET_SPEED:
                return None
            eps = belt_speed_ratio(wr, wl)
            if abs(eps) > MAX_STEERING:
                return Rejection(RejectReason.STEERING_RANGE,
                                 f'belt speed ratio {eps:.2f} of the sprockets beyond pi/2')
            return None
        for joint in self.joints:
            rejection = sample.check_steering(joint)
            if rejection is not None:
                return rejection
        right, left = (float(sample.position(j)) for j in self.joints)  # type: ignore[arg-type]
        if ackermann_bicycle_angle(right, left, self.wheelbase, self.gauge) is None:
            return Rejection(RejectReason.NO_TURN_CENTRE,
                             f'steering angles {right:.2f} (right), {left:.2f} (left) rad '
                             'have no common turn centre')
        return None

    def value(self, sample: JointStateSample) -> float | None:
        """The control of a checked sample; None at a sprocket standstill (undefined)."""
        if self.kind == 'joint':
            return float(sample.position(self.joints[0]))  # type: ignore[arg-type]
        if self.kind == 'sprockets':
            wr, wl = (float(sample.velocity(j)) for j in self.joints)  # type: ignore[arg-type]
            if abs(wr + wl) < 2.0 * MIN_SPROCKET_SPEED:
                return None
            return belt_speed_ratio(wr, wl)
        right, left = (float(sample.position(j)) for j in self.joints)  # type: ignore[arg-type]
        return ackermann_bicycle_angle(right, left, self.wheelbase, self.gauge)

    def describe(self) -> str:
        """The joints as a user reads them: "'front_steering_joint'", "'fr', 'fl' (...)"."""
        names = ', '.join(repr(j) for j in self.joints)
        return {'joint': names, 'ackermann': f'{names} (Ackermann mean)',
                'sprockets': f'{names} (sprocket velocities)'}[self.kind]


def joint_control(kind: str, steering_joint: str, right: str, left: str,
                  wheelbase: float, gauge: float) -> JointControl:
    """The :class:`JointControl` of a tractor ``kind`` and its joint parameters.

    ``right`` and ``left`` (``control_joints.right/.left``) both set: wheeled, the two front
    steering joints (Ackermann mean); tracked, the two sprocket joints. Both empty: the
    position of ``steering_joint``.
    """
    if right and left:
        return JointControl('sprockets' if kind == 'tracked' else 'ackermann',
                            (right, left), wheelbase, gauge)
    return JointControl('joint', (steering_joint,))


@dataclass
class InputStream:
    """Book-keeping of one input stream: counts, the last accepted stamp, the last rejection."""

    name: str
    stamp_ns: int | None = None             # last accepted
    fresh_ns: int | None = None             # min(its stamp, when it was received): the age's
    accepted: int = 0
    discarded: int = 0
    rejection: Rejection | None = None      # set while the latest sample is rejected
    last_discard_ns: int | None = None
    last_discard: Rejection | None = None
    rate_marks: list[tuple[int, int]] = field(default_factory=list, repr=False)  # (ns, accepted)
    steady_ns: int | None = None            # the steady clock when the last was accepted
    jumped_back: int = 0                    # samples in a row stamped far behind stamp_ns

    def restart(self) -> None:
        """The time base changed: forget the stamps and times (the counts are kept)."""
        self.stamp_ns = self.fresh_ns = self.steady_ns = None
        self.rejection = None
        self.rate_marks.clear()
        self.jumped_back = 0

    def steady_age(self, steady_ns: int | None) -> float | None:
        """Age of the last accepted sample on the steady clock [s] (None: unknown)."""
        if steady_ns is None or self.steady_ns is None:
            return None
        return (steady_ns - self.steady_ns) / NS

    def expiry_ns(self, timeout: float) -> int | None:
        """When the last accepted sample goes stale [ns] (None: none accepted)."""
        return None if self.fresh_ns is None else self.fresh_ns + round(timeout * NS)

    def age(self, now_ns: int) -> float | None:
        """Age of the last accepted sample [s], None when none was accepted.

        Measured from min(stamp, received time): a stamp from the future (within
        ``input.max_future``) does not stretch the time-out; in a replay the received time
        is the log time, so the age stays deterministic.
        """
        return None if self.fresh_ns is None else (now_ns - self.fresh_ns) / NS

    def status(self, now_ns: int, timeout: float) -> InputStatus:
        """The stream's state at ``now_ns`` with the time-out ``timeout`` [s]."""
        if self.rejection is not None:
            return InputStatus.REJECTED
        age = self.age(now_ns)
        if age is None:
            return InputStatus.MISSING
        if age > timeout:
            return InputStatus.STALE
        return InputStatus.OK

    def describe(self, now_ns: int, timeout: float) -> str:
        """'ok', 'missing', 'stale (0.612 s old)' or 'rejected: <why>'."""
        status = self.status(now_ns, timeout)
        if status is InputStatus.REJECTED:
            return f'rejected: {self.rejection}'
        if status is InputStatus.STALE:
            return f'stale ({self.age(now_ns):.3f} s old)'
        return status.value

    def check_stamp(self, stamp_ns: int, reference_ns: int | None,
                    max_future: float) -> Rejection | None:
        """A stamp must advance and lie at most ``max_future`` [s] ahead of the clock."""
        if self.stamp_ns is not None:
            if stamp_ns == self.stamp_ns:
                return Rejection(RejectReason.DUPLICATED_STAMP, 'duplicated stamp')
            if stamp_ns < self.stamp_ns:
                return Rejection(RejectReason.STAMP_OUT_OF_ORDER, 'stamp out of order '
                                 f'({(self.stamp_ns - stamp_ns) / NS:.3f} s back)')
        if reference_ns is not None and stamp_ns - reference_ns > max_future * NS:
            return Rejection(RejectReason.STAMP_IN_FUTURE,
                             f'stamp {(stamp_ns - reference_ns) / NS:.3f} s in the future')
        return None

    def accept(self, stamp_ns: int, received_ns: int | None = None,
               steady_ns: int | None = None) -> bool:
        """Count an accepted sample (received at ``received_ns``, ``steady_ns``); True."""
        self.rejection = None
        self.steady_ns = steady_ns
        self.jumped_back = 0
        self.accepted += 1
        self.stamp_ns = stamp_ns
        self.fresh_ns = stamp_ns if received_ns is None else min(stamp_ns, received_ns)
        return True

    def discard(self, rejection: Rejection, at_ns: int) -> bool:
        """Count a rejected sample (``at_ns``: when it arrived); returns False.

        A copy with a duplicated or older stamp is counted but does not make the stream
        REJECTED: the newest sample is still the last accepted one (its age makes the stream
        stale when only such copies come). Any other rejection does, until a sample is
        accepted.
        """
        if rejection.reason not in STALE_COPY:
            self.rejection = rejection
        self.discarded += 1
        self.last_discard_ns = at_ns
        self.last_discard = rejection
        return False

    # -- rate monitoring (input.<name>.expected_rate) ------------------------------------
    def measure_rate(self, now_ns: int, period: float) -> float | None:
        """Accepted samples per second over the last ``period`` [s] before ``now_ns``.

        Each call marks (``now_ns``, :attr:`accepted`); the rate is the count accepted since
        the newest earlier mark at least 0.9 ``period`` old, over the time since it: with the
        diagnostics timer calling once a period, the count of one period over that period.
        None until such a mark exists (the first period) or when the clock went back.
        """
        marks = self.rate_marks
        if marks and now_ns < marks[-1][0]:
            marks.clear()               # the clock went back (a replay restarted)
        oldest = now_ns - 0.9 * period * NS
        base = None
        while marks and marks[0][0] <= oldest:
            base = marks.pop(0)
        if base is not None:
            marks.insert(0, base)       # still the newest mark old enough
        marks.append((now_ns, self.accepted))
        if base is None or now_ns == base[0]:
            return None
        return (self.accepted - base[1]) * NS / (now_ns - base[0])
