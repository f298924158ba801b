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
"""Soil under each side of the tractor, and its change along the field.

The shear strength follows Mohr-Coulomb and the mobilisation of the shear stress with the
shear displacement j follows Janosi and Hanamoto (Wong, *Theory of Ground Vehicles*, §2.4):

    τ_max = c + p·tan φ          τ = τ_max·(1 − exp(−j/K))

with cohesion c [Pa], internal friction angle φ [rad], normal pressure p [Pa] and the shear
deformation modulus K [m], which may differ longitudinally (K_x) and laterally (K_y).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from plow_slip_ros.sim.errors import SimParameterError
from plow_slip_ros.sim.noise import lowpass_noise

#: Order of the columns of a soil table (see :meth:`SoilStrip.table`).
SOIL_COLUMNS = ('cohesion', 'tan_friction_angle', 'shear_modulus_x', 'shear_modulus_y',
                'rolling_resistance', 'contact_length_factor')
COHESION, TAN_PHI, SHEAR_MODULUS_X, SHEAR_MODULUS_Y, ROLLING, CONTACT_LENGTH = range(6)

#: Grid step of the precomputed soil map along the field [m].
SOIL_GRID_STEP = 0.05


@dataclass(frozen=True)
class Soil:
    """Mechanical parameters of one soil.

    Attributes:
        cohesion: c [Pa].
        friction_angle: internal friction angle φ [rad].
        shear_modulus_x: longitudinal shear deformation modulus K_x [m].
        shear_modulus_y: lateral shear deformation modulus K_y [m].
        rolling_resistance: coefficient f [-]; a force −f·N along each patch's heading.
        contact_length_factor: lengthening of a tyre's patch on this (loose) soil [-].
    """

    cohesion: float
    friction_angle: float
    shear_modulus_x: float
    shear_modulus_y: float
    rolling_resistance: float
    contact_length_factor: float = 1.0

    def __post_init__(self) -> None:
        """Check the physical ranges."""
        if self.cohesion < 0.0:
            raise SimParameterError(f'soil cohesion must be >= 0 Pa, got {self.cohesion}')
        if not 0.0 < self.friction_angle < math.pi / 2:
            raise SimParameterError(
                f'soil friction angle must be in (0, pi/2) rad, got {self.friction_angle}')
        if self.shear_modulus_x <= 0.0 or self.shear_modulus_y <= 0.0:
            raise SimParameterError('soil shear deformation moduli must be > 0 m')
        if not 0.0 <= self.rolling_resistance < 1.0:
            raise SimParameterError(
                f'rolling resistance must be in [0, 1), got {self.rolling_resistance}')
        if self.contact_length_factor <= 0.0:
            raise SimParameterError('contact length factor must be > 0')

    def row(self) -> np.ndarray:
        """The soil as one row of a soil table (columns :data:`SOIL_COLUMNS`)."""
        return np.array([self.cohesion, math.tan(self.friction_angle), self.shear_modulus_x,
                         self.shear_modulus_y, self.rolling_resistance,
                         self.contact_length_factor])


@dataclass(frozen=True)
class SoilChange:
    """From ``x_start`` on (``odom`` x [m]) the soil becomes ``soil``.

    The parameters blend linearly from the previous soil over ``transition`` metres.
    """

    x_start: float
    soil: Soil
    transition: float = 2.0

    def __post_init__(self) -> None:
        """Check the transition length."""
        if self.transition < 0.0:
            raise SimParameterError('soil transition length must be >= 0 m')


@dataclass(frozen=True)
class SoilStrip:
    """The soil under one side of the tractor as a function of the ``odom`` x position.

    Attributes:
        base: The soil before the first change.
        changes: Changes in increasing ``x_start``.
    """

    base: Soil
    changes: tuple[SoilChange, ...] = ()

    def __post_init__(self) -> None:
        """Check that the changes are ordered and do not overlap."""
        end = -math.inf
        for change in self.changes:
            if change.x_start < end:
                raise SimParameterError('soil changes must be ordered and must not overlap')
            end = change.x_start + change.transition

    def table(self, x: np.ndarray) -> np.ndarray:
        """Soil parameters at the positions x [m], shape (len(x), len(SOIL_COLUMNS))."""
        x = np.asarray(x, dtype=float)
        out = np.broadcast_to(self.base.row(), (x.size, len(SOIL_COLUMNS))).copy()
        for change in self.changes:
            if change.transition > 0.0:
                blend = np.clip((x - change.x_start) / change.transition, 0.0, 1.0)
            else:
                blend = (x >= change.x_start).astype(float)
            out += blend[:, None] * (change.soil.row() - out)
        return out

    def extent(self) -> tuple[float, float]:
        """The x interval [m] outside which the soil is constant."""
        if not self.changes:
            return 0.0, 0.0
        return (self.changes[0].x_start,
                self.changes[-1].x_start + self.changes[-1].transition)


@dataclass(frozen=True)
class FieldSoils:
    """The soils under the left (+y) and the right (−y) running gear."""

    left: SoilStrip
    right: SoilStrip

    @classmethod
    def uniform(cls, left: Soil, right: Soil | None = None) -> FieldSoils:
        """Soils that do not change along the field (``right`` defaults to ``left``)."""
        return cls(SoilStrip(left), SoilStrip(left if right is None else right))


@dataclass(frozen=True)
class SoilMap:
    """The two soil strips sampled on a uniform grid, for a fast per-element lookup.

    Attributes:
        soils: The strips that were sampled.
        step: Grid step [m]; the soil is taken at the nearest grid point.
    """

    soils: FieldSoils
    step: float = SOIL_GRID_STEP
    _x0: float = field(init=False, repr=False)
    _grid: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        """Sample both strips over the interval where either one changes."""
        lo_l, hi_l = self.soils.left.extent()
        lo_r, hi_r = self.soils.right.extent()
        lo = min(lo_l, lo_r) - 1.0
        hi = max(hi_l, hi_r) + 1.0
        x = lo + self.step * np.arange(int(math.ceil((hi - lo) / self.step)) + 1)
        grid = np.stack([self.soils.left.table(x), self.soils.right.table(x)])
        object.__setattr__(self, '_x0', lo)
        object.__setattr__(self, '_grid', grid)

    @property
    def start(self) -> float:
        """The ``odom`` x [m] of the first grid point."""
        return self._x0

    @property
    def grid(self) -> np.ndarray:
        """The sampled soils (2, grid points, len(SOIL_COLUMNS)): left, right (read only)."""
        view = self._grid.view()
        view.flags.writeable = False
        return view

    def lookup(self, side: np.ndarray, x: np.ndarray) -> np.ndarray:
        """Soil rows for points on ``side`` (0 left, 1 right) at ``odom`` x [m].

        Returns:
            Array of shape (len(x), len(SOIL_COLUMNS)).
        """
        idx = np.rint((x - self._x0) / self.step).astype(np.intp)
        np.clip(idx, 0, self._grid.shape[1] - 1, out=idx)
        return self._grid[side, idx]


@dataclass(frozen=True)
class SoilVariation:
    """Spatially correlated variation of the soil strength along the pass (seeded).

    The strength factor g(x) = 1 + n(x) multiplies τ_max of every contact element at its
    ``odom`` x and the plow's draft at the plow's x. n is a first-order Gauss-Markov
    (exponentially correlated, exp(−|Δx|/L)) process in distance with standard deviation
    ``std`` (Ornstein-Uhlenbeck in x; the usual exponential variogram of geostatistics).

    Values used by the field scenarios: std 0.12 (about ±25 % at 2σ; issue 9 asks for
    20-30 % over 5-50 m; within-field variability of cone index / shear strength of that
    order is common in precision agriculture surveys: typical value, assumed) and
    L = 20 m (typical value, assumed).

    Attributes:
        std: Standard deviation of n [-].
        correlation_length: L [m].
        step: Grid step of the sampled field [m].
    """

    std: float = 0.12
    correlation_length: float = 20.0
    step: float = 0.5

    def __post_init__(self) -> None:
        """Check the ranges."""
        if not (0.0 <= self.std < 0.5):
            raise SimParameterError('soil strength variation std must be in [0, 0.5)')
        if not (self.correlation_length > 0.0 and self.step > 0.0):
            raise SimParameterError('soil correlation length and grid step must be > 0 m')

    def field(self, rng: np.random.Generator, x_start: float, x_end: float) -> StrengthField:
        """One seeded realisation on [x_start, x_end] (a longer one extends a shorter one)."""
        n = max(int(math.ceil((x_end - x_start) / self.step)) + 1, 2)
        values = 1.0 + lowpass_noise(rng, n, self.step, self.std, self.correlation_length)
        return StrengthField(x_start, self.step, np.maximum(values, 0.05))


@dataclass(frozen=True)
class StrengthField:
    """A sampled strength factor g(x) along the field (see :class:`SoilVariation`).

    Attributes:
        x0: x of the first sample [m].
        step: Grid step [m].
        values: g at x0 + k·step [-] (held constant beyond both ends).
    """

    x0: float
    step: float
    values: np.ndarray

    def factor_at(self, x: float) -> float:
        """:meth:`factor` at one x [m], in scalar arithmetic (the same operations)."""
        size = self.values.size
        k = min(max((float(x) - self.x0) / self.step, 0.0), size - 1.0)
        i = min(int(k), size - 2)
        frac = k - i
        return float(self.values[i] * (1.0 - frac) + self.values[i + 1] * frac)

    def factor(self, x: np.ndarray | float) -> np.ndarray:
        """The factor g at ``odom`` x [m] (linear interpolation)."""
        k = np.clip((np.asarray(x, dtype=float) - self.x0) / self.step, 0.0,
                    self.values.size - 1.0)
        i = np.minimum(k.astype(np.intp), self.values.size - 2)
        frac = k - i
        return self.values[i] * (1.0 - frac) + self.values[i + 1] * frac
