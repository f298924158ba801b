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
"""Limit shear force and the hodograph (docs/model.md §6, paper §3, Fig. 4).

With lambda -> 0 the friction resultants depend only on the direction of the slip field, the
point n = (delta : nu : k l) of the unit sphere (l: the model's length scale). The ground's
total reaction is R(n) = F_friction(n) + F_rolling. A load P along the unit direction
e = (cos theta, sin theta) applied at K is at its limit when, for some n::

    R_x sin(theta) - R_y cos(theta) = 0                 (R is parallel to the load line)
    M_R - (x_K R_y - y_K R_x) = 0                       (no moment about K)
    P_max = -R . e > 0

two conditions on the two coordinates of n; the polar plot of P_max(theta) is the hodograph.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import root

from plow_slip_ros.model.equilibrium import SlipModel
from plow_slip_ros.model.params import Params


@dataclass(frozen=True)
class LimitLoad:
    """The limiting load along one line of action."""

    direction: float      # theta [rad] of the force on the tractor (pi = straight back)
    p_max: float          # [N]
    slip_direction: tuple[float, float, float]   # unit (delta, nu, k l) of the mechanism
    success: bool
    residual: float


@dataclass(frozen=True)
class Hodograph:
    """P_max over load directions for one load point K."""

    point: tuple[float, float]
    directions: np.ndarray          # [rad]
    p_max: np.ndarray               # [N], NaN where no limit was found
    translational_limit: float      # G (mu_x - f) weighted over the patches [N]
    loads: tuple[LimitLoad, ...]


def _sphere(a: float, b: float) -> tuple[float, float, float]:
    cb = math.cos(b)
    return (cb * math.cos(a), cb * math.sin(a), math.sin(b))


class LimitAnalysis:
    """Rigid-plastic limit loads of one tractor (the contact evaluated with lambda = 0)."""

    def __init__(self, params: Params, model: SlipModel | None = None) -> None:
        """Precompute the sphere sample used for starting points."""
        self.model = model if model is not None else SlipModel(params)
        self.params = params
        self.rolling = self.model.contact.rolling_resistance(0.0)
        a = np.linspace(-math.pi, math.pi, 73)[:-1]
        b = np.linspace(-math.pi / 2, math.pi / 2, 39)[1:-1]
        self._grid = [(ai, bi) for ai in a for bi in b]
        self._reactions = np.array([self.reaction(*_sphere(ai, bi)) for ai, bi in self._grid])

    def reaction(self, delta: float, nu: float, kl: float) -> tuple[float, float, float]:
        """Ground reaction R = friction + rolling resistance (F_x, F_y, M_C) for a mechanism."""
        fr = self.model.contact.evaluate(delta, nu, kl / self.model.length_scale, coulomb=True)
        rx, ry, rm = self.rolling
        return fr.force_x + rx, fr.force_y + ry, fr.moment + rm

    @property
    def translational_limit(self) -> float:
        """Limit of a straight-back load through C: sum (mu_x,i - f_i) N_i = G (mu - f)."""
        p = self.model.patches
        return float(np.sum((p.mu_x - p.rolling_resistance) * p.normal_load))

    def _conditions(self, ab: np.ndarray, point: tuple[float, float], theta: float) -> np.ndarray:
        rx, ry, rm = self.reaction(*_sphere(ab[0], ab[1]))
        g = self.model.weight
        c, s = math.cos(theta), math.sin(theta)
        return np.array([(rx * s - ry * c) / g,
                         (rm - point[0] * ry + point[1] * rx) / (g * self.model.length_scale)])

    def limit_load(self, point: tuple[float, float], theta: float,
                   guess: tuple[float, float] | None = None) -> tuple[LimitLoad, tuple]:
        """Limit load along direction ``theta`` through ``point``; returns it and the (a, b)."""
        g = self.model.weight
        c, s = math.cos(theta), math.sin(theta)
        x_k, y_k = point
        reac = self._reactions
        cond = (np.abs(reac[:, 0] * s - reac[:, 1] * c) / g
                + np.abs(reac[:, 2] - x_k * reac[:, 1] + y_k * reac[:, 0])
                / (g * self.model.length_scale))
        cond = np.where(reac[:, 0] * c + reac[:, 1] * s < 0.0, cond, np.inf)
        starts = [guess] if guess is not None else []
        starts += [self._grid[i] for i in np.argsort(cond)[:4]]
        best = None
        for start in starts:
            sol = root(self._conditions, np.array(start), args=(point, theta), method='hybr')
            res = float(np.linalg.norm(sol.fun))
            n = _sphere(*sol.x)
            rx, ry, _ = self.reaction(*n)
            p_max = -(rx * c + ry * s)
            if res < 1e-9 and p_max > 0.0:
                if best is None or p_max < best[0].p_max:
                    best = (LimitLoad(theta, p_max, n, True, res), tuple(sol.x))
                if start is guess:
                    break
        if best is None:
            return LimitLoad(theta, math.nan, (math.nan,) * 3, False, math.inf), None
        return best

    def hodograph(self, point: tuple[float, float], directions: int = 72) -> Hodograph:
        """P_max for ``directions`` equally spaced load directions (paper Fig. 4)."""
        thetas = np.linspace(0.0, 2 * math.pi, directions, endpoint=False)
        loads = []
        guess = None
        for theta in thetas:
            load, guess = self.limit_load(point, float(theta), guess)
            loads.append(load)
        return Hodograph(point=(float(point[0]), float(point[1])), directions=thetas,
                         p_max=np.array([ld.p_max for ld in loads]),
                         translational_limit=self.translational_limit, loads=tuple(loads))


def hodograph(params: Params, point: tuple[float, float] | None = None,
              directions: int = 72) -> Hodograph:
    """Hodograph of the limit shear force for the load point (default: the hitch point)."""
    if point is None:
        point = (params.hitch.x, params.hitch.y)
    return LimitAnalysis(params).hodograph(point, directions)
