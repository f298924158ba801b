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
"""Plow draft (ASAE D497) and the force the plow exerts on the tractor.

The mean horizontal draft follows the ASAE D497 form for tillage implements:

    D = F_i·(A + B·S + C·S²)·W·T

with the texture factor F_i (1.0 fine, 0.7 medium, 0.45 coarse soil), the ground speed S in
km/h, the working width W [m] and the depth T [cm]; D in N. Moldboard plow: A = 652, B = 0,
C = 5.1. The simulator multiplies D by a coloured (low-pass filtered) noise and lets the depth
wander around its set value.

The resultant P lies in the horizontal plane at the plow's centre of resistance (x_K, y_K),
tilted by β to the longitudinal axis; the landside takes R_o of its lateral part. Its
longitudinal part is the draft, P·cos β = D. Force on the tractor (docs/model.md §1):

    F_x = −P·cos β        F_y = s·(P·sin β − R_o)        R_o = r_o·P·sin β

with s = +1 for a right-turning moldboard whose furrow lies on the right, and r_o the
``landside_fraction``.

A depth schedule (:class:`DepthChange`, ``Plow.depth_changes``) sets the working depth along
the field: from ``x_start`` on (``odom`` x of C [m]) the set depth is multiplied by
``factor``, blended linearly over ``transition`` metres, like a
:class:`~plow_slip_ros.sim.soil.SoilChange`. It acts through the ``position`` argument of
:meth:`Plow.force`; without a position (or without changes) the set depth holds.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from plow_slip_ros.sim.errors import SimParameterError

#: ASAE D497 coefficients (A [N/(m·cm)], B [N·h/(km·m·cm)], C [N·h²/(km²·m·cm)]).
ASAE_MOLDBOARD = (652.0, 0.0, 5.1)
#: ASAE D497 texture factors F_i.
TEXTURE_FACTOR = {'fine': 1.0, 'medium': 0.7, 'coarse': 0.45}


def asae_draft(speed: float, width: float, depth_cm: float, texture_factor: float,
               coefficients: tuple[float, float, float] = ASAE_MOLDBOARD) -> float:
    """Mean horizontal draft D = F_i·(A + B·S + C·S²)·W·T [N].

    Args:
        speed: Ground speed [m/s] (converted to S in km/h).
        width: Working width W [m].
        depth_cm: Working depth T [cm].
        texture_factor: F_i [-].
        coefficients: (A, B, C) of the implement.

    Returns:
        The draft D [N] (>= 0).
    """
    a, b, c = coefficients
    s = 3.6 * max(speed, 0.0)
    return texture_factor * (a + b * s + c * s * s) * width * depth_cm


@dataclass(frozen=True)
class DepthChange:
    """From ``x_start`` on (``odom`` x of C [m]) the set depth is ``factor`` times the base.

    Attributes:
        x_start: Where the change starts [m].
        factor: Set depth after the change relative to :attr:`Plow.depth` [-] (e.g. 1.4).
        transition: Length over which the depth blends linearly [m] (0: a step).
    """

    x_start: float
    factor: float
    transition: float = 1.0

    def __post_init__(self) -> None:
        """Check the ranges."""
        if not (math.isfinite(self.x_start) and self.factor > 0.0 and self.transition >= 0.0):
            raise SimParameterError('depth change needs a finite x_start, factor > 0 and '
                                    'transition >= 0 m')


@dataclass(frozen=True)
class Plow:
    """A mounted moldboard plow.

    Attributes:
        width: Working width W [m] (bodies × body width).
        depth: Set working depth T [m] (converted to cm for ASAE D497).
        texture_factor: ASAE D497 F_i [-].
        x: Centre of resistance K, x in ``base_link`` [m] (behind C: negative).
        y: Centre of resistance K, y in ``base_link`` [m] (furrow on the right: negative).
        beta: Angle β of the resultant to the longitudinal axis [rad].
        landside_fraction: r_o = R_o/(P·sin β) [-]; 1 cancels the lateral force.
        moldboard: ``'right'`` (s = +1, furrow on the right) or ``'left'`` (s = −1).
        draft_noise: Std of the multiplicative draft noise [-].
        draft_noise_time: Correlation time of the draft noise [s].
        depth_noise: Std of the relative depth variation [-].
        depth_noise_time: Correlation time of the depth variation [s].
        beta_noise: Std of the variation of β [rad].
        beta_noise_time: Correlation time of the variation of β [s].
        draft_height: Height of the line of draft above the ground at the tractor [m]; it
            transfers load from the front to the rear axle (wheeled tractors).
        coefficients: ASAE D497 (A, B, C).
        depth_changes: Changes of the set depth along the field, ordered in ``x_start``.
        draft_noise_fast: Std of a second, fast multiplicative draft noise [-] (0: none).
            Field records of moldboard plow draft show a CV of 10-20 % with content up to
            about 5 Hz from soil failure cycles and clods (issue 9; typical value, assumed).
        draft_noise_fast_time: Its correlation time [s]; 1/(2π·0.032 s) = a 5 Hz corner.
        lowering_time: Plow-in at the headland: the depth ramps linearly from 0 at t = 0 to
            the set depth at t = ``lowering_time`` [s] (0: in work from the start). A hitch
            control lowers a mounted plow into work in about 2-3 s (issue 9; typical value,
            assumed).
    """

    width: float
    depth: float
    texture_factor: float
    x: float
    y: float
    beta: float = math.radians(20.0)
    landside_fraction: float = 0.8
    moldboard: Literal['right', 'left'] = 'right'
    draft_noise: float = 0.07
    draft_noise_time: float = 0.4
    depth_noise: float = 0.03
    depth_noise_time: float = 3.0
    beta_noise: float = math.radians(1.0)
    beta_noise_time: float = 1.0
    draft_height: float = 0.0
    coefficients: tuple[float, float, float] = ASAE_MOLDBOARD
    depth_changes: tuple[DepthChange, ...] = ()
    draft_noise_fast: float = 0.0
    draft_noise_fast_time: float = 0.032
    lowering_time: float = 0.0

    def __post_init__(self) -> None:
        """Check the physical ranges."""
        if self.width <= 0.0 or self.depth <= 0.0:
            raise SimParameterError('plow width and depth must be > 0 m')
        if self.texture_factor <= 0.0:
            raise SimParameterError('texture factor must be > 0')
        if not 0.0 <= self.beta < math.pi / 2:
            raise SimParameterError(f'plow beta must be in [0, pi/2) rad, got {self.beta}')
        if not 0.0 <= self.landside_fraction <= 1.0:
            raise SimParameterError('landside fraction must be in [0, 1]')
        if self.moldboard not in ('right', 'left'):
            raise SimParameterError("moldboard must be 'right' or 'left'")
        for name in ('draft_noise', 'depth_noise', 'beta_noise', 'draft_height',
                     'draft_noise_fast', 'lowering_time'):
            if getattr(self, name) < 0.0:
                raise SimParameterError(f'plow {name} must be >= 0')
        for name in ('draft_noise_time', 'depth_noise_time', 'beta_noise_time',
                     'draft_noise_fast_time'):
            if getattr(self, name) <= 0.0:
                raise SimParameterError(f'plow {name} must be > 0 s')
        end = -math.inf
        for change in self.depth_changes:
            if change.x_start < end:
                raise SimParameterError('depth changes must be ordered and must not overlap')
            end = change.x_start + change.transition

    @property
    def side_sign(self) -> float:
        """Sign s: +1 for a right-turning moldboard (plow pushed to the left), else −1."""
        return 1.0 if self.moldboard == 'right' else -1.0

    def mean_draft(self, speed: float) -> float:
        """ASAE D497 draft [N] at the set depth and ground speed [m/s]."""
        return asae_draft(speed, self.width, 100.0 * self.depth, self.texture_factor,
                          self.coefficients)

    def lowering_factor(self, t: float) -> float:
        """Depth relative to the set depth during the plow-in at time t [s]: clip(t/T_l, 0, 1)."""
        if self.lowering_time <= 0.0:
            return 1.0
        return min(max(t / self.lowering_time, 0.0), 1.0)

    def depth_schedule(self, position: float) -> float:
        """Set depth at ``odom`` x = ``position`` [m] relative to :attr:`depth` [-]."""
        factor = 1.0
        for change in self.depth_changes:
            if change.transition > 0.0:
                blend = min(max((position - change.x_start) / change.transition, 0.0), 1.0)
            else:
                blend = 1.0 if position >= change.x_start else 0.0
            factor += blend * (change.factor - factor)
        return factor

    def force(self, speed: float, draft_factor: float, depth_factor: float,
              beta_offset: float, position: float | None = None) -> tuple[float, float]:
        """Force (F_x, F_y) [N] of the plow on the tractor, in ``base_link``.

        Args:
            speed: Ground speed [m/s].
            draft_factor: Multiplier 1 + n_D of the draft (coloured noise).
            depth_factor: Multiplier 1 + n_T of the set depth.
            beta_offset: Deviation of β from its set value [rad].
            position: ``odom`` x of C [m] for the depth schedule (None: the set depth).

        Returns:
            (F_x, F_y) = (−P·cos β, s·(1 − r_o)·P·sin β) with P·cos β = D.
        """
        if position is not None and self.depth_changes:
            depth_factor = depth_factor * self.depth_schedule(position)
        draft = (asae_draft(speed, self.width, 100.0 * self.depth * depth_factor,
                            self.texture_factor, self.coefficients)
                 * max(draft_factor, 0.0))
        beta = self.beta + beta_offset
        lateral = self.side_sign * (1.0 - self.landside_fraction) * draft * math.tan(beta)
        return -draft, lateral


@dataclass(frozen=True)
class Hitch:
    """The hitch point where the wrench sensor sits, in ``base_link`` [m]."""

    x: float
    y: float = 0.0


def hitch_torque(plow: Plow, hitch: Hitch, force_x: float, force_y: float) -> float:
    """Torque T_z [N·m] about the hitch point of the plow force applied at K.

    T_z = (x_K − x_h)·F_y − (y_K − y_h)·F_x, i.e. (r_K − r_h) × F.
    """
    return (plow.x - hitch.x) * force_y - (plow.y - hitch.y) * force_x


@dataclass(frozen=True)
class ThreePointHitch:
    """A plow on a three-point hitch free to yaw about the lower links' virtual pivot.

    The lower links meet (in plan view) at the virtual hitch point V = (x_V, y_V) in
    ``base_link``; the plow yaws about V by γ relative to the tractor (a trailer-like degree
    of freedom, its yaw inertia neglected). With (a, b) = (x_K − x_V, y_K − y_V) the centre
    of resistance K relative to V in the plow's frame (a < 0), the soil acts on the plow with
    the draft D along the plow's axis and a lateral force; the moment balance about V

        a·F_y' + b·D = 0   →   F_y' = b·D/|a|

    puts the resultant on the line V→K (links are two-force members). The lateral force is
    the moldboard's s·(1 − r_o)·D·tan β minus the soil's resistance to a side slip β_p of K
    (landside and moldboard bottom), k·D·β_p, so

        β_p = (s·(1 − r_o)·tan β − b/|a|) / k

    and K moves with that side slip: v_K,lat = v_V,lat + ω_p·a = u_V·β_p, so the plow's yaw
    rate is ω_p = (u_V·β_p − v_V,lat)/a and γ̇ = ω_p − ω (velocities of V in the plow frame).
    The force on the tractor acts at V: (F_x, F_y) = R(γ)·(−D, F_y').

    Attributes:
        pivot_x: x_V [m]; a virtual hitch point some 1.5-2 m ahead of the lower-link hitch
            points (converging links) is usual for plowing (typical value, assumed).
        pivot_y: y_V [m].
        side_stiffness: k, lateral soil resistance of the plow per radian of side slip,
            relative to its draft [1/rad] (typical value, assumed).
        yaw_limit: |γ| limit of the sway stops [rad].
    """

    pivot_x: float
    pivot_y: float = 0.0
    side_stiffness: float = 4.0
    yaw_limit: float = 0.1

    def __post_init__(self) -> None:
        """Check the ranges."""
        if not (math.isfinite(self.pivot_x) and math.isfinite(self.pivot_y)):
            raise SimParameterError('virtual hitch point must be finite')
        if self.side_stiffness <= 0.0 or not 0.0 < self.yaw_limit < 0.5:
            raise SimParameterError('hitch side stiffness must be > 0 and yaw limit in '
                                    '(0, 0.5) rad')

    def arm(self, plow: Plow) -> tuple[float, float]:
        """(a, b) = K − V [m] at γ = 0.

        Raises:
            SimParameterError: K is not at least 0.5 m behind V.
        """
        a, b = plow.x - self.pivot_x, plow.y - self.pivot_y
        if a > -0.5:
            raise SimParameterError('the plow must lie at least 0.5 m behind the virtual '
                                    'hitch point')
        return a, b

    def side_slip(self, plow: Plow, beta_offset: float) -> float:
        """β_p = (s·(1 − r_o)·tan β − b/|a|)/k [rad]."""
        a, b = self.arm(plow)
        design = (plow.side_sign * (1.0 - plow.landside_fraction)
                  * math.tan(plow.beta + beta_offset))
        return (design - b / abs(a)) / self.side_stiffness

    def force(self, plow: Plow, draft: float, yaw: float) -> tuple[float, float]:
        """Force (F_x, F_y) [N] on the tractor at V in ``base_link``: R(γ)·(−D, b·D/|a|)."""
        a, b = self.arm(plow)
        lateral = draft * b / abs(a)
        c, s = math.cos(yaw), math.sin(yaw)
        return -c * draft - s * lateral, -s * draft + c * lateral

    def yaw_rate(self, plow: Plow, yaw: float, u: float, v: float, w: float,
                 side_slip: float) -> float:
        """γ̇ = ω_p − ω [rad/s] with ω_p = (u_V·β_p − v_V,lat)/a."""
        a, _ = self.arm(plow)
        vx, vy = u - w * self.pivot_y, v + w * self.pivot_x
        c, s = math.cos(yaw), math.sin(yaw)
        return ((c * vx + s * vy) * side_slip - (-s * vx + c * vy)) / a - w

    def plow_point(self, plow: Plow, yaw: float) -> tuple[float, float]:
        """K in ``base_link`` [m] at plow yaw γ: V + R(γ)·(a, b)."""
        a, b = self.arm(plow)
        c, s = math.cos(yaw), math.sin(yaw)
        return self.pivot_x + c * a - s * b, self.pivot_y + s * a + c * b
