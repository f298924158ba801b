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
"""Typed, immutable model parameters under the names of docs/model.md §12.

One table, :data:`PARAMETER_SPECS`, gives every parameter its type, default, allowed range, unit
and description. The node declares its ROS parameters from it, the YAML presets use the same
names, and the CLI's ``--set NAME=VALUE`` resolves against it. :meth:`Params.from_flat` checks a
flat ``{name: value}`` mapping once, where it enters; the physics trusts a built :class:`Params`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any, Literal, Mapping

from plow_slip_ros.errors import ParameterError

GRAVITY = 9.80665  # [m/s^2] standard gravity

TractorKind = Literal['tracked', 'wheeled']
Drive = Literal['locked', 'open_differential']
Side = Literal['left', 'right']


@dataclass(frozen=True)
class ParameterSpec:
    """Type, default, range and meaning of one parameter."""

    name: str
    default: Any
    unit: str
    description: str
    low: float | None = None
    high: float | None = None
    choices: tuple[str, ...] | None = None

    @property
    def kind(self) -> type:
        """Python type of the value (float, int, str or bool, from the default)."""
        return type(self.default)

    def check(self, value: Any) -> Any:
        """Return ``value`` converted to the parameter's type, or raise ParameterError."""
        if self.kind is bool:
            if not isinstance(value, bool):
                raise ParameterError(self.name, f'must be true or false, got {_shown(value)}')
            return value
        if self.kind is str:
            if not isinstance(value, str):
                raise ParameterError(self.name, f'must be a string, got {_shown(value)}')
            if self.choices is not None and value not in self.choices:
                raise ParameterError(self.name, f'must be one of {"|".join(self.choices)}, '
                                                f'got {_shown(value)}')
            return value
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParameterError(self.name, f'must be a number [{self.unit}], got {_shown(value)}')
        if self.kind is int:
            return self._check_int(value)
        try:
            value = float(value)
        except OverflowError:   # an integer of more than ~308 digits
            raise ParameterError(self.name, f'must be a number [{self.unit}] of at most '
                                            f'1.8e308, got {_shown(value)}') from None
        if not math.isfinite(value):
            raise ParameterError(self.name, f'must be finite, got {_shown(value)}')
        if (self.low is not None and value < self.low) or (
                self.high is not None and value > self.high):
            raise ParameterError(self.name, f'{value:.6g} is outside [{self.low:.6g}, '
                                            f'{self.high:.6g}] {self.unit}')
        return value

    def _check_int(self, value: int | float) -> int:
        """A whole number within the bounds (an integral float such as 50.0 is accepted)."""
        if isinstance(value, float) and not (math.isfinite(value) and value.is_integer()):
            raise ParameterError(self.name, f'must be a whole number, got {_shown(value)}')
        number = int(value)
        if (self.low is not None and number < self.low) or (
                self.high is not None and number > self.high):
            raise ParameterError(self.name, f'{_shown(number)} is outside [{self.low:g}, '
                                            f'{self.high:g}]')
        return number


def _shown(value: Any, width: int = 40) -> str:
    """``repr(value)`` for a message, clipped to ``width`` characters; numbers as ``.6g``."""
    if isinstance(value, float):
        return f'{value:.6g}'
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) >= 10**15:
        return f'{float(value):.6g}' if abs(value) < 10**308 else f'an integer of ' \
            f'{len(str(abs(value))) if abs(value) < 10**4000 else "over 4000"} digits'
    text = repr(value)
    return text if len(text) <= width else text[:width - 3] + '...'


def _soil_specs(side: str, mu: float, lam_x: float, lam_y: float, f: float) -> list[ParameterSpec]:
    p = f'soil.{side}.'
    return [
        ParameterSpec(p + 'mu_x', mu, '1', f'maximum longitudinal friction coefficient '
                      f'mu_mx under the {side} side', 0.05, 2.0),
        ParameterSpec(p + 'mu_y', mu, '1', f'maximum lateral friction coefficient mu_my '
                      f'under the {side} side', 0.05, 2.0),
        ParameterSpec(p + 'lambda_x', lam_x, '1', f'longitudinal elasticity coefficient '
                      f'lambda_x (characteristic slip ratio; 0 = Coulomb) under the {side} side',
                      0.0, 2.0),
        ParameterSpec(p + 'lambda_y', lam_y, '1', f'lateral elasticity coefficient lambda_y '
                      f'(0 = rigid, e.g. grousers) under the {side} side', 0.0, 2.0),
        ParameterSpec(p + 'rolling_resistance', f, '1', f'rolling resistance coefficient f of '
                      f'the {side} side', 0.0, 0.5),
        ParameterSpec(p + 'contact_length_factor', 1.0, '1', f'factor on the wheel patch length '
                      f'for loose ground under the {side} side', 0.2, 5.0),
    ]


PARAMETER_SPECS: dict[str, ParameterSpec] = {s.name: s for s in [
    ParameterSpec('tractor.kind', 'wheeled', '', 'running gear: tracked (caterpillar) or '
                  'wheeled', choices=('tracked', 'wheeled')),
    ParameterSpec('tractor.mass', 4000.0, 'kg', 'operating mass m of the tractor', 100.0, 1e5),
    ParameterSpec('tractor.gauge', 1.4, 'm', 'gauge B, centre to centre of the sides', 0.5, 5.0),
    ParameterSpec('tractor.cog_height', 1.0, 'm', 'height h of the centre of mass', 0.1, 5.0),
    ParameterSpec('tractor.drive', 'locked', '', 'drive between the sides: locked or '
                  'open_differential', choices=('locked', 'open_differential')),
    ParameterSpec('track.length', 1.75, 'm', 'track contact length L', 0.2, 10.0),
    ParameterSpec('track.width', 0.39, 'm', 'track width b', 0.05, 2.0),
    ParameterSpec('track.x_offset', 0.0, 'm', 'track centre ahead of C', -3.0, 3.0),
    ParameterSpec('wheels.cog_to_front_axle', 1.55, 'm', 'front axle ahead of C', 0.1, 6.0),
    ParameterSpec('wheels.cog_to_rear_axle', 0.90, 'm', 'rear axle behind C', 0.0, 6.0),
    ParameterSpec('wheels.front_load_share', 0.367, '1', 'static share of the weight on the '
                  'front axle', 0.05, 0.95),
    ParameterSpec('wheels.contact_length', 0.35, 'm', 'patch length a at the static wheel '
                  'load', 0.02, 2.0),
    ParameterSpec('wheels.contact_width', 0.40, 'm', 'patch width b', 0.02, 2.0),
    ParameterSpec('wheels.contact_length_exponent', 0.5, '1', 'exponent p of '
                  'a = a_ref (N/N_ref)^p', 0.0, 3.0),
    *_soil_specs('left', 0.7, 0.12, 0.15, 0.08),
    *_soil_specs('right', 0.7, 0.12, 0.15, 0.08),
    ParameterSpec('field.furrow_side', 'right', '', 'side whose running gear is in the furrow '
                  '(the plowed field lies there)', choices=('right', 'left')),
    ParameterSpec('field.roll', 0.0, 'rad', 'roll angle alpha, REP 103 (positive: right side '
                  'down)', -0.5, 0.5),
    ParameterSpec('hitch.x', -1.2, 'm', 'hitch point K ahead of C (negative: behind): the '
                  "CLI's default load point only; the node takes the sensor mounting "
                  'wrench_sensor.x (in base_link)', -15.0, 15.0),
    ParameterSpec('hitch.y', 0.0, 'm', "hitch point K left of C: the CLI's default load "
                  'point only; the node takes wrench_sensor.y', -5.0, 5.0),
    ParameterSpec('plow.beta', 0.349, 'rad', 'angle beta of the plow resultant P to the '
                  'longitudinal axis (paper: 15-25 deg)', 0.0, 1.2),
    ParameterSpec('plow.landside_force', 0.0, 'N', 'landside reaction R_o; negative means '
                  'R_o = P sin(beta) (landside sized to cancel the lateral part)', -1.0, 1e6),
    ParameterSpec('plow.x', -2.6, 'm', 'centre of resistance of the plow ahead of C',
                  -15.0, 15.0),
    ParameterSpec('plow.y', -0.2, 'm', 'centre of resistance of the plow left of C', -5.0, 5.0),
    ParameterSpec('control.steering_angle', 0.0, 'rad', 'front wheel steering angle '
                  'delta_s (+ left), wheeled', -0.7, 0.7),
    ParameterSpec('control.track_speed_ratio', 0.0, '1', 'belt speed ratio epsilon: right belt '
                  'V_t(1+eps), left V_t(1-eps) (+ turns left), tracked', -0.5, 0.5),
]}


@dataclass(frozen=True)
class SoilParams:
    """Friction and rolling resistance under one side (docs/model.md §3-4)."""

    mu_x: float
    mu_y: float
    lambda_x: float
    lambda_y: float
    rolling_resistance: float
    contact_length_factor: float


@dataclass(frozen=True)
class TractorParams:
    """Body of the tractor."""

    kind: TractorKind
    mass: float         # [kg]
    gauge: float        # [m] B
    cog_height: float   # [m] h
    drive: Drive

    @property
    def weight(self) -> float:
        """Weight G = m g [N]."""
        return self.mass * GRAVITY


@dataclass(frozen=True)
class TrackParams:
    """Caterpillar running gear."""

    length: float    # [m] L
    width: float     # [m] b
    x_offset: float  # [m]


@dataclass(frozen=True)
class WheelParams:
    """Four-wheel running gear, front axle steered."""

    cog_to_front_axle: float        # [m]
    cog_to_rear_axle: float         # [m]
    front_load_share: float         # [1]
    contact_length: float           # [m] a_ref
    contact_width: float            # [m] b
    contact_length_exponent: float  # [1] p

    @property
    def wheelbase(self) -> float:
        """Wheelbase l [m]."""
        return self.cog_to_front_axle + self.cog_to_rear_axle


@dataclass(frozen=True)
class FieldParams:
    """Where the tractor runs."""

    furrow_side: Side
    roll: float  # [rad]


@dataclass(frozen=True)
class HitchParams:
    """Hitch point K in base_link."""

    x: float  # [m]
    y: float  # [m]


@dataclass(frozen=True)
class PlowParams:
    """The paper's plow force (docs/model.md §1)."""

    beta: float            # [rad]
    landside_force: float  # [N], < 0: R_o = P sin(beta)
    x: float               # [m]
    y: float               # [m]


@dataclass(frozen=True)
class ControlParams:
    """Control inputs of the model (docs/model.md §8)."""

    steering_angle: float     # [rad]
    track_speed_ratio: float  # [1]


_GROUPS = {
    'tractor': TractorParams, 'track': TrackParams, 'wheels': WheelParams,
    'field': FieldParams, 'hitch': HitchParams, 'plow': PlowParams, 'control': ControlParams,
}


@dataclass(frozen=True)
class Params:
    """All model parameters; build with :meth:`from_flat` or :meth:`defaults`."""

    tractor: TractorParams
    track: TrackParams
    wheels: WheelParams
    soil_left: SoilParams
    soil_right: SoilParams
    field: FieldParams
    hitch: HitchParams
    plow: PlowParams
    control: ControlParams

    @classmethod
    def defaults(cls) -> Params:
        """Parameters at their table defaults."""
        return cls.from_flat({})

    @classmethod
    def from_flat(cls, values: Mapping[str, Any], base: Params | None = None) -> Params:
        """Build from ``{'tractor.mass': 4000.0, ...}``; missing names come from ``base``.

        Raises:
            ParameterError: unknown name, wrong type, out of range, or an inconsistent set.
        """
        flat = base.to_flat() if base is not None else {
            n: s.default for n, s in PARAMETER_SPECS.items()}
        for name, value in values.items():
            spec = PARAMETER_SPECS.get(name)
            if spec is None:
                raise ParameterError(name, 'unknown parameter')
            flat[name] = spec.check(value)
        groups: dict[str, Any] = {}
        for group, dc in _GROUPS.items():
            groups[group] = dc(**{f.name: flat[f'{group}.{f.name}'] for f in fields(dc)})
        for side in ('left', 'right'):
            groups[f'soil_{side}'] = SoilParams(
                **{f.name: flat[f'soil.{side}.{f.name}'] for f in fields(SoilParams)})
        params = cls(**groups)
        params._check_consistency()
        return params

    def to_flat(self) -> dict[str, Any]:
        """The parameters as ``{name: value}`` under the docs/model.md §12 names."""
        flat: dict[str, Any] = {}
        for group in _GROUPS:
            obj = getattr(self, group)
            for f in fields(obj):
                flat[f'{group}.{f.name}'] = getattr(obj, f.name)
        for side in ('left', 'right'):
            obj = self.soil(side)
            for f in fields(obj):
                flat[f'soil.{side}.{f.name}'] = getattr(obj, f.name)
        return flat

    def replace(self, **values: Any) -> Params:
        """Return a copy with some flat values changed, e.g. ``{'field.roll': 0.1}``."""
        return Params.from_flat(values, base=self)

    def soil(self, side: Side) -> SoilParams:
        """Soil under ``side``."""
        return self.soil_left if side == 'left' else self.soil_right

    def _check_consistency(self) -> None:
        t = self.tractor
        if t.kind == 'tracked' and self.track.width >= t.gauge:
            raise ParameterError('track.width', f'{self.track.width} m must be smaller than '
                                                f'tractor.gauge {t.gauge} m')
        if t.kind == 'wheeled' and self.wheels.contact_width >= t.gauge:
            raise ParameterError('wheels.contact_width', 'must be smaller than tractor.gauge')
        transfer = t.cog_height * abs(math.sin(self.field.roll)) / t.gauge
        if transfer >= 0.5 * math.cos(self.field.roll):
            raise ParameterError('field.roll', f'{self.field.roll} rad unloads the upper side '
                                               f'completely (the tractor tips over)')
