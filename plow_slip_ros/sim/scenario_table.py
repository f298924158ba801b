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
"""The scenario names and descriptions as a light table (no numpy, no scipy).

The command line builds its argument parser from this table without importing the simulator;
:data:`~plow_slip_ros.sim.scenarios.SCENARIOS` builds every scenario from the same
descriptions, and a test pins the two tables against each other (names, order, kinds, the
field flag). ``SCENARIOS.md`` repeats the descriptions.
"""
from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType
from typing import Literal, NamedTuple


class ScenarioEntry(NamedTuple):
    """One row of the table.

    Attributes:
        name: Scenario name (``plow-slip simulate --scenario NAME``).
        kind: ``'wheeled'`` or ``'tracked'``.
        field: True for the field scenarios (every realism option on; no shipped bag).
        description: One paragraph for humans.
    """

    name: str
    kind: Literal['wheeled', 'tracked']
    field: bool
    description: str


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
    'field_wheeled_rigid_plow': (
        'The field_wheeled_draft_step set-up with the plow\'s stabilisers locked: the plow '
        'does not yaw on its three-point hitch but is held rigidly, so its draft, lateral '
        'force and moment act at its centre of resistance K (x_K = -2.6 m, y_K = -0.2 m) '
        'as in wheeled_furrow, and a draft step reaches the tractor\'s yaw balance at once. '
        'From x = 150 m on (1 m transition) the plow goes from 18 cm to 25 cm (depth x 1.4); '
        'the draft steps up by about 40 %.'),
    'field_wheeled_wet_patch': (
        'The field_wheeled_furrow set-up on a 320 m pass with a wet patch from x = 150 m to '
        'x = 270 m (3 m transitions at both ends) under both sides: the land side turns wet '
        'loam (c = 3 kPa, phi = 26 deg, K = 1.8 cm, f = 0.12, 15 % longer patches), the '
        'furrow bottom wet furrow (c = 2 kPa, phi = 24 deg, K = 1.8 cm, f = 0.14, 20 % '
        'longer patches). The draft of about 11 kN is then some 82 % of the largest pull '
        'the tractor can hold straight there (about 29 % slip; 10 % before the patch), '
        'and the steering it needs to hold the line changes sign (about +0.4 to -1.5 deg).'),
    'field_wheeled_fault': (
        'The field_wheeled_furrow pass (same tractor, plow, soils, noise: a seed gives the '
        'same plant as there) with two faults inside the pass: the hitch wrench sensor (and '
        'the draft pins) publishes nothing from t = 40 s to 42 s (a 2 s dropout, about '
        'x = 79 m), and a window from t = 60 s to 60.4 s (about x = 119 m) in which the '
        'pipeline is to inject a burst of 20 solver failures (at 50 Hz; the simulator only '
        'exposes the window: Scenario.faults). Measurement.wrench_age says how old the '
        'wrench sample a driver sees is.'),
}

_KINDS = {'crawler_offset_plow': 'tracked', 'field_crawler_offset_plow': 'tracked'}

#: Every scenario in the order of :data:`~plow_slip_ros.sim.scenarios.SCENARIOS`.
SCENARIO_TABLE: tuple[ScenarioEntry, ...] = tuple(
    ScenarioEntry(name, _KINDS.get(name, 'wheeled'), name.startswith('field_'), text)
    for name, text in _DESCRIPTIONS.items())
#: The scenario names, in table order.
SCENARIO_NAMES: tuple[str, ...] = tuple(e.name for e in SCENARIO_TABLE)
#: The field scenarios' names (the evaluation's realistic plant).
FIELD_SCENARIO_NAMES: tuple[str, ...] = tuple(e.name for e in SCENARIO_TABLE if e.field)
#: Name -> description (read-only).
DESCRIPTIONS: Mapping[str, str] = MappingProxyType(dict(_DESCRIPTIONS))
