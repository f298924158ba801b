"""What the node publishes, without ROS: THE output table, marker content, topic names.

:data:`OUTPUTS` has one row per per-cycle output: its name under the node namespace, its
message type and its encoder ``(codec, CycleOutput, settings) -> CDR bytes``. The node
(:mod:`plow_slip_ros.ros.node`) publishes these bytes, the bag replay
(:mod:`plow_slip_ros.tools.replay`) writes them (both through
:func:`plow_slip_ros.pipeline.sinks.encoded`), and the tests check them against rosbags and
rclpy; :func:`output_names` says which rows one cycle publishes. The diagnostics go to
:data:`DIAGNOSTICS_TOPIC` (``codec.diagnostic_array``).

Every output with a header carries the cycle's stamp; ``~/correction_status`` is the stamped
companion of the Float64 corrections (which have no header): one status named after the node,
OK / WARN (clamped, rate limited) / ERROR (zero because of a fault), so a consumer can tell a
fault's zero from a real one. ``~/steering_correction`` is a correction, not a command: its
linear.x is 0, so a consumer that adds it to its command keeps its speed.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

from plow_slip_ros.formats.codec import Codec, MarkerSpec
from plow_slip_ros.formats.params_file import NODE_NAME
from plow_slip_ros.pipeline.diagnostics import correction_status
from plow_slip_ros.pipeline.ports import PORTS
from plow_slip_ros.pipeline.records import SLIP_FIELDS, SOIL_FIELDS, CycleOutput

NODE_NAMESPACE = f'/{NODE_NAME}'   # what the node's '~/' resolves to (node name plow_slip)
DIAGNOSTICS_TOPIC = '/diagnostics'
#: The inputs as name -> (topic, message type), derived from THE input table
#: :data:`~plow_slip_ros.pipeline.ports.PORTS` (for the launch file's tests).
INPUT_TOPICS = {port.name: (port.topic, port.msgtype) for port in PORTS}
DIAGNOSTICS_TYPE = 'diagnostic_msgs/msg/DiagnosticArray'
MARKER_NS = NODE_NAME            # the markers' namespace
FORCE_SCALE = 1e-4  # [m/N] marker arrow length per newton
ARROW, SPHERE, LINE_STRIP = 0, 2, 4   # visualization_msgs/Marker types
ADD, DELETE = 0, 2                    # visualization_msgs/Marker actions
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
        pts = tuple((cx + r * c, cy + r * sn, 0.0) for c, sn in _CIRCLE)
        specs.append(MarkerSpec(2, LINE_STRIP, scale=(0.05, 0.0, 0.0),
                                color=(0.0, 1.0, 1.0, 1.0), points=pts))
    for i, sf in enumerate(md.side_forces):
        specs.append(_arrow(3 + i, (sf.x, sf.y), (sf.fx, sf.fy), (0.0, 1.0, 0.0)))
    return specs


@dataclass(frozen=True)
class Output:
    """One per-cycle output: ``name`` under the node namespace, message type, encoder."""

    name: str
    msgtype: str
    encode: Callable[[Codec, CycleOutput, Any], bytes]   # (codec, output, settings) -> CDR
    present: Callable[[CycleOutput], bool] = lambda out: True   # does this cycle publish it
    description: str = ''   # what it carries (``slip_node --help``)

    @property
    def topic(self) -> str:
        """The absolute topic of the node's ``~/name``."""
        return f'{NODE_NAMESPACE}/{self.name}'


def _steering(codec: Codec, out: CycleOutput, s: Any) -> bytes:
    """~/steering_correction: angular.z = -V kappa, linear.y = -V sin(psi), linear.x = 0.

    A correction to add to a command, not a command: linear.x is 0 (the speed is the
    command's).
    """
    return codec.twist_stamped(out.stamp_ns, s.frames_base_link,
                               (0.0, out.lateral_velocity_correction, 0.0),
                               (0.0, 0.0, out.yaw_rate_correction))


def _status(codec: Codec, out: CycleOutput, s: Any) -> bytes:
    """~/correction_status: DiagnosticArray stamped with the cycle's stamp, one status."""
    return codec.diagnostic_array(out.stamp_ns, (correction_status(
        out, out.node_name, s.diagnostics_hardware_id),))


def _path(codec: Codec, out: CycleOutput, s: Any) -> bytes:
    """~/predicted_path: C's predicted path, in the odometry frame."""
    assert out.path is not None
    return codec.path(out.stamp_ns, s.frames_odom, out.path.x, out.path.y, out.path.theta)


def _soil(codec: Codec, out: CycleOutput, s: Any) -> bytes:
    assert out.soil is not None
    return codec.labelled_array(SOIL_FIELDS, out.soil.as_tuple())


_ROWS = (
    Output('steering_correction', 'geometry_msgs/msg/TwistStamped', _steering,
           description='angular.z -V kappa, linear.y -V sin(psi)'),
    Output('curvature_correction', 'std_msgs/msg/Float64',
           lambda codec, out, s: codec.float64(out.curvature_correction),
           description='-kappa [1/m], clamped and rate limited'),
    Output('steering_angle_correction', 'std_msgs/msg/Float64',
           lambda codec, out, s: codec.float64(out.steering_angle_correction),
           description='front steering angle [rad] (wheeled)'),
    Output('track_speed_ratio_correction', 'std_msgs/msg/Float64',
           lambda codec, out, s: codec.float64(out.track_speed_ratio_correction),
           description='belt speed ratio [1] (crawler)'),
    Output('heading_offset', 'std_msgs/msg/Float64',
           lambda codec, out, s: codec.float64(out.heading_offset),
           description='-psi [rad]: the heading that holds the line'),
    Output('correction_status', DIAGNOSTICS_TYPE, _status,
           description='OK / WARN / ERROR (zero: a fault), stamped'),
    Output('slip_state', 'std_msgs/msg/Float64MultiArray',
           lambda codec, out, s: codec.labelled_array(SLIP_FIELDS, out.slip_array),
           description='the slip state, labelled'),
    Output('soil_estimate', 'std_msgs/msg/Float64MultiArray', _soil,
           lambda out: out.soil is not None,
           description='the adaptation\'s estimate'),
    Output('predicted_path', 'nav_msgs/msg/Path', _path, lambda out: out.path is not None,
           description='C\'s path (at visualization.rate)'),
    Output('markers', 'visualization_msgs/msg/MarkerArray',
           lambda codec, out, s: codec.marker_array(out.stamp_ns, s.frames_base_link,
                                                    MARKER_NS, marker_specs(out)),
           lambda out: out.markers is not None,
           description='forces, pole, turn circle (idem)'),
)

#: THE output table: every per-cycle output of the node, name -> row, in publishing order.
OUTPUTS: Mapping[str, Output] = MappingProxyType({row.name: row for row in _ROWS})


def output_names(out: CycleOutput) -> list[str]:
    """The outputs this cycle publishes, in order.

    The corrections and ~/slip_state go out every cycle, ~/soil_estimate while adaptation
    runs, ~/predicted_path and ~/markers when the processor produced them (it throttles them
    to ``visualization.rate``).
    """
    return [row.name for row in _ROWS if row.present(out)]
