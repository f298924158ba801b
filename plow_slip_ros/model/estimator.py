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


def _predicted(state: SlipState) -> np.ndarray:
    """The predicted observation h = (kappa, psi) = (k / s, atan2(nu, 1 - delta)) of a state.

    s = sqrt((1 - delta)^2 + nu^2): the same arithmetic as the model's sensitivity.
    """
    d, nu, k = state.longitudinal_slip, state.lateral_slip, state.yaw_rate_per_speed
    one = 1.0 - d
    s = math.sqrt(one * one + nu * nu)
    return np.array([k / s, math.atan2(nu, one)])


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

    def _predict(self, stamp_ns: int) -> np.ndarray:
        s = self.settings
        p = self.estimate.covariance.copy()
        if self._last_ns is not None and stamp_ns > self._last_ns:
            dt = (stamp_ns - self._last_ns) * 1e-9
            q = np.diag([(s.force_std_rate * self._scale[0]) ** 2,
                         (s.moment_std_rate * self._scale[1]) ** 2]) * dt
            p = p + q
        self._last_ns = stamp_ns
        return p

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
        z_hat = _predicted(state)
        z = np.array([yaw_rate / velocity, math.atan2(lateral_speed, speed)])
        innov = z - z_hat
        r = np.diag([s.curvature_std ** 2, s.drift_std ** 2])
        s_mat = h @ p @ h.T + r
        d2 = float(innov @ np.linalg.solve(s_mat, innov))
        if d2 > s.gate:
            self._gated += 1
            if self._gated < s.gate_persistence:
                self.estimate = Estimate(est.force, est.moment, p, False,
                                         f'innovation gated (d2 = {d2:.1f})',
                                         (float(innov[0]), float(innov[1])), est.updates,
                                         EstimateStatus.GATED)
                return self.estimate
            # the innovation persists: the field changed; forget and take it
            p = p + self._prior
            s_mat = h @ p @ h.T + r
        self._gated = 0
        gain = p @ h.T @ np.linalg.inv(s_mat)
        theta = np.array([est.force, est.moment]) + gain @ innov
        p_new = (np.eye(2) - gain @ h) @ p
        p_new = (p_new + p_new.T) / 2
        bound = np.array([s.max_force, s.max_moment]) * self._scale
        theta = np.clip(theta, -bound, bound)
        self.estimate = Estimate(float(theta[0]), float(theta[1]), p_new, True, 'updated',
                                 (float(innov[0]), float(innov[1])), est.updates + 1,
                                 EstimateStatus.UPDATED)
        return self.estimate
