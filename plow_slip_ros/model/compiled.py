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
"""Compiled kernels of the per-cycle numerics (numba nopython, cached on disk).

The same equations as the reference code in :mod:`~plow_slip_ros.model.contact` and
:mod:`~plow_slip_ros.model.equilibrium`, written as loops over the patches and the quadrature
nodes instead of batched array products; :mod:`~plow_slip_ros.model.backend` selects one or the
other (``PLOW_SLIP_KERNELS``). The arithmetic of every node is the reference's; only the order of
the sums differs (round-off, about 1e-16 relative per sum).

Per patch i (centre (x_i, y_i), half length a_i/2, half width b_i/2, pressure q_i) and node
(xi, zeta) of its patch-frame Gauss-Legendre rule, split at the pole (docs/model.md §3)::

    s_w = (A - k zeta, B + k xi)
    A = c (1 - delta) + s nu - r + k K_x,   B = -s (1 - delta) + c nu + k K_y
    f_w = -q dA (mu_x g(s_x), mu_y g(s_y)) / |s|,   g(s) = th(|s|/lambda) s   (paper eqs. 3-7)
    (F_wx, F_wy, M_l) = sum (f_wx, f_wy, xi f_wy - zeta f_wx)
    (F_x, F_y, M_C) = sum_i (c F_wx - s F_wy, s F_wx + c F_wy, K_x F_wx + K_y F_wy + M_l)

The equilibrium kernels solve r(x) = 0, r = ((F_x + R_x + L_x)/G, (F_y + R_y + L_y)/G,
(M_C + R_M + L_M)/(G l)[, drive difference / G]) (docs/model.md §5) by the reference's damped
Newton method, chord steps and Levenberg-Marquardt fallback, branch for branch.

Caching: every kernel is compiled with ``cache=True``. Numba writes its cache next to this
file (``__pycache__``) when that folder is writable; otherwise (a read-only site-packages, a
colcon install space owned by another user) :class:`PackageCacheLocator` puts it under
``$XDG_CACHE_HOME/plow_slip_ros/numba`` (``~/.cache/...`` without XDG_CACHE_HOME); a
``NUMBA_CACHE_DIR`` set by the user takes precedence over both
(:mod:`plow_slip_ros.numba_cache`, shared with the simulator's kernels).
"""
from __future__ import annotations

import math

import numba
import numpy as np

# the cache's home, shared with sim/compiled.py (re-exported here: the model's API since issue 20)
from plow_slip_ros.numba_cache import (  # noqa: F401
    PackageCacheLocator, cache_home, register_locator)

#: Codes of the unknowns in the kernels (the solver's names, in this order).
CODES = {'delta': 0, 'nu': 1, 'k': 2, 'steer': 3, 'track': 4, 'diff': 5}
_K, _STEER, _TRACK = 2, 3, 4

#: Columns of the per-patch data array (see :func:`patch_data`).
(_CX, _CY, _HL, _HW, _Q, _MUX, _MUY, _LAMX, _LAMY, _LINVX, _LINVY, _LEFT,
 _STEERED) = range(13)
_TINY = 1e-24   # as in contact.py: keeps 1/|s|^3 finite where every slip is zero

register_locator()
_jit = numba.njit(cache=True, nogil=True, error_model='numpy')   # x/0 -> inf/nan, as numpy


def patch_data(cx, cy, half_length, half_width, pressure, mu_x, mu_y, lambda_x, lambda_y,
               left, steered) -> np.ndarray:
    """The per-patch columns the kernels read, one row a patch (P, 13), C-contiguous."""
    lam_x = np.asarray(lambda_x, dtype=float)
    lam_y = np.asarray(lambda_y, dtype=float)
    cols = [cx, cy, half_length, half_width, pressure, mu_x, mu_y, lam_x, lam_y,
            1.0 / np.where(lam_x > 0.0, lam_x, 1.0), 1.0 / np.where(lam_y > 0.0, lam_y, 1.0),
            np.asarray(left, dtype=float), np.asarray(steered, dtype=float)]
    return np.ascontiguousarray(np.stack([np.asarray(c, dtype=float) for c in cols], axis=1))


@_jit
def _saturate(s, lam, lam_inv, elastic, coulomb):
    """g(s) = th(|s|/lambda) s and dg/ds = th + z (1 - th^2), z = |s|/lambda (paper eq. 4).

    g = s, dg/ds = 1 for lambda = 0 or ``coulomb``; ``elastic`` (every lambda > 0) multiplies
    by 1/lambda as the reference does, otherwise it divides.
    """
    if coulomb:
        return s, 1.0
    if elastic:
        z = abs(s) * lam_inv
    elif lam <= 0.0:
        return s, 1.0
    else:
        z = abs(s) / lam
    th = _tanh(z)
    return th * s, th + z * (1.0 - th * th)


@_jit
def _tanh(z):
    """th(z) for z >= 0: (1 - e)/(1 + e), e = exp(-2 z), for z >= 0.3, else ``math.tanh``.

    The exponential form costs half of libm's tanh; from z = 0.3 on its relative error stays
    below 3e-16 (1 - e >= 0.45 carries the rounding of e).
    """
    if z < 0.3:
        return math.tanh(z)
    e = math.exp(-2.0 * z)
    return (1.0 - e) / (1.0 + e)


@_jit
def contact_eval(delta, nu, k, steer, eps_left, eps_right, jacobian, coulomb,
                 steer_derivative, pd, rule_l, rule_w, line, elastic):
    """Friction resultants of the slip field (delta, nu, k) (docs/model.md §2-3).

    ``rule_l`` / ``rule_w`` are (4, n) arrays (c_h, c_s, w_h, w_s) of the split rule
    (:meth:`ContactModel._rule <plow_slip_ros.model.contact.ContactModel>`): node
    = c_h h + c_s s, weight = w_h h + w_s s on a half length h split at s. The Jacobian T =
    d(F_wx, F_wy, M_l)/d(shift of s_w) and the lever part h of d/dk are node sums with
    du_x/ds_x = dg_x/|s| - g_x s_x/|s|^3, du_x/ds_y = -g_x s_y/|s|^3 (u = g/|s|).

    Returns:
        (body (P, 3) per-patch (F_x, F_y, M_C), f_long (P) per-patch F_wx, dissipation,
        its rigid-plastic limit, jac (3, 5) d(F_x, F_y, M_C)/d(delta, nu, k, eps_l, eps_r),
        steer_jac (3) d/d steer of the steered patches); jac and steer_jac are zero unless
        requested.
    """
    count = pd.shape[0]
    n_l = rule_l.shape[1]
    n_w = 1 if line else rule_w.shape[1]
    body = np.zeros((count, 3))
    f_long = np.zeros(count)
    jac = np.zeros((3, 5))
    steer_jac = np.zeros(3)
    diss = 0.0
    limit = 0.0
    one = 1.0 - delta
    cs = math.cos(steer)
    sn = math.sin(steer)
    for i in range(count):
        cx = pd[i, _CX]
        cy = pd[i, _CY]
        hl = pd[i, _HL]
        hw = pd[i, _HW]
        if pd[i, _STEERED] > 0.0 and steer != 0.0:
            c, s = cs, sn
        else:
            c, s = 1.0, 0.0
        kx = s * cx - c * cy
        ky = c * cx + s * cy
        r = 1.0 + (eps_left if pd[i, _LEFT] > 0.0 else eps_right)
        a = one * c + nu * s
        b = one * -s + nu * c
        a -= r
        a += k * kx
        b += k * ky
        # pole (xi, zeta) = (-B/k, A/k) inside the patch: split the rule there
        split_l = 0.0
        split_w = 0.0
        if abs(k) > 1e-12:
            if abs(b) < abs(k) * (hl * (1 - 1e-9)):
                split_l = -b / k
            if not line and abs(a) < abs(k) * (hw * (1 - 1e-9)):
                split_w = a / k
        q = pd[i, _Q]
        mux = pd[i, _MUX]
        muy = pd[i, _MUY]
        lamx = pd[i, _LAMX]
        lamy = pd[i, _LAMY]
        linvx = pd[i, _LINVX]
        linvy = pd[i, _LINVY]
        fwx = 0.0
        fwy = 0.0
        ml = 0.0
        t00 = t01 = t10 = t11 = t20 = t21 = h0 = h1 = h2 = 0.0
        for ia in range(n_l):
            xi = rule_l[0, ia] * hl + rule_l[1, ia] * split_l
            wxi = rule_l[2, ia] * hl + rule_l[3, ia] * split_l
            for ib in range(n_w):
                if line:
                    zeta = 0.0
                    wzeta = 2 * hw
                else:
                    zeta = rule_w[0, ib] * hw + rule_w[1, ib] * split_w
                    wzeta = rule_w[2, ib] * hw + rule_w[3, ib] * split_w
                da = q * wxi * wzeta
                mx = mux * da
                my = muy * da
                sx = a - k * zeta
                sy = b + k * xi
                sqx = sx * sx
                sqy = sy * sy
                norm2 = sqx + sqy + _TINY
                inv = 1.0 / math.sqrt(norm2)
                gx, dgx = _saturate(sx, lamx, linvx, elastic, coulomb)
                gy, dgy = _saturate(sy, lamy, linvy, elastic, coulomb)
                ux = gx * inv
                uy = gy * inv
                usx = ux * sx
                usy = uy * sy
                fwx -= mx * ux
                fwy -= my * uy
                ml += (mx * zeta) * ux - (my * xi) * uy
                diss += usx * mx + usy * my
                limit += (sqx * inv) * mx + (sqy * inv) * my
                if jacobian:
                    inv2 = 1.0 / norm2
                    dx = dgx * inv - usx * inv2      # -du_x/ds_x ... sign as in the reference
                    dy = dgy * inv - usy * inv2
                    ox = ux * sy * inv2
                    oy = uy * sx * inv2
                    t00 -= mx * dx
                    t01 += mx * ox
                    t10 += my * oy
                    t11 -= my * dy
                    t20 += (mx * zeta) * dx + (my * xi) * oy
                    t21 -= (my * xi) * dy + (mx * zeta) * ox
                    h0 += (mx * zeta) * dx + (mx * xi) * ox
                    h1 -= (my * xi) * dy + (my * zeta) * oy
                    h2 -= ((mx * zeta * zeta) * dx + (my * xi * xi) * dy
                           + (mx * xi * zeta) * ox + (my * xi * zeta) * oy)
        # patch frame -> base_link: (c F_wx - s F_wy, s F_wx + c F_wy, K_x F_wx + K_y F_wy + M_l)
        bx = c * fwx + -s * fwy
        by = s * fwx + c * fwy
        bm = kx * fwx + ky * fwy + ml
        body[i, 0] = bx
        body[i, 1] = by
        body[i, 2] = bm
        f_long[i] = fwx
        if jacobian:
            # loc = T e + (0, 0, h) in column k, e = d s_w/d(delta, nu, k, r) = [[-c, s, K_x, -1],
            # [s, c, K_y, 0]]; cols = map loc
            e0 = (-c, s, kx, -1.0)
            e1 = (s, c, ky, 0.0)
            for j in range(4):
                l0 = t00 * e0[j] + t01 * e1[j]
                l1 = t10 * e0[j] + t11 * e1[j]
                l2 = t20 * e0[j] + t21 * e1[j]
                if j == 2:
                    l0 += h0
                    l1 += h1
                    l2 += h2
                col = (c * l0 + -s * l1, s * l0 + c * l1, kx * l0 + ky * l1 + l2)
                jj = j if j < 3 else (3 if pd[i, _LEFT] > 0.0 else 4)
                for row in range(3):
                    jac[row, jj] += col[row]
            if steer_derivative and pd[i, _STEERED] > 0.0:
                # d(A, B)/d psi = (B, -(A + r)), d(map)/d psi = map Q
                d0 = b
                d1 = -(a + r)
                l0 = t00 * d0 + t01 * d1 - fwy
                l1 = t10 * d0 + t11 * d1 + fwx
                l2 = t20 * d0 + t21 * d1
                steer_jac[0] += c * l0 + -s * l1
                steer_jac[1] += s * l0 + c * l1
                steer_jac[2] += kx * l0 + ky * l1 + l2
    return body, f_long, diss, limit, jac, steer_jac


@_jit
def rolling_resistance(steer, rolling):
    """Rolling resistance (F_x, F_y, M_C) of the precomputed sums (fx0, m0, r_s, x_s, y_s).

    (fx0 - c r_s, -s r_s, m0 - s x_s + c y_s), c, s = cos, sin steer (docs/model.md §4).
    """
    fx0, m0, r_s, x_s, y_s = rolling[0], rolling[1], rolling[2], rolling[3], rolling[4]
    if steer == 0.0 or r_s == 0.0:
        return fx0 - r_s, 0.0, m0 + y_s
    c = math.cos(steer)
    sn = math.sin(steer)
    return fx0 - c * r_s, -sn * r_s, m0 - sn * x_s + c * y_s


@_jit
def residual(codes, x, load, jacobian, steer_fixed, track_fixed, weight, length, pd, rule_l,
             rule_w, line, elastic, rolling):
    """Scaled equilibrium residual r(x) and, for a locked drive, its analytic Jacobian.

    r = ((F_x + R_x + L_x)/G, (F_y + R_y + L_y)/G, (M_C + R_M + L_M)/(G l)
    [, (sum_left F_long - sum_right F_long)/G]); x = (delta, nu, k l or the control[, eps_d]).

    Returns:
        (r, jac (3, n) divided by (G, G, G l) row-wise, has_jac, dissipation, its limit).
    """
    n = codes.shape[0]
    delta = x[0]
    nu = x[1]
    steer = steer_fixed
    track = track_fixed
    k = 0.0
    diff = 0.0
    if codes[2] == _K:
        k = x[2] / length
    elif codes[2] == _STEER:
        steer = x[2]
    else:
        track = x[2]
    open_diff = n == 4
    if open_diff:
        diff = x[3]
    analytic = jacobian and not open_diff
    with_steer = analytic and codes[2] == _STEER
    eps = track + diff
    body, f_long, diss, limit, jf, js = contact_eval(
        delta, nu, k, steer, -eps, eps, analytic, False, with_steer, pd, rule_l, rule_w,
        line, elastic)
    fx = 0.0
    fy = 0.0
    m = 0.0
    for i in range(body.shape[0]):
        fx += body[i, 0]
        fy += body[i, 1]
        m += body[i, 2]
    rx, ry, rm = rolling_resistance(steer, rolling)
    gl = weight * length
    r = np.empty(n)
    r[0] = (fx + rx + load[0]) / weight
    r[1] = (fy + ry + load[1]) / weight
    r[2] = (m + rm + load[2]) / gl
    if open_diff:
        left = 0.0
        right = 0.0
        for i in range(body.shape[0]):
            if pd[i, _LEFT] > 0.0:
                left += f_long[i]
            else:
                right += f_long[i]
        r[3] = (left - right) / weight
    jac = np.zeros((3, n))
    if analytic:
        for row in range(3):
            jac[row, 0] = jf[row, 0]
            jac[row, 1] = jf[row, 1]
            if codes[2] == _K:
                jac[row, 2] = jf[row, 2] / length
            elif codes[2] == _TRACK:
                jac[row, 2] = jf[row, 4] - jf[row, 3]
        if codes[2] == _STEER:
            r_s, x_s, y_s = rolling[2], rolling[3], rolling[4]
            c = math.cos(steer)
            sn = math.sin(steer)
            jac[0, 2] = js[0] + sn * r_s
            jac[1, 2] = js[1] + -c * r_s
            jac[2, 2] = js[2] + (-c * x_s - sn * y_s)
        for col in range(n):
            jac[0, col] /= weight
            jac[1, col] /= weight
            jac[2, col] /= gl
    return r, jac, analytic, diss, limit


@_jit
def solve_linear(a, b):
    """Solve a x = b: the cofactor formula x = adj(a) b / det(a) for 3 x 3, else Gauss.

    The 3 x 3 form is the reference's (``equilibrium._solve_linear``); other sizes use
    elimination with partial pivoting (LAPACK's gesv does the same steps).

    Returns:
        (ok, x); ok is False for a zero or non-finite determinant (3 x 3) or a zero pivot.
    """
    n = a.shape[0]
    if n == 3:
        a00, a01, a02 = a[0, 0], a[0, 1], a[0, 2]
        a10, a11, a12 = a[1, 0], a[1, 1], a[1, 2]
        a20, a21, a22 = a[2, 0], a[2, 1], a[2, 2]
        c00 = a11 * a22 - a12 * a21
        c01 = a12 * a20 - a10 * a22
        c02 = a10 * a21 - a11 * a20
        det = a00 * c00 + a01 * c01 + a02 * c02
        out = np.empty(3)
        if det == 0.0 or not math.isfinite(det):
            return False, out
        inv = 1.0 / det
        b0, b1, b2 = b[0], b[1], b[2]
        out[0] = (c00 * b0 + (a02 * a21 - a01 * a22) * b1 + (a01 * a12 - a02 * a11) * b2) * inv
        out[1] = (c01 * b0 + (a00 * a22 - a02 * a20) * b1 + (a02 * a10 - a00 * a12) * b2) * inv
        out[2] = (c02 * b0 + (a01 * a20 - a00 * a21) * b1 + (a00 * a11 - a01 * a10) * b2) * inv
        return True, out
    m = a.copy()
    v = b.copy()
    for col in range(n):
        piv = col
        for row in range(col + 1, n):
            if abs(m[row, col]) > abs(m[piv, col]):
                piv = row
        if m[piv, col] == 0.0:
            return False, v
        if piv != col:
            for j in range(n):
                m[col, j], m[piv, j] = m[piv, j], m[col, j]
            v[col], v[piv] = v[piv], v[col]
        for row in range(col + 1, n):
            f = m[row, col] / m[col, col]
            for j in range(col, n):
                m[row, j] -= f * m[col, j]
            v[row] -= f * v[col]
    for row in range(n - 1, -1, -1):
        acc = v[row]
        for j in range(row + 1, n):
            acc -= m[row, j] * v[j]
        v[row] = acc / m[row, row]
    return True, v


@_jit
def _clip(x, lo, hi):
    """min(max(x, lo), hi) elementwise, NaN kept (as np.minimum/np.maximum)."""
    out = np.empty_like(x)
    for i in range(x.shape[0]):
        v = x[i]
        if v != v:
            out[i] = v
        else:
            out[i] = min(max(v, lo[i]), hi[i])
    return out


@_jit
def _norm(r):
    acc = 0.0
    for i in range(r.shape[0]):
        acc += r[i] * r[i]
    return math.sqrt(acc)


@_jit
def _step(jac, r, damping):
    """Newton step -J^{-1} r, or Levenberg-Marquardt (J'J + lambda (D + 1e-12 I)) dx = -J'r."""
    n = r.shape[0]
    if damping == 0.0:
        ok, step = solve_linear(jac, -r)
        if ok and np.all(np.isfinite(step)):
            return step
        damping = 1e-6
    jtj = jac.T @ jac
    lhs = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            d = jtj[i, i] if i == j else 0.0
            lhs[i, j] = jtj[i, j] + damping * (d + (1e-12 if i == j else 0.0))
    rhs = -(jac.T @ r)
    ok, step = solve_linear(lhs, rhs)
    if not ok:
        step[:] = np.nan
    return step


@_jit
def newton(codes, x0, prev_jac, prev_load, predict, load, lo, hi, tol, max_iter, steer_fixed,
           track_fixed, weight, length, pd, rule_l, rule_w, line, elastic, rolling):
    """The equilibrium solve of :meth:`SlipModel.solve` from the start point on.

    With ``predict`` the previous Jacobian first predicts x along the load change, x0 -
    J^{-1} dload, and serves chord steps until they stop converging fast; a locked drive
    refreshes it with the analytic Jacobian at the first evaluation, an open differential
    uses forward differences. Each iteration: a Newton (or, after a failed line search, a
    Levenberg-Marquardt) step, a backtracking line search on |r| (Armijo 1e-4, 12 halvings;
    one trial on a chord step).

    Returns:
        (x, r, |r|, iterations, evaluations, has_jac, jac, dissipation, its limit).
    """
    n = codes.shape[0]
    use_fd = n == 4
    nfev = 0
    x = x0.copy()
    jac = np.zeros((n, n))
    have_jac = False
    stale = False
    if predict:
        jac = prev_jac.copy()
        have_jac = True
        stale = True
        dload = np.zeros(n)
        dload[0] = (load[0] - prev_load[0]) / weight
        dload[1] = (load[1] - prev_load[1]) / weight
        dload[2] = (load[2] - prev_load[2]) / (weight * length)
        ok, d = solve_linear(jac, dload)
        if ok:
            x = x0 - d
    x = _clip(x, lo, hi)
    refresh = not use_fd
    r, jac_new, has_new, diss, lim = residual(codes, x, load, refresh, steer_fixed,
                                              track_fixed, weight, length, pd, rule_l, rule_w,
                                              line, elastic, rolling)
    nfev += 1
    if refresh:
        jac = jac_new
        have_jac = True
        stale = False
    norm = _norm(r)
    damping = 0.0
    it = 0
    while not norm <= tol and it < max_iter:
        it += 1
        if not have_jac:
            if use_fd:
                jac = np.empty((n, n))
                for i in range(n):
                    h = 1e-7 * max(1.0, abs(x[i]))
                    xp = x.copy()
                    xp[i] += h
                    rp = residual(codes, xp, load, False, steer_fixed, track_fixed, weight,
                                  length, pd, rule_l, rule_w, line, elastic, rolling)[0]
                    nfev += 1
                    for row in range(n):
                        jac[row, i] = (rp[row] - r[row]) / h
            else:
                r, jac, _, diss, lim = residual(codes, x, load, True, steer_fixed, track_fixed,
                                                weight, length, pd, rule_l, rule_w, line,
                                                elastic, rolling)
                nfev += 1
            have_jac = True
            stale = False
        step = _step(jac, r, damping)
        t = 1.0
        accepted = False
        x_new = x
        r_new = r
        n_new = norm
        d_new = diss
        l_new = lim
        for _ in range(1 if stale else 12):
            x_new = _clip(x + t * step, lo, hi)
            r_new, _, _, d_new, l_new = residual(codes, x_new, load, False, steer_fixed,
                                                 track_fixed, weight, length, pd, rule_l,
                                                 rule_w, line, elastic, rolling)
            nfev += 1
            n_new = _norm(r_new)
            if n_new < (1.0 - 1e-4 * t) * norm or n_new <= tol:
                accepted = True
                break
            t *= 0.5
        if not accepted:
            if stale:
                have_jac = False
                stale = False
                continue
            if damping > 1e6:
                break
            damping = max(10.0 * damping, 1e-6)
            continue
        damping = damping / 10.0 if damping > 1e-9 else 0.0
        fast = n_new < 0.05 * norm
        x, r, diss, lim, norm = x_new, r_new, d_new, l_new, n_new
        if not (stale and fast):
            if fast:
                stale = True
            else:
                have_jac = False
                stale = False
    return x, r, norm, it, nfev, have_jac, jac, diss, lim


@_jit
def arc_path(s, x0, y0, theta0, phi0, kappa):
    """C's path along the arc of curvature ``kappa`` at the path lengths ``s`` (docs/model.md §7).

    The reference's closed form (:func:`plow_slip_ros.model.trajectory.predict_path`), node by
    node: with a = kappa s, b = phi0 = theta0 + psi::

        x = x0 + s (sin(b + a) - sin b) / a,   y = y0 - s (cos(b + a) - cos b) / a
        theta = theta0 + a

    and for |a| < 1e-8 the limits (sin, cos)-over-a = (cos b - a sin b / 2, sin b + a cos b / 2).
    Returns (x, y, theta) arrays of the size of ``s``.
    """
    n = s.size
    x = np.empty(n)
    y = np.empty(n)
    theta = np.empty(n)
    sin_b = math.sin(phi0)
    cos_b = math.cos(phi0)
    for i in range(n):
        a = kappa * s[i]
        if abs(a) < 1e-8:
            sin_over = cos_b - a * sin_b / 2
            cos_over = sin_b + a * cos_b / 2
        else:
            sin_over = (math.sin(phi0 + a) - sin_b) / a
            cos_over = -(math.cos(phi0 + a) - cos_b) / a
        x[i] = x0 + s[i] * sin_over
        y[i] = y0 + s[i] * cos_over
        theta[i] = theta0 + a
    return x, y, theta
