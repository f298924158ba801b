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
angular.z = omega_cmd) on ``cmd_vel_in``; the node republishes it on ``cmd_vel_out``, on
receipt (never from a timer: the forwarded command is the input's, at most one callback
later), with the yaw-rate feed-forward of the last valid cycle added (docs/model.md §8):

    angular.z_out = angular.z_in + a,    a = ramp(clip(V kappa_c, a_max))

where V kappa_c is ``CycleOutput.yaw_rate_correction`` (V the measured speed of C,
kappa_c = curvature_correction = -kappa_slip), a_max is ``command_filter.max_added_yaw_rate``
and the ramp limits a change of a away from zero to ``command_filter.added_yaw_rate_rate``
[rad/s^2] over the interval since the last command: |a| may grow by at most
rate x (t - t_prev) per command (from zero after a pass-through or at the first command), while
a step towards zero is never delayed (withdrawing a correction is always safe). Every other
field, the speed linear.x among them, is passed on unchanged. The contract, safe by
construction (:func:`filter_command` is a pure function of the command, the last cycle and
the previous :class:`FilteredCommand`):

- **refused**: a command with a NaN or an infinity in any of its six fields is not forwarded
  (``forwarded = False``), the correction is never added to it, and the status is ERROR for
  ``max(command_filter.timeout, diagnostics.period)`` after it;
- **stop and reverse**: linear.x <= 0 (a stop (0, 0), a turn on the spot, reversing) passes
  unchanged, bit for bit: the slip model is one of forward plowing;
- **pass-through**: while the correction is not valid (a fault, no cycle yet, or the last
  cycle older than ``timeout.wrench``: the watchdog's bound) the command passes unchanged, bit
  for bit, and :func:`command_filter_status` says why; except while the fault's correction is
  holding or fading (pipeline/failsoft.py): then the held or faded yaw rate is added (ramped
  and bounded as above), so the command never steps, and the status is WARN.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from plow_slip_ros.pipeline.records import NS, CycleOutput, DiagnosticRecord, Level
from plow_slip_ros.pipeline.settings import NODE_PARAMETER_SPECS, Settings

Vector3 = tuple[float, float, float]
FAILING_SOFT = ('holding', 'fading')   # CycleOutput.failsoft values that still add


@dataclass(frozen=True)
class CommandLimits:
    """The bounds of the added yaw rate (``command_filter.*``).

    Attributes:
        max_added_yaw_rate: largest |added yaw rate| a_max [rad/s].
        added_yaw_rate_rate: largest growth of |added yaw rate| [rad/s^2] (0: no ramp).
        max_gap: a command more than this after the last one [s] ramps from zero again
            (``command_filter.timeout``: the last added value is no base any more).
    """

    max_added_yaw_rate: float = NODE_PARAMETER_SPECS['command_filter.max_added_yaw_rate'].default
    added_yaw_rate_rate: float = NODE_PARAMETER_SPECS[
        'command_filter.added_yaw_rate_rate'].default
    max_gap: float = NODE_PARAMETER_SPECS['command_filter.timeout'].default

    @classmethod
    def of(cls, settings: Settings) -> CommandLimits:
        """The limits of ``settings`` (``command_filter.max_added_yaw_rate``, ``...rate``)."""
        return cls(float(settings.command_filter_max_added_yaw_rate),
                   float(settings.command_filter_added_yaw_rate_rate),
                   float(settings.command_filter_timeout))


#: No bound and no ramp: the bare arithmetic V kappa_c (tests, tools).
UNBOUNDED = CommandLimits(math.inf, 0.0, math.inf)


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
            filtering a held or faded correction, 'holding: <fault>' / 'fading: <fault>', or
            why it was refused.
        forwarded: False for a refused (non-finite) command: nothing goes out.
        bounded: the added yaw rate was clipped to a_max or held back by the ramp.
        ramp: the ramp's state after this command, (time [ns], added yaw rate [rad/s]).
        refused: commands refused so far (this one included).
        last_refused_ns: when the last one was refused [ns] (None: never).
    """

    received_ns: int
    linear: Vector3
    angular: Vector3
    filtering: bool
    added_yaw_rate: float = 0.0
    reason: str = ''
    forwarded: bool = True
    bounded: bool = False
    ramp: tuple[int, float] | None = None
    refused: int = 0
    last_refused_ns: int | None = None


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
    if age < 0.0:
        return f'correction from the future ({-age:.3f} s: the clock went back)'
    if not math.isfinite(out.yaw_rate_correction):   # never: the pipeline publishes no NaN
        return 'correction not finite'
    return ''


def command_reason(vx: float) -> str:
    """'' when a command of speed ``vx`` may get the feed-forward, else why it passes."""
    if vx == 0.0:
        return 'stop command (linear.x = 0)'
    if vx < 0.0:
        return 'reversing (linear.x < 0)'
    return ''


def ramped(target: float, previous: tuple[int, float] | None, now_ns: int,
           limits: CommandLimits) -> float:
    """clip(target, a_max), its growth away from zero limited since ``previous``.

    The allowed interval is [min(a_p, 0) - r dt, max(a_p, 0) + r dt] with a_p, t_p the
    previous added yaw rate and time, dt = now - t_p (a_p = 0, dt = 0 without one, when the
    clock went back or when dt > ``max_gap``), r = ``added_yaw_rate_rate`` (r = 0: no ramp).
    """
    value = min(max(target, -limits.max_added_yaw_rate), limits.max_added_yaw_rate)
    rate = limits.added_yaw_rate_rate
    if rate <= 0.0:
        return value
    if previous is None or now_ns < previous[0] or \
            (now_ns - previous[0]) / NS > limits.max_gap:
        last, dt = 0.0, 0.0
    else:
        last, dt = previous[1], (now_ns - previous[0]) / NS
    step = rate * dt
    return min(max(value, min(last, 0.0) - step), max(last, 0.0) + step)


def finite_command(linear: Vector3, angular: Vector3) -> bool:
    """True when all six fields of a command are finite (else it is refused)."""
    return all(math.isfinite(v) for v in (*linear, *angular))


def filter_command(linear: Vector3, angular: Vector3, out: CycleOutput | None,
                   last_cycle_ns: int | None, now_ns: int, max_age: float, *,
                   previous: FilteredCommand | None = None,
                   limits: CommandLimits = CommandLimits()) -> FilteredCommand:
    """``cmd_vel_in`` -> ``cmd_vel_out``: angular.z + a, unchanged, or refused (see module).

    Args:
        linear: the command's linear velocity [m/s].
        angular: the command's angular velocity [rad/s].
        out: the last cycle's output (None before the first cycle).
        last_cycle_ns: when that cycle ran (the node's clock) [ns].
        now_ns: the node's clock now [ns].
        max_age: the oldest usable cycle [s] (``timeout.wrench``).
        previous: the last command's result (the ramp's state, the refusals), None at first.
        limits: a_max and the ramp rate.
    """
    lin = (float(linear[0]), float(linear[1]), float(linear[2]))
    ang = (float(angular[0]), float(angular[1]), float(angular[2]))
    refused = previous.refused if previous is not None else 0
    last_refused = previous.last_refused_ns if previous is not None else None
    ramp = previous.ramp if previous is not None else None
    if not finite_command(lin, ang):
        bad = [n for n, v in zip(('linear.x', 'linear.y', 'linear.z', 'angular.x',
                                  'angular.y', 'angular.z'), lin + ang) if not math.isfinite(v)]
        return FilteredCommand(now_ns, lin, ang, False, 0.0,
                               f'refused: non-finite {", ".join(bad)}', forwarded=False,
                               ramp=ramp, refused=refused + 1, last_refused_ns=now_ns)
    reason = command_reason(lin[0]) or pass_reason(out, last_cycle_ns, now_ns, max_age)
    if reason:
        return FilteredCommand(now_ns, lin, ang, False, 0.0, reason, ramp=(now_ns, 0.0),
                               refused=refused, last_refused_ns=last_refused)
    assert out is not None
    target = float(out.yaw_rate_correction)
    added = ramped(target, ramp, now_ns, limits)
    soft = '' if out.valid else f'{out.failsoft}: {out.fault}'
    return FilteredCommand(now_ns, lin, (ang[0], ang[1], ang[2] + added), True, added, soft,
                           bounded=added != target, ramp=(now_ns, added), refused=refused,
                           last_refused_ns=last_refused)


def commanded_curvature(vx: float, wz: float) -> float | None:
    """Curvature omega / V of a commanded (V, omega) [1/m]; None below 0.1 m/s or not finite.

    The running gear's control of it is ``gear.first_order(-kappa)``: the steering angle
    atan(l kappa) (wheeled) or the belt speed ratio kappa B / 2 (tracked).
    """
    if not (math.isfinite(vx) and math.isfinite(wz)) or abs(vx) < 0.1:
        return None
    return wz / vx


def command_filter_status(name: str, hardware_id: str, last: FilteredCommand | None,
                          now_ns: int, timeout: float,
                          refusal_hold: float | None = None) -> DiagnosticRecord:
    """The ``'<name>: command filter'`` status at ``now_ns``.

    ERROR 'refused N non-finite commands (...)' for ``refusal_hold`` [s] (default
    ``timeout``) after the last refused command; else OK 'filtering' while commands come and
    get the feed-forward, WARN 'filtering (holding: <fault>)' / '(fading: ...)' while they get
    a held or faded one, WARN 'passing through: <reason>' while they pass unchanged for a
    fault (OK 'passing through: <reason>' for a stop or reverse command: nothing is wrong),
    STALE 'no command' when none came for ``timeout`` [s].
    """
    task = f'{name}: command filter'
    hold = timeout if refusal_hold is None else refusal_hold
    values = () if last is None else (
        ('added_yaw_rate', repr(last.added_yaw_rate)), ('linear_x', repr(last.linear[0])),
        ('angular_z_out', repr(last.angular[2])), ('bounded', str(last.bounded)),
        ('refused', str(last.refused)))
    if last is not None and last.last_refused_ns is not None and \
            0 <= (now_ns - last.last_refused_ns) / NS <= hold:
        why = '' if last.forwarded else f': {last.reason}'
        return DiagnosticRecord(task, Level.ERROR, f'refused {last.refused} non-finite '
                                f'command(s), not forwarded{why}', hardware_id, values)
    if last is None or (now_ns - last.received_ns) / NS > timeout:
        why = 'no command' if last is None else \
            f'no command for {(now_ns - last.received_ns) / NS:.3f} s'
        return DiagnosticRecord(task, Level.STALE, why, hardware_id, values)
    if last.filtering and last.reason:
        return DiagnosticRecord(task, Level.WARN, f'filtering ({last.reason})', hardware_id,
                                values)
    if last.filtering:
        return DiagnosticRecord(task, Level.OK, 'filtering', hardware_id, values)
    level = Level.OK if command_reason(last.linear[0]) else Level.WARN
    return DiagnosticRecord(task, level, f'passing through: {last.reason}', hardware_id,
                            values)
