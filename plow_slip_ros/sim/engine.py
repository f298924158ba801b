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
"""The simulation loop: plant, plow, sensors and driver in closed loop, in memory.

Time advances by a fixed step ``DT`` with Heun's method (RK2) on (x, y, θ, u, v, ω)
(:class:`~plow_slip_ros.sim.dynamics.RigidBody`). The contact frame (normal loads with the
current roll and draft, patch lengths, steering angle, belt speeds and the soil under every
element) and the plow's load (:class:`~plow_slip_ros.sim.loads.PlowModel`) are refreshed every
``FRAME_EVERY`` steps (zero-order hold at 100 Hz); the contact forces are evaluated at every
RK stage. Before t = 0 the velocities settle for ``SETTLE_TIME`` with the pose frozen, so a
run starts in (noisy) steady plowing at the origin of ``odom`` heading along +x.

Sensors are sampled at 100 Hz (wrench, IMU) and 50 Hz (odometry, joint state, truth); the
driver is called at 50 Hz right after the samples and its command holds until the next call.

Realism options of a scenario (all off in the scenarios that ship bags, so those stay bit for
bit as they were): a non-ideal steering actuator (dead time, lag, dead band, play:
:class:`~plow_slip_ros.sim.plant.ActuatorState`, stepped once per ``DT``); the tyres'
relaxation length (a lagged lateral slip per patch, integrated with the velocities by Heun);
a soil strength varying along the field and a cross slope (roll bias and the lateral part of
gravity, −m·g·sin(slope) along −y of ``odom``); a fast draft noise and a plow-in ramp; the
plow yawing on a three-point hitch (γ integrated at the 100 Hz frame refresh); RTK-GNSS.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from plow_slip_ros.sim.driver import Driver, PlantObserver
from plow_slip_ros.sim.backend import selected_kernels
from plow_slip_ros.sim.dynamics import Body, Rates, RigidBody
from plow_slip_ros.sim.errors import SimParameterError
from plow_slip_ros.sim.loads import Disturbances, PlowLoad, PlowModel, external, slope_pull
from plow_slip_ros.sim.noise import streams
from plow_slip_ros.sim.plant import ActuatorState, ContactFrame, Crawler, Plant
from plow_slip_ros.sim.scenarios import Scenario, get_scenario
from plow_slip_ros.sim.steady import PlantView, SteadySolver
from plow_slip_ros.sim.sensors import (
    EXTRA_TRUTH_LABELS, TRUTH_LABELS, ExtraTruth, Measurement, SensorLog, SensorSuite,
    TruthState)

DT_NS = 2_000_000           # integration step [ns]
DT = DT_NS * 1e-9           # integration step [s]
FAST_EVERY = 5              # steps per 100 Hz sample
SLOW_EVERY = 10             # steps per 50 Hz sample (and driver call)
FRAME_EVERY = 5             # steps per refresh of the contact frame
assert FAST_EVERY % FRAME_EVERY == 0 and SLOW_EVERY % FRAME_EVERY == 0
SETTLE_TIME = 1.5           # [s] of velocity settling before t = 0
MAX_DURATION = 3600.0       # [s]


@dataclass(frozen=True)
class Sample:
    """What ``on_sample`` receives at 50 Hz.

    Attributes:
        t: Simulated time [s].
        measurement: The noisy sensor values the driver saw.
        truth: The noise-free state.
        x: True x of C in ``odom`` [m].
        y: True y of C in ``odom`` [m].
        heading: True θ [rad].
        command: The driver's command at t.
        extra: The further truth values at t, in the order of
            :data:`~plow_slip_ros.sim.sensors.EXTRA_TRUTH_LABELS`.
        plant: The true plant at t with its steady need on request
            (:meth:`~plow_slip_ros.sim.steady.PlantView.steady_need`,
            :meth:`~plow_slip_ros.sim.steady.PlantView.draft_slope`).
    """

    t: float
    measurement: Measurement
    truth: TruthState
    x: float
    y: float
    heading: float
    command: float
    extra: tuple[float, ...] = ()
    plant: PlantView | None = None


@dataclass(frozen=True)
class SimResult:
    """The outcome of :func:`run`.

    Attributes:
        scenario: The scenario that ran.
        duration: Simulated time [s].
        seed: Seed of all randomness.
        dt: Integration step [s].
        time: (n,) times of the 50 Hz samples [s].
        truth: (n, len(labels)) noise-free values, columns :attr:`labels`.
        pose: (n, 3) true x [m], y [m], θ [rad] of C in ``odom``.
        commands: (n,) driver commands.
        sensors: Every sensor sample (what the bag contains).
        extra: (n, len(EXTRA_TRUTH_LABELS)) further truth (not in the bag), columns
            :data:`~plow_slip_ros.sim.sensors.EXTRA_TRUTH_LABELS`.
    """

    scenario: Scenario
    duration: float
    seed: int
    dt: float
    time: np.ndarray
    truth: np.ndarray
    pose: np.ndarray
    commands: np.ndarray
    sensors: SensorLog
    extra: np.ndarray | None = None

    @property
    def labels(self) -> tuple[str, ...]:
        """Column names of :attr:`truth` (= :data:`TRUTH_LABELS`)."""
        return TRUTH_LABELS

    def column(self, name: str) -> np.ndarray:
        """One truth column by name (:data:`TRUTH_LABELS` or :data:`EXTRA_TRUTH_LABELS`)."""
        if name in TRUTH_LABELS:
            return self.truth[:, TRUTH_LABELS.index(name)]
        if name in EXTRA_TRUTH_LABELS and self.extra is not None:
            return self.extra[:, EXTRA_TRUTH_LABELS.index(name)]
        raise SimParameterError(
            f'unknown truth column {name!r}; known: '
            f'{", ".join(TRUTH_LABELS + EXTRA_TRUTH_LABELS)}')


def _check_run_args(duration: float, seed: int) -> None:
    if not (isinstance(duration, (int, float)) and math.isfinite(duration)
            and 0.0 < duration <= MAX_DURATION):
        raise SimParameterError(f'duration must be in (0, {MAX_DURATION:g}] s, got {duration!r}')
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise SimParameterError(f'seed must be an integer >= 0, got {seed!r}')


@dataclass
class PlantState:
    """Everything of the plant that changes during a run, by name.

    Attributes:
        body: Pose and velocities.
        steering: Actuator position: steering angle δ_s [rad] or belt speed ratio ε [-].
        plow_yaw: γ of the plow on its hitch [rad].
        load: The plow's load at the last frame refresh.
        external: Plow plus slope (E_x [N], E_y [N], E_z [N·m]) at the last refresh.
        frame: The contact frame of the last refresh.
        lag: The patches' lagged lateral slip [m/s] (None without relaxation).
    """

    body: Body
    steering: float
    plow_yaw: float
    load: PlowLoad
    external: tuple[float, float, float]
    frame: ContactFrame
    lag: Any


class Simulation:
    """One run of a scenario: its parts, its state and the steps of its loop.

    Args:
        scenario: The scenario.
        n_steps: Integration steps after t = 0.
        seed: Seed of every random process.
        driver: Steers the tractor.
    """

    def __init__(self, scenario: Scenario, n_steps: int, seed: int, driver: Driver,
                 kernels: str | None = None) -> None:
        """Draw every random series and build the plant, the plow and the sensors."""
        sc = self.scenario = scenario
        self.n_steps = n_steps
        self.seed = seed
        self.driver = driver
        vehicle = sc.vehicle
        self.tracked = isinstance(vehicle, Crawler)
        n_fast = n_steps // FAST_EVERY + 1
        self.n_slow = n_steps // SLOW_EVERY + 1
        rng = streams(seed)
        strength = None
        if sc.soil_variation is not None:
            # Covers every x the run can reach (a longer run extends the same field).
            strength = sc.soil_variation.field(rng['soil'], -60.0,
                                               60.0 + 1.3 * sc.track_speed * n_steps * DT)
        self.strength = strength
        self.plant = Plant(vehicle, sc.soils, sc.plow, strength)
        self.noise = Disturbances.draw(sc.plow, sc.roll, sc.roll_noise, sc.cross_slope, rng,
                                       n_steps + 1, DT)
        self.plow = PlowModel(sc.plow, sc.hitch, sc.linkage, strength, self.noise)
        self.kernels = selected_kernels(kernels)
        if self.kernels == 'compiled':
            from plow_slip_ros.sim.compiled import CompiledBody
            self.dynamics: RigidBody | CompiledBody = CompiledBody(self.plant, DT)
        else:
            self.dynamics = RigidBody(self.plant, DT)
        self.slope_force = slope_pull(vehicle.mass, sc.cross_slope)
        self.suite = SensorSuite(sc.sensors, rng, n_fast, self.n_slow, sc.nominal_draft(),
                                 vehicle.kind, sc.gnss, sc.fault_windows('wrench_dropout'))
        self.actuator: ActuatorState | None = (
            None if vehicle.actuator.is_ideal else vehicle.actuator.start(sc.command, DT))
        self.steady = SteadySolver(self.plant, self.plow, sc.track_speed, self.slope_force)
        self.observer = driver if isinstance(driver, PlantObserver) else None
        self.state: PlantState | None = None

    # ------------------------------------------------------------------ the plant's parts
    def refresh(self, k: int, body: Body, steering: float, plow_yaw: float,
                t: float) -> tuple[PlowLoad, tuple[float, float, float], ContactFrame]:
        """The plow's load, the external load and the contact frame at step k."""
        load = self.plow.load(k, body.x, body.heading, body.u, t, plow_yaw)
        ext = external(load, body.heading, self.slope_force)
        frame = self.frame(k, body, steering, load.draft)
        return load, ext, frame

    def frame(self, k: int, body: Body, steering: float, draft: float) -> ContactFrame:
        """The contact frame at step k with the actuator at ``steering`` and draft D [N]."""
        tracked = self.tracked
        return self.dynamics.frame(body.x, body.y, body.heading, float(self.noise.roll[k]),
                                   draft, 0.0 if tracked else steering,
                                   self.scenario.track_speed, steering if tracked else 0.0)

    def move_actuator(self, position: float, command: float, count: int = 1) -> float:
        """The actuator position after ``count`` steps towards ``command``."""
        if self.actuator is None:
            return self.scenario.vehicle.actuator.steps(position, command, DT, count)
        return self.actuator.steps(command, count)

    # ------------------------------------------------------------------------ the loop
    def settle(self) -> PlantState:
        """Settle the velocities for ``SETTLE_TIME`` with the pose frozen at the origin.

        The plow is still lifted (its ramp time is −1 s), the plow's yaw γ stays 0.
        """
        sc = self.scenario
        body = Body(0.0, 0.0, 0.0, 0.9 * sc.track_speed, 0.0, 0.0)
        steering = sc.command
        load, ext, frame = self.refresh(0, body, steering, 0.0, -1.0)
        lag = self.dynamics.initial_lag(frame, body.u, body.v, body.w)
        n_settle = int(round(SETTLE_TIME / DT))
        for i in range(0, n_settle, FRAME_EVERY):
            load, ext, frame = self.refresh(0, body, steering, 0.0, -1.0)
            rates = self.dynamics.rates(frame, body, ext, lag)
            body, lag = self.dynamics.advance(frame, body, rates, ext, lag,
                                              min(FRAME_EVERY, n_settle - i), move=False)
        return PlantState(body, steering, 0.0, load, ext, frame, lag)

    def run(self, on_sample: Callable[[Sample], None] | None = None,
            stop: Callable[[float, float, float, float], bool] | None = None) -> SimResult:
        """Settle, then integrate ``n_steps`` steps, sampling the sensors and the driver.

        ``stop(t, x, y, θ)`` (true pose of C), asked after every 50 Hz sample, ends the run
        there when it returns True: the result holds the samples up to that one. The random
        series are drawn for the whole duration first, so every sample it holds is the one
        the whole run would have.
        """
        s = self.state = self.settle()
        n_slow = self.n_slow
        time = np.arange(n_slow) * (SLOW_EVERY * DT)
        pose = np.zeros((n_slow, 3))
        commands = np.zeros(n_slow)
        extra = np.zeros((n_slow, len(EXTRA_TRUTH_LABELS)))
        command = s.steering
        i_fast = j_slow = 0
        # Steps k..k+FRAME_EVERY-1 share one frame and one command (FRAME_EVERY divides the
        # sample periods), so the body takes them in one call; the actuator follows.
        for k in range(0, self.n_steps + 1, FRAME_EVERY):
            b = s.body
            s.plow_yaw = self.plow.advance_yaw(k, s.plow_yaw, s.load.depth, b.u, b.v, b.w,
                                               FRAME_EVERY * DT)
            s.load, s.external, s.frame = self.refresh(k, b, s.steering, s.plow_yaw, k * DT)
            rates = self.dynamics.rates(s.frame, b, s.external, s.lag)
            if k % FAST_EVERY == 0:
                self.sample_fast(i_fast, k, rates)
                i_fast += 1
            if k % SLOW_EVERY == 0:
                t = k * DT
                truth = self.truth_record(k, rates)
                self.suite.sample_slow(j_slow, k, b.x, b.y, b.heading,
                                       float(self.noise.roll[k]), b.u, b.v, b.w, s.steering,
                                       truth.values())
                more = self.extra_record(j_slow, rates)
                extra[j_slow] = more.values()
                measurement = self.suite.measurement(i_fast - 1, j_slow, t)
                view = PlantView(self.steady, t, b, s.steering, s.plow_yaw, s.load,
                                 float(self.noise.roll[k]), float(self.noise.beta[k]))
                if self.observer is not None:
                    self.observer.observe_plant(view)
                command = float(self.driver.command(t, measurement))
                pose[j_slow] = (b.x, b.y, b.heading)
                commands[j_slow] = command
                if on_sample is not None:
                    on_sample(Sample(t, measurement, truth, b.x, b.y, b.heading, command,
                                     tuple(float(e) for e in extra[j_slow]), view))
                j_slow += 1
                if stop is not None and stop(t, b.x, b.y, b.heading):
                    break
            if k == self.n_steps:
                break
            # Heun steps; the actuator moves towards the command during each step.
            count = min(FRAME_EVERY, self.n_steps - k)
            s.body, s.lag = self.dynamics.advance(s.frame, b, rates, s.external, s.lag, count)
            s.steering = self.move_actuator(s.steering, command, count)
        if j_slow < n_slow:      # stopped early: the samples taken
            return SimResult(scenario=self.scenario, duration=k * DT, seed=self.seed, dt=DT,
                             time=time[:j_slow], truth=self.suite.truth[:j_slow],
                             pose=pose[:j_slow], commands=commands[:j_slow],
                             sensors=self.suite.log(i_fast, j_slow), extra=extra[:j_slow])
        return SimResult(scenario=self.scenario, duration=self.n_steps * DT, seed=self.seed,
                         dt=DT, time=time, truth=self.suite.truth, pose=pose,
                         commands=commands, sensors=self.suite.log(), extra=extra)

    # ------------------------------------------------------------------------- samples
    def sample_fast(self, i: int, k: int, rates: Rates) -> None:
        """Record 100 Hz sample i (wrench, IMU; the pose for GNSS) at step k."""
        s, b, roll = self.state, self.state.body, float(self.noise.roll[k])
        if self.scenario.gnss is not None:
            self.suite.record_pose(i, b.x, b.y, b.heading, b.u, b.v, roll)
        load = s.load
        self.suite.sample_fast(i, k, load.fx, load.fy, self.plow.hitch_torque(load.fx, load.fy),
                               load.draft, b.heading, roll, float(self.noise.roll_rate[k]), b.w,
                               rates.du - b.v * b.w, rates.dv + b.u * b.w)

    def axle_loads(self) -> tuple[float, float, float, float]:
        """Normal loads (left, right, front, rear) [N] of the current frame.

        A crawler has both tracks as "rear" and no front.
        """
        loads = self.state.frame.patch_loads
        if self.tracked:
            n_left, n_right = float(loads[0]), float(loads[1])
            return n_left, n_right, 0.0, n_left + n_right
        return (float(loads[0] + loads[2]), float(loads[1] + loads[3]),
                float(loads[0] + loads[1]), float(loads[2] + loads[3]))

    def truth_record(self, k: int, rates: Rates) -> TruthState:
        """The noise-free state at step k (``/truth/state``)."""
        s, b = self.state, self.state.body
        u, v, w, v_t = b.u, b.v, b.w, self.scenario.track_speed
        speed = math.hypot(u, v)
        psi_rate = (u * rates.dv - v * rates.du) / (speed * speed) if speed > 1e-6 else 0.0
        f, load, tracked = s.frame, s.load, self.tracked
        n_left, n_right, _, _ = self.axle_loads()
        return TruthState(
            curvature=(w + psi_rate) / speed if speed > 1e-6 else 0.0,
            longitudinal_slip=1.0 - u / v_t, lateral_slip=v / v_t, yaw_rate=w, speed=speed,
            track_speed=v_t, mu_left=f.mu_side[0], mu_right=f.mu_side[1], f_left=f.f_side[0],
            f_right=f.f_side[1], draft=-load.fx,
            steering_angle=0.0 if tracked else s.steering,
            track_speed_ratio=s.steering if tracked else 0.0,
            roll=float(self.noise.roll[k]), hitch_force_x=load.fx, hitch_force_y=load.fy,
            hitch_torque_z=self.plow.hitch_torque(load.fx, load.fy),
            normal_load_left=n_left, normal_load_right=n_right,
            shear_modulus_left=f.k_side[0], shear_modulus_right=f.k_side[1],
            drift_angle=math.atan2(v, u))

    def extra_record(self, j: int, rates: Rates) -> ExtraTruth:
        """The further truth of 50 Hz sample j (see :class:`ExtraTruth`)."""
        s, b = self.state, self.state.body
        ab = self.scenario.ab_line
        cth, sth = math.cos(b.heading), math.sin(b.heading)
        kx, ky = self.plow.plow_point(s.plow_yaw)
        plow_x, plow_y = b.x + cth * kx - sth * ky, b.y + sth * kx + cth * ky
        _, _, n_front, n_rear = self.axle_loads()
        gnss_error = self.suite.gnss_error[j]
        return ExtraTruth(
            cross_track=ab.along_and_cross(b.x, b.y)[1], plow_x=plow_x, plow_y=plow_y,
            plow_cross_track=ab.along_and_cross(plow_x, plow_y)[1], plow_yaw=s.plow_yaw,
            depth_factor=s.load.depth,
            soil_strength=1.0 if self.strength is None else self.strength.factor_at(b.x),
            gnss_error_x=gnss_error[0], gnss_error_y=gnss_error[1], normal_load_front=n_front,
            normal_load_rear=n_rear, contact_force_y=rates.contact_y)


def run(scenario: str | Scenario, duration: float, seed: int, driver: Driver | None = None,
        *, on_sample: Callable[[Sample], None] | None = None,
        stop: Callable[[float, float, float, float], bool] | None = None,
        kernels: str | None = None) -> SimResult:
    """Simulate a scenario in memory.

    Args:
        scenario: A scenario name (see :func:`~plow_slip_ros.sim.scenarios.scenario_names`)
            or a :class:`~plow_slip_ros.sim.scenarios.Scenario`.
        duration: Simulated time [s]; rounded to whole steps of ``DT``.
        seed: Seed of every random process (same seed, same run, bit for bit).
        driver: Steers the tractor; default: the scenario's driver.
        on_sample: Called at every 50 Hz sample with a :class:`Sample`.
        stop: ``stop(t, x, y, θ)`` of the true pose after every 50 Hz sample; True ends the
            run there (see :meth:`Simulation.run`; None: the whole duration).
        kernels: ``'compiled'`` or ``'reference'`` plant step
            (:mod:`~plow_slip_ros.sim.backend`; None: the environment's choice).

    Returns:
        The truth, the poses, the commands and all sensor samples.

    Raises:
        UnknownScenarioError: Unknown scenario name.
        SimParameterError: Duration or seed out of range.
    """
    sc = get_scenario(scenario)
    _check_run_args(duration, seed)
    n_steps = max(int(round(duration / DT)), 1)
    driver = sc.default_driver() if driver is None else driver
    return Simulation(sc, n_steps, int(seed), driver, kernels).run(on_sample, stop)
