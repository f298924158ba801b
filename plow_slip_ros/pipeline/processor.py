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
"""The per-cycle processing of the slip node without ROS: it orchestrates one cycle.

:class:`SlipProcessor` is what ``slip_node`` runs between its subscriptions and publishers, what
a bag replay drives with the messages in log-time order and what the closed-loop evaluation
drives with simulated measurements. It never imports rclpy and never reads a clock: every time
is an integer number of nanoseconds passed in by the caller (``stamp_ns`` from a header,
``received_ns`` and ``now_ns`` from the node's clock or the bag's log time). Given the same calls
it returns bit-identical outputs. The steps live in their own modules:

- :mod:`~plow_slip_ros.pipeline.ports`: the input table (one stream per row);
- :mod:`~plow_slip_ros.pipeline.inputs`: the samples, their checks and their streams;
- :mod:`~plow_slip_ros.pipeline.filters`: the low-pass of the wrench, the roll and the steering;
- the equilibrium slip state (:mod:`plow_slip_ros.model`), warm started from the last cycle,
  with the online side-difference estimate (:mod:`plow_slip_ros.model.estimator`);
- :mod:`~plow_slip_ros.pipeline.correction`: feed-forward, clamp, rate limit;
- :mod:`~plow_slip_ros.pipeline.observer`: the residual observer (actuator-aware);
- :mod:`~plow_slip_ros.pipeline.identification`: the online draft sensitivity;
- :mod:`~plow_slip_ros.pipeline.visualization`: slip record, markers, predicted path;
- :mod:`~plow_slip_ros.pipeline.diagnostics`: the statuses, from a snapshot;
- :mod:`~plow_slip_ros.pipeline.scheduler`: when a cycle runs (the processor's own business:
  :meth:`SlipProcessor.feed` and :meth:`SlipProcessor.tick` return a cycle's output when one
  ran, else None).

One cycle (docs/model.md §5, §7, §8):

1. the latest accepted hitch wrench, low-pass filtered with ``filter.wrench_time_constant``
   and moved from the sensor frame to base_link (mounting ``wrench_sensor.x/.y/.yaw``);
2. the equilibrium slip state for it at the measured control (warm started);
3. the curvature correction -kappa_slip, the yaw-rate feed-forward -V kappa_slip, the lateral
   drift velocity -V sin(psi) and the control correction, clamped and rate limited;
4. the uncontrolled path over ``prediction.horizon`` from the current odometry pose.

Faults (a required input missing, older than its time-out or its latest message rejected, or a
solver failure) give ``valid = False`` and a :class:`FaultReason`; the correction holds its last
valid value, then fades to zero (:mod:`~plow_slip_ros.pipeline.failsoft`); the rate limiter
restarts from the faded value, so the correction ramps again once valid input returns.
"""
from __future__ import annotations

import math
from dataclasses import replace
from typing import Callable, Sequence

from plow_slip_ros.errors import ParameterError
from plow_slip_ros.model import HitchLoad, Params, SlipModel, SlipState
from plow_slip_ros.model.estimator import Estimate, EstimateStatus, SideDifferenceEstimator
from plow_slip_ros.model.trajectory import Pose2D
from plow_slip_ros.pipeline import diagnostics as diag
from plow_slip_ros.pipeline.command_filter import commanded_curvature
from plow_slip_ros.pipeline.correction import CorrectionLimiter, ExactFeedforward
from plow_slip_ros.pipeline.failsoft import FAILING_SOFT, FailSoft
from plow_slip_ros.pipeline.filters import lowpass, lowpass_scalar
from plow_slip_ros.pipeline.identification import (
    DraftIdentifier, IdentificationSettings, IdentificationStatus, load_estimate)
from plow_slip_ros.pipeline.inputs import (
    ImuSample, InputStatus, InputStream, JointControl, JointStateSample, OdomSample, Rejection,
    RejectReason, WrenchSample, joint_control, normalised)
from plow_slip_ros.pipeline.observer import ResidualObserver
from plow_slip_ros.pipeline.ports import IMU, JOINT_STATES, ODOM, PORTS, WRENCH, Sample
from plow_slip_ros.pipeline.records import (
    NS, CycleOutput, DiagnosticRecord, FaultReason, FeedforwardMode, SolverStatus, SoilRecord)
from plow_slip_ros.pipeline.scheduler import CycleScheduler
from plow_slip_ros.pipeline.settings import Settings
from plow_slip_ros.pipeline.timebase import JUMP_CONFIRM, JUMP_WARN_TIME, ClockWatch, TimeJump
from plow_slip_ros.pipeline.visualization import marker_data, path_record, slip_record

_FAULT_OF_STATUS = {InputStatus.MISSING: FaultReason.INPUT_MISSING,
                    InputStatus.STALE: FaultReason.INPUT_STALE,
                    InputStatus.REJECTED: FaultReason.INPUT_REJECTED}
#: [m/s] C's forward speed below minus this is reversing: no correction (the model and its
#: feed-forward are of forward motion; the dead band keeps odometry noise at standstill out).
REVERSE_DEADBAND = 0.01


class SlipProcessor:
    """Per-cycle processing of the slip node (ROS-free, deterministic).

    Drive it with :meth:`feed` (a sample and the clock when it arrived, for the check against
    stamps from the future) and :meth:`tick` (a tick of the cycle timer); each returns the
    output of the cycle it ran, or None. When a cycle runs is the processor's business
    (:class:`~plow_slip_ros.pipeline.scheduler.CycleScheduler`). :meth:`cycle` runs one at
    once (tests, tools).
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
        self._scheduler = CycleScheduler(self.settings)
        self._model_params = params
        self.model = SlipModel(params)
        self.model_builds = 1
        self.inputs = {port.name: InputStream(port.name) for port in PORTS}
        self._wrench_filtered: tuple[float, float, float] | None = None  # fx, fy, tz base_link
        self._odom: OdomSample | None = None
        self._roll_filtered: float | None = None
        self._steering: float | None = None
        self._command: tuple[int, float] | None = None   # received, commanded control
        self.joint_control = self._joint_control()
        self._state: SlipState | None = None
        self._feedforward = ExactFeedforward()
        self._limiter = CorrectionLimiter()
        self._failsoft = FailSoft()
        self.observer = ResidualObserver()
        self.identifier = DraftIdentifier(self._saved_estimate(self.settings))
        self._zero_load: tuple[object, float] | None = None   # (model, c_ff(0))
        #: Fault injection (tests, the closed-loop evaluation's fault scenario): when set and
        #: ``solver_starved(now_ns)`` is True, that cycle's solves get no Newton iteration
        #: (``max_iter = 0``), so they fail as an unconverged solve does and the cycle takes
        #: the real fault path (``SOLVER_FAILED``, fail soft). None: never.
        self.solver_starved: Callable[[int], bool] | None = None
        self._last_output: CycleOutput | None = None
        self._reference_ns: int | None = None
        self._last_visual_ns: int | None = None
        self.clock = ClockWatch()      # jumps back, a stopped clock, the steady clock
        self.time_jumps = 0            # restarts on a new time base
        self._restarted: TimeJump | None = None   # a restart the next cycle reports
        self._jump_fault: TimeJump | None = None  # named in faults until a valid cycle
        self.estimator = SideDifferenceEstimator(self.model,
                                                 self.settings.estimator_settings())
        self._accept: dict[type, Callable[..., bool]] = {
            WRENCH.sample: self.accept_wrench, ODOM.sample: self.accept_odom,
            IMU.sample: self.accept_imu, JOINT_STATES.sample: self.accept_joint_state}
        assert set(self._accept) == {port.sample for port in PORTS}

    # -- configuration ------------------------------------------------------------------
    def set_params(self, params: Params | None = None, settings: Settings | None = None) -> None:
        """Apply new model parameters and/or settings (already validated).

        A change of the model parameters rebuilds the :class:`SlipModel`; the warm start is
        kept (it is only used when its unknowns match).
        """
        if settings is not None:
            if settings.identification_estimate_file != \
                    self.settings.identification_estimate_file:
                self.identifier = DraftIdentifier(self._saved_estimate(settings))
            if settings.estimator_settings() != self.settings.estimator_settings():
                self.estimator.settings = settings.estimator_settings()
            self.settings = settings
            self._scheduler.settings = settings
        if params is not None and params != self.params:
            self.params = params
            self._rebuild(self._roll_for_model(self._reference_ns), force=True)
        self.joint_control = self._joint_control()

    def _joint_control(self) -> JointControl:
        """How joint_states give the applied control (``steering_joint``, ``control_joints.*``)."""
        s, p = self.settings, self.params
        return joint_control(p.tractor.kind, s.steering_joint, s.control_joints_right,
                             s.control_joints_left, p.wheels.wheelbase, p.tractor.gauge)

    # -- driving: samples in, cycle outputs out -------------------------------------------
    def feed(self, sample: Sample, received_ns: int) -> CycleOutput | None:
        """Take one input sample received at ``received_ns``; the output of a cycle if one ran.

        Every sample is checked and, if accepted, filtered into the processor's state. After
        a wrench a cycle runs when one is due (``cycle.source: wrench``, at most
        ``cycle.rate``; a rejected wrench runs a zero cycle when no cycle ran for two
        periods, a stale copy never does).
        """
        accepted = self._accept[type(sample)](sample, received_ns=received_ns)
        if self._restarted is not None:    # the time base changed: a zero cycle at once
            return self.cycle(received_ns)
        if isinstance(sample, WrenchSample) and \
                self._wrench_cycle_due(accepted, sample.stamp_ns, received_ns):
            return self.cycle(received_ns)
        return None

    def tick(self, now_ns: int) -> CycleOutput | None:
        """A tick of the cycle timer at ``now_ns``; the output of a cycle if one ran.

        With ``cycle.source: timer`` every tick runs a cycle; with ``wrench`` only the
        watchdog's (no cycle for longer than ``timeout.wrench``), which faults the outputs
        on a silent sensor, and every tick while a fault's correction holds or fades (so the
        fade runs at the timer's rate).
        """
        if self._watch_clock(now_ns):
            return self.cycle(now_ns)
        last = self._last_output
        soft = last is not None and last.failsoft in FAILING_SOFT
        expired = last is not None and last.valid and not self.correction_fresh(now_ns)
        if self._scheduler.on_timer(now_ns) or soft or expired:
            return self.cycle(now_ns)
        return None

    # -- time (pipeline/timebase.py) --------------------------------------------------------
    def set_steady_clock(self, steady_ns: int) -> None:
        """The steady clock reads ``steady_ns`` now (the live node, before each call).

        Without it (a replay, the closed loop) only ROS time counts; with it every input's
        age and the fail-soft hold and fade are also measured on the steady clock, and a ROS
        clock that stands still for ``time.clock_stop_timeout`` is a fault.
        """
        self.clock.set_steady(steady_ns)

    def guard(self, now_ns: int) -> CycleOutput | None:
        """A tick of the node's steady-clock timer at ROS time ``now_ns``; a cycle if one ran.

        It runs the cycles the ROS-time timer cannot while ROS time stands still: when the
        clock stopped (every tick while the correction holds or fades: the fade runs on the
        steady clock) and when the correction's inputs expired on the steady clock. At ROS
        time 0 (``use_sim_time`` before the first ``/clock``) no cycle runs: there is no
        correction yet and nothing to stamp an output with (the diagnostics, on the steady
        clock, say the clock stands still).
        """
        if now_ns <= 0:
            return None
        if self._watch_clock(now_ns):
            return self.cycle(now_ns)
        last = self._last_output
        if self.clock.stopped(self.settings.time_clock_stop_timeout):
            if last is None or last.valid or last.failsoft in FAILING_SOFT or \
                    last.fault_reason is not FaultReason.CLOCK:
                return self.cycle(now_ns)
            return None
        if last is not None and last.valid and not self.correction_fresh(now_ns):
            return self.cycle(now_ns)
        return None

    def correction_fresh(self, now_ns: int) -> bool:
        """Is the last correction valid and within its time-out at ``now_ns``, on both clocks?

        True while the last cycle was valid and every required input is still within its
        time-out at ROS time ``now_ns`` and, when the steady clock is known
        (:meth:`set_steady_clock`), on the steady clock, and the ROS clock has not stopped.
        The command filter may add the valid correction only while this holds.
        """
        last = self._last_output
        return last is not None and last.valid and not self._timed_out(now_ns)

    def _timed_out(self, now_ns: int) -> str:
        """'' or the required input past its time-out at ``now_ns`` (ROS or steady clock).

        Only time counts here (a stopped clock, a missing or stale input); a rejected sample
        faults the next cycle that runs (the scheduler's rules say when).
        """
        s = self.settings
        if self.clock.stopped(s.time_clock_stop_timeout):
            return 'clock stopped'
        steady = self.clock.steady_ns
        for port in PORTS:
            if port.required:
                inp, timeout = self.inputs[port.name], s.input(port.name).timeout
                age, steady_age = inp.age(now_ns), inp.steady_age(steady)
                if age is None or age > timeout or \
                        (steady_age is not None and steady_age > timeout):
                    return port.name
        return ''

    def _watch_clock(self, now_ns: int) -> bool:
        """Check the clock at ``now_ns`` for a jump back; True when the processor restarted."""
        back = self.clock.observe(now_ns, self.settings.time_jump_back_tolerance)
        if back is not None:
            self._restart(now_ns, back, 'clock')
        return self._restarted is not None

    def _restart(self, now_ns: int, back: float, cause: str) -> None:
        """The time base changed at ``now_ns``: start over on it (the estimate is kept).

        The input streams (their stamps and times; the counts are kept), the filters, the
        odometry, the commanded control, the rate limiter, the fail-soft, the observer and
        the scheduler restart; the next cycle (run at once) is a zero one that says why.
        """
        jump = self.clock.jumped(now_ns, back, cause)
        for inp in self.inputs.values():
            inp.restart()
        self._wrench_filtered = self._odom = None
        self._roll_filtered = self._steering = None
        self._command = None
        self._limiter = CorrectionLimiter()
        self._failsoft = FailSoft()
        self.observer = ResidualObserver()
        capped = self._scheduler.capped
        self._scheduler = CycleScheduler(self.settings)
        self._scheduler.capped = capped
        self.estimator.restart_time()
        self._last_visual_ns = None
        self._reference_ns = now_ns
        self.time_jumps += 1
        self._restarted = self._jump_fault = jump

    @property
    def capped(self) -> int:
        """Wrench cycles due by their stamps that the received-clock rate cap refused."""
        return self._scheduler.capped

    @property
    def last_cycle_ns(self) -> int | None:
        """The clock time of the last cycle (None before the first)."""
        return self._scheduler.last_cycle_ns

    @property
    def cycle_period_ns(self) -> int:
        """Period of the cycle timer [ns] (1 / ``cycle.rate``)."""
        return self._scheduler.cycle_period_ns

    @property
    def diagnostics_period_ns(self) -> int:
        """Period of the diagnostics timer [ns] (``diagnostics.period``)."""
        return self._scheduler.diagnostics_period_ns

    @property
    def measured_control(self) -> float | None:
        """The applied control of joint_states, low-passed (``filter.steering_time_constant``).

        The front steering angle [rad] (one joint, or the Ackermann mean of two) or the belt
        speed ratio [1] (:attr:`joint_control`); None before the first accepted sample.
        """
        return self._steering

    # -- inputs -------------------------------------------------------------------------
    def _admit(self, inp: InputStream, sample: Sample, received_ns: int | None,
               check: Callable[[], Rejection | None]) -> bool:
        """The stamp checks, then the content's (``check``); a rejection is counted.

        The clock going back (``received_ns``) or :data:`JUMP_CONFIRM` samples in a row stamped
        further back than ``time.jump_back_tolerance`` restart the processor on the new time
        base (:meth:`_restart`) before the sample is admitted.
        """
        stamp_ns = sample.stamp_ns
        if received_ns is not None:
            self._watch_clock(received_ns)
            self._reference_ns = received_ns
        reference = received_ns if received_ns is not None else self._reference_ns
        rejection = sample.stamp_rejection or inp.check_stamp(
            stamp_ns, reference, self.settings.input_max_future)
        if rejection is not None and rejection.reason is RejectReason.STAMP_OUT_OF_ORDER and \
                inp.stamp_ns is not None and \
                inp.stamp_ns - stamp_ns > self.settings.time_jump_back_tolerance * NS:
            inp.jumped_back += 1
            if inp.jumped_back >= JUMP_CONFIRM:
                self._restart(reference if reference is not None else stamp_ns,
                              (inp.stamp_ns - stamp_ns) / NS, f'{inp.name} stamps')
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
        inp = self.inputs[WRENCH.name]
        factor = s.input_max_force_factor
        if not self._admit(inp, sample, received_ns, lambda: sample.check(
                s.frames_hitch, factor * self.params.tractor.weight, factor)):
            return False
        self._wrench_filtered = lowpass(  # type: ignore[assignment]
            self._wrench_filtered, sample.planar_in_base_link(s.wrench_sensor_yaw),
            inp.stamp_ns, sample.stamp_ns,
            s.filter_wrench_time_constant, s.timeout_wrench)
        return inp.accept(sample.stamp_ns, received_ns, self.clock.steady_ns)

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
        inp = self.inputs[ODOM.name]
        if not self._admit(inp, sample, received_ns, lambda: sample.check(
                s.frames_odom, s.frames_base_link, s.input_max_speed, s.input_max_yaw_rate)):
            return False
        q = normalised(tuple(map(float, sample.orientation)))  # type: ignore[arg-type]
        self._odom = OdomSample(sample.stamp_ns, sample.frame_id, sample.child_frame_id,
                                float(sample.x), float(sample.y), q, float(sample.vx),
                                float(sample.vy), float(sample.wz))
        return inp.accept(sample.stamp_ns, received_ns, self.clock.steady_ns)

    def on_imu(self, stamp_ns: int, frame_id: str, qx: float, qy: float, qz: float, qw: float,
               wz: float, *, received_ns: int | None = None) -> bool:
        """IMU orientation (quaternion) and yaw rate; the roll is low-pass filtered."""
        return self.accept_imu(ImuSample(int(stamp_ns), frame_id, (qx, qy, qz, qw), wz),
                               received_ns=received_ns)

    def accept_imu(self, sample: ImuSample, *, received_ns: int | None = None) -> bool:
        """:meth:`on_imu` for a sample."""
        s = self.settings
        inp = self.inputs[IMU.name]
        if not self._admit(inp, sample, received_ns,
                           lambda: sample.check(s.frames_imu)):
            return False
        self._roll_filtered = lowpass_scalar(
            self._roll_filtered, sample.roll, inp.stamp_ns, sample.stamp_ns,
            s.filter_roll_time_constant, s.timeout_imu)
        return inp.accept(sample.stamp_ns, received_ns, self.clock.steady_ns)

    def on_joint_state(self, stamp_ns: int, names: Sequence[str],
                       positions: Sequence[float], velocities: Sequence[float] = (), *,
                       received_ns: int | None = None) -> bool:
        """Joint states; only the control's joints are used. False if rejected or absent."""
        return self.accept_joint_state(JointStateSample(int(stamp_ns), tuple(names),
                                                        tuple(positions), tuple(velocities)),
                                       received_ns=received_ns)

    def accept_joint_state(self, sample: JointStateSample, *,
                           received_ns: int | None = None) -> bool:
        """:meth:`on_joint_state` for a sample.

        The control is :attr:`joint_control`'s: ``steering_joint``'s position, the Ackermann
        mean of two steering joints or the belt speed ratio of two sprockets
        (``control_joints.*``); a message without its joints is not this input's (False,
        not counted). At a sprocket standstill the sample is accepted and the control keeps
        its value.
        """
        s = self.settings
        control = self.joint_control
        if not control.carried_by(sample):
            return False
        inp = self.inputs[JOINT_STATES.name]
        if not self._admit(inp, sample, received_ns,
                           lambda: control.check(sample)):
            return False
        value = control.value(sample)
        if value is not None:
            self._steering = lowpass_scalar(
                self._steering, value, inp.stamp_ns, sample.stamp_ns,
                s.filter_steering_time_constant, s.timeout_joint_states)
        return inp.accept(sample.stamp_ns, received_ns, self.clock.steady_ns)

    def _wrench_cycle_due(self, accepted: bool, stamp_ns: int, received_ns: int) -> bool:
        """Run a cycle now, after ``on_wrench`` returned ``accepted`` (``cycle.source: wrench``)?

        ``stamp_ns``: the wrench's stamp, ``received_ns``: when it arrived.

        Accepted: :meth:`CycleScheduler.after_wrench` (its stamp and the received clock).
        Rejected for its content or a stamp from the future (the stream is REJECTED): a zero
        cycle when :meth:`CycleScheduler.after_rejected_wrench` says so. A stale copy
        (duplicated or older stamp) never runs a cycle.
        """
        if accepted:
            return self._scheduler.after_wrench(stamp_ns, received_ns)
        if self.inputs[WRENCH.name].rejection is None:
            return False
        return self._scheduler.after_rejected_wrench(received_ns)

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
        imu = self.inputs[IMU.name]
        if s.use_imu_roll and self._roll_filtered is not None and now_ns is not None and \
                imu.status(now_ns, s.input(IMU.name).timeout) is InputStatus.OK:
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
        """('', None), or the fault of the inputs at ``now_ns``: on ROS time, then steady."""
        s = self.settings
        if self.clock.stopped(s.time_clock_stop_timeout):
            return (f'clock stopped: ROS time still for {self.clock.standing():.1f} s on the '
                    'steady clock', FaultReason.CLOCK)
        steady = self.clock.steady_ns
        for port in PORTS:
            if not port.required:
                continue
            inp, timeout = self.inputs[port.name], s.input(port.name).timeout
            status = inp.status(now_ns, timeout)
            if status is not InputStatus.OK:
                return f'{inp.name} {inp.describe(now_ns, timeout)}', _FAULT_OF_STATUS[status]
            age = inp.steady_age(steady)
            if age is not None and age > timeout:
                return (f'{inp.name} stale on the steady clock ({age:.3f} s old)',
                        FaultReason.INPUT_STALE)
        return '', None

    def _expiry(self) -> tuple[int | None, int | None]:
        """When the required inputs' last samples go stale: (ROS, steady) [ns] or None."""
        s = self.settings
        ros, steady = [], []
        for port in PORTS:
            if port.required:
                inp, timeout = self.inputs[port.name], s.input(port.name).timeout
                if inp.fresh_ns is not None:
                    ros.append(inp.fresh_ns + round(timeout * NS))
                if inp.steady_ns is not None:
                    steady.append(inp.steady_ns + round(timeout * NS))
        return min(ros, default=None), min(steady, default=None)

    def cycle(self, now_ns: int, *, with_diagnostics: bool = False) -> CycleOutput:
        """Run one cycle at ``now_ns`` and return what to publish.

        ``with_diagnostics`` also fills :attr:`CycleOutput.diagnostics` (the statuses right
        after this cycle); the node and the replay publish :meth:`diagnostics` on their own
        timer instead, so the hot path leaves it empty.
        """
        now_ns = int(now_ns)
        s = self.settings
        self._watch_clock(now_ns)
        self._restarted = None
        wrench = self.inputs[WRENCH.name]
        self._scheduler.record_cycle(now_ns, wrench.stamp_ns)
        self._reference_ns = now_ns if self._reference_ns is None else max(
            self._reference_ns, now_ns)
        self._rebuild(self._roll_for_model(now_ns))
        fault, reason = self._input_fault(now_ns)
        odom_ok = self.inputs[ODOM.name].status(
            now_ns, s.input(ODOM.name).timeout) is InputStatus.OK
        odom_c = self.odom_at_cog()
        speed = odom_c.vx if odom_c is not None and odom_ok else 0.0
        joints_ok = self.inputs[JOINT_STATES.name].status(
            now_ns, s.input(JOINT_STATES.name).timeout) is InputStatus.OK
        steering = self._steering if joints_ok else None
        applied = steering if steering is not None else self._commanded_control(now_ns)
        gear = self.model.gear
        control_param = gear.control_of(self.params)
        control = control_param if applied is None else applied
        control_kw = gear.solve_kwargs(control)
        bias = self.estimator.estimate.bias if s.adaptation_enabled else (0.0, 0.0, 0.0)
        soil = None
        if fault and self._jump_fault is not None:
            fault = f'{self._jump_fault.describe()}: {fault}'
        if not fault and speed < -REVERSE_DEADBAND:
            fault, reason = (f'reversing (v_x {speed:.2f} m/s): no correction backwards',
                             FaultReason.REVERSING)
        if fault:
            return self._fault(now_ns, fault, reason, speed, steering, with_diagnostics)
        load = self._load()
        starved = self.solver_starved is not None and self.solver_starved(now_ns)
        state, bias = self._solve(load, bias, control_kw, starved)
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
                    f'no control input ({self.joint_control.describe()} on joint_states)')
            soil = self._soil_record(est, est.updated)
            bias = est.bias
        elif s.identification_enabled:
            soil = self._soil_record(self.estimator.estimate, False)
        psi = state.drift_angle
        # the slip's own curvature: the model's minus the no-slip (kinematic) one of the control
        slip_curvature = state.curvature - gear.kinematic_curvature(control)
        mode = FeedforwardMode.FIRST_ORDER
        value = gear.first_order(slip_curvature)   # docs/model.md §8, first order
        if s.feedforward == FeedforwardMode.EXACT:
            exact = self._feedforward.solve(self.model, load, bias)
            if exact.success:
                mode = FeedforwardMode.EXACT
                value = exact.value - control_param
        if s.identification_enabled:   # the draft's part of it: the tractor's (identified)
            value = self._identified(stamp, value, load, o, applied, control_param, bias)
        # the observed model error, in the control: what the tractor needs beyond the model
        residual, drift_residual = self.observer.update(stamp, value, state.drift_angle, o,
                                                        applied, s, gear)
        value += residual
        psi += drift_residual
        steer, track = (value, 0.0) if gear.control_name == 'steering_angle' else (0.0, value)
        limited = self._limiter.apply(
            stamp, gear.kinematic_curvature(residual) - slip_curvature, steer, s)
        slip, heading, markers, path = self._visuals(stamp, state, load, True, drift_residual)
        out = self._output(now_ns, with_diagnostics, CycleOutput(
            stamp_ns=stamp, valid=True, fault='', speed=float(speed),
            yaw_rate_correction=float(speed * limited.curvature),
            lateral_velocity_correction=float(-speed * math.sin(psi)),
            curvature_correction=float(limited.curvature),
            steering_angle_correction=float(limited.steering_angle),
            track_speed_ratio_correction=float(track), heading_offset=float(heading),
            feedforward=mode, clamped=limited.clamped, rate_limited=limited.rate_limited,
            solver_status=SolverStatus(state.status), slip=slip, path=path, markers=markers,
            roll=float(self._model_params.field.roll), measured_steering_angle=steering,
            diagnostics=(), soil=soil, node_name=self.name))
        self._failsoft.valid(now_ns, out)
        self._jump_fault = None
        return out

    def _solve(self, load: HitchLoad, bias: tuple[float, float, float],
               control_kw: dict[str, float],
               starved: bool = False) -> tuple[SlipState, tuple[float, float, float]]:
        """The equilibrium at ``bias``: warm, then cold; then at the prior (re-opening).

        ``starved`` (:attr:`solver_starved`, fault injection): every solve gets no Newton
        iteration, so it fails as an unconverged solve does.

        A solve that fails at the adaptation's estimate but converges at the prior (zero
        bias) means the estimate is wrong (the soil changed, or it was poisoned): it is
        re-opened (:meth:`SideDifferenceEstimator.reopen`) and the cycle goes on at the
        prior, so the estimate cannot latch the correction at zero.
        """
        budget = {'max_iter': 0} if starved else {}
        state = self.model.solve(load, guess=self._state, bias=bias, **control_kw, **budget)
        if not state.success and self._state is not None:
            # cold start: the warm one may mislead
            state = self.model.solve(load, bias=bias, **control_kw, **budget)
        if not state.success and self.settings.adaptation_enabled and any(bias):
            prior = self.model.solve(load, bias=(0.0, 0.0, 0.0), **control_kw, **budget)
            if prior.success:
                self.estimator.reopen(
                    f're-opened: the solve failed at the estimate ({state.status}) and '
                    'converged at the prior', self.inputs[WRENCH.name].stamp_ns or 0)
                return prior, (0.0, 0.0, 0.0)
        return state, bias

    @property
    def observer_residual(self) -> tuple[float, float]:
        """The residual observer's (r, r_psi) after the last cycle (docs/model.md §8).

        r [rad or 1] is the part of the control correction the observer adds to the model's
        feed-forward c_ff (so c_ff = correction - r on a valid, unlimited cycle), r_psi [rad]
        its part of the heading offset; (0, 0) with the observer off or not yet started.
        """
        return self.observer.residual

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

    def _fault(self, now_ns: int, fault: str, reason: FaultReason | None, speed: float,
               steering: float | None, with_diagnostics: bool, *,
               state: SlipState | None = None, load: HitchLoad | None = None) -> CycleOutput:
        """A fault cycle at ``now_ns``: the held or faded correction, ``valid = False``.

        The rate limiter restarts from the faded value, so valid input ramps from there.
        """
        s = self.settings
        expiry, steady_expiry = self._expiry()
        phase, held = self._failsoft.fault(now_ns, s, expiry, self.clock.steady_ns,
                                           steady_expiry)
        self._limiter.last = (now_ns, held.curvature, held.steering_angle)
        soil = self._soil_record(self.estimator.estimate, False) \
            if s.adaptation_enabled or s.identification_enabled else None
        slip, _, markers, path = self._visuals(now_ns, state, load, False, 0.0)
        return self._output(now_ns, with_diagnostics, CycleOutput(
            stamp_ns=now_ns, valid=False, fault=fault, speed=float(speed),
            yaw_rate_correction=held.yaw_rate,
            lateral_velocity_correction=held.lateral_velocity,
            curvature_correction=held.curvature, steering_angle_correction=held.steering_angle,
            track_speed_ratio_correction=held.track_speed_ratio,
            heading_offset=held.heading_offset, feedforward=FeedforwardMode.NONE,
            clamped=False, rate_limited=False, solver_status=SolverStatus.NOT_RUN
            if state is None else SolverStatus(state.status), slip=slip, path=path,
            markers=markers, roll=float(self._model_params.field.roll),
            measured_steering_angle=steering, diagnostics=(), soil=soil, fault_reason=reason,
            node_name=self.name, failsoft=str(phase)))

    def _visuals(self, stamp_ns: int, state: SlipState | None, load: HitchLoad | None,
                 valid: bool, drift_residual: float):
        """(slip record, heading offset, markers, path) of a cycle at ``stamp_ns``.

        The slip record and the heading offset -(psi + r_psi) once solved (the offset 0 when
        not valid); the markers and C's predicted path at most ``visualization.rate`` (the
        path only when valid).
        """
        slip = markers = path = None
        heading = 0.0
        rate = self.settings.visualization_rate
        last = self._last_visual_ns
        visual = last is None or stamp_ns < last or rate <= 0.0 or \
            stamp_ns - last >= NS / rate * (1.0 - 1e-6)
        if state is not None and state.success:
            slip = slip_record(state)
            heading = -(state.drift_angle + drift_residual) if valid else 0.0
            if visual:
                markers = marker_data(self.model, state, load,  # type: ignore[arg-type]
                                      offset=self.settings.cog)
                self._last_visual_ns = stamp_ns
            if valid and visual:   # C's path, from C's pose, in odom
                o = self.odom_at_cog()
                assert o is not None
                path = path_record(state, Pose2D(o.x, o.y, o.yaw),
                                   self.settings.prediction_horizon,
                                   self.settings.prediction_spacing)
        return slip, heading, markers, path

    def _output(self, now_ns: int, with_diagnostics: bool, out: CycleOutput) -> CycleOutput:
        """Keep ``out`` as the last output; with the statuses at ``now_ns`` if asked for."""
        self._last_output = out
        if with_diagnostics:
            out = replace(out, diagnostics=self.diagnostics(now_ns))
            self._last_output = out
        return out

    def _soil_record(self, est: Estimate, updated: bool) -> SoilRecord:
        t = self.params.tractor
        f_std, m_std = est.std
        quarter = t.gauge / 2.0 * t.weight / 2.0
        if self.settings.adaptation_enabled:
            record = SoilRecord(est.force, est.moment, f_std, m_std,
                                float(est.covariance[0, 1]), -est.moment / quarter,
                                1.0 if updated else 0.0, float(est.updates), est.reason,
                                est.status)
        else:   # the identification alone: the adaptation's fields are 0
            record = SoilRecord(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        ident = self.identifier
        d = ident.estimate
        if not self.settings.identification_enabled:
            return record
        if d is None:
            return replace(record, draft_status=float(ident.status.value))
        return replace(record, draft_offset=d.offset, draft_slope=d.slope,
                       draft_offset_std=d.offset_std, draft_slope_std=d.slope_std,
                       draft_covariance=float(d.covariance[0][1]), draft_centre=d.centre,
                       draft_confidence=d.confidence, draft_updates=float(d.updates),
                       draft_status=float(ident.status.value))

    # -- the draft sensitivity (pipeline/identification.py) ---------------------------------
    def _saved_estimate(self, settings: Settings):
        """The estimate of ``identification.estimate_file`` (None without one).

        Raises:
            ConfigFileError: the file is missing or bad.
        """
        path = settings.identification_estimate_file
        return load_estimate(path, self.model.gear.control_name) if path else None

    def _zero_load_feedforward(self, control_param: float,
                               bias: tuple[float, float, float]) -> float:
        """c_ff(0): the model's feed-forward without a hitch load (kept per model build)."""
        cached = self._zero_load
        if cached is not None and cached[0] is self.model:
            return cached[1]
        gear, value = self.model.gear, 0.0
        load = HitchLoad((0.0, 0.0), (0.0, 0.0), 0.0)
        if self.settings.feedforward == FeedforwardMode.EXACT:
            exact = ExactFeedforward().solve(self.model, load, bias)
            if exact.success:
                value = exact.value - control_param
        else:
            state = self.model.solve(load, bias=bias, **gear.solve_kwargs(control_param))
            if state.success:
                value = gear.first_order(state.curvature -
                                         gear.kinematic_curvature(control_param))
        self._zero_load = (self.model, float(value))
        return float(value)

    def _identified(self, stamp: int, value: float, load: HitchLoad, o: OdomSample,
                    applied: float | None, control_param: float,
                    bias: tuple[float, float, float]) -> float:
        """Update the identification; the feed-forward c_ff(0) + w b D (docs/model.md §8b)."""
        s = self.settings
        draft = max(-load.force[0], 0.0)
        velocity = math.hypot(o.vx, o.vy)
        kinematic = self.model.gear.first_order(o.wz / velocity) if velocity > 0.0 else 0.0
        zero = self._zero_load_feedforward(control_param, bias)
        self.identifier.update(stamp, draft, applied, kinematic, velocity,
                               IdentificationSettings.of(s),
                               lambda d: (value - zero) / max(draft, 1.0))
        return self.identifier.feedforward(zero, draft)

    @property
    def draft_estimate(self):
        """The identified draft sensitivity (:class:`DraftEstimate`), None before any."""
        return self.identifier.estimate

    @property
    def identification_status(self) -> IdentificationStatus:
        """What the identification's last cycle did."""
        return self.identifier.status

    # -- diagnostics --------------------------------------------------------------------
    def snapshot(self, now_ns: int) -> diag.DiagnosticsSnapshot:
        """What the diagnostics look at, at ``now_ns``."""
        s = self.settings
        inputs = []
        for port in PORTS:
            inp, ps = self.inputs[port.name], s.input(port.name)
            inputs.append(diag.InputSnapshot(
                name=port.name, status=inp.status(now_ns, ps.timeout),
                description=inp.describe(now_ns, ps.timeout), age=inp.age(now_ns),
                timeout=ps.timeout, required=ps.required, has_sample=inp.stamp_ns is not None,
                accepted=inp.accepted, discarded=inp.discarded,
                last_discard=str(inp.last_discard) if inp.last_discard is not None else '',
                last_discard_ns=inp.last_discard_ns, expected_rate=ps.expected_rate,
                rate=inp.measure_rate(now_ns, s.diagnostics_period)))
        solver = None if self._state is None else diag.SolverSnapshot(
            self._state.solver.nfev, self._state.solver.residual_norm)
        t = self.params.tractor
        return diag.DiagnosticsSnapshot(
            now_ns=now_ns, inputs=tuple(inputs), last_output=self._last_output,
            model_builds=self.model_builds, solver=solver,
            estimate=self.estimator.estimate if s.adaptation_enabled else None,
            weight=t.weight, gauge=t.gauge, name=self.name,
            clock=diag.ClockSnapshot(
                jump=self.clock.recent_jump(now_ns, max(JUMP_WARN_TIME,
                                                        2 * s.diagnostics_period)),
                standing=self.clock.standing(),
                stopped=self.clock.stopped(s.time_clock_stop_timeout),
                steady=self.clock.steady_ns is not None, jumps=self.time_jumps),
            correction_fresh=self.correction_fresh(now_ns),
            reopen=self.estimator.last_reopen if s.adaptation_enabled else None)

    def diagnostics(self, now_ns: int) -> tuple[DiagnosticRecord, ...]:
        """Diagnostic statuses at ``now_ns``: inputs, solver, traction, correction, adaptation."""
        return diag.diagnostics(self.snapshot(now_ns), self.settings)
