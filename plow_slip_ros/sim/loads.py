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
"""The plow's load on the tractor, its disturbances, and the pull of a cross slope.

:class:`Disturbances` holds the seeded series of one run (draft, depth and β noise, roll and
its rate, one value per integration step). :class:`PlowModel` turns them, the plow's depth
schedule, plow-in ramp, the soil strength at the plow and (on a three-point hitch) the plow's
own yaw γ into the :class:`PlowLoad` on the tractor:

- rigid plow (force at K): (F_x, F_y) = :meth:`~plow_slip_ros.sim.draft.Plow.force`,
  M_z = x_K·F_y − y_K·F_x;
- three-point hitch (force at the virtual pivot V): (F_x, F_y) = R(γ)·(−D, b·D/|a|)
  (:meth:`~plow_slip_ros.sim.draft.ThreePointHitch.force`), M_z = x_V·F_y − y_V·F_x;

with the draft D = F_i·(A + B·S + C·S²)·W·T·g·(1 + n_D), g the soil strength factor at K.
On a cross slope the lateral part of gravity, −m·g·sin(slope) along −y of ``odom``, adds
(F_s·sin θ, F_s·cos θ) at C (no moment), F_s = −m·g·sin(slope) (:meth:`PlowModel.external`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from plow_slip_ros.sim.draft import Hitch, Plow, ThreePointHitch, hitch_torque
from plow_slip_ros.sim.noise import lowpass_noise
from plow_slip_ros.sim.plant import GRAVITY
from plow_slip_ros.sim.soil import StrengthField


@dataclass(frozen=True)
class Disturbances:
    """The seeded disturbance series of one run, one sample per integration step.

    Attributes:
        draft: 1 + n_D, the multiplicative draft noise (slow and fast parts) [-].
        depth: 1 + n_T, the multiplicative depth variation [-].
        beta: Deviation of β from its set value [rad].
        roll: Roll α [rad] (mean, noise and cross slope).
        roll_rate: dα/dt [rad/s] (central differences).
    """

    draft: np.ndarray
    depth: np.ndarray
    beta: np.ndarray
    roll: np.ndarray
    roll_rate: np.ndarray

    @classmethod
    def draw(cls, plow: Plow, roll: float, roll_noise: float, cross_slope: float,
             rng: dict[str, np.random.Generator], n: int, dt: float) -> Disturbances:
        """Draw the n-sample series of a run from its named streams.

        Args:
            plow: Noise levels and correlation times of the draft, depth and β.
            roll: Mean roll [rad].
            roll_noise: Std of the roll (second-order low-pass, 1 s) [rad].
            cross_slope: Added to the roll [rad].
            rng: The run's generators (:func:`~plow_slip_ros.sim.noise.streams`).
            n: Number of samples.
            dt: Sample period [s].
        """
        draft = 1.0 + lowpass_noise(rng['draft'], n, dt, plow.draft_noise,
                                    plow.draft_noise_time)
        if plow.draft_noise_fast > 0.0:
            draft = draft + lowpass_noise(rng['draft_fast'], n, dt, plow.draft_noise_fast,
                                          plow.draft_noise_fast_time)
        depth = 1.0 + lowpass_noise(rng['depth'], n, dt, plow.depth_noise,
                                    plow.depth_noise_time)
        beta = lowpass_noise(rng['beta'], n, dt, plow.beta_noise, plow.beta_noise_time)
        # One extra roll sample so that every used roll rate is a central difference.
        series = roll + lowpass_noise(rng['roll'], n + 1, dt, roll_noise, 1.0, order=2)
        if cross_slope != 0.0:
            series = series + cross_slope
        rate = np.gradient(series, dt)[:n]
        return cls(draft, depth, beta, series, rate)


@dataclass(frozen=True)
class PlowLoad:
    """The plow's load on the tractor at one instant (``base_link``).

    Attributes:
        fx: F_x [N] (negative: the draft pulls back).
        fy: F_y [N].
        moment: M_z about C [N·m].
        depth: Working depth relative to the set depth (ramp, schedule, variation) [-].
        pull: The draft D along the plow's own axis [N] (the force's magnitude scale).
        side: The plow's own lateral force s·(1 − r_o)·D·tan β [N] before the hitch
            (a rigid plow passes it on; the three-point hitch replaces it by b·D/|a|).
    """

    fx: float
    fy: float
    moment: float
    depth: float
    pull: float
    side: float

    @property
    def draft(self) -> float:
        """−F_x [N]: the longitudinal pull on the tractor (load transfer, truth)."""
        return -self.fx


class PlowModel:
    """The plow on its hitch: its load on the tractor and the yaw γ of a swaying plow.

    Args:
        plow: The plow.
        hitch: Where the wrench sensor sits.
        linkage: The three-point hitch the plow yaws on (None: rigid, force at K).
        strength: Soil strength factor along the field (None: uniform).
        disturbances: The run's noise series.
    """

    def __init__(self, plow: Plow, hitch: Hitch, linkage: ThreePointHitch | None,
                 strength: StrengthField | None, disturbances: Disturbances) -> None:
        """Keep the parts; nothing is computed yet."""
        self.plow = plow
        self.hitch = hitch
        self.linkage = linkage
        self.strength = strength
        self.noise = disturbances
        self.lowering = plow.lowering_time > 0.0

    def load(self, k: int, x: float, heading: float, speed: float, t: float,
             yaw: float) -> PlowLoad:
        """The load at step k with C at ``odom`` x and heading θ, speed u, time t, yaw γ.

        Args:
            k: Integration step (index of the noise series).
            x: ``odom`` x of C [m] (depth schedule, soil strength at K).
            heading: θ [rad].
            speed: u [m/s] (ASAE speed term).
            t: Time [s] of the plow-in ramp (< 0: the plow is still lifted).
            yaw: γ of the plow on its hitch [rad] (unused on a rigid plow).
        """
        plow, n = self.plow, self.noise
        if not self.lowering and self.linkage is None and self.strength is None:
            # position: the plow's depth schedule along the field (the draft-step scenario)
            fx, fy = plow.force(speed, n.draft[k], n.depth[k], n.beta[k], position=x)
            return PlowLoad(fx, fy, plow.x * fy - plow.y * fx,
                            n.depth[k] * plow.depth_schedule(x), -fx, fy)
        depth = n.depth[k] * plow.lowering_factor(t) if self.lowering else n.depth[k]
        gain = n.draft[k]
        if self.strength is not None:
            kx, ky = self.plow_point(yaw)
            gain = gain * self.strength.factor_at(x + math.cos(heading) * kx
                                                  - math.sin(heading) * ky)
        fx, fy = plow.force(speed, gain, depth, n.beta[k], position=x)
        depth = depth * plow.depth_schedule(x)
        return self.on_tractor(-fx, fy, yaw, depth)

    def on_tractor(self, pull: float, side: float, yaw: float, depth: float = 1.0) -> PlowLoad:
        """The load on the tractor of a plow pulling with D = ``pull`` and ``side`` at γ."""
        link = self.linkage
        if link is None:
            fx, fy = -pull, side
            return PlowLoad(fx, fy, self.plow.x * fy - self.plow.y * fx, depth, pull, side)
        fx, fy = link.force(self.plow, pull, yaw)
        return PlowLoad(fx, fy, link.pivot_x * fy - link.pivot_y * fx, depth, pull, side)

    def side_ratio(self, beta_offset: float) -> float:
        """The plow's own lateral force per unit pull, s·(1 − r_o)·tan(β + Δβ) [-]."""
        plow = self.plow
        return (plow.side_sign * (1.0 - plow.landside_fraction)
                * math.tan(plow.beta + beta_offset))

    def plow_point(self, yaw: float) -> tuple[float, float]:
        """K in ``base_link`` [m] at the plow's yaw γ."""
        if self.linkage is None:
            return self.plow.x, self.plow.y
        return self.linkage.plow_point(self.plow, yaw)

    def hitch_torque(self, fx: float, fy: float) -> float:
        """T_z about the hitch sensor [N·m] of the force (F_x, F_y) at K or at the pivot V."""
        link, hitch = self.linkage, self.hitch
        if link is None:
            return hitch_torque(self.plow, hitch, fx, fy)
        return (link.pivot_x - hitch.x) * fy - (link.pivot_y - hitch.y) * fx

    def yaw_rate(self, k: int, yaw: float, u: float, v: float, w: float) -> float:
        """γ̇ [rad/s] of the plow on its hitch (0 on a rigid plow)."""
        link = self.linkage
        if link is None:
            return 0.0
        return link.yaw_rate(self.plow, yaw, u, v, w,
                             link.side_slip(self.plow, float(self.noise.beta[k])))

    def advance_yaw(self, k: int, yaw: float, depth: float, u: float, v: float, w: float,
                    dt: float) -> float:
        """γ after dt by Euler (the plow yaws once it is in the ground, within its stops)."""
        link = self.linkage
        if link is None or depth <= 0.0:
            return yaw
        limit = link.yaw_limit
        return min(max(yaw + dt * self.yaw_rate(k, yaw, u, v, w), -limit), limit)


def slope_pull(mass: float, cross_slope: float) -> float:
    """F_s = −m·g·sin(slope) [N]: the lateral part of gravity along −y of ``odom``."""
    return -mass * GRAVITY * math.sin(cross_slope)


def external(load: PlowLoad, heading: float, slope_force: float) -> tuple[float, float, float]:
    """Plow plus the lateral part of gravity on a cross slope (at C: no moment) [N, N·m]."""
    if slope_force == 0.0:
        return load.fx, load.fy, load.moment
    return (load.fx + slope_force * math.sin(heading), load.fy + slope_force * math.cos(heading),
            load.moment)
