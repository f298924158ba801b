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
"""Named simulation scenarios: a tractor, its field, its plow, its sensors and its driver.

Each scenario has a one-paragraph description (:mod:`~plow_slip_ros.sim.scenario_table`,
repeated in ``SCENARIOS.md``). Build variants with :func:`dataclasses.replace`, e.g.
``replace(get_scenario('symmetric_control'), plow=replace(plow, draft_noise=0.0))``;
:meth:`Scenario.with_event_at` moves a scenario's events along the field (a shorter pass).
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from types import MappingProxyType
from typing import Literal

from plow_slip_ros.sim.draft import TEXTURE_FACTOR, DepthChange, Hitch, Plow, ThreePointHitch
from plow_slip_ros.sim.driver import ABLine, Driver, FixedSteering, PurePursuit
from plow_slip_ros.sim.errors import SimParameterError, UnknownScenarioError
from plow_slip_ros.sim.plant import Actuator, Crawler, Vehicle, Wheeled
from plow_slip_ros.sim.scenario_table import DESCRIPTIONS
from plow_slip_ros.sim.sensors import FaultWindow, GnssSpec, SensorSpec
from plow_slip_ros.sim.soil import FieldSoils, Soil, SoilChange, SoilStrip, SoilVariation


@dataclass(frozen=True)
class Scenario:
    """Everything a run needs besides duration, seed and (optionally) the driver.

    Attributes:
        name: Identifier (bag names, ``simulate``).
        description: One paragraph for humans.
        vehicle: The tractor.
        soils: Soils under the left and right running gear along the field.
        plow: The plow.
        hitch: The hitch point (wrench sensor) in ``base_link``.
        track_speed: V_t, the running gear speed set by the governor [m/s].
        roll: Mean roll α [rad] (REP 103: positive right side down).
        roll_noise: Std of the roll variation [rad] (second-order low-pass, 1 s).
        control: Default driver: ``'fixed'`` (FixedSteering(command)) or ``'pure_pursuit'``.
        command: The fixed command, and the initial actuator position.
        ab_line: Guidance line of the pure pursuit driver.
        lookahead: Pure pursuit look-ahead [m].
        sensors: Sensor noise levels.
        cross_slope: Slope of the field across the pass [rad], + falling to the right of
            A→B (−y of ``odom``): it adds to the roll and pulls the tractor downhill with
            m·g·sin(slope). Issue 9: 1-5 %; typical value, assumed.
        soil_variation: Spatially correlated strength variation along the field (None: off).
        linkage: The plow on a three-point hitch with its own yaw (None: rigidly mounted, the
            force acts at K).
        gnss: RTK-GNSS as the guidance position and heading (None: the odometry pose).
        pass_length: Length of the AB pass the scenario is meant for [m] (0: unspecified);
            see :attr:`pass_duration`.
        faults: Fault windows in time (:class:`~plow_slip_ros.sim.sensors.FaultWindow`):
            a ``'wrench_dropout'`` silences the hitch wrench (and the draft pins), a
            ``'solver_failure'`` window is only exposed, for the pipeline to inject.
    """

    name: str
    description: str
    vehicle: Vehicle
    soils: FieldSoils
    plow: Plow
    hitch: Hitch
    track_speed: float = 2.2
    roll: float = 0.0
    roll_noise: float = 0.0
    control: Literal['fixed', 'pure_pursuit'] = 'fixed'
    command: float = 0.0
    ab_line: ABLine = field(default_factory=ABLine)
    lookahead: float = 4.0
    sensors: SensorSpec = field(default_factory=SensorSpec)
    cross_slope: float = 0.0
    soil_variation: SoilVariation | None = None
    linkage: ThreePointHitch | None = None
    gnss: GnssSpec | None = None
    pass_length: float = 0.0
    faults: tuple[FaultWindow, ...] = ()

    def __post_init__(self) -> None:
        """Check the ranges."""
        if not all(isinstance(f, FaultWindow) for f in self.faults):
            raise SimParameterError('faults must be FaultWindow objects')
        if not (math.isfinite(self.cross_slope) and abs(self.cross_slope) < 0.2):
            raise SimParameterError('|cross slope| must be < 0.2 rad')
        if not (math.isfinite(self.pass_length) and self.pass_length >= 0.0):
            raise SimParameterError('pass length must be >= 0 m')
        if self.track_speed <= 0.0:
            raise SimParameterError('track speed must be > 0 m/s')
        if abs(self.roll) >= 0.5 or self.roll_noise < 0.0:
            raise SimParameterError('|roll| must be < 0.5 rad and its noise >= 0')
        if self.control not in ('fixed', 'pure_pursuit'):
            raise SimParameterError(f"control must be 'fixed' or 'pure_pursuit', "
                                    f'got {self.control!r}')
        if self.lookahead <= 0.0:
            raise SimParameterError('lookahead must be > 0 m')

    @property
    def kind(self) -> Literal['tracked', 'wheeled']:
        """``'tracked'`` or ``'wheeled'``."""
        return self.vehicle.kind

    @property
    def pass_duration(self) -> float:
        """Simulated time [s] to cover :attr:`pass_length` at 90 % of the track speed, +5 s.

        0.0 when the pass length is unspecified.
        """
        if self.pass_length <= 0.0:
            return 0.0
        return math.ceil(self.pass_length / (0.9 * self.track_speed)) + 5.0

    @property
    def realism(self) -> bool:
        """True when any realism option of issue 9 is on (see :data:`FIELD_SCENARIOS`)."""
        v = self.vehicle
        return bool(self.cross_slope != 0.0 or self.soil_variation or self.linkage
                    or self.gnss or not v.actuator.is_ideal or v.relaxation_length > 0.0
                    or v.shear_direction != 'slip_velocity' or self.plow.lowering_time > 0.0
                    or self.plow.draft_noise_fast > 0.0)

    @property
    def event_x(self) -> float | None:
        """``odom`` x [m] of the first event along the field (None: no event).

        The events are the soil changes under either side and the plow's depth changes.
        """
        xs = [c.x_start for strip in (self.soils.left, self.soils.right) for c in strip.changes]
        xs += [c.x_start for c in self.plow.depth_changes]
        return min(xs) if xs else None

    def with_event_at(self, x: float) -> Scenario:
        """The same scenario with its events moved along the field, the first one to x [m].

        Every soil change and depth change moves by x − :attr:`event_x` (their distances
        to each other stay); the fault windows (in time) do not move. For a shorter pass:
        e.g. ``get_scenario('field_wheeled_draft_step').with_event_at(75.0)``.

        Raises:
            SimParameterError: The scenario has no event, or x is not finite.
        """
        first = self.event_x
        if first is None:
            raise SimParameterError(f'scenario {self.name!r} has no event along the field')
        if not (isinstance(x, (int, float)) and math.isfinite(x)):
            raise SimParameterError(f'event position must be a finite x [m], got {x!r}')
        shift = float(x) - first

        def moved(strip: SoilStrip) -> SoilStrip:
            return replace(strip, changes=tuple(replace(c, x_start=c.x_start + shift)
                                                for c in strip.changes))

        plow = replace(self.plow, depth_changes=tuple(
            replace(c, x_start=c.x_start + shift) for c in self.plow.depth_changes))
        return replace(self, soils=FieldSoils(moved(self.soils.left), moved(self.soils.right)),
                       plow=plow)

    def fault_windows(self, kind: str) -> tuple[FaultWindow, ...]:
        """The fault windows of one kind (``'wrench_dropout'`` or ``'solver_failure'``)."""
        return tuple(f for f in self.faults if f.kind == kind)

    def nominal_draft(self) -> float:
        """ASAE draft [N] at 90 % of the track speed (scales the wrench noise)."""
        return self.plow.mean_draft(0.9 * self.track_speed)

    def default_driver(self) -> Driver:
        """A fresh driver of the kind named by :attr:`control`."""
        if self.control == 'pure_pursuit':
            return PurePursuit.for_vehicle(self.vehicle, self.ab_line, self.lookahead)
        return FixedSteering(self.command)


# --------------------------------------------------------------------------- soils
#: Firm loam stubble (land side).
LOAM_STUBBLE = Soil(cohesion=5.0e3, friction_angle=math.radians(32.0), shear_modulus_x=0.011,
                    shear_modulus_y=0.011, rolling_resistance=0.08)
#: Furrow bottom: smeared, wetter, lower strength, more rolling resistance, longer patch.
FURROW_BOTTOM = Soil(cohesion=3.0e3, friction_angle=math.radians(28.0), shear_modulus_x=0.014,
                     shear_modulus_y=0.014, rolling_resistance=0.11, contact_length_factor=1.15)
#: Wet furrow bottom (after the soil change).
WET_FURROW = Soil(cohesion=2.0e3, friction_angle=math.radians(24.0), shear_modulus_x=0.018,
                  shear_modulus_y=0.018, rolling_resistance=0.14, contact_length_factor=1.2)
#: Wet loam on the land side (the wet patch): weaker and looser than the stubble.
WET_LOAM = Soil(cohesion=3.0e3, friction_angle=math.radians(26.0), shear_modulus_x=0.018,
                shear_modulus_y=0.018, rolling_resistance=0.12, contact_length_factor=1.15)
#: Loam for the tracks: grousers make the lateral shear stiffer (smaller K_y).
LOAM_TRACKS = Soil(cohesion=4.0e3, friction_angle=math.radians(28.0), shear_modulus_x=0.02,
                   shear_modulus_y=0.01, rolling_resistance=0.07)

# -------------------------------------------------------------------------- vehicles
#: A 6.6 t crawler (DT-75 class): gauge 1.33 m, tracks 1.75 m × 0.39 m.
CRAWLER_66 = Crawler(mass=6600.0, yaw_inertia=6600.0 * 0.95 ** 2, gauge=1.33, cog_height=0.9,
                     track_length=1.75, track_width=0.39, track_x_offset=0.0,
                     lateral_strength=0.9, actuator=Actuator(0.3, 0.5))
#: A 4 t front-steered four-wheel tractor: gauge 1.4 m, C 1.55 m behind the front axle and
#: 0.90 m ahead of the rear axle, h = 1.0 m.
WHEELED_40 = Wheeled(mass=4000.0, yaw_inertia=5000.0, gauge=1.4, cog_height=1.0,
                     cog_to_front_axle=1.55, cog_to_rear_axle=0.90, front_contact_length=0.25,
                     front_contact_width=0.30, rear_contact_length=0.35, rear_contact_width=0.42,
                     contact_length_exponent=0.5, tyre_lateral_shear=0.03,
                     actuator=Actuator(0.6, 0.5))

#: The 4 t tractor as a reviewer from agricultural robotics would have it (issue 9):
#: tyres with the brush-like shear direction law (cornering stiffness about 4 per rad per unit
#: load at zero traction, 2 under the plow's traction; issue 9 asks for 2-6: typical value,
#: assumed), K_y carcass part 1 cm, relaxation length 0.7 m (0.5-1 m for large agricultural
#: tyres, issue 9; Pacejka 2012 §7: of the order of the tyre radius; typical value, assumed),
#: and an electro-hydraulic steering valve with 100 ms dead time, 0.2 s lag, 0.5 deg dead band
#: and 0.3 deg play (issue 9 ranges; typical values, assumed).
WHEELED_40_FIELD = replace(
    WHEELED_40, tyre_lateral_shear=0.01, shear_direction='displacement', relaxation_length=0.7,
    actuator=Actuator(0.6, 0.5, dead_time=0.1, time_constant=0.2,
                      dead_band=math.radians(0.5), hysteresis=math.radians(0.3)))
#: The crawler with a steering actuator of the same kind on its belt speed ratio ε: 100 ms
#: dead time, 0.25 s lag, dead band 0.002 and play 0.001 in ε (typical values, assumed).
CRAWLER_66_FIELD = replace(
    CRAWLER_66, actuator=Actuator(0.3, 0.5, dead_time=0.1, time_constant=0.25,
                                  dead_band=0.002, hysteresis=0.001))
#: Cross slope of the field scenarios: 2 % (issue 9: 1-5 %; typical value, assumed).
FIELD_CROSS_SLOPE = math.atan(0.02)
#: Length of the AB pass of the field scenarios [m].
FIELD_PASS_LENGTH = 320.0
#: The wet patch of ``field_wheeled_wet_patch``: from x [m], length [m], transitions [m].
WET_PATCH = (150.0, 120.0, 3.0)
#: The faults of ``field_wheeled_fault``: a 2 s wrench dropout and a solver-failure window
#: of 20 cycles at 50 Hz, both inside the demo's 150 m and the scored 300 m passes.
FIELD_FAULTS = (FaultWindow('wrench_dropout', 40.0, 2.0),
                FaultWindow('solver_failure', 60.0, 0.4))

_MEDIUM = TEXTURE_FACTOR['medium']

_WHEELED_PLOW = Plow(width=1.05, depth=0.18, texture_factor=_MEDIUM, x=-2.6, y=-0.2,
                     beta=math.radians(20.0), landside_fraction=0.85, draft_height=0.3)
_CRAWLER_PLOW = Plow(width=1.2, depth=0.20, texture_factor=_MEDIUM, x=-3.0, y=-0.36,
                     beta=math.radians(20.0), landside_fraction=0.85)


def _field_plow(plow: Plow) -> Plow:
    """The plow of a field scenario: draft CV about 15 % with content to 5 Hz, plow-in."""
    # Slow part 6 % (0.5 s), fast part 8 % (corner 5 Hz), depth 4 % (2 s); with the soil
    # strength variation at the plow the draft CV is 10-20 % (issue 9; typical, assumed).
    return replace(plow, draft_noise=0.06, draft_noise_time=0.5, draft_noise_fast=0.08,
                   draft_noise_fast_time=0.032, depth_noise=0.04, depth_noise_time=2.0,
                   lowering_time=2.5)


#: The wheeled tractor's lower links meet 2.0 m ahead of the hitch sensor (x = 0.65 m).
_WHEELED_LINKAGE = ThreePointHitch(pivot_x=0.65, side_stiffness=6.0, yaw_limit=0.1)
#: The crawler's, 2.0 m ahead of its hitch sensor (x = 0.7 m).
_CRAWLER_LINKAGE = ThreePointHitch(pivot_x=0.7, side_stiffness=6.0, yaw_limit=0.1)
_FIELD = dict(cross_slope=FIELD_CROSS_SLOPE, soil_variation=SoilVariation(),
              gnss=GnssSpec(), pass_length=FIELD_PASS_LENGTH, control='pure_pursuit',
              ab_line=ABLine(0.0, 0.0, 1.0, 0.0), lookahead=4.0)

_SCENARIOS: dict[str, Scenario] = {
    'crawler_offset_plow': Scenario(
        name='crawler_offset_plow', description=DESCRIPTIONS['crawler_offset_plow'],
        vehicle=CRAWLER_66, soils=FieldSoils.uniform(LOAM_TRACKS),
        plow=Plow(width=1.2, depth=0.20, texture_factor=_MEDIUM, x=-3.0, y=-0.36,
                  beta=math.radians(20.0), landside_fraction=0.85),
        hitch=Hitch(x=-1.3, y=0.0), track_speed=2.05),
    'wheeled_furrow': Scenario(
        name='wheeled_furrow', description=DESCRIPTIONS['wheeled_furrow'],
        vehicle=WHEELED_40, soils=FieldSoils.uniform(LOAM_STUBBLE, FURROW_BOTTOM),
        plow=_WHEELED_PLOW, hitch=Hitch(x=-1.35, y=0.0), track_speed=2.2, roll=0.10,
        roll_noise=0.005),
    'wheeled_soil_change': Scenario(
        name='wheeled_soil_change', description=DESCRIPTIONS['wheeled_soil_change'],
        vehicle=WHEELED_40,
        soils=FieldSoils(SoilStrip(LOAM_STUBBLE),
                         SoilStrip(FURROW_BOTTOM, (SoilChange(50.0, WET_FURROW, 3.0),))),
        plow=_WHEELED_PLOW, hitch=Hitch(x=-1.35, y=0.0), track_speed=2.2, roll=0.10,
        roll_noise=0.005, control='pure_pursuit', ab_line=ABLine(0.0, 0.0, 1.0, 0.0),
        lookahead=4.0),
    'wheeled_draft_step': Scenario(
        name='wheeled_draft_step', description=DESCRIPTIONS['wheeled_draft_step'],
        vehicle=WHEELED_40, soils=FieldSoils.uniform(LOAM_STUBBLE, FURROW_BOTTOM),
        plow=replace(_WHEELED_PLOW, depth_changes=(DepthChange(60.0, 1.4, 1.0),)),
        hitch=Hitch(x=-1.35, y=0.0), track_speed=2.2, roll=0.10, roll_noise=0.005,
        control='pure_pursuit', ab_line=ABLine(0.0, 0.0, 1.0, 0.0), lookahead=4.0),
    'symmetric_control': Scenario(
        name='symmetric_control', description=DESCRIPTIONS['symmetric_control'],
        vehicle=WHEELED_40, soils=FieldSoils.uniform(LOAM_STUBBLE),
        plow=Plow(width=1.05, depth=0.18, texture_factor=_MEDIUM, x=-2.6, y=0.0,
                  beta=math.radians(20.0), landside_fraction=1.0, draft_height=0.3),
        hitch=Hitch(x=-1.35, y=0.0), track_speed=2.2),
    'field_wheeled_furrow': Scenario(
        name='field_wheeled_furrow', description=DESCRIPTIONS['field_wheeled_furrow'],
        vehicle=WHEELED_40_FIELD, soils=FieldSoils.uniform(LOAM_STUBBLE, FURROW_BOTTOM),
        plow=_field_plow(_WHEELED_PLOW), hitch=Hitch(x=-1.35, y=0.0), track_speed=2.2,
        roll=0.10, roll_noise=0.005, linkage=_WHEELED_LINKAGE, **_FIELD),
    'field_wheeled_soil_change': Scenario(
        name='field_wheeled_soil_change', description=DESCRIPTIONS['field_wheeled_soil_change'],
        vehicle=WHEELED_40_FIELD,
        soils=FieldSoils(SoilStrip(LOAM_STUBBLE),
                         SoilStrip(FURROW_BOTTOM, (SoilChange(150.0, WET_FURROW, 3.0),))),
        plow=_field_plow(_WHEELED_PLOW), hitch=Hitch(x=-1.35, y=0.0), track_speed=2.2,
        roll=0.10, roll_noise=0.005, linkage=_WHEELED_LINKAGE, **_FIELD),
    'field_wheeled_draft_step': Scenario(
        name='field_wheeled_draft_step', description=DESCRIPTIONS['field_wheeled_draft_step'],
        vehicle=WHEELED_40_FIELD, soils=FieldSoils.uniform(LOAM_STUBBLE, FURROW_BOTTOM),
        plow=replace(_field_plow(_WHEELED_PLOW), depth_changes=(DepthChange(150.0, 1.4, 1.0),)),
        hitch=Hitch(x=-1.35, y=0.0), track_speed=2.2, roll=0.10, roll_noise=0.005,
        linkage=_WHEELED_LINKAGE, **_FIELD),
    'field_crawler_offset_plow': Scenario(
        name='field_crawler_offset_plow', description=DESCRIPTIONS['field_crawler_offset_plow'],
        vehicle=CRAWLER_66_FIELD, soils=FieldSoils.uniform(LOAM_TRACKS),
        plow=_field_plow(_CRAWLER_PLOW), hitch=Hitch(x=-1.3, y=0.0), track_speed=2.05,
        roll_noise=0.005, linkage=_CRAWLER_LINKAGE, **_FIELD),
    'field_wheeled_rigid_plow': Scenario(
        name='field_wheeled_rigid_plow', description=DESCRIPTIONS['field_wheeled_rigid_plow'],
        vehicle=WHEELED_40_FIELD, soils=FieldSoils.uniform(LOAM_STUBBLE, FURROW_BOTTOM),
        plow=replace(_field_plow(_WHEELED_PLOW), depth_changes=(DepthChange(150.0, 1.4, 1.0),)),
        hitch=Hitch(x=-1.35, y=0.0), track_speed=2.2, roll=0.10, roll_noise=0.005,
        linkage=None, **_FIELD),
    'field_wheeled_wet_patch': Scenario(
        name='field_wheeled_wet_patch', description=DESCRIPTIONS['field_wheeled_wet_patch'],
        vehicle=WHEELED_40_FIELD,
        soils=FieldSoils(
            SoilStrip(LOAM_STUBBLE, (SoilChange(WET_PATCH[0], WET_LOAM, WET_PATCH[2]),
                                     SoilChange(WET_PATCH[0] + WET_PATCH[1], LOAM_STUBBLE,
                                                WET_PATCH[2]))),
            SoilStrip(FURROW_BOTTOM, (SoilChange(WET_PATCH[0], WET_FURROW, WET_PATCH[2]),
                                      SoilChange(WET_PATCH[0] + WET_PATCH[1], FURROW_BOTTOM,
                                                 WET_PATCH[2])))),
        plow=_field_plow(_WHEELED_PLOW), hitch=Hitch(x=-1.35, y=0.0), track_speed=2.2,
        roll=0.10, roll_noise=0.005, linkage=_WHEELED_LINKAGE, **_FIELD),
    'field_wheeled_fault': Scenario(
        name='field_wheeled_fault', description=DESCRIPTIONS['field_wheeled_fault'],
        vehicle=WHEELED_40_FIELD, soils=FieldSoils.uniform(LOAM_STUBBLE, FURROW_BOTTOM),
        plow=_field_plow(_WHEELED_PLOW), hitch=Hitch(x=-1.35, y=0.0), track_speed=2.2,
        roll=0.10, roll_noise=0.005, linkage=_WHEELED_LINKAGE, faults=FIELD_FAULTS, **_FIELD),
}

#: The evaluation scenarios with every realism option of issue 9 on (no shipped bags: a
#: 320 m pass is about 165 s).
FIELD_SCENARIOS = tuple(name for name in _SCENARIOS if _SCENARIOS[name].realism)

#: The known scenarios by name (read-only).
SCENARIOS: Mapping[str, Scenario] = MappingProxyType(_SCENARIOS)


def scenario_names() -> tuple[str, ...]:
    """Names of the known scenarios."""
    return tuple(SCENARIOS)


def get_scenario(name: str | Scenario) -> Scenario:
    """The scenario called ``name`` (a :class:`Scenario` is returned as it is).

    Raises:
        UnknownScenarioError: ``name`` is not a known scenario (a ``ValueError``).
    """
    if isinstance(name, Scenario):
        return name
    try:
        return SCENARIOS[name]
    except (KeyError, TypeError):
        raise UnknownScenarioError(str(name), SCENARIOS) from None
