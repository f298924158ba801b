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
"""The plant's true steady need: the control that holds a straight line at the present draft.

On a straight line at constant speed (ω = 0, u̇ = v̇ = 0) the force balance of the module
docstring of :mod:`~plow_slip_ros.sim.dynamics` reads, with the contact forces C of the
running gear at the control c (steering angle δ_s of a wheeled tractor, belt speed ratio ε
of a crawler) and the external load E of the plow and the slope:

    C_x(u, v, 0; c) + E_x = 0      C_y(u, v, 0; c) + E_y = 0      C_z(u, v, 0; c) + E_z = 0

With the plow on a three-point hitch its yaw γ settles too, γ̇ = ω_p − ω = 0 with ω = 0
(:meth:`~plow_slip_ros.sim.draft.ThreePointHitch.yaw_rate`), and the load E depends on γ. The
unknowns (u, v, c[, γ]) are solved by Newton's method (finite-difference Jacobian, kept
between calls while it converges: a chord method) at the present pose, roll, soil under every
contact element, soil strength and plow state, with the plow's pull held at its present value
D (the ASAE speed term is not re-evaluated at the steady speed). The tyres' relaxation has no
steady effect (the lagged slip equals the kinematic one).

The steady draft slope dc/dD, the derivative of the steady need over the draft with
the whole plow force scaled (its lateral part is proportional to D) and the load transfer
of the line of draft with it, follows from the implicit function theorem at the solution:

    dz/dD = −J⁻¹·∂r/∂D,        dc/dD = (dz/dD)_c        [rad/N] wheeled, [1/N] crawler

with the Jacobian J = ∂r/∂z (forward differences) and ∂r/∂D (central differences over
±10⁻³·D) fresh at the solution; it equals the central difference of two full solves
(c(D + ΔD) − c(D − ΔD))/(2·ΔD) to O(ΔD²) (:meth:`PlantView.steady_at`; tested).

Use: a driver with an ``observe_plant(view)`` method
(:class:`~plow_slip_ros.sim.driver.PlantObserver`) gets the :class:`PlantView` of every
50 Hz sample right before its ``command(t, measurement)``; ``Sample.plant`` carries the same
view to ``on_sample``::

    class Oracle:
        def __init__(self, base):
            self.base, self.view = base, None

        def observe_plant(self, view):
            self.view = view

        def command(self, t, m):
            return self.base.command(t, m) + self.view.steady_need()

A solve costs a few frames of the contact model (about 1-5 ms: it roughly doubles the time
of a run that asks at every sample); the draft slope costs about as much again.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from plow_slip_ros.sim.dynamics import Body
from plow_slip_ros.sim.errors import SimError
from plow_slip_ros.sim.loads import PlowLoad, PlowModel, external
from plow_slip_ros.sim.plant import Crawler, Plant

#: Convergence: largest scaled force residual (1e-6 of the weight: some 40 mN; the need then
#: is within about 1e-8 of its limit) [-].
RESIDUAL_TOLERANCE = 1.0e-6
MAX_ITERATIONS = 30
#: Finite-difference steps of the Jacobian (u, v [m/s], control, γ [rad]).
JACOBIAN_STEPS = (1.0e-6, 1.0e-6, 1.0e-7, 1.0e-7)
#: Draft step of ∂r/∂D relative to the draft, and the draft it is relative to at least [N].
DRAFT_STEP = 1.0e-3
MIN_DRAFT = 1000.0
#: Calls between refreshes of the warm start's sensitivity dz/dD (it changes slowly).
SENSITIVITY_EVERY = 25


class SteadyStateError(SimError):
    """The steady straight-line equilibrium was not found (e.g. beyond the traction limit)."""


@dataclass(frozen=True)
class SteadyState:
    """The straight-line equilibrium of the plant at one draft.

    Attributes:
        need: The control that holds the line: steering angle δ_s [rad, + left] (wheeled)
            or belt speed ratio ε [-] (crawler).
        u: Steady forward velocity [m/s].
        v: Steady lateral velocity [m/s].
        plow_yaw: Steady γ of the plow on its hitch [rad] (0 on a rigid plow).
        draft: The pull D of the plow along its axis that was held [N].
        residual: Largest scaled force residual at the solution [-].
        iterations: Newton iterations used.
    """

    need: float
    u: float
    v: float
    plow_yaw: float
    draft: float
    residual: float
    iterations: int

    @property
    def drift_angle(self) -> float:
        """Drift angle ψ = atan2(v, u) of the steady motion [rad]."""
        return math.atan2(self.v, self.u)

    def unknowns(self, n: int) -> np.ndarray:
        """(u, v, c[, γ]) as the solver's vector of n unknowns."""
        return np.array((self.u, self.v, self.need, self.plow_yaw)[:n])


class SteadySolver:
    """Solves the steady straight-line equilibrium of one run's plant (see the module).

    Between calls it keeps the last solution, its sensitivity dz/dD to the draft (renewed
    every ``SENSITIVITY_EVERY`` calls) and the Jacobian: the next call starts from the last
    solution moved by dz/dD·ΔD and iterates
    with the kept Jacobian while that converges fast (a chord method), else with a new one.

    Args:
        plant: The contact model.
        plow: The plow on its hitch.
        track_speed: V_t [m/s].
        slope_force: F_s = −m·g·sin(slope) [N].
    """

    def __init__(self, plant: Plant, plow: PlowModel, track_speed: float,
                 slope_force: float) -> None:
        """Keep the parts; the warm start and the Jacobian are empty."""
        self.plant = plant
        self.plow = plow
        self.track_speed = track_speed
        self.slope_force = slope_force
        self.tracked = isinstance(plant.vehicle, Crawler)
        self.weight = plant.vehicle.weight
        self.swaying = plow.linkage is not None
        self.n = 4 if self.swaying else 3
        self.jacobian: np.ndarray | None = None
        self.last: SteadyState | None = None
        self.sensitivity: np.ndarray | None = None
        self.calls = 0

    def residual(self, z: np.ndarray, where: tuple[float, float, float, float],
                 pull: float, beta: float, frame_cache: dict) -> np.ndarray:
        """Scaled residuals of the force balance (and γ̇·1 s) at z = (u, v, c[, γ]).

        (C_x + E_x, C_y + E_y, (C_z + E_z)/1 m)/(m·g) and, on a three-point hitch, γ̇.
        """
        x, y, heading, roll = where
        u, v, c = float(z[0]), float(z[1]), float(z[2])
        yaw = float(z[3]) if self.swaying else 0.0
        load = self.plow.on_tractor(pull, pull * self.plow.side_ratio(beta), yaw)
        key = (c, yaw, pull)
        frame = frame_cache.get(key)
        if frame is None:
            if len(frame_cache) > 16:
                frame_cache.clear()
            frame = frame_cache[key] = self.plant.frame(
                x, y, heading, roll, load.draft, 0.0 if self.tracked else c,
                self.track_speed, c if self.tracked else 0.0)
        cx, cy, cm = self.plant.contact(frame, u, v, 0.0)
        ex, ey, em = external(load, heading, self.slope_force)
        g = self.weight
        out = [(cx + ex) / g, (cy + ey) / g, (cm + em) / g]
        if self.swaying:
            link = self.plow.linkage
            out.append(link.yaw_rate(self.plow.plow, yaw, u, v, 0.0,
                                     link.side_slip(self.plow.plow, beta)))
        return np.array(out)

    def jacobian_at(self, z: np.ndarray, r0: np.ndarray, args: tuple) -> np.ndarray:
        """Forward-difference Jacobian ∂r/∂z of :meth:`residual` at z."""
        jac = np.empty((self.n, self.n))
        for i in range(self.n):
            dz = np.zeros(self.n)
            dz[i] = JACOBIAN_STEPS[i]
            jac[:, i] = (self.residual(z + dz, *args) - r0) / JACOBIAN_STEPS[i]
        return jac

    def draft_derivative(self, z: np.ndarray, r0: np.ndarray | None, args: tuple) -> np.ndarray:
        """∂r/∂D at z [1/N]: central difference (forward from r0 when r0 is given)."""
        where, pull, beta, cache = args
        h = DRAFT_STEP * max(pull, MIN_DRAFT)
        up = self.residual(z, where, pull + h, beta, cache)
        if r0 is not None:
            return (up - r0) / h
        return (up - self.residual(z, where, pull - h, beta, cache)) / (2.0 * h)

    def newton(self, z: np.ndarray, args: tuple) -> tuple[np.ndarray, np.ndarray, int]:
        """Newton-chord iterations from z: (solution, residual there, iterations).

        Raises:
            SteadyStateError: No convergence.
        """
        r = self.residual(z, *args)
        jac, fresh = self.jacobian, False
        for iteration in range(1, MAX_ITERATIONS + 1):
            norm = float(np.max(np.abs(r)))
            if norm < RESIDUAL_TOLERANCE:
                self.jacobian = jac
                return z, r, iteration - 1
            if jac is None:
                jac, fresh = self.jacobian_at(z, r, args), True
            try:
                step = np.linalg.solve(jac, -r)
            except np.linalg.LinAlgError:
                raise SteadyStateError(f'no steady straight motion at a draft of '
                                       f'{args[1]:.0f} N (singular Jacobian)') from None
            for _ in range(6):             # halve the step while the residual grows
                z_new = z + step
                r_new = self.residual(z_new, *args)
                if np.all(np.isfinite(r_new)) and np.max(np.abs(r_new)) < 2.0 * norm:
                    break
                step = 0.5 * step
            else:
                if fresh:
                    break
                jac = None                 # a stale Jacobian: take a fresh one, try again
                continue
            if np.max(np.abs(r_new)) > 0.1 * norm:
                jac = None                 # slow (chord) convergence: refresh the Jacobian
            fresh = False
            z, r = z_new, r_new
        self.jacobian = None
        raise SteadyStateError(f'no steady straight motion at a draft of {args[1]:.0f} N '
                               f'(residual {np.max(np.abs(r)):.2g})')

    def solve(self, where: tuple[float, float, float, float], pull: float, beta: float,
              start: tuple[float, float, float, float], remember: bool = True) -> SteadyState:
        """The equilibrium at pose/roll ``where`` = (x, y, θ, α) for the plow's pull D.

        Args:
            where: x [m], y [m], heading θ [rad], roll α [rad] of the present state.
            pull: D [N] along the plow's axis (its lateral part follows from β).
            beta: Deviation of β from its set value [rad].
            start: Initial (u, v, c, γ) when there is no previous solution.
            remember: Keep the solution as the next call's warm start.

        Raises:
            SteadyStateError: No convergence (no steady straight motion at this draft).
        """
        last = self.last
        if last is None:
            z = np.array(start[:self.n], dtype=float)
        else:
            z = last.unknowns(self.n)
            if self.sensitivity is not None:
                z = z + self.sensitivity * (pull - last.draft)
        args = (where, pull, beta, {})
        z, r, iterations = self.newton(z, args)
        if not 0.0 < z[0] <= self.track_speed * (1.0 + 1e-9) or abs(z[2]) > 1.0:
            raise SteadyStateError(f'no steady straight motion at a draft of {pull:.0f} N '
                                   f'(beyond the traction limit: u = {z[0]:.3g} m/s)')
        state = SteadyState(float(z[2]), float(z[0]), float(z[1]),
                            float(z[3]) if self.swaying else 0.0, float(pull),
                            float(np.max(np.abs(r))), iterations)
        if remember:
            self.last = state
            self.calls += 1
            if self.jacobian is None:
                self.sensitivity = None
            elif self.sensitivity is None or self.calls % SENSITIVITY_EVERY == 0:
                self.sensitivity = -np.linalg.solve(self.jacobian,
                                                    self.draft_derivative(z, r, args))
        return state

    def slope(self, where: tuple[float, float, float, float], state: SteadyState,
              beta: float) -> float:
        """dc/dD = −(J⁻¹·∂r/∂D)_c at the solution, J and ∂r/∂D fresh [rad/N or 1/N]."""
        z = state.unknowns(self.n)
        args = (where, state.draft, beta, {})
        r = self.residual(z, *args)
        jac = self.jacobian_at(z, r, args)
        return float(-np.linalg.solve(jac, self.draft_derivative(z, None, args))[2])


class PlantView:
    """The true plant at one 50 Hz sample, with its steady need on request.

    A snapshot: the fields do not change after the sample; :meth:`steady` and
    :meth:`draft_slope` solve on their first call (about a millisecond each) and keep the
    result.

    Attributes:
        t: Time [s].
        body: The true pose and velocities.
        steering: The actuator position (steering angle [rad] or belt speed ratio [-]).
        plow_yaw: γ of the plow on its hitch [rad].
        load: The plow's load on the tractor (its pull D = ``load.pull`` [N]).
        roll: α [rad].
        beta: Deviation of the plow's β from its set value [rad].
    """

    __slots__ = ('t', 'body', 'steering', 'plow_yaw', 'load', 'roll', 'beta', '_solver',
                 '_steady', '_slope')

    def __init__(self, solver: SteadySolver, t: float, body: Body, steering: float,
                 plow_yaw: float, load: PlowLoad, roll: float, beta: float) -> None:
        """Keep the snapshot; nothing is solved yet."""
        self._solver = solver
        self.t = t
        self.body = body
        self.steering = steering
        self.plow_yaw = plow_yaw
        self.load = load
        self.roll = roll
        self.beta = beta
        self._steady: SteadyState | None = None
        self._slope: float | None = None

    @property
    def draft(self) -> float:
        """The plow's present pull D along its axis [N]."""
        return self.load.pull

    @property
    def where(self) -> tuple[float, float, float, float]:
        """(x [m], y [m], θ [rad], α [rad]) of the present state."""
        b = self.body
        return b.x, b.y, b.heading, self.roll

    def steady(self) -> SteadyState:
        """The straight-line equilibrium at the present draft (see :mod:`.steady`).

        Raises:
            SteadyStateError: No steady straight motion exists at this draft.
        """
        if self._steady is None:
            b = self.body
            self._steady = self._solver.solve(self.where, self.load.pull, self.beta,
                                              (b.u, b.v, self.steering, self.plow_yaw))
        return self._steady

    def steady_need(self) -> float:
        """The control that makes the steady yaw rate zero: δ_s [rad] or ε [-]."""
        return self.steady().need

    def steady_at(self, draft: float) -> SteadyState:
        """The equilibrium at another pull D [N] (>= 0), everything else as now.

        Raises:
            SteadyStateError: ``draft`` is not a finite force >= 0, or no equilibrium.
        """
        if not (isinstance(draft, (int, float)) and math.isfinite(draft) and draft >= 0.0):
            raise SteadyStateError(f'draft must be a finite force >= 0 N, got {draft!r}')
        base = self.steady()
        solver = self._solver
        saved = solver.last
        try:
            solver.last = base
            return solver.solve(self.where, float(draft), self.beta,
                                (base.u, base.v, base.need, base.plow_yaw), remember=False)
        finally:
            solver.last = saved

    def draft_slope(self) -> float:
        """d(need)/dD at the present draft [rad/N or 1/N] (see :mod:`.steady`)."""
        if self._slope is None:
            self._slope = self._solver.slope(self.where, self.steady(), self.beta)
        return self._slope
