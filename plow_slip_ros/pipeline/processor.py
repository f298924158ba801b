"""The node's per-cycle processing without ROS: input checks, filtering, staleness, solving.

:class:`SlipProcessor` is what ``slip_node`` runs between its subscriptions and publishers, and
what a bag replay drives with the messages in log-time order. It never imports rclpy and never
reads a clock: every time is an integer number of nanoseconds passed in by the caller
(``stamp_ns`` from a header, ``received_ns`` and ``now_ns`` from the node's clock or the bag's
log time). Given the same calls it returns bit-identical outputs.

One cycle (MODEL.md §5, §7, §8):

1. the latest accepted hitch wrench, low-pass filtered with ``filter.wrench_time_constant``
   and moved from the sensor frame to base_link (mounting ``wrench_sensor.x/.y/.yaw``);
2. the equilibrium slip state for it (warm started from the previous cycle);
3. the curvature correction -kappa, the yaw-rate feed-forward -V kappa, the lateral drift
   velocity -V sin(psi) and the steering angle correction (exact feed-forward when the solver
   provides it, else the first-order delta_s = -atan(l kappa)), clamped by ``limits.*`` and
   rate limited against the stamp of the wrench;
4. the uncontrolled path over ``prediction.horizon`` from the current odometry pose.

Faults (a required input missing, older than its time-out or its latest message rejected, or a
solver failure) give a zero correction and ``valid = False``; the rate limiter restarts from
zero, so the correction ramps up again once valid input returns.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Sequence

import numpy as np

from plow_slip_ros.errors import ParameterError
from plow_slip_ros.model import HitchLoad, Params, SlipModel, SlipState
from plow_slip_ros.model.estimator import Estimate, SideDifferenceEstimator
from plow_slip_ros.model.steering import exact_feedforward, first_order
from plow_slip_ros.model.trajectory import Pose2D, predict_path
from plow_slip_ros.pipeline.records import (
    LARGE, NS, CycleOutput, DiagnosticRecord, Level, MarkerData, PathRecord, SideForce,
    SlipRecord, SoilRecord)
from plow_slip_ros.pipeline.settings import Settings


# -- inputs -------------------------------------------------------------------------------
@dataclass
class _Input:
    """Book-keeping of one input stream."""

    name: str
    stamp_ns: int | None = None       # last accepted
    accepted: int = 0
    discarded: int = 0
    rejected: str = ''                # reason when the latest message was rejected
    last_discard_ns: int | None = None
    last_discard_reason: str = ''

    def age(self, now_ns: int) -> float | None:
        return None if self.stamp_ns is None else (now_ns - self.stamp_ns) / NS

    def state(self, now_ns: int, timeout: float) -> str:
        """'missing', 'stale', 'rejected: ...' or 'ok'."""
        if self.rejected:
            return f'rejected: {self.rejected}'
        age = self.age(now_ns)
        if age is None:
            return 'missing'
        if age > timeout:
            return f'stale ({age:.3f} s old)'
        return 'ok'


def _clip(value: float, limit: float) -> float:
    return min(max(value, -limit), limit)


def _ratio(num: float, den: float) -> float:
    """num/den clipped to +-LARGE; +-LARGE (sign of num, + for 0) when den = 0."""
    if den == 0.0:
        return LARGE if num == 0.0 else math.copysign(LARGE, num)
    return _clip(num / den, LARGE)


def _lowpass(old: tuple[float, ...] | None, new: tuple[float, ...], old_ns: int | None,
             new_ns: int, tau: float, reset_after: float) -> tuple[float, ...]:
    """First-order low-pass y += (1 - exp(-dt/tau)) (x - y); restarts at x after a gap.

    ``tau <= 0`` passes x through; a gap longer than ``reset_after`` [s] (a stale input)
    restarts the filter at the new sample.
    """
    if old is None or old_ns is None or tau <= 0.0 or (new_ns - old_ns) / NS > reset_after:
        return tuple(new)
    a = 1.0 - math.exp(-(new_ns - old_ns) / NS / tau)
    return tuple(o + a * (n - o) for o, n in zip(old, new))


def _finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)


class SlipProcessor:
    """Per-cycle processing of the slip node (ROS-free, deterministic).

    Feed messages with the ``on_*`` methods (``received_ns``: the clock when it arrived, for
    the check against stamps from the future) and call :meth:`cycle`. With
    ``cycle.source == 'wrench'`` the node calls :meth:`cycle` after every wrench message and,
    while no wrench comes, whenever :meth:`watchdog_due`.
    """

    def __init__(self, params: Params, settings: Settings | None = None) -> None:
        """Start with the model ``params`` (field.roll is the fallback roll) and ``settings``."""
        self.params = params
        self.settings = settings if settings is not None else Settings()
        self._model_params = params
        self.model = SlipModel(params)
        self.model_builds = 1
        self._inputs = {n: _Input(n) for n in ('wrench', 'odom', 'imu', 'joint_states')}
        self._wrench_filtered: tuple[float, float, float] | None = None  # fx, fy, tz base_link
        self._odom: tuple[float, ...] | None = None  # x, y, yaw, vx, vy, wz
        self._roll_filtered: float | None = None
        self._steering: float | None = None
        self._state: SlipState | None = None
        self._ff_state: SlipState | None = None
        self._limiter: tuple[int, float, float] | None = None  # stamp, curvature, steering
        self._last_cycle_ns: int | None = None
        self._last_cycle_stamp: int | None = None
        self._last_output: CycleOutput | None = None
        self._reference_ns: int | None = None
        self._last_visual_ns: int | None = None
        self.estimator = SideDifferenceEstimator(self.model,
                                                 self.settings.estimator_settings())

    # -- configuration ------------------------------------------------------------------
    def set_params(self, params: Params | None = None, settings: Settings | None = None) -> None:
        """Apply new model parameters and/or settings (already validated).

        A change of the model parameters rebuilds the :class:`SlipModel`; the warm start is
        kept (it is only used when its unknowns match).
        """
        if settings is not None:
            if settings.estimator_settings() != self.settings.estimator_settings():
                self.estimator.settings = settings.estimator_settings()
            self.settings = settings
        if params is not None and params != self.params:
            self.params = params
            self._rebuild(self._roll_for_model(self._reference_ns), force=True)

    # -- inputs -------------------------------------------------------------------------
    def _check_stamp(self, inp: _Input, stamp_ns: int, received_ns: int | None) -> str:
        if received_ns is not None:
            self._reference_ns = received_ns
        reference = received_ns if received_ns is not None else self._reference_ns
        if inp.stamp_ns is not None:
            if stamp_ns == inp.stamp_ns:
                return 'duplicated stamp'
            if stamp_ns < inp.stamp_ns:
                return f'stamp out of order ({(inp.stamp_ns - stamp_ns) / NS:.3f} s back)'
        if reference is not None and stamp_ns - reference > self.settings.input_max_future * NS:
            return f'stamp {(stamp_ns - reference) / NS:.3f} s in the future'
        return ''

    @staticmethod
    def _discard(inp: _Input, reason: str, received_ns: int | None, stamp_ns: int) -> bool:
        inp.rejected = reason
        inp.discarded += 1
        inp.last_discard_ns = received_ns if received_ns is not None else stamp_ns
        inp.last_discard_reason = reason
        return False

    @staticmethod
    def _accept(inp: _Input, stamp_ns: int) -> bool:
        inp.rejected = ''
        inp.accepted += 1
        inp.stamp_ns = stamp_ns
        return True

    def on_wrench(self, stamp_ns: int, frame_id: str, fx: float, fy: float, fz: float,
                  tx: float, ty: float, tz: float, *, received_ns: int | None = None) -> bool:
        """A hitch wrench on the tractor in the sensor frame [N, N m]; True if accepted."""
        s = self.settings
        inp = self._inputs['wrench']
        stamp_ns = int(stamp_ns)
        weight = self.params.tractor.weight
        reason = self._check_stamp(inp, stamp_ns, received_ns)
        if not reason and frame_id != s.frames_hitch:
            reason = f'frame {frame_id!r}, expected {s.frames_hitch!r}'
        if not reason and not _finite(fx, fy, fz, tx, ty, tz):
            reason = 'NaN or Inf component'
        if not reason and math.sqrt(fx * fx + fy * fy + fz * fz) > s.input_max_force_factor \
                * weight:
            reason = (f'|F| = {math.sqrt(fx * fx + fy * fy + fz * fz):.0f} N exceeds '
                      f'{s.input_max_force_factor:g} x weight')
        if not reason and math.sqrt(tx * tx + ty * ty + tz * tz) > s.input_max_force_factor \
                * weight * 1.0:
            reason = f'|T| exceeds {s.input_max_force_factor:g} x weight x 1 m'
        if reason:
            return self._discard(inp, reason, received_ns, stamp_ns)
        c, sn = math.cos(s.wrench_sensor_yaw), math.sin(s.wrench_sensor_yaw)
        sample = (c * fx - sn * fy, sn * fx + c * fy, float(tz))
        self._wrench_filtered = _lowpass(  # type: ignore[assignment]
            self._wrench_filtered, sample, inp.stamp_ns, stamp_ns,
            s.filter_wrench_time_constant, s.timeout_wrench)
        return self._accept(inp, stamp_ns)

    def on_odom(self, stamp_ns: int, frame_id: str, child_frame_id: str, x: float, y: float,
                yaw: float, vx: float, vy: float, wz: float, *,
                received_ns: int | None = None) -> bool:
        """Odometry: pose of base_link in odom [m, rad], twist in base_link; True if accepted."""
        s = self.settings
        inp = self._inputs['odom']
        stamp_ns = int(stamp_ns)
        reason = self._check_stamp(inp, stamp_ns, received_ns)
        if not reason and (frame_id != s.frames_odom or child_frame_id != s.frames_base_link):
            reason = (f'frames {frame_id!r} -> {child_frame_id!r}, expected '
                      f'{s.frames_odom!r} -> {s.frames_base_link!r}')
        if not reason and not _finite(x, y, yaw, vx, vy, wz):
            reason = 'NaN or Inf component'
        if not reason and math.hypot(vx, vy) > s.input_max_speed:
            reason = f'speed {math.hypot(vx, vy):.1f} m/s exceeds {s.input_max_speed:g} m/s'
        if not reason and abs(wz) > s.input_max_yaw_rate:
            reason = f'yaw rate {wz:.2f} rad/s exceeds {s.input_max_yaw_rate:g} rad/s'
        if not reason and (abs(x) > 1e7 or abs(y) > 1e7):
            reason = 'position beyond 1e7 m'
        if reason:
            return self._discard(inp, reason, received_ns, stamp_ns)
        self._odom = (float(x), float(y), float(yaw), float(vx), float(vy), float(wz))
        return self._accept(inp, stamp_ns)

    def on_imu(self, stamp_ns: int, frame_id: str, qx: float, qy: float, qz: float, qw: float,
               wz: float, *, received_ns: int | None = None) -> bool:
        """IMU orientation (quaternion) and yaw rate; the roll is low-pass filtered."""
        s = self.settings
        inp = self._inputs['imu']
        stamp_ns = int(stamp_ns)
        reason = self._check_stamp(inp, stamp_ns, received_ns)
        if not reason and s.frames_imu and frame_id != s.frames_imu:
            reason = f'frame {frame_id!r}, expected {s.frames_imu!r}'
        if not reason and not _finite(qx, qy, qz, qw, wz):
            reason = 'NaN or Inf component'
        norm = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw) if not reason else 1.0
        if not reason and abs(norm - 1.0) > 0.1:
            reason = f'quaternion norm {norm:.3f} is not 1'
        if reason:
            return self._discard(inp, reason, received_ns, stamp_ns)
        qx, qy, qz, qw = qx / norm, qy / norm, qz / norm, qw / norm
        roll = math.atan2(2.0 * (qw * qx + qy * qz), 1.0 - 2.0 * (qx * qx + qy * qy))
        self._roll_filtered = _lowpass(
            None if self._roll_filtered is None else (self._roll_filtered,), (roll,),
            inp.stamp_ns, stamp_ns, s.filter_roll_time_constant, s.timeout_imu)[0]
        return self._accept(inp, stamp_ns)

    def on_joint_state(self, stamp_ns: int, names: Sequence[str],
                       positions: Sequence[float], *, received_ns: int | None = None) -> bool:
        """Joint states; only the steering joint is used. False if rejected or absent."""
        s = self.settings
        if s.steering_joint not in names:
            return False
        inp = self._inputs['joint_states']
        stamp_ns = int(stamp_ns)
        index = list(names).index(s.steering_joint)
        reason = self._check_stamp(inp, stamp_ns, received_ns)
        if not reason and index >= len(positions):
            reason = 'no position for the steering joint'
        if not reason and not _finite(positions[index]):
            reason = 'NaN or Inf position'
        if not reason and abs(positions[index]) > math.pi:
            reason = f'steering angle {positions[index]:.2f} rad beyond pi'
        if reason:
            return self._discard(inp, reason, received_ns, stamp_ns)
        self._steering = _lowpass(
            None if self._steering is None else (self._steering,), (float(positions[index]),),
            inp.stamp_ns, stamp_ns, s.filter_steering_time_constant,
            s.timeout_joint_states)[0]
        return self._accept(inp, stamp_ns)

    # -- the cycle ----------------------------------------------------------------------
    def discarded_counts(self) -> dict[str, int]:
        """Messages discarded so far, per input (wrench, odom, imu, joint_states)."""
        return {name: inp.discarded for name, inp in self._inputs.items()}

    def cycle_due(self, stamp_ns: int) -> bool:
        """In wrench mode: True when a cycle is due for a wrench stamped ``stamp_ns``.

        Cycles run at most at ``cycle.rate``: one is due when the stamp advanced by 90 % of the
        period since the last cycle's (the margin absorbs jitter of the sensor's stamps).
        """
        last = self._last_cycle_stamp
        return last is None or stamp_ns < last or \
            (stamp_ns - last) >= 0.9 * NS / self.settings.cycle_rate

    def watchdog_due(self, now_ns: int) -> bool:
        """In wrench mode: True when no cycle ran for longer than the wrench time-out."""
        if self._last_cycle_ns is None:
            return True
        return (now_ns - self._last_cycle_ns) / NS > self.settings.timeout_wrench

    def _roll_for_model(self, now_ns: int | None) -> float:
        s = self.settings
        imu = self._inputs['imu']
        if s.use_imu_roll and self._roll_filtered is not None and now_ns is not None and \
                imu.state(now_ns, s.timeout_imu) == 'ok':
            return self._roll_filtered
        return self.params.field.roll

    def _rebuild(self, roll: float, force: bool = False) -> None:
        """Rebuild the model for ``roll`` when it moved more than the threshold (or forced).

        The preset roll (IMU off or stale) is used exactly; an IMU roll is quantised by
        ``filter.roll_rebuild_threshold`` since a rebuild per IMU message would be too slow.
        """
        current = self._model_params.field.roll
        if not force:
            if roll == self.params.field.roll:
                if self._model_params == self.params:
                    return
            elif abs(roll - current) <= self.settings.filter_roll_rebuild_threshold:
                return
        try:
            model_params = self.params if roll == self.params.field.roll else \
                self.params.replace(**{'field.roll': roll})
        except ParameterError:
            model_params = self.params  # an IMU roll beyond the model's range: keep the preset
        if model_params != self._model_params or force:
            self._model_params = model_params
            self.model = SlipModel(model_params)
            self.model_builds += 1
            if hasattr(self, 'estimator'):
                self.estimator.set_model(self.model)

    def cycle(self, now_ns: int, *, with_diagnostics: bool = False) -> CycleOutput:
        """Run one cycle at ``now_ns`` and return what to publish.

        ``with_diagnostics`` also fills :attr:`CycleOutput.diagnostics` (the statuses right
        after this cycle); the node and the replay publish :meth:`diagnostics` on their own
        1 Hz timer instead, so the hot path leaves it empty.
        """
        now_ns = int(now_ns)
        s = self.settings
        self._last_cycle_ns = now_ns
        self._last_cycle_stamp = self._inputs['wrench'].stamp_ns
        self._reference_ns = now_ns if self._reference_ns is None else max(
            self._reference_ns, now_ns)
        self._rebuild(self._roll_for_model(now_ns))
        wrench = self._inputs['wrench']
        odom = self._inputs['odom']
        fault = ''
        for inp, timeout in ((wrench, s.timeout_wrench), (odom, s.timeout_odom)):
            state = inp.state(now_ns, timeout)
            if state != 'ok':
                fault = f'{inp.name} {state}'
                break
        speed = self._odom[3] if self._odom is not None and not odom.rejected and \
            odom.state(now_ns, s.timeout_odom) == 'ok' else 0.0
        joints = self._inputs['joint_states']
        steering = self._steering if joints.state(now_ns, s.timeout_joint_states) == 'ok' \
            else None
        wheeled = self.params.tractor.kind == 'wheeled'
        c = self.params.control
        control = (c.steering_angle if wheeled else c.track_speed_ratio) if steering is None \
            else steering
        control_kw = {'steering_angle': control} if wheeled else {'track_speed_ratio': control}
        bias = self.estimator.estimate.bias if s.adaptation_enabled else (0.0, 0.0, 0.0)
        state: SlipState | None = None
        ff: SlipState | None = None
        status = 'not_run'
        load = None
        if not fault:
            fx, fy, tz = self._wrench_filtered  # type: ignore[misc]
            load = HitchLoad((fx, fy), (s.wrench_sensor_x, s.wrench_sensor_y), tz)
            state = self.model.solve(load, guess=self._state, bias=bias, **control_kw)
            if not state.success and self._state is not None:
                # cold start: the warm one may mislead
                state = self.model.solve(load, bias=bias, **control_kw)
            status = state.status
            if state.success:
                self._state = state
            else:
                fault = f'solver {state.status}: {state.message}'
        if fault:
            self._limiter = (now_ns, 0.0, 0.0)  # the ramp restarts from zero
            soil = self._soil_record(self.estimator.estimate, False) \
                if s.adaptation_enabled else None
            out = self._output(now_ns, now_ns, False, fault, speed, 0.0, 0.0, 0.0, 0.0, 0.0,
                               'none', False, False, status, state, None, load, steering, soil,
                               with_diagnostics)
            return out
        assert state is not None and load is not None
        stamp = wrench.stamp_ns
        assert stamp is not None
        soil = None
        if s.adaptation_enabled:
            _, _, _, vx, vy, wz = self._odom  # type: ignore[misc]
            est = self.estimator.update(stamp, state, vx, wz, vy, control)
            soil = self._soil_record(est, est.updated)
            bias = est.bias
        kappa = state.curvature
        psi = state.drift_angle
        # the slip's own curvature: the model's minus the no-slip (kinematic) one of the control
        if wheeled:
            kinematic = math.tan(control) / self.params.wheels.wheelbase
        else:
            kinematic = 2.0 * control / self.params.tractor.gauge
        slip_curvature = kappa - kinematic
        curvature = -slip_curvature
        mode = 'first_order'
        value = first_order(self.params, slip_curvature)   # MODEL.md §8, first order
        if s.feedforward == 'exact':
            exact = exact_feedforward(self.model, load, self._ff_state, bias=bias)
            if not exact.success and self._ff_state is not None:
                exact = exact_feedforward(self.model, load, bias=bias)  # cold start
            if exact.success:
                ff = self._ff_state = exact.state
                mode = 'exact'
                value = exact.value - (c.steering_angle if wheeled else c.track_speed_ratio)
        steer, track = (value, 0.0) if wheeled else (0.0, value)
        curvature_c = _clip(curvature, s.limits_curvature)
        steer_c = _clip(steer, s.limits_steering_angle)
        clamped = curvature_c != curvature or steer_c != steer
        rate_limited = False
        previous = self._limiter if self._limiter is not None else (stamp, 0.0, 0.0)
        dt = max(stamp - previous[0], 0) / NS
        limited = []
        for value, old, rate in ((curvature_c, previous[1], s.limits_curvature_rate),
                                 (steer_c, previous[2], s.limits_steering_angle_rate)):
            if rate > 0.0:
                new = min(max(value, old - rate * dt), old + rate * dt)
                rate_limited = rate_limited or new != value
                value = new
            limited.append(value)
        curvature_c, steer_c = limited
        self._limiter = (stamp, curvature_c, steer_c)
        return self._output(now_ns, stamp, True, '', speed, speed * curvature_c,
                            -speed * math.sin(psi), curvature_c, steer_c, track, mode, clamped,
                            rate_limited, status, state, ff, load, steering, soil,
                            with_diagnostics)

    def _output(self, now_ns: int, stamp_ns: int, valid: bool, fault: str, speed: float,
                yaw_rate: float, lateral: float, curvature: float, steer: float, track: float,
                mode: str, clamped: bool, rate_limited: bool, status: str,
                state: SlipState | None, ff: SlipState | None, load: HitchLoad | None,
                steering: float | None, soil: SoilRecord | None = None,
                with_diagnostics: bool = False) -> CycleOutput:
        slip = markers = path = None
        heading = 0.0
        rate = self.settings.visualization_rate
        last = self._last_visual_ns
        visual = last is None or stamp_ns < last or rate <= 0.0 or \
            stamp_ns - last >= NS / rate * (1.0 - 1e-6)
        if state is not None and state.success:
            slip = self._slip_record(state)
            heading = -state.drift_angle if valid else 0.0
            if visual:
                markers = self._markers(state, load)  # type: ignore[arg-type]
                self._last_visual_ns = stamp_ns
            if valid and visual:
                x, y, yaw = self._odom[:3]  # type: ignore[index]
                p = predict_path(state, Pose2D(x, y, yaw), self.settings.prediction_horizon,
                                 self.settings.prediction_spacing)
                path = PathRecord(p.s, p.x, p.y, p.theta)
        out = CycleOutput(
            stamp_ns=stamp_ns, valid=valid, fault=fault, speed=float(speed),
            yaw_rate_correction=float(yaw_rate), lateral_velocity_correction=float(lateral),
            curvature_correction=float(curvature), steering_angle_correction=float(steer),
            track_speed_ratio_correction=float(track), heading_offset=float(heading),
            feedforward=mode, clamped=clamped, rate_limited=rate_limited,
            solver_status=status, slip=slip, path=path, markers=markers,
            roll=float(self._model_params.field.roll), measured_steering_angle=steering,
            diagnostics=(), soil=soil)
        self._last_output = out
        if with_diagnostics:
            out = replace(out, diagnostics=self.diagnostics(now_ns))
            self._last_output = out
        return out

    def _soil_record(self, est: Estimate, updated: bool) -> SoilRecord:
        t = self.params.tractor
        f_std, m_std = est.std
        quarter = t.gauge / 2.0 * t.weight / 2.0
        return SoilRecord(est.force, est.moment, f_std, m_std, float(est.covariance[0, 1]),
                          -est.moment / quarter, 1.0 if updated else 0.0, float(est.updates),
                          est.reason)

    @staticmethod
    def _slip_record(state: SlipState) -> SlipRecord:
        delta, nu, k = state.longitudinal_slip, state.lateral_slip, state.yaw_rate_per_speed
        kappa = state.curvature
        return SlipRecord(delta=delta, nu=nu, k=k, kappa=kappa, rho=_ratio(1.0, kappa),
                          psi=state.drift_angle,
                          pole_x=0.0 if (k == 0.0 and nu == 0.0) else _ratio(-nu, k),
                          pole_y=_ratio(-delta, k), traction_margin=state.traction_margin)

    def _markers(self, state: SlipState, load: HitchLoad) -> MarkerData:
        delta, nu, k = state.longitudinal_slip, state.lateral_slip, state.yaw_rate_per_speed
        pole = state.pole
        if pole is not None and max(abs(pole[0]), abs(pole[1])) >= LARGE:
            pole = None
        centre = None
        radius = LARGE
        if k != 0.0 and abs(1.0 / state.curvature) < LARGE:
            centre = (-nu / k, (1.0 - delta) / k)
            radius = abs(1.0 / state.curvature)
        fr = self.model.friction({'delta': delta, 'nu': nu, 'k': k})
        p = self.model.patches
        sides = []
        for side, sign in (('left', 1.0), ('right', -1.0)):
            mask = p.side_sign == sign
            sides.append(SideForce(side, float(np.mean(p.center_x[mask])),
                                   float(np.mean(p.center_y[mask])),
                                   float(np.sum(fr.patch_fx[mask])),
                                   float(np.sum(fr.patch_fy[mask]))))
        return MarkerData(hitch_point=load.point, hitch_force=load.force, pole=pole,
                          turn_centre=centre, turn_radius=radius, side_forces=tuple(sides))

    # -- diagnostics --------------------------------------------------------------------
    def diagnostics(self, now_ns: int) -> tuple[DiagnosticRecord, ...]:
        """Diagnostic statuses at ``now_ns``: inputs, solver, traction, correction."""
        s = self.settings
        hw = s.diagnostics_hardware_id or 'plow_slip'
        timeouts = {'wrench': s.timeout_wrench, 'odom': s.timeout_odom, 'imu': s.timeout_imu,
                    'joint_states': s.timeout_joint_states}
        required = {'wrench': True, 'odom': True, 'imu': s.use_imu_roll, 'joint_states': False}
        level = Level.OK
        problems = []
        values: list[tuple[str, str]] = []
        for name, inp in self._inputs.items():
            state = inp.state(now_ns, timeouts[name])
            age = inp.age(now_ns)
            values += [(f'{name}.state', state),
                       (f'{name}.age', 'none' if age is None else f'{age:.3f}'),
                       (f'{name}.accepted', str(inp.accepted)),
                       (f'{name}.discarded', str(inp.discarded)),
                       (f'{name}.last_discard', inp.last_discard_reason or 'none')]
            recent = inp.last_discard_ns is not None and \
                now_ns - inp.last_discard_ns <= s.diagnostics_period * NS
            stale = age is None or age > timeouts[name]
            if stale and state.startswith('rejected'):
                state = 'missing' if age is None else f'stale ({age:.3f} s old)'
            if stale and required[name]:
                level = max(level, Level.STALE)
                problems.append(f'{name} {state}')
            elif stale and inp.stamp_ns is not None:
                level = max(level, Level.WARN)
                problems.append(f'{name} {state} (optional)')
            if state.startswith('rejected') or recent:
                level = max(level, Level.WARN)
                problems.append(f'{name} discarded ({inp.discarded} in all): '
                                f'{inp.last_discard_reason}')
        records = [DiagnosticRecord('plow_slip: inputs', level,
                                    '; '.join(problems) if problems else 'all inputs fresh',
                                    hw, tuple(values))]
        out = self._last_output
        if out is None or out.solver_status == 'not_run':
            why = out.fault if out is not None else 'no cycle yet'
            records.append(DiagnosticRecord('plow_slip: solver', Level.STALE,
                                            f'not run: {why}', hw))
            records.append(DiagnosticRecord('plow_slip: traction', Level.STALE,
                                            f'unknown: {why}', hw))
        else:
            st = out.solver_status
            lvl = {'ok': Level.OK, 'not_converged': Level.WARN,
                   'limit_exceeded': Level.ERROR}[st]
            msg = 'converged' if st == 'ok' else out.fault
            sv = [('status', st), ('feedforward', out.feedforward),
                  ('model_builds', str(self.model_builds)), ('roll', f'{out.roll:.4f}')]
            if self._state is not None and st == 'ok':
                sv += [('nfev', str(self._state.solver.nfev)),
                       ('residual_norm', f'{self._state.solver.residual_norm:.2e}')]
            records.append(DiagnosticRecord('plow_slip: solver', lvl, msg, hw, tuple(sv)))
            if st == 'limit_exceeded':
                records.append(DiagnosticRecord('plow_slip: traction', Level.ERROR,
                                                'hitch load beyond the traction limit', hw))
            elif st == 'ok' and out.slip is not None:
                margin = out.slip.traction_margin
                lvl = Level.WARN if margin < s.diagnostics_traction_margin_warn else Level.OK
                msg = f'traction margin {margin:.3f}' + (' (low)' if lvl else '')
                records.append(DiagnosticRecord('plow_slip: traction', lvl, msg, hw,
                                                (('traction_margin', f'{margin:.4f}'),)))
            else:
                records.append(DiagnosticRecord('plow_slip: traction', Level.STALE,
                                                'unknown: solver failed', hw))
        if out is None:
            records.append(DiagnosticRecord('plow_slip: correction', Level.STALE,
                                            'no cycle yet', hw))
        else:
            lvl = Level.OK if out.valid and not out.clamped else Level.WARN
            msg = ('zero: ' + out.fault) if not out.valid else (
                'clamped' if out.clamped else ('rate limited' if out.rate_limited else 'active'))
            records.append(DiagnosticRecord(
                'plow_slip: correction', lvl, msg, hw,
                (('curvature_correction', f'{out.curvature_correction:.6f}'),
                 ('steering_angle_correction', f'{out.steering_angle_correction:.6f}'),
                 ('measured_steering_angle', 'none' if out.measured_steering_angle is None
                  else f'{out.measured_steering_angle:.4f}'))))
        records.append(self._adaptation_record(hw))
        return tuple(records)

    def _adaptation_record(self, hw: str) -> DiagnosticRecord:
        """``plow_slip: adaptation``: OK while estimating (or off), WARN at the bound or gated."""
        name = 'plow_slip: adaptation'
        if not self.settings.adaptation_enabled:
            return DiagnosticRecord(name, Level.OK, 'disabled', hw)
        est = self.estimator.estimate
        t = self.params.tractor
        bound = self.settings.adaptation_max_bias
        at_bound = abs(est.force) >= bound * t.weight * (1 - 1e-9) or \
            abs(est.moment) >= bound * t.weight * t.gauge / 2 * (1 - 1e-9)
        f_std, m_std = est.std
        values = (('lateral_force_bias', f'{est.force:.1f}'),
                  ('yaw_moment_bias', f'{est.moment:.1f}'),
                  ('lateral_force_std', f'{f_std:.1f}'), ('yaw_moment_std', f'{m_std:.1f}'),
                  ('updates', str(est.updates)), ('last', est.reason))
        if at_bound:
            return DiagnosticRecord(name, Level.WARN, 'estimate at its bound '
                                    '(adaptation.max_bias)', hw, values)
        if est.reason.startswith('innovation gated'):
            return DiagnosticRecord(name, Level.WARN, est.reason, hw, values)
        msg = 'estimating' if est.updated else f'holding: {est.reason}'
        return DiagnosticRecord(name, Level.OK, msg, hw, values)
