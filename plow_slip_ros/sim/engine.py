"""The simulation loop: plant, plow, sensors and driver in closed loop, in memory.

Time advances by a fixed step ``DT`` with Heun's method (RK2) on (x, y, θ, u, v, ω). The
contact frame (normal loads with the current roll and draft, patch lengths, steering angle,
belt speeds and the soil under every element) is refreshed every ``FRAME_EVERY`` steps (zero-
order hold at 100 Hz); the contact forces are evaluated at every RK stage. Before t = 0 the
velocities settle for ``SETTLE_TIME`` with the pose frozen, so a run starts in (noisy) steady
plowing at the origin of ``odom`` heading along +x.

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

from plow_slip_ros.sim.draft import hitch_torque
from plow_slip_ros.sim.driver import Driver
from plow_slip_ros.sim.errors import SimParameterError
from plow_slip_ros.sim.noise import lowpass_noise, streams
from plow_slip_ros.sim.plant import GRAVITY, Crawler, Plant
from plow_slip_ros.sim.scenarios import Scenario, get_scenario
from plow_slip_ros.sim.sensors import (
    EXTRA_TRUTH_LABELS, TRUTH_LABELS, Measurement, SensorLog, SensorSuite, TruthState)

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
        extra: The further truth values at t, in the order of
            :data:`~plow_slip_ros.sim.sensors.EXTRA_TRUTH_LABELS`.
    """

    t: float
    measurement: Measurement
    truth: TruthState
    x: float
    y: float
    heading: float
    command: float
    extra: tuple[float, ...] = ()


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
    n_steps = max(int(round(duration / DT)), 1)
    n_fast = n_steps // FAST_EVERY + 1
    n_slow = n_steps // SLOW_EVERY + 1
    rng = streams(seed)
    n_noise = n_steps + 1
    strength = None
    if sc.soil_variation is not None:
        # Covers every x the run can reach (a longer run extends the same field).
        strength = sc.soil_variation.field(rng['soil'], -60.0,
                                           60.0 + 1.3 * sc.track_speed * n_steps * DT)
    plant = Plant(vehicle, sc.soils, plow, strength)
    draft_noise = 1.0 + lowpass_noise(rng['draft'], n_noise, DT, plow.draft_noise,
                                      plow.draft_noise_time)
    if plow.draft_noise_fast > 0.0:
        draft_noise = draft_noise + lowpass_noise(rng['draft_fast'], n_noise, DT,
                                                  plow.draft_noise_fast,
                                                  plow.draft_noise_fast_time)
    depth_noise = 1.0 + lowpass_noise(rng['depth'], n_noise, DT, plow.depth_noise,
                                      plow.depth_noise_time)
    beta_noise = lowpass_noise(rng['beta'], n_noise, DT, plow.beta_noise, plow.beta_noise_time)
    # One extra roll sample so that every used roll rate is a central difference.
    roll_series = sc.roll + lowpass_noise(rng['roll'], n_noise + 1, DT, sc.roll_noise, 1.0,
                                          order=2)
    if sc.cross_slope != 0.0:
        roll_series = roll_series + sc.cross_slope
    roll_rate = np.gradient(roll_series, DT)[:n_noise]
    suite = SensorSuite(sc.sensors, rng, n_fast, n_slow, sc.nominal_draft(), vehicle.kind,
                        sc.gnss)
    driver = sc.default_driver() if driver is None else driver

    mass, inertia = vehicle.mass, vehicle.yaw_inertia
    v_t = sc.track_speed
    px, py = plow.x, plow.y
    contact = plant.contact
    linkage = sc.linkage
    lowering = plow.lowering_time > 0.0
    slope_force = -mass * GRAVITY * math.sin(sc.cross_slope)
    relax = vehicle.relaxation_length > 0.0
    actuator = None if vehicle.actuator.is_ideal else vehicle.actuator.start(sc.command, DT)
    ab = sc.ab_line
    # Plant state besides the rigid body: the plow's yaw γ on its hitch, the depth factor in
    # use, the draft (line of draft, load transfer), the external forces and hitch torque.
    state = {'yaw': 0.0, 'depth': 1.0}

    def hitch_tz(fx: float, fy: float) -> float:
        if linkage is None:
            return hitch_torque(plow, hitch, fx, fy)
        return (linkage.pivot_x - hitch.x) * fy - (linkage.pivot_y - hitch.y) * fx

    def plow_load(k: int, speed: float, t: float = 0.0) -> tuple[float, float, float]:
        if linkage is None and not lowering and strength is None:
            # position: the plow's depth schedule along the field (the draft-step scenario)
            fx, fy = plow.force(speed, draft_noise[k], depth_noise[k], beta_noise[k],
                                position=x)
            state['depth'] = depth_noise[k] * plow.depth_schedule(x)
            return fx, fy, px * fy - py * fx
        depth = depth_noise[k] * plow.lowering_factor(t) if lowering else depth_noise[k]
        gain = draft_noise[k]
        if strength is not None:
            kx, ky = linkage.plow_point(plow, state['yaw']) if linkage else (px, py)
            gain = gain * float(strength.factor(x + math.cos(th) * kx - math.sin(th) * ky))
        fx, fy = plow.force(speed, gain, depth, beta_noise[k], position=x)
        state['depth'] = depth * plow.depth_schedule(x)
        if linkage is None:
            return fx, fy, px * fy - py * fx
        fx, fy = linkage.force(plow, -fx, state['yaw'])
        return fx, fy, linkage.pivot_x * fy - linkage.pivot_y * fx

    def external(fx: float, fy: float, m: float) -> tuple[float, float, float]:
        # Plow plus the lateral part of gravity on a cross slope (acts at C: no moment).
        if slope_force == 0.0:
            return fx, fy, m
        return (fx + slope_force * math.sin(th), fy + slope_force * math.cos(th), m)

    def advance_yaw(k: int, u: float, v: float, w: float) -> None:
        # The plow yaws on its hitch once it is in the ground (Euler at the frame refresh).
        if linkage is None or state['depth'] <= 0.0:
            return
        rate = linkage.yaw_rate(plow, state['yaw'], u, v, w,
                                linkage.side_slip(plow, float(beta_noise[k])))
        limit = linkage.yaw_limit
        state['yaw'] = min(max(state['yaw'] + FRAME_EVERY * DT * rate, -limit), limit)

    def make_frame(k: int, x: float, y: float, th: float, act: float, draft: float):
        return plant.frame(x, y, th, float(roll_series[k]), draft,
                           0.0 if tracked else act, v_t, act if tracked else 0.0)

    def forces(f, u: float, v: float, w: float, lag) -> tuple[float, float, float]:
        return contact(f, u, v, w) if lag is None else contact(f, u, v, w, lag)

    def corrector(f, rate: float, lag, u: float, v: float, w: float, u2: float, v2: float,
                  w2: float) -> tuple[float, float, float, Any]:
        """Heun's corrector of the contact at the predicted velocities (u2, v2, w2).

        With relaxation the patches' lagged lateral slip is integrated alongside,
        d(lag)/dt = rate (s_kinematic - lag); returns the forces and the new lag.
        """
        if not relax:
            return (*contact(f, u2, v2, w2), lag)
        dl1 = rate * (f.patch_lateral @ np.array((u, v, w)) - lag)
        lag2 = lag + DT * dl1
        cx, cy, cm = forces(f, u2, v2, w2, lag2)
        lag = lag + 0.5 * DT * (dl1 + rate * (f.patch_lateral @ np.array((u2, v2, w2))
                                              - lag2))
        return cx, cy, cm, lag

    # ---- settle the velocities with the pose frozen at the origin (plow still lifted)
    x = y = th = 0.0
    u, v, w = 0.9 * v_t, 0.0, 0.0
    act = sc.command
    fx_p, fy_p, m_p = plow_load(0, u, -1.0)
    ex, ey, em = external(fx_p, fy_p, m_p)
    frame = make_frame(0, x, y, th, act, -fx_p)
    lag = frame.patch_lateral @ np.array((u, v, w)) if relax else None
    for i in range(int(round(SETTLE_TIME / DT))):
        if i % FRAME_EVERY == 0:
            fx_p, fy_p, m_p = plow_load(0, u, -1.0)
            ex, ey, em = external(fx_p, fy_p, m_p)
            frame = make_frame(0, x, y, th, act, -fx_p)
        rate = plant.relaxation_rate(u) if relax else 0.0
        cx, cy, cm = forces(frame, u, v, w, lag)
        du1 = (cx + ex) / mass + v * w
        dv1 = (cy + ey) / mass - u * w
        dw1 = (cm + em) / inertia
        u2, v2, w2 = u + DT * du1, v + DT * dv1, w + DT * dw1
        cx, cy, cm, lag = corrector(frame, rate, lag, u, v, w, u2, v2, w2)
        u += 0.5 * DT * (du1 + (cx + ex) / mass + v2 * w2)
        v += 0.5 * DT * (dv1 + (cy + ey) / mass - u2 * w2)
        w += 0.5 * DT * (dw1 + (cm + em) / inertia)

    # ---- main loop
    time = np.arange(n_slow) * (SLOW_EVERY * DT)
    pose = np.zeros((n_slow, 3))
    commands = np.zeros(n_slow)
    extra = np.zeros((n_slow, len(EXTRA_TRUTH_LABELS)))
    command = act
    i_fast = j_slow = 0
    for k in range(n_steps + 1):
        if k % FRAME_EVERY == 0:
            advance_yaw(k, u, v, w)
            fx_p, fy_p, m_p = plow_load(k, u, k * DT)
            ex, ey, em = external(fx_p, fy_p, m_p)
            frame = make_frame(k, x, y, th, act, -fx_p)
        cth, sth = math.cos(th), math.sin(th)
        cx, cy, cm = forces(frame, u, v, w, lag)
        du1 = (cx + ex) / mass + v * w
        dv1 = (cy + ey) / mass - u * w
        dw1 = (cm + em) / inertia
        if k % FAST_EVERY == 0:
            draft = -fx_p
            if sc.gnss is not None:
                suite.record_pose(i_fast, x, y, th, u, v, float(roll_series[k]))
            suite.sample_fast(i_fast, k, fx_p, fy_p, hitch_tz(fx_p, fy_p),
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
                n_front, n_rear = 0.0, n_left + n_right
            else:
                n_left, n_right = float(loads[0] + loads[2]), float(loads[1] + loads[3])
                n_front, n_rear = float(loads[0] + loads[1]), float(loads[2] + loads[3])
            truth = (curvature, 1.0 - u / v_t, v / v_t, w, speed, v_t,
                     frame.mu_side[0], frame.mu_side[1], frame.f_side[0], frame.f_side[1],
                     -fx_p, 0.0 if tracked else act, act if tracked else 0.0,
                     float(roll_series[k]), fx_p, fy_p, hitch_tz(fx_p, fy_p),
                     n_left, n_right, frame.k_side[0], frame.k_side[1], math.atan2(v, u))
            suite.sample_slow(j_slow, k, x, y, th, float(roll_series[k]), u, v, w, act, truth)
            kx, ky = linkage.plow_point(plow, state['yaw']) if linkage else (px, py)
            plow_x, plow_y = x + cth * kx - sth * ky, y + sth * kx + cth * ky
            extra[j_slow] = (ab.along_and_cross(x, y)[1], plow_x, plow_y,
                             ab.along_and_cross(plow_x, plow_y)[1], state['yaw'],
                             state['depth'],
                             1.0 if strength is None else float(strength.factor(x)),
                             suite.gnss_error[j_slow, 0], suite.gnss_error[j_slow, 1],
                             n_front, n_rear, cy)
            measurement = suite.measurement(i_fast - 1, j_slow, t)
            command = float(driver.command(t, measurement))
            pose[j_slow] = (x, y, th)
            commands[j_slow] = command
            if on_sample is not None:
                on_sample(Sample(t, measurement, TruthState(*truth), x, y, th, command,
                                 tuple(float(e) for e in extra[j_slow])))
            j_slow += 1
        if k == n_steps:
            break
        # Heun step; the actuator moves towards the command during the step.
        dx1, dy1 = u * cth - v * sth, u * sth + v * cth
        u2, v2, w2 = u + DT * du1, v + DT * dv1, w + DT * dw1
        th2 = th + DT * w
        cth2, sth2 = math.cos(th2), math.sin(th2)
        rate = plant.relaxation_rate(u) if relax else 0.0
        cx, cy, cm, lag = corrector(frame, rate, lag, u, v, w, u2, v2, w2)
        x += 0.5 * DT * (dx1 + u2 * cth2 - v2 * sth2)
        y += 0.5 * DT * (dy1 + u2 * sth2 + v2 * cth2)
        th += 0.5 * DT * (w + w2)
        u += 0.5 * DT * (du1 + (cx + ex) / mass + v2 * w2)
        v += 0.5 * DT * (dv1 + (cy + ey) / mass - u2 * w2)
        w += 0.5 * DT * (dw1 + (cm + em) / inertia)
        if actuator is None:
            act = vehicle.actuator.step(act, command, DT)
        else:
            act = actuator.step(command)

    return SimResult(scenario=sc, duration=n_steps * DT, seed=seed, dt=DT, time=time,
                     truth=suite.truth, pose=pose, commands=commands, sensors=suite.log(),
                     extra=extra)
