"""Named simulation scenarios: a tractor, its field, its plow, its sensors and its driver.

Each scenario has a one-paragraph description (repeated in ``SCENARIOS.md``). Build variants
with :func:`dataclasses.replace`, e.g.
``replace(get_scenario('symmetric_control'), plow=replace(plow, draft_noise=0.0))``.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from types import MappingProxyType
from typing import Literal

from plow_slip_ros.sim.draft import TEXTURE_FACTOR, DepthChange, Hitch, Plow
from plow_slip_ros.sim.driver import ABLine, Driver, FixedSteering, PurePursuit
from plow_slip_ros.sim.errors import SimParameterError, UnknownScenarioError
from plow_slip_ros.sim.plant import Actuator, Crawler, Vehicle, Wheeled
from plow_slip_ros.sim.sensors import SensorSpec
from plow_slip_ros.sim.soil import FieldSoils, Soil, SoilChange, SoilStrip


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

    def __post_init__(self) -> None:
        """Check the ranges."""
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

_MEDIUM = TEXTURE_FACTOR['medium']

_DESCRIPTIONS = {
    'crawler_offset_plow': (
        'A 6.6 t crawler (gauge 1.33 m, tracks 1.75 m x 0.39 m, locked drive, belt speed '
        'V_t = 2.05 m/s) pulls a four-body 1.2 m moldboard plow 20 cm deep (ASAE D497, medium '
        'soil, about 15 kN) whose centre of resistance lies 3.0 m behind and 0.36 m to the '
        'right of C (hitch sensor at x = -1.3 m); beta = 20 deg, the landside takes 85 % of '
        'the lateral part. Both tracks run on the same loam (c = 4 kPa, phi = 28 deg, '
        'K_x = 2 cm, K_y = 1 cm, f = 0.07), no roll, belts at equal speed (fixed steering). '
        'The offset draft turns the unit towards the plowed field: curvature about '
        '-0.017 1/m at about 1.8 % slip.'),
    'wheeled_furrow': (
        'A 4 t front-steered four-wheel tractor (gauge 1.4 m, C 1.55 m behind the front and '
        '0.90 m ahead of the rear axle, h = 1.0 m, all wheels at one rim speed V_t = 2.2 m/s) '
        'with its right wheels in the furrow: roll +0.10 rad (+-0.005 rad), so the right '
        'wheels carry more load; they run on the furrow bottom (c = 3 kPa, phi = 28 deg, '
        'K = 1.4 cm, f = 0.11, 15 % longer patches) while the left wheels run on loam stubble '
        '(c = 5 kPa, phi = 32 deg, K = 1.1 cm, f = 0.08). A three-body 1.05 m plow 18 cm deep '
        '(about 12 kN) acts at x_K = -2.6 m, y_K = -0.2 m (hitch sensor at x = -1.35 m), '
        'beta = 20 deg, landside 85 %, line of draft 0.3 m high. Fixed zero steering: the '
        'unit curves to the right, curvature about -0.02 1/m at about 10 % slip.'),
    'wheeled_soil_change': (
        'The wheeled_furrow unit and plow under a pure pursuit driver (look-ahead 4 m, '
        'steering limited to 0.6 rad and 0.5 rad/s) on the AB line y = 0 along +x. From '
        'x = 50 m on (3 m transition, reached after about 26 s) the furrow bottom under the '
        'right wheels turns wet: c = 2 kPa, phi = 24 deg, K = 1.8 cm, f = 0.14, 20 % longer '
        'patches; the land side stays loam stubble. The steering angle needed to hold the '
        'line doubles (about 0.06 to 0.12 rad) and pure pursuit, which has no integral '
        'action, settles about 0.1 m further right: the case for online adaptation of the '
        'side soil difference.'),
    'wheeled_draft_step': (
        'The wheeled_furrow unit, soils and roll under a pure pursuit driver (look-ahead 4 m,'
        ' steering limited to 0.6 rad and 0.5 rad/s) on the AB line y = 0 along +x. From x = '
        '60 m on (1 m transition, reached after about 30 s) the driver lowers the three-body '
        'plow from 18 cm to 25 cm (depth x 1.4), so the draft steps up by about 40 % (12 to '
        '17 kN) with its lateral part and its moment about C; the soils do not change. More '
        'draft means more slip and more load transfer to the furrow side: the steering angle '
        'needed to hold the line changes and pure pursuit settles further off the line. The '
        'depth schedule acts through the position argument of Plow.force.'),
    'symmetric_control': (
        'The 4 t wheeled tractor on level ground (no roll) with loam stubble under both sides '
        'and a central plow (y_K = 0, the landside cancels the lateral part, about 12 kN '
        'draft with its coloured noise), fixed zero steering. Everything is mirror-symmetric, '
        'so the unit runs straight (lateral drift below 1 mm in 60 s): a control case for '
        'drift and for the straight-line draft balance (about 7 % slip, to be compared with '
        'the Janosi-Hanamoto law).'),
}

_WHEELED_PLOW = Plow(width=1.05, depth=0.18, texture_factor=_MEDIUM, x=-2.6, y=-0.2,
                     beta=math.radians(20.0), landside_fraction=0.85, draft_height=0.3)

_SCENARIOS: dict[str, Scenario] = {
    'crawler_offset_plow': Scenario(
        name='crawler_offset_plow', description=_DESCRIPTIONS['crawler_offset_plow'],
        vehicle=CRAWLER_66, soils=FieldSoils.uniform(LOAM_TRACKS),
        plow=Plow(width=1.2, depth=0.20, texture_factor=_MEDIUM, x=-3.0, y=-0.36,
                  beta=math.radians(20.0), landside_fraction=0.85),
        hitch=Hitch(x=-1.3, y=0.0), track_speed=2.05),
    'wheeled_furrow': Scenario(
        name='wheeled_furrow', description=_DESCRIPTIONS['wheeled_furrow'],
        vehicle=WHEELED_40, soils=FieldSoils.uniform(LOAM_STUBBLE, FURROW_BOTTOM),
        plow=_WHEELED_PLOW, hitch=Hitch(x=-1.35, y=0.0), track_speed=2.2, roll=0.10,
        roll_noise=0.005),
    'wheeled_soil_change': Scenario(
        name='wheeled_soil_change', description=_DESCRIPTIONS['wheeled_soil_change'],
        vehicle=WHEELED_40,
        soils=FieldSoils(SoilStrip(LOAM_STUBBLE),
                         SoilStrip(FURROW_BOTTOM, (SoilChange(50.0, WET_FURROW, 3.0),))),
        plow=_WHEELED_PLOW, hitch=Hitch(x=-1.35, y=0.0), track_speed=2.2, roll=0.10,
        roll_noise=0.005, control='pure_pursuit', ab_line=ABLine(0.0, 0.0, 1.0, 0.0),
        lookahead=4.0),
    'wheeled_draft_step': Scenario(
        name='wheeled_draft_step', description=_DESCRIPTIONS['wheeled_draft_step'],
        vehicle=WHEELED_40, soils=FieldSoils.uniform(LOAM_STUBBLE, FURROW_BOTTOM),
        plow=replace(_WHEELED_PLOW, depth_changes=(DepthChange(60.0, 1.4, 1.0),)),
        hitch=Hitch(x=-1.35, y=0.0), track_speed=2.2, roll=0.10, roll_noise=0.005,
        control='pure_pursuit', ab_line=ABLine(0.0, 0.0, 1.0, 0.0), lookahead=4.0),
    'symmetric_control': Scenario(
        name='symmetric_control', description=_DESCRIPTIONS['symmetric_control'],
        vehicle=WHEELED_40, soils=FieldSoils.uniform(LOAM_STUBBLE),
        plow=Plow(width=1.05, depth=0.18, texture_factor=_MEDIUM, x=-2.6, y=0.0,
                  beta=math.radians(20.0), landside_fraction=1.0, draft_height=0.3),
        hitch=Hitch(x=-1.35, y=0.0), track_speed=2.2),
}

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
