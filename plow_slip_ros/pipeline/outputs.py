"""What one cycle publishes, without ROS: names, types, marker content and CDR payloads.

The node (:mod:`plow_slip_ros.ros.convert`) builds rclpy messages from these; the bag replay
writes :func:`cycle_payloads` directly (hand-written little-endian CDR from
:mod:`~plow_slip_ros.formats.cdr`,
zero padding, so a replay is byte-identical from run to run). A test
checks that each payload deserialises to exactly the message the node publishes.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from plow_slip_ros.formats import cdr
from plow_slip_ros.pipeline.records import SLIP_FIELDS, SOIL_FIELDS, CycleOutput

MARKER_NS = 'plow_slip'
FORCE_SCALE = 1e-4  # [m/N] marker arrow length per newton
ARROW, SPHERE, LINE_STRIP = 0, 2, 4   # visualization_msgs/Marker types
ADD, DELETE = 0, 2                    # visualization_msgs/Marker actions

#: Every per-cycle output of the node: name under the node namespace -> message type.
OUTPUT_TYPES = {
    'steering_correction': 'geometry_msgs/msg/TwistStamped',
    'curvature_correction': 'std_msgs/msg/Float64',
    'steering_angle_correction': 'std_msgs/msg/Float64',
    'track_speed_ratio_correction': 'std_msgs/msg/Float64',
    'heading_offset': 'std_msgs/msg/Float64',
    'slip_state': 'std_msgs/msg/Float64MultiArray',
    'soil_estimate': 'std_msgs/msg/Float64MultiArray',
    'predicted_path': 'nav_msgs/msg/Path',
    'markers': 'visualization_msgs/msg/MarkerArray',
}


@dataclass(frozen=True)
class MarkerSpec:
    """One marker: what differs from a default visualization_msgs/Marker."""

    id: int
    type: int
    action: int = ADD
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    scale: tuple[float, float, float] = (0.0, 0.0, 0.0)
    color: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)
    points: tuple[tuple[float, float, float], ...] = ()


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
        pts = tuple((float(cx + r * math.cos(2 * math.pi * i / 90)),
                     float(cy + r * math.sin(2 * math.pi * i / 90)), 0.0) for i in range(91))
        specs.append(MarkerSpec(2, LINE_STRIP, scale=(0.05, 0.0, 0.0),
                                color=(0.0, 1.0, 1.0, 1.0), points=pts))
    for i, sf in enumerate(md.side_forces):
        specs.append(_arrow(3 + i, (sf.x, sf.y), (sf.fx, sf.fy), (0.0, 1.0, 0.0)))
    return specs


def output_names(out: CycleOutput) -> list[str]:
    """The outputs this cycle publishes, in order (corrections and ~/slip_state always)."""
    names = ['steering_correction', 'curvature_correction', 'steering_angle_correction',
             'track_speed_ratio_correction', 'heading_offset', 'slip_state']
    if out.soil is not None:
        names.append('soil_estimate')
    if out.path is not None:
        names.append('predicted_path')
    if out.markers is not None:
        names.append('markers')
    return names


def cycle_payloads(out: CycleOutput, settings: Any) -> list[tuple[str, bytes]]:
    """(output name, CDR bytes) of everything one cycle publishes (as the node does)."""
    base, odom = settings.frames_base_link, settings.frames_odom
    payload = {
        'steering_correction': lambda: cdr.encode_twist_stamped(
            out.stamp_ns, base, (out.speed, out.lateral_velocity_correction, 0.0),
            (0.0, 0.0, out.yaw_rate_correction)),
        'curvature_correction': lambda: cdr.encode_float64(out.curvature_correction),
        'steering_angle_correction': lambda: cdr.encode_float64(out.steering_angle_correction),
        'track_speed_ratio_correction': lambda: cdr.encode_float64(
            out.track_speed_ratio_correction),
        'heading_offset': lambda: cdr.encode_float64(out.heading_offset),
        'slip_state': lambda: cdr.encode_labelled_array(','.join(SLIP_FIELDS),
                                                        out.slip_array),
        'soil_estimate': lambda: cdr.encode_labelled_array(','.join(SOIL_FIELDS),
                                                           out.soil.as_tuple()),
        'predicted_path': lambda: cdr.encode_path(out.stamp_ns, odom, out.path.x, out.path.y,
                                                  out.path.theta),
        'markers': lambda: cdr.encode_marker_array(out.stamp_ns, base, MARKER_NS,
                                                   marker_specs(out)),
    }
    return [(name, payload[name]()) for name in output_names(out)]
