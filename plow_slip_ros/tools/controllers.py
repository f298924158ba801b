"""Closed-loop controllers for the evaluation: pure pursuit, AgOpenGPS's integral, feed-forward.

Each controller is a simulator driver (``command(t, measurement) -> float``, called at 50 Hz
with the noisy :class:`~plow_slip_ros.sim.sensors.Measurement`) built around a fresh
:class:`~plow_slip_ros.sim.driver.PurePursuit` ``tracker``:

- ``tracker``: the :class:`~plow_slip_ros.sim.driver.PurePursuit` alone;
- :class:`AgOpenGPSIntegral`: pure pursuit with the integral of AgOpenGPS's guidance
  (``CABLine.GetCurrentABLine``, pure pursuit branch) added to the heading it steers from;
- :class:`FeedForward`: pure pursuit plus the steering correction of this project's
  :class:`~plow_slip_ros.pipeline.processor.SlipProcessor`, driven with the same noisy measurements
  the node would receive.

AgOpenGPS's integral, per guidance cycle (one per GNSS fix), with x_e the cross-track error
of the steered point, positive to the RIGHT of the line, and gain g = purePursuitIntegralGain::

    e      <- 0.2 x_e + 0.8 e                       (pivotDistanceError)
    every 6th cycle (counter2++ > 4):  d <- 2 (e - e_last),  e_last <- e
    if autosteer and speed > 2.5 km/h and |d| < 0.1 m:
        if (I < 0 and x_e < 0) or (I > 0 and x_e > 0):   I <- I - 0.04 g e
        elif |x_e| > 0.02 m:                            I <- clip(I - 0.02 g e, -0.2, 0.2)
    else:                                              I <- 0.95 I

AgOpenGPS steers from ``localHeading = 2 pi - fixHeading + I`` with the compass heading
``fixHeading`` (clockwise from north): the pure pursuit sees the tractor rotated
counter-clockwise by I. In REP 103 (yaw theta counter-clockwise from x, lateral offset y_c
positive LEFT of A->B) this is::

    x_e = -y_c,        heading used by pure pursuit = theta + I      [rad]

so a tractor right of the line (x_e > 0) winds I negative, pure pursuit believes it points
to the right of where it does and steers left, back to the line. The source's counter is
``counter2++ > 4``, which fires on every 6th call (the issue's "every 5th" is one off); it
is kept as in the source. Note that the "wrong way" branch is not clamped (as in the source).
AgOpenGPS's steered point is the rear-axle pivot, which it also pursues; here both the
pursuit and the integral use C, the point the simulated pure pursuit steers.
"""
from __future__ import annotations

import math
from dataclasses import replace
from typing import Any, Literal, Mapping

from plow_slip_ros.pipeline.inputs import yaw_quaternion
from plow_slip_ros.pipeline.processor import SlipProcessor
from plow_slip_ros.pipeline.records import CycleOutput
from plow_slip_ros.sim.driver import PurePursuit
from plow_slip_ros.sim.sensors import Measurement

__all__ = ['AgOpenGPSIntegral', 'FeedForward', 'ADAPTATION_SETTING', 'EPOCH_NS',
           'quaternion_from_roll_yaw']

#: Fixed epoch added to the simulated time for the processor's stamps [ns].
EPOCH_NS = 1_700_000_000 * 1_000_000_000
#: The node parameter that switches the online adaptation (docs/model.md §10).
ADAPTATION_SETTING = 'adaptation.enabled'
KMH = 1.0 / 3.6  # [m/s per km/h]


def quaternion_from_roll_yaw(roll: float, yaw: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of R_z(yaw)·R_x(roll) (pitch 0), the simulated IMU's orientation."""
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    return sr * cy, sr * sy, cr * sy, cr * cy


class AgOpenGPSIntegral:
    """Pure pursuit with AgOpenGPS's cross-track integral as a heading offset (see module).

    Args:
        tracker: The pure pursuit to wrap (fresh per run: it has rate-limiter state).
        gain: purePursuitIntegralGain g (1: a per-cycle gain of 0.02).
        guidance_rate: Guidance cycles per second [Hz], i.e. the GNSS fix rate; the pure
            pursuit itself runs at every call.
        min_speed: Speed above which the integral winds [m/s] (AgOpenGPS: 2.5 km/h).
        autosteer: AgOpenGPS's ``isBtnAutoSteerOn``.
    """

    WRONG_WAY_GAIN = 0.04      # [rad/m per cycle] "over the line heading wrong way"
    GAIN = 0.02                # [rad/m per cycle]
    CLAMP = 0.2                # [rad] |I| limit (AgOpenGPS labels it in metres)
    DEADBAND = 0.02            # [m] |x_e| below which the integral holds
    MAX_DERIVATIVE = 0.1       # [m] |d| above which the integral decays
    DECAY = 0.95               # [-] per cycle while gated off
    DERIVATIVE_EVERY = 4       # counter2++ > 4

    def __init__(self, tracker: PurePursuit, *, gain: float = 1.0, guidance_rate: float = 10.0,
                 min_speed: float = 2.5 * KMH, autosteer: bool = True) -> None:
        """Start with every state at zero, as AgOpenGPS does."""
        if not (math.isfinite(gain) and gain >= 0.0 and guidance_rate > 0.0):
            raise ValueError('the integral needs gain >= 0 and guidance_rate > 0 Hz')
        self.tracker = tracker
        self.gain = gain
        self.guidance_period = 1.0 / guidance_rate
        self.min_speed = min_speed
        self.autosteer = autosteer
        self.distance_error = 0.0        # pivotDistanceError e [m]
        self.distance_error_last = 0.0   # pivotDistanceErrorLast [m]
        self.derivative = 0.0            # pivotDerivative d [m]
        self.counter = 0                 # counter2
        self.integral = 0.0              # inty I [rad]
        self._next_cycle: float | None = None

    def guidance_cycle(self, cross_track_right: float, speed: float) -> float:
        """One AgOpenGPS guidance cycle; returns the integral I [rad].

        Args:
            cross_track_right: x_e, the cross-track error, positive right of A->B [m].
            speed: Ground speed [m/s].
        """
        xte = cross_track_right
        if self.gain == 0.0:
            self.integral = 0.0
            return self.integral
        self.distance_error = xte * 0.2 + self.distance_error * 0.8
        counter, self.counter = self.counter, self.counter + 1
        if counter > self.DERIVATIVE_EVERY:
            self.derivative = 2.0 * (self.distance_error - self.distance_error_last)
            self.distance_error_last = self.distance_error
            self.counter = 0
        if self.autosteer and speed > self.min_speed and \
                abs(self.derivative) < self.MAX_DERIVATIVE:
            if (self.integral < 0.0 and xte < 0.0) or (self.integral > 0.0 and xte > 0.0):
                self.integral += self.distance_error * self.gain * -self.WRONG_WAY_GAIN
            elif abs(xte) > self.DEADBAND:
                self.integral += self.distance_error * self.gain * -self.GAIN
                self.integral = min(max(self.integral, -self.CLAMP), self.CLAMP)
        else:
            self.integral *= self.DECAY
        return self.integral

    def command(self, t: float, measurement: Measurement) -> float:
        """Pure pursuit from the heading θ + I; I is updated at the guidance rate."""
        m = measurement
        if self._next_cycle is None or t >= self._next_cycle - 1e-9:
            _, cross_left = self.tracker.ab_line.along_and_cross(m.x, m.y)
            self.guidance_cycle(-cross_left, m.speed)
            self._next_cycle = (t if self._next_cycle is None else self._next_cycle) \
                + self.guidance_period
        return self.tracker.command(t, replace(m, heading=m.heading + self.integral))


class FeedForward:
    """Pure pursuit plus the :class:`SlipProcessor`'s correction, before the actuator limit.

    Every call feeds the processor the measurement as the node would receive it (hitch
    wrench in the frame ``hitch`` at the sensor, odometry, IMU orientation and yaw rate, the
    steering joint), all stamped ``EPOCH_NS + t``, runs one cycle and adds
    ``steering_angle_correction`` (wheeled) or ``track_speed_ratio_correction`` (tracked) to
    the pure pursuit command. An invalid cycle gives the processor's zero correction.

    Args:
        tracker: The pure pursuit to wrap (fresh per run).
        processor: A fresh processor set up for the tractor (its settings decide everything
            else, e.g. ``adaptation.enabled``).
        use_heading_offset: Also let the pure pursuit steer from the course the model
            predicts, θ − heading_offset = θ + ψ, instead of the body heading θ (docs/model.md §8:
            at k = 0 the drift ψ remains; holding the line needs the heading offset −ψ).
    """

    def __init__(self, tracker: PurePursuit, processor: SlipProcessor, *,
                 use_heading_offset: bool = True) -> None:
        """Wrap ``tracker`` and ``processor``; count the cycles and the invalid ones."""
        self.tracker = tracker
        self.processor = processor
        self.use_heading_offset = use_heading_offset
        self.kind: Literal['wheeled', 'tracked'] = processor.params.tractor.kind
        #: the CycleOutput field of this running gear's control correction
        self._correction = f'{processor.model.gear.control_name}_correction'
        self.cycles = 0
        self.invalid = 0
        self.faults: dict[str, int] = {}
        self.adaptation_updates = 0
        self.adaptation_skips: dict[str, int] = {}
        self.last_output: CycleOutput | None = None

    def correction(self, t: float, m: Measurement) -> float:
        """Feed one sample to the processor and return its correction [rad or -].

        As ``slip_node`` does, a cycle runs after the wrench when the processor says one is
        due (``cycle.source: wrench`` and ``cycle.rate``), else on every sample (timer
        mode at the sample rate); between cycles the last correction holds.
        """
        p = self.processor
        s = p.settings
        stamp = EPOCH_NS + int(round(t * 1e9))
        accepted = p.on_wrench(stamp, s.frames_hitch, m.force_x, m.force_y, 0.0, 0.0, 0.0,
                               m.torque_z, received_ns=stamp)
        p.on_odom(stamp, s.frames_odom, s.frames_base_link, m.x, m.y,
                  *yaw_quaternion(m.heading), m.u, m.v, m.yaw_rate, received_ns=stamp)
        qx, qy, qz, qw = quaternion_from_roll_yaw(m.roll, m.heading)
        p.on_imu(stamp, s.frames_imu or 'imu_link', qx, qy, qz, qw, m.gyro_z,
                 received_ns=stamp)
        if self.kind == 'wheeled':
            p.on_joint_state(stamp, [s.steering_joint], [m.steering_angle], received_ns=stamp)
        if s.cycle_source == 'wrench' and self.last_output is not None and \
                not p.wrench_cycle_due(accepted, stamp, stamp):
            return self._value(self.last_output)
        out = p.cycle(stamp)
        self.last_output = out
        self.cycles += 1
        soil = out.soil
        if soil is not None:
            self.adaptation_updates += int(soil.updated > 0.0)
            if soil.updated <= 0.0 and soil.status is not None:
                key = soil.status.value
                self.adaptation_skips[key] = self.adaptation_skips.get(key, 0) + 1
        if not out.valid:
            self.invalid += 1
            key = out.fault_reason.value if out.fault_reason is not None else out.fault
            self.faults[key] = self.faults.get(key, 0) + 1
        return self._value(out)

    def _value(self, out: CycleOutput) -> float:
        if not out.valid:
            return 0.0
        return getattr(out, self._correction)

    def command(self, t: float, measurement: Measurement) -> float:
        """Limited pure pursuit command plus the processor's correction."""
        tr = self.tracker
        correction = self.correction(t, measurement)
        out = self.last_output
        m = measurement
        if self.use_heading_offset and out is not None and out.valid:
            m = replace(m, heading=m.heading - out.heading_offset)
        return tr.limit(t, tr.command_for_curvature(tr.curvature(m)) + correction)

    def stats(self) -> Mapping[str, Any]:
        """Cycles, invalid cycles and their faults (for the evaluation's metadata)."""
        out: dict[str, Any] = {'cycles': self.cycles, 'invalid_cycles': self.invalid,
                               'faults': dict(sorted(self.faults.items()))}
        if self.processor.settings.adaptation_enabled:
            out['adaptation_updates'] = self.adaptation_updates
            out['adaptation_skipped'] = dict(sorted(self.adaptation_skips.items()))
            last = None if self.last_output is None else self.last_output.soil
            if last is not None:
                out['lateral_force_bias'] = float(last.lateral_force_bias)
                out['yaw_moment_bias'] = float(last.yaw_moment_bias)
        return out
