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

from plow_slip_ros.sim.draft import TEXTURE_FACTOR, DepthChange, Hitch, Plow, ThreePointHitch
from plow_slip_ros.sim.driver import ABLine, Driver, FixedSteering, PurePursuit
from plow_slip_ros.sim.errors import SimParameterError, UnknownScenarioError
from plow_slip_ros.sim.plant import Actuator, Crawler, Vehicle, Wheeled
from plow_slip_ros.sim.sensors import GnssSpec, SensorSpec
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

    def __post_init__(self) -> None:
        """Check the ranges."""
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
    'field_wheeled_furrow': (
        'The wheeled_furrow unit, soils and furrow roll as a reviewer from agricultural '
        'robotics would have them, under pure pursuit (look-ahead 4 m) on the AB line y = 0 '
        'along +x for a 320 m pass. The plow is lowered at the headland (depth 0 to set in '
        '2.5 s from t = 0) and yaws on a three-point hitch about the lower links\' virtual '
        'pivot 2 m ahead of the hitch sensor (x = 0.65 m), the soil aligning it; its draft '
        'has a CV of about 15 % (6 % at 0.5 s, 8 % to 5 Hz, depth 4 %) and follows a soil '
        'strength that varies by 12 % (1 sigma, correlation length 20 m) along the field; '
        'the field falls 2 % to the right. Tyres: cornering stiffness about 4 per rad per '
        'unit load at zero traction, relaxation length 0.7 m, load transfer to the rear '
        'axle by the line of draft. Steering valve: 100 ms dead time, 0.2 s lag, 0.5 deg '
        'dead band, 0.3 deg play. Guidance position: RTK-GNSS at 10 Hz, 50 ms latency, '
        '1.2 cm Gauss-Markov error over 30 s, antenna 2.8 m up (roll-compensated with the '
        'IMU roll), dual antenna heading.'),
    'field_wheeled_soil_change': (
        'The field_wheeled_furrow set-up (same tractor, plow, hitch, slope, soil variation, '
        'actuator and GNSS) on a 320 m pass where, from x = 150 m on (3 m transition), the '
        'furrow bottom under the right wheels turns wet: c = 2 kPa, phi = 24 deg, '
        'K = 1.8 cm, f = 0.14, 20 % longer patches; the land side stays loam stubble.'),
    'field_wheeled_draft_step': (
        'The field_wheeled_furrow set-up on a 320 m pass where, from x = 150 m on (1 m '
        'transition), the driver lowers the plow from 18 cm to 25 cm (depth x 1.4): the '
        'draft steps up by about 40 % on top of its variation; the soils do not change.'),
    'field_crawler_offset_plow': (
        'The 6.6 t crawler and its four-body plow (centre of resistance 3.0 m behind and '
        '0.36 m right of C) under pure pursuit (look-ahead 4 m) on the AB line y = 0 along '
        '+x for a 320 m pass, with the realism of field_wheeled_furrow: plow-in in 2.5 s, '
        'plow yawing on a three-point hitch about a virtual pivot at x = 0.7 m, draft CV '
        'about 15 % to 5 Hz, soil strength varying by 12 % over 20 m, a 2 % cross slope, '
        'RTK-GNSS at 10 Hz with 50 ms latency and an antenna 2.8 m up, and a belt speed '
        'ratio actuator with 100 ms dead time, 0.25 s lag, dead band 0.002 and play 0.001; '
        'the belt speed ratio is measured from the sprockets (Measurement.track_speed_ratio).'
        ' Both tracks on loam (c = 4 kPa, phi = 28 deg), no furrow roll.'),
}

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
    'field_wheeled_furrow': Scenario(
        name='field_wheeled_furrow', description=_DESCRIPTIONS['field_wheeled_furrow'],
        vehicle=WHEELED_40_FIELD, soils=FieldSoils.uniform(LOAM_STUBBLE, FURROW_BOTTOM),
        plow=_field_plow(_WHEELED_PLOW), hitch=Hitch(x=-1.35, y=0.0), track_speed=2.2,
        roll=0.10, roll_noise=0.005, linkage=_WHEELED_LINKAGE, **_FIELD),
    'field_wheeled_soil_change': Scenario(
        name='field_wheeled_soil_change', description=_DESCRIPTIONS['field_wheeled_soil_change'],
        vehicle=WHEELED_40_FIELD,
        soils=FieldSoils(SoilStrip(LOAM_STUBBLE),
                         SoilStrip(FURROW_BOTTOM, (SoilChange(150.0, WET_FURROW, 3.0),))),
        plow=_field_plow(_WHEELED_PLOW), hitch=Hitch(x=-1.35, y=0.0), track_speed=2.2,
        roll=0.10, roll_noise=0.005, linkage=_WHEELED_LINKAGE, **_FIELD),
    'field_wheeled_draft_step': Scenario(
        name='field_wheeled_draft_step', description=_DESCRIPTIONS['field_wheeled_draft_step'],
        vehicle=WHEELED_40_FIELD, soils=FieldSoils.uniform(LOAM_STUBBLE, FURROW_BOTTOM),
        plow=replace(_field_plow(_WHEELED_PLOW), depth_changes=(DepthChange(150.0, 1.4, 1.0),)),
        hitch=Hitch(x=-1.35, y=0.0), track_speed=2.2, roll=0.10, roll_noise=0.005,
        linkage=_WHEELED_LINKAGE, **_FIELD),
    'field_crawler_offset_plow': Scenario(
        name='field_crawler_offset_plow', description=_DESCRIPTIONS['field_crawler_offset_plow'],
        vehicle=CRAWLER_66_FIELD, soils=FieldSoils.uniform(LOAM_TRACKS),
        plow=_field_plow(_CRAWLER_PLOW), hitch=Hitch(x=-1.3, y=0.0), track_speed=2.05,
        roll_noise=0.005, linkage=_CRAWLER_LINKAGE, **_FIELD),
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
