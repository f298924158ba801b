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

A fault cycle (an input missing, stale or rejected, or a solver failure) does not step the
correction to zero. With t_v the clock time of the last valid cycle, t_f that of the first
fault cycle after it, T the longest time-out of the required inputs, h =
``failsoft.hold_time`` and t_h = min(t_f, t_v + T) + h the end of the hold (a stale input
faults at its own time-out after its last sample, so t_f already bounds its hold):

- holding (t <= t_h): every correction and the heading offset keep their last valid values;
- fading (t > t_h): each value c_0 moves toward zero, c(t) = sign(c_0) max(|c_0| - r (t -
  t_h), 0), at r = ``limits.curvature_rate`` for the curvature correction and
  ``limits.steering_angle_rate`` for the steering angle correction; where that rate is 0
  (unlimited), and for the lateral velocity, belt ratio corrections and the heading offset,
  r = |c_0| / ``failsoft.fade_time``; the yaw rate correction stays V_0 kappa_c(t), scaled
  with the curvature correction (omega_0 kappa_c(t) / kappa_c0);
- zero: once every value reached zero.

So a correction never outlives t_v + T + h + its fade, measured from the last valid cycle,
and a consumer gating on ``valid`` still sees the fault (``valid`` stays False throughout).
"""
from __future__ import annotations

import enum
from dataclasses import dataclass

from plow_slip_ros.pipeline.records import NS, CycleOutput
from plow_slip_ros.pipeline.settings import Settings

__all__ = ['FailSoftPhase', 'HeldCorrection', 'FailSoft']


class FailSoftPhase(enum.StrEnum):
    """What a fault cycle's correction does (``CycleOutput.failsoft``)."""

    HOLDING = 'holding'
    FADING = 'fading'
    ZERO = 'zero'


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
        self.valid_ns: int | None = None      # t_v: clock time of the last valid cycle
        self.fault_ns: int | None = None      # t_f: first fault cycle after it

    def valid(self, now_ns: int, out: CycleOutput) -> None:
        """A valid cycle at ``now_ns``: its values are what a fault holds."""
        self.held = HeldCorrection.of(out)
        self.valid_ns = now_ns
        self.fault_ns = None

    def fault(self, now_ns: int, settings: Settings,
              timeout: float) -> tuple[FailSoftPhase, HeldCorrection]:
        """The phase and the values of a fault cycle at ``now_ns``.

        ``timeout`` is T [s], the longest time-out of the required inputs.
        """
        if self.held is None or self.valid_ns is None:
            return FailSoftPhase.ZERO, ZERO
        if self.fault_ns is None:
            self.fault_ns = now_ns
        s = settings
        hold_end = min(self.fault_ns, self.valid_ns + round(timeout * NS)) + \
            round(s.failsoft_hold_time * NS)
        if now_ns <= hold_end:
            return FailSoftPhase.HOLDING, self.held
        elapsed = (now_ns - hold_end) / NS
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
