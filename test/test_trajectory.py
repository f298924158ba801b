"""Trajectory of C for constant and piecewise-constant slip states (docs/model.md §7, §11.10)."""
import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from plow_slip_ros.model import HitchLoad, solve
from plow_slip_ros.model.equilibrium import SlipState
from plow_slip_ros.model.trajectory import Pose2D, integrate_path, predict_path


def state(delta=0.08, nu=0.0, k=0.0):
    """An 'ok' SlipState with the given slip field."""
    return SlipState(status='ok', message='converged', longitudinal_slip=delta, lateral_slip=nu,
                     yaw_rate_per_speed=k, steering_angle=0.0, track_speed_ratio=0.0,
                     differential_ratio=0.0, side_loads={'left': 0.0, 'right': 0.0},
                     friction_utilisation=0.5)


def _ode_path(states, durations, vt, start):
    """Paper eq. 1 integrated numerically: theta' = k V_t, (x, y)' = V (cos, sin)(theta + psi)."""
    pose = np.array([start.x, start.y, start.theta])
    for st, dt in zip(states, durations):
        v = vt * st.speed_ratio
        psi = st.drift_angle
        omega = st.yaw_rate_per_speed * vt

        def rhs(_t, y, v=v, psi=psi, omega=omega):
            return [v * math.cos(y[2] + psi), v * math.sin(y[2] + psi), omega]
        sol = solve_ivp(rhs, (0.0, dt), pose, rtol=1e-11, atol=1e-11)
        pose = sol.y[:, -1]
    return pose


@pytest.mark.parametrize('kappa', [1e-4, 1e-3, -2e-3])
def test_row10_lateral_deviation_quadratic(kappa):
    st = state(delta=0.0, nu=0.0, k=kappa)   # delta = 0: kappa = k
    assert st.curvature == pytest.approx(kappa)
    path = predict_path(st, Pose2D(), 50.0, 1.0)
    x, y = path.x[1:], path.y[1:]
    assert np.all(np.abs(kappa * x) < 0.11)
    # circle through C tangent to x: y = kappa x^2/2 + kappa^3 x^4/8 + ...
    first = kappa * x ** 2 / 2
    assert np.all(np.abs(y - first) <= 1.05 * abs(kappa) ** 3 * x ** 4 / 8 + 1e-12)
    assert np.all(np.sign(y) == np.sign(kappa))


@pytest.mark.parametrize('delta, nu, k', [(0.1, 0.02, 0.01), (0.05, -0.03, -0.2),
                                          (0.3, 0.0, 1.5), (0.0, 0.1, 0.05)])
@pytest.mark.parametrize('start', [Pose2D(), Pose2D(3.0, -2.0, 0.7), Pose2D(-1.0, 4.0, -2.5)])
def test_row10_arc_closed_form(delta, nu, k, start):
    st = state(delta, nu, k)
    kappa = k / math.hypot(1 - delta, nu)
    rho = 1.0 / kappa
    phi0 = start.theta + math.atan2(nu, 1 - delta)       # direction of motion
    centre = (start.x - rho * math.sin(phi0), start.y + rho * math.cos(phi0))
    path = predict_path(st, start, 12.0, 0.5)
    assert path.s[0] == 0.0 and path.s[-1] == pytest.approx(12.0)
    assert np.diff(path.s) == pytest.approx(np.full(len(path.s) - 1, 0.5))
    assert (path.x[0], path.y[0], path.theta[0]) == pytest.approx((start.x, start.y,
                                                                   start.theta))
    assert np.hypot(path.x - centre[0], path.y - centre[1]) == pytest.approx(
        np.full(len(path.s), abs(rho)), rel=1e-10)
    assert path.theta == pytest.approx(start.theta + kappa * path.s, rel=1e-12, abs=1e-12)
    # chord length 2 rho sin(kappa s / 2)
    chord = np.hypot(path.x - start.x, path.y - start.y)
    assert chord == pytest.approx(np.abs(2 * rho * np.sin(kappa * path.s / 2)), abs=1e-9)


@pytest.mark.parametrize('nu', [0.05, -0.12])
def test_row10_translation_is_a_straight_line_at_the_drift_angle(nu):
    st = state(delta=0.1, nu=nu, k=0.0)
    start = Pose2D(1.0, 2.0, 0.3)
    path = predict_path(st, start, 20.0, 2.0)
    psi = math.atan2(nu, 0.9)
    assert st.drift_angle == pytest.approx(psi)
    assert path.x - start.x == pytest.approx(path.s * math.cos(start.theta + psi), abs=1e-12)
    assert path.y - start.y == pytest.approx(path.s * math.sin(start.theta + psi), abs=1e-12)
    assert np.all(path.theta == start.theta)


def test_tiny_curvature_is_continuous_with_the_line():
    a = predict_path(state(0.1, 0.02, 1e-10), Pose2D(0, 0, 0.4), 30.0, 3.0)
    b = predict_path(state(0.1, 0.02, 0.0), Pose2D(0, 0, 0.4), 30.0, 3.0)
    assert a.x == pytest.approx(b.x, abs=1e-7) and a.y == pytest.approx(b.y, abs=1e-7)


def test_last_sample_at_the_distance():
    path = predict_path(state(k=0.01), Pose2D(), 10.3, 1.0)
    assert path.s[-1] == pytest.approx(10.3)
    assert len(path.s) == 12
    assert len(predict_path(state(), Pose2D(), 0.0, 1.0).s) == 1


@pytest.mark.parametrize('distance, step', [(-1.0, 1.0), (10.0, 0.0), (10.0, -1.0),
                                            (math.inf, 1.0), (math.nan, 1.0)])
def test_bad_distance_or_step(distance, step):
    with pytest.raises(ValueError):
        predict_path(state(), Pose2D(), distance, step)


def test_failed_state_has_no_path(tracked):
    failed = solve(tracked, HitchLoad((-1e6, 0.0)))
    with pytest.raises(ValueError):
        predict_path(failed, Pose2D(), 10.0, 1.0)


def test_integrate_path_matches_ode():
    states = [state(0.1, 0.02, 0.01), state(0.05, -0.03, -0.2), state(0.1, 0.05, 0.0)]
    durations = [3.0, 2.0, 4.0]
    start = Pose2D(1.0, -1.0, 0.2)
    vt = 2.5
    path = integrate_path(states, durations, vt, start)
    want = _ode_path(states, durations, vt, start)
    assert (path.x[-1], path.y[-1], path.theta[-1]) == pytest.approx(tuple(want), abs=1e-8)
    lengths = [vt * st.speed_ratio * dt for st, dt in zip(states, durations)]
    assert path.s == pytest.approx(np.concatenate([[0.0], np.cumsum(lengths)]))


def test_integrate_path_per_state_speeds_and_splitting():
    st = state(0.1, 0.02, 0.03)
    one = integrate_path([st], [6.0], 2.0, Pose2D())
    two = integrate_path([st, st], [2.0, 2.5], [1.0, 4.0], Pose2D())
    assert (one.x[-1], one.y[-1], one.theta[-1]) == pytest.approx(
        (two.x[-1], two.y[-1], two.theta[-1]), abs=1e-12)
    closed = predict_path(st, Pose2D(), 12.0 * st.speed_ratio, 1.0)
    assert (one.x[-1], one.y[-1]) == pytest.approx((closed.x[-1], closed.y[-1]), abs=1e-12)


def test_plowing_tractor_drifts_to_the_plow_side(wheeled):
    s = solve(wheeled, HitchLoad.plow(wheeled, 15000.0))
    path = predict_path(s, Pose2D(), 30.0, 1.0)
    assert path.y[-1] < 0.0
    assert path.y[-1] == pytest.approx(s.curvature * 30.0 ** 2 / 2
                                       + 30.0 * math.sin(s.drift_angle), rel=0.05)
    assert dataclasses.is_dataclass(path)


# -- the compiled kernel against the numpy reference --------------------------------------
#: Bound of the compiled path against the reference, relative to the scale |x0| + s + 1 [m]
#: (x and y) and |theta0| + |kappa s| + 1 [rad]: the same closed form node by node, the same
#: operations in the same order; only sin and cos may come from another library (libm in
#: the kernel, numpy's own loops in the reference), each within an ulp, scaled by s/(kappa s)
#: near the 1e-8 switch to the series: 1e-12 leaves room for that.
KERNEL_BOUND = 1e-12


def _random_cases(n, seed=20):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        k = rng.choice([0.0, 1e-12, -3e-9, rng.uniform(-1e-7, 1e-7), rng.uniform(-0.5, 0.5),
                        rng.uniform(-5.0, 5.0)])
        st = state(delta=rng.uniform(-0.4, 0.4), nu=rng.uniform(-0.3, 0.3), k=k)
        start = Pose2D(rng.uniform(-1e4, 1e4), rng.uniform(-1e4, 1e4), rng.uniform(-10, 10))
        yield st, start, rng.uniform(0.0, 80.0), rng.uniform(0.01, 5.0)


def test_compiled_path_agrees_with_the_reference():
    worst = 0.0
    for st, start, distance, step in _random_cases(2000):
        ref = predict_path(st, start, distance, step, kernels='reference')
        com = predict_path(st, start, distance, step, kernels='compiled')
        assert np.array_equal(ref.s, com.s)
        for a, b, scale in ((ref.x, com.x, abs(start.x) + ref.s + 1.0),
                            (ref.y, com.y, abs(start.y) + ref.s + 1.0),
                            (ref.theta, com.theta,
                             abs(start.theta) + np.abs(st.curvature * ref.s) + 1.0)):
            assert a.shape == b.shape and b.dtype == np.float64
            assert np.all(np.isfinite(b))
            worst = max(worst, float(np.max(np.abs(a - b) / scale)))
    assert worst <= KERNEL_BOUND, worst


def test_compiled_path_keeps_the_checks_and_the_environment_selects_it(monkeypatch):
    from plow_slip_ros.model.backend import KERNELS_VARIABLE
    st = state(0.08, 0.01, 0.02)
    for kernels in ('compiled', 'reference'):
        with pytest.raises(ValueError, match='distance must be'):
            predict_path(st, Pose2D(), -1.0, 0.5, kernels=kernels)
    monkeypatch.setenv(KERNELS_VARIABLE, 'reference')
    ref = predict_path(st, Pose2D(1.0, 2.0, 0.3), 20.0, 0.5)
    monkeypatch.setenv(KERNELS_VARIABLE, 'compiled')
    com = predict_path(st, Pose2D(1.0, 2.0, 0.3), 20.0, 0.5)
    np.testing.assert_allclose(com.x, ref.x, rtol=KERNEL_BOUND, atol=0)
    np.testing.assert_allclose(com.y, ref.y, rtol=KERNEL_BOUND, atol=0)
    monkeypatch.setenv(KERNELS_VARIABLE, 'fast')
    from plow_slip_ros.errors import InputError
    with pytest.raises(InputError, match='PLOW_SLIP_KERNELS'):
        predict_path(st, Pose2D(), 20.0, 0.5)
