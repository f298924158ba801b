"""Seeded property tests of the invariants: friction bounded by mu N, mirror symmetry, slip
monotonic in draft, curvature following the yaw moment (tests that know the answer)."""
import math

import numpy as np
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from plow_slip_ros.model import HitchLoad, Params, solve
from plow_slip_ros.model.contact import ContactModel, build_patches

SETTINGS = settings(max_examples=30, deadline=None, database=None, derandomize=True,
                    suppress_health_check=[HealthCheck.function_scoped_fixture,
                                           HealthCheck.too_slow])
SOIL = ('mu_x', 'mu_y', 'lambda_x', 'lambda_y', 'rolling_resistance', 'contact_length_factor')

mu = st.floats(0.2, 1.2)
lam = st.one_of(st.just(0.0), st.floats(0.02, 0.4))
# f >= 0.01 keeps the invariants apart from the f = 0 / zero-demand case, which
# test_ok_state_is_finite (and test_equilibrium) cover on their own
soil = st.tuples(mu, mu, lam, lam, st.floats(0.01, 0.2), st.floats(0.7, 1.5))
soil_any_f = st.tuples(mu, mu, lam, lam, st.one_of(st.just(0.0), st.floats(0.0, 0.2)),
                       st.floats(0.7, 1.5))
kind = st.sampled_from(['tracked', 'wheeled'])


def params_from(kind_, left, right=None, roll=0.0, **extra):
    right = left if right is None else right
    values = {'tractor.kind': kind_, 'field.roll': roll, **extra}
    for side, vals in (('left', left), ('right', right)):
        values.update({f'soil.{side}.{n}': v for n, v in zip(SOIL, vals)})
    return Params.from_flat(values)


@SETTINGS
@given(kind=kind, left=soil, right=soil, roll=st.floats(-0.12, 0.12),
       delta=st.floats(-1.0, 1.0), nu=st.floats(-2.0, 2.0), k=st.floats(-5.0, 5.0),
       steer=st.one_of(st.just(0.0), st.floats(-0.6, 0.6)),
       eps=st.tuples(st.floats(-0.3, 0.3), st.floats(-0.3, 0.3)), coulomb=st.booleans())
def test_friction_bounded_by_mu_n(kind, left, right, roll, delta, nu, k, steer, eps, coulomb):
    patches = build_patches(params_from(kind, left, right, roll))
    res = ContactModel(patches).evaluate(delta, nu, k, steer, *eps, coulomb=coulomb)
    mu_n = np.maximum(patches.mu_x, patches.mu_y) * patches.normal_load
    tol = 1e-9
    assert math.hypot(res.force_x, res.force_y) <= mu_n.sum() * (1 + tol)
    assert np.all(np.hypot(res.patch_fx, res.patch_fy) <= mu_n * (1 + tol))
    r_far = np.hypot(np.abs(patches.center_x) + patches.half_length,
                     np.abs(patches.center_y) + patches.half_width)
    assert abs(res.moment) <= np.sum(mu_n * r_far) * (1 + tol)
    if steer == 0.0:   # unsteered: each component by its own coefficient
        assert abs(res.force_x) <= np.sum(patches.mu_x * patches.normal_load) * (1 + tol)
        assert abs(res.force_y) <= np.sum(patches.mu_y * patches.normal_load) * (1 + tol)
    # friction opposes the slip: it dissipates, at most as much as the rigid-plastic limit
    assert -1e-9 * mu_n.sum() <= res.dissipation <= res.dissipation_limit * (1 + tol) + 1e-9


@SETTINGS
@given(kind=kind, left=soil, right=soil, roll=st.floats(-0.1, 0.1),
       draft=st.floats(0.0, 0.5), lateral=st.floats(-0.1, 0.1),
       point=st.tuples(st.floats(-3.0, 0.5), st.floats(-0.6, 0.6)),
       torque=st.floats(-0.1, 0.1))
def test_mirror_symmetry(mirror, kind, left, right, roll, draft, lateral, point, torque):
    left = left[:2] + (max(left[2], 0.05),) + left[3:]       # elastic lambda_x: a unique root
    right = right[:2] + (max(right[2], 0.05),) + right[3:]
    params = params_from(kind, left, right, roll)
    g = params.tractor.weight
    load = HitchLoad((-draft * g, lateral * g), point, torque * g)
    a = solve(params, load)
    assume(a.success)
    b = solve(*mirror(params, load))
    assert b.status == 'ok', b.message
    assert math.isclose(b.longitudinal_slip, a.longitudinal_slip, rel_tol=1e-7, abs_tol=1e-10)
    assert math.isclose(b.lateral_slip, -a.lateral_slip, rel_tol=1e-7, abs_tol=1e-10)
    assert math.isclose(b.curvature, -a.curvature, rel_tol=1e-7, abs_tol=1e-10)


@SETTINGS
@given(kind=kind, left=soil, right=soil, roll=st.floats(-0.1, 0.1),
       drafts=st.tuples(st.floats(0.0, 0.6), st.floats(0.0, 0.6)),
       offset=st.floats(-0.4, 0.4))
def test_longitudinal_slip_monotonic_in_draft(kind, left, right, roll, drafts, offset):
    left = left[:2] + (max(left[2], 0.05),) + left[3:]
    right = right[:2] + (max(right[2], 0.05),) + right[3:]
    params = params_from(kind, left, right, roll)
    g = params.tractor.weight
    low, high = sorted(drafts)
    assume(high - low > 0.01)
    a = solve(params, HitchLoad((-low * g, 0.0), (-1.5, offset)))
    b = solve(params, HitchLoad((-high * g, 0.0), (-1.5, offset)))
    assume(b.success)
    assert a.status == 'ok', a.message    # a smaller draft than a feasible one is feasible
    assert b.longitudinal_slip > a.longitudinal_slip


@SETTINGS
@given(kind=kind, one=soil, draft=st.floats(0.0, 0.4), y_k=st.floats(-0.6, 0.6),
       torque=st.floats(-0.3, 0.3), x_k=st.floats(-3.0, 1.0))
def test_curvature_sign_follows_yaw_moment(kind, one, draft, y_k, torque, x_k):
    # symmetric tractor, no lateral force: the turn follows M_K = -y_K F_x + T_z
    one = one[:2] + (max(one[2], 0.05),) + one[3:]
    params = params_from(kind, one)
    g = params.tractor.weight
    load = HitchLoad((-draft * g, 0.0), (x_k, y_k), torque * g)
    moment = load.moment_about_c
    assume(abs(moment) > 1e-3 * g)
    state = solve(params, load)
    assume(state.success)
    assert np.sign(state.curvature) == np.sign(moment)


@SETTINGS
@given(kind=kind, left=soil_any_f, right=soil_any_f, roll=st.floats(-0.1, 0.1),
       push_by_rolling=st.booleans(), lateral=st.floats(-0.05, 0.05),
       torque=st.one_of(st.just(0.0), st.floats(-0.05, 0.05)))
def test_ok_state_is_finite(kind, left, right, roll, push_by_rolling, lateral, torque):
    # a state reported 'ok' carries finite numbers (docs/model.md §5, SlipState docstring)
    params = params_from(kind, left, right, roll)
    g = params.tractor.weight
    patches = build_patches(params)
    fx = float(np.sum(patches.rolling_resistance * patches.normal_load)) if push_by_rolling \
        else -0.1 * g
    state = solve(params, HitchLoad((fx, lateral * g), (-1.0, 0.0), torque * g))
    if state.success:
        values = (state.longitudinal_slip, state.lateral_slip, state.yaw_rate_per_speed,
                  state.solver.residual_norm, state.friction_utilisation)
        assert all(math.isfinite(v) for v in values), state
        assert state.solver.residual_norm < 1e-8
    else:
        assert math.isnan(state.longitudinal_slip)
