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
"""The records of one cycle: what the pipeline hands to the node and the replay to publish.

Plain frozen values, never NaN: the slip state, the predicted path, the marker content, the
soil estimate, the diagnostic statuses and :class:`CycleOutput`, everything one cycle
publishes. How each becomes a message is :mod:`plow_slip_ros.pipeline.outputs`.
"""
from __future__ import annotations

import enum
from dataclasses import dataclass

from typing import TYPE_CHECKING

import numpy as np

from plow_slip_ros.formats.cdr import NS
from plow_slip_ros.formats.params_file import NODE_NAME
from plow_slip_ros.model.estimator import EstimateStatus

if TYPE_CHECKING:
    from plow_slip_ros.model.running_gear import RunningGear

__all__ = ['NS', 'LARGE', 'SLIP_FIELDS', 'SOIL_FIELDS', 'FaultReason', 'FeedforwardMode',
           'SolverStatus', 'Level', 'DiagnosticRecord', 'SlipRecord', 'PathRecord', 'SideForce',
           'MarkerData', 'SoilRecord', 'CycleOutput']
LARGE = 1e9  # [m] stands for an infinite radius or pole coordinate (straight motion)
SLIP_FIELDS = ('delta', 'nu', 'k', 'kappa', 'rho', 'psi', 'pole_x', 'pole_y',
               'traction_margin')
SOIL_FIELDS = ('lateral_force_bias', 'yaw_moment_bias', 'lateral_force_std', 'yaw_moment_std',
               'covariance_force_moment', 'equivalent_rolling_resistance_difference',
               'updated', 'updates',
               # the draft sensitivity (pipeline/identification.py, docs/model.md §8b)
               'draft_offset', 'draft_slope', 'draft_offset_std', 'draft_slope_std',
               'draft_covariance', 'draft_centre', 'draft_confidence', 'draft_updates',
               'draft_status')


# -- output records -----------------------------------------------------------------------
class FaultReason(enum.Enum):
    """Why a cycle's correction is zero (``CycleOutput.fault`` says it in words)."""

    INPUT_MISSING = 'input missing'
    INPUT_STALE = 'input stale'
    INPUT_REJECTED = 'input rejected'
    SOLVER_FAILED = 'solver failed'
    CLOCK = 'clock stopped'          # the ROS clock stood still (pipeline/timebase.py)
    REVERSING = 'reversing'          # C's forward speed below zero: no correction backwards


class FeedforwardMode(enum.StrEnum):
    """Which feed-forward a cycle's correction came from (``CycleOutput.feedforward``)."""

    EXACT = 'exact'              # the control that makes k = 0 (docs/model.md §8)
    FIRST_ORDER = 'first_order'  # the first-order correction (or the exact one failed)
    NONE = 'none'                # no correction: a fault


class SolverStatus(enum.StrEnum):
    """What the equilibrium solve of a cycle did (``CycleOutput.solver_status``)."""

    OK = 'ok'
    LIMIT_EXCEEDED = 'limit_exceeded'    # no equilibrium: beyond the traction limit
    NOT_CONVERGED = 'not_converged'
    NOT_RUN = 'not_run'                  # an input fault: no solve


class Level(enum.IntEnum):
    """Diagnostic level, the values of diagnostic_msgs/DiagnosticStatus."""

    OK = 0
    WARN = 1
    ERROR = 2
    STALE = 3


@dataclass(frozen=True)
class DiagnosticRecord:
    """One diagnostic status: ``name`` is ``'<node name>: <task>'``."""

    name: str
    level: Level
    message: str
    hardware_id: str
    values: tuple[tuple[str, str], ...] = ()


@dataclass(frozen=True)
class SlipRecord:
    """The slip state for /slip_state, finite by convention.

    ``rho`` and the pole coordinates are clipped to +-:data:`LARGE` (1e9 m); straight motion
    (k = 0) gives ``rho = LARGE`` and a pole at +-LARGE (sign of -delta; x = 0 when nu = 0).
    """

    delta: float
    nu: float
    k: float
    kappa: float
    rho: float
    psi: float
    pole_x: float
    pole_y: float
    traction_margin: float

    def as_tuple(self) -> tuple[float, ...]:
        """The values in :data:`SLIP_FIELDS` order."""
        return tuple(getattr(self, n) for n in SLIP_FIELDS)


@dataclass(frozen=True)
class PathRecord:
    """Predicted path of C in the odometry frame: arrays of s, x, y [m] and heading [rad]."""

    s: np.ndarray
    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray


@dataclass(frozen=True)
class SideForce:
    """Friction resultant of one side, applied at the side's patch centroid (base_link)."""

    side: str
    x: float
    y: float
    fx: float
    fy: float


@dataclass(frozen=True)
class MarkerData:
    """What the markers show, in base_link: the hitch force, the pole, the turn circle."""

    hitch_point: tuple[float, float]
    hitch_force: tuple[float, float]
    pole: tuple[float, float] | None          # None when straight (or beyond LARGE)
    turn_centre: tuple[float, float] | None   # centre of C's circle, None when straight
    turn_radius: float                        # [m], LARGE when straight
    side_forces: tuple[SideForce, ...]


@dataclass(frozen=True)
class SoilRecord:
    """The online estimate of the side difference (docs/model.md §10), for ~/soil_estimate.

    ``equivalent_rolling_resistance_difference`` is f_right - f_left that alone would give the
    estimated yaw moment: M_b = -(B/2)(G/2)(f_right - f_left).
    """

    lateral_force_bias: float       # F_b [N]
    yaw_moment_bias: float          # M_b [N m]
    lateral_force_std: float        # [N]
    yaw_moment_std: float           # [N m]
    covariance_force_moment: float  # [N^2 m]
    equivalent_rolling_resistance_difference: float  # [1]
    updated: float                  # 1.0 when this cycle updated the estimate
    updates: float                  # number of updates so far
    reason: str = ''
    status: EstimateStatus | None = None   # what the last update did
    # the draft sensitivity need = a + b (D - D_c) (identification.enabled; else 0)
    draft_offset: float = 0.0       # a [rad or 1]
    draft_slope: float = 0.0        # b [rad/N or 1/N]
    draft_offset_std: float = 0.0   # sqrt(P_aa)
    draft_slope_std: float = 0.0    # sqrt(P_bb)
    draft_covariance: float = 0.0   # P_ab
    draft_centre: float = 0.0       # D_c [N]
    draft_confidence: float = 0.0   # w [1] of the feed-forward's draft part
    draft_updates: float = 0.0      # updates so far
    draft_status: float = 0.0       # IdentificationStatus code (0: off, 1: updated, ...)

    def as_tuple(self) -> tuple[float, ...]:
        """The values in :data:`SOIL_FIELDS` order."""
        return tuple(float(getattr(self, n)) for n in SOIL_FIELDS)


@dataclass(frozen=True)
class CycleOutput:
    """Everything one cycle publishes, as plain values (never NaN).

    Attributes:
        stamp_ns: stamp of the outputs: the stamp of the wrench used, else ``now_ns``.
        valid: the corrections come from fresh, accepted input and a converged solve.
        fault: why not valid ('' when valid).
        speed: current speed V of C: the odometry twist moved to C, linear.x [m/s] (0
            without odometry).
        yaw_rate_correction: V * curvature_correction [rad/s] (angular.z).
        lateral_velocity_correction: -V sin(psi) [m/s] (linear.y).
        curvature_correction: -kappa, clamped and rate limited [1/m].
        steering_angle_correction: front steering angle correction [rad, + left]; 0 for
            a tracked tractor.
        track_speed_ratio_correction: belt speed ratio correction (tracked, exact only).
        heading_offset: -psi, the heading offset that holds a straight line [rad].
        feedforward: which feed-forward (:class:`FeedforwardMode`).
        clamped: a correction hit its limit.
        rate_limited: a correction hit its rate limit.
        solver_status: what the solve did (:class:`SolverStatus`).
        slip: the slip state (None unless solved).
        path: the uncontrolled predicted path in the odometry frame (None unless valid).
        markers: marker data (None unless solved).
        roll: the roll in use by the model [rad].
        measured_steering_angle: from joint_states, None when stale or absent.
        diagnostics: the diagnostic statuses at ``now_ns`` when the cycle was asked for them
            (``cycle(now, with_diagnostics=True)``), else empty.
        soil: the side-difference estimate (None when adaptation is off).
        fault_reason: the kind of fault (None when valid).
        node_name: the node's name (of ``~/correction_status``).
        failsoft: on a fault cycle what the correction does, 'holding' (the last valid
            values), 'fading' (toward zero) or 'zero' (pipeline/failsoft.py); '' when valid.
    """

    stamp_ns: int
    valid: bool
    fault: str
    speed: float
    yaw_rate_correction: float
    lateral_velocity_correction: float
    curvature_correction: float
    steering_angle_correction: float
    track_speed_ratio_correction: float
    heading_offset: float
    feedforward: FeedforwardMode
    clamped: bool
    rate_limited: bool
    solver_status: SolverStatus
    slip: SlipRecord | None
    path: PathRecord | None
    markers: MarkerData | None
    roll: float
    measured_steering_angle: float | None
    diagnostics: tuple[DiagnosticRecord, ...]
    soil: SoilRecord | None = None
    fault_reason: FaultReason | None = None
    node_name: str = NODE_NAME
    failsoft: str = ''

    def control_correction(self, gear: RunningGear) -> float:
        """The correction of ``gear``'s control [rad or 1].

        The steering angle correction of a wheeled tractor, the belt speed ratio correction
        of a crawler.
        """
        match gear.control_name:
            case 'steering_angle':
                return self.steering_angle_correction
            case 'track_speed_ratio':
                return self.track_speed_ratio_correction
        raise ValueError(f'no correction of the control {gear.control_name!r}')

    @property
    def slip_array(self) -> tuple[float, ...]:
        """The /slip_state values (:data:`SLIP_FIELDS`); the straight, zero state if unsolved."""
        if self.slip is not None:
            return self.slip.as_tuple()
        return (0.0, 0.0, 0.0, 0.0, LARGE, 0.0, 0.0, LARGE, 0.0)
