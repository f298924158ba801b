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
"""The rigid body's state and one Heun (RK2) step of its equations of motion.

With the contact forces (C_x, C_y, C_z) of the running gear (:meth:`Plant.contact`) and the
external load (E_x, E_y, E_z) of the plow and the slope, the body accelerations are

    u̇ = (C_x + E_x)/m + v·ω      v̇ = (C_y + E_y)/m − u·ω      ω̇ = (C_z + E_z)/I_z

and the pose moves with ẋ = u·cos θ − v·sin θ, ẏ = u·sin θ + v·cos θ, θ̇ = ω. Heun's step of
length h: predictor z₂ = z + h·ż(z), corrector z' = z + h/2·(ż(z) + ż(z₂)), with the contact
frame and the external load held over the step. With a relaxation length the patches'
lagged lateral slip v'_y is integrated alongside, dv'_y/dt = (u/σ)·(v_y − v'_y).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from plow_slip_ros.sim.plant import ContactFrame, Plant


@dataclass(frozen=True)
class Body:
    """Pose of C in ``odom`` and body velocities in ``base_link``.

    Attributes:
        x: [m].
        y: [m].
        heading: θ [rad].
        u: Forward velocity [m/s].
        v: Lateral velocity (left) [m/s].
        w: Yaw rate ω [rad/s].
    """

    x: float
    y: float
    heading: float
    u: float
    v: float
    w: float


@dataclass(frozen=True)
class Rates:
    """The body accelerations at one state and the contact forces behind them.

    Attributes:
        du: u̇ [m/s²].
        dv: v̇ [m/s²].
        dw: ω̇ [rad/s²].
        contact_x: C_x [N].
        contact_y: C_y [N].
        contact_z: C_z, the contact moment about C [N·m].
    """

    du: float
    dv: float
    dw: float
    contact_x: float
    contact_y: float
    contact_z: float


class RigidBody:
    """The equations of motion of the tractor on its contact.

    Args:
        plant: The contact model.
        dt: Step h [s].
    """

    def __init__(self, plant: Plant, dt: float) -> None:
        """Keep the mass, the yaw inertia and whether the tyres relax."""
        self.plant = plant
        self.dt = dt
        self.mass = plant.vehicle.mass
        self.inertia = plant.vehicle.yaw_inertia
        self.relax = plant.vehicle.relaxation_length > 0.0

    def frame(self, x: float, y: float, heading: float, roll: float, draft: float,
              steering: float, track_speed: float, speed_ratio: float) -> ContactFrame:
        """The plant's contact frame, by :class:`~plow_slip_ros.sim.plant.Plant`."""
        return self.plant.frame(x, y, heading, roll, draft, steering, track_speed, speed_ratio)

    def initial_lag(self, frame: ContactFrame, u: float, v: float, w: float) -> Any:
        """The lagged lateral slip of every patch at rest on its kinematic value (or None)."""
        return frame.patch_lateral @ np.array((u, v, w)) if self.relax else None

    def forces(self, frame: ContactFrame, u: float, v: float, w: float,
               lag: Any) -> tuple[float, float, float]:
        """The contact resultants (C_x, C_y, C_z) at (u, v, ω), lagged slip if any."""
        contact = self.plant.contact
        return contact(frame, u, v, w) if lag is None else contact(frame, u, v, w, lag)

    def rates(self, frame: ContactFrame, body: Body, ext: tuple[float, float, float],
              lag: Any) -> Rates:
        """The accelerations of the module docstring at ``body``."""
        u, v, w = body.u, body.v, body.w
        cx, cy, cm = self.forces(frame, u, v, w, lag)
        ex, ey, em = ext
        return Rates((cx + ex) / self.mass + v * w, (cy + ey) / self.mass - u * w,
                     (cm + em) / self.inertia, cx, cy, cm)

    def corrector(self, frame: ContactFrame, rate: float, lag: Any, u: float, v: float,
                  w: float, u2: float, v2: float, w2: float) -> tuple[float, float, float, Any]:
        """Heun's corrector of the contact at the predicted velocities (u2, v2, w2).

        With relaxation the patches' lagged lateral slip is integrated alongside,
        d(lag)/dt = rate (s_kinematic - lag); returns the forces and the new lag.
        """
        if not self.relax:
            return (*self.plant.contact(frame, u2, v2, w2), lag)
        dt = self.dt
        dl1 = rate * (frame.patch_lateral @ np.array((u, v, w)) - lag)
        lag2 = lag + dt * dl1
        cx, cy, cm = self.forces(frame, u2, v2, w2, lag2)
        lag = lag + 0.5 * dt * (dl1 + rate * (frame.patch_lateral @ np.array((u2, v2, w2))
                                              - lag2))
        return cx, cy, cm, lag

    def step(self, frame: ContactFrame, body: Body, rates: Rates,
             ext: tuple[float, float, float], lag: Any,
             move: bool = True) -> tuple[Body, Any]:
        """One Heun step from ``body`` (its ``rates`` known); ``move=False`` holds the pose.

        Returns:
            The new body state and the new lagged slip.
        """
        dt, mass, inertia = self.dt, self.mass, self.inertia
        u, v, w = body.u, body.v, body.w
        du1, dv1, dw1 = rates.du, rates.dv, rates.dw
        u2, v2, w2 = u + dt * du1, v + dt * dv1, w + dt * dw1
        rate = self.plant.relaxation_rate(u) if self.relax else 0.0
        cx, cy, cm, lag = self.corrector(frame, rate, lag, u, v, w, u2, v2, w2)
        ex, ey, em = ext
        x, y, th = body.x, body.y, body.heading
        if move:
            cth, sth = math.cos(th), math.sin(th)
            dx1, dy1 = u * cth - v * sth, u * sth + v * cth
            th2 = th + dt * w
            cth2, sth2 = math.cos(th2), math.sin(th2)
            x += 0.5 * dt * (dx1 + u2 * cth2 - v2 * sth2)
            y += 0.5 * dt * (dy1 + u2 * sth2 + v2 * cth2)
            th += 0.5 * dt * (w + w2)
        u += 0.5 * dt * (du1 + (cx + ex) / mass + v2 * w2)
        v += 0.5 * dt * (dv1 + (cy + ey) / mass - u2 * w2)
        w += 0.5 * dt * (dw1 + (cm + em) / inertia)
        return Body(x, y, th, u, v, w), lag

    def advance(self, frame: ContactFrame, body: Body, rates: Rates,
                ext: tuple[float, float, float], lag: Any, count: int,
                move: bool = True) -> tuple[Body, Any]:
        """``count`` Heun steps from ``body`` (its ``rates`` known) on the held frame.

        :meth:`step`, then :meth:`rates` at the new state for the next step.
        """
        for i in range(count):
            if i > 0:
                rates = self.rates(frame, body, ext, lag)
            body, lag = self.step(frame, body, rates, ext, lag, move)
        return body, lag
