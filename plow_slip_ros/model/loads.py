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
"""External loads on the tractor (docs/model.md §1)."""
from __future__ import annotations

import math
from dataclasses import dataclass

from plow_slip_ros.errors import InputError
from plow_slip_ros.model.params import Params


@dataclass(frozen=True)
class HitchLoad:
    """Force the implement exerts ON the tractor at point K of base_link.

    Attributes:
        force: (F_x, F_y) [N] in base_link; a draft is F_x < 0.
        point: K = (x_K, y_K) [m] in base_link.
        torque: measured torque T_z about K [N m].
    """

    force: tuple[float, float]
    point: tuple[float, float] = (0.0, 0.0)
    torque: float = 0.0

    def __post_init__(self) -> None:
        """Check that every component is a finite number."""
        try:
            fx, fy = (float(v) for v in self.force)
            x, y = (float(v) for v in self.point)
            tz = float(self.torque)
        except (TypeError, ValueError) as err:
            raise InputError(f'hitch load: force and point must be pairs of numbers ({err})') \
                from err
        if not all(math.isfinite(v) for v in (fx, fy, x, y, tz)):
            raise InputError('hitch load: force, point and torque must be finite')
        object.__setattr__(self, 'force', (fx, fy))
        object.__setattr__(self, 'point', (x, y))
        object.__setattr__(self, 'torque', tz)

    @property
    def moment_about_c(self) -> float:
        """M_K = x_K F_y - y_K F_x + T_z [N m] (docs/model.md §1)."""
        return self.point[0] * self.force[1] - self.point[1] * self.force[0] + self.torque

    @classmethod
    def plow(cls, params: Params, resultant: float) -> HitchLoad:
        """The paper's plow force of magnitude P at its centre of resistance (docs/model.md §1).

        F_x = -P cos(beta), F_y = s (P sin(beta) - R_o), s = +1 for a right-turning moldboard
        with the furrow on the right (the plow is pushed left), -1 otherwise. A negative
        ``plow.landside_force`` means a landside sized so that R_o = P sin(beta).
        """
        if not math.isfinite(resultant) or resultant < 0.0:
            raise InputError(f'plow force must be a finite number >= 0 N, got {resultant!r}')
        pl = params.plow
        lateral = resultant * math.sin(pl.beta)
        landside = lateral if pl.landside_force < 0.0 else pl.landside_force
        sign = 1.0 if params.field.furrow_side == 'right' else -1.0
        return cls(force=(-resultant * math.cos(pl.beta), sign * (lateral - landside)),
                   point=(pl.x, pl.y))
