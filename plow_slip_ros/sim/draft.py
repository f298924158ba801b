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
        for name in ('draft_noise', 'depth_noise', 'beta_noise', 'draft_height'):
            if getattr(self, name) < 0.0:
                raise SimParameterError(f'plow {name} must be >= 0')
        for name in ('draft_noise_time', 'depth_noise_time', 'beta_noise_time'):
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
