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
"""The residual observer: what the model does not explain, in the control and the drift angle.

A disturbance observer of the model's error (docs/model.md §8), low-passed with
``observer.time_constant`` tau and ``observer.drift_time_constant`` tau_psi::

    r     = LP_tau(LP_T(c_meas - c_ff) - c_k(omega/V))  [rad or 1]
    r_psi = LP_tau_psi(psi_meas - psi)                  [rad]

with c_meas the measured control (steering angle or belt speed ratio), c_k =
-first_order(omega/V) the control a no-slip vehicle needs for the measured curvature omega/V,
c_ff the model's feed-forward, psi the model's drift angle and psi_meas = -atan2(v_y, v_x) the
measured one at C. What the tractor needs beyond c_k is the slip's control; the model's part
c_ff comes from the force before the yaw shows it, and the observer integrates only the
remainder (soil the model does not know, cross-slope, tyre dynamics). LP_T, T = sigma/V with
sigma the tyres' relaxation length ``observer.relaxation_length``, lags the control as the
tyres' lateral forces lag it, so the yaw rate is compared with the control that caused it:
without it a steering transient (the yaw rate not yet following the wheels) reads as slip, r
feeds it back, and on a deeper, slipping plow the loop rings. Added to the correction, r
integrates the autopilot's own command: r <- r + alpha (c_meas - c_ff - r - c_k), and
c_meas - c_ff - r is the autopilot's part, so r settles where the autopilot needs no steady
command. r_psi corrects the heading offset -psi the same way (an autopilot steering a biased
course would hold the line at a steady offset of look-ahead x bias); psi + r_psi is a
complementary filter: the measured drift below 1/tau_psi, the model's (the force's) above it;
tau_psi = 0 turns it off, and an odometry whose v_y is exactly 0 (wheel odometry, blind to a
drift) leaves it where it is. r needs the measured control (without it r holds, r_psi goes
on); both hold below ``adaptation.min_speed``, start at 0 (the model alone), and again after a
gap of 10 tau.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from plow_slip_ros.pipeline.filters import lowpass_scalar
from plow_slip_ros.pipeline.inputs import OdomSample
from plow_slip_ros.pipeline.records import NS


@dataclass(frozen=True)
class ObserverState:
    """The residual observer after a cycle."""

    stamp_ns: int                # the wrench stamp of the cycle
    control: float               # r [rad or 1]
    drift: float                 # r_psi [rad]
    lagged: float | None         # LP_T(c_meas - c_ff); None before a measured control


class ResidualObserver:
    """The residual observer of the module docstring; (0, 0) while off or not started."""

    def __init__(self) -> None:
        """Start with no knowledge (the model alone)."""
        self.state: ObserverState | None = None

    @property
    def residual(self) -> tuple[float, float]:
        """(r, r_psi) after the last update; (0, 0) before the first."""
        st = self.state
        return (0.0, 0.0) if st is None else (st.control, st.drift)

    def update(self, stamp_ns: int, feedforward: float, drift_angle: float, odom: OdomSample,
               control: float | None, settings: Any, gear: Any) -> tuple[float, float]:
        """One observer step at the wrench stamp ``stamp_ns``; returns (r, r_psi).

        Args:
            stamp_ns: the stamp of the cycle's wrench.
            feedforward: the model's feed-forward c_ff [rad or 1].
            drift_angle: the model's drift angle psi [rad].
            odom: the odometry at C (v_x, v_y, omega).
            control: the measured control c_meas, None without one.
            settings: the node settings (``observer.*``, ``adaptation.min_speed``).
            gear: the running gear (its ``first_order`` gives c_k).
        """
        s = settings
        tau = s.observer_time_constant
        velocity = math.hypot(odom.vx, odom.vy)
        old = self.state
        if tau <= 0.0:
            return 0.0, 0.0
        if velocity < s.adaptation_min_speed:
            return (0.0, 0.0) if old is None else (old.control, old.drift)
        tau_psi = s.observer_drift_time_constant
        if old is None or not 0 <= stamp_ns - old.stamp_ns <= 10.0 * max(tau, tau_psi) * NS:
            # no knowledge yet, or after a gap: start from the model alone and integrate
            self.state = ObserverState(stamp_ns, 0.0, 0.0,
                                       None if control is None else control - feedforward)
            return 0.0, 0.0
        r, lagged = old.control, old.lagged  # without the measured control they hold
        if control is not None:
            lag = s.observer_relaxation_length / velocity
            lagged = lowpass_scalar(lagged, control - feedforward, old.stamp_ns, stamp_ns, lag,
                                    math.inf)
            r = lowpass_scalar(r, lagged + gear.first_order(odom.wz / velocity),
                               old.stamp_ns, stamp_ns, tau, math.inf)
        r_psi = old.drift
        # v_y exactly 0 is wheel odometry (it cannot see a drift), not a measurement
        if tau_psi > 0.0 and odom.vy != 0.0:
            r_psi = lowpass_scalar(r_psi, math.atan2(odom.vy, odom.vx) - drift_angle,
                                   old.stamp_ns, stamp_ns, tau_psi, math.inf)
        self.state = ObserverState(stamp_ns, r, r_psi, lagged)
        return r, r_psi
