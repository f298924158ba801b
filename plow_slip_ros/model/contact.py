"""Contact patches, normal loads and the friction law (MODEL.md §3-4, paper eqs. 3-7).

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

_TINY = 1e-300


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
    """Normal load of each side [N] under the roll alpha (paper eq. 6, MODEL.md §4).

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
    """Contact patches of the tracked or wheeled tractor (MODEL.md §4)."""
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
    """Quadrature of the friction law over all patches of one tractor."""

    def __init__(self, patches: Patches, quadrature: Quadrature = Quadrature()) -> None:
        """Precompute the rules; patches are fixed for the model's life."""
        self.patches = patches
        self.quadrature = quadrature
        self._rule_l = self._rule(*gauss_legendre(quadrature.n_long))
        self._rule_w = self._rule(*gauss_legendre(quadrature.n_lat))
        n_w = 1 if quadrature.line_contact else 2 * quadrature.n_lat
        p = patches
        self._rolling = p.rolling_resistance * p.normal_load
        self._rx = p.center_x[:, None, None]
        self._ry = p.center_y[:, None, None]
        self._q = p.pressure[:, None, None]
        self._mux = p.mu_x[:, None, None]
        self._muy = p.mu_y[:, None, None]
        self._lamx = np.broadcast_to(p.lambda_x[:, None, None],
                                     (p.count, 2 * quadrature.n_long, n_w))
        self._lamy = np.broadcast_to(p.lambda_y[:, None, None], self._lamx.shape)
        self._left = p.side_sign > 0
        self._any_steered = bool(np.any(p.steered))
        self._ones = np.ones(p.count)
        self._zeros = np.zeros(p.count)
        self._modes = (_mode(p.lambda_x), _mode(p.lambda_y))
        self._line_zeta = np.zeros((p.count, 1))
        self._line_w = 2 * p.half_width[:, None]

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

    @staticmethod
    def _nodes(half: np.ndarray, split: np.ndarray,
               rule: tuple[np.ndarray, ...]) -> tuple[np.ndarray, np.ndarray]:
        """Nodes and weights on [-h, h] split at ``split`` (per patch), shape (P, 2n)."""
        c_h, c_s, w_h, w_s = rule
        h = half[:, None]
        sp = split[:, None]
        return c_h * h + c_s * sp, w_h * h + w_s * sp

    def evaluate(self, delta: float, nu: float, k: float, steer: float = 0.0,
                 eps_left: float = 0.0, eps_right: float = 0.0, *,
                 jacobian: bool = False, coulomb: bool = False) -> FrictionResult:
        """Friction resultants for the slip field (delta, nu, k) (MODEL.md §2-3).

        Body-frame slip ratio at a node (gamma, eta) of a patch whose running gear moves at
        r V_t along its heading psi (psi = steer on steered patches): ::

            s_b = ((1 - delta) - k eta - r cos(psi),  nu + k gamma - r sin(psi))

        which is (-delta - k eta, nu + k gamma) for r = 1, psi = 0 (MODEL.md §2). The force
        law acts in the patch frame, s_w = R(-psi) s_b. ``coulomb`` evaluates the
        rigid-plastic limit (lambda = 0) of the same field (MODEL.md §6).
        """
        p = self.patches
        rotated = steer != 0.0 and self._any_steered
        r = np.where(self._left, 1.0 + eps_left, 1.0 + eps_right)
        if rotated:
            psi = np.where(p.steered, steer, 0.0)
            c, s = np.cos(psi), np.sin(psi)
            ax = (1.0 - delta) - r * c          # s_b = (ax - k eta, ay + k gamma)
            ay = nu - r * s
        else:
            c, s = self._ones, self._zeros
            ax = (1.0 - delta) - r
            ay = np.full(p.count, nu)
        # pole of each patch's field in the patch frame, used to split the quadrature
        if abs(k) > 1e-12:
            pole_x, pole_y = -ay / k - p.center_x, ax / k - p.center_y
            if rotated:
                pole_x, pole_y = c * pole_x + s * pole_y, -s * pole_x + c * pole_y
            split_l = np.where(np.abs(pole_x) < p.half_length * (1 - 1e-9), pole_x, 0.0)
            split_w = np.where(np.abs(pole_y) < p.half_width * (1 - 1e-9), pole_y, 0.0)
        else:
            split_l = split_w = self._zeros
        xi, wxi = self._nodes(p.half_length, split_l, self._rule_l)
        if self.quadrature.line_contact:
            zeta, wzeta = self._line_zeta, self._line_w
        else:
            zeta, wzeta = self._nodes(p.half_width, split_w, self._rule_w)
        xi = xi[:, :, None]
        zeta = zeta[:, None, :]
        dA = self._q * wxi[:, :, None] * wzeta[:, None, :]   # q dA [N]
        if rotated:
            cc, ss = c[:, None, None], s[:, None, None]
            gamma = self._rx + cc * xi - ss * zeta       # node in base_link
            eta = self._ry + ss * xi + cc * zeta
            sbx = ax[:, None, None] - k * eta
            sby = ay[:, None, None] + k * gamma
            swx = cc * sbx + ss * sby                     # patch frame
            swy = -ss * sbx + cc * sby
        else:
            gamma = self._rx + xi            # (P, n, 1): broadcasting does the tensor rule
            eta = self._ry + zeta            # (P, 1, m)
            swx = ax[:, None, None] - k * eta   # (P, 1, m)
            swy = nu + k * gamma                # (P, n, 1)
        norm2 = swx * swx + swy * swy + _TINY
        inv = 1.0 / np.sqrt(norm2)
        mode_x, mode_y = ('coulomb', 'coulomb') if coulomb else self._modes
        gx, dgx = _saturation(swx, self._lamx, mode_x, jacobian)
        gy, dgy = _saturation(swy, self._lamy, mode_y, jacobian)
        mx = self._mux * dA
        my = self._muy * dA
        fwx = -mx * gx * inv
        fwy = -my * gy * inv
        if rotated:
            fbx = cc * fwx - ss * fwy
            fby = ss * fwx + cc * fwy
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
                t11, t12 = a11 * cc - a12 * ss, a11 * ss + a12 * cc
                t21, t22 = a21 * cc - a22 * ss, a21 * ss + a22 * cc
                a11, a12 = cc * t11 - ss * t21, cc * t12 - ss * t22
                a21, a22 = ss * t11 + cc * t21, ss * t12 + cc * t22
            # d s_b / d(delta, nu, k, r) = (-1, 0), (0, 1), (-eta, gamma), (-cos, -sin)
            for dsx, dsy in ((-1.0, 0.0), (0.0, 1.0), (-eta, gamma)):
                dfx = a11 * dsx + a12 * dsy
                dfy = a21 * dsx + a22 * dsy
                rows += [dfx, dfy, gamma * dfy - eta * dfx]
            if rotated:
                cc, ss = c[:, None, None], s[:, None, None]
                dfx, dfy = -(a11 * cc + a12 * ss), -(a21 * cc + a22 * ss)
            else:
                dfx, dfy = -a11, -a21
            rows += [dfx, dfy, gamma * dfy - eta * dfx]
        sums = np.stack(rows).reshape(len(rows), p.count, -1).sum(axis=2)   # (rows, P)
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

        Its moment about C is +y_i f_i N_i for an unsteered patch (MODEL.md §4).
        """
        p = self.patches
        psi = np.where(p.steered, steer, 0.0)
        fx = -self._rolling * np.cos(psi)
        fy = -self._rolling * np.sin(psi)
        m = p.center_x * fy - p.center_y * fx
        return float(fx.sum()), float(fy.sum()), float(m.sum())
