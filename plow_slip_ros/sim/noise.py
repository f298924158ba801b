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
"""Seeded coloured noise for the plant and the sensors.

All randomness of a run comes from one seed through :class:`numpy.random.SeedSequence`
children, one per named stream, so that the same seed gives bit-identical runs and adding a
stream does not change the others.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.signal import lfilter

#: Names of the random streams, in spawn order (append only: the order fixes the seeds). Each
#: stream draws exactly one array whose length grows with the duration, so a shorter run is a
#: bit-identical prefix of a longer one with the same seed.
STREAMS = ('draft', 'depth', 'beta', 'roll', 'wrench', 'odom', 'odom_wander_x',
           'odom_wander_y', 'imu', 'joint', 'bias', 'draft_fast', 'soil', 'gnss', 'pins')


def streams(seed: int) -> dict[str, np.random.Generator]:
    """One independent generator per name of :data:`STREAMS`, all from ``seed``."""
    children = np.random.SeedSequence(seed).spawn(len(STREAMS))
    return {name: np.random.Generator(np.random.PCG64(child))
            for name, child in zip(STREAMS, children)}


def lowpass_noise(rng: np.random.Generator, n: int, dt: float, std: float, tau: float,
                  order: int = 1) -> np.ndarray:
    """Stationary low-pass filtered white noise.

    White noise w_k passes ``order`` times through the discrete first-order filter

        y_k = a·y_{k−1} + (1 − a)·w_k,        a = exp(−dt/τ),

    after a burn-in of 8·τ; the output is scaled to the standard deviation ``std`` using the
    filter's exact impulse-response energy. ``order=1`` is an Ornstein-Uhlenbeck process,
    ``order=2`` is differentiable (used for the roll angle, whose rate the gyro measures).

    Args:
        rng: Generator to draw from.
        n: Number of samples.
        dt: Sample period [s].
        std: Standard deviation of the output.
        tau: Time constant τ [s] of each stage.
        order: Number of cascaded first-order stages (1 or 2).

    Returns:
        Array of n samples.
    """
    if std == 0.0 or n == 0:
        return np.zeros(n)
    a = math.exp(-dt / tau)
    burn = int(math.ceil(8.0 * order * tau / dt))
    w = rng.standard_normal(n + burn)
    b_coef, a_coef = np.array([1.0 - a]), np.array([1.0, -a])
    impulse = np.zeros(burn + 1)
    impulse[0] = 1.0
    for _ in range(order):
        w = lfilter(b_coef, a_coef, w)
        impulse = lfilter(b_coef, a_coef, impulse)
    gain = math.sqrt(float(np.sum(impulse * impulse)))
    return (std / gain) * w[burn:]


def gauss_markov_columns(rng: np.random.Generator, n: int, dt: float,
                         stds: tuple[float, ...], taus: tuple[float, ...]) -> np.ndarray:
    """Columns of first-order Gauss-Markov (τ > 0) or white (τ = 0) noise, one draw.

    Column c: x_k = a·x_{k−1} + (1 − a)·w_k with a = exp(−dt/τ_c), scaled to the stationary
    standard deviation ``stds[c]`` (the autocorrelation is std²·exp(−|Δt|/τ)); τ_c = 0 gives
    white noise of that std. One (n + burn, k) array is drawn row by row, so a longer run
    extends a shorter one bit for bit.

    Args:
        rng: Generator to draw from.
        n: Number of samples.
        dt: Sample period [s].
        stds: Standard deviation per column.
        taus: Correlation time per column [s] (0: white).

    Returns:
        Array (n, len(stds)).
    """
    k = len(stds)
    longest = max([t for t in taus if t > 0.0], default=0.0)
    burn = int(math.ceil(8.0 * longest / dt))
    w = rng.standard_normal((n + burn, k))
    out = np.empty((n, k))
    for c, (std, tau) in enumerate(zip(stds, taus)):
        if tau > 0.0:
            a = math.exp(-dt / tau)
            y = lfilter(np.array([1.0 - a]), np.array([1.0, -a]), w[:, c])
            gain = math.sqrt((1.0 - a) / (1.0 + a))     # stationary std of y for unit w
            out[:, c] = (std / gain) * y[burn:]
        else:
            out[:, c] = std * w[burn:, c]
    return out
