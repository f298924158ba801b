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

**Actuator-aware subtraction** (``observer.actuator_model``, docs/model.md §8a): c_meas is
the steering the actuator has applied, c_ff the feed-forward the node has just computed; a
step of c_ff reaches c_meas only after the valve's dead time and lag, so the raw difference
c_meas - c_ff reads the step as slip and r cancels it before it acts. With the model on the
observer subtracts what the actuator has done with the feed-forward instead::

    r = LP_tau(LP_T(c_meas - A(c_ff)) - c_k(omega/V))
    A = LP_m o R_a o LP_a o D_Td o S

S the node's own steering filter (clamp ``limits.steering_angle``, rate
``limits.steering_angle_rate``; the belt speed ratio has none), D_Td the dead time
``actuator.dead_time`` (the input held over each interval, as a command is, and delayed by
T_d), LP_a the first-order lag ``actuator.time_constant`` and R_a the rate limit
``actuator.rate_limit`` of the valve (:class:`ActuatorModel`), LP_m the node's own low-pass
on the measured steering (``filter.steering_time_constant``), which c_meas went through too.
With A equal to the tractor's actuator a feed-forward step leaves r unchanged.
"""
from __future__ import annotations

import math
from collections import deque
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


@dataclass(frozen=True)
class ActuatorSettings:
    """The chain A of the module docstring: the node's filter, the valve, the measurement."""

    clamp: float          # |S| limit [rad or 1] (inf: none)
    filter_rate: float    # S's rate limit [unit/s] (0: none)
    dead_time: float      # T_d [s]
    time_constant: float  # tau_a [s] (0: none)
    rate_limit: float     # the valve's rate [unit/s] (0: none)
    measurement_time_constant: float   # LP_m [s] (0: none)

    @classmethod
    def of(cls, settings: Any, steering: bool) -> ActuatorSettings:
        """From the node settings; ``steering``: the control is a steering angle (S applies)."""
        s = settings
        return cls(s.limits_steering_angle if steering else math.inf,
                   s.limits_steering_angle_rate if steering else 0.0,
                   s.actuator_dead_time, s.actuator_time_constant, s.actuator_rate_limit,
                   s.filter_steering_time_constant if steering else 0.0)


def _rate_limited(old: float, new: float, rate: float, dt: float) -> float:
    """``new`` moved no further than rate x dt from ``old`` (rate 0: not limited)."""
    if rate <= 0.0:
        return new
    return min(max(new, old - rate * dt), old + rate * dt)


class ActuatorModel:
    """What the actuator does with the feed-forward: A = LP_m o R_a o LP_a o D_Td o S.

    Per call at stamp t_k with the feed-forward c_k (dt = t_k - t_(k-1)):

        s_k = clip(clip(c_k, +-clamp), s_(k-1) +- filter_rate dt)                 (S)
        u   = s_j with t_j the latest stamp <= t_(k-1) - T_d (else the start value) (D_Td)
        x_k = x_(k-1) + clip((1 - exp(-dt/tau_a)) (u - x_(k-1)), +-rate_limit dt) (LP_a, R_a)
        y_k = y_(k-1) + (1 - exp(-dt/tau_m)) (x_k - y_(k-1))                      (LP_m)

    The input is held over each interval (a command is applied until the next), so x_k only
    sees commands issued before t_k, as the measured steering at t_k does. ``tau_a = 0``
    follows u at once (rate limited), ``T_d = 0`` takes u = s_(k-1). Starts at rest at 0
    (nothing applied yet) and returns y_k.
    """

    def __init__(self) -> None:
        """At rest at 0."""
        self.reset()

    def reset(self) -> None:
        """At rest at 0, nothing issued yet."""
        self.last_ns: int | None = None
        self.filtered = 0.0     # s: the node's filtered feed-forward
        self.position = 0.0     # x: the valve's
        self.measured = 0.0     # y: as the node measures it
        self.history: deque[tuple[int, float]] = deque()   # (stamp, s) of the dead time
        self.held = 0.0         # s of the latest stamp older than the dead time

    def step(self, stamp_ns: int, feedforward: float, a: ActuatorSettings) -> float:
        """One cycle at ``stamp_ns`` with the feed-forward ``feedforward``; returns A(c_ff)."""
        last = self.last_ns
        if last is None or stamp_ns < last:
            self.reset()
            last = stamp_ns
        dt = (stamp_ns - last) / NS
        # the valve over [t_(k-1), t_k): the input issued at or before t_(k-1) - T_d
        cutoff = last - int(round(a.dead_time * NS))
        history = self.history
        while history and history[0][0] <= cutoff:
            self.held = history.popleft()[1]
        if dt > 0.0:
            u = self.held
            gain = 1.0 - math.exp(-dt / a.time_constant) if a.time_constant > 0.0 else 1.0
            self.position = _rate_limited(self.position,
                                          self.position + gain * (u - self.position),
                                          a.rate_limit, dt)
            if a.measurement_time_constant > 0.0:
                self.measured += (1.0 - math.exp(-dt / a.measurement_time_constant)) * (
                    self.position - self.measured)
            else:
                self.measured = self.position
        s = min(max(feedforward, -a.clamp), a.clamp)
        self.filtered = _rate_limited(self.filtered, s, a.filter_rate, dt)
        history.append((stamp_ns, self.filtered))
        self.last_ns = stamp_ns
        return self.measured


class ResidualObserver:
    """The residual observer of the module docstring; (0, 0) while off or not started."""

    def __init__(self) -> None:
        """Start with no knowledge (the model alone)."""
        self.state: ObserverState | None = None
        self.actuator = ActuatorModel()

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
            settings: the node settings (``observer.*``, ``adaptation.min_speed``,
                ``actuator.*``).
            gear: the running gear (its ``first_order`` gives c_k).
        """
        s = settings
        tau = s.observer_time_constant
        velocity = math.hypot(odom.vx, odom.vy)
        old = self.state
        if tau <= 0.0:
            return 0.0, 0.0
        if s.observer_actuator_model:
            # what the actuator has applied of the feed-forward (and the node has measured)
            feedforward = self.actuator.step(stamp_ns, feedforward, ActuatorSettings.of(
                s, gear.control_name == 'steering_angle'))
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
