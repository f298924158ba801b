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
"""Closed-loop controllers for the evaluation: pure pursuit, its peers and the feed-forward.

Each controller is a simulator driver (``command(t, measurement) -> float``, called at 50 Hz
with the noisy :class:`~plow_slip_ros.sim.sensors.Measurement`) built around a fresh
:class:`~plow_slip_ros.sim.driver.PurePursuit` ``tracker``:

- ``tracker``: the :class:`~plow_slip_ros.sim.driver.PurePursuit` alone;
- :class:`AgOpenGPSIntegral`: pure pursuit with the integral of AgOpenGPS's guidance
  (``CABLine.GetCurrentABLine``, pure pursuit branch) added to the heading it steers from;
- :class:`YawRateObserver`: pure pursuit on the course over ground plus a model-free
  disturbance observer of the steering (the measured steering minus the kinematic steering
  of the measured yaw rate, low-passed); no hitch sensor;
- :class:`SideslipObserver`: the adaptive path-following law of Lenain, Thuilot, Cariou and
  Martinet with their sideslip-angle observer (extended kinematic model, chained form);
  no hitch sensor;
- :class:`FeedForward`: pure pursuit plus the steering correction of this project's
  :class:`~plow_slip_ros.pipeline.processor.SlipProcessor`, driven with the same noisy measurements
  the node would receive;
- :class:`OracleFeedForward`: the yaw-rate observer plus the plant's TRUE steady steering need
  at the true draft (the simulator's own force balance,
  :meth:`~plow_slip_ros.sim.steady.PlantView.steady_need`): an upper bound of what any force
  feed-forward can add to the best observer, never a production controller.

AgOpenGPS's integral, per guidance cycle (one per GNSS fix), with x_e the cross-track error
of the steered point, positive to the RIGHT of the line, and gain g = purePursuitIntegralGain::

    e      <- 0.2 x_e + 0.8 e                       (pivotDistanceError)
    every 6th cycle (counter2++ > 4):  d <- 2 (e - e_last),  e_last <- e
    if autosteer and speed > 2.5 km/h and |d| < 0.1 m:
        if (I < 0 and x_e < 0) or (I > 0 and x_e > 0):   I <- I - 0.04 g e
        elif |x_e| > 0.02 m:                            I <- clip(I - 0.02 g e, -0.2, 0.2)
    else:                                              I <- 0.95 I

AgOpenGPS steers from ``localHeading = 2 pi - fixHeading + I`` with the compass heading
``fixHeading`` (clockwise from north): the pure pursuit sees the tractor rotated
counter-clockwise by I. In REP 103 (yaw theta counter-clockwise from x, lateral offset y_c
positive LEFT of A->B) this is::

    x_e = -y_c,        heading used by pure pursuit = theta + I      [rad]

so a tractor right of the line (x_e > 0) winds I negative, pure pursuit believes it points
to the right of where it does and steers left, back to the line. The source's counter is
``counter2++ > 4``, which fires on every 6th call (the issue's "every 5th" is one off); it
is kept as in the source. Note that the "wrong way" branch is not clamped (as in the source).
AgOpenGPS's steered point is the rear-axle pivot, which it also pursues; here both the
pursuit and the integral use C, the point the simulated pure pursuit steers.
"""
from __future__ import annotations

import math
from typing import Any, Literal, Mapping, Sequence

from plow_slip_ros.pipeline.inputs import (
    ImuSample, JointStateSample, OdomSample, WrenchSample, yaw_quaternion)
from plow_slip_ros.pipeline.ports import Sample
from plow_slip_ros.pipeline.processor import SlipProcessor
from plow_slip_ros.pipeline.records import CycleOutput
from plow_slip_ros.pipeline.scheduler import TimerEvent
from plow_slip_ros.pipeline.sinks import Driver, MemorySink
from plow_slip_ros.sim.bag import EPOCH_NS
from plow_slip_ros.pipeline.failsoft import FailSoftPhase
from plow_slip_ros.sim.driver import PurePursuit
from plow_slip_ros.sim.plant import Actuator
from plow_slip_ros.sim.sensors import FaultWindow, Measurement
from plow_slip_ros.sim.steady import PlantView, SteadyStateError

__all__ = ['AgOpenGPSIntegral', 'FeedForward', 'OracleFeedForward', 'SideslipObserver',
           'SolverFailureBurst', 'YawRateObserver', 'ADAPTATION_SETTING', 'EPOCH_NS',
           'IDENTIFIED_SLOPE_FIELDS', 'identified_slope', 'quaternion_from_roll_yaw',
           'wrap_angle']

#: The node parameter that switches the online adaptation (docs/model.md §10).
ADAPTATION_SETTING = 'adaptation.enabled'
KMH = 1.0 / 3.6  # [m/s per km/h]
MIN_SPEED = 0.5  # [m/s] below which the observers hold their estimates
#: Solver failures per second of a ``solver_failure`` fault window: a window of d seconds is a
#: burst of round(d · 50 Hz) failed solves (FaultWindow('solver_failure', 60, 0.4): 20).
FAILURES_PER_SECOND = 50.0    # [1/s]
#: Time constant τn of the oracle's low-pass on the true steady need [s]. The need follows the
#: draft's fast noise (CV 8 % to 5 Hz) that the tractor's yaw does not: chosen on tuning seed
#: 101 among 0.05, 0.25 and 1 s (RMS at C on the quick draft step 1.36 / - / 1.30 cm, on the
#: quick rigid plow - / 2.31 / 2.13 cm; the yaw observer 1.33 and 1.77 cm).
ORACLE_NEED_TIME_CONSTANT = 1.0
#: Where the node's identified draft slope d(need)/d(draft) [rad/N or 1/N] is looked up on a
#: cycle output: (object, slope, its sd, its update count) in this order, the object
#: ``'soil'`` (the ``~/soil_estimate`` record) or ``'out'`` (the cycle output itself); the
#: first finite slope whose update count (when the object has one) is > 0 is the node's.
#: None found: "not identified" (identification off or not updated yet: the record's 0).
IDENTIFIED_SLOPE_FIELDS: tuple[tuple[str, str, str, str], ...] = (
    ('soil', 'draft_slope', 'draft_slope_std', 'draft_updates'),
    ('out', 'draft_slope', 'draft_slope_std', 'draft_updates'))


def wrap_angle(angle: float) -> float:
    """``angle`` wrapped to (-pi, pi] [rad]."""
    return math.atan2(math.sin(angle), math.cos(angle))


def quaternion_from_roll_yaw(roll: float, yaw: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of R_z(yaw)·R_x(roll) (pitch 0), the simulated IMU's orientation."""
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    return sr * cy, sr * sy, cr * sy, cr * cy


class AgOpenGPSIntegral:
    """Pure pursuit with AgOpenGPS's cross-track integral as a heading offset (see module).

    Args:
        tracker: The pure pursuit to wrap (fresh per run: it has rate-limiter state).
        gain: purePursuitIntegralGain g (1: a per-cycle gain of 0.02).
        guidance_rate: Guidance cycles per second [Hz], i.e. the GNSS fix rate; the pure
            pursuit itself runs at every call.
        min_speed: Speed above which the integral winds [m/s] (AgOpenGPS: 2.5 km/h).
        autosteer: AgOpenGPS's ``isBtnAutoSteerOn``.
    """

    WRONG_WAY_GAIN = 0.04      # [rad/m per cycle] "over the line heading wrong way"
    GAIN = 0.02                # [rad/m per cycle]
    CLAMP = 0.2                # [rad] |I| limit (AgOpenGPS labels it in metres)
    DEADBAND = 0.02            # [m] |x_e| below which the integral holds
    MAX_DERIVATIVE = 0.1       # [m] |d| above which the integral decays
    DECAY = 0.95               # [-] per cycle while gated off
    DERIVATIVE_EVERY = 4       # counter2++ > 4

    def __init__(self, tracker: PurePursuit, *, gain: float = 1.0, guidance_rate: float = 10.0,
                 min_speed: float = 2.5 * KMH, autosteer: bool = True) -> None:
        """Start with every state at zero, as AgOpenGPS does."""
        if not (math.isfinite(gain) and gain >= 0.0 and guidance_rate > 0.0):
            raise ValueError('the integral needs gain >= 0 and guidance_rate > 0 Hz')
        self.tracker = tracker
        self.gain = gain
        self.guidance_period = 1.0 / guidance_rate
        self.min_speed = min_speed
        self.autosteer = autosteer
        self.distance_error = 0.0        # pivotDistanceError e [m]
        self.distance_error_last = 0.0   # pivotDistanceErrorLast [m]
        self.derivative = 0.0            # pivotDerivative d [m]
        self.counter = 0                 # counter2
        self.integral = 0.0              # inty I [rad]
        self._next_cycle: float | None = None

    def guidance_cycle(self, cross_track_right: float, speed: float) -> float:
        """One AgOpenGPS guidance cycle; returns the integral I [rad].

        Args:
            cross_track_right: x_e, the cross-track error, positive right of A->B [m].
            speed: Ground speed [m/s].
        """
        xte = cross_track_right
        if self.gain == 0.0:
            self.integral = 0.0
            return self.integral
        self.distance_error = xte * 0.2 + self.distance_error * 0.8
        counter, self.counter = self.counter, self.counter + 1
        if counter > self.DERIVATIVE_EVERY:
            self.derivative = 2.0 * (self.distance_error - self.distance_error_last)
            self.distance_error_last = self.distance_error
            self.counter = 0
        if self.autosteer and speed > self.min_speed and \
                abs(self.derivative) < self.MAX_DERIVATIVE:
            if (self.integral < 0.0 and xte < 0.0) or (self.integral > 0.0 and xte > 0.0):
                self.integral += self.distance_error * self.gain * -self.WRONG_WAY_GAIN
            elif abs(xte) > self.DEADBAND:
                self.integral += self.distance_error * self.gain * -self.GAIN
                self.integral = min(max(self.integral, -self.CLAMP), self.CLAMP)
        else:
            self.integral *= self.DECAY
        return self.integral

    def command(self, t: float, measurement: Measurement) -> float:
        """Pure pursuit from the heading θ + I; I is updated at the guidance rate."""
        m = measurement
        if self._next_cycle is None or t >= self._next_cycle - 1e-9:
            _, cross_left = self.tracker.ab_line.along_and_cross(m.x, m.y)
            self.guidance_cycle(-cross_left, m.speed)
            self._next_cycle = (t if self._next_cycle is None else self._next_cycle) \
                + self.guidance_period
        tr = self.tracker        # tr.command of m with the heading θ + I
        return tr.limit(t, tr.command_for_curvature(
            tr.curvature_at(m.x, m.y, m.heading + self.integral)))


class YawRateObserver:
    """Pure pursuit on the course over ground plus a model-free steering disturbance observer.

    It uses only what a production tractor has: the RTK pose and velocity (u, v: the course
    over ground), the yaw rate and the measured steering angle (belt speed ratio on a
    crawler); no hitch force. With V the measured ground speed and ω the yaw rate, the
    steering a kinematic (no-slip) vehicle would need for ω is::

        wheeled:  δ_k = atan(l·ω / V)          crawler:  ε_k = ω·B / (2 V)

    and the disturbance is the first-order low-pass (time constant τ) of what the tractor
    needs beyond it, ``d = LP_τ(LP_T(δ_meas) − δ_k)`` (``ε_meas − ε_k``): on a slipping
    tractor (furrow, offset draft) d is the extra steering slip costs. LP_T, T = σ/V with σ
    the tyres' relaxation length, lags the measured steering as the tyres' lateral forces
    lag it (the same lag as the feed-forward's residual observer, ``observer.
    relaxation_length``), so a steering transient is not taken for slip. The command is::

        pure pursuit from the heading θ + atan2(v, u)  (the course, not the body axis)  + d

    the course removes the crab angle's offset l_d·ψ, d the steady-state error of pure
    pursuit under a constant yaw disturbance (a disturbance observer: with δ = δ_pp + d the
    plant behaves kinematically for δ_pp at frequencies below 1/τ). Below ``min_speed`` d
    holds (δ_k is undefined at V = 0).

    Args:
        tracker: The pure pursuit to wrap (fresh per run).
        time_constant: τ [s] (0: no filtering).
        use_course: Steer from the course over ground (else from the heading θ).
        min_speed: [m/s].
        relaxation_length: σ [m] (0: no lag).
    """

    def __init__(self, tracker: PurePursuit, *, time_constant: float = 2.0,
                 use_course: bool = True, min_speed: float = MIN_SPEED,
                 relaxation_length: float = 0.0) -> None:
        """Start with d = 0."""
        if not (math.isfinite(time_constant) and time_constant >= 0.0):
            raise ValueError('the observer needs a time constant >= 0 s')
        if not (math.isfinite(relaxation_length) and relaxation_length >= 0.0):
            raise ValueError('the observer needs a relaxation length >= 0 m')
        self.relaxation_length = relaxation_length
        self._lagged: float | None = None   # LP_T(δ_meas)
        self.tracker = tracker
        self.time_constant = time_constant
        self.use_course = use_course
        self.min_speed = min_speed
        self.disturbance = 0.0   # d [rad or -]
        self._last_t: float | None = None

    def kinematic_command(self, yaw_rate: float, speed: float) -> float:
        """δ_k = atan(l·ω/V) (wheeled) or ε_k = ω·B/(2V) (crawler) [rad or -]."""
        tr = self.tracker
        if tr.kind == 'tracked':
            assert tr.gauge is not None
            return yaw_rate * tr.gauge / (2.0 * speed)
        return math.atan(tr.wheelbase * yaw_rate / speed)

    def update(self, t: float, m: Measurement, known: float = 0.0) -> float:
        """One observer step at time t [s]; returns d.

        ``known`` is a part of the measured control the observer is not to take for a
        disturbance (the oracle's feed-forward as the actuator applied it): it is subtracted
        from the measured control before LP_T.
        """
        measured = m.track_speed_ratio if self.tracker.kind == 'tracked' else m.steering_angle
        measured -= known
        dt = 0.0 if self._last_t is None else max(t - self._last_t, 0.0)
        self._last_t = t
        speed = m.speed
        if speed < self.min_speed:
            return self.disturbance
        if self._lagged is None or self.relaxation_length <= 0.0:
            self._lagged = measured
        else:
            self._lagged += (1.0 - math.exp(-dt * speed / self.relaxation_length)) * \
                (measured - self._lagged)
        raw = self._lagged - self.kinematic_command(m.yaw_rate, speed)
        if self.time_constant <= 0.0:
            self.disturbance = raw
        elif dt > 0.0:
            self.disturbance += (1.0 - math.exp(-dt / self.time_constant)) * \
                (raw - self.disturbance)
        return self.disturbance

    def command(self, t: float, measurement: Measurement) -> float:
        """Limited pure pursuit (from the course) plus d."""
        tr = self.tracker
        m = measurement
        d = self.update(t, m)
        heading = m.heading
        if self.use_course and m.speed >= self.min_speed:
            heading = heading + math.atan2(m.v, m.u)
        return tr.limit(t, tr.command_for_curvature(tr.curvature_at(m.x, m.y, heading)) + d)


class OracleFeedForward(YawRateObserver):
    """The yaw-rate observer plus the plant's true steady need as feed-forward (an oracle).

    The upper bound of what any force feed-forward can add to the best observer: the
    simulator tells it, at every sample, the control c* that holds the plant straight at its
    present true draft (:meth:`~plow_slip_ros.sim.steady.PlantView.steady_need`, from the
    plant's own force balance: right level, right draft slope, no model error), which no
    feed-forward from measured forces can beat in steady state. It is never a production
    controller. With c_ff = LP_τn(c*) (τn = :data:`ORACLE_NEED_TIME_CONSTANT`, the node's wrench
    filter) and A(c_ff) what the actuator does with it (its dead time T_d, then its first-order
    lag T_a: the plant's own values, known to the oracle), the observer sees only what the
    tractor needs beyond the feed-forward, and the command is::

        d = LP_τ(LP_T(c_meas − A(c_ff)) − c_k(ω/V))
        c = limit(pure pursuit (from the course) + c_ff + d)

    so in steady state d → 0 when c* is right and the feed-forward's lead over the yaw is kept
    (subtracting c_ff raw would take the step of c_ff for slip before the actuator applied it).
    τ and σ are the yaw observer's (its tuning: the oracle is not tuned). Where the plant has
    no steady straight motion (beyond the traction limit) c* holds its last value
    (:attr:`failures` counts those samples).

    Args:
        tracker: The pure pursuit to wrap (fresh per run).
        actuator: The plant's steering actuator (dead time, lag).
        need_time_constant: τn [s] (0: the raw need).
        **observer: The :class:`YawRateObserver` arguments.
    """

    def __init__(self, tracker: PurePursuit, actuator: Actuator, *,
                 need_time_constant: float = ORACLE_NEED_TIME_CONSTANT, **observer: Any) -> None:
        """Start with no need seen, c_ff = 0."""
        super().__init__(tracker, **observer)
        if not (math.isfinite(need_time_constant) and need_time_constant >= 0.0):
            raise ValueError('the oracle needs a time constant >= 0 s')
        self.dead_time = float(actuator.dead_time)
        self.lag = float(actuator.time_constant)
        self.need_time_constant = need_time_constant
        self.view: PlantView | None = None
        self.feedforward = 0.0     # c_ff
        self.applied = 0.0         # A(c_ff)
        self.failures = 0
        self.needs = 0
        self._need: float | None = None
        self._queue: list[tuple[float, float]] = []   # (t, c_ff) for the dead time
        self._last: float | None = None

    def observe_plant(self, view: PlantView) -> None:
        """Take the true plant of this sample."""
        self.view = view

    def steady_need(self) -> float | None:
        """c* of the present sample (the last one when there is no steady motion now)."""
        if self.view is None:
            return self._need
        try:
            self._need = float(self.view.steady_need())
            self.needs += 1
        except SteadyStateError:
            self.failures += 1
        return self._need

    def actuate(self, t: float, value: float) -> float:
        """A(c_ff) at t: the dead time T_d (sample and hold), then the lag T_a."""
        self._queue.append((t, value))
        while len(self._queue) > 1 and self._queue[1][0] <= t - self.dead_time + 1e-9:
            self._queue.pop(0)
        delayed = self._queue[0][1] if self._queue[0][0] <= t - self.dead_time + 1e-9 else 0.0
        dt = 0.0 if self._last is None else max(t - self._last, 0.0)
        self._last = t
        if self.lag <= 0.0:
            self.applied = delayed
        elif dt > 0.0:
            self.applied += (1.0 - math.exp(-dt / self.lag)) * (delayed - self.applied)
        return self.applied

    def command(self, t: float, measurement: Measurement) -> float:
        """Limited pure pursuit (from the course) plus c_ff plus d."""
        need = self.steady_need()
        if need is not None:
            if self.need_time_constant <= 0.0 or self.needs <= 1:
                self.feedforward = need
            else:
                dt = 0.0 if self._last is None else max(t - self._last, 0.0)
                self.feedforward += (1.0 - math.exp(-dt / self.need_time_constant)) * \
                    (need - self.feedforward)
        known = self.actuate(t, self.feedforward)
        tr = self.tracker
        m = measurement
        d = self.update(t, m, known)
        heading = m.heading
        if self.use_course and m.speed >= self.min_speed:
            heading = heading + math.atan2(m.v, m.u)
        return tr.limit(t, tr.command_for_curvature(tr.curvature_at(m.x, m.y, heading))
                        + self.feedforward + d)

    def stats(self) -> Mapping[str, Any]:
        """Samples with a steady need and those without one (held)."""
        return {'needs': self.needs, 'no_steady_motion': self.failures}


class SideslipObserver:
    """Lenain et al.'s adaptive path following with a sideslip-angle observer (no hitch sensor).

    After R. Lenain, B. Thuilot, C. Cariou, P. Martinet, "Adaptive control for car like
    vehicles guidance relying on RTK GPS: rejection of sliding effects in agricultural
    applications", ICRA 2003/2004, and "Sideslip angles observer for vehicle guidance in
    sliding conditions: application to agricultural path tracking tasks", ICRA 2006
    (journal version: Autonomous Robots 2005). Inputs: the RTK pose of C and its heading θ,
    the ground speed V and the measured front wheel angle δ (belt speed ratio ε on a
    crawler); no hitch force, no truth.

    **Extended kinematic model** (rear axle point R, wheelbase l, path curvature c, lateral
    deviation y, angular deviation θ̃ = θ − θ_path, sideslip angles β_F, β_R)::

        ṡ  = V cos(θ̃ + β_R) / (1 − c·y)
        ẏ  = V sin(θ̃ + β_R)
        θ̃̇  = V [cos β_R (tan(δ + β_F) − tan β_R) / l − c cos(θ̃ + β_R) / (1 − c·y)]

    **Control law** (chained-form exact linearisation: y'' = −K_p·y − K_d·y' in the path
    length s; here a straight AB line, c = 0, so α = 1 − c·y = 1 and the c, c' terms
    vanish; θ₂ = θ̃ + β̂_R)::

        δ = atan( tan β̂_R + l / cos β̂_R · cos³θ₂ · (−K_p·y − K_d·tan θ₂) ) − β̂_F

    with the gains of a critically damped response over the settling distance d₀:
    K_p = 1/d₀², K_d = 2/d₀ (in 1/m² and 1/m).

    **Observer** (Lenain 2005's duality: the observer is the model driven by the sideslip
    angles, which act as its 'control inputs' and are chosen to bring the observed state
    onto the measured one; the same gain g [1/m] for both, a convergence distance 1/g)::

        β̂_R = −g·(ŷ − y_R),           ŷ̇  = V sin(θ̃ + β̂_R)
        β̂_F = −g·l·(θ̂ − θ̃),          θ̂̇  = V cos β̂_R (tan(δ_meas + β̂_F) − tan β̂_R) / l

    Linearised, ε̇_y = V (β̂_R − β_R) and ε̇_θ = V/l (β̂_F − β_F), so β̂ follows β with the
    first-order lag of distance 1/g. Both estimates are clipped to ±``max_sideslip``.

    **Crawler** (skid steering, no front wheels): the same model with β_R the sideslip of
    C and the yaw rate ω = 2V(ε − ε_d)/B in place of the front axle, ε_d the belt speed ratio
    slip costs (the crawler's β_F)::

        ε   = ω*·B / (2V) + ε̂_d,     ω* = V cos³θ₂ (−K_p·y − K_d·tan θ₂)
        ε̂_d = g·(B/2)·(θ̂ − θ̃),       θ̂̇ = 2V (ε_meas − ε̂_d) / B

    **Simplifications** (straight line, this simulator): c = c' = 0; the observer runs on
    the rear axle point (y_R = y_C − a_r·sin θ̃) as the model requires, but the law
    regulates y of C (y_C = y_R + a_r sin θ̃), the point every controller here is scored
    at, so that the steady crab θ̃ = −β_R does not leave C at a_r·sin β_R; the observer is
    integrated by explicit Euler at the driver's 50 Hz; V is the measured ground speed
    (for the crawler the track speed is not measured: ε̂_d absorbs the difference); the
    papers' dynamic extensions (predictive curvature terms, the mixed kinematic/dynamic
    observer) are left out. The actuator limits of the pure pursuit apply to the command.

    Args:
        tracker: Gives the line, the vehicle geometry and the actuator limits (its pure
            pursuit is not used).
        settling_distance: d₀ [m].
        observer_gain: g [1/m].
        rear_axle: a_r, distance of the rear axle behind C [m] (wheeled).
        max_sideslip: |β̂| and |ε̂_d| limit [rad or -].
        min_speed: Below it the observer holds [m/s].
    """

    def __init__(self, tracker: PurePursuit, *, settling_distance: float = 8.0,
                 observer_gain: float = 0.1, rear_axle: float = 0.0,
                 max_sideslip: float = 0.3, min_speed: float = MIN_SPEED) -> None:
        """Start with the observer on the first measurement and zero sideslip."""
        if not (math.isfinite(settling_distance) and settling_distance > 0.0 and
                math.isfinite(observer_gain) and observer_gain >= 0.0):
            raise ValueError('the sideslip observer needs d0 > 0 m and g >= 0 1/m')
        self.tracker = tracker
        self.settling_distance = settling_distance
        self.observer_gain = observer_gain
        self.kp = 1.0 / settling_distance ** 2
        self.kd = 2.0 / settling_distance
        self.rear_axle = rear_axle if tracker.kind == 'wheeled' else 0.0
        self.max_sideslip = max_sideslip
        self.min_speed = min_speed
        self.beta_rear = 0.0     # β̂_R [rad]
        self.beta_front = 0.0    # β̂_F [rad] (crawler: ε̂_d [-])
        self.y_hat: float | None = None      # ŷ [m]
        self.theta_hat = 0.0                 # θ̂ [rad]
        self._last_t: float | None = None

    def _clip(self, value: float) -> float:
        return min(max(value, -self.max_sideslip), self.max_sideslip)

    def deviations(self, m: Measurement) -> tuple[float, float, float]:
        """(y of C [m, + left], y of the rear axle [m], θ̃ [rad]) from the measured pose."""
        line = self.tracker.ab_line
        _, y_c = line.along_and_cross(m.x, m.y)
        theta = wrap_angle(m.heading - line.heading)
        return y_c, y_c - self.rear_axle * math.sin(theta), theta

    def observe(self, t: float, m: Measurement) -> None:
        """One observer step (explicit Euler over the time since the last call)."""
        _, y_r, theta = self.deviations(m)
        dt = 0.0 if self._last_t is None else max(t - self._last_t, 0.0)
        self._last_t = t
        if self.y_hat is None:
            self.y_hat, self.theta_hat = y_r, theta
            return
        speed = m.speed
        g = self.observer_gain
        self.beta_rear = self._clip(-g * (self.y_hat - y_r))
        tr = self.tracker
        if tr.kind == 'tracked':
            assert tr.gauge is not None
            self.beta_front = self._clip(g * 0.5 * tr.gauge * (self.theta_hat - theta))
        else:
            self.beta_front = self._clip(-g * tr.wheelbase * (self.theta_hat - theta))
        if speed < self.min_speed or dt <= 0.0:
            self.y_hat, self.theta_hat = y_r, theta   # hold the estimates, re-anchor
            return
        self.y_hat += dt * speed * math.sin(theta + self.beta_rear)
        if tr.kind == 'tracked':
            assert tr.gauge is not None
            rate = 2.0 * speed * (m.track_speed_ratio - self.beta_front) / tr.gauge
        else:
            rate = speed * math.cos(self.beta_rear) * (
                math.tan(m.steering_angle + self.beta_front) - math.tan(self.beta_rear)) \
                / tr.wheelbase
        self.theta_hat += dt * rate

    def law(self, m: Measurement) -> float:
        """The steering law of the extended model (see class) before the actuator limits."""
        y_c, _, theta = self.deviations(m)
        theta2 = theta + self.beta_rear
        cos3 = math.cos(theta2) ** 3
        u = -self.kp * y_c - self.kd * math.tan(theta2)
        tr = self.tracker
        if tr.kind == 'tracked':
            assert tr.gauge is not None
            speed = max(m.speed, self.min_speed)
            omega = speed * cos3 * u
            return omega * tr.gauge / (2.0 * speed) + self.beta_front
        br = self.beta_rear
        return math.atan(math.tan(br) + tr.wheelbase / math.cos(br) * cos3 * u) - \
            self.beta_front

    def command(self, t: float, measurement: Measurement) -> float:
        """Observe, then the limited law."""
        self.observe(t, measurement)
        return self.tracker.limit(t, self.law(measurement))


class CycleStats(MemorySink):
    """The closed loop's output sink: the last output, the cycles, the faults, the adaptation."""

    def __init__(self) -> None:
        """Count from zero."""
        super().__init__()
        self.invalid = 0
        self.faults: dict[str, int] = {}
        self.adaptation_updates = 0
        self.adaptation_skips: dict[str, int] = {}

    def cycle(self, out: CycleOutput, at_ns: int) -> None:
        """Keep ``out`` and count what it says."""
        super().cycle(out, at_ns)
        soil = out.soil
        if soil is not None:
            self.adaptation_updates += int(soil.updated > 0.0)
            if soil.updated <= 0.0 and soil.status is not None:
                key = soil.status.value
                self.adaptation_skips[key] = self.adaptation_skips.get(key, 0) + 1
        if not out.valid:
            self.invalid += 1
            key = out.fault_reason.value if out.fault_reason is not None else out.fault
            self.faults[key] = self.faults.get(key, 0) + 1


class SolverFailureBurst:
    """The processor's ``solver_starved`` hook for ``solver_failure`` fault windows.

    For each window the first n = round(duration · :data:`FAILURES_PER_SECOND`) solves from
    its start on are starved (no Newton iteration: they fail as an unconverged solve does),
    whatever the cycle rate: FaultWindow('solver_failure', 60, 0.4) is a burst of 20 failed
    cycles from t = 60 s. Times are ``EPOCH_NS + t``.

    Args:
        windows: The ``solver_failure`` windows.
    """

    def __init__(self, windows: Sequence[FaultWindow]) -> None:
        """One countdown per window."""
        self.starts = [EPOCH_NS + int(round(w.start * 1e9)) for w in windows]
        self.left = [int(round(w.duration * FAILURES_PER_SECOND)) for w in windows]
        self.starved = 0

    def __call__(self, now_ns: int) -> bool:
        """True when this cycle's solve is to fail (and count it)."""
        for i, start in enumerate(self.starts):
            if now_ns >= start and self.left[i] > 0:
                self.left[i] -= 1
                self.starved += 1
                return True
        return False


def identified_slope(out: CycleOutput | None) -> tuple[float, float | None] | None:
    """(slope, its sd or None) the node published on ``out`` (:data:`IDENTIFIED_SLOPE_FIELDS`).

    None when the output carries no finite identified draft slope ("not identified").
    """
    if out is None:
        return None
    for owner, name, std_name, count_name in IDENTIFIED_SLOPE_FIELDS:
        obj = out.soil if owner == 'soil' else out
        value = getattr(obj, name, None) if obj is not None else None
        count = getattr(obj, count_name, None)
        if isinstance(count, (int, float)) and not count > 0:
            continue
        if isinstance(value, (int, float)) and not isinstance(value, bool) and \
                math.isfinite(value):
            std = getattr(obj, std_name, None)
            return float(value), (float(std) if isinstance(std, (int, float)) and
                                  math.isfinite(std) else None)
    return None


class FeedForward:
    """Pure pursuit plus the :class:`SlipProcessor`'s correction, before the actuator limit.

    Every call feeds the processor the measurement as the node would receive it (odometry,
    IMU orientation and yaw rate, the steering joint, then the hitch wrench in the frame
    ``hitch`` at the sensor), all stamped ``EPOCH_NS + t``, through the node's drive
    protocol (:class:`~plow_slip_ros.pipeline.sinks.Driver`) with the cycle timer ticking
    at every call, and adds ``steering_angle_correction`` (wheeled) or
    ``track_speed_ratio_correction`` (tracked) to the pure pursuit command.

    Faults are real faults: while the simulated wrench sensor is silent (a wrench dropout:
    ``Measurement.wrench_age`` > 0) no wrench sample is fed, so the processor sees the
    sensor go quiet and its watchdog faults the cycle at ``timeout.wrench``; the
    ``solver_failure`` windows starve the processor's solves (:class:`SolverFailureBurst`).
    On a fault cycle the controller applies what the node publishes, as a consumer that wants
    the soft fade does (README, fail soft): the correction and the heading offset while
    ``failsoft`` is ``holding`` or ``fading``, zero once it is ``zero``.

    The controller also sees the true plant (:meth:`observe_plant`), for scoring only: at each
    ``identify_at`` position along the line it keeps the node's identified draft slope
    (:func:`identified_slope`) beside the plant's true one
    (:meth:`~plow_slip_ros.sim.steady.PlantView.draft_slope`); nothing of the plant reaches
    the command.

    Args:
        tracker: The pure pursuit to wrap (fresh per run).
        processor: A fresh processor set up for the tractor (its settings decide everything
            else, e.g. ``adaptation.enabled``).
        use_heading_offset: Also let the pure pursuit steer from the course the model
            predicts, θ − heading_offset = θ + ψ, instead of the body heading θ (docs/model.md §8:
            at k = 0 the drift ψ remains; holding the line needs the heading offset −ψ).
        solver_failures: ``solver_failure`` fault windows to inject.
        identify_at: Distances along the tracker's line [m] at which to compare the slopes.
    """

    def __init__(self, tracker: PurePursuit, processor: SlipProcessor, *,
                 use_heading_offset: bool = True,
                 solver_failures: Sequence[FaultWindow] = (),
                 identify_at: Sequence[float] = ()) -> None:
        """Wrap ``tracker`` and ``processor``; count the cycles and the invalid ones."""
        self.tracker = tracker
        self.processor = processor
        self.use_heading_offset = use_heading_offset
        self.kind: Literal['wheeled', 'tracked'] = processor.params.tractor.kind
        self.gear = processor.model.gear
        self.recorder = CycleStats()
        self.driver = Driver(processor, self.recorder)
        self.burst = SolverFailureBurst(solver_failures) if solver_failures else None
        if self.burst is not None:
            processor.solver_starved = self.burst
        self.identify_at = sorted(float(x) for x in identify_at)
        self.identification: list[dict[str, Any]] = []
        self.view: PlantView | None = None

    def observe_plant(self, view: PlantView) -> None:
        """Take the true plant of this sample (for :attr:`identification` only)."""
        self.view = view
        if len(self.identification) >= len(self.identify_at):
            return
        along, _ = self.tracker.ab_line.along_and_cross(view.body.x, view.body.y)
        at = self.identify_at[len(self.identification)]
        if along < at:
            return
        try:
            plant: float | None = float(view.draft_slope())
        except SteadyStateError:
            plant = None
        node = identified_slope(self.last_output)
        self.identification.append({
            'at': at, 't': float(view.t), 'draft': float(view.draft), 'plant_slope': plant,
            'node_slope': None if node is None else node[0],
            'node_slope_std': None if node is None else node[1]})

    @property
    def last_output(self) -> CycleOutput | None:
        """The output of the last cycle (None before the first)."""
        return self.recorder.last

    @property
    def cycles(self) -> int:
        """Cycles run."""
        return self.recorder.cycles

    @property
    def invalid(self) -> int:
        """Cycles whose correction was zero for a fault."""
        return self.recorder.invalid

    def samples(self, stamp: int, m: Measurement) -> tuple[Sample, ...]:
        """The samples the node would receive for the measurement ``m``, the wrench last.

        No wrench while the sensor is silent (``m.wrench_age`` > 0: a dropout).
        """
        s = self.processor.settings
        if s.wrench_sensor_kind == 'draft_only':   # lower-link draft pins: F_x only
            fx, fy, tz = m.draft_pin_x, 0.0, 0.0
        else:
            fx, fy, tz = m.force_x, m.force_y, m.torque_z
        # the applied control as the node gets it from joint_states (the control contract):
        # the front wheel angle, or on a crawler the belt speed ratio
        control = m.steering_angle if self.kind == 'wheeled' else m.track_speed_ratio
        out: tuple[Sample, ...] = (
            OdomSample(stamp, s.frames_odom, s.frames_base_link, m.x, m.y,
                       yaw_quaternion(m.heading), m.u, m.v, m.yaw_rate),
            ImuSample(stamp, s.frames_imu or 'imu_link',
                      quaternion_from_roll_yaw(m.roll, m.heading), m.gyro_z),
            JointStateSample(stamp, (s.steering_joint,), (control,)))
        if m.wrench_age > 0.0:
            return out
        return out + (WrenchSample(stamp, s.frames_hitch, (fx, fy, 0.0), (0.0, 0.0, tz)),)

    def correction(self, t: float, m: Measurement) -> float:
        """Feed one measurement to the processor and return its correction [rad or -].

        As in ``slip_node``: a cycle runs after the wrench when one is due (``cycle.source:
        wrench`` and ``cycle.rate``) and on the cycle timer, which ticks here at every
        sample (every sample runs a cycle with ``cycle.source: timer``); between cycles
        the last correction holds.
        """
        stamp = EPOCH_NS + int(round(t * 1e9))
        out = None
        for sample in self.samples(stamp, m):
            out = self.driver.sample(sample, stamp) or out
        if out is None:
            out = self.driver.timer(TimerEvent.CYCLE, stamp)
        last = self.last_output
        return 0.0 if last is None else self.value_of(last)

    @staticmethod
    def applies(out: CycleOutput) -> bool:
        """True when a consumer applies the output: valid, or holding/fading (fail soft)."""
        return out.valid or out.failsoft in (FailSoftPhase.HOLDING, FailSoftPhase.FADING)

    def value_of(self, out: CycleOutput) -> float:
        """The control correction of a cycle output (0 when not applied, see :meth:`applies`)."""
        if not self.applies(out):
            return 0.0
        return out.control_correction(self.gear)

    def command(self, t: float, measurement: Measurement) -> float:
        """Limited pure pursuit command plus the processor's correction."""
        tr = self.tracker
        correction = self.correction(t, measurement)
        out = self.last_output
        m = measurement
        heading = m.heading
        if self.use_heading_offset and out is not None and self.applies(out):
            heading = heading - out.heading_offset
        return tr.limit(t, tr.command_for_curvature(tr.curvature_at(m.x, m.y, heading))
                        + correction)

    def stats(self) -> Mapping[str, Any]:
        """Cycles, invalid cycles and their faults (for the evaluation's metadata)."""
        rec = self.recorder
        out: dict[str, Any] = {'cycles': rec.cycles, 'invalid_cycles': rec.invalid,
                               'faults': dict(sorted(rec.faults.items()))}
        if self.burst is not None:
            out['starved_solves'] = self.burst.starved
        if self.identify_at:
            out['identification'] = list(self.identification)
        if self.processor.settings.adaptation_enabled:
            out['adaptation_updates'] = rec.adaptation_updates
            out['adaptation_skipped'] = dict(sorted(rec.adaptation_skips.items()))
            last = None if self.last_output is None else self.last_output.soil
            if last is not None:
                out['lateral_force_bias'] = float(last.lateral_force_bias)
                out['yaw_moment_bias'] = float(last.yaw_moment_bias)
        return out
