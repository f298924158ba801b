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
"""Trajectory of the centre of mass (docs/model.md §7, paper eq. 1, Fig. 5).

Heading theta(t) = theta_0 + int omega dt; C moves at V = V_t sqrt((1-delta)^2 + nu^2) along
theta + psi::

    x_c = int V cos(theta + psi) dt,   y_c = int V sin(theta + psi) dt

For a constant slip state the direction of motion turns by kappa per metre of path, so over a
path length s the closed form is an arc (a straight line at angle psi for k = 0)::

    x = x_0 + (sin(phi_0 + kappa s) - sin(phi_0)) / kappa,   phi_0 = theta_0 + psi
    y = y_0 - (cos(phi_0 + kappa s) - cos(phi_0)) / kappa
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Sequence

import numpy as np

from plow_slip_ros.model.backend import selected_kernels
from plow_slip_ros.model.equilibrium import SlipState


@dataclass(frozen=True)
class Pose2D:
    """Planar pose of C in ``odom``: position [m] and heading [rad]."""

    x: float = 0.0
    y: float = 0.0
    theta: float = 0.0


@dataclass(frozen=True)
class Path2D:
    """Sampled path: arrays of path length s [m], x, y [m], heading theta [rad]."""

    s: np.ndarray
    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray


def _sin_over(a: np.ndarray, b: float) -> np.ndarray:
    """(sin(b + a) - sin(b)) / a, stable for a -> 0 (limit cos b)."""
    small = np.abs(a) < 1e-8
    a_safe = np.where(small, 1.0, a)
    exact = (np.sin(b + a_safe) - math.sin(b)) / a_safe
    return np.where(small, np.cos(b) - a * np.sin(b) / 2, exact)


def _cos_over(a: np.ndarray, b: float) -> np.ndarray:
    """-(cos(b + a) - cos(b)) / a, stable for a -> 0 (limit sin b)."""
    small = np.abs(a) < 1e-8
    a_safe = np.where(small, 1.0, a)
    exact = -(np.cos(b + a_safe) - math.cos(b)) / a_safe
    return np.where(small, np.sin(b) + a * np.cos(b) / 2, exact)


@lru_cache(maxsize=32)
def _arc_lengths(distance: float, step: float) -> np.ndarray:
    """The path lengths s = 0, step, 2 step, ... up to ``distance`` (and ``distance`` itself).

    The samples of :func:`predict_path` (``distance`` is appended when it is not on the
    grid), kept per (distance, step): a node predicts over one horizon at one spacing every
    cycle. Callers get a copy.
    """
    n = int(math.floor(distance / step + 1e-9)) + 1
    s = np.linspace(0.0, step * (n - 1), n)
    if s[-1] < distance - 1e-9:
        s = np.append(s, distance)
    return s


def predict_path(state: SlipState, start: Pose2D, distance: float, step: float, *,
                 kernels: str | None = None) -> Path2D:
    """Path of C over ``distance`` [m] of travel at the constant ``state`` (closed form).

    Samples every ``step`` metres of path length, the last at ``distance``; the heading is
    theta = theta_0 + kappa s (the body turns at omega = kappa V). ``kernels``: the compiled
    kernel (:func:`~plow_slip_ros.model.compiled.arc_path`) or the numpy reference below
    (:func:`~plow_slip_ros.model.backend.selected_kernels`; None: ``PLOW_SLIP_KERNELS``).
    """
    if not state.success:
        raise ValueError(f'cannot predict a path from a state with status {state.status}')
    if not (distance >= 0.0 and step > 0.0 and math.isfinite(distance)):
        raise ValueError('distance must be >= 0 and step > 0')
    s = _arc_lengths(distance, step).copy()
    kappa = state.curvature
    phi0 = start.theta + state.drift_angle
    if selected_kernels(kernels) == 'compiled':
        from plow_slip_ros.model.compiled import arc_path
        x, y, theta = arc_path(s, float(start.x), float(start.y), float(start.theta),
                               float(phi0), float(kappa))
        return Path2D(s=s, x=x, y=y, theta=theta)
    ks = kappa * s
    x = start.x + s * _sin_over(ks, phi0)
    y = start.y + s * _cos_over(ks, phi0)
    return Path2D(s=s, x=x, y=y, theta=start.theta + ks)


def integrate_path(states: Sequence[SlipState], durations: Sequence[float],
                   running_gear_speed: float | Sequence[float], start: Pose2D) -> Path2D:
    """Path through a sequence of states, each held for its duration [s] (docs/model.md §7).

    Each piece is integrated in closed form, so the result is exact for piecewise-constant
    states; ``running_gear_speed`` is V_t [m/s], one value or one per state.
    """
    speeds = np.broadcast_to(np.asarray(running_gear_speed, dtype=float), (len(states),))
    xs, ys, th, ss = [start.x], [start.y], [start.theta], [0.0]
    pose = start
    total = 0.0
    for state, dt, vt in zip(states, durations, speeds):
        length = vt * state.speed_ratio * dt
        piece = predict_path(state, pose, length, max(length, 1e-12))
        pose = Pose2D(float(piece.x[-1]), float(piece.y[-1]), float(piece.theta[-1]))
        total += length
        xs.append(pose.x)
        ys.append(pose.y)
        th.append(pose.theta)
        ss.append(total)
    return Path2D(np.array(ss), np.array(xs), np.array(ys), np.array(th))
