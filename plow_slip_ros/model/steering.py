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
"""Steering feed-forward that cancels the predicted slip (docs/model.md §8, beyond the paper).

- First order: the curvature correction -kappa_0 of the uncontrolled curvature kappa_0; for a
  front-steered tractor delta_s = -atan(l kappa_0) (l: wheelbase); for a crawler the belt speed
  ratio eps = -kappa_0 B/2 (yaw rate omega = 2 eps V_t / B for belts at V_t (1 +- eps)).
- Exact: the control is an unknown of the equilibrium and k = 0 is imposed
  (:meth:`SlipModel.solve` with ``feedforward=True``). The drift psi remains; holding a straight
  line over the ground needs the heading offset -psi.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from plow_slip_ros.model.equilibrium import SlipModel, SlipState
from plow_slip_ros.model.loads import HitchLoad
from plow_slip_ros.model.params import Params
from plow_slip_ros.model.running_gear import ControlName, running_gear


def first_order(params: Params, curvature: float) -> float:
    """First-order control cancelling the curvature kappa_0 [1/m] (docs/model.md §8).

    delta_s = -atan(l kappa_0) for a wheeled tractor, eps = -kappa_0 B/2 for a crawler
    (:meth:`~plow_slip_ros.model.running_gear.WheeledGear.first_order`).
    """
    return running_gear(params).first_order(curvature)


@dataclass(frozen=True)
class Feedforward:
    """The control for which the model's yaw rate is zero, and the drift left to absorb."""

    kind: ControlName       # 'steering_angle' or 'track_speed_ratio'
    value: float            # [rad] or [1]
    heading_offset: float   # -psi [rad]
    state: SlipState        # the equilibrium with the control applied (k = 0)

    @property
    def success(self) -> bool:
        """True when the inversion converged."""
        return self.state.success


def exact_feedforward(model: SlipModel, load: HitchLoad, guess: SlipState | None = None, *,
                      bias: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> Feedforward:
    """Solve for the control with k = 0 (docs/model.md §8); NaN values when it fails."""
    gear = model.gear
    state = model.solve(load, guess, feedforward=True, bias=bias)
    if not state.success:
        return Feedforward(kind=gear.control_name, value=math.nan, heading_offset=math.nan,
                           state=state)
    return Feedforward(kind=gear.control_name, value=getattr(state, gear.control_name),
                       heading_offset=-state.drift_angle, state=state)
