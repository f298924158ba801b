"""The per-cycle processing of the slip node without ROS: it orchestrates one cycle.

:class:`SlipProcessor` is what ``slip_node`` runs between its subscriptions and publishers, what
a bag replay drives with the messages in log-time order and what the closed-loop evaluation
drives with simulated measurements. It never imports rclpy and never reads a clock: every time
is an integer number of nanoseconds passed in by the caller (``stamp_ns`` from a header,
``received_ns`` and ``now_ns`` from the node's clock or the bag's log time). Given the same calls
it returns bit-identical outputs. The steps live in their own modules:

- :mod:`~plow_slip_ros.pipeline.inputs`: the samples, their checks and their streams;
- :mod:`~plow_slip_ros.pipeline.filters`: the low-pass of the wrench, the roll and the steering;
- the equilibrium slip state (:mod:`plow_slip_ros.model`), warm started from the last cycle,
  with the online side-difference estimate (:mod:`plow_slip_ros.model.estimator`);
- :mod:`~plow_slip_ros.pipeline.correction`: feed-forward, clamp, rate limit;
- :mod:`~plow_slip_ros.pipeline.visualization`: slip record, markers, predicted path;
- :mod:`~plow_slip_ros.pipeline.diagnostics`: the statuses, from a snapshot;
- :mod:`~plow_slip_ros.pipeline.scheduler`: when a cycle runs.

One cycle (docs/model.md §5, §7, §8):

1. the latest accepted hitch wrench, low-pass filtered with ``filter.wrench_time_constant``
   and moved from the sensor frame to base_link (mounting ``wrench_sensor.x/.y/.yaw``);
2. the equilibrium slip state for it at the measured control (warm started);
3. the curvature correction -kappa_slip, the yaw-rate feed-forward -V kappa_slip, the lateral
   drift velocity -V sin(psi) and the control correction, clamped and rate limited;
4. the uncontrolled path over ``prediction.horizon`` from the current odometry pose.

Faults (a required input missing, older than its time-out or its latest message rejected, or a
solver failure) give a zero correction, ``valid = False`` and a :class:`FaultReason`; the rate
limiter restarts from zero, so the correction ramps up again once valid input returns.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Callable, Sequence

from plow_slip_ros.errors import ParameterError
from plow_slip_ros.model import HitchLoad, Params, SlipModel, SlipState
from plow_slip_ros.model.estimator import Estimate, EstimateStatus, SideDifferenceEstimator
from plow_slip_ros.model.trajectory import Pose2D
from plow_slip_ros.pipeline import diagnostics as diag
from plow_slip_ros.pipeline.command_filter import commanded_curvature
from plow_slip_ros.pipeline.correction import CorrectionLimiter, ExactFeedforward
from plow_slip_ros.pipeline.filters import lowpass, lowpass_scalar
from plow_slip_ros.pipeline.inputs import (
    ImuSample, InputStatus, InputStream, JointStateSample, OdomSample, Rejection, WrenchSample,
    normalised)
from plow_slip_ros.pipeline.records import (
    NS, CycleOutput, DiagnosticRecord, FaultReason, SoilRecord)
from plow_slip_ros.pipeline.scheduler import CycleScheduler
from plow_slip_ros.pipeline.settings import Settings
from plow_slip_ros.pipeline.visualization import marker_data, path_record, slip_record

INPUT_NAMES = ('wrench', 'odom', 'imu', 'joint_states')
_FAULT_OF_STATUS = {InputStatus.MISSING: FaultReason.INPUT_MISSING,
                    InputStatus.STALE: FaultReason.INPUT_STALE,
                    InputStatus.REJECTED: FaultReason.INPUT_REJECTED}


@dataclass(frozen=True)
class CycleResult:
    """What one cycle computed, before it becomes a :class:`CycleOutput`."""

    stamp_ns: int
    fault: str = ''
    fault_reason: FaultReason | None = None
    speed: float = 0.0
    yaw_rate: float = 0.0
    lateral_velocity: float = 0.0
    curvature: float = 0.0
    steering_angle: float = 0.0
    track_speed_ratio: float = 0.0
    feedforward: str = 'none'
    clamped: bool = False
    rate_limited: bool = False
    solver_status: str = 'not_run'
    state: SlipState | None = None
    load: HitchLoad | None = None
    steering: float | None = None
    soil: SoilRecord | None = None
    drift_residual: float = 0.0

    @property
    def valid(self) -> bool:
        """True when no fault."""
        return not self.fault


class SlipProcessor:
    """Per-cycle processing of the slip node (ROS-free, deterministic).

    Feed samples with the ``on_*`` methods (``received_ns``: the clock when it arrived, for
    the check against stamps from the future) and call :meth:`cycle` when
    :attr:`scheduler` says so (:meth:`CycleScheduler.after_wrench` after a wrench,
    :meth:`CycleScheduler.on_timer` on the cycle timer).
    """

    def __init__(self, params: Params, settings: Settings | None = None, *,
                 name: str = diag.DEFAULT_NAME) -> None:
        """Start with the model ``params`` (field.roll is the fallback roll) and ``settings``.

        ``name`` is the node's name: the diagnostic statuses are ``'<name>: <task>'`` and
        ``~/correction_status`` is ``'<name>'``.
        """
        self.name = name
        self.params = params
        self.settings = settings if settings is not None else Settings()
        self.scheduler = CycleScheduler(self.settings)
        self._model_params = params
        self.model = SlipModel(params)
        self.model_builds = 1
        self.inputs = {n: InputStream(n) for n in INPUT_NAMES}
        self._wrench_filtered: tuple[float, float, float] | None = None  # fx, fy, tz base_link
        self._odom: OdomSample | None = None
        self._roll_filtered: float | None = None
        self._steering: float | None = None
        self._command: tuple[int, float] | None = None   # received, commanded control
        self._state: SlipState | None = None
        self._feedforward = ExactFeedforward()
        self._limiter = CorrectionLimiter()
        #: the residual observer's (stamp, control residual, drift angle residual, lagged
        #: control beyond the feed-forward; None before a measured control)
        self._residual: tuple[int, float, float, float | None] | None = None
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
            self.scheduler.settings = settings
        if params is not None and params != self.params:
            self.params = params
            self._rebuild(self._roll_for_model(self._reference_ns), force=True)

    # -- inputs -------------------------------------------------------------------------
    def _admit(self, inp: InputStream, stamp_ns: int, received_ns: int | None,
               check: Callable[[], Rejection | None]) -> bool:
        """The stamp check, then the content's (``check``); a rejection is counted."""
        if received_ns is not None:
            self._reference_ns = received_ns
        reference = received_ns if received_ns is not None else self._reference_ns
        rejection = inp.check_stamp(stamp_ns, reference, self.settings.input_max_future)
        if rejection is None:
            rejection = check()
        if rejection is not None:
            return inp.discard(rejection, received_ns if received_ns is not None else stamp_ns)
        return True

    def on_wrench(self, stamp_ns: int, frame_id: str, fx: float, fy: float, fz: float,
                  tx: float, ty: float, tz: float, *, received_ns: int | None = None) -> bool:
        """A hitch wrench on the tractor in the sensor frame [N, N m]; True if accepted."""
        return self.accept_wrench(WrenchSample(int(stamp_ns), frame_id, (fx, fy, fz),
                                               (tx, ty, tz)), received_ns=received_ns)

    def accept_wrench(self, sample: WrenchSample, *, received_ns: int | None = None) -> bool:
        """:meth:`on_wrench` for a sample: check, filter and move it to base_link."""
        s = self.settings
        inp = self.inputs['wrench']
        factor = s.input_max_force_factor
        if not self._admit(inp, sample.stamp_ns, received_ns, lambda: sample.check(
                s.frames_hitch, factor * self.params.tractor.weight, factor)):
            return False
        fx, fy, _ = sample.force
        c, sn = math.cos(s.wrench_sensor_yaw), math.sin(s.wrench_sensor_yaw)
        base = (c * fx - sn * fy, sn * fx + c * fy, float(sample.torque[2]))
        self._wrench_filtered = lowpass(  # type: ignore[assignment]
            self._wrench_filtered, base, inp.stamp_ns, sample.stamp_ns,
            s.filter_wrench_time_constant, s.timeout_wrench)
        return inp.accept(sample.stamp_ns)

    def on_odom(self, stamp_ns: int, frame_id: str, child_frame_id: str, x: float, y: float,
                qx: float, qy: float, qz: float, qw: float, vx: float, vy: float, wz: float, *,
                received_ns: int | None = None) -> bool:
        """Odometry: pose of base_link in odom [m, quaternion], its twist; True if accepted.

        The orientation must be finite and of unit norm within
        :data:`~plow_slip_ros.pipeline.inputs.QUATERNION_NORM_TOLERANCE` (then normalised);
        the yaw is that of the normalised quaternion.
        """
        return self.accept_odom(OdomSample(int(stamp_ns), frame_id, child_frame_id, x, y,
                                           (qx, qy, qz, qw), vx, vy, wz),
                                received_ns=received_ns)

    def accept_odom(self, sample: OdomSample, *, received_ns: int | None = None) -> bool:
        """:meth:`on_odom` for a sample."""
        s = self.settings
        inp = self.inputs['odom']
        if not self._admit(inp, sample.stamp_ns, received_ns, lambda: sample.check(
                s.frames_odom, s.frames_base_link, s.input_max_speed, s.input_max_yaw_rate)):
            return False
        q = normalised(tuple(float(v) for v in sample.orientation))  # type: ignore[arg-type]
        self._odom = OdomSample(sample.stamp_ns, sample.frame_id, sample.child_frame_id,
                                float(sample.x), float(sample.y), q,
                                *(float(v) for v in (sample.vx, sample.vy, sample.wz)))
        return inp.accept(sample.stamp_ns)

    def on_imu(self, stamp_ns: int, frame_id: str, qx: float, qy: float, qz: float, qw: float,
               wz: float, *, received_ns: int | None = None) -> bool:
        """IMU orientation (quaternion) and yaw rate; the roll is low-pass filtered."""
        return self.accept_imu(ImuSample(int(stamp_ns), frame_id, (qx, qy, qz, qw), wz),
                               received_ns=received_ns)

    def accept_imu(self, sample: ImuSample, *, received_ns: int | None = None) -> bool:
        """:meth:`on_imu` for a sample."""
        s = self.settings
        inp = self.inputs['imu']
        if not self._admit(inp, sample.stamp_ns, received_ns,
                           lambda: sample.check(s.frames_imu)):
            return False
        self._roll_filtered = lowpass_scalar(
            self._roll_filtered, sample.roll, inp.stamp_ns, sample.stamp_ns,
            s.filter_roll_time_constant, s.timeout_imu)
        return inp.accept(sample.stamp_ns)

    def on_joint_state(self, stamp_ns: int, names: Sequence[str],
                       positions: Sequence[float], *, received_ns: int | None = None) -> bool:
        """Joint states; only the steering joint is used. False if rejected or absent."""
        return self.accept_joint_state(JointStateSample(int(stamp_ns), tuple(names),
                                                        tuple(positions)),
                                       received_ns=received_ns)

    def accept_joint_state(self, sample: JointStateSample, *,
                           received_ns: int | None = None) -> bool:
        """:meth:`on_joint_state` for a sample."""
        s = self.settings
        if s.steering_joint not in sample.names:
            return False
        inp = self.inputs['joint_states']
        if not self._admit(inp, sample.stamp_ns, received_ns,
                           lambda: sample.check_steering(s.steering_joint)):
            return False
        self._steering = lowpass_scalar(
            self._steering, float(sample.position(s.steering_joint)),  # type: ignore[arg-type]
            inp.stamp_ns, sample.stamp_ns, s.filter_steering_time_constant,
            s.timeout_joint_states)
        return inp.accept(sample.stamp_ns)

    def wrench_cycle_due(self, accepted: bool, stamp_ns: int, received_ns: int) -> bool:
        """Run a cycle now, after ``on_wrench`` returned ``accepted`` (``cycle.source: wrench``)?

        ``stamp_ns``: the wrench's stamp, ``received_ns``: when it arrived.

        Accepted: :meth:`CycleScheduler.after_wrench` (its stamp and the received clock).
        Rejected for its content or a stamp from the future (the stream is REJECTED): a zero
        cycle when :meth:`CycleScheduler.after_rejected_wrench` says so. A stale copy
        (duplicated or older stamp) never runs a cycle.
        """
        if accepted:
            return self.scheduler.after_wrench(stamp_ns, received_ns)
        if self.inputs['wrench'].rejection is None:
            return False
        return self.scheduler.after_rejected_wrench(received_ns)

    def on_command(self, received_ns: int, vx: float, wz: float) -> bool:
        """The applied velocity command (``cmd_vel_out``): a control input without joint_states.

        The commanded curvature omega / V becomes the running gear's control
        (``gear.first_order(-omega / V)``: atan(l omega / V) or the belt speed ratio
        omega B / (2 V)); it is used for ``command_filter.timeout`` after ``received_ns``
        while the measured steering is stale, so the adaptation keeps running on a tractor
        without a steering sensor. False (and nothing kept) below 0.1 m/s or if not finite.
        """
        curvature = commanded_curvature(vx, wz)
        if curvature is None:
            return False
        self._command = (int(received_ns), float(self.model.gear.first_order(-curvature)))
        return True

    def _commanded_control(self, now_ns: int) -> float | None:
        c = self._command
        if c is None or (now_ns - c[0]) / NS > self.settings.command_filter_timeout:
            return None
        return c[1]

    def discarded_counts(self) -> dict[str, int]:
        """Messages discarded so far, per input (wrench, odom, imu, joint_states)."""
        return {name: inp.discarded for name, inp in self.inputs.items()}

    # -- the model ----------------------------------------------------------------------
    def _roll_for_model(self, now_ns: int | None) -> float:
        s = self.settings
        imu = self.inputs['imu']
        if s.use_imu_roll and self._roll_filtered is not None and now_ns is not None and \
                imu.status(now_ns, s.timeout_imu) is InputStatus.OK:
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

    # -- the cycle ----------------------------------------------------------------------
    def _input_fault(self, now_ns: int) -> tuple[str, FaultReason | None]:
        s = self.settings
        for inp, timeout in ((self.inputs['wrench'], s.timeout_wrench),
                             (self.inputs['odom'], s.timeout_odom)):
            status = inp.status(now_ns, timeout)
            if status is not InputStatus.OK:
                return f'{inp.name} {inp.describe(now_ns, timeout)}', _FAULT_OF_STATUS[status]
        return '', None

    def cycle(self, now_ns: int, *, with_diagnostics: bool = False) -> CycleOutput:
        """Run one cycle at ``now_ns`` and return what to publish.

        ``with_diagnostics`` also fills :attr:`CycleOutput.diagnostics` (the statuses right
        after this cycle); the node and the replay publish :meth:`diagnostics` on their own
        timer instead, so the hot path leaves it empty.
        """
        now_ns = int(now_ns)
        s = self.settings
        wrench = self.inputs['wrench']
        self.scheduler.record_cycle(now_ns, wrench.stamp_ns)
        self._reference_ns = now_ns if self._reference_ns is None else max(
            self._reference_ns, now_ns)
        self._rebuild(self._roll_for_model(now_ns))
        fault, reason = self._input_fault(now_ns)
        odom_ok = self.inputs['odom'].status(now_ns, s.timeout_odom) is InputStatus.OK
        odom_c = self.odom_at_cog()
        speed = odom_c.vx if odom_c is not None and odom_ok else 0.0
        joints_ok = self.inputs['joint_states'].status(
            now_ns, s.timeout_joint_states) is InputStatus.OK
        steering = self._steering if joints_ok else None
        applied = steering if steering is not None else self._commanded_control(now_ns)
        gear = self.model.gear
        control_param = gear.control_of(self.params)
        control = control_param if applied is None else applied
        control_kw = gear.solve_kwargs(control)
        bias = self.estimator.estimate.bias if s.adaptation_enabled else (0.0, 0.0, 0.0)
        soil = None
        if fault:
            return self._fault(now_ns, fault, reason, speed, steering, with_diagnostics)
        load = self._load()
        state = self.model.solve(load, guess=self._state, bias=bias, **control_kw)
        if not state.success and self._state is not None:
            # cold start: the warm one may mislead
            state = self.model.solve(load, bias=bias, **control_kw)
        if not state.success:
            return self._fault(now_ns, f'solver {state.status}: {state.message}',
                               FaultReason.SOLVER_FAILED, speed, steering, with_diagnostics,
                               state=state, load=load)
        self._state = state
        stamp = wrench.stamp_ns
        assert stamp is not None and odom_c is not None
        o = odom_c   # the model's motion is C's
        if s.adaptation_enabled:
            # the adaptation explains the motion at the APPLIED control: without a measured
            # control it would take an autopilot's straight line for "no slip" (suspended)
            est = self.estimator.update(stamp, state, o.vx, o.wz, o.vy, control) \
                if applied is not None else self.estimator.hold(
                    stamp, EstimateStatus.NO_CONTROL,
                    f'no control input ({s.steering_joint!r} on joint_states)')
            soil = self._soil_record(est, est.updated)
            bias = est.bias
        psi = state.drift_angle
        # the slip's own curvature: the model's minus the no-slip (kinematic) one of the control
        slip_curvature = state.curvature - gear.kinematic_curvature(control)
        mode = 'first_order'
        value = gear.first_order(slip_curvature)   # docs/model.md §8, first order
        if s.feedforward == 'exact':
            exact = self._feedforward.solve(self.model, load, bias)
            if exact.success:
                mode = 'exact'
                value = exact.value - control_param
        # the observed model error, in the control: what the tractor needs beyond the model
        residual, drift_residual = self._observe(stamp, value, state.drift_angle, o, applied)
        value += residual
        psi += drift_residual
        steer, track = (value, 0.0) if gear.control_name == 'steering_angle' else (0.0, value)
        limited = self._limiter.apply(
            stamp, gear.kinematic_curvature(residual) - slip_curvature, steer, s)
        return self._output(now_ns, CycleResult(
            stamp_ns=stamp, speed=speed, yaw_rate=speed * limited.curvature,
            lateral_velocity=-speed * math.sin(psi), curvature=limited.curvature,
            steering_angle=limited.steering_angle, track_speed_ratio=track, feedforward=mode,
            clamped=limited.clamped, rate_limited=limited.rate_limited,
            solver_status=state.status, state=state, load=load, steering=steering, soil=soil,
            drift_residual=drift_residual), with_diagnostics)

    @property
    def observer_residual(self) -> tuple[float, float]:
        """The residual observer's (r, r_psi) after the last cycle (docs/model.md §8).

        r [rad or 1] is the part of the control correction the observer adds to the model's
        feed-forward c_ff (so c_ff = correction - r on a valid, unlimited cycle), r_psi [rad]
        its part of the heading offset; (0, 0) with the observer off or not yet started.
        """
        return (0.0, 0.0) if self._residual is None else self._residual[1:3]

    def odom_at_cog(self) -> OdomSample | None:
        """The latest accepted odometry moved from base_link B to C (``tractor.cog``).

        Pose: p_C = p_B + R(yaw) r_BC; twist (rigid body): v_C = v_B + omega x r_BC, i.e.
        vx_C = vx - wz cog_y, vy_C = vy + wz cog_x (in the body axes, which B and C share).
        None before the first odometry.
        """
        o = self._odom
        cx, cy = self.settings.cog
        if o is None or (cx == 0.0 and cy == 0.0):
            return o
        c, sn = math.cos(o.yaw), math.sin(o.yaw)
        return OdomSample(o.stamp_ns, o.frame_id, o.child_frame_id, o.x + c * cx - sn * cy,
                          o.y + sn * cx + c * cy, o.orientation, o.vx - o.wz * cy,
                          o.vy + o.wz * cx, o.wz)

    def _load(self) -> HitchLoad:
        """The hitch load of the filtered wrench, C-relative (the model's frame).

        The wrench was moved to the base_link axes; its point, the sensor mounting
        ``wrench_sensor.x/.y`` in base_link, is moved to C: K_C = K_B - cog (the torque about
        K does not change).

        ``wrench_sensor.kind: draft_only`` (lower-link draft pins) measures F_x only: the
        plow's resultant is P = -F_x / cos(beta) and the load is the paper's plow force at
        the plow's centre of resistance (:meth:`HitchLoad.plow`: F_y = s (P sin(beta) - R_o)).
        """
        s = self.settings
        fx, fy, tz = self._wrench_filtered  # type: ignore[misc]
        if s.wrench_sensor_kind == 'draft_only':
            return HitchLoad.plow(self.params, max(-fx, 0.0) / math.cos(self.params.plow.beta))
        cx, cy = s.cog
        return HitchLoad((fx, fy), (s.wrench_sensor_x - cx, s.wrench_sensor_y - cy), tz)

    def _observe(self, stamp_ns: int, feedforward: float, drift_angle: float,
                 odom: OdomSample, control: float | None) -> tuple[float, float]:
        """The residual observer: (r, r_psi), what the model does not explain; (0, 0) if off.

        A disturbance observer of the model's error, low-passed with
        ``observer.time_constant`` tau and ``observer.drift_time_constant`` tau_psi::

            r     = LP_tau(LP_T(c_meas - c_ff) - c_k(omega/V))  [rad or 1]
            r_psi = LP_tau_psi(psi_meas - psi)                  [rad]

        with c_meas the measured control (steering angle or belt speed ratio), c_k =
        -first_order(omega/V) the control a no-slip vehicle needs for the measured curvature
        omega/V, c_ff the model's feed-forward, psi the model's drift angle and psi_meas =
        -atan2(v_y, v_x) the measured one at C. What the tractor needs beyond c_k is the
        slip's control; the model's part c_ff comes from the force before the yaw shows it,
        and the observer integrates only the remainder (soil the model does not know,
        cross-slope, tyre dynamics). LP_T, T = sigma/V with sigma the tyres' relaxation
        length ``observer.relaxation_length``, lags the control as the tyres' lateral forces
        lag it, so the yaw rate is compared with the control that caused it: without it a
        steering transient (the yaw rate not yet following the wheels) reads as slip, r feeds
        it back, and on a deeper, slipping plow the loop rings. Added to the correction, r
        integrates the autopilot's
        own command: r <- r + alpha (c_meas - c_ff - r - c_k), and c_meas - c_ff - r is the
        autopilot's part, so r settles where the autopilot needs no steady command. r_psi
        corrects the heading offset -psi the same way (an autopilot steering a biased course
        would hold the line at a steady offset of look-ahead x bias); psi + r_psi is a
        complementary filter: the measured drift below 1/tau_psi, the model's (the force's)
        above it; tau_psi = 0 turns it off, and an odometry whose v_y is exactly 0 (wheel
        odometry, blind to a drift) leaves it where it is. r needs the measured control
        (without it r holds, r_psi goes on); both
        hold below ``adaptation.min_speed``, start at 0 (the model alone), and again after a
        gap of 10 tau.
        """
        s = self.settings
        tau = s.observer_time_constant
        velocity = math.hypot(odom.vx, odom.vy)
        old = self._residual
        if tau <= 0.0:
            return 0.0, 0.0
        if velocity < s.adaptation_min_speed:
            return (0.0, 0.0) if old is None else (old[1], old[2])
        tau_psi = s.observer_drift_time_constant
        if old is None or not 0 <= stamp_ns - old[0] <= 10.0 * max(tau, tau_psi) * NS:
            # no knowledge yet, or after a gap: start from the model alone and integrate
            self._residual = (stamp_ns, 0.0, 0.0,
                              None if control is None else control - feedforward)
            return 0.0, 0.0
        r, lagged = old[1], old[3]  # without the measured control they hold (r_psi goes on)
        if control is not None:
            lag = s.observer_relaxation_length / velocity
            lagged = lowpass_scalar(lagged, control - feedforward, old[0], stamp_ns, lag,
                                    math.inf)
            r = lowpass_scalar(r, lagged + self.model.gear.first_order(odom.wz / velocity),
                               old[0], stamp_ns, tau, math.inf)
        r_psi = old[2]
        # v_y exactly 0 is wheel odometry (it cannot see a drift), not a measurement
        if tau_psi > 0.0 and odom.vy != 0.0:
            r_psi = lowpass_scalar(r_psi, math.atan2(odom.vy, odom.vx) - drift_angle,
                                   old[0], stamp_ns, tau_psi, math.inf)
        self._residual = (stamp_ns, r, r_psi, lagged)
        return r, r_psi

    def _fault(self, now_ns: int, fault: str, reason: FaultReason | None, speed: float,
               steering: float | None, with_diagnostics: bool, *,
               state: SlipState | None = None, load: HitchLoad | None = None) -> CycleOutput:
        """A zero correction at ``now_ns``; the rate limiter restarts from zero."""
        self._limiter.restart(now_ns)
        soil = self._soil_record(self.estimator.estimate, False) \
            if self.settings.adaptation_enabled else None
        return self._output(now_ns, CycleResult(
            stamp_ns=now_ns, fault=fault, fault_reason=reason, speed=speed,
            solver_status=state.status if state is not None else 'not_run', state=state,
            load=load, steering=steering, soil=soil), with_diagnostics)

    def _output(self, now_ns: int, r: CycleResult, with_diagnostics: bool) -> CycleOutput:
        slip = markers = path = None
        heading = 0.0
        rate = self.settings.visualization_rate
        last = self._last_visual_ns
        stamp_ns = r.stamp_ns
        visual = last is None or stamp_ns < last or rate <= 0.0 or \
            stamp_ns - last >= NS / rate * (1.0 - 1e-6)
        state = r.state
        if state is not None and state.success:
            slip = slip_record(state)
            heading = -(state.drift_angle + r.drift_residual) if r.valid else 0.0
            if visual:
                markers = marker_data(self.model, state, r.load,  # type: ignore[arg-type]
                                      offset=self.settings.cog)
                self._last_visual_ns = stamp_ns
            if r.valid and visual:   # C's path, from C's pose, in odom
                o = self.odom_at_cog()
                assert o is not None
                path = path_record(state, Pose2D(o.x, o.y, o.yaw),
                                   self.settings.prediction_horizon,
                                   self.settings.prediction_spacing)
        out = CycleOutput(
            stamp_ns=stamp_ns, valid=r.valid, fault=r.fault, speed=float(r.speed),
            yaw_rate_correction=float(r.yaw_rate),
            lateral_velocity_correction=float(r.lateral_velocity),
            curvature_correction=float(r.curvature),
            steering_angle_correction=float(r.steering_angle),
            track_speed_ratio_correction=float(r.track_speed_ratio), heading_offset=float(heading),
            feedforward=r.feedforward, clamped=r.clamped, rate_limited=r.rate_limited,
            solver_status=r.solver_status, slip=slip, path=path, markers=markers,
            roll=float(self._model_params.field.roll), measured_steering_angle=r.steering,
            diagnostics=(), soil=r.soil, fault_reason=r.fault_reason, node_name=self.name)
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
                          est.reason, est.status)

    # -- diagnostics --------------------------------------------------------------------
    def snapshot(self, now_ns: int) -> diag.DiagnosticsSnapshot:
        """What the diagnostics look at, at ``now_ns``."""
        s = self.settings
        timeouts = {'wrench': s.timeout_wrench, 'odom': s.timeout_odom, 'imu': s.timeout_imu,
                    'joint_states': s.timeout_joint_states}
        required = {'wrench': True, 'odom': True, 'imu': s.use_imu_roll, 'joint_states': False}
        inputs = tuple(diag.InputSnapshot(
            name=name, status=inp.status(now_ns, timeouts[name]),
            description=inp.describe(now_ns, timeouts[name]), age=inp.age(now_ns),
            timeout=timeouts[name], required=required[name],
            has_sample=inp.stamp_ns is not None, accepted=inp.accepted,
            discarded=inp.discarded,
            last_discard=str(inp.last_discard) if inp.last_discard is not None else '',
            last_discard_ns=inp.last_discard_ns, expected_rate=s.expected_rate(name),
            rate=inp.measure_rate(now_ns, s.diagnostics_period))
            for name, inp in self.inputs.items())
        solver = None if self._state is None else diag.SolverSnapshot(
            self._state.solver.nfev, self._state.solver.residual_norm)
        t = self.params.tractor
        return diag.DiagnosticsSnapshot(
            now_ns=now_ns, inputs=inputs, last_output=self._last_output,
            model_builds=self.model_builds, solver=solver,
            estimate=self.estimator.estimate if s.adaptation_enabled else None,
            weight=t.weight, gauge=t.gauge, name=self.name)

    def diagnostics(self, now_ns: int) -> tuple[DiagnosticRecord, ...]:
        """Diagnostic statuses at ``now_ns``: inputs, solver, traction, correction, adaptation."""
        return diag.diagnostics(self.snapshot(now_ns), self.settings)
