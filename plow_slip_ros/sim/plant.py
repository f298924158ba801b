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
"""Planar rigid-body dynamics of the plowing tractor with shear-displacement contact.

This is the *plant*: a deliberately different model from the quasi-static slip model that the
node implements (it never imports :mod:`plow_slip_ros.model`). Differences on purpose:
inertia, the Janosi-Hanamoto shear-displacement law integrated along each contact element's
path instead of a pointwise slip-ratio law, Mohr-Coulomb strength with cohesion, patch
lengths that grow with load, a load transfer by the line of draft, a coloured draft.

State in ``odom``: pose (x, y, θ) of C and body velocities (u, v, ω) in ``base_link``:

    m·(u̇ − v·ω) = ΣF_x       m·(v̇ + u·ω) = ΣF_y       I_z·ω̇ = ΣM_z
    ẋ = u·cos θ − v·sin θ    ẏ = u·sin θ + v·cos θ    θ̇ = ω

The supporting surfaces (land and furrow bottom) are horizontal, so the tilt only moves load
between the sides; there is no lateral component of gravity in the plane of motion.

Contact (Wong and Chiang). Each patch (track or tyre) has a heading ψ (the steering angle of a
front wheel, else 0) and its running gear moves rearwards relative to the body at V_b (belt
or rim speed). An element at (ξ, ζ) in the patch frame slips relative to the ground with

    s(ξ, ζ) = R(−ψ)·(u − ω·p_y, v + ω·p_x) − (V_b, 0)

(p its position in ``base_link``). It entered the patch at the front ξ = a/2 and travelled
e = a/2 − ξ, so its shear displacement is (s varies linearly with ξ through ω):

    j_x = s_x·e/V_b        j_y = (s_y + ω·e/2)·e/V_b

and with r = √((j_x/K_x)² + (j_y/K_y)²) the shear stress acts against the slip velocity:

    τ = −τ_max·(1 − exp(−r))·(s_x, c_y·s_y)/|s|,       τ_max = c + p·tan φ

(c_y the lateral strength factor of grousers). Rolling resistance −f·dN along the patch.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from plow_slip_ros.sim.draft import Plow
from plow_slip_ros.sim.errors import SimParameterError
from plow_slip_ros.sim.soil import (
    CONTACT_LENGTH, COHESION, ROLLING, SHEAR_MODULUS_X, SHEAR_MODULUS_Y, TAN_PHI, FieldSoils,
    SoilMap, StrengthField)

GRAVITY = 9.80665  # g [m/s²]
#: Regularisation of |s| in the direction of the shear stress [m/s].
SLIP_SPEED_EPS = 1.0e-3
#: Smallest running-gear speed used for the residence time [m/s].
MIN_BELT_SPEED = 0.05
LEFT, RIGHT = 0, 1
#: Shear stress direction laws (see :meth:`Plant.contact`).
SHEAR_DIRECTIONS = ('slip_velocity', 'displacement')
#: Smallest speed in the relaxation time constant σ/u [m/s].
MIN_RELAXATION_SPEED = 0.1


@dataclass(frozen=True)
class Actuator:
    """Steering actuator: the command is tracked at a limited rate and saturates.

    With the default zero ``dead_time``, ``time_constant``, ``dead_band`` and ``hysteresis``
    it is the ideal rate limiter of :meth:`step`. Otherwise :meth:`start` gives a stateful
    :class:`ActuatorState`: an electro-hydraulic steering valve under a position loop on the
    wheel angle sensor (see there).

    Attributes:
        max_value: |command| limit (rad for a steering angle, - for a belt speed ratio).
        max_rate: Rate limit [unit/s].
        dead_time: Transport delay T_d of the command [s] (CAN bus, controller cycle, valve
            spool). Issue 9 range 50-150 ms; typical value, assumed.
        time_constant: First-order lag τ_a of the actuator [s] (issue 9 range 0.1-0.3 s;
            Bevly et al. 2002, ASME J. Dyn. Sys. Meas. Control 124, identify tractor
            steering as a low-order lag with a delay; the value itself: typical, assumed).
        dead_band: The valve stays closed while |target − angle| <= dead band [unit]
            (issue 9 range 0.5-1 deg; typical value, assumed).
        hysteresis: Total play (backlash) between the cylinder and the wheel [unit]
            (steering linkage play; typical value, assumed).
    """

    max_value: float
    max_rate: float
    dead_time: float = 0.0
    time_constant: float = 0.0
    dead_band: float = 0.0
    hysteresis: float = 0.0

    def __post_init__(self) -> None:
        """Check the limits."""
        if self.max_value <= 0.0 or self.max_rate <= 0.0:
            raise SimParameterError('actuator limits must be > 0')
        for name in ('dead_time', 'time_constant', 'dead_band', 'hysteresis'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise SimParameterError(f'actuator {name} must be >= 0, got {value}')

    @property
    def is_ideal(self) -> bool:
        """True when the actuator is the plain rate limiter (no delay, lag, band or play)."""
        return (self.dead_time == 0.0 and self.time_constant == 0.0 and self.dead_band == 0.0
                and self.hysteresis == 0.0)

    def step(self, position: float, command: float, dt: float) -> float:
        """Position after dt [s] moving towards the saturated command at the rate limit."""
        target = min(max(command, -self.max_value), self.max_value)
        delta = min(max(target - position, -self.max_rate * dt), self.max_rate * dt)
        return position + delta

    def steps(self, position: float, command: float, dt: float, count: int) -> float:
        """Position after ``count`` :meth:`step` calls of dt [s] with the same command."""
        target = min(max(command, -self.max_value), self.max_value)
        limit = self.max_rate * dt
        for _ in range(count):
            position = position + min(max(target - position, -limit), limit)
        return position

    def start(self, position: float, dt: float) -> ActuatorState:
        """A stateful actuator at rest at ``position``, stepped every ``dt`` [s]."""
        return ActuatorState(self, position, dt)


class ActuatorState:
    """The running state of a non-ideal :class:`Actuator` (one call of :meth:`step` per dt).

    Per step, with the command delayed by n_d = round(T_d/dt) steps and saturated (target r),
    the wheel angle δ (what the angle sensor reads) and the cylinder position p:

        e = r − δ,   e_b = sign(e)·max(|e| − dead band, 0)
        ṗ = clip(e_b/τ_a, ±max_rate)          (τ_a = 0: p moves by e_b, rate limited)
        δ = p − h/2 if p − δ > h/2;  δ = p + h/2 if δ − p > h/2;  else δ holds

    (h the hysteresis: play between cylinder and wheel, inside the position loop).

    Args:
        actuator: The limits and dynamics.
        position: Initial wheel angle and cylinder position (and the delayed commands).
        dt: Step [s].
    """

    def __init__(self, actuator: Actuator, position: float, dt: float) -> None:
        """Fill the delay line with the initial position."""
        self.actuator = actuator
        self.dt = dt
        self.delay = [float(position)] * max(int(round(actuator.dead_time / dt)), 0)
        self.cylinder = float(position)
        self.position = float(position)

    def steps(self, command: float, count: int) -> float:
        """``count`` :meth:`step` calls with the same command; the new wheel angle."""
        for _ in range(count):
            self.step(command)
        return self.position

    def step(self, command: float) -> float:
        """Advance one step with ``command`` entering the delay line; the new wheel angle."""
        a, dt = self.actuator, self.dt
        if self.delay:
            self.delay.append(float(command))
            command = self.delay.pop(0)
        target = min(max(command, -a.max_value), a.max_value)
        error = target - self.position
        excess = max(abs(error) - a.dead_band, 0.0)
        error = math.copysign(excess, error)
        rate = error / a.time_constant if a.time_constant > 0.0 else error / dt
        rate = min(max(rate, -a.max_rate), a.max_rate)
        self.cylinder += rate * dt
        half = 0.5 * a.hysteresis
        if self.cylinder - self.position > half:
            self.position = self.cylinder - half
        elif self.position - self.cylinder > half:
            self.position = self.cylinder + half
        return self.position


@dataclass(frozen=True)
class Crawler:
    """A caterpillar tractor with two tracks and a locked drive.

    Steering by belt speeds V_t·(1 ∓ ε) (left/right): ε > 0 turns left.

    Attributes:
        mass: m [kg].
        yaw_inertia: I_z about C [kg·m²].
        gauge: B, track centre to track centre [m].
        cog_height: h [m].
        track_length: L [m].
        track_width: b [m].
        track_x_offset: Track centre ahead of C [m].
        lateral_strength: c_y, lateral over longitudinal shear strength of the grousers [-].
        elements_along: Elements along each track.
        elements_across: Elements across each track.
        actuator: Limits of the belt speed ratio ε.
        shear_direction: Direction of the shear stress: ``'slip_velocity'`` (against the
            element's slip velocity, Wong and Chiang 2001 for tracks) or ``'displacement'``
            (along the shear displacement vector (j_x/K_x, j_y/K_y): the brush-model
            behaviour of a tyre, Pacejka 2012 §3, with a finite cornering stiffness at zero
            traction, see :meth:`Plant.contact`).
        relaxation_length: σ [m]: the lateral slip of each patch lags the kinematic one
            by a first order in travelled distance (Pacejka 2012 §7.2), time constant σ/u;
            0 = no lag.
    """

    mass: float
    yaw_inertia: float
    gauge: float
    cog_height: float
    track_length: float
    track_width: float
    track_x_offset: float = 0.0
    lateral_strength: float = 1.0
    elements_along: int = 24
    elements_across: int = 3
    actuator: Actuator = Actuator(0.3, 0.5)
    shear_direction: Literal['slip_velocity', 'displacement'] = 'slip_velocity'
    relaxation_length: float = 0.0

    kind: Literal['tracked'] = field(default='tracked', init=False)

    def __post_init__(self) -> None:
        """Check the physical ranges."""
        _check_positive(self, 'mass', 'yaw_inertia', 'gauge', 'track_length', 'track_width',
                        'lateral_strength')
        if self.cog_height < 0.0:
            raise SimParameterError('cog height must be >= 0 m')
        if self.elements_along < 1 or self.elements_across < 1:
            raise SimParameterError('at least one contact element per direction')
        if self.shear_direction not in SHEAR_DIRECTIONS:
            raise SimParameterError(f'shear direction must be one of {SHEAR_DIRECTIONS}, '
                                    f'got {self.shear_direction!r}')
        if not (math.isfinite(self.relaxation_length) and self.relaxation_length >= 0.0):
            raise SimParameterError('relaxation length must be >= 0 m')

    @property
    def weight(self) -> float:
        """G = m·g [N]."""
        return self.mass * GRAVITY


@dataclass(frozen=True)
class Wheeled:
    """A four-wheel tractor, front wheels steered, all four driven at one rim speed.

    Both front wheels turn by the same angle δ_s (no Ackermann geometry); a locked four-wheel
    drive without front lead. The patch length grows with the wheel load and on loose soil.

    Attributes:
        mass: m [kg].
        yaw_inertia: I_z about C [kg·m²].
        gauge: B [m].
        cog_height: h [m].
        cog_to_front_axle: x_f [m].
        cog_to_rear_axle: x_r [m] (the rear axle is at −x_r).
        front_contact_length: Patch length of a front tyre at its static load [m].
        front_contact_width: Patch width of a front tyre [m].
        rear_contact_length: Patch length of a rear tyre at its static load [m].
        rear_contact_width: Patch width of a rear tyre [m].
        contact_length_exponent: p in a = a_ref·(N/N_ref)^p·c_soil.
        tyre_lateral_shear: Lateral carcass compliance as a shear length added to K_y [m].
        elements_along: Elements along each patch.
        elements_across: Elements across each patch.
        actuator: Limits of the steering angle δ_s [rad, rad/s].
        shear_direction: Direction of the shear stress: ``'slip_velocity'`` (against the
            element's slip velocity, Wong and Chiang 2001 for tracks) or ``'displacement'``
            (along the shear displacement vector (j_x/K_x, j_y/K_y): the brush-model
            behaviour of a tyre, Pacejka 2012 §3, with a finite cornering stiffness at zero
            traction, see :meth:`Plant.contact`).
        relaxation_length: σ [m]: the lateral slip of each patch lags the kinematic one
            by a first order in travelled distance (Pacejka 2012 §7.2), time constant σ/u;
            0 = no lag.
    """

    mass: float
    yaw_inertia: float
    gauge: float
    cog_height: float
    cog_to_front_axle: float
    cog_to_rear_axle: float
    front_contact_length: float
    front_contact_width: float
    rear_contact_length: float
    rear_contact_width: float
    contact_length_exponent: float = 0.5
    tyre_lateral_shear: float = 0.03
    elements_along: int = 12
    elements_across: int = 2
    actuator: Actuator = Actuator(0.6, 0.5)
    shear_direction: Literal['slip_velocity', 'displacement'] = 'slip_velocity'
    relaxation_length: float = 0.0

    kind: Literal['wheeled'] = field(default='wheeled', init=False)

    def __post_init__(self) -> None:
        """Check the physical ranges."""
        _check_positive(self, 'mass', 'yaw_inertia', 'gauge', 'cog_to_front_axle',
                        'cog_to_rear_axle', 'front_contact_length', 'front_contact_width',
                        'rear_contact_length', 'rear_contact_width')
        if self.cog_height < 0.0 or self.tyre_lateral_shear < 0.0:
            raise SimParameterError('cog height and tyre lateral shear must be >= 0 m')
        if self.contact_length_exponent < 0.0:
            raise SimParameterError('contact length exponent must be >= 0')
        if self.elements_along < 1 or self.elements_across < 1:
            raise SimParameterError('at least one contact element per direction')
        if self.shear_direction not in SHEAR_DIRECTIONS:
            raise SimParameterError(f'shear direction must be one of {SHEAR_DIRECTIONS}, '
                                    f'got {self.shear_direction!r}')
        if not (math.isfinite(self.relaxation_length) and self.relaxation_length >= 0.0):
            raise SimParameterError('relaxation length must be >= 0 m')

    @property
    def weight(self) -> float:
        """G = m·g [N]."""
        return self.mass * GRAVITY

    @property
    def wheelbase(self) -> float:
        """Wheelbase l = x_f + x_r [m]."""
        return self.cog_to_front_axle + self.cog_to_rear_axle

    @property
    def front_load_share(self) -> float:
        """Static share of the weight on the front axle, x_r/l."""
        return self.cog_to_rear_axle / self.wheelbase


Vehicle = Crawler | Wheeled


def _check_positive(obj: object, *names: str) -> None:
    for name in names:
        if not getattr(obj, name) > 0.0:
            raise SimParameterError(f'{name} must be > 0, got {getattr(obj, name)}')


def side_loads(weight: float, cog_height: float, gauge: float,
               roll: float) -> tuple[float, float]:
    """Normal loads of the left and right side [N] of a tractor tilted by its roll.

    N_right = G·(cos α/2 + h·sin α/B),  N_left = G·(cos α/2 − h·sin α/B) (REP 103: α > 0 is
    right side down).
    """
    base = 0.5 * math.cos(roll)
    shift = cog_height * math.sin(roll) / gauge
    return weight * (base - shift), weight * (base + shift)


class ContactFrame:
    """Geometry, loads and soil of all n elements, held during a few time steps.

    Per element: position (px, py) in ``base_link`` [m], patch heading (cos, sin), belt speed
    [m/s], travel e from the patch front [m], 1/K_x and 1/K_y [1/m], τ_max·dA [N], f·dN [N].
    ``linear`` (4n × 4) maps (u, v, ω, 1) to the stacked (s_x, s_y, j_x/K_x, j_y/K_y);
    ``weights`` (3 × 2n) maps the stacked patch-frame element forces to (ΣF_x, ΣF_y, ΣM_z);
    ``rolling`` (3,) is the resultant of the rolling resistance; ``patch_lateral``
    (patches × 3) maps (u, v, ω) to the lateral slip velocity of each patch centre in its
    own frame, ``lag_gain`` (n,) = e/(V_b·K_y) (for the relaxation, see :meth:`Plant.contact`).
    """

    __slots__ = ('px', 'py', 'cos', 'sin', 'belt', 'travel', 'inv_kx', 'inv_ky',
                 'strength_area', 'rolling_load', 'lateral', 'linear', 'weights', 'rolling',
                 'n', 'patch_loads', 'mu_side', 'f_side', 'k_side', 'by_displacement',
                 'patch_lateral', 'lag_gain', 'pid')


class Plant:
    """Contact model of one tractor on one field; evaluates the forces of all elements.

    Args:
        vehicle: The tractor.
        soils: Soils under the left and right running gear.
        plow: The plow (only its line-of-draft height is used here, for load transfer).
        strength: Optional spatial variation of the soil strength along the field: a
            :class:`~plow_slip_ros.sim.soil.StrengthField` that multiplies τ_max of every
            element at its ``odom`` x (None: the soils as they are).
    """

    def __init__(self, vehicle: Vehicle, soils: FieldSoils, plow: Plow,
                 strength: StrengthField | None = None) -> None:
        """Lay out the contact elements of every patch."""
        self.vehicle = vehicle
        self.soil_map = SoilMap(soils)
        self.strength = strength
        self.by_displacement = vehicle.shear_direction == 'displacement'
        self.draft_height = plow.draft_height
        v = vehicle
        half = 0.5 * v.gauge
        if isinstance(v, Crawler):
            # (x, y, reference length, width, side, steered, axle share)
            patches = [(v.track_x_offset, half, v.track_length, v.track_width, LEFT, False),
                       (v.track_x_offset, -half, v.track_length, v.track_width, RIGHT, False)]
            n_a, n_w = v.elements_along, v.elements_across
        else:
            xf, xr = v.cog_to_front_axle, -v.cog_to_rear_axle
            patches = [
                (xf, half, v.front_contact_length, v.front_contact_width, LEFT, True),
                (xf, -half, v.front_contact_length, v.front_contact_width, RIGHT, True),
                (xr, half, v.rear_contact_length, v.rear_contact_width, LEFT, False),
                (xr, -half, v.rear_contact_length, v.rear_contact_width, RIGHT, False)]
            n_a, n_w = v.elements_along, v.elements_across
        self.n_patches = len(patches)
        self.patch_x = np.array([p[0] for p in patches])
        self.patch_y = np.array([p[1] for p in patches])
        self.patch_length_ref = np.array([p[2] for p in patches])
        self.patch_width = np.array([p[3] for p in patches])
        self.patch_side = np.array([p[4] for p in patches], dtype=np.intp)
        self.patch_steered = np.array([p[5] for p in patches])
        # Unit element coordinates: midpoints of n_a × n_w cells of a unit patch.
        xi = 0.5 - (np.arange(n_a) + 0.5) / n_a          # front (+0.5) to rear (−0.5)
        zeta = (np.arange(n_w) + 0.5) / n_w - 0.5
        xi_u, zeta_u = (g.ravel() for g in np.meshgrid(xi, zeta, indexing='ij'))
        self.elements_per_patch = n_a * n_w
        self.pid = np.repeat(np.arange(self.n_patches), self.elements_per_patch)
        self.xi_unit = np.tile(xi_u, self.n_patches)
        self.zeta_unit = np.tile(zeta_u, self.n_patches)
        self.weight_fraction = 1.0 / self.elements_per_patch
        self.side = self.patch_side[self.pid]
        self.steered = self.patch_steered[self.pid]
        self.is_left = self.side == LEFT
        self.is_right = ~self.is_left
        # Static loads (roll 0, no draft) for the tyre patch length law.
        self.reference_loads = self.patch_loads(0.0, 0.0)
        self.lateral = (v.lateral_strength if isinstance(v, Crawler) else 1.0)
        self.extra_ky = 0.0 if isinstance(v, Crawler) else v.tyre_lateral_shear

    # ----------------------------------------------------------------- loads and geometry
    def patch_loads(self, roll: float, draft: float) -> np.ndarray:
        """Normal load of each patch [N] at roll α [rad] and draft D [N].

        Sides from :func:`side_loads`; a wheeled tractor splits each side by the static front
        share and moves D·h_d/l (h_d the line-of-draft height) from the front to the rear.
        """
        v = self.vehicle
        n_left, n_right = side_loads(v.weight, v.cog_height, v.gauge, roll)
        if isinstance(v, Crawler):
            return np.array([n_left, n_right])
        share = v.front_load_share
        transfer = 0.5 * draft * self.draft_height / v.wheelbase
        return np.array([share * n_left - transfer, share * n_right - transfer,
                         (1.0 - share) * n_left + transfer, (1.0 - share) * n_right + transfer])

    def frame(self, x: float, y: float, heading: float, roll: float, draft: float,
              steering: float, track_speed: float, speed_ratio: float) -> ContactFrame:
        """Everything about the elements that does not depend on the body velocities.

        Args:
            x: C in ``odom`` [m].
            y: C in ``odom`` [m].
            heading: θ [rad].
            roll: α [rad].
            draft: Current draft D [N] (load transfer).
            steering: Front wheel angle δ_s [rad] (wheeled).
            track_speed: Running gear speed V_t [m/s].
            speed_ratio: Belt speed ratio ε (crawler): V_b = V_t·(1 ∓ ε) left/right.
        """
        loads = np.maximum(self.patch_loads(roll, draft), 0.0)
        ref_length = self.patch_length_ref
        # Soil under every element, sampled along the field at the reference geometry.
        ch, sh = math.cos(heading), math.sin(heading)
        bx = self.patch_x[self.pid] + self.xi_unit * ref_length[self.pid]
        by = self.patch_y[self.pid] + self.zeta_unit * self.patch_width[self.pid]
        element_x = x + ch * bx - sh * by
        soil = self.soil_map.lookup(self.side, element_x)
        if isinstance(self.vehicle, Crawler):
            length = ref_length
            belt = track_speed * np.where(self.patch_side == LEFT, 1.0 - speed_ratio,
                                          1.0 + speed_ratio)
        else:
            centre = self.soil_map.lookup(self.patch_side, x + ch * self.patch_x
                                          - sh * self.patch_y)
            length = (ref_length * (loads / self.reference_loads)
                      ** self.vehicle.contact_length_exponent * centre[:, CONTACT_LENGTH])
            belt = np.full(self.n_patches, track_speed)
        area = length * self.patch_width
        pressure = loads / area
        e_len = length[self.pid]
        xi = self.xi_unit * e_len
        zeta = self.zeta_unit * self.patch_width[self.pid]
        psi = np.where(self.steered, steering, 0.0)
        c, s = np.cos(psi), np.sin(psi)
        f = ContactFrame()
        f.n = n = xi.size
        f.cos, f.sin = c, s
        f.px = px = self.patch_x[self.pid] + c * xi - s * zeta
        f.py = py = self.patch_y[self.pid] + s * xi + c * zeta
        f.belt = belt[self.pid]
        f.travel = travel = 0.5 * e_len - xi
        residence = travel / np.maximum(f.belt, MIN_BELT_SPEED)
        f.inv_kx = 1.0 / soil[:, SHEAR_MODULUS_X]
        f.inv_ky = 1.0 / (soil[:, SHEAR_MODULUS_Y] + self.extra_ky)
        d_area = area[self.pid] * self.weight_fraction
        d_load = loads[self.pid] * self.weight_fraction
        tau_max = soil[:, COHESION] + pressure[self.pid] * soil[:, TAN_PHI]
        if self.strength is not None:
            tau_max = tau_max * self.strength.factor(element_x)
        f.strength_area = tau_max * d_area
        f.rolling_load = soil[:, ROLLING] * d_load
        f.lateral = self.lateral
        f.patch_loads = loads
        f.by_displacement = self.by_displacement
        f.pid = self.pid
        f.lag_gain = residence * f.inv_ky
        cp, sp = np.cos(np.where(self.patch_steered, steering, 0.0)), \
            np.sin(np.where(self.patch_steered, steering, 0.0))
        f.patch_lateral = np.stack([-sp, cp, cp * self.patch_x + sp * self.patch_y], axis=1)
        # Linear forms in (u, v, ω, 1):
        #   s_x = c·u + s·v + ω·(s·p_x − c·p_y) − V_b,   s_y = −s·u + c·v + ω·(c·p_x + s·p_y)
        #   j_x/K_x = s_x·e/(V_b·K_x),                    j_y/K_y = (s_y + ω·e/2)·e/(V_b·K_y)
        arm_x = s * px - c * py
        arm_y = c * px + s * py
        lin = np.zeros((4 * n, 4))
        lin[:n, 0], lin[:n, 1], lin[:n, 2], lin[:n, 3] = c, s, arm_x, -f.belt
        lin[n:2 * n, 0], lin[n:2 * n, 1], lin[n:2 * n, 2] = -s, c, arm_y
        lin[2 * n:3 * n] = lin[:n] * (residence * f.inv_kx)[:, None]
        lin[3 * n:] = lin[n:2 * n]
        lin[3 * n:, 2] += 0.5 * travel
        lin[3 * n:] *= (residence * f.inv_ky)[:, None]
        f.linear = lin
        # Body resultants of patch-frame element forces (f_x, f_y):
        #   F_x = Σ c·f_x − s·f_y,  F_y = Σ s·f_x + c·f_y,  M = Σ arm_x·f_x + arm_y·f_y
        weights = np.empty((3, 2 * n))
        weights[0, :n], weights[1, :n], weights[2, :n] = c, s, arm_x
        weights[0, n:], weights[1, n:], weights[2, n:] = -s, c, arm_y
        f.rolling = weights[:, :n] @ f.rolling_load
        weights[:, n:] *= self.lateral
        f.weights = weights
        # Truth: effective peak friction coefficient, rolling resistance and K_x per side.
        load_l, load_r = d_load[self.is_left].sum(), d_load[self.is_right].sum()
        f.mu_side = (_ratio(f.strength_area[self.is_left].sum(), load_l),
                     _ratio(f.strength_area[self.is_right].sum(), load_r))
        f.f_side = (_ratio(f.rolling_load[self.is_left].sum(), load_l),
                    _ratio(f.rolling_load[self.is_right].sum(), load_r))
        f.k_side = (float(np.mean(soil[self.is_left, SHEAR_MODULUS_X])),
                    float(np.mean(soil[self.is_right, SHEAR_MODULUS_X])))
        return f

    # ------------------------------------------------------------------------- forces
    @staticmethod
    def contact(f: ContactFrame, u: float, v: float, w: float,
                lagged: np.ndarray | None = None) -> tuple[float, float, float]:
        """Friction and rolling resistance of all elements at body velocities (u, v, ω).

        The law of the module docstring, evaluated through the frame's linear forms. Slip
        velocity direction (default): with t = −(1 − exp(−r))·τ_max·dA/|s| the patch-frame
        element force is (t·s_x − f·dN, c_y·t·s_y). Displacement direction (tyres): with
        t = −(1 − exp(−r))·τ_max·dA/r the force is (t·j_x/K_x − f·dN, c_y·t·j_y/K_y); at small
        j it is linear in j (a finite cornering stiffness ≈ μ·a/(2·K_y) per unit load for a
        patch of length a at zero traction), the slip velocity law instead tends to f/δ.

        Relaxation: with ``lagged`` (per patch, the lagged lateral slip velocity v'_y [m/s])
        every element's lateral slip s_y and j_y/K_y are shifted by v'_y − v_y of its patch
        (v_y = ``patch_lateral``·(u, v, ω), the kinematic one), i.e. the steady law at the
        lagged slip angle; the caller integrates σ·dv'_y/dt = u·(v_y − v'_y).

        Returns:
            (ΣF_x [N], ΣF_y [N], ΣM_z about C [N·m]) in ``base_link``.
        """
        n = f.n
        sj = f.linear @ np.array((u, v, w, 1.0))
        if lagged is not None:
            shift = (lagged - f.patch_lateral @ np.array((u, v, w)))[f.pid]
            sj[n:2 * n] += shift
            sj[3 * n:] += shift * f.lag_gain
        sq = sj * sj
        r = np.sqrt(sq[2 * n:3 * n] + sq[3 * n:])
        if f.by_displacement:
            t = np.expm1(-r) * f.strength_area / np.maximum(r, 1e-300)
            ts = sj[2 * n:].reshape(2, n) * t
        else:
            t = (np.expm1(-r) * f.strength_area
                 / np.sqrt(sq[:n] + sq[n:2 * n] + SLIP_SPEED_EPS ** 2))
            ts = sj[:2 * n].reshape(2, n) * t
        out = f.weights @ ts.ravel() - f.rolling
        return float(out[0]), float(out[1]), float(out[2])

    @staticmethod
    def contact_reference(f: ContactFrame, u: float, v: float, w: float,
                          lagged: np.ndarray | None = None) -> tuple[float, float, float]:
        """The same as :meth:`contact`, written element by element (slow; for tests)."""
        gx = u - w * f.py
        gy = v + w * f.px
        sx = f.cos * gx + f.sin * gy - f.belt
        sy = f.cos * gy - f.sin * gx
        if lagged is not None:
            sy = sy + (lagged - f.patch_lateral @ np.array((u, v, w)))[f.pid]
        residence = f.travel / np.maximum(f.belt, MIN_BELT_SPEED)
        jx = sx * residence
        jy = (sy + 0.5 * w * f.travel) * residence
        r = np.hypot(jx * f.inv_kx, jy * f.inv_ky)
        mob = 1.0 - np.exp(-r)
        if f.by_displacement:
            scale = np.where(r > 0.0, mob / np.maximum(r, 1e-300), 1.0) * f.strength_area
            fx = -scale * jx * f.inv_kx - f.rolling_load
            fy = -f.lateral * scale * jy * f.inv_ky
        else:
            speed = np.sqrt(sx * sx + sy * sy + SLIP_SPEED_EPS ** 2)
            fx = -mob * f.strength_area * sx / speed - f.rolling_load
            fy = -f.lateral * mob * f.strength_area * sy / speed
        fbx = f.cos * fx - f.sin * fy
        fby = f.sin * fx + f.cos * fy
        return (float(fbx.sum()), float(fby.sum()),
                float(np.sum(f.px * fby - f.py * fbx)))

    def relaxation_rate(self, u: float) -> float:
        """u/σ [1/s] of the lateral relaxation (0 without a relaxation length)."""
        sigma = self.vehicle.relaxation_length
        return max(abs(u), MIN_RELAXATION_SPEED) / sigma if sigma > 0.0 else 0.0


def _ratio(num: float, den: float) -> float:
    return float(num / den) if den > 0.0 else 0.0
