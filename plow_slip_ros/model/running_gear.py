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
"""The running gear: what the control of each tractor kind is and what it does (docs/model.md §8).

One small frozen class per kind answers every question that depends on the kind, so no other
code branches on ``tractor.kind``:

- wheeled (front axle steered): the control is the front steering angle delta_s [rad]. Without
  slip the tractor turns about the rear axle, kappa = tan(delta_s) / l (l: wheelbase); the
  first-order inverse of a curvature correction kappa is delta_s = -atan(l kappa).
- tracked (caterpillar): the control is the belt speed ratio eps [1], right belt at
  V_t (1 + eps), left at V_t (1 - eps). Without slip the yaw rate is omega = 2 eps V_t / B
  (B: gauge), kappa = 2 eps / B; the first-order inverse is eps = -kappa B / 2.

The equilibrium solver names the control unknown ``'steer'`` or ``'track'``
(:class:`~plow_slip_ros.model.equilibrium.SlipModel`), and :meth:`SlipModel.solve` takes it as
the keyword ``steering_angle`` or ``track_speed_ratio``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar, Literal

from plow_slip_ros.model.params import Params, TractorKind

ControlName = Literal['steering_angle', 'track_speed_ratio']
Unknown = Literal['steer', 'track']


@dataclass(frozen=True)
class WheeledGear:
    """Four wheels, the front axle steered by delta_s [rad] (+ left)."""

    wheelbase: float                                # l [m]
    kind: ClassVar[TractorKind] = 'wheeled'
    control_name: ClassVar[ControlName] = 'steering_angle'
    unknown: ClassVar[Unknown] = 'steer'

    def control_of(self, params: Params) -> float:
        """The control parameter of ``params``: ``control.steering_angle`` [rad]."""
        return params.control.steering_angle

    def kinematic_curvature(self, control: float) -> float:
        """No-slip curvature kappa = tan(delta_s) / l [1/m] of the steering angle [rad]."""
        return math.tan(control) / self.wheelbase

    def first_order(self, curvature: float) -> float:
        """Steering angle delta_s = -atan(l kappa) [rad] cancelling the curvature kappa [1/m].

        The first-order inverse of :meth:`kinematic_curvature`: the angle whose no-slip
        curvature is -kappa (docs/model.md §8).
        """
        return -math.atan(self.wheelbase * curvature)

    def solve_kwargs(self, value: float) -> dict[str, float]:
        """The keyword of :meth:`SlipModel.solve` that applies the control ``value`` [rad]."""
        return {'steering_angle': value}

    def fixed_controls(self, value: float) -> dict[str, float]:
        """The solver's controls {'steer': delta_s [rad], 'track': 0} with ``value`` applied."""
        return {'steer': value, 'track': 0.0}


@dataclass(frozen=True)
class TrackedGear:
    """Two belts at V_t (1 +- eps), eps [1] the belt speed ratio (+ turns left)."""

    gauge: float                                    # B [m]
    kind: ClassVar[TractorKind] = 'tracked'
    control_name: ClassVar[ControlName] = 'track_speed_ratio'
    unknown: ClassVar[Unknown] = 'track'

    def control_of(self, params: Params) -> float:
        """The control parameter of ``params``: ``control.track_speed_ratio`` [1]."""
        return params.control.track_speed_ratio

    def kinematic_curvature(self, control: float) -> float:
        """No-slip curvature kappa = 2 eps / B [1/m] of the belt speed ratio eps [1]."""
        return 2.0 * control / self.gauge

    def first_order(self, curvature: float) -> float:
        """Belt speed ratio eps = -kappa B / 2 [1] cancelling the curvature kappa [1/m].

        The inverse of :meth:`kinematic_curvature` at -kappa (docs/model.md §8).
        """
        return -curvature * self.gauge / 2.0

    def solve_kwargs(self, value: float) -> dict[str, float]:
        """The keyword of :meth:`SlipModel.solve` that applies the control ``value`` [1]."""
        return {'track_speed_ratio': value}

    def fixed_controls(self, value: float) -> dict[str, float]:
        """The solver's controls {'steer': 0, 'track': eps [1]} with ``value`` applied."""
        return {'steer': 0.0, 'track': value}


RunningGear = WheeledGear | TrackedGear


def running_gear(params: Params) -> RunningGear:
    """The running gear of ``params.tractor.kind`` with its geometry (wheelbase or gauge)."""
    if params.tractor.kind == 'wheeled':
        return WheeledGear(params.wheels.wheelbase)
    return TrackedGear(params.tractor.gauge)
