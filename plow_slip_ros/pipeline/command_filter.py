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
"""The command filter, without ROS: a velocity command with the slip feed-forward added.

A path tracker (Nav2's controller_server, a pure pursuit) commands (linear.x = V_cmd,
angular.z = omega_cmd) on ``cmd_vel_in``; the node republishes it on ``cmd_vel_out`` with the
yaw-rate feed-forward of the last valid cycle added (docs/model.md §8):

    angular.z_out = angular.z_in + V kappa_c,    kappa_c = curvature_correction = -kappa_slip

where V is the measured speed of C (``CycleOutput.yaw_rate_correction`` = V kappa_c); every
other field, the speed linear.x among them, is passed on unchanged. While the correction is
not valid (a fault, no cycle yet, or the last cycle older than ``timeout.wrench``: the
watchdog's bound) the command passes through unchanged, bit for bit, and
:func:`command_filter_status` says why; except while the fault's correction is holding or
fading (pipeline/failsoft.py): then the held or faded yaw rate is added, so the command never
steps, and the status is WARN.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from plow_slip_ros.pipeline.records import NS, CycleOutput, DiagnosticRecord, Level

Vector3 = tuple[float, float, float]
FAILING_SOFT = ('holding', 'fading')   # CycleOutput.failsoft values that still add


@dataclass(frozen=True)
class FilteredCommand:
    """One filtered command: what goes out on ``cmd_vel_out`` and why.

    Attributes:
        received_ns: when the input command arrived (the node's clock) [ns].
        linear: linear velocity (x, y, z) [m/s], the input's.
        angular: angular velocity (x, y, z) [rad/s]; z with the feed-forward when filtering.
        filtering: the feed-forward was added.
        added_yaw_rate: what was added to angular.z [rad/s] (0 when passing through).
        reason: why the command passes through unchanged ('' when filtering), or while
            filtering a held or faded correction, 'holding: <fault>' / 'fading: <fault>'.
    """

    received_ns: int
    linear: Vector3
    angular: Vector3
    filtering: bool
    added_yaw_rate: float = 0.0
    reason: str = ''


def pass_reason(out: CycleOutput | None, last_cycle_ns: int | None, now_ns: int,
                max_age: float) -> str:
    """'' when the correction of ``out`` may be added at ``now_ns``, else why not."""
    if out is None or last_cycle_ns is None:
        return 'no correction yet'
    if not out.valid and out.failsoft not in FAILING_SOFT:
        return f'correction not valid: {out.fault}'
    age = (now_ns - last_cycle_ns) / NS
    if age > max_age:
        return f'correction {age:.3f} s old (timeout.wrench {max_age:g} s)'
    if not math.isfinite(out.yaw_rate_correction):   # never: the pipeline publishes no NaN
        return 'correction not finite'
    return ''


def filter_command(linear: Vector3, angular: Vector3, out: CycleOutput | None,
                   last_cycle_ns: int | None, now_ns: int, max_age: float) -> FilteredCommand:
    """``cmd_vel_in`` -> ``cmd_vel_out``: angular.z + V kappa_c, or unchanged (see module).

    Args:
        linear: the command's linear velocity [m/s].
        angular: the command's angular velocity [rad/s].
        out: the last cycle's output (None before the first cycle).
        last_cycle_ns: when that cycle ran (the node's clock) [ns].
        now_ns: the node's clock now [ns].
        max_age: the oldest usable cycle [s] (``timeout.wrench``).
    """
    lin = (float(linear[0]), float(linear[1]), float(linear[2]))
    ang = (float(angular[0]), float(angular[1]), float(angular[2]))
    reason = pass_reason(out, last_cycle_ns, now_ns, max_age)
    if reason:
        return FilteredCommand(now_ns, lin, ang, False, 0.0, reason)
    assert out is not None
    added = float(out.yaw_rate_correction)
    soft = '' if out.valid else f'{out.failsoft}: {out.fault}'
    return FilteredCommand(now_ns, lin, (ang[0], ang[1], ang[2] + added), True, added, soft)


def commanded_curvature(vx: float, wz: float) -> float | None:
    """Curvature omega / V of a commanded (V, omega) [1/m]; None below 0.1 m/s or not finite.

    The running gear's control of it is ``gear.first_order(-kappa)``: the steering angle
    atan(l kappa) (wheeled) or the belt speed ratio kappa B / 2 (tracked).
    """
    if not (math.isfinite(vx) and math.isfinite(wz)) or abs(vx) < 0.1:
        return None
    return wz / vx


def command_filter_status(name: str, hardware_id: str, last: FilteredCommand | None,
                          now_ns: int, timeout: float) -> DiagnosticRecord:
    """The ``'<name>: command filter'`` status at ``now_ns``.

    OK 'filtering' while commands come and get the feed-forward, WARN 'filtering (holding:
    <fault>)' / '(fading: ...)' while they get a held or faded one, WARN 'passing through:
    <reason>' while they pass unchanged, STALE 'no command' when none came for ``timeout``
    [s].
    """
    task = f'{name}: command filter'
    if last is None or (now_ns - last.received_ns) / NS > timeout:
        why = 'no command' if last is None else \
            f'no command for {(now_ns - last.received_ns) / NS:.3f} s'
        return DiagnosticRecord(task, Level.STALE, why, hardware_id)
    values = (('added_yaw_rate', repr(last.added_yaw_rate)),
              ('linear_x', repr(last.linear[0])), ('angular_z_out', repr(last.angular[2])))
    if last.filtering and last.reason:
        return DiagnosticRecord(task, Level.WARN, f'filtering ({last.reason})', hardware_id,
                                values)
    if last.filtering:
        return DiagnosticRecord(task, Level.OK, 'filtering', hardware_id, values)
    return DiagnosticRecord(task, Level.WARN, f'passing through: {last.reason}', hardware_id,
                            values)
