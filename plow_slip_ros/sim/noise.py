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
           'odom_wander_y', 'imu', 'joint', 'bias')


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
