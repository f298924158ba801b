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
"""Fail soft: on a fault the correction holds its last valid value, then fades to zero.

A fault cycle (an input missing, stale or rejected, a solver failure, a stopped clock) does not
step the correction to zero. With t_f the clock time of the first fault cycle after a valid
one, t_e the time the inputs of the correction expired (the earliest ``fresh + timeout`` over
the required inputs at t_f: a stale input's own time-out after its last sample, measured from
min(stamp, received), so a stamp from the future does not stretch it), h =
``failsoft.hold_time`` and t_h = min(t_f, t_e) + h the end of the hold:

- holding (t <= t_h): every correction and the heading offset keep their last valid values;
- fading (t > t_h): each value c_0 moves toward zero, c(t) = sign(c_0) max(|c_0| - r (t -
  t_h), 0), at r = ``limits.curvature_rate`` for the curvature correction and
  ``limits.steering_angle_rate`` for the steering angle correction; where that rate is 0
  (unlimited), and for the lateral velocity, belt ratio corrections and the heading offset,
  r = |c_0| / ``failsoft.fade_time``; the yaw rate correction stays V_0 kappa_c(t), scaled
  with the curvature correction (omega_0 kappa_c(t) / kappa_c0);
- zero: once every value reached zero.

The live node also passes the steady clock: t_h is then kept on both clocks and t - t_h is
the larger of the two (a ROS clock that stopped or runs slow does not stretch the hold or the
fade). So a correction never outlives t_in + T_in + h + its fade after the last valid sample
t_in of the input that went stale (T_in its time-out), on either clock, and a consumer gating
on ``valid`` still sees the fault (``valid`` stays False throughout).
"""
from __future__ import annotations

import enum
from dataclasses import dataclass

from plow_slip_ros.pipeline.records import NS, CycleOutput
from plow_slip_ros.pipeline.settings import Settings

__all__ = ['FAILING_SOFT', 'FailSoftPhase', 'HeldCorrection', 'FailSoft']


class FailSoftPhase(enum.StrEnum):
    """What a fault cycle's correction does (``CycleOutput.failsoft``)."""

    HOLDING = 'holding'
    FADING = 'fading'
    ZERO = 'zero'


#: The phases in which a fault cycle still carries a (held or faded) correction.
FAILING_SOFT = (FailSoftPhase.HOLDING, FailSoftPhase.FADING)


@dataclass(frozen=True)
class HeldCorrection:
    """The correction values of a cycle (held from the last valid one, or faded)."""

    curvature: float                 # [1/m]
    steering_angle: float            # [rad]
    track_speed_ratio: float         # [1]
    yaw_rate: float                  # [rad/s]
    lateral_velocity: float          # [m/s]
    heading_offset: float            # [rad]

    @staticmethod
    def of(out: CycleOutput) -> HeldCorrection:
        """The correction values of ``out``."""
        return HeldCorrection(out.curvature_correction, out.steering_angle_correction,
                              out.track_speed_ratio_correction, out.yaw_rate_correction,
                              out.lateral_velocity_correction, out.heading_offset)

    def is_zero(self) -> bool:
        """Every value is zero."""
        return not any((self.curvature, self.steering_angle, self.track_speed_ratio,
                        self.yaw_rate, self.lateral_velocity, self.heading_offset))


ZERO = HeldCorrection(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def toward_zero(value: float, rate: float, elapsed: float) -> float:
    """sign(value) max(|value| - rate elapsed, 0): ``value`` faded at ``rate`` for ``elapsed``."""
    magnitude = max(abs(value) - rate * elapsed, 0.0)
    if magnitude == 0.0:
        return 0.0
    return magnitude if value > 0.0 else -magnitude


class FailSoft:
    """The hold and fade of the correction over a run of fault cycles."""

    def __init__(self) -> None:
        """Nothing valid yet: a fault gives zero."""
        self.held: HeldCorrection | None = None
        self.valid_ns: int | None = None      # clock time of the last valid cycle
        self.hold_from: tuple[int, int | None] | None = None   # min(t_f, t_e): ROS, steady

    def valid(self, now_ns: int, out: CycleOutput) -> None:
        """A valid cycle at ``now_ns``: its values are what a fault holds."""
        self.held = HeldCorrection.of(out)
        self.valid_ns = now_ns
        self.hold_from = None

    def fault(self, now_ns: int, settings: Settings, expiry_ns: int | None = None,
              steady_ns: int | None = None,
              steady_expiry_ns: int | None = None) -> tuple[FailSoftPhase, HeldCorrection]:
        """The phase and the values of a fault cycle at ``now_ns`` (steady: ``steady_ns``).

        ``expiry_ns`` is t_e (ROS time), ``steady_expiry_ns`` the same on the steady clock;
        None: not expired (t_f alone starts the hold).
        """
        if self.held is None or self.valid_ns is None:
            return FailSoftPhase.ZERO, ZERO
        if self.hold_from is None:
            ros = now_ns if expiry_ns is None else min(now_ns, expiry_ns)
            steady = steady_ns if steady_expiry_ns is None or steady_ns is None else \
                min(steady_ns, steady_expiry_ns)
            self.hold_from = (ros, steady)
        s = settings
        hold = round(s.failsoft_hold_time * NS)
        past = now_ns - (self.hold_from[0] + hold)
        if steady_ns is not None and self.hold_from[1] is not None:
            past = max(past, steady_ns - (self.hold_from[1] + hold))
        if past <= 0:
            return FailSoftPhase.HOLDING, self.held
        elapsed = past / NS
        h = self.held

        def fade(value: float, rate: float = 0.0) -> float:
            if rate <= 0.0:
                rate = abs(value) / s.failsoft_fade_time
            return toward_zero(value, rate, elapsed)

        curvature = fade(h.curvature, s.limits_curvature_rate)
        # the yaw rate stays V kappa_c: it fades with the curvature correction
        yaw_rate = h.yaw_rate * (curvature / h.curvature) if h.curvature != 0.0 else \
            fade(h.yaw_rate)
        faded = HeldCorrection(
            curvature, fade(h.steering_angle, s.limits_steering_angle_rate),
            fade(h.track_speed_ratio), yaw_rate, fade(h.lateral_velocity),
            fade(h.heading_offset))
        if faded.is_zero():
            return FailSoftPhase.ZERO, ZERO
        return FailSoftPhase.FADING, faded
