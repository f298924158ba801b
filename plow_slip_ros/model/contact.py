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
    ratio offset (r_side = 1 + eps_side); None when not requested.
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


class ContactModel:
    """Quadrature of the friction law over all patches of one tractor.

    The nodes of all patches live in flat arrays (patch-major); per-patch sums are one matrix
    product with the patch indicator. Without a pole inside any patch the nodes do not depend
    on the state and are cached.
    """

    def __init__(self, patches: Patches, quadrature: Quadrature = Quadrature()) -> None:
        """Precompute the rules; patches are fixed for the model's life."""
        self.patches = patches
        self.quadrature = quadrature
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
        self._rolling_sums = (  # unsteered F_x and M_C; steered sum f N, sum x f N, sum y f N
            float(-self._rolling[~steered].sum()),
            float((p.center_y[~steered] * self._rolling[~steered]).sum()),
            float(self._rolling[steered].sum()),
            float((p.center_x[steered] * self._rolling[steered]).sum()),
            float((p.center_y[steered] * self._rolling[steered]).sum()))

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

    def evaluate(self, delta: float, nu: float, k: float, steer: float = 0.0,
                 eps_left: float = 0.0, eps_right: float = 0.0, *,
                 jacobian: bool = False, coulomb: bool = False) -> FrictionResult:
        """Friction resultants for the slip field (delta, nu, k) (docs/model.md §2-3).

        Body-frame slip ratio at a node (gamma, eta) of a patch whose running gear moves at
        r V_t along its heading psi (psi = steer on steered patches): ::

            s_b = ((1 - delta) - k eta - r cos(psi),  nu + k gamma - r sin(psi))

        which is (-delta - k eta, nu + k gamma) for r = 1, psi = 0 (docs/model.md §2). The force
        law acts in the patch frame, s_w = R(-psi) s_b. ``coulomb`` evaluates the
        rigid-plastic limit (lambda = 0) of the same field (docs/model.md §6).
        """
        p = self.patches
        idx = self._patch_of_node
        rotated = steer != 0.0 and self._any_steered
        if rotated or eps_left != 0.0 or eps_right != 0.0:
            r = np.where(self._left, 1.0 + eps_left, 1.0 + eps_right)    # per patch
        else:
            r = None                            # every running gear at V_t: scalars below
        if rotated:
            psi = np.where(p.steered, steer, 0.0)
            c, s = np.cos(psi), np.sin(psi)
            ax = (1.0 - delta) - r * c          # s_b = (ax - k eta, ay + k gamma)
            ay = nu - r * s
        elif r is not None:
            c, s = 1.0, 0.0
            ax = (1.0 - delta) - r
            ay = nu - 0.0 * r
        else:
            c, s = 1.0, 0.0
            ax, ay = (1.0 - delta) - 1.0, nu    # the same rounding as (1 - delta) - r
        # pole of each patch's field in the patch frame: split the quadrature there
        nodes = self._unsplit
        if abs(k) > 1e-12:
            pole_x, pole_y = -ay / k - p.center_x, ax / k - p.center_y
            if rotated:
                pole_x, pole_y = c * pole_x + s * pole_y, -s * pole_x + c * pole_y
            in_l = np.abs(pole_x) < p.half_length * (1 - 1e-9)
            in_w = np.abs(pole_y) < p.half_width * (1 - 1e-9)
            if in_l.any() or (in_w.any() and not self.quadrature.line_contact):
                nodes = self._local_nodes(np.where(in_l, pole_x, 0.0),
                                          np.where(in_w, pole_y, 0.0))
        xi, zeta, dA = nodes
        unsplit = nodes is self._unsplit
        if rotated:
            cn, sn = c[idx], s[idx]
            gamma = self._cx + cn * xi - sn * zeta       # node in base_link
            eta = self._cy + sn * xi + cn * zeta
            sbx = ax[idx] - k * eta
            sby = ay[idx] + k * gamma
            swx = cn * sbx + sn * sby                     # patch frame
            swy = -sn * sbx + cn * sby
        else:
            if unsplit:     # the state-independent nodes: base_link coordinates cached
                gamma, eta = self._unsplit_body
            else:
                gamma = self._cx + xi
                eta = self._cy + zeta
            swx = (ax if r is None else ax[idx]) - k * eta
            swy = nu + k * gamma
        norm2 = swx * swx + swy * swy + _TINY
        inv = 1.0 / np.sqrt(norm2)
        mode_x, mode_y = ('coulomb', 'coulomb') if coulomb else self._modes
        gx, dgx = _saturation(swx, self._lamx, mode_x, jacobian)
        gy, dgy = _saturation(swy, self._lamy, mode_y, jacobian)
        mx, my = self._unsplit_mu if unsplit else (self._mux * dA, self._muy * dA)
        fwx = -mx * gx * inv
        fwy = -my * gy * inv
        if rotated:
            fbx = cn * fwx - sn * fwy
            fby = sn * fwx + cn * fwy
        else:
            fbx, fby = fwx, fwy
        rows = [fbx, fby, gamma * fby - eta * fbx,
                -(fwx * swx + fwy * swy), (mx * swx * swx + my * swy * swy) * inv]
        if jacobian:
            inv3 = inv / norm2
            # d f_w / d s_w per node, f_w = -mu g(s)/|s| q dA
            a11 = -mx * (dgx * inv - gx * swx * inv3)
            a12 = mx * gx * swy * inv3
            a21 = my * gy * swx * inv3
            a22 = -my * (dgy * inv - gy * swy * inv3)
            if rotated:   # body-frame Jacobian R A R^T
                t11, t12 = a11 * cn - a12 * sn, a11 * sn + a12 * cn
                t21, t22 = a21 * cn - a22 * sn, a21 * sn + a22 * cn
                a11, a12 = cn * t11 - sn * t21, cn * t12 - sn * t22
                a21, a22 = sn * t11 + cn * t21, sn * t12 + cn * t22
                dr = (-(a11 * cn + a12 * sn), -(a21 * cn + a22 * sn))
            else:
                dr = (-a11, -a21)
            # d s_b / d(delta, nu, k, r) = (-1, 0), (0, 1), (-eta, gamma), (-cos, -sin)
            for dfx, dfy in ((-a11, -a21), (a12, a22),
                             (a12 * gamma - a11 * eta, a22 * gamma - a21 * eta), dr):
                rows += [dfx, dfy, gamma * dfy - eta * dfx]
        sums = np.stack(rows) @ self._indicator     # (rows, P)
        jac = None
        if jacobian:
            jac = np.empty((3, 5))
            jac[:, :3] = sums[5:14].sum(axis=1).reshape(3, 3).T
            jac[:, 3] = sums[14:17][:, self._left].sum(axis=1)
            jac[:, 4] = sums[14:17][:, ~self._left].sum(axis=1)
        patch_fx, patch_fy, patch_m = sums[0], sums[1], sums[2]
        return FrictionResult(
            force_x=float(patch_fx.sum()), force_y=float(patch_fy.sum()),
            moment=float(patch_m.sum()), patch_fx=patch_fx, patch_fy=patch_fy,
            patch_moment=patch_m, patch_f_long=c * patch_fx + s * patch_fy,
            dissipation=float(sums[3].sum()), dissipation_limit=float(sums[4].sum()),
            jacobian=jac)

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
