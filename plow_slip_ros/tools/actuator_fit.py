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
"""Identify the steering actuator from the applied command and the measured steering.

The node's actuator model (:class:`~plow_slip_ros.pipeline.observer.ActuatorModel`, without
the node's own filters): the command held over each sample interval, delayed by T_d, through
a first-order lag tau_a and a rate limit R_a::

    u_k = c_j,  t_j the latest sample time <= t_(k-1) - T_d
    x_k = x_(k-1) + clip((1 - exp(-dt/tau_a)) (u_k - x_(k-1)), +-R_a dt)

Fit: least squares of the simulated x against the measured steering m over the samples,
min sum_k (x_k(T_d, tau_a, R_a) - m_k)^2, with x_0 = m_0:

1. T_d on the grid of the sample period (0 .. ``max_dead_time``; the model holds the
   command over a sample, so a finer T_d changes nothing), tau_a by a bounded scalar
   search at each T_d with no rate limit;
2. at the best T_d and its two neighbours, (tau_a, R_a) by Nelder-Mead from there.

R_a is reported as 0 (not limited) when the fitted limit is above :data:`RATE_MARGIN` times
the largest rate the measured steering reached (the data do not show it). The command and the
measurement are what the node has on a tractor: the command filter's forwarded command
(``cmd_vel_out``, as the control ``gear.first_order(-omega/V)``) or the autopilot's commanded
steering, and the ``joint_states`` steering. Use the values for ``actuator.dead_time``,
``actuator.time_constant`` and ``actuator.rate_limit``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from scipy.optimize import minimize, minimize_scalar

from plow_slip_ros.errors import InputError

MAX_DEAD_TIME = 0.5     # [s] longest dead time searched
TIME_CONSTANT_BOUNDS = (1e-3, 3.0)   # [s]
MIN_SAMPLES = 50
#: A fitted rate limit above this times the largest measured rate is "not reached" (0).
RATE_MARGIN = 1.2


@dataclass(frozen=True)
class ActuatorFit:
    """The identified actuator (node parameters ``actuator.*``) and the fit's quality."""

    dead_time: float        # [s]
    time_constant: float    # [s]
    rate_limit: float       # [unit/s] (0: not limited in the data)
    rms: float              # RMS of x - m [unit]
    samples: int

    def as_parameters(self) -> dict[str, float]:
        """The node parameters."""
        return {'actuator.dead_time': self.dead_time,
                'actuator.time_constant': self.time_constant,
                'actuator.rate_limit': self.rate_limit}


def simulate(t: np.ndarray, command: np.ndarray, start: float, dead_time: float,
             time_constant: float, rate_limit: float) -> np.ndarray:
    """x_k of the module docstring at the sample times ``t`` [s] (x_0 = ``start``)."""
    n = len(t)
    out = np.empty(n)
    x = float(start)
    out[0] = x
    j = -1                    # the latest command index at or before t_(k-1) - T_d
    held = float(start)
    tl, cl = t.tolist(), command.tolist()
    tol = 1e-9
    for k in range(1, n):
        cutoff = tl[k - 1] - dead_time + tol
        while j + 1 < n and tl[j + 1] <= cutoff:
            j += 1
            held = cl[j]
        dt = tl[k] - tl[k - 1]
        gain = 1.0 - math.exp(-dt / time_constant) if time_constant > 0.0 else 1.0
        step = gain * (held - x)
        if rate_limit > 0.0:
            limit = rate_limit * dt
            step = min(max(step, -limit), limit)
        x += step
        out[k] = x
    return out


def fit_actuator(time: Sequence[float], command: Sequence[float],
                 measured: Sequence[float], *,
                 max_dead_time: float = MAX_DEAD_TIME) -> ActuatorFit:
    """The actuator (module docstring) from samples of the command and the measured steering.

    Args:
        time: sample times [s], increasing.
        command: the applied command at each sample (held until the next).
        measured: the measured steering at each sample.
        max_dead_time: the longest dead time searched [s].

    Raises:
        InputError: fewer than :data:`MIN_SAMPLES` samples, lengths that differ, times not
            increasing, values not finite, or a command that never moves.
    """
    t = np.asarray(time, dtype=float)
    c = np.asarray(command, dtype=float)
    m = np.asarray(measured, dtype=float)
    if not (t.shape == c.shape == m.shape and t.ndim == 1):
        raise InputError('actuator fit: time, command and measurement must be equally long')
    if len(t) < MIN_SAMPLES:
        raise InputError(f'actuator fit: {len(t)} samples, at least {MIN_SAMPLES} needed')
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(c)) and np.all(np.isfinite(m))):
        raise InputError('actuator fit: a sample is not finite')
    if not np.all(np.diff(t) > 0.0):
        raise InputError('actuator fit: the times must increase')
    if np.ptp(c) <= 0.0:
        raise InputError('actuator fit: the command never moves (nothing to identify)')
    period = float(np.median(np.diff(t)))

    def cost(td: float, tau: float, rate: float) -> float:
        return float(np.mean((simulate(t, c, m[0], td, tau, rate) - m) ** 2))

    grid = np.arange(0.0, max_dead_time + 0.5 * period, period)
    taus = []
    for td in grid:
        res = minimize_scalar(lambda tau: cost(td, tau, 0.0), bounds=TIME_CONSTANT_BOUNDS,
                              method='bounded', options={'xatol': 1e-4})
        taus.append((float(res.fun), float(td), float(res.x)))
    best = min(range(len(taus)), key=lambda i: taus[i][0])
    measured_rate = float(np.max(np.abs(np.diff(m)) / np.diff(t)))
    result = None
    for i in range(max(best - 1, 0), min(best + 2, len(grid))):
        _, td, tau0 = taus[i]
        start = np.array((math.log(tau0), math.log(measured_rate + 1e-9)))
        res = minimize(lambda z: cost(td, math.exp(z[0]), math.exp(z[1])), start,
                       method='Nelder-Mead', options={'xatol': 1e-4, 'fatol': 1e-14,
                                                      'maxiter': 400})
        candidate = (float(res.fun), td, math.exp(res.x[0]), math.exp(res.x[1]))
        if result is None or candidate[0] < result[0]:
            result = candidate
    assert result is not None
    mse, td, tau, rate = result
    if rate > RATE_MARGIN * measured_rate:   # never reached: the data do not show a limit
        rate = 0.0
        mse = cost(td, tau, 0.0)
    return ActuatorFit(td, tau, rate, math.sqrt(mse), len(t))
