"""The quasi-static equilibrium (docs/model.md §5, §8, §11 rows 5-7, 11); the solver's status."""
import dataclasses
import math

import numpy as np
import pytest

from plow_slip_ros.model import HitchLoad, Quadrature, SlipModel, SlipState, solve
from plow_slip_ros.model.contact import ContactModel, build_patches
from plow_slip_ros.model.limits import LimitAnalysis, hodograph

KINDS = ['tracked', 'wheeled']
PLOW_FORCES = [8000.0, 15000.0, 22000.0]   # [N] the paper's plow resultant P


def _equation_residual(params, load, state):
    """Sum of forces and moment about C from the contact model (docs/model.md §5) [N]."""
    contact = ContactModel(build_patches(params))
    eps = state.track_speed_ratio + state.differential_ratio
    steer = state.steering_angle
    fr = contact.evaluate(state.longitudinal_slip, state.lateral_slip,
                          state.yaw_rate_per_speed, steer, -eps, eps)
    rx, ry, rm = contact.rolling_resistance(steer)
    return np.array([fr.force_x + rx + load.force[0], fr.force_y + ry + load.force[1],
                     fr.moment + rm + load.moment_about_c])


def _assert_nan_state(state):
    for value in (state.longitudinal_slip, state.lateral_slip, state.yaw_rate_per_speed,
                  state.curvature, state.friction_utilisation, state.radius):
        assert math.isnan(value)
    assert state.pole is None
    assert not state.success
    assert state.message


# -- the solution is an equilibrium -----------------------------------------------------------
@pytest.mark.parametrize('kind', KINDS)
@pytest.mark.parametrize('plow_force', PLOW_FORCES)
def test_solution_satisfies_the_equations(request, kind, plow_force):
    params = request.getfixturevalue(kind)
    load = HitchLoad.plow(params, plow_force)
    state = solve(params, load)
    assert state.status == 'ok', state.message
    g = params.tractor.weight
    res = _equation_residual(params, load, state)
    assert np.all(np.abs(res[:2]) < 1e-7 * g) and abs(res[2]) < 1e-7 * g * 2.0
    assert state.solver.residual_norm < 1e-8
    assert 0.0 < state.friction_utilisation < 1.0
    assert state.traction_margin == pytest.approx(1.0 - state.friction_utilisation)
    assert 0.0 < state.longitudinal_slip < 1.0            # traction
    assert state.curvature < 0.0                          # plow on the right: turns right
    patches = build_patches(params)
    left = patches.side_sign > 0
    assert state.side_loads['left'] == pytest.approx(patches.normal_load[left].sum())
    assert state.side_loads['right'] == pytest.approx(patches.normal_load[~left].sum())


@pytest.mark.parametrize('kind', KINDS)
def test_derived_outputs(request, kind):
    params = request.getfixturevalue(kind)
    s = solve(params, HitchLoad.plow(params, 15000.0))
    d, nu, k = s.longitudinal_slip, s.lateral_slip, s.yaw_rate_per_speed
    assert s.curvature == pytest.approx(k / math.hypot(1 - d, nu), rel=1e-14)
    assert s.radius == pytest.approx(1.0 / s.curvature, rel=1e-14)
    assert s.drift_angle == pytest.approx(math.atan2(nu, 1 - d), abs=1e-15)
    assert s.pole == pytest.approx((-nu / k, -d / k), rel=1e-14)


def test_straight_state_radius_is_infinite(symmetric_tracked):
    s = solve(symmetric_tracked, HitchLoad((-10000.0, 0.0), (-1.6, 0.0)))
    assert s.success and abs(s.yaw_rate_per_speed) < 1e-15
    assert abs(s.radius) > 1e12
    straight = dataclasses.replace(s, yaw_rate_per_speed=0.0)
    assert straight.radius == math.inf and straight.pole is None


# -- row 5: symmetric tractor, central draft ----------------------------------------------------
@pytest.mark.parametrize('kind', KINDS)
@pytest.mark.parametrize('draft_over_weight', [0.05, 0.2, 0.4, 0.6])
@pytest.mark.parametrize('x_k', [-2.5, -1.2, 0.0, 1.0])
def test_row5_symmetric_straight_draft(request, kind, draft_over_weight, x_k):
    params = request.getfixturevalue(f'symmetric_{kind}')
    soil = params.soil_left
    g = params.tractor.weight
    draft = draft_over_weight * g
    ratio = (draft / g + soil.rolling_resistance) / soil.mu_x
    if ratio >= 1.0:
        pytest.skip('beyond the friction limit')
    state = solve(params, HitchLoad((-draft, 0.0), (x_k, 0.0)))   # cold start
    assert state.status == 'ok', state.message
    assert state.longitudinal_slip == pytest.approx(soil.lambda_x * math.atanh(ratio),
                                                    rel=1e-7)
    assert abs(state.lateral_slip) < 1e-9
    assert abs(state.yaw_rate_per_speed) < 1e-9


# -- row 6: limit shear force along a line through C -------------------------------------------
@pytest.mark.parametrize('kind', KINDS)
def test_row6_limit_shear_force_through_c(request, kind):
    params = request.getfixturevalue(f'symmetric_{kind}')
    g = params.tractor.weight
    want = g * (params.soil_left.mu_x - params.soil_left.rolling_resistance)
    analysis = LimitAnalysis(params)
    assert analysis.translational_limit == pytest.approx(want, rel=1e-12)
    for x_k in (-1.5, 0.0):   # straight back along the x axis: the line passes through C
        limit, _ = analysis.limit_load((x_k, 0.0), math.pi)
        assert limit.success
        assert limit.p_max == pytest.approx(want, rel=1e-6)
    # every other line gives a smaller P_max (docs/model.md §6)
    for point, theta in (((-1.5, 0.4), math.pi), ((-1.5, -0.3), math.pi),
                         ((-1.5, 0.0), math.pi + 0.3)):
        limit, _ = analysis.limit_load(point, theta)
        assert limit.success and limit.p_max < want


def test_row6_anisotropy_lowers_the_hodograph(symmetric_tracked):
    iso = symmetric_tracked.replace(**{'soil.left.mu_y': 0.8, 'soil.right.mu_y': 0.8})
    aniso = symmetric_tracked.replace(**{'soil.left.mu_y': 0.5, 'soil.right.mu_y': 0.5})
    a = hodograph(iso, (-1.6, 0.0), directions=12)
    b = hodograph(aniso, (-1.6, 0.0), directions=12)
    ok = np.isfinite(a.p_max) & np.isfinite(b.p_max)
    assert ok.sum() >= 10
    assert np.all(b.p_max[ok] <= a.p_max[ok] * (1 + 1e-9))
    assert np.mean(b.p_max[ok]) < np.mean(a.p_max[ok])


@pytest.mark.parametrize('kind', KINDS)
def test_row6_equilibrium_limit_of_a_central_draft(request, kind):
    # the largest central draft is G (mu_mx - f) (docs/model.md §6 first bullet, via the solver)
    params = request.getfixturevalue(f'symmetric_{kind}')
    g = params.tractor.weight
    limit = g * (params.soil_left.mu_x - params.soil_left.rolling_resistance)
    below = solve(params, HitchLoad((-0.99 * limit, 0.0), (-1.0, 0.0)))
    assert below.status == 'ok', below.message
    above = solve(params, HitchLoad((-1.01 * limit, 0.0), (-1.0, 0.0)))
    assert above.status == 'limit_exceeded', above.message
    _assert_nan_state(above)


# -- status ------------------------------------------------------------------------------------
@pytest.mark.parametrize('kind', KINDS)
@pytest.mark.parametrize('which', ['draft', 'push', 'lateral', 'diagonal'])
def test_force_beyond_friction_is_limit_exceeded(request, kind, which):
    params = request.getfixturevalue(kind)
    g = params.tractor.weight
    patches = build_patches(params)
    mu_n = float(np.sum(np.maximum(patches.mu_x, patches.mu_y) * patches.normal_load))
    f_n = float(np.sum(patches.rolling_resistance * patches.normal_load))
    mu_y_n = float(np.sum(patches.mu_y * patches.normal_load))
    force = {'draft': (-(mu_n - f_n) * 1.05, 0.0), 'push': (1.5 * mu_n, 0.0),
             'lateral': (0.0, 1.1 * mu_y_n), 'diagonal': (-0.8 * g, -0.8 * g)}[which]
    state = solve(params, HitchLoad(force, (-1.0, 0.0)))
    assert state.status == 'limit_exceeded', state.message
    _assert_nan_state(state)


@pytest.mark.parametrize('kind', KINDS)
@pytest.mark.parametrize('factor', [1.05, 1.5, 3.0])
def test_yaw_torque_beyond_friction_is_limit_exceeded(request, kind, factor):
    # |M_friction| <= sum_i max(mu) N_i r_i with r_i the farthest corner of patch i from C,
    # and the rolling resistance of a symmetric tractor has no moment: no equilibrium exists
    params = request.getfixturevalue(f'symmetric_{kind}')
    p = build_patches(params)
    r_far = np.hypot(np.abs(p.center_x) + p.half_length, np.abs(p.center_y) + p.half_width)
    bound = float(np.sum(np.maximum(p.mu_x, p.mu_y) * p.normal_load * r_far))
    state = solve(params, HitchLoad((0.0, 0.0), (0.0, 0.0), factor * bound))
    assert state.status == 'limit_exceeded', state.message
    _assert_nan_state(state)


@pytest.mark.parametrize('kind', KINDS)
def test_cold_start_exactly_straight_symmetric(request, kind):
    params = request.getfixturevalue(f'symmetric_{kind}')
    for load in (HitchLoad((0.0, 0.0)), HitchLoad((-12000.0, 0.0), (-1.5, 0.0)),
                 HitchLoad((3000.0, 0.0), (2.0, 0.0))):
        state = solve(params, load)
        assert state.status == 'ok', state.message
        assert state.yaw_rate_per_speed == pytest.approx(0.0, abs=1e-12)
        assert state.lateral_slip == pytest.approx(0.0, abs=1e-12)


def test_no_load_still_rolls(symmetric_wheeled):
    # no hitch load: the friction only carries the rolling resistance, delta > 0 small
    soil = symmetric_wheeled.soil_left
    state = solve(symmetric_wheeled, HitchLoad((0.0, 0.0)))
    want = soil.lambda_x * math.atanh(soil.rolling_resistance / soil.mu_x)
    assert state.longitudinal_slip == pytest.approx(want, rel=1e-7)


def test_different_rolling_resistance_turns_without_plow(symmetric_wheeled):
    # docs/model.md §4: different f on the two sides turns the tractor even with no plow load
    params = symmetric_wheeled.replace(**{'soil.right.rolling_resistance': 0.14})
    state = solve(params, HitchLoad((0.0, 0.0)))
    assert state.success and state.curvature < 0.0     # the right side drags: turns right
    assert solve(params.replace(**{'soil.left.rolling_resistance': 0.14}),
                 HitchLoad((0.0, 0.0))).curvature == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize('kind', KINDS)
def test_warm_start_needs_few_evaluations(request, kind):
    params = request.getfixturevalue(kind)
    cold = solve(params, HitchLoad.plow(params, 15000.0))
    assert cold.success
    same = solve(params, HitchLoad.plow(params, 15000.0), guess=cold)
    assert same.success and same.solver.nfev <= 2
    state = cold
    for p in np.linspace(15100.0, 16000.0, 10):
        load = HitchLoad.plow(params, float(p))
        state = solve(params, load, guess=state)
        assert state.success and state.solver.nfev <= 6, state.solver.nfev
        ref = solve(params, load)
        assert state.curvature == pytest.approx(ref.curvature, rel=1e-7)
        assert state.longitudinal_slip == pytest.approx(ref.longitudinal_slip, rel=1e-7)
    assert state.solver.nfev < cold.solver.nfev


def test_warm_start_from_failed_state_is_a_cold_start(tracked):
    failed = solve(tracked, HitchLoad((-1e6, 0.0)))
    assert failed.status == 'limit_exceeded'
    state = solve(tracked, HitchLoad.plow(tracked, 15000.0), guess=failed)
    assert state.success


def test_unknown_keyword_rejected(tracked):
    with pytest.raises(TypeError):
        solve(tracked, HitchLoad((0.0, 0.0)), quadrature_points=3)
    with pytest.raises(TypeError):
        solve(tracked, HitchLoad((0.0, 0.0)), None, True)   # feedforward is keyword-only


# -- quadrature convergence ----------------------------------------------------------------------
@pytest.mark.parametrize('kind', KINDS)
@pytest.mark.parametrize('plow_force', PLOW_FORCES)
def test_refined_quadrature_agrees(request, kind, plow_force):
    params = request.getfixturevalue(kind)
    load = HitchLoad.plow(params, plow_force)
    base = solve(params, load)
    fine = solve(params, load, quadrature=Quadrature().refined(4))
    assert base.success and fine.success
    assert fine.longitudinal_slip == pytest.approx(base.longitudinal_slip, rel=1e-4)
    assert fine.curvature == pytest.approx(base.curvature, rel=1e-4)
    assert fine.lateral_slip == pytest.approx(base.lateral_slip,
                                              abs=1e-4 * abs(base.longitudinal_slip))


# -- row 7: mirror symmetry ----------------------------------------------------------------------
@pytest.mark.parametrize('kind', KINDS)
@pytest.mark.parametrize('load', [HitchLoad((-15000.0, 800.0), (-2.0, -0.3), 120.0),
                                  HitchLoad((-9000.0, -1500.0), (-2.6, 0.4), -300.0),
                                  HitchLoad((-4000.0, 0.0), (0.0, 0.0), 2000.0)])
def test_row7_mirror(request, mirror, kind, load):
    params = request.getfixturevalue(kind)
    a = solve(params, load)
    params_m, load_m = mirror(params, load)
    b = solve(params_m, load_m)
    assert a.success and b.success
    assert b.longitudinal_slip == pytest.approx(a.longitudinal_slip, rel=1e-9, abs=1e-14)
    assert b.lateral_slip == pytest.approx(-a.lateral_slip, rel=1e-9, abs=1e-14)
    assert b.curvature == pytest.approx(-a.curvature, rel=1e-9, abs=1e-14)
    assert b.side_loads['left'] == pytest.approx(a.side_loads['right'], rel=1e-12)


@pytest.mark.parametrize('kind', KINDS)
def test_row7_mirror_plow_load(request, mirror, kind):
    params = request.getfixturevalue(kind).replace(**{'plow.landside_force': 400.0})
    a = solve(params, HitchLoad.plow(params, 15000.0))
    params_m = mirror(params)
    load_m = HitchLoad.plow(params_m, 15000.0)
    load = HitchLoad.plow(params, 15000.0)
    assert load_m.force == pytest.approx((load.force[0], -load.force[1]))
    assert load_m.point == pytest.approx((load.point[0], -load.point[1]))
    b = solve(params_m, load_m)
    assert b.longitudinal_slip == pytest.approx(a.longitudinal_slip, rel=1e-9)
    assert b.lateral_slip == pytest.approx(-a.lateral_slip, rel=1e-9, abs=1e-14)
    assert b.curvature == pytest.approx(-a.curvature, rel=1e-9)


# -- row 11: exact feed-forward ------------------------------------------------------------------
@pytest.mark.parametrize('kind', KINDS)
@pytest.mark.parametrize('plow_force', [10000.0, 15000.0])
def test_row11_feedforward_applied_gives_straight_motion(request, kind, plow_force):
    params = request.getfixturevalue(kind)
    load = HitchLoad.plow(params, plow_force)
    uncontrolled = solve(params, load)
    ff = solve(params, load, feedforward=True)
    assert ff.status == 'ok', ff.message
    assert ff.yaw_rate_per_speed == 0.0
    if kind == 'wheeled':
        # the correction steers against the uncontrolled (right) turn: delta_s > 0 (left)
        assert ff.steering_angle > 0.0 and ff.track_speed_ratio == 0.0
        first_order = -math.atan(params.wheels.wheelbase * uncontrolled.curvature)
        assert ff.steering_angle == pytest.approx(first_order, rel=0.5)
    else:
        assert ff.track_speed_ratio > 0.0 and ff.steering_angle == 0.0
    applied = params.replace(**{'control.steering_angle': ff.steering_angle,
                                'control.track_speed_ratio': ff.track_speed_ratio})
    state = solve(applied, load)
    assert state.status == 'ok', state.message
    assert abs(state.yaw_rate_per_speed) < 1e-7
    assert state.longitudinal_slip == pytest.approx(ff.longitudinal_slip, rel=1e-6)
    assert state.lateral_slip == pytest.approx(ff.lateral_slip, abs=1e-7)
    res = _equation_residual(applied, load, state)
    assert np.all(np.abs(res) < 1e-6 * params.tractor.weight)


# -- open differential (docs/model.md §9) ---------------------------------------------------------
@pytest.mark.parametrize('kind', KINDS)
def test_open_differential_equal_drive_forces(request, kind):
    params = request.getfixturevalue(kind).replace(**{'tractor.drive': 'open_differential'})
    load = HitchLoad.plow(params, 12000.0)
    state = solve(params, load)
    assert state.status == 'ok', state.message
    model = SlipModel(params)
    eps = state.track_speed_ratio + state.differential_ratio
    fr = model.contact.evaluate(state.longitudinal_slip, state.lateral_slip,
                                state.yaw_rate_per_speed, state.steering_angle, -eps, eps)
    left = model.patches.side_sign > 0
    assert fr.patch_f_long[left].sum() == pytest.approx(fr.patch_f_long[~left].sum(),
                                                        rel=1e-6)
    assert np.all(np.abs(_equation_residual(params, load, state))
                  < 1e-6 * params.tractor.weight)


def test_slip_state_is_frozen(tracked):
    state = solve(tracked, HitchLoad.plow(tracked, 15000.0))
    assert isinstance(state, SlipState)
    with pytest.raises(AttributeError):
        state.status = 'ok'


# -- zero friction demand: the slip field at rest -------------------------------------------------
@pytest.mark.parametrize('kind', KINDS)
def test_hitch_force_equal_to_rolling_resistance(request, kind):
    # F_x,hitch = +sum f_i N_i at C and nothing else: friction must give zero force and
    # moment, whose only solution is sigma = 0 everywhere: delta = nu = k = 0 (docs/model.md §5)
    params = request.getfixturevalue(f'symmetric_{kind}')
    patches = build_patches(params)
    push = float(np.sum(patches.rolling_resistance * patches.normal_load))
    state = solve(params, HitchLoad((push, 0.0), (0.0, 0.0)))
    assert state.status == 'ok', state.message
    assert state.longitudinal_slip == pytest.approx(0.0, abs=1e-9)
    assert state.lateral_slip == pytest.approx(0.0, abs=1e-9)
    assert state.yaw_rate_per_speed == pytest.approx(0.0, abs=1e-9)
    assert math.isfinite(state.solver.residual_norm)


@pytest.mark.parametrize('kind', KINDS)
@pytest.mark.parametrize('case', ['push_and_torque', 'no_rolling_torque', 'no_rolling_lateral',
                                  'no_rolling_no_load'])
def test_ok_state_is_never_nan(request, kind, case):
    # 'ok' must come with finite numbers that satisfy the equations; NaN only with a failure
    params = request.getfixturevalue(f'symmetric_{kind}')
    if case.startswith('no_rolling'):
        params = params.replace(**{'soil.left.rolling_resistance': 0.0,
                                   'soil.right.rolling_resistance': 0.0})
    patches = build_patches(params)
    push = float(np.sum(patches.rolling_resistance * patches.normal_load))
    load = {'push_and_torque': HitchLoad((push, 0.0), (0.0, 0.0), 500.0),
            'no_rolling_torque': HitchLoad((0.0, 0.0), (0.0, 0.0), 1000.0),
            'no_rolling_lateral': HitchLoad((0.0, 500.0), (-1.0, 0.0)),
            'no_rolling_no_load': HitchLoad((0.0, 0.0))}[case]
    state = solve(params, load)
    if state.success:
        for value in (state.longitudinal_slip, state.lateral_slip, state.yaw_rate_per_speed,
                      state.solver.residual_norm):
            assert math.isfinite(value), state
        assert np.all(np.abs(_equation_residual(params, load, state))
                      < 1e-6 * params.tractor.weight)
    else:
        _assert_nan_state(state)
    assert state.success      # a small load well inside friction has an equilibrium


@pytest.mark.parametrize('kind', ['symmetric_tracked', 'symmetric_wheeled'])
def test_open_differential_symmetric_limit(request, kind):
    """Symmetric tractor, central draft: the open differential is the locked drive, eps_d = 0;
    with an offset draft the sides' speeds differ and the yaw is not the locked one's."""
    locked = request.getfixturevalue(kind)
    open_diff = locked.replace(**{'tractor.drive': 'open_differential'})
    central = HitchLoad((-10000.0, 0.0), (-1.5, 0.0))
    a, b = solve(locked, central), solve(open_diff, central)
    assert a.success and b.success
    assert b.differential_ratio == pytest.approx(0.0, abs=1e-9)
    assert b.longitudinal_slip == pytest.approx(a.longitudinal_slip, rel=1e-8)
    assert b.yaw_rate_per_speed == pytest.approx(0.0, abs=1e-9)
    offset = HitchLoad((-10000.0, 0.0), (-1.5, -0.3))
    c, d = solve(locked, offset), solve(open_diff, offset)
    assert c.success and d.success and abs(d.differential_ratio) > 1e-4
    assert d.yaw_rate_per_speed != pytest.approx(c.yaw_rate_per_speed, rel=1e-3)


# -- re-entrancy: one model shared by interleaved solves (model_for caches instances) -----------
class _Interleaving(SlipModel):
    """A model that, inside each friction evaluation of a solve, runs another solve with
    another control on itself: a second user of the shared instance cutting in. The numpy
    reference kernels: the compiled solve calls no Python ``friction`` to cut into (its
    kernels are pure functions of their arguments)."""

    def __init__(self, params, load, other):
        super().__init__(params, kernels='reference')
        self.load, self.other, self.inner = load, other, []
        self._inside = False

    def friction(self, values, **kwargs):
        if not self._inside:
            self._inside = True
            try:
                self.inner.append(self.solve(self.load, **self.gear.solve_kwargs(self.other)))
            finally:
                self._inside = False
        return super().friction(values, **kwargs)


def _same_state(a, b):
    assert a.status == b.status == 'ok', (a.message, b.message)
    for name in ('longitudinal_slip', 'lateral_slip', 'yaw_rate_per_speed', 'steering_angle',
                 'track_speed_ratio', 'differential_ratio', 'friction_utilisation'):
        assert getattr(a, name) == getattr(b, name), name
    assert a.solver == b.solver     # unknowns, nfev, iterations and the residual, too


@pytest.mark.parametrize('kind', KINDS)
@pytest.mark.parametrize('feedforward', [False, True])
def test_interleaved_solves_on_one_instance_match_separate_instances(request, kind, feedforward):
    params = request.getfixturevalue(kind)
    load = HitchLoad.plow(params, 14000.0)
    mine, other = {'wheeled': (0.12, -0.1), 'tracked': (0.04, -0.03)}[kind]
    shared = _Interleaving(params, load, other)
    gear = shared.gear
    state = shared.solve(load, feedforward=feedforward, **gear.solve_kwargs(mine))
    assert len(shared.inner) > 3
    _same_state(state, SlipModel(params, kernels='reference').solve(
        load, feedforward=feedforward, **gear.solve_kwargs(mine)))
    alone = SlipModel(params, kernels='reference').solve(load, **gear.solve_kwargs(other))
    for inner in shared.inner:
        _same_state(inner, alone)


@pytest.mark.parametrize('kind', KINDS)
def test_threads_sharing_a_cached_model_match_separate_instances(request, kind):
    import sys
    import threading
    params = request.getfixturevalue(kind)
    gear = SlipModel(params).gear
    loads = [HitchLoad.plow(params, p) for p in (9000.0, 12000.0, 15000.0)]
    controls = {'wheeled': (-0.15, 0.0, 0.2), 'tracked': (-0.05, 0.0, 0.06)}[kind]
    want = {(i, c): SlipModel(params).solve(ld, **gear.solve_kwargs(c))
            for i, ld in enumerate(loads) for c in controls}
    shared = SlipModel(params)
    got, errors = {}, []

    def run(c):
        try:
            for _ in range(3):
                for i, ld in enumerate(loads):
                    got.setdefault((i, c), []).append(shared.solve(ld, **gear.solve_kwargs(c)))
        except Exception as err:   # noqa: BLE001 - reported below
            errors.append(err)
    interval = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)    # switch threads as often as possible
    try:
        threads = [threading.Thread(target=run, args=(c,)) for c in controls]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    finally:
        sys.setswitchinterval(interval)
    assert not errors
    for key, states in got.items():
        for state in states:
            _same_state(state, want[key])


# -- sensitivity to the bias (docs/model.md §10): implicit function theorem vs finite differences -
@pytest.mark.parametrize('kind', KINDS)
@pytest.mark.parametrize('drive', ['locked', 'open_differential'])
def test_bias_sensitivity_matches_finite_differences(request, kind, drive):
    params = request.getfixturevalue(kind).replace(**{'tractor.drive': drive})
    model = SlipModel(params)
    g = params.tractor.weight
    load = HitchLoad.plow(params, 12000.0)
    bias = (0.0, 0.01 * g, -0.02 * g)
    state = model.solve(load, bias=bias, tol=1e-14)
    h = model.bias_sensitivity(state, refresh=True)
    assert h.shape == (2, 2)
    fd = np.empty((2, 2))
    for j, step in enumerate((1e-4 * g, 1e-4 * g * model.length_scale)):
        z = []
        for sign in (1.0, -1.0):
            b = list(bias)
            b[j + 1] += sign * step
            s = model.solve(load, bias=tuple(b), tol=1e-14)
            assert s.success
            z.append(np.array([s.curvature, s.drift_angle]))
        fd[:, j] = (z[0] - z[1]) / (2 * step)
    # each entry to 1e-5; with an open differential the Jacobian is a forward difference,
    # so to 1e-5 of its column's largest entry
    scale = np.abs(h) if drive == 'locked' else np.abs(h).max(axis=0)
    assert np.all(np.abs(fd - h) <= 1e-5 * scale), (h, fd)
    # a push to the left at C drifts the tractor left; a moment to the left turns it left
    assert h[1, 0] > 0.0 and h[0, 1] > 0.0
    # the stored Jacobian (what the estimator uses, no evaluation) may be an earlier
    # iterate's: the sensitivity is then close, not exact
    stored = model.bias_sensitivity(state)
    assert np.all(np.abs(stored - h) <= 0.05 * np.abs(h).max()), (stored, h)


def test_bias_sensitivity_needs_a_solved_equilibrium(wheeled):
    model = SlipModel(wheeled)
    load = HitchLoad.plow(wheeled, 12000.0)
    assert model.bias_sensitivity(model.solve(load, feedforward=True)) is None
    failed = model.solve(HitchLoad((-10 * wheeled.tractor.weight, 0.0)))
    assert not failed.success and model.bias_sensitivity(failed) is None
    state = model.solve(load)
    assert model.bias_sensitivity(dataclasses.replace(state, solver=None)) is None
