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
"""What a solved slip state shows: the finite slip record, the markers and the predicted path.

- :func:`slip_record`: delta, nu, k, kappa, rho = 1/kappa, psi, the pole O = (-nu/k, -delta/k)
  and the traction margin, with rho and the pole clipped to +-:data:`LARGE` (straight motion);
- :func:`marker_data`: the hitch force at K, the pole, C's turn circle (centre
  (-nu/k, (1 - delta)/k), radius 1/|kappa|) and each side's friction resultant at its
  patches' centroid;
- :func:`path_record`: the path of C over the horizon if the current control were held
  (docs/model.md §7), from the odometry pose.
"""
from __future__ import annotations

import math
import weakref

import numpy as np

from plow_slip_ros.model import HitchLoad, SlipModel, SlipState
from plow_slip_ros.model.trajectory import Pose2D, predict_path
from plow_slip_ros.pipeline.correction import clip
from plow_slip_ros.pipeline.records import LARGE, MarkerData, PathRecord, SideForce, SlipRecord


def ratio(num: float, den: float) -> float:
    """num/den clipped to +-LARGE; +-LARGE (sign of num, + for 0) when den = 0."""
    if den == 0.0:
        return LARGE if num == 0.0 else math.copysign(LARGE, num)
    return clip(num / den, LARGE)


def slip_record(state: SlipState) -> SlipRecord:
    """The finite record of a converged state for ~/slip_state."""
    delta, nu, k = state.longitudinal_slip, state.lateral_slip, state.yaw_rate_per_speed
    kappa = state.curvature
    return SlipRecord(delta=delta, nu=nu, k=k, kappa=kappa, rho=ratio(1.0, kappa),
                      psi=state.drift_angle,
                      pole_x=0.0 if (k == 0.0 and nu == 0.0) else ratio(-nu, k),
                      pole_y=ratio(-delta, k), traction_margin=state.traction_margin)


def marker_data(model: SlipModel, state: SlipState, load: HitchLoad,
                offset: tuple[float, float] = (0.0, 0.0)) -> MarkerData:
    """Marker content of a converged state, in base_link.

    The model's points are C-relative; ``offset`` is C's position in base_link
    (``tractor.cog``), added to every point: p_B = p_C + cog.
    """
    ox, oy = float(offset[0]), float(offset[1])

    def shift(x: float, y: float) -> tuple[float, float]:   # exact (no -0.0 + 0.0) at 0, 0
        return (x, y) if (ox, oy) == (0.0, 0.0) else (x + ox, y + oy)

    delta, nu, k = state.longitudinal_slip, state.lateral_slip, state.yaw_rate_per_speed
    pole = state.pole
    if pole is not None and max(abs(pole[0]), abs(pole[1])) >= LARGE:
        pole = None
    if pole is not None:
        pole = shift(*pole)
    centre = None
    radius = LARGE
    if k != 0.0 and abs(1.0 / state.curvature) < LARGE:
        centre = shift(-nu / k, (1.0 - delta) / k)
        radius = abs(1.0 / state.curvature)
    fr = model.friction({'delta': delta, 'nu': nu, 'k': k})
    sides = []
    for side, mask, cx, cy in _sides(model):
        sx, sy = shift(cx, cy)
        sides.append(SideForce(side, sx, sy,
                               float(np.sum(fr.patch_fx[mask])),
                               float(np.sum(fr.patch_fy[mask]))))
    return MarkerData(hitch_point=shift(*load.point), hitch_force=load.force, pole=pole,
                      turn_centre=centre, turn_radius=radius, side_forces=tuple(sides))


#: :func:`_sides` of each model (its patches do not change).
_SIDES: weakref.WeakKeyDictionary[SlipModel, tuple] = weakref.WeakKeyDictionary()


def _sides(model: SlipModel) -> tuple[tuple[str, np.ndarray, float, float], ...]:
    """(side, its patches' mask, their centroid x, y) of the left, then the right side.

    The centroid is C-relative: the mean of the side's patch centres. Kept per model.
    """
    sides = _SIDES.get(model)
    if sides is None:
        p = model.patches
        sides = []
        for side, sign in (('left', 1.0), ('right', -1.0)):
            mask = p.side_sign == sign
            sides.append((side, mask, float(np.mean(p.center_x[mask])),
                          float(np.mean(p.center_y[mask]))))
        sides = _SIDES[model] = tuple(sides)
    return sides


def path_record(state: SlipState, pose: Pose2D, horizon: float, spacing: float) -> PathRecord:
    """Predicted path of C from C's ``pose`` over ``horizon`` [m] every ``spacing`` [m].

    ``pose`` is C's pose in odom (the odometry of base_link moved to C,
    :meth:`SlipProcessor.odom_at_cog`): the path is C's, in odom.
    """
    p = predict_path(state, pose, horizon, spacing)
    return PathRecord(p.s, p.x, p.y, p.theta)
