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
"""Drivers: what steers the simulated tractor.

A driver is anything with ``command(t, measurement) -> float``: the steering angle [rad, +
left] of a wheeled tractor or the belt speed ratio ε of a crawler (V_b = V_t·(1 ∓ ε) on the
left/right belt, ε > 0 turns left). It is called at 50 Hz with the latest *noisy* sensor values
(:class:`~plow_slip_ros.sim.sensors.Measurement`). The plant's actuator then tracks the command
at its own rate and angle limits.

:class:`PurePursuit` splits its work into :meth:`~PurePursuit.curvature` (geometry),
:meth:`~PurePursuit.command_for_curvature` (vehicle) and :meth:`~PurePursuit.limit` (actuator
limits), so that a controller adding a feed-forward can wrap it::

    class WithFeedForward:
        def __init__(self, base, correction):
            self.base, self.correction = base, correction

        def command(self, t, m):
            kappa = self.base.curvature(m)
            return self.base.limit(t, self.base.command_for_curvature(kappa)
                                   + self.correction(m))
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal, Protocol, runtime_checkable

from plow_slip_ros.sim.errors import SimParameterError
from plow_slip_ros.sim.plant import Crawler, Vehicle
from plow_slip_ros.sim.sensors import Measurement

if TYPE_CHECKING:
    from plow_slip_ros.sim.steady import PlantView

__all__ = ['ABLine', 'Driver', 'FixedSteering', 'Measurement', 'PlantObserver', 'PurePursuit']


@runtime_checkable
class Driver(Protocol):
    """The driver protocol."""

    def command(self, t: float, measurement: Measurement) -> float:
        """Steering angle [rad] (wheeled) or belt speed ratio ε (crawler) at time t [s]."""
        ...


@runtime_checkable
class PlantObserver(Protocol):
    """A driver that also sees the true plant (an oracle; never a production controller).

    :func:`~plow_slip_ros.sim.engine.run` calls :meth:`observe_plant` at every 50 Hz sample
    right before :meth:`command`, with the true plant at that instant.
    """

    def observe_plant(self, view: PlantView) -> None:
        """Take the true plant of this sample (its steady need: ``view.steady_need()``)."""
        ...


@dataclass(frozen=True)
class FixedSteering:
    """An uncontrolled tractor: the command is a constant (for model checks).

    Attributes:
        value: Steering angle [rad] or belt speed ratio [-].
    """

    value: float = 0.0

    def command(self, t: float, measurement: Measurement) -> float:
        """Return the fixed value."""
        return self.value


@dataclass(frozen=True)
class ABLine:
    """A straight guidance line from A to B in ``odom``.

    Attributes:
        ax: A, x [m].
        ay: A, y [m].
        bx: B, x [m].
        by: B, y [m].
    """

    ax: float = 0.0
    ay: float = 0.0
    bx: float = 1.0
    by: float = 0.0

    def __post_init__(self) -> None:
        """Check that A and B differ."""
        if math.hypot(self.bx - self.ax, self.by - self.ay) <= 0.0:
            raise SimParameterError('AB line needs two distinct points')

    @property
    def heading(self) -> float:
        """Direction of the line from A to B [rad]."""
        return math.atan2(self.by - self.ay, self.bx - self.ax)

    def along_and_cross(self, x: float, y: float) -> tuple[float, float]:
        """(distance along the line from A [m], signed offset from it [m], + left of A→B)."""
        h = self.heading
        dx, dy = x - self.ax, y - self.ay
        return dx * math.cos(h) + dy * math.sin(h), -dx * math.sin(h) + dy * math.cos(h)

    def point(self, along: float) -> tuple[float, float]:
        """The point of the line at ``along`` metres from A."""
        h = self.heading
        return self.ax + along * math.cos(h), self.ay + along * math.sin(h)


class PurePursuit:
    """Pure pursuit on a straight AB line, with actuator-like angle and rate limits.

    The goal point G lies on the line ``lookahead`` metres ahead of the projection of C.
    With α the angle of G seen from C relative to the heading and l_d = |CG|:

        κ = 2·sin α / l_d

    Wheeled (bicycle): δ_s = atan(l·κ), l the wheelbase. Crawler: ε = κ·B/2 (a belt speed
    difference that turns about the track centres without slip).

    Args:
        ab_line: The line to hold.
        lookahead: Look-ahead distance along the line [m].
        wheelbase: l [m] (wheeled).
        kind: ``'wheeled'`` or ``'tracked'``.
        gauge: B [m] (tracked).
        max_command: |command| limit [rad or -].
        max_rate: Command rate limit [rad/s or 1/s].
    """

    def __init__(self, ab_line: ABLine, lookahead: float, wheelbase: float = 2.45, *,
                 kind: Literal['wheeled', 'tracked'] = 'wheeled', gauge: float | None = None,
                 max_command: float = 0.6, max_rate: float = 0.5) -> None:
        """Check the arguments; the first call of :meth:`limit` only saturates."""
        if lookahead <= 0.0 or wheelbase <= 0.0 or max_command <= 0.0 or max_rate <= 0.0:
            raise SimParameterError('lookahead, wheelbase and limits must be > 0')
        if kind not in ('wheeled', 'tracked'):
            raise SimParameterError(f"kind must be 'wheeled' or 'tracked', got {kind!r}")
        if kind == 'tracked' and (gauge is None or gauge <= 0.0):
            raise SimParameterError('a tracked pure pursuit needs the gauge B > 0')
        self.ab_line = ab_line
        self.lookahead = lookahead
        self.wheelbase = wheelbase
        self.kind = kind
        self.gauge = gauge
        self.max_command = max_command
        self.max_rate = max_rate
        self._last_t: float | None = None
        self._last_command = 0.0

    @classmethod
    def for_vehicle(cls, vehicle: Vehicle, ab_line: ABLine, lookahead: float) -> PurePursuit:
        """A pure pursuit set up with the vehicle's geometry and actuator limits."""
        act = vehicle.actuator
        if isinstance(vehicle, Crawler):
            return cls(ab_line, lookahead, kind='tracked', gauge=vehicle.gauge,
                       max_command=act.max_value, max_rate=act.max_rate)
        return cls(ab_line, lookahead, vehicle.wheelbase, kind='wheeled',
                   max_command=act.max_value, max_rate=act.max_rate)

    def curvature(self, measurement: Measurement) -> float:
        """Pure pursuit curvature κ = 2·sin α / l_d [1/m] towards the goal point."""
        m = measurement
        return self.curvature_at(m.x, m.y, m.heading)

    def curvature_at(self, x: float, y: float, heading: float) -> float:
        """:meth:`curvature` of C at (x, y) [m] heading θ [rad]."""
        along, _ = self.ab_line.along_and_cross(x, y)
        gx, gy = self.ab_line.point(along + self.lookahead)
        dx, dy = gx - x, gy - y
        alpha = math.atan2(dy, dx) - heading
        return 2.0 * math.sin(alpha) / math.hypot(dx, dy)

    def command_for_curvature(self, curvature: float) -> float:
        """Steering angle atan(l·κ) (wheeled) or belt speed ratio κ·B/2 (tracked)."""
        if self.kind == 'tracked':
            assert self.gauge is not None
            return 0.5 * curvature * self.gauge
        return math.atan(self.wheelbase * curvature)

    def limit(self, t: float, command: float) -> float:
        """Saturate ``command`` and limit its rate since the previous call at time t [s]."""
        target = min(max(command, -self.max_command), self.max_command)
        if self._last_t is not None:
            step = self.max_rate * max(t - self._last_t, 0.0)
            target = min(max(target, self._last_command - step), self._last_command + step)
        self._last_t, self._last_command = t, target
        return target

    def command(self, t: float, measurement: Measurement) -> float:
        """Limited command that steers C towards the goal point."""
        return self.limit(t, self.command_for_curvature(self.curvature(measurement)))
