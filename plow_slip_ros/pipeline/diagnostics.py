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
"""Diagnostics as a pure function of a snapshot of the pipeline.

:func:`diagnostics` turns a :class:`DiagnosticsSnapshot` (the input streams, the last cycle's
output, the solver's figures, the adaptation's estimate) into the statuses of
``/diagnostics``: inputs, solver, traction, correction, adaptation, clock, each OK / WARN / ERROR /
STALE with a message and key-value pairs, each named ``'<node name>: <task>'`` (the snapshot's
:attr:`DiagnosticsSnapshot.name`: the node's ``get_name()``, ``plow_slip`` in the replay).
:func:`correction_status` is the one status of the stamped ``~/correction_status``.
"""
from __future__ import annotations

from dataclasses import dataclass

from plow_slip_ros.model.estimator import Estimate, EstimateStatus, Reopen
from plow_slip_ros.pipeline.inputs import InputStatus
from plow_slip_ros.formats.params_file import NODE_NAME
from plow_slip_ros.pipeline.records import (
    NS, CycleOutput, DiagnosticRecord, Level, SolverStatus)
from plow_slip_ros.pipeline.settings import Settings
from plow_slip_ros.pipeline.timebase import JUMP_WARN_TIME, TimeJump

DEFAULT_NAME = NODE_NAME     # the node's default name
#: The level of the solver status of a cycle that ran the solver.
_SOLVER_LEVEL = {SolverStatus.OK: Level.OK, SolverStatus.NOT_CONVERGED: Level.WARN,
                 SolverStatus.LIMIT_EXCEEDED: Level.ERROR}
RATE_WARN_FACTOR = 0.8       # [1] WARN below this times input.<name>.expected_rate


@dataclass(frozen=True)
class InputSnapshot:
    """One input stream at the snapshot's time."""

    name: str
    status: InputStatus
    description: str           # InputStream.describe
    age: float | None          # [s] of the last accepted sample
    timeout: float             # [s]
    required: bool             # the cycle needs it (wrench, odometry; the IMU with use_imu_roll)
    has_sample: bool           # something was accepted once
    accepted: int
    discarded: int
    last_discard: str          # '' when none
    last_discard_ns: int | None
    expected_rate: float = 0.0        # [Hz] input.<name>.expected_rate (0: not monitored)
    rate: float | None = None         # [Hz] accepted over the last period (None: unknown)


@dataclass(frozen=True)
class SolverSnapshot:
    """The solver's figures of the last converged state."""

    nfev: int
    residual_norm: float


@dataclass(frozen=True)
class ClockSnapshot:
    """The clocks at the snapshot's time (pipeline/timebase.py)."""

    jump: TimeJump | None = None     # the last jump back, while recent
    standing: float = 0.0            # [s] ROS time has stood still on the steady clock
    stopped: bool = False            # ... for longer than time.clock_stop_timeout
    steady: bool = False             # the steady clock is known (the live node)
    jumps: int = 0                   # restarts on a new time base so far


@dataclass(frozen=True)
class DiagnosticsSnapshot:
    """What the diagnostics look at, at ``now_ns``."""

    now_ns: int
    inputs: tuple[InputSnapshot, ...]
    last_output: CycleOutput | None
    model_builds: int
    solver: SolverSnapshot | None
    estimate: Estimate | None        # None when adaptation is off
    weight: float                    # G [N]
    gauge: float                     # B [m]
    name: str = DEFAULT_NAME         # the node's name: statuses are '<name>: <task>'
    clock: ClockSnapshot = ClockSnapshot()
    correction_fresh: bool = True    # the last correction is valid and within its time-out
    reopen: Reopen | None = None     # the adaptation's last re-opening

    @property
    def prefix(self) -> str:
        """'<name>: ', the start of every status name."""
        return f'{self.name}: '


def _inputs_record(snap: DiagnosticsSnapshot, settings: Settings, hw: str) -> DiagnosticRecord:
    level = Level.OK
    problems = []
    values: list[tuple[str, str]] = []
    for inp in snap.inputs:
        name, age, state = inp.name, inp.age, inp.description
        values += [(f'{name}.state', state),
                   (f'{name}.age', 'none' if age is None else f'{age:.3f}'),
                   (f'{name}.accepted', str(inp.accepted)),
                   (f'{name}.discarded', str(inp.discarded)),
                   (f'{name}.last_discard', inp.last_discard or 'none')]
        recent = inp.last_discard_ns is not None and \
            snap.now_ns - inp.last_discard_ns <= settings.diagnostics_period * NS
        stale = age is None or age > inp.timeout
        rejected = inp.status is InputStatus.REJECTED
        if stale and rejected:
            state = 'missing' if age is None else f'stale ({age:.3f} s old)'
            rejected = False
        if stale and inp.required:
            level = max(level, Level.STALE)
            problems.append(f'{name} {state}')
        elif stale and inp.has_sample:
            level = max(level, Level.WARN)
            problems.append(f'{name} {state} (optional)')
        if rejected or recent:
            level = max(level, Level.WARN)
            problems.append(f'{name} discarded ({inp.discarded} in all): {inp.last_discard}')
        slow = _rate_problem(inp)
        if inp.expected_rate > 0.0:
            values.append((f'{name}.rate', 'unknown' if inp.rate is None
                           else f'{inp.rate:.2f}'))
        if slow:
            level = max(level, Level.WARN)
            problems.append(slow)
    return DiagnosticRecord(snap.prefix + 'inputs', level,
                            '; '.join(problems) if problems else 'all inputs fresh', hw,
                            tuple(values))


def _rate_problem(inp: InputSnapshot) -> str:
    """'' or why the measured rate is too low: below 0.8 x input.<name>.expected_rate.

    Only for an input that was received once: an input never received is 'missing' (a
    required one) or simply absent (an optional one, e.g. no IMU), not a rate drop.
    """
    if inp.expected_rate <= 0.0 or inp.rate is None or not inp.has_sample:
        return ''
    if inp.rate < RATE_WARN_FACTOR * inp.expected_rate:
        return (f'{inp.name} rate {inp.rate:.1f} Hz below {RATE_WARN_FACTOR:g} x the expected '
                f'{inp.expected_rate:g} Hz')
    return ''


def _solver_records(snap: DiagnosticsSnapshot, settings: Settings,
                    hw: str) -> list[DiagnosticRecord]:
    out = snap.last_output
    if out is None or out.solver_status == SolverStatus.NOT_RUN:
        why = out.fault if out is not None else 'no cycle yet'
        return [DiagnosticRecord(snap.prefix + 'solver', Level.STALE, f'not run: {why}', hw),
                DiagnosticRecord(snap.prefix + 'traction', Level.STALE, f'unknown: {why}', hw)]
    st = SolverStatus(out.solver_status)
    lvl = _SOLVER_LEVEL[st]
    msg = 'converged' if st is SolverStatus.OK else out.fault
    sv = [('status', st), ('feedforward', out.feedforward),
          ('model_builds', str(snap.model_builds)), ('roll', f'{out.roll:.4f}')]
    if snap.solver is not None and st is SolverStatus.OK:
        sv += [('nfev', str(snap.solver.nfev)),
               ('residual_norm', f'{snap.solver.residual_norm:.2e}')]
    records = [DiagnosticRecord(snap.prefix + 'solver', lvl, msg, hw, tuple(sv))]
    if st is SolverStatus.LIMIT_EXCEEDED:
        records.append(DiagnosticRecord(snap.prefix + 'traction', Level.ERROR,
                                        'hitch load beyond the traction limit', hw))
    elif st is SolverStatus.OK and out.slip is not None:
        margin = out.slip.traction_margin
        lvl = Level.WARN if margin < settings.diagnostics_traction_margin_warn else Level.OK
        msg = f'traction margin {margin:.3f}' + (' (low)' if lvl else '')
        records.append(DiagnosticRecord(snap.prefix + 'traction', lvl, msg, hw,
                                        (('traction_margin', f'{margin:.4f}'),)))
    else:
        records.append(DiagnosticRecord(snap.prefix + 'traction', Level.STALE,
                                        'unknown: solver failed', hw))
    return records


def _correction_record(snap: DiagnosticsSnapshot, hw: str) -> DiagnosticRecord:
    out = snap.last_output
    if out is None:
        return DiagnosticRecord(snap.prefix + 'correction', Level.STALE, 'no cycle yet', hw)
    lvl = Level.OK if out.valid and not out.clamped else Level.WARN
    msg = f'{out.failsoft or "zero"}: {out.fault}' if not out.valid else (
        'clamped' if out.clamped else ('rate limited' if out.rate_limited else 'active'))
    if out.valid and not snap.correction_fresh:   # never OK on inputs past their time-out
        lvl, msg = Level.WARN, 'expired: its inputs are past their time-out, no cycle since'
    return DiagnosticRecord(
        snap.prefix + 'correction', lvl, msg, hw,
        (('curvature_correction', f'{out.curvature_correction:.6f}'),
         ('steering_angle_correction', f'{out.steering_angle_correction:.6f}'),
         ('measured_steering_angle', 'none' if out.measured_steering_angle is None
          else f'{out.measured_steering_angle:.4f}')))


def _adaptation_record(snap: DiagnosticsSnapshot, settings: Settings,
                       hw: str) -> DiagnosticRecord:
    """OK while estimating (or off), WARN at the bound or while innovations are gated."""
    name = snap.prefix + 'adaptation'
    est = snap.estimate
    if est is None:
        return DiagnosticRecord(name, Level.OK, 'disabled', hw)
    bound = settings.adaptation_max_bias
    at_bound = abs(est.force) >= bound * snap.weight * (1 - 1e-9) or \
        abs(est.moment) >= bound * snap.weight * snap.gauge / 2 * (1 - 1e-9)
    f_std, m_std = est.std
    values = (('lateral_force_bias', f'{est.force:.1f}'),
              ('yaw_moment_bias', f'{est.moment:.1f}'),
              ('lateral_force_std', f'{f_std:.1f}'), ('yaw_moment_std', f'{m_std:.1f}'),
              ('updates', str(est.updates)), ('last', est.reason))
    reopen = snap.reopen
    if reopen is not None and snap.last_output is not None and \
            0 <= snap.last_output.stamp_ns - reopen.stamp_ns <= JUMP_WARN_TIME * NS:
        values += (('reopened', str(reopen.count)),)
        return DiagnosticRecord(name, Level.WARN, f'{reopen.reason} ({reopen.count} in all); '
                                f'now {est.reason}', hw, values)
    if est.status is EstimateStatus.INCONSISTENT:
        return DiagnosticRecord(name, Level.WARN, f'holding: {est.reason}', hw, values)
    if at_bound:
        return DiagnosticRecord(name, Level.WARN, 'estimate at its bound '
                                '(adaptation.max_bias)', hw, values)
    if est.status is EstimateStatus.NO_CONTROL:
        return DiagnosticRecord(name, Level.WARN, f'suspended: {est.reason}', hw, values)
    if est.status is EstimateStatus.GATED:
        return DiagnosticRecord(name, Level.WARN, est.reason, hw, values)
    msg = 'estimating' if est.updated else f'holding: {est.reason}'
    return DiagnosticRecord(name, Level.OK, msg, hw, values)


def correction_level(out: CycleOutput) -> Level:
    """ERROR on a fault, WARN while valid but clamped or rate limited, else OK."""
    if not out.valid:
        return Level.ERROR
    return Level.WARN if (out.clamped or out.rate_limited) else Level.OK


def _clock_record(snap: DiagnosticsSnapshot, settings: Settings,
                  hw: str) -> DiagnosticRecord:
    """ERROR while the ROS clock stopped, WARN for a while after a jump back, else OK."""
    c = snap.clock
    values = (('standing', f'{c.standing:.3f}'), ('jumps', str(c.jumps)),
              ('steady_clock', 'true' if c.steady else 'false'))
    name = snap.prefix + 'clock'
    if c.stopped:
        return DiagnosticRecord(name, Level.ERROR, f'clock stopped: ROS time still for '
                                f'{c.standing:.1f} s on the steady clock (time.clock_stop_'
                                f'timeout {settings.time_clock_stop_timeout:g} s); correction '
                                'withdrawn', hw, values)
    if c.jump is not None:
        return DiagnosticRecord(name, Level.WARN, f'{c.jump.describe()}: inputs, filters and '
                                'fail-soft restarted on the new time base', hw, values)
    return DiagnosticRecord(name, Level.OK, 'running', hw, values)


def correction_status(out: CycleOutput, name: str = DEFAULT_NAME,
                      hardware_id: str = DEFAULT_NAME) -> DiagnosticRecord:
    """The one status of ``~/correction_status``, stamped like the cycle's outputs.

    Named after the node; OK while the correction is valid, WARN while valid but clamped or
    rate limited, ERROR on a fault (never OK while holding or fading). The message on a fault
    is what the correction does and why, 'holding: <fault>', 'fading: <fault>' or 'zero:
    <fault>', else 'active' ('active, clamped', 'active, rate limited'); the values are the
    corrections, the heading offset and ``valid`` ('true'/'false').
    """
    level = correction_level(out)
    if not out.valid:
        message = f'{out.failsoft or "zero"}: {out.fault or "fault"}'
    elif out.clamped:
        message = 'active, clamped'
    elif out.rate_limited:
        message = 'active, rate limited'
    else:
        message = 'active'
    return DiagnosticRecord(name, level, message, hardware_id or DEFAULT_NAME, (
        ('curvature_correction', repr(out.curvature_correction)),
        ('steering_angle_correction', repr(out.steering_angle_correction)),
        ('track_speed_ratio_correction', repr(out.track_speed_ratio_correction)),
        ('heading_offset', repr(out.heading_offset)),
        ('valid', 'true' if out.valid else 'false')))


def diagnostics(snapshot: DiagnosticsSnapshot,
                settings: Settings) -> tuple[DiagnosticRecord, ...]:
    """The statuses at the snapshot's time: inputs, solver, traction, correction, adaptation."""
    hw = settings.hardware_id
    return (_inputs_record(snapshot, settings, hw), *_solver_records(snapshot, settings, hw),
            _correction_record(snapshot, hw), _adaptation_record(snapshot, settings, hw),
            _clock_record(snapshot, settings, hw))
