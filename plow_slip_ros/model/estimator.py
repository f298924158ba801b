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
"""Online adaptation of the side differences (docs/model.md §10, beyond the paper).

The soils under the two sides are not known in advance. Their effect on the quasi-static
equilibrium is a lateral force and a yaw moment that the parameters do not explain; with the
yaw rate and the drift as the only observations, the differences of mu and f cannot be told
apart, so the estimator tracks the lumped bias theta = (F_b [N], M_b [N m]) acting at C.

Extended Kalman filter with a random-walk model (the forgetting of changing soil)::

    predict:  P <- P + Q dt
    measure:  z = (kappa, psi) = (omega / V, atan2(v, u)),   h(theta) from the model
    H = dz/dx dx/dtheta,   dx/dtheta = -J^{-1} dr/dtheta     (implicit function theorem)
    K = P H^T (H P H^T + R)^{-1},   theta <- theta + K (z - h),   P <- (I - K H) P

J is the equilibrium Jacobian of the solved state and dr/dtheta the residual's derivative in
the bias; the model gives H (:meth:`SlipModel.bias_sensitivity`). Updates are
gated on speed, on a steady steering input (the rate of the low-passed steering angle), on a
converged solve and on the innovation's Mahalanobis distance; theta is bounded. An isolated
outlier is rejected, but an innovation that stays beyond the gate for ``gate_persistence``
updates means the soil changed: the covariance is re-inflated to its prior and the update
taken.

Two more guards keep the estimate from latching (a poisoned estimate would otherwise hold the
solver beyond the traction limit for good, and a failed solve never updates):

- physical consistency: no update unless the measured control c lies within its range
  (|c| <= :data:`CONTROL_RANGE`) and the measured curvature agrees with the no-slip curvature
  of the control, |omega/V - kappa_k(c)| <= ``max_curvature_error`` (the slip of a plowing
  tractor stays well inside it; a steering signal that the yaw rate does not follow, a
  miscalibrated or wrong joint, does not);
- re-opening (:meth:`SideDifferenceEstimator.reopen`): when the solve fails at the estimate
  and succeeds at the prior (zero bias), the caller forgets the estimate (theta = 0, P = P0),
  and the estimator starts again from the prior.
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import numpy as np

from plow_slip_ros.model.equilibrium import SlipModel, SlipState


@dataclass(frozen=True, kw_only=True)
class EstimatorSettings:
    """Tuning of the side-difference estimator (SI units), built by keyword.

    The fields without a default mirror the node's ``adaptation.*`` parameters, whose defaults
    live in the node parameter table (``Settings.estimator_settings()`` passes them all).
    """

    min_speed: float                       # [m/s] no update below
    max_steering_rate: float               # [rad/s] steady input only (quasi-static model)
    force_std_rate: float                  # [1/sqrt(s)] random walk of F_b / G
    moment_std_rate: float                 # [1/sqrt(s)] random walk of M_b / (G B/2)
    initial_force_std: float = 0.02        # [1] prior std of F_b / G
    initial_moment_std: float = 0.02       # [1] prior std of M_b / (G B/2)
    curvature_std: float                   # [1/m] measurement noise of omega / V
    drift_std: float                       # [rad] measurement noise of the drift angle
    gate: float                            # [1] Mahalanobis distance^2 accepted at most
    gate_persistence: int                  # [1] gated updates in a row that mean a change
    steering_time_constant: float = 0.3    # [s] low-pass of the steering for the rate gate
    max_force: float                       # [1] bound on |F_b| / G
    max_moment: float                      # [1] bound on |M_b| / (G B/2)
    max_curvature_error: float = math.inf  # [1/m] |omega/V - kappa_k(c)| for an update


class EstimateStatus(enum.Enum):
    """What the last update did: updated, or why it held the estimate."""

    NO_DATA = 'no data'
    UPDATED = 'updated'
    NON_FINITE = 'non-finite measurement'
    SLOW = 'speed below the minimum'
    STEERING = 'steering not steady'
    MODEL_STATE = 'model state not solved'
    SINGULAR = 'singular model Jacobian'
    GATED = 'innovation gated'
    NO_CONTROL = 'no control input'
    INCONSISTENT = 'steering inconsistent'
    REOPENED = 're-opened'


#: Largest |control| the estimator takes as measured, by the running gear's control: the model's
#: ranges of ``control.steering_angle`` [rad] and ``control.track_speed_ratio`` [1].
CONTROL_RANGE = {'steering_angle': 0.7, 'track_speed_ratio': 0.5}


@dataclass(frozen=True)
class Estimate:
    """The current bias with its covariance and what the last update did."""

    force: float                     # F_b [N]
    moment: float                    # M_b [N m]
    covariance: np.ndarray = field(repr=False)   # 2x2 [N^2, N^2 m, N^2 m^2]
    updated: bool = False
    reason: str = 'no data'
    innovation: tuple[float, float] = (0.0, 0.0)
    updates: int = 0
    status: EstimateStatus = EstimateStatus.NO_DATA

    @property
    def bias(self) -> tuple[float, float, float]:
        """The bias as an extra load (F_x, F_y, M_C) for :meth:`SlipModel.solve`."""
        return (0.0, self.force, self.moment)

    @property
    def std(self) -> tuple[float, float]:
        """Standard deviations of (F_b, M_b)."""
        return (math.sqrt(max(self.covariance[0, 0], 0.0)),
                math.sqrt(max(self.covariance[1, 1], 0.0)))


@dataclass(frozen=True)
class Reopen:
    """The last re-opening of the estimate (:meth:`SideDifferenceEstimator.reopen`)."""

    stamp_ns: int        # the measurement time it happened at [ns]
    reason: str
    count: int           # re-openings so far


def _predicted(state: SlipState) -> tuple[float, float]:
    """The predicted observation h = (kappa, psi) = (k / s, atan2(nu, 1 - delta)) of a state.

    s = sqrt((1 - delta)^2 + nu^2): the same arithmetic as the model's sensitivity.
    """
    d, nu, k = state.longitudinal_slip, state.lateral_slip, state.yaw_rate_per_speed
    one = 1.0 - d
    s = math.sqrt(one * one + nu * nu)
    return k / s, math.atan2(nu, one)


class SideDifferenceEstimator:
    """EKF of the lumped lateral-force and yaw-moment bias (see the module docstring)."""

    def __init__(self, model: SlipModel, settings: EstimatorSettings) -> None:
        """Start at zero bias with the prior covariance."""
        self.settings = settings
        self.set_model(model)
        self.reset()

    def set_model(self, model: SlipModel) -> None:
        """Use a rebuilt model (parameters changed); the estimate is kept."""
        self.model = model
        g = model.weight
        self._scale = np.array([g, g * model.params.tractor.gauge / 2.0])

    def reset(self) -> None:
        """Forget the estimate."""
        s = self.settings
        p0 = np.diag([(s.initial_force_std * self._scale[0]) ** 2,
                      (s.initial_moment_std * self._scale[1]) ** 2])
        self.estimate = Estimate(0.0, 0.0, p0)
        self._prior = p0
        self._last_steer: tuple[int, float] | None = None   # stamp, low-passed steering
        self._last_ns: int | None = None
        self._gated = 0
        self.reopens = 0                        # re-openings so far
        self.last_reopen: Reopen | None = None

    def _predict(self, stamp_ns: int) -> np.ndarray:
        s = self.settings
        p = self.estimate.covariance.copy()
        if self._last_ns is not None and stamp_ns > self._last_ns:
            dt = (stamp_ns - self._last_ns) * 1e-9
            # P + Q dt, Q = diag(q_F^2, q_M^2), entry by entry (the off-diagonal gets + 0.0)
            p[0, 0] += (s.force_std_rate * self._scale[0]) ** 2 * dt
            p[1, 1] += (s.moment_std_rate * self._scale[1]) ** 2 * dt
            p[0, 1] += 0.0
            p[1, 0] += 0.0
        self._last_ns = stamp_ns
        return p

    def restart_time(self) -> None:
        """The clock went back: forget the times (the estimate itself is kept)."""
        self._last_steer = None
        self._last_ns = None
        self._gated = 0

    def reopen(self, reason: str, stamp_ns: int) -> Estimate:
        """Forget the estimate: theta = 0, P = P0 (the prior); ``reason`` says why.

        Called when the solve fails at the estimate but not at the prior: the soil changed or
        the estimate was poisoned, and an estimate that keeps the solver failing would never
        be updated again (a failed solve gives no update).
        """
        est = self.estimate
        self.estimate = Estimate(0.0, 0.0, self._prior.copy(), False, reason, (0.0, 0.0),
                                 est.updates, EstimateStatus.REOPENED)
        self._gated = 0
        self.reopens += 1
        self.last_reopen = Reopen(int(stamp_ns), reason, self.reopens)
        return self.estimate

    def consistency(self, speed: float, yaw_rate: float, control: float) -> str:
        """'' when the control and the yaw rate are physically consistent, else why not.

        |c| <= CONTROL_RANGE of the gear's control and |omega / V - kappa_k(c)| <=
        ``max_curvature_error`` (kappa_k: the no-slip curvature of the control).
        """
        gear = self.model.gear
        limit = CONTROL_RANGE[gear.control_name]
        if abs(control) > limit:
            return f'control {control:.3f} beyond its range {limit:g}'
        if speed <= 0.0:
            return ''
        error = yaw_rate / speed - gear.kinematic_curvature(control)
        if abs(error) > self.settings.max_curvature_error:
            return (f'yaw rate inconsistent with the control: curvature error {error:.3f} '
                    f'1/m beyond {self.settings.max_curvature_error:g}')
        return ''

    def hold(self, stamp_ns: int, status: EstimateStatus, reason: str) -> Estimate:
        """No update this cycle (e.g. no measured control): the covariance still grows."""
        est = self.estimate
        p = self._predict(stamp_ns)
        self.estimate = Estimate(est.force, est.moment, p, False, reason, (0.0, 0.0),
                                 est.updates, status)
        return self.estimate

    def update(self, stamp_ns: int, state: SlipState, speed: float, yaw_rate: float,
               lateral_speed: float, steering_angle: float = 0.0) -> Estimate:
        """One cycle: ``state`` is the model solved with the current bias and control.

        Args:
            stamp_ns: time of the measurement [ns].
            state: the equilibrium predicted with the current estimate and control.
            speed: forward speed u [m/s].
            yaw_rate: measured yaw rate omega [rad/s].
            lateral_speed: lateral speed v [m/s].
            steering_angle: the measured control (to gate on a steady input).
        """
        s = self.settings
        est = self.estimate
        p = self._predict(stamp_ns)
        steer_rate = 0.0
        if self._last_steer is not None and stamp_ns > self._last_steer[0] \
                and math.isfinite(steering_angle):
            dt = (stamp_ns - self._last_steer[0]) * 1e-9
            a = 1.0 - math.exp(-dt / s.steering_time_constant) \
                if s.steering_time_constant > 0 else 1.0
            filtered = self._last_steer[1] + a * (steering_angle - self._last_steer[1])
            steer_rate = abs(filtered - self._last_steer[1]) / dt
            self._last_steer = (stamp_ns, filtered)
        elif math.isfinite(steering_angle):
            self._last_steer = (stamp_ns, steering_angle)
        reason = ''
        status = EstimateStatus.UPDATED
        velocity = math.hypot(speed, lateral_speed)
        if not all(math.isfinite(v) for v in (speed, yaw_rate, lateral_speed, steering_angle)):
            reason, status = 'non-finite measurement', EstimateStatus.NON_FINITE
        elif speed < s.min_speed:
            reason, status = f'speed {speed:.2f} m/s below {s.min_speed} m/s', EstimateStatus.SLOW
        elif steer_rate > s.max_steering_rate:
            reason, status = 'steering not steady', EstimateStatus.STEERING
        elif not state.success:
            reason, status = f'model state {state.status}', EstimateStatus.MODEL_STATE
        else:
            reason = self.consistency(speed, yaw_rate, steering_angle)
            if reason:
                status = EstimateStatus.INCONSISTENT
        h = None
        if not reason:
            try:
                h = self.model.bias_sensitivity(state)   # 2 x 2, d(kappa, psi)/d(F_b, M_b)
            except np.linalg.LinAlgError:
                self.estimate = Estimate(est.force, est.moment, p, False,
                                         'singular model Jacobian', (0.0, 0.0), est.updates,
                                         EstimateStatus.SINGULAR)
                return self.estimate
            if h is None:
                reason, status = f'model state {state.status}', EstimateStatus.MODEL_STATE
        if reason:
            self.estimate = Estimate(est.force, est.moment, p, False, reason, (0.0, 0.0),
                                     est.updates, status)
            return self.estimate
        # the 2 x 2 algebra on Python floats (numpy's per-call cost dominates at this size)
        (h00, h01), (h10, h11) = h.tolist()
        (p00, p01), (p10, p11) = p.tolist()
        k_hat, psi_hat = _predicted(state)
        i0 = yaw_rate / velocity - k_hat
        i1 = math.atan2(lateral_speed, speed) - psi_hat
        r0, r1 = s.curvature_std ** 2, s.drift_std ** 2

        def innovation_covariance(q00, q01, q10, q11):
            a00, a01 = h00 * q00 + h01 * q10, h00 * q01 + h01 * q11     # H P
            a10, a11 = h10 * q00 + h11 * q10, h10 * q01 + h11 * q11
            return (a00 * h00 + a01 * h01 + r0, a00 * h10 + a01 * h11,   # H P H^T + R
                    a10 * h00 + a11 * h01, a10 * h10 + a11 * h11 + r1)

        s00, s01, s10, s11 = innovation_covariance(p00, p01, p10, p11)
        det = s00 * s11 - s01 * s10
        if det == 0.0 or not math.isfinite(det):
            raise np.linalg.LinAlgError('Singular matrix')
        d2 = (i0 * (s11 * i0 - s01 * i1) + i1 * (s00 * i1 - s10 * i0)) / det
        if d2 > s.gate:
            self._gated += 1
            if self._gated < s.gate_persistence:
                self.estimate = Estimate(est.force, est.moment, p, False,
                                         f'innovation gated (d2 = {d2:.1f})',
                                         (float(i0), float(i1)), est.updates,
                                         EstimateStatus.GATED)
                return self.estimate
            # the innovation persists: the field changed; forget and take it
            (q00, q01), (q10, q11) = self._prior.tolist()
            p00, p01, p10, p11 = p00 + q00, p01 + q01, p10 + q10, p11 + q11
            s00, s01, s10, s11 = innovation_covariance(p00, p01, p10, p11)
            det = s00 * s11 - s01 * s10
            if det == 0.0 or not math.isfinite(det):
                raise np.linalg.LinAlgError('Singular matrix')
        self._gated = 0
        # K = P H^T S^-1,  theta += K innov,  P <- (I - K H) P (symmetrised)
        v00, v01 = s11 / det, -s01 / det
        v10, v11 = -s10 / det, s00 / det
        b00, b01 = p00 * h00 + p01 * h01, p00 * h10 + p01 * h11        # P H^T
        b10, b11 = p10 * h00 + p11 * h01, p10 * h10 + p11 * h11
        k00, k01 = b00 * v00 + b01 * v10, b00 * v01 + b01 * v11
        k10, k11 = b10 * v00 + b11 * v10, b10 * v01 + b11 * v11
        force = est.force + k00 * i0 + k01 * i1
        moment = est.moment + k10 * i0 + k11 * i1
        m00, m01 = 1.0 - (k00 * h00 + k01 * h10), -(k00 * h01 + k01 * h11)
        m10, m11 = -(k10 * h00 + k11 * h10), 1.0 - (k10 * h01 + k11 * h11)
        n00, n01 = m00 * p00 + m01 * p10, m00 * p01 + m01 * p11
        n10, n11 = m10 * p00 + m11 * p10, m10 * p01 + m11 * p11
        off = (n01 + n10) / 2
        p_new = np.array([[n00, off], [off, n11]])
        fb, mb = s.max_force * self._scale[0], s.max_moment * self._scale[1]
        self.estimate = Estimate(min(max(force, -fb), fb), min(max(moment, -mb), mb), p_new,
                                 True, 'updated', (float(i0), float(i1)), est.updates + 1,
                                 EstimateStatus.UPDATED)
        return self.estimate
