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
"""Contact patches, normal loads and the friction law (docs/model.md §3-4, paper eqs. 3-7).

The ground's reaction on the running gear per unit area, with normal pressure q and the
slip-velocity ratio sigma resolved in the patch (wheel) frame, is (paper eqs. 3-5, 7)::

    dF = -q dA (mu_x sigma_x/|sigma|, mu_y sigma_y/|sigma|)
    mu_x = mu_mx th(|sigma_x|/lambda_x),  mu_y = mu_my th(|sigma_y|/lambda_y)

with th(.) = 1 for lambda = 0 (rigid-plastic, Coulomb). The patch integrals are evaluated with
a tensor Gauss-Legendre rule on each patch, split into 2 x 2 sub-rectangles at the pole's
coordinates: sigma_x changes sign on the line eta = y_O and sigma_y on gamma = x_O, so the
integrand is smooth inside every sub-rectangle (and exactly representable at lambda = 0 away
from the pole corner). Without a pole inside, the split is at the middle.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from plow_slip_ros.model.backend import selected_kernels
from plow_slip_ros.model.params import Params

_TINY = 1e-24   # keeps 1/|s|^3 finite where every slip is zero (|s|^2 ~ 1e-24)


@dataclass(frozen=True)
class Quadrature:
    """Gauss-Legendre points per half patch, longitudinal and lateral.

    ``line_contact`` replaces the lateral integral by one line at the patch centre (the paper's
    single-integral form for L >> b).
    """

    n_long: int = 8
    n_lat: int = 3
    line_contact: bool = False

    def __post_init__(self) -> None:
        """Check the point counts."""
        if self.n_long < 1 or self.n_lat < 1:
            raise ValueError('quadrature needs at least one point per direction')

    def refined(self, factor: int) -> Quadrature:
        """The same rule with ``factor`` times the points."""
        return Quadrature(self.n_long * factor, self.n_lat * factor, self.line_contact)


def gauss_legendre(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Nodes and weights of the n-point Gauss-Legendre rule on [-1, 1] (exact to degree 2n-1)."""
    t, w = np.polynomial.legendre.leggauss(n)
    return t, w


def side_normal_loads(params: Params) -> dict[str, float]:
    """Normal load of each side [N] under the roll alpha (paper eq. 6, docs/model.md §4).

    N_lower = G (cos(alpha)/2 + h sin(alpha)/B), N_upper = G (cos(alpha)/2 - h sin(alpha)/B);
    REP 103 roll: alpha > 0 puts the right side down.
    """
    t = params.tractor
    alpha = params.field.roll
    base = 0.5 * math.cos(alpha)
    transfer = t.cog_height * math.sin(alpha) / t.gauge
    return {'left': t.weight * (base - transfer), 'right': t.weight * (base + transfer)}


@dataclass(frozen=True)
class Patches:
    """Every contact patch of the tractor as arrays of length P (one entry a patch)."""

    center_x: np.ndarray       # [m] patch centre in base_link
    center_y: np.ndarray       # [m]
    half_length: np.ndarray    # [m] a/2 (or L/2)
    half_width: np.ndarray     # [m] b/2
    normal_load: np.ndarray    # [N]
    pressure: np.ndarray       # [Pa] q = N/(a b)
    mu_x: np.ndarray
    mu_y: np.ndarray
    lambda_x: np.ndarray
    lambda_y: np.ndarray
    rolling_resistance: np.ndarray
    side_sign: np.ndarray      # +1 left, -1 right
    steered: np.ndarray        # bool
    names: tuple[str, ...]

    @property
    def count(self) -> int:
        """Number of patches P."""
        return len(self.names)


def build_patches(params: Params) -> Patches:
    """Contact patches of the tracked or wheeled tractor (docs/model.md §4)."""
    t = params.tractor
    loads = side_normal_loads(params)
    rows = []
    if t.kind == 'tracked':
        tr = params.track
        for side, sign in (('left', 1.0), ('right', -1.0)):
            rows.append((f'track_{side}', tr.x_offset, sign * t.gauge / 2, tr.length, tr.width,
                         loads[side], side, False))
    else:
        w = params.wheels
        share = {'front': w.front_load_share, 'rear': 1.0 - w.front_load_share}
        xs = {'front': w.cog_to_front_axle, 'rear': -w.cog_to_rear_axle}
        for axle in ('front', 'rear'):
            n_ref = share[axle] * t.weight / 2.0
            for side, sign in (('left', 1.0), ('right', -1.0)):
                n_wheel = share[axle] * loads[side]
                length = (w.contact_length * (n_wheel / n_ref) ** w.contact_length_exponent
                          * params.soil(side).contact_length_factor)
                rows.append((f'{axle}_{side}', xs[axle], sign * t.gauge / 2, length,
                             w.contact_width, n_wheel, side, axle == 'front'))
    soils = [params.soil(r[6]) for r in rows]
    length = np.array([r[3] for r in rows])
    width = np.array([r[4] for r in rows])
    normal = np.array([r[5] for r in rows])
    return Patches(
        center_x=np.array([r[1] for r in rows]), center_y=np.array([r[2] for r in rows]),
        half_length=length / 2, half_width=width / 2, normal_load=normal,
        pressure=normal / (length * width),
        mu_x=np.array([s.mu_x for s in soils]), mu_y=np.array([s.mu_y for s in soils]),
        lambda_x=np.array([s.lambda_x for s in soils]),
        lambda_y=np.array([s.lambda_y for s in soils]),
        rolling_resistance=np.array([s.rolling_resistance for s in soils]),
        side_sign=np.array([1.0 if r[6] == 'left' else -1.0 for r in rows]),
        steered=np.array([r[7] for r in rows]), names=tuple(r[0] for r in rows))


def _saturation(s: np.ndarray, lam: np.ndarray, mode: str,
                derivative: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
    """g(s) = th(|s|/lambda) s and dg/ds; g = s for lambda = 0 (paper eq. 4).

    ``mode`` is 'coulomb' (every lambda is 0), 'elastic' (none is) or 'mixed'.
    """
    if mode == 'coulomb':
        return s, (np.ones_like(s) if derivative else None)
    lam_safe = lam if mode == 'elastic' else np.where(lam <= 0.0, 1.0, lam)
    z = np.abs(s) / lam_safe
    th = np.tanh(z)
    g = th * s
    dg = th + z * (1.0 - th * th) if derivative else None
    if mode == 'mixed':
        coulomb = lam <= 0.0
        g = np.where(coulomb, s, g)
        if dg is not None:
            dg = np.where(coulomb, 1.0, dg)
    return g, dg


def _mode(lam: np.ndarray) -> str:
    if np.all(lam <= 0.0):
        return 'coulomb'
    return 'elastic' if np.all(lam > 0.0) else 'mixed'


@dataclass(frozen=True)
class FrictionResult:
    """Friction resultants on the running gear for one slip field.

    Forces in base_link [N], moment about C [N m]; ``jacobian`` rows (F_x, F_y, M), columns
    d/d(delta, nu, k, eps_left, eps_right) where eps_side is the side's running-gear speed
    ratio offset (r_side = 1 + eps_side); None when not requested. ``steer_jacobian`` is the
    column d/d(steering angle) of the steered patches (requested with ``steer_derivative``).
    """

    force_x: float
    force_y: float
    moment: float
    patch_fx: np.ndarray         # per patch, base_link
    patch_fy: np.ndarray
    patch_moment: np.ndarray
    patch_f_long: np.ndarray     # per patch, along the wheel heading (drive direction)
    dissipation: float           # sum q |.| (mu_x s_x^2 + mu_y s_y^2)/|s| dA at these mu
    dissipation_limit: float     # the same with th(.) = 1 (rigid-plastic limit)
    jacobian: np.ndarray | None
    steer_jacobian: np.ndarray | None = None   # d(F_x, F_y, M)/d steer [N/rad, N m/rad]


@dataclass(frozen=True)
class _Weights:
    """Node data of one quadrature (see :meth:`ContactModel._weights`), patch-major."""

    lever: np.ndarray    # (P, 2, n) d s_w / d k at the node, (-zeta, xi)
    wr: np.ndarray       # (P, 2n, 3) u = g/|s| (x, then y) -> F_wx, F_wy, M_l
    wt: np.ndarray       # (P, 4n, 9) (a11, a22, a12, a21)/mu -> T (3 x 2), h (3)
    mu: np.ndarray       # (P, 2, n) mu_x q dA, mu_y q dA


@dataclass(frozen=True)
class _Frame:
    """Per-patch heading terms of one steering angle (see :meth:`ContactModel._frame`)."""

    steer: float
    rotated: bool
    c1: np.ndarray       # (P, 2) (c, -s): d(A, B)/d(1 - delta)
    c2: np.ndarray       # (P, 2) (s, c): d(A, B)/d nu
    k: np.ndarray        # (P, 2) (K_x, K_y)
    body: np.ndarray     # (P, 3, 3) patch frame -> base_link (F_x, F_y, M_C)
    e: np.ndarray        # (P, 2, 4) d s_w/d(delta, nu, k, r), k's patch part


class ContactModel:
    """Quadrature of the friction law over all patches of one tractor.

    The nodes of all patches live in flat arrays (patch-major); per-patch sums are one matrix
    product with the patch indicator. Without a pole inside any patch the nodes do not depend
    on the state and are cached. ``kernels`` selects the implementation of :meth:`evaluate`
    (:mod:`~plow_slip_ros.model.backend`; None: ``PLOW_SLIP_KERNELS``): ``reference`` runs
    the numpy code below, ``compiled`` the loop of
    :func:`~plow_slip_ros.model.compiled.contact_eval` over the same nodes.
    """

    def __init__(self, patches: Patches, quadrature: Quadrature = Quadrature(),
                 kernels: str | None = None) -> None:
        """Precompute the rules; patches are fixed for the model's life."""
        self.patches = patches
        self.quadrature = quadrature
        self.kernels = selected_kernels(kernels)
        p = patches
        self._rule_l = self._rule(*gauss_legendre(quadrature.n_long))
        self._rule_w = self._rule(*gauss_legendre(quadrature.n_lat))
        n_w = 1 if quadrature.line_contact else 2 * quadrature.n_lat
        per_patch = 2 * quadrature.n_long * n_w
        self._patch_of_node = np.repeat(np.arange(p.count), per_patch)
        idx = self._patch_of_node
        self._indicator = np.zeros((len(idx), p.count))
        self._indicator[np.arange(len(idx)), idx] = 1.0
        self._rolling = p.rolling_resistance * p.normal_load
        self._cx, self._cy = p.center_x[idx], p.center_y[idx]
        self._q = p.pressure[idx]
        self._mux, self._muy = p.mu_x[idx], p.mu_y[idx]
        self._lamx, self._lamy = p.lambda_x[idx], p.lambda_y[idx]
        self._left = p.side_sign > 0
        self._left_node = self._left[idx].astype(float)
        self._steered_node = p.steered[idx]
        self._any_steered = bool(np.any(p.steered))
        self._zeros = np.zeros(p.count)
        self._modes = (_mode(p.lambda_x), _mode(p.lambda_y))
        self._unsplit = self._local_nodes(self._zeros, self._zeros)
        xi0, zeta0, da0 = self._unsplit
        self._unsplit_body = (self._cx + xi0, self._cy + zeta0)
        self._unsplit_mu = (self._mux * da0, self._muy * da0)
        steered = p.steered
        unit = self._frame_terms(np.where(steered, 1.0, 1.0), np.zeros(p.count))  # c=1, s=0
        at0 = self._frame_terms(np.where(steered, 0.0, 1.0), np.zeros(p.count))
        at_s = self._frame_terms(np.where(steered, 0.0, 1.0), np.where(steered, 1.0, 0.0))
        self._frame_affine = (at0, unit - at0, at_s - at0)   # F_0, F_c, F_s
        self._frame0 = _Frame(0.0, False, unit[:, 0:2], unit[:, 2:4], unit[:, 4:6],
                              unit[:, 6:15].reshape(-1, 3, 3), unit[:, 15:23].reshape(-1, 2, 4))
        self._frame_cache: _Frame | None = None
        self._ones = np.ones(p.count)
        self._unsplit_weights = self._weights(*self._unsplit)
        self._pole_bounds = np.stack([  # |A| < |k| b/2 and |B| < |k| L/2: a pole inside
            -np.ones(p.count) if quadrature.line_contact else p.half_width * (1 - 1e-9),
            p.half_length * (1 - 1e-9)], axis=1)
        self._mode2 = 'elastic' if self._modes == ('elastic', 'elastic') else 'mixed'
        lam = np.stack([p.lambda_x, p.lambda_y], axis=1)[:, :, None]
        self._lam_inv = 1.0 / np.where(lam > 0.0, lam, 1.0)
        self._lam_nodes = (p.lambda_x[:, None], p.lambda_y[:, None])
        self._rolling_sums = (  # unsteered F_x and M_C; steered sum f N, sum x f N, sum y f N
            float(-self._rolling[~steered].sum()),
            float((p.center_y[~steered] * self._rolling[~steered]).sum()),
            float(self._rolling[steered].sum()),
            float((p.center_x[steered] * self._rolling[steered]).sum()),
            float((p.center_y[steered] * self._rolling[steered]).sum()))
        self.kernel_data = self._kernel_data() if self.kernels == 'compiled' else None

    def _kernel_data(self) -> tuple:
        """The arguments of the compiled kernels that describe this tractor (fixed)."""
        import plow_slip_ros.model.compiled as compiled
        p = self.patches
        data = compiled.patch_data(p.center_x, p.center_y, p.half_length, p.half_width,
                                   p.pressure, p.mu_x, p.mu_y, p.lambda_x, p.lambda_y,
                                   self._left, p.steered)
        rule_l = np.ascontiguousarray(np.stack(self._rule_l))
        rule_w = np.ascontiguousarray(np.stack(self._rule_w))
        return (data, rule_l, rule_w, bool(self.quadrature.line_contact),
                self._modes == ('elastic', 'elastic'),
                np.array(self._rolling_sums, dtype=float))

    @staticmethod
    def _rule(t: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, ...]:
        """Coefficients of a rule on [-h, s] and [s, h]: node = C_h h + C_s s, weight likewise.

        With u = (t + 1)/2: lower half node -h (1 - u) + s u, weight (s + h) w/2; upper half
        node s (1 - u) + h u, weight (h - s) w/2.
        """
        u = (t + 1) / 2
        c_h = np.concatenate([-(1 - u), u])
        c_s = np.concatenate([u, 1 - u])
        w_h = np.concatenate([w, w]) / 2
        w_s = np.concatenate([w, -w]) / 2
        return c_h, c_s, w_h, w_s

    def _local_nodes(self, split_l: np.ndarray,
                     split_w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Flat patch-frame nodes (xi, zeta) and q dA for the given splits (per patch).

        Nodes and weights are affine in the split point (see :meth:`_rule`), so they are the
        unsplit ones plus a per-node coefficient times the patch's split.
        """
        if not hasattr(self, '_affine'):
            self._affine = self._affine_coefficients()
        xi0, cxi, wxi0, dwxi, zeta0, czeta, wzeta0, dwzeta = self._affine
        sl = split_l[self._patch_of_node]
        sw = split_w[self._patch_of_node]
        return (xi0 + cxi * sl, zeta0 + czeta * sw,
                self._q * (wxi0 + dwxi * sl) * (wzeta0 + dwzeta * sw))

    def _affine_coefficients(self) -> tuple[np.ndarray, ...]:
        """Flat node coordinates, weights and their derivatives with respect to the split."""
        p = self.patches
        c_h, c_s, w_h, w_s = self._rule_l
        xi, cxi = c_h * p.half_length[:, None], np.broadcast_to(c_s, (p.count, len(c_s)))
        wxi, dwxi = w_h * p.half_length[:, None], np.broadcast_to(w_s, (p.count, len(w_s)))
        if self.quadrature.line_contact:
            zeta, czeta = np.zeros((p.count, 1)), np.zeros((p.count, 1))
            wzeta, dwzeta = 2 * p.half_width[:, None], np.zeros((p.count, 1))
        else:
            c_h, c_s, w_h, w_s = self._rule_w
            zeta, czeta = c_h * p.half_width[:, None], np.broadcast_to(c_s, (p.count, len(c_s)))
            wzeta = w_h * p.half_width[:, None]
            dwzeta = np.broadcast_to(w_s, (p.count, len(w_s)))
        shape = (p.count, xi.shape[1], zeta.shape[1])

        def along(a):   # longitudinal quantity on the tensor grid, flat
            return np.broadcast_to(a[:, :, None], shape).ravel().copy()

        def across(a):
            return np.broadcast_to(a[:, None, :], shape).ravel().copy()

        return (along(xi), along(cxi), along(wxi), along(dwxi),
                across(zeta), across(czeta), across(wzeta), across(dwzeta))

    def _weights(self, xi: np.ndarray, zeta: np.ndarray, da: np.ndarray) -> _Weights:
        """Per-patch reduction weights of flat nodes (xi, zeta) with q dA = ``da``.

        With the patch-frame slip s_w = (A - k zeta, B + k xi) and f_w = -mu g(s)/|s| q dA,
        the patch's resultants in its own frame are (F_wx, F_wy, M_l = sum xi f_wy - zeta f_wx)
        and the Jacobian blocks T, h (see :meth:`evaluate`): all are weighted sums over the
        nodes, one batched matrix product each.
        """
        p = self.patches
        n = len(xi) // p.count
        xi, zeta, da = (a.reshape(p.count, n) for a in (xi, zeta, da))
        mx = p.mu_x[:, None] * da
        my = p.mu_y[:, None] * da
        zero = np.zeros_like(mx)
        # residual: u = g/|s| per direction (x nodes, then y nodes) -> (F_wx, F_wy, M_l)
        wr = np.stack([np.concatenate(c, axis=1) for c in (
            (-mx, zero), (zero, -my), (mx * zeta, -my * xi))], axis=2)
        # Jacobian: (a11, a22, a12, a21) / mu -> T (3 x 2) and h (3) per patch
        cols = (  # T00, T01, T10, T11, T20, T21, h0, h1, h2
            (-mx, zero, zero, zero),
            (zero, zero, mx, zero),
            (zero, zero, zero, my),
            (zero, -my, zero, zero),
            (mx * zeta, zero, zero, my * xi),
            (zero, -my * xi, -mx * zeta, zero),
            (mx * zeta, zero, mx * xi, zero),
            (zero, -my * xi, zero, -my * zeta),
            (-mx * zeta * zeta, -my * xi * xi, -mx * xi * zeta, -my * xi * zeta))
        wt = np.stack([np.concatenate(c, axis=1) for c in cols], axis=2)
        lever = np.stack([-zeta, xi], axis=1)          # d s_w / d k minus the patch part
        return _Weights(lever, wr, wt, np.stack([mx, my], axis=1))

    def _frame_terms(self, c: np.ndarray, s: np.ndarray) -> np.ndarray:
        """The per-patch heading terms (P, 23) for per-patch cos, sin psi (see :class:`_Frame`).

        (c, -s), (s, c), (K_x, K_y), the 3 x 3 map patch frame -> base_link and the 2 x 4
        d s_w/d(delta, nu, k, r); every entry is affine in (c, s).
        """
        p = self.patches
        kx = s * p.center_x - c * p.center_y
        ky = c * p.center_x + s * p.center_y
        one, zero = np.ones(p.count), np.zeros(p.count)
        return np.stack([c, -s, s, c, kx, ky,
                         c, -s, zero, s, c, zero, kx, ky, one,
                         -c, s, kx, -one, s, c, ky, zero], axis=1)

    def _frame(self, steer: float) -> _Frame:
        """Per-patch heading terms for ``steer``: F_0 + cos(steer) F_c + sin(steer) F_s.

        The steered patches share the angle, so the terms are affine in its cosine and sine
        (three array operations); the last frame is kept, as a solve repeats its control.
        """
        cached = self._frame_cache
        if cached is not None and cached.steer == steer:
            return cached
        if steer == 0.0 or not self._any_steered:
            frame = self._frame0
        else:
            f0, fc, fs = self._frame_affine
            terms = f0 + math.cos(steer) * fc + math.sin(steer) * fs
            frame = _Frame(steer, True, terms[:, 0:2], terms[:, 2:4], terms[:, 4:6],
                           terms[:, 6:15].reshape(-1, 3, 3), terms[:, 15:23].reshape(-1, 2, 4))
        self._frame_cache = frame
        return frame

    def evaluate(self, delta: float, nu: float, k: float, steer: float = 0.0,
                 eps_left: float = 0.0, eps_right: float = 0.0, *,
                 jacobian: bool = False, coulomb: bool = False,
                 steer_derivative: bool = False) -> FrictionResult:
        """Friction resultants for the slip field (delta, nu, k) (docs/model.md §2-3).

        Body-frame slip ratio at a node (gamma, eta) of a patch whose running gear moves at
        r V_t along its heading psi (psi = steer on steered patches): ::

            s_b = ((1 - delta) - k eta - r cos(psi),  nu + k gamma - r sin(psi))

        which is (-delta - k eta, nu + k gamma) for r = 1, psi = 0 (docs/model.md §2). The force
        law acts in the patch frame, s_w = R(-psi) s_b; at the patch-frame node (xi, zeta) of a
        patch centred at (x_i, y_i) this is affine in the node::

            s_w = (A - k zeta, B + k xi),
            A = c (1 - delta) + s nu - r + k K_x,   B = -s (1 - delta) + c nu + k K_y,
            K_x = s x_i - c y_i,   K_y = c x_i + s y_i     (c, s = cos, sin psi)

        so the patch-frame resultants (F_wx, F_wy, M_l) are weighted node sums, and the
        base_link ones (F_x, F_y, M_C) = (c F_wx - s F_wy, s F_wx + c F_wy,
        K_x F_wx + K_y F_wy + M_l). ``coulomb`` evaluates the rigid-plastic limit
        (lambda = 0) of the same field (docs/model.md §6).

        The Jacobian (``jacobian``): per patch, T = d(F_wx, F_wy, M_l)/d(a uniform shift of
        s_w) and h, the part of d/dk from the node's lever, are node sums; d s_w/d(delta, nu,
        r) = (-c, s), (s, c), (-1, 0) and d s_w/dk = (K_x, K_y) + (-zeta, xi). The steering
        column (``steer_derivative``, with ``jacobian``) of a steered patch follows from
        d(A, B)/d psi = (B, -(A + r)) and d(map)/d psi = map Q, Q (F_wx, F_wy, M_l) =
        (-F_wy, F_wx, 0).
        """
        if self.kernel_data is not None:
            return self._evaluate_compiled(delta, nu, k, steer, eps_left, eps_right,
                                           jacobian, coulomb, steer_derivative)
        p = self.patches
        fr = self._frame(steer)
        one = 1.0 - delta
        ab = one * fr.c1 + nu * fr.c2           # (P, 2): (A, B) at k = 0, plus r in A
        if fr.rotated or eps_left != 0.0 or eps_right != 0.0:
            r_patch = np.where(self._left, 1.0 + eps_left, 1.0 + eps_right)
            ab[:, 0] -= r_patch
        else:
            r_patch = self._ones
            ab[:, 0] -= 1.0         # (1 - delta) - 1 before k's term: exact symmetry
        ab += k * fr.k
        weights = self._unsplit_weights
        if abs(k) > 1e-12:
            # pole of each patch's field in the patch frame, (xi, zeta) = (-B/k, A/k): split
            # the quadrature there
            inside = np.abs(ab) < abs(k) * self._pole_bounds
            if inside.any():
                xi, zeta, da = self._local_nodes(
                    np.where(inside[:, 1], -ab[:, 1] / k, 0.0),
                    np.where(inside[:, 0], ab[:, 0] / k, 0.0))
                weights = self._weights(xi, zeta, da)
        sw = ab[:, :, None] + k * weights.lever          # (P, 2, n) patch-frame slip
        sq = sw * sw
        norm2 = sq[:, :1] + sq[:, 1:] + _TINY
        inv = 1.0 / np.sqrt(norm2)
        mode = 'coulomb' if coulomb else self._mode2
        if mode == 'elastic':
            z = np.abs(sw) * self._lam_inv
            th = np.tanh(z)
            g = th * sw
            dg = th + z * (1.0 - th * th) if jacobian else None
        else:
            lx, ly = self._lam_nodes
            mx_, my_ = ('coulomb', 'coulomb') if coulomb else self._modes
            gx, dgx = _saturation(sw[:, 0], lx, mx_, jacobian)
            gy, dgy = _saturation(sw[:, 1], ly, my_, jacobian)
            g = np.stack([gx, gy], axis=1)
            dg = np.stack([dgx, dgy], axis=1) if jacobian else None
        u = g * inv
        us = u * sw
        count = p.count
        local = np.matmul(u.reshape(count, 1, -1), weights.wr)[:, 0]      # (P, 3)
        body = np.matmul(fr.body, local[:, :, None])[:, :, 0]             # (P, 3)
        mu = weights.mu.ravel()
        dissipation = float(us.ravel() @ mu)
        limit = float((sq * inv).ravel() @ mu)
        jac = steer_jac = None
        if jacobian:
            inv2 = 1.0 / norm2
            diag = dg * inv - us * inv2                    # (a11, a22) / -mu
            off = u * sw[:, ::-1] * inv2                   # (a12, a21) / mu
            blocks = np.concatenate([diag, off], axis=1).reshape(count, 1, -1)
            t9 = np.matmul(blocks, weights.wt)[:, 0]      # (P, 9): T row-major, h
            loc = np.matmul(t9[:, :6].reshape(count, 3, 2), fr.e)     # (P, 3, 4)
            loc[:, :, 2] += t9[:, 6:]
            cols = np.matmul(fr.body, loc)                             # (P, 3, 4)
            jac = np.empty((3, 5))
            jac[:, :3] = cols[:, :, :3].sum(axis=0)
            jac[:, 3] = cols[self._left, :, 3].sum(axis=0)
            jac[:, 4] = cols[~self._left, :, 3].sum(axis=0)
            if steer_derivative and self._any_steered:
                st = p.steered
                t_st = t9[st, :6].reshape(-1, 3, 2)
                d_ab = np.stack([ab[st, 1], -(ab[st, 0] + r_patch[st])], axis=1)
                d_loc = np.matmul(t_st, d_ab[:, :, None])[:, :, 0]
                d_loc[:, 0] -= local[st, 1]
                d_loc[:, 1] += local[st, 0]
                steer_jac = np.matmul(fr.body[st], d_loc[:, :, None])[:, :, 0].sum(axis=0)
            elif steer_derivative:
                steer_jac = np.zeros(3)
        patch_fx, patch_fy, patch_m = body[:, 0], body[:, 1], body[:, 2]
        force_x, force_y, moment = body.sum(axis=0).tolist()
        return FrictionResult(
            force_x=force_x, force_y=force_y,
            moment=moment, patch_fx=patch_fx, patch_fy=patch_fy,
            patch_moment=patch_m, patch_f_long=local[:, 0],
            dissipation=dissipation, dissipation_limit=limit, jacobian=jac,
            steer_jacobian=steer_jac)

    def _evaluate_compiled(self, delta: float, nu: float, k: float, steer: float,
                           eps_left: float, eps_right: float, jacobian: bool, coulomb: bool,
                           steer_derivative: bool) -> FrictionResult:
        """:meth:`evaluate` by :func:`~plow_slip_ros.model.compiled.contact_eval`."""
        import plow_slip_ros.model.compiled as compiled
        data, rule_l, rule_w, line, elastic, _ = self.kernel_data
        body, f_long, diss, limit, jac, steer_jac = compiled.contact_eval(
            float(delta), float(nu), float(k), float(steer), float(eps_left),
            float(eps_right), bool(jacobian), bool(coulomb), bool(steer_derivative),
            data, rule_l, rule_w, line, elastic)
        force_x, force_y, moment = body.sum(axis=0).tolist()
        return FrictionResult(
            force_x=force_x, force_y=force_y, moment=moment, patch_fx=body[:, 0],
            patch_fy=body[:, 1], patch_moment=body[:, 2], patch_f_long=f_long,
            dissipation=diss, dissipation_limit=limit, jacobian=jac if jacobian else None,
            steer_jacobian=steer_jac if (jacobian and steer_derivative) else None)

    def rolling_resistance(self, steer: float = 0.0) -> tuple[float, float, float]:
        """Rolling resistance (F_x, F_y, M_C): -f_i N_i along each patch heading at its centre.

        Its moment about C is +y_i f_i N_i for an unsteered patch (docs/model.md §4). Sums over
        the steered and the unsteered patches are precomputed, so a call is a few flops.
        """
        fx0, m0, r_s, x_s, y_s = self._rolling_sums
        if steer == 0.0 or r_s == 0.0:
            return fx0 - r_s, 0.0, m0 + y_s
        c, sn = math.cos(steer), math.sin(steer)
        return fx0 - c * r_s, -sn * r_s, m0 - sn * x_s + c * y_s

    def rolling_resistance_derivative(self, steer: float = 0.0) -> tuple[float, float, float]:
        """d(F_x, F_y, M_C)/d steer of :meth:`rolling_resistance` [N/rad, N, N m/rad]."""
        _, _, r_s, x_s, y_s = self._rolling_sums
        c, sn = math.cos(steer), math.sin(steer)
        return sn * r_s, -c * r_s, -c * x_s - sn * y_s
