"""The simulation loop: plant, plow, sensors and driver in closed loop, in memory.

Time advances by a fixed step ``DT`` with Heun's method (RK2) on (x, y, θ, u, v, ω). The
contact frame (normal loads with the current roll and draft, patch lengths, steering angle,
belt speeds and the soil under every element) is refreshed every ``FRAME_EVERY`` steps (zero-
order hold at 100 Hz); the contact forces are evaluated at every RK stage. Before t = 0 the
velocities settle for ``SETTLE_TIME`` with the pose frozen, so a run starts in (noisy) steady
plowing at the origin of ``odom`` heading along +x.

Sensors are sampled at 100 Hz (wrench, IMU) and 50 Hz (odometry, joint state, truth); the
driver is called at 50 Hz right after the samples and its command holds until the next call.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from plow_slip_ros.sim.draft import hitch_torque
from plow_slip_ros.sim.driver import Driver
from plow_slip_ros.sim.errors import SimParameterError
from plow_slip_ros.sim.noise import lowpass_noise, streams
from plow_slip_ros.sim.plant import Crawler, Plant
from plow_slip_ros.sim.scenarios import Scenario, get_scenario
from plow_slip_ros.sim.sensors import (
    TRUTH_LABELS, Measurement, SensorLog, SensorSuite, TruthState)

DT_NS = 2_000_000           # integration step [ns]
DT = DT_NS * 1e-9           # integration step [s]
FAST_EVERY = 5              # steps per 100 Hz sample
SLOW_EVERY = 10             # steps per 50 Hz sample (and driver call)
FRAME_EVERY = 5             # steps per refresh of the contact frame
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
    """

    t: float
    measurement: Measurement
    truth: TruthState
    x: float
    y: float
    heading: float
    command: float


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

    @property
    def labels(self) -> tuple[str, ...]:
        """Column names of :attr:`truth` (= :data:`TRUTH_LABELS`)."""
        return TRUTH_LABELS

    def column(self, name: str) -> np.ndarray:
        """One truth column by name (see :data:`TRUTH_LABELS`)."""
        try:
            return self.truth[:, TRUTH_LABELS.index(name)]
        except ValueError:
            raise SimParameterError(
                f'unknown truth column {name!r}; known: {", ".join(TRUTH_LABELS)}') from None


def _check_run_args(duration: float, seed: int) -> None:
    if not (isinstance(duration, (int, float)) and math.isfinite(duration)
            and 0.0 < duration <= MAX_DURATION):
        raise SimParameterError(f'duration must be in (0, {MAX_DURATION:g}] s, got {duration!r}')
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise SimParameterError(f'seed must be an integer >= 0, got {seed!r}')


def run(scenario: str | Scenario, duration: float, seed: int, driver: Driver | None = None,
        *, on_sample: Callable[[Sample], None] | None = None) -> SimResult:
    """Simulate a scenario in memory.

    Args:
        scenario: A scenario name (see :func:`~plow_slip_ros.sim.scenarios.scenario_names`)
            or a :class:`~plow_slip_ros.sim.scenarios.Scenario`.
        duration: Simulated time [s]; rounded to whole steps of ``DT``.
        seed: Seed of every random process (same seed, same run, bit for bit).
        driver: Steers the tractor; default: the scenario's driver.
        on_sample: Called at every 50 Hz sample with a :class:`Sample`.

    Returns:
        The truth, the poses, the commands and all sensor samples.

    Raises:
        UnknownScenarioError: Unknown scenario name.
        SimParameterError: Duration or seed out of range.
    """
    sc = get_scenario(scenario)
    _check_run_args(duration, seed)
    seed = int(seed)
    vehicle, plow, hitch = sc.vehicle, sc.plow, sc.hitch
    tracked = isinstance(vehicle, Crawler)
    plant = Plant(vehicle, sc.soils, plow)
    n_steps = max(int(round(duration / DT)), 1)
    n_fast = n_steps // FAST_EVERY + 1
    n_slow = n_steps // SLOW_EVERY + 1
    rng = streams(seed)
    n_noise = n_steps + 1
    draft_noise = 1.0 + lowpass_noise(rng['draft'], n_noise, DT, plow.draft_noise,
                                      plow.draft_noise_time)
    depth_noise = 1.0 + lowpass_noise(rng['depth'], n_noise, DT, plow.depth_noise,
                                      plow.depth_noise_time)
    beta_noise = lowpass_noise(rng['beta'], n_noise, DT, plow.beta_noise, plow.beta_noise_time)
    # One extra roll sample so that every used roll rate is a central difference.
    roll_series = sc.roll + lowpass_noise(rng['roll'], n_noise + 1, DT, sc.roll_noise, 1.0,
                                          order=2)
    roll_rate = np.gradient(roll_series, DT)[:n_noise]
    suite = SensorSuite(sc.sensors, rng, n_fast, n_slow, sc.nominal_draft(), vehicle.kind)
    driver = sc.default_driver() if driver is None else driver

    mass, inertia = vehicle.mass, vehicle.yaw_inertia
    v_t = sc.track_speed
    px, py = plow.x, plow.y
    contact = plant.contact

    def plow_load(k: int, speed: float) -> tuple[float, float, float]:
        # position: the plow's depth schedule along the field (the draft-step scenario)
        fx, fy = plow.force(speed, draft_noise[k], depth_noise[k], beta_noise[k], position=x)
        return fx, fy, px * fy - py * fx

    def make_frame(k: int, x: float, y: float, th: float, act: float, draft: float):
        return plant.frame(x, y, th, float(roll_series[k]), draft,
                           0.0 if tracked else act, v_t, act if tracked else 0.0)

    # ---- settle the velocities with the pose frozen at the origin
    x = y = th = 0.0
    u, v, w = 0.9 * v_t, 0.0, 0.0
    act = sc.command
    fx_p, fy_p, m_p = plow_load(0, u)
    frame = make_frame(0, x, y, th, act, -fx_p)
    for i in range(int(round(SETTLE_TIME / DT))):
        if i % FRAME_EVERY == 0:
            fx_p, fy_p, m_p = plow_load(0, u)
            frame = make_frame(0, x, y, th, act, -fx_p)
        cx, cy, cm = contact(frame, u, v, w)
        du1 = (cx + fx_p) / mass + v * w
        dv1 = (cy + fy_p) / mass - u * w
        dw1 = (cm + m_p) / inertia
        u2, v2, w2 = u + DT * du1, v + DT * dv1, w + DT * dw1
        cx, cy, cm = contact(frame, u2, v2, w2)
        u += 0.5 * DT * (du1 + (cx + fx_p) / mass + v2 * w2)
        v += 0.5 * DT * (dv1 + (cy + fy_p) / mass - u2 * w2)
        w += 0.5 * DT * (dw1 + (cm + m_p) / inertia)

    # ---- main loop
    time = np.arange(n_slow) * (SLOW_EVERY * DT)
    pose = np.zeros((n_slow, 3))
    commands = np.zeros(n_slow)
    command = act
    i_fast = j_slow = 0
    for k in range(n_steps + 1):
        if k % FRAME_EVERY == 0:
            fx_p, fy_p, m_p = plow_load(k, u)
            frame = make_frame(k, x, y, th, act, -fx_p)
        cth, sth = math.cos(th), math.sin(th)
        cx, cy, cm = contact(frame, u, v, w)
        du1 = (cx + fx_p) / mass + v * w
        dv1 = (cy + fy_p) / mass - u * w
        dw1 = (cm + m_p) / inertia
        if k % FAST_EVERY == 0:
            draft = -fx_p
            suite.sample_fast(i_fast, k, fx_p, fy_p, hitch_torque(plow, hitch, fx_p, fy_p),
                              draft, th, float(roll_series[k]), float(roll_rate[k]), w,
                              du1 - v * w, dv1 + u * w)
            i_fast += 1
        if k % SLOW_EVERY == 0:
            t = k * DT
            speed = math.hypot(u, v)
            psi_rate = (u * dv1 - v * du1) / (speed * speed) if speed > 1e-6 else 0.0
            curvature = (w + psi_rate) / speed if speed > 1e-6 else 0.0
            loads = frame.patch_loads
            if tracked:
                n_left, n_right = float(loads[0]), float(loads[1])
            else:
                n_left, n_right = float(loads[0] + loads[2]), float(loads[1] + loads[3])
            truth = (curvature, 1.0 - u / v_t, v / v_t, w, speed, v_t,
                     frame.mu_side[0], frame.mu_side[1], frame.f_side[0], frame.f_side[1],
                     -fx_p, 0.0 if tracked else act, act if tracked else 0.0,
                     float(roll_series[k]), fx_p, fy_p, hitch_torque(plow, hitch, fx_p, fy_p),
                     n_left, n_right, frame.k_side[0], frame.k_side[1], math.atan2(v, u))
            suite.sample_slow(j_slow, k, x, y, th, float(roll_series[k]), u, v, w, act, truth)
            measurement = suite.measurement(i_fast - 1, j_slow, t)
            command = float(driver.command(t, measurement))
            pose[j_slow] = (x, y, th)
            commands[j_slow] = command
            if on_sample is not None:
                on_sample(Sample(t, measurement, TruthState(*truth), x, y, th, command))
            j_slow += 1
        if k == n_steps:
            break
        # Heun step; the actuator moves towards the command during the step.
        dx1, dy1 = u * cth - v * sth, u * sth + v * cth
        u2, v2, w2 = u + DT * du1, v + DT * dv1, w + DT * dw1
        th2 = th + DT * w
        cth2, sth2 = math.cos(th2), math.sin(th2)
        cx, cy, cm = contact(frame, u2, v2, w2)
        x += 0.5 * DT * (dx1 + u2 * cth2 - v2 * sth2)
        y += 0.5 * DT * (dy1 + u2 * sth2 + v2 * cth2)
        th += 0.5 * DT * (w + w2)
        u += 0.5 * DT * (du1 + (cx + fx_p) / mass + v2 * w2)
        v += 0.5 * DT * (dv1 + (cy + fy_p) / mass - u2 * w2)
        w += 0.5 * DT * (dw1 + (cm + m_p) / inertia)
        act = vehicle.actuator.step(act, command, DT)

    return SimResult(scenario=sc, duration=n_steps * DT, seed=seed, dt=DT, time=time,
                     truth=suite.truth, pose=pose, commands=commands, sensors=suite.log())
