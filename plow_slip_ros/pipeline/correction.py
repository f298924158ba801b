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
"""The steering correction of one cycle: feed-forward choice, clamp and rate limit.

- the curvature correction is the slip's own curvature with its sign turned, -(kappa -
  kappa_kinematic(u)) for the applied control u (docs/model.md §8), so a tracker's own turning is
  not cancelled;
- the control correction is the exact feed-forward u* - u_param (the control with k = 0,
  solved warm from the last cycle's, cold if that fails) or, when it is not asked for or
  fails, the first-order inverse of the slip curvature;
- both are clamped to ``limits.curvature`` / ``limits.steering_angle`` and rate limited by
  ``limits.curvature_rate`` / ``limits.steering_angle_rate`` against the wrench stamps; a
  fault restarts the ramp from zero.
"""
from __future__ import annotations

from dataclasses import dataclass

from plow_slip_ros.model import HitchLoad, SlipModel, SlipState
from plow_slip_ros.model.steering import Feedforward, exact_feedforward
from plow_slip_ros.pipeline.records import NS
from plow_slip_ros.pipeline.settings import Settings


def clip(value: float, limit: float) -> float:
    """``value`` clipped to [-limit, limit]."""
    return min(max(value, -limit), limit)


class ExactFeedforward:
    """The exact feed-forward (k = 0, docs/model.md §8), warm started from the last success."""

    def __init__(self) -> None:
        """No warm start yet."""
        self.state: SlipState | None = None

    def solve(self, model: SlipModel, load: HitchLoad,
              bias: tuple[float, float, float]) -> Feedforward:
        """The control for k = 0 under ``load`` and ``bias``; cold started if warm fails."""
        exact = exact_feedforward(model, load, self.state, bias=bias)
        if not exact.success and self.state is not None:
            exact = exact_feedforward(model, load, bias=bias)  # cold start
        if exact.success:
            self.state = exact.state
        return exact


@dataclass(frozen=True)
class LimitedCorrection:
    """A correction after its clamp and rate limit."""

    curvature: float          # [1/m]
    steering_angle: float     # [rad]
    clamped: bool
    rate_limited: bool


class CorrectionLimiter:
    """Clamp and rate limit of the curvature and steering angle corrections."""

    def __init__(self) -> None:
        """No correction yet: the first one is limited against zero at its own stamp."""
        self.last: tuple[int, float, float] | None = None   # stamp, curvature, steering

    def restart(self, now_ns: int) -> None:
        """A fault: the correction is zero at ``now_ns`` and ramps up from there."""
        self.last = (now_ns, 0.0, 0.0)

    def apply(self, stamp_ns: int, curvature: float, steering_angle: float,
              settings: Settings) -> LimitedCorrection:
        """Clamp, then limit each rate: |du/dt| <= rate over the stamps' interval."""
        s = settings
        curvature_c = clip(curvature, s.limits_curvature)
        steer_c = clip(steering_angle, s.limits_steering_angle)
        clamped = curvature_c != curvature or steer_c != steering_angle
        rate_limited = False
        previous = self.last if self.last is not None else (stamp_ns, 0.0, 0.0)
        dt = max(stamp_ns - previous[0], 0) / NS
        limited = []
        for value, old, rate in ((curvature_c, previous[1], s.limits_curvature_rate),
                                 (steer_c, previous[2], s.limits_steering_angle_rate)):
            if rate > 0.0:
                new = min(max(value, old - rate * dt), old + rate * dt)
                rate_limited = rate_limited or new != value
                value = new
            limited.append(value)
        curvature_c, steer_c = limited
        self.last = (stamp_ns, curvature_c, steer_c)
        return LimitedCorrection(curvature_c, steer_c, clamped, rate_limited)
