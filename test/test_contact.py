"""Quadrature, normal loads and the friction law against closed forms (docs/model.md §3-4, §11).

The strip checks (rows 2-4) use one patch along x at C, placed under a pole O = (x_O, y_O) with
yaw rate k > 0 through delta = -k y_O, nu = -k x_O (docs/model.md §2: O = (-nu/k, -delta/k)).
"""
import math

import numpy as np
import pytest

from plow_slip_ros.model import Quadrature
from plow_slip_ros.model.contact import (ContactModel, Patches, build_patches, gauss_legendre,
                                         side_normal_loads)

RNG_SEED = 20210456  # FME Transactions 49 (2021) 456


# -- row 1: Gauss-Legendre -------------------------------------------------------------------
def _exact_integral(coeffs):
    """Integral over [-1, 1] of sum c_j t^j."""
    return sum(c * (1 - (-1) ** (j + 1)) / (j + 1) for j, c in enumerate(coeffs))


@pytest.mark.parametrize('n', [1, 2, 3, 4, 5, 8, 12, 16])
def test_gauss_legendre_exact_to_degree_2n_minus_1(n):
    rng = np.random.default_rng(RNG_SEED + n)
    t, w = gauss_legendre(n)
    assert len(t) == len(w) == n
    assert np.all(np.diff(t) > 0) and np.all(np.abs(t) < 1) and np.all(w > 0)
    assert w.sum() == pytest.approx(2.0, rel=1e-14)
    for _ in range(5):
        coeffs = rng.uniform(-1.0, 1.0, 2 * n)            # degree 2n - 1
        got = float(np.dot(w, np.polynomial.polynomial.polyval(t, coeffs)))
        assert got == pytest.approx(_exact_integral(coeffs), abs=1e-13 * np.abs(coeffs).sum())


@pytest.mark.parametrize('n', [1, 2, 3, 4, 8])
def test_gauss_legendre_not_exact_at_degree_2n(n):
    t, w = gauss_legendre(n)
    # the error of the n-point rule on t^(2n) is 2^(2n+1) (n!)^4 / ((2n+1) ((2n)!)^3) (2n)!
    exact = 2.0 / (2 * n + 1)
    got = float(np.dot(w, t ** (2 * n)))
    err = (2 ** (2 * n + 1) * math.factorial(n) ** 4
           / ((2 * n + 1) * math.factorial(2 * n) ** 2))
    assert exact - got == pytest.approx(err, rel=1e-9)
    assert abs(exact - got) > 1e-6


# -- rows 2-4: the uniformly loaded strip ------------------------------------------------------
def strip(mu=0.5, normal=1000.0, length=2.0, width=1e-4, lam=0.0, mu_y=None, x=0.0, y=0.0):
    """One patch of length L along x, centred at (x, y)."""
    def a(v):
        return np.array([float(v)])
    return Patches(center_x=a(x), center_y=a(y), half_length=a(length / 2),
                   half_width=a(width / 2), normal_load=a(normal),
                   pressure=a(normal / (length * width)), mu_x=a(mu),
                   mu_y=a(mu if mu_y is None else mu_y), lambda_x=a(lam), lambda_y=a(lam),
                   rolling_resistance=a(0.0), side_sign=a(1.0), steered=np.array([False]),
                   names=('strip',))


def strip_closed_form(mu, normal, length, x_p, d):
    """docs/model.md §11 row 2: (F_x, F_y, moment about the pole) for omega > 0, d != 0."""
    u1, u2 = -length / 2 - x_p, length / 2 - x_p

    def r(u):
        return math.hypot(u, d)

    def ash(u):
        return math.asinh(u / abs(d))
    fx = -mu * normal / length * d * (ash(u2) - ash(u1))
    fy = -mu * normal / length * (r(u2) - r(u1))
    upper = u2 * r(u2) + d * d * ash(u2)
    lower = u1 * r(u1) + d * d * ash(u1)
    m = -(mu * normal / (2 * length)) * (upper - lower)
    return fx, fy, m


def about_pole(result, x_o, y_o):
    """(F_x, F_y, moment about O) from a FrictionResult (its moment is about C)."""
    m_o = result.moment - (x_o * result.force_y - y_o * result.force_x)
    return result.force_x, result.force_y, m_o


def at_pole(model, x_o, y_o, k=0.7):
    return model.evaluate(-k * y_o, -k * x_o, k)


def test_row3_published_numbers_of_the_closed_form():
    # docs/model.md §11 row 3, printed to 3 decimals
    fx, fy, m = strip_closed_form(0.5, 1000.0, 2.0, 0.3, 0.4)
    assert fx == pytest.approx(-322.057, abs=6e-4)
    assert fy == pytest.approx(138.480, abs=6e-4)
    assert m == pytest.approx(-355.980, abs=6e-4)


@pytest.mark.parametrize('quadrature', [Quadrature(line_contact=True), Quadrature(),
                                        Quadrature(16, 2, True)])
@pytest.mark.parametrize('k', [0.05, 0.7, 12.0])
def test_row3_strip_quadrature(quadrature, k):
    model = ContactModel(strip(), quadrature)
    got = about_pole(at_pole(model, 0.3, 0.4, k), 0.3, 0.4)
    assert got == pytest.approx((-322.057, 138.480, -355.980), abs=2e-3)


@pytest.mark.parametrize('x_o, y_o', [
    (0.3, 0.4), (-0.8, 0.25), (0.95, -0.3), (0.0, 1.0), (-0.5, -2.0),    # pole over the strip
    (3.0, 0.4), (-2.5, -0.7), (1.5, 0.05), (-10.0, 3.0), (1.0, 0.5),     # outside and at its end
])
@pytest.mark.parametrize('line_contact', [True, False])
def test_row2_strip_closed_form(x_o, y_o, line_contact):
    mu, normal, length = 0.6, 2500.0, 1.8
    want = strip_closed_form(mu, normal, length, x_o, y_o)
    scale = mu * normal * max(1.0, length)
    # the default rule (8 points a half) to 1e-4 mu N L; 4x refined to round-off level
    for quadrature, tol in ((Quadrature(line_contact=line_contact), 1e-4),
                            (Quadrature(line_contact=line_contact).refined(4), 1e-8)):
        model = ContactModel(strip(mu, normal, length), quadrature)
        got = about_pole(at_pole(model, x_o, y_o), x_o, y_o)
        assert got == pytest.approx(want, abs=tol * scale), quadrature


def test_row2_strip_off_centre_and_clockwise():
    # the strip centred at (x_c, y_c); omega < 0 reverses every force
    mu, normal, length, xc, yc = 0.5, 1000.0, 2.0, 0.4, -0.7
    model = ContactModel(strip(mu, normal, length, x=xc, y=yc), Quadrature(line_contact=True))
    x_o, y_o = 0.9, 0.1
    fx, fy, m_o = strip_closed_form(mu, normal, length, x_o - xc, y_o - yc)
    for k, sign in ((0.9, 1.0), (-0.9, -1.0)):
        got = about_pole(at_pole(model, x_o, y_o, k), x_o, y_o)
        assert got == pytest.approx((sign * fx, sign * fy, sign * m_o), abs=1e-6 * mu * normal)


@pytest.mark.parametrize('mu, normal, length', [(0.5, 1000.0, 2.0), (0.8, 32000.0, 1.75)])
@pytest.mark.parametrize('line_contact', [True, False])
def test_row4_pole_at_strip_centre(mu, normal, length, line_contact):
    model = ContactModel(strip(mu, normal, length), Quadrature(line_contact=line_contact))
    for k in (0.01, 1.0, 40.0):
        res = model.evaluate(0.0, 0.0, k)
        assert res.moment == pytest.approx(-mu * normal * length / 4, rel=1e-6)
        assert abs(res.force_x) < 1e-9 * normal and abs(res.force_y) < 1e-9 * normal
        res = model.evaluate(0.0, 0.0, -k)
        assert res.moment == pytest.approx(mu * normal * length / 4, rel=1e-6)


def test_translation_gives_full_coulomb_force_opposite_to_slip():
    # lambda = 0, k = 0: |F| = mu N along -sigma; anisotropic: (mu_x cos, mu_y sin)
    mu_x, mu_y, normal = 0.8, 0.5, 3000.0
    model = ContactModel(strip(mu_x, normal, mu_y=mu_y), Quadrature())
    for phi in np.linspace(-3.0, 3.0, 13):
        sx, sy = math.cos(phi), math.sin(phi)
        res = model.evaluate(-0.1 * sx, 0.1 * sy, 0.0)
        assert res.force_x == pytest.approx(-mu_x * normal * sx, abs=1e-9 * normal)
        assert res.force_y == pytest.approx(-mu_y * normal * sy, abs=1e-9 * normal)


def test_elastic_straight_slip_tanh_law():
    # k = nu = 0: F_x = mu N th(delta/lambda) (paper eq. 4)
    mu, lam, normal = 0.7, 0.12, 5000.0
    model = ContactModel(strip(mu, normal, lam=lam), Quadrature())
    for delta in (-0.3, -0.01, 0.02, 0.1, 0.5):
        res = model.evaluate(delta, 0.0, 0.0)
        assert res.force_x == pytest.approx(mu * normal * math.tanh(delta / lam), rel=1e-12)
        assert res.force_y == pytest.approx(0.0, abs=1e-9)


def test_coulomb_flag_is_the_rigid_plastic_limit():
    elastic = ContactModel(strip(0.6, 1000.0, lam=0.1), Quadrature(line_contact=True))
    coulomb = ContactModel(strip(0.6, 1000.0, lam=0.0), Quadrature(line_contact=True))
    a = elastic.evaluate(0.03, -0.01, 0.2, coulomb=True)
    b = coulomb.evaluate(0.03, -0.01, 0.2)
    assert (a.force_x, a.force_y, a.moment) == pytest.approx((b.force_x, b.force_y, b.moment),
                                                             rel=1e-12)
    assert a.dissipation == pytest.approx(a.dissipation_limit, rel=1e-12)


# -- row 8: caterpillar double integral vs line contact ---------------------------------------
def test_row8_caterpillar_line_contact_within_2_percent(tracked):
    from plow_slip_ros.model import HitchLoad, solve
    assert tracked.track.length / tracked.track.width >= 4.0
    for p in (10000.0, 15000.0, 25000.0):
        load = HitchLoad.plow(tracked, p)
        full = solve(tracked, load)
        line = solve(tracked, load, quadrature=Quadrature(line_contact=True))
        assert full.success and line.success
        assert line.curvature == pytest.approx(full.curvature, rel=0.02)


@pytest.mark.parametrize('ratio', [4.0, 6.0, 10.0])
def test_row8_turning_moment_line_vs_double(tracked, ratio):
    params = tracked.replace(**{'track.width': tracked.track.length / ratio})
    patches = build_patches(params)
    full = ContactModel(patches, Quadrature())
    line = ContactModel(patches, Quadrature(line_contact=True))
    for state in ((0.05, 0.0, 0.3), (0.02, 0.01, -0.05)):
        a, b = full.evaluate(*state), line.evaluate(*state)
        assert b.moment == pytest.approx(a.moment, rel=0.02)


# -- row 9: normal loads under the roll -------------------------------------------------------
def test_row9_side_normal_loads_paper_tilt(wheeled):
    alpha = math.radians(6.0)
    params = wheeled.replace(**{'tractor.cog_height': 1.0, 'tractor.gauge': 1.4,
                                'field.roll': alpha, 'field.furrow_side': 'right'})
    g = params.tractor.weight
    loads = side_normal_loads(params)
    furrow, land = loads['right'], loads['left']    # REP 103: alpha > 0 puts the right down
    # docs/model.md §4, paper 13-15 %
    assert (furrow - land) / g == pytest.approx(0.149, abs=5e-4)
    assert (furrow - land) / g == pytest.approx(2 * math.sin(alpha) / 1.4, rel=1e-12)
    assert furrow + land == pytest.approx(g * math.cos(alpha), rel=1e-12)
    mirrored = side_normal_loads(params.replace(**{'field.roll': -alpha,
                                                   'field.furrow_side': 'left'}))
    assert mirrored['left'] == pytest.approx(furrow) and mirrored['right'] == pytest.approx(land)


@pytest.mark.parametrize('kind', ['tracked', 'wheeled'])
def test_patches_carry_the_side_loads(request, kind):
    params = request.getfixturevalue(kind)
    patches = build_patches(params)
    loads = side_normal_loads(params)
    for side, sign in (('left', 1.0), ('right', -1.0)):
        on_side = patches.side_sign == sign
        assert patches.normal_load[on_side].sum() == pytest.approx(loads[side], rel=1e-12)
        assert np.all(np.sign(patches.center_y[on_side]) == sign)
    area = 4 * patches.half_length * patches.half_width
    assert patches.pressure * area == pytest.approx(patches.normal_load, rel=1e-12)


def test_wheel_patch_lengths(wheeled):
    # a_i = a_ref (N_wheel/N_ref)^p c_i (docs/model.md §4)
    patches = build_patches(wheeled)
    w = wheeled.wheels
    g = wheeled.tractor.weight
    loads = side_normal_loads(wheeled)
    for i, name in enumerate(patches.names):
        axle, side = name.split('_')
        share = w.front_load_share if axle == 'front' else 1.0 - w.front_load_share
        n_wheel = share * loads[side]
        want = (w.contact_length * (n_wheel / (share * g / 2)) ** w.contact_length_exponent
                * wheeled.soil(side).contact_length_factor)
        assert 2 * patches.half_length[i] == pytest.approx(want, rel=1e-12)
        assert patches.normal_load[i] == pytest.approx(n_wheel, rel=1e-12)
        assert patches.center_x[i] == pytest.approx(
            w.cog_to_front_axle if axle == 'front' else -w.cog_to_rear_axle)
        assert bool(patches.steered[i]) == (axle == 'front')


def test_rolling_resistance_moment(wheeled):
    # F_x = -sum f_i N_i, moment +sum y_i f_i N_i (docs/model.md §4), unsteered
    patches = build_patches(wheeled)
    fx, fy, m = ContactModel(patches).rolling_resistance()
    fn = patches.rolling_resistance * patches.normal_load
    assert fx == pytest.approx(-fn.sum())
    assert fy == pytest.approx(0.0, abs=1e-9)
    assert m == pytest.approx(np.sum(patches.center_y * fn))
    assert m < 0.0   # the furrow (right) side rolls harder: turns the tractor right


# -- analytic Jacobian vs central differences --------------------------------------------------
def _central_difference(model, x, steer, coulomb, h=1e-6):
    jac = np.zeros((3, 5))
    for i in range(5):
        xp, xm = list(x), list(x)
        xp[i] += h
        xm[i] -= h
        rp = model.evaluate(*xp[:3], steer, *xp[3:], coulomb=coulomb)
        rm = model.evaluate(*xm[:3], steer, *xm[3:], coulomb=coulomb)
        jac[:, i] = (np.array([rp.force_x, rp.force_y, rp.moment])
                     - np.array([rm.force_x, rm.force_y, rm.moment])) / (2 * h)
    return jac


STATES = [(0.05, 0.01, 0.02, 0.0, 0.0), (0.1, -0.03, -0.05, 0.01, -0.02),
          (0.05, 0.01, 0.3, 0.0, 0.0), (-0.04, 0.02, 0.01, -0.03, 0.015)]


@pytest.mark.parametrize('kind', ['tracked', 'wheeled', 'wheeled_mixed'])
@pytest.mark.parametrize('steer', [0.0, 0.12])
@pytest.mark.parametrize('coulomb', [False, True])
def test_jacobian_matches_central_differences(request, kind, steer, coulomb):
    params = request.getfixturevalue(kind.split('_')[0])
    if kind == 'wheeled_mixed':   # one side lambda_y = 0: the 'mixed' friction branch
        params = params.replace(**{'soil.left.lambda_y': 0.0})
    model = ContactModel(build_patches(params))
    for x in STATES:
        res = model.evaluate(*x[:3], steer, *x[3:], jacobian=True, coulomb=coulomb)
        assert res.jacobian.shape == (3, 5)
        want = _central_difference(model, x, steer, coulomb)
        scale = np.abs(want).max(axis=1, keepdims=True)
        ok = np.abs(res.jacobian - want) <= 1e-5 * scale + 1e-9
        assert np.all(ok), (x, res.jacobian, want)


def test_jacobian_not_requested_is_none(tracked):
    assert ContactModel(build_patches(tracked)).evaluate(0.01, 0.0, 0.0).jacobian is None


def test_patch_sums_and_dissipation(wheeled):
    model = ContactModel(build_patches(wheeled))
    res = model.evaluate(0.08, 0.02, -0.03, 0.05)
    assert res.force_x == pytest.approx(res.patch_fx.sum())
    assert res.force_y == pytest.approx(res.patch_fy.sum())
    assert res.moment == pytest.approx(res.patch_moment.sum())
    assert 0.0 < res.dissipation <= res.dissipation_limit


@pytest.mark.parametrize('steer', [0.0, 0.05, -0.3])
def test_rolling_resistance_sums_match_the_patches(steer):
    """-f_i N_i along each patch heading at its centre, summed patch by patch."""
    from plow_slip_ros.pipeline.config import load_params
    params = load_params('config/wheeled.yaml')
    patches = build_patches(params)
    cm = ContactModel(patches)
    psi = np.where(patches.steered, steer, 0.0)
    fnx = -patches.rolling_resistance * patches.normal_load * np.cos(psi)
    fny = -patches.rolling_resistance * patches.normal_load * np.sin(psi)
    m = np.sum(patches.center_x * fny - patches.center_y * fnx)
    assert cm.rolling_resistance(steer) == pytest.approx((fnx.sum(), fny.sum(), m), abs=1e-9)
