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
"""What the node publishes, without ROS: THE output table, marker content, topic names.

:data:`OUTPUTS` has one row per per-cycle output: its name under the node namespace, its
message type, the tractor kinds it applies to and its encoder
``(codec, CycleOutput, settings, kind) -> CDR bytes``. The node
(:mod:`plow_slip_ros.ros.node`) advertises the rows of its kind (:func:`outputs_for`) and
publishes these bytes, the bag replay (:mod:`plow_slip_ros.tools.replay`) writes them (both
through :func:`plow_slip_ros.pipeline.sinks.encoded`), and the tests check them against
rosbags and rclpy; :func:`output_names` says which rows one cycle publishes. The
diagnostics go to :data:`DIAGNOSTICS_TOPIC` (``codec.diagnostic_array``).

Every output with a header carries the cycle's stamp. ``~/correction`` is the one message
a consumer needs to use the correction: a sensor_msgs/JointState stamped with the cycle's
stamp whose ``name[i]`` labels ``position[i]`` (:func:`correction_fields`): the curvature
correction, the correction of the kind's control, the heading offset, the yaw-rate and
lateral-velocity corrections, ``valid`` (1 or 0) and ``level`` (that of
``~/correction_status``: 0 OK, 1 WARN clamped or rate limited, 2 ERROR a fault's zero,
hold or fade). The Float64 topics carry the same values unstamped, for the simplest
consumers (a plot, a controller that adds one number). ``~/slip_state`` and
``~/soil_estimate`` are Float64MultiArray with one dimension: ``label`` the field names
joined by commas (:data:`~plow_slip_ros.pipeline.records.SLIP_FIELDS`,
:data:`~plow_slip_ros.pipeline.records.SOIL_FIELDS`), ``size = stride = N``, ``data_offset``
0. ``~/steering_correction`` is a correction, not a command: its linear.x is 0, so a
consumer that adds it to its command keeps its speed. ``~/markers`` live
:data:`MARKER_LIFETIME_PERIODS` marker periods (:func:`marker_lifetime_ns`), so they vanish
once the node stops.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import cached_property
from types import MappingProxyType
from typing import Any

from plow_slip_ros.formats.codec import Codec, MarkerSpec, TransformSpec
from plow_slip_ros.formats.params_file import NODE_NAME
from plow_slip_ros.model import TrackedGear, WheeledGear
from plow_slip_ros.pipeline.diagnostics import correction_level, correction_status
from plow_slip_ros.pipeline.inputs import OdomSample, yaw_quaternion
from plow_slip_ros.pipeline.ports import PORTS
from plow_slip_ros.pipeline.records import NS, SLIP_FIELDS, SOIL_FIELDS, CycleOutput

NODE_NAMESPACE = f'/{NODE_NAME}'   # what the node's '~/' resolves to (node name plow_slip)
DIAGNOSTICS_TOPIC = '/diagnostics'
#: The inputs as name -> (topic, message type), derived from THE input table
#: :data:`~plow_slip_ros.pipeline.ports.PORTS` (for the launch file's tests).
INPUT_TOPICS = {port.name: (port.topic, port.msgtype) for port in PORTS}
DIAGNOSTICS_TYPE = 'diagnostic_msgs/msg/DiagnosticArray'
#: The transforms the bag replay writes (:func:`odometry_transform`,
#: :func:`mounting_transform`); the node itself publishes no TF.
TF_TOPIC, TF_STATIC_TOPIC = '/tf', '/tf_static'
TF_TYPE = 'tf2_msgs/msg/TFMessage'
MARKER_NS = NODE_NAME            # the markers' namespace
FORCE_SCALE = 1e-4  # [m/N] marker arrow length per newton
ARROW, SPHERE, LINE_STRIP = 0, 2, 4   # visualization_msgs/Marker types
ADD, DELETE = 0, 2                    # visualization_msgs/Marker actions
#: [1] A marker lives this many marker periods (:func:`marker_lifetime_ns`).
MARKER_LIFETIME_PERIODS = 3
#: The control of each tractor kind (``tractor.kind`` -> the running gear's control name).
CONTROLS: Mapping[str, str] = MappingProxyType(
    {gear.kind: gear.control_name for gear in (WheeledGear, TrackedGear)})
KINDS = tuple(CONTROLS)
#: (cos, sin) of the turn circle's 91 points (every 4 degrees, closed)
_CIRCLE = tuple((math.cos(2 * math.pi * i / 90), math.sin(2 * math.pi * i / 90))
                for i in range(91))


def _arrow(mid: int, start, force, rgb) -> MarkerSpec:
    return MarkerSpec(mid, ARROW, scale=(0.05, 0.1, 0.15), color=(*rgb, 1.0), points=(
        (float(start[0]), float(start[1]), 0.3),
        (float(start[0] + FORCE_SCALE * force[0]), float(start[1] + FORCE_SCALE * force[1]),
         0.3)))


def marker_specs(out: CycleOutput) -> list[MarkerSpec]:
    """~/markers in base_link: the hitch force, the pole, the turn circle, side frictions.

    Ids: hitch force arrow 0, pole 1, turn circle of C 2, friction resultant of the left 3
    and the right 4 side; the pole and the circle are deleted when the motion is straight.
    """
    md = out.markers
    if md is None:
        return []
    specs = [_arrow(0, md.hitch_point, md.hitch_force, (1.0, 0.0, 0.0))]
    if md.pole is None:
        specs.append(MarkerSpec(1, SPHERE, DELETE))
    else:
        specs.append(MarkerSpec(1, SPHERE, position=(float(md.pole[0]), float(md.pole[1]), 0.0),
                                scale=(0.3, 0.3, 0.3), color=(1.0, 1.0, 0.0, 1.0)))
    if md.turn_centre is None:
        specs.append(MarkerSpec(2, LINE_STRIP, DELETE))
    else:
        cx, cy = md.turn_centre
        r = md.turn_radius
        pts = tuple([(cx + r * c, cy + r * sn, 0.0) for c, sn in _CIRCLE])
        specs.append(MarkerSpec(2, LINE_STRIP, scale=(0.05, 0.0, 0.0),
                                color=(0.0, 1.0, 1.0, 1.0), points=pts))
    for i, sf in enumerate(md.side_forces):
        specs.append(_arrow(3 + i, (sf.x, sf.y), (sf.fx, sf.fy), (0.0, 1.0, 0.0)))
    return specs


def marker_lifetime_ns(settings: Any) -> int:
    """Lifetime [ns] of the markers: MARKER_LIFETIME_PERIODS x the marker period.

    The marker period is 1/visualization.rate, at least 1/cycle.rate (markers go out at most
    once a cycle; every cycle with visualization.rate 0): lifetime =
    3 / min(visualization.rate, cycle.rate). A viewer keeps a marker that long after its
    stamp, so the next array replaces it first and the markers vanish after the node stops.
    """
    rate = settings.cycle_rate
    if settings.visualization_rate > 0.0:
        rate = min(rate, settings.visualization_rate)
    return int(round(MARKER_LIFETIME_PERIODS * NS / rate))


def odometry_transform(sample: OdomSample, settings: Any) -> TransformSpec | None:
    """frames.odom -> frames.base_link of an odometry sample, at its stamp; None if unusable.

    The pose of base_link in odom: (x, y, 0) and the sample's orientation. None for a sample
    the processor's input check refuses (other frames, not finite, an absurd speed or yaw
    rate), which must not move the frame either.
    """
    if sample.check(settings.frames_odom, settings.frames_base_link, settings.input_max_speed,
                    settings.input_max_yaw_rate) is not None:
        return None
    return TransformSpec(sample.stamp_ns, settings.frames_odom, settings.frames_base_link,
                         (float(sample.x), float(sample.y), 0.0),
                         tuple(map(float, sample.orientation)))


def mounting_transform(settings: Any, stamp_ns: int) -> TransformSpec:
    """frames.base_link -> frames.hitch: the wrench sensor's mounting (wrench_sensor.*).

    Translation (wrench_sensor.x, wrench_sensor.y, 0) [m], rotation the yaw
    wrench_sensor.yaw [rad]: the frame the hitch wrench is expressed in.
    """
    return TransformSpec(stamp_ns, settings.frames_base_link, settings.frames_hitch,
                         (settings.wrench_sensor_x, settings.wrench_sensor_y, 0.0),
                         yaw_quaternion(settings.wrench_sensor_yaw))


#: ``~/correction``'s value names of each tractor kind (:func:`correction_fields`).
_CORRECTION_FIELDS = MappingProxyType({kind: (
    'curvature_correction', f'{control}_correction', 'heading_offset', 'yaw_rate_correction',
    'lateral_velocity_correction', 'valid', 'level') for kind, control in CONTROLS.items()})


def correction_fields(kind: str) -> tuple[str, ...]:
    """The names of ``~/correction``'s values, in order, for a tractor ``kind``.

    Raises:
        KeyError: ``kind`` is not a tractor kind.
    """
    return _CORRECTION_FIELDS[kind]


def correction_values(out: CycleOutput, kind: str) -> tuple[float, ...]:
    """The values of :func:`correction_fields`: the corrections, valid 1/0, the level."""
    return (out.curvature_correction, getattr(out, _CORRECTION_FIELDS[kind][1]),
            out.heading_offset, out.yaw_rate_correction, out.lateral_velocity_correction,
            1.0 if out.valid else 0.0, float(correction_level(out)))


@dataclass(frozen=True)
class Output:
    """One per-cycle output: ``name`` under the node namespace, type, kinds, encoder."""

    name: str
    msgtype: str
    #: (codec, output, settings, tractor kind) -> CDR bytes
    encode: Callable[[Codec, CycleOutput, Any, str], bytes]
    present: Callable[[CycleOutput], bool] = lambda out: True   # does this cycle publish it
    description: str = ''   # what it carries (``slip_node --help``)
    kinds: tuple[str, ...] = KINDS   # the tractor kinds that advertise it

    @cached_property
    def topic(self) -> str:
        """The absolute topic of the node's ``~/name``."""
        return f'{NODE_NAMESPACE}/{self.name}'

    def applies(self, kind: str) -> bool:
        """Whether a node of tractor ``kind`` advertises this output."""
        return kind in self.kinds


def _steering(codec: Codec, out: CycleOutput, s: Any, kind: str) -> bytes:
    """~/steering_correction: angular.z = -V kappa, linear.y = -V sin(psi), linear.x = 0.

    A correction to add to a command, not a command: linear.x is 0 (the speed is the
    command's).
    """
    return codec.twist_stamped(out.stamp_ns, s.frames_base_link,
                               (0.0, out.lateral_velocity_correction, 0.0),
                               (0.0, 0.0, out.yaw_rate_correction))


def _status(codec: Codec, out: CycleOutput, s: Any, kind: str) -> bytes:
    """~/correction_status: DiagnosticArray stamped with the cycle's stamp, one status."""
    return codec.diagnostic_array(out.stamp_ns, (correction_status(
        out, out.node_name, s.hardware_id),))


def _path(codec: Codec, out: CycleOutput, s: Any, kind: str) -> bytes:
    """~/predicted_path: C's predicted path, in the odometry frame."""
    assert out.path is not None
    return codec.path(out.stamp_ns, s.frames_odom, out.path.x, out.path.y, out.path.theta)


def _soil(codec: Codec, out: CycleOutput, s: Any, kind: str) -> bytes:
    """~/soil_estimate: the SOIL_FIELDS values, labelled (one dimension)."""
    assert out.soil is not None
    return codec.labelled_array(SOIL_FIELDS, out.soil.as_tuple())


def _correction(codec: Codec, out: CycleOutput, s: Any, kind: str) -> bytes:
    """~/correction: the correction, its validity and level, stamped, in base_link."""
    return codec.joint_state(out.stamp_ns, s.frames_base_link, correction_fields(kind),
                             correction_values(out, kind))


def _markers(codec: Codec, out: CycleOutput, s: Any, kind: str) -> bytes:
    """~/markers in base_link, living :func:`marker_lifetime_ns`."""
    return codec.marker_array(out.stamp_ns, s.frames_base_link, MARKER_NS, marker_specs(out),
                              marker_lifetime_ns(s))


def _float64(attribute: str) -> Callable[[Codec, CycleOutput, Any, str], bytes]:
    """The encoder of a std_msgs/Float64 output: the cycle output's ``attribute``."""
    return lambda codec, out, s, kind: codec.float64(getattr(out, attribute))


_ROWS = (
    Output('correction', 'sensor_msgs/msg/JointState', _correction,
           description='the correction, valid and level, stamped, named'),
    Output('steering_correction', 'geometry_msgs/msg/TwistStamped', _steering,
           description='angular.z -V kappa, linear.y -V sin(psi)'),
    Output('curvature_correction', 'std_msgs/msg/Float64', _float64('curvature_correction'),
           description='-kappa [1/m], clamped and rate limited'),
    Output('steering_angle_correction', 'std_msgs/msg/Float64',
           _float64('steering_angle_correction'), kinds=('wheeled',),
           description='front steering angle [rad] (wheeled)'),
    Output('track_speed_ratio_correction', 'std_msgs/msg/Float64',
           _float64('track_speed_ratio_correction'), kinds=('tracked',),
           description='belt speed ratio [1] (crawler)'),
    Output('heading_offset', 'std_msgs/msg/Float64', _float64('heading_offset'),
           description='-psi [rad]: the heading that holds the line'),
    Output('correction_status', DIAGNOSTICS_TYPE, _status,
           description='OK / WARN / ERROR (zero: a fault), stamped'),
    Output('slip_state', 'std_msgs/msg/Float64MultiArray',
           lambda codec, out, s, kind: codec.labelled_array(SLIP_FIELDS, out.slip_array),
           description='the slip state, labelled'),
    Output('soil_estimate', 'std_msgs/msg/Float64MultiArray', _soil,
           lambda out: out.soil is not None,
           description='the adaptation\'s estimate, labelled'),
    Output('predicted_path', 'nav_msgs/msg/Path', _path, lambda out: out.path is not None,
           description='C\'s path (at visualization.rate)'),
    Output('markers', 'visualization_msgs/msg/MarkerArray', _markers,
           lambda out: out.markers is not None,
           description='forces, pole, turn circle (idem)'),
)
assert all(kind in KINDS for row in _ROWS for kind in row.kinds), 'an unknown tractor kind'

_BY_KIND = {kind: tuple(row for row in _ROWS if row.applies(kind)) for kind in KINDS}

#: THE output table: every per-cycle output of the node, name -> row, in publishing order.
OUTPUTS: Mapping[str, Output] = MappingProxyType({row.name: row for row in _ROWS})


def outputs_for(kind: str) -> tuple[Output, ...]:
    """The rows a node of tractor ``kind`` advertises, in publishing order.

    Raises:
        ValueError: ``kind`` is not a tractor kind.
    """
    rows = _BY_KIND.get(kind)
    if rows is None:
        raise ValueError(f'tractor kind {kind!r} is not one of {", ".join(KINDS)}')
    return rows


def output_names(out: CycleOutput, kind: str) -> list[str]:
    """The outputs this cycle of a tractor of ``kind`` publishes, in order.

    The corrections and ~/slip_state go out every cycle (the control correction of the
    kind's control only), ~/soil_estimate while adaptation runs, ~/predicted_path and
    ~/markers when the processor produced them (it throttles them to
    ``visualization.rate``).
    """
    return [row.name for row in published(out, kind)]


def published(out: CycleOutput, kind: str) -> list[Output]:
    """The rows of :func:`output_names`."""
    return [row for row in outputs_for(kind) if row.present(out)]
