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
"""Quasi-static slip model: equilibrium of the plowing unit (docs/model.md §5, paper eqs. 2, 8).

With a locked drive one slip field (delta, nu, k) serves both sides (coupling eq. 8) and three
equations fix it::

    sum F_x:  F_x,friction - sum f_i N_i + F_x,hitch = 0
    sum F_y:  F_y,friction             + F_y,hitch = 0
    sum M_C:  M_friction + sum y_i f_i N_i + M_K   = 0

An open differential adds the side speed offset eps_d (right side r = 1 + eps_d, left
r = 1 - eps_d) and the equation "equal drive force on both sides" (docs/model.md §9). The exact
feed-forward (docs/model.md §8) fixes k = 0 and solves for the control instead.

The unknowns are solved by a damped Newton method (Levenberg-Marquardt fallback) with the
analytic Jacobian of the quadrature; a cold start uses the straight-line slip and a secant probe
of the lateral and yaw stiffness, since at nu = k = 0 the elastic law's lateral stiffness
vanishes (mu_y ~ |sigma_y|) and a plain Newton step from there stalls.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Literal

import numpy as np

from plow_slip_ros.model.backend import selected_kernels
from plow_slip_ros.model.contact import ContactModel, FrictionResult, Quadrature, build_patches
from plow_slip_ros.model.loads import HitchLoad
from plow_slip_ros.model.params import Params
from plow_slip_ros.model.running_gear import RunningGear, running_gear

Status = Literal['ok', 'limit_exceeded', 'not_converged']
STRAIGHT_TOLERANCE = 1e-12  # [1/m] |k| below this is straight motion (radius > 1e12 m)

_BOUNDS = {  # unknown: (low, high)
    'delta': (-0.999, 0.999), 'nu': (-10.0, 10.0), 'k': (-50.0, 50.0),
    'diff': (-0.9, 0.9), 'steer': (-0.7, 0.7), 'track': (-0.5, 0.5)}


@dataclass(frozen=True)
class SolverRecord:
    """How the solver reached a state (after scipy's ``OptimizeResult``).

    ``x`` are the unknowns named by ``unknowns`` in the solver's scaling: (delta, nu, k l)
    with l = :attr:`SlipModel.length_scale`, the control in place of k l for the exact
    feed-forward, and eps_d appended for an open differential. ``jacobian`` is d r / d x of
    the scaled residual r = (F_x / G, F_y / G, M_C / (G l)[, drive difference / G]) at ``x``
    and ``load_vector`` the load (F_x, F_y, M_C) [N, N, N m] it was solved for (bias
    included); together they warm-start the next solve.
    """

    unknowns: tuple[str, ...] = ()
    nfev: int = 0                 # residual evaluations of this solve
    iterations: int = 0           # Newton iterations
    residual_norm: float = math.nan   # |r| at x
    x: np.ndarray | None = field(default=None, repr=False, compare=False)
    jacobian: np.ndarray | None = field(default=None, repr=False, compare=False)
    load_vector: np.ndarray | None = field(default=None, repr=False, compare=False)


@dataclass(frozen=True)
class SlipState:
    """Result of one solve: the slip field and what follows from it (docs/model.md §2).

    The numbers are NaN unless ``status == 'ok'``; ``message`` says why. ``solver`` records
    how the solver got there (None for a state not made by the solver).
    """

    status: Status
    message: str
    longitudinal_slip: float      # delta [1]
    lateral_slip: float           # nu [1]
    yaw_rate_per_speed: float     # k [1/m]
    steering_angle: float         # delta_s [rad] the control used (or solved for)
    track_speed_ratio: float      # eps [1] the control used (or solved for)
    differential_ratio: float     # eps_d [1], 0 for a locked drive
    side_loads: dict[str, float]  # normal load of each side [N]
    friction_utilisation: float   # dissipation / its rigid-plastic limit, in [0, 1]
    solver: SolverRecord | None = None

    @property
    def success(self) -> bool:
        """True when the state is an equilibrium."""
        return self.status == 'ok'

    @property
    def curvature(self) -> float:
        """Curvature of C's path kappa = k / sqrt((1 - delta)^2 + nu^2) [1/m]."""
        return self.yaw_rate_per_speed / math.hypot(1.0 - self.longitudinal_slip,
                                                    self.lateral_slip)

    @property
    def straight(self) -> bool:
        """True for straight motion: |k| below :data:`STRAIGHT_TOLERANCE` (round-off of 0)."""
        return abs(self.yaw_rate_per_speed) < STRAIGHT_TOLERANCE

    @property
    def radius(self) -> float:
        """Radius rho = 1/kappa [m], inf when straight, NaN when not solved."""
        kappa = self.curvature
        if math.isnan(kappa):
            return math.nan
        return math.inf if self.straight else 1.0 / kappa

    @property
    def drift_angle(self) -> float:
        """Drift (crab) angle psi = atan2(nu, 1 - delta) [rad]."""
        return math.atan2(self.lateral_slip, 1.0 - self.longitudinal_slip)

    @property
    def speed_ratio(self) -> float:
        """Speed of C over running-gear speed, V / V_t = sqrt((1 - delta)^2 + nu^2)."""
        return math.hypot(1.0 - self.longitudinal_slip, self.lateral_slip)

    @property
    def pole(self) -> tuple[float, float] | None:
        """Instantaneous sliding centre O = (-nu/k, -delta/k) in base_link [m], or None."""
        k = self.yaw_rate_per_speed
        if not self.success or self.straight:
            return None
        return (-self.lateral_slip / k, -self.longitudinal_slip / k)

    @property
    def traction_margin(self) -> float:
        """1 - friction utilisation: 0 at the limit load, 1 unloaded."""
        return 1.0 - self.friction_utilisation


def _solve_linear(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Solve a x = b (``np.linalg.solve``), in closed form for the solver's 3 x 3 systems.

    x = adj(a) b / det(a) on Python floats (the cofactor expansion; the solver's systems are
    well conditioned), a fraction of ``np.linalg.solve``'s call overhead; other sizes go to
    numpy. ``b`` is a vector or a 3 x m matrix.

    Raises:
        numpy.linalg.LinAlgError: ``a`` is singular (a zero or non-finite determinant).
    """
    if a.shape != (3, 3):
        return np.linalg.solve(a, b)
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = a.tolist()
    c00 = a11 * a22 - a12 * a21
    c01 = a12 * a20 - a10 * a22
    c02 = a10 * a21 - a11 * a20
    det = a00 * c00 + a01 * c01 + a02 * c02
    if det == 0.0 or not math.isfinite(det):
        raise np.linalg.LinAlgError('Singular matrix')
    inv = 1.0 / det
    adj = ((c00, a02 * a21 - a01 * a22, a01 * a12 - a02 * a11),
           (c01, a00 * a22 - a02 * a20, a02 * a10 - a00 * a12),
           (c02, a01 * a20 - a00 * a21, a00 * a11 - a01 * a10))
    if b.ndim == 1:
        b0, b1, b2 = b.tolist()
        return np.array([(r0 * b0 + r1 * b1 + r2 * b2) * inv for r0, r1, r2 in adj])
    return (np.array(adj) @ b) * inv


def _failed(status: Status, message: str, side_loads: dict[str, float], nfev: int = 0,
            iterations: int = 0, residual: float = math.nan,
            unknowns: tuple[str, ...] = ()) -> SlipState:
    nan = math.nan
    return SlipState(status=status, message=message, longitudinal_slip=nan, lateral_slip=nan,
                     yaw_rate_per_speed=nan, steering_angle=nan, track_speed_ratio=nan,
                     differential_ratio=nan, side_loads=side_loads, friction_utilisation=nan,
                     solver=SolverRecord(unknowns=unknowns, nfev=nfev, iterations=iterations,
                                         residual_norm=residual))


@dataclass
class _Call:
    """What one solve carries down its own call chain (never the instance: re-entrancy)."""

    fixed: dict[str, float]       # the controls that are not unknowns: {'steer', 'track'}
    evaluations: int = 0          # residual evaluations of this solve, nested ones included


class SlipModel:
    """The equilibrium problem of one tractor: precomputed patches, solve per load.

    Re-entrant: a solve keeps its controls in its own call chain, so one instance (shared by
    :func:`model_for`) serves interleaved solves with different controls. Only the counter
    :attr:`evaluations` and lazily built caches live on the instance.
    """

    def __init__(self, params: Params, quadrature: Quadrature = Quadrature(),
                 kernels: str | None = None) -> None:
        """Build the contact model of ``params``.

        ``kernels`` is ``compiled`` or ``reference`` (:mod:`~plow_slip_ros.model.backend`;
        None: the environment's ``PLOW_SLIP_KERNELS``, default ``compiled``).
        """
        self.params = params
        self.gear: RunningGear = running_gear(params)
        self.patches = build_patches(params)
        self.contact = ContactModel(self.patches, quadrature, kernels)
        self.kernels = self.contact.kernels
        self._bounds: dict[tuple[str, ...], tuple[np.ndarray, ...]] = {}
        self.weight = params.tractor.weight
        p = self.patches
        # length that makes k dimensionless in the unknowns: about the patch extent
        self.length_scale = float(max(np.max(np.abs(p.center_x) + p.half_length),
                                      params.tractor.gauge / 2))
        self.side_loads = {side: float(p.normal_load[p.side_sign == sign].sum())
                           for side, sign in (('left', 1.0), ('right', -1.0))}
        self.friction_capacity = float(np.sum(np.maximum(p.mu_x, p.mu_y) * p.normal_load))
        self.rolling_total = float(np.sum(p.rolling_resistance * p.normal_load))
        self.evaluations = 0          # residual evaluations of this model, all solves
        self._scale = np.array([self.weight, self.weight, self.weight * self.length_scale])
        self._hull = None

    # -- the equations --------------------------------------------------------------------
    def _unknowns(self, feedforward: bool) -> tuple[str, ...]:
        names = ['delta', 'nu', 'k']
        if feedforward:
            names[2] = self.gear.unknown
        if self.params.tractor.drive == 'open_differential':
            names.append('diff')
        return tuple(names)

    def default_controls(self) -> dict[str, float]:
        """The control inputs of the parameters: {'steer': rad, 'track': ratio}."""
        return self.gear.fixed_controls(self.gear.control_of(self.params))

    def _controls(self, values: dict[str, float]) -> tuple[float, float, float]:
        return values.get('steer', 0.0), values.get('track', 0.0), values.get('diff', 0.0)

    def _values(self, names: tuple[str, ...], x: np.ndarray,
                fixed: dict[str, float]) -> dict[str, float]:
        """The unknowns ``x`` by name over the ``fixed`` controls, k back in [1/m]."""
        values = dict(fixed)
        values.update(zip(names, x.tolist()))
        values['k'] = values.get('k', 0.0) / self.length_scale
        return values

    def friction(self, values: dict[str, float], *, jacobian: bool = False,
                 coulomb: bool = False, steer_derivative: bool = False) -> FrictionResult:
        """Friction resultants for a dict of unknowns (delta, nu, k [1/m], steer, track, diff)."""
        steer, track, diff = self._controls(values)
        eps = track + diff
        return self.contact.evaluate(values['delta'], values['nu'], values['k'], steer,
                                     -eps, eps, jacobian=jacobian, coulomb=coulomb,
                                     steer_derivative=steer_derivative)

    def _residual(self, names: tuple[str, ...], x: np.ndarray, load: np.ndarray,
                  jacobian: bool, call: _Call
                  ) -> tuple[np.ndarray, np.ndarray | None, FrictionResult | None]:
        self.evaluations += 1
        call.evaluations += 1
        if self.contact.kernel_data is not None:     # compiled: r and J only, no resultants
            import plow_slip_ros.model.compiled as compiled
            data, rule_l, rule_w, line, elastic, rolling = self.contact.kernel_data
            r, jac, analytic, _, _ = compiled.residual(
                self._codes(names), np.ascontiguousarray(x, dtype=float),
                np.ascontiguousarray(load, dtype=float), bool(jacobian), call.fixed['steer'],
                call.fixed['track'], self.weight, self.length_scale, data, rule_l, rule_w,
                line, elastic, rolling)
            return r, (jac if analytic else None), None
        values = self._values(names, x, call.fixed)
        steer = values.get('steer', 0.0)
        open_diff = 'diff' in names
        analytic = jacobian and not open_diff
        with_steer = analytic and 'steer' in names
        fr = self.friction(values, jacobian=analytic, steer_derivative=with_steer)
        rx, ry, rm = self.contact.rolling_resistance(steer)
        g = self.weight
        gl = g * self.length_scale
        res = [(fr.force_x + rx + load[0]) / g, (fr.force_y + ry + load[1]) / g,
               (fr.moment + rm + load[2]) / gl]
        if open_diff:
            left = self.patches.side_sign > 0
            res.append((fr.patch_f_long[left].sum() - fr.patch_f_long[~left].sum()) / g)
        jac = None
        if analytic and fr.jacobian is not None:
            j = fr.jacobian
            jac = np.empty((3, len(names)))
            for i, n in enumerate(names):
                if n == 'delta':
                    jac[:, i] = j[:, 0]
                elif n == 'nu':
                    jac[:, i] = j[:, 1]
                elif n == 'k':
                    jac[:, i] = j[:, 2] / self.length_scale
                elif n == 'track':
                    jac[:, i] = j[:, 4] - j[:, 3]
                else:   # 'steer': the wheel-frame rotation and the rolling resistance's turn
                    jac[:, i] = fr.steer_jacobian + np.array(
                        self.contact.rolling_resistance_derivative(steer))
            jac /= self._scale[:, None]
        return np.array(res), jac, fr

    def _codes(self, names: tuple[str, ...]) -> np.ndarray:
        """The kernels' codes of the unknowns ``names`` (:data:`compiled.CODES`)."""
        return self._limits(names)[2]

    def _limits(self, names: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The bounds (lo, hi) and the kernel codes of the unknowns ``names`` (kept)."""
        bounds = self._bounds.get(names)
        if bounds is None:
            import plow_slip_ros.model.compiled as compiled
            bounds = (np.array([_BOUNDS[n][0] for n in names]),
                      np.array([_BOUNDS[n][1] for n in names]),
                      np.array([compiled.CODES[n] for n in names], dtype=np.int64))
            self._bounds[names] = bounds
        return bounds

    def _jacobian_fd(self, names, x, load, r0, call: _Call) -> np.ndarray:
        jac = np.empty((len(r0), len(x)))
        for i in range(len(x)):
            h = 1e-7 * max(1.0, abs(x[i]))
            xp = x.copy()
            xp[i] += h
            jac[:, i] = (self._residual(names, xp, load, False, call)[0] - r0) / h
        return jac

    # -- the solver -----------------------------------------------------------------------
    def solve(self, load: HitchLoad, guess: SlipState | None = None, *,
              feedforward: bool = False, steering_angle: float | None = None,
              track_speed_ratio: float | None = None,
              bias: tuple[float, float, float] = (0.0, 0.0, 0.0),
              tol: float = 1e-9, max_iter: int = 60) -> SlipState:
        """Solve the equilibrium for ``load`` (docs/model.md §5).

        Args:
            load: the hitch load on the tractor.
            guess: a previous state (warm start); its unknowns must match.
            feedforward: solve for the control that makes k = 0 (docs/model.md §8).
            steering_angle: the control input for this solve [rad] (default: the parameter).
            track_speed_ratio: likewise for a crawler.
            bias: an extra load (F_x, F_y, M_C) on the tractor [N, N, N m], e.g. the lumped
                side difference estimated online (docs/model.md §10).
            tol: tolerance on |residual|/G.
            max_iter: Newton iterations at most.

        Returns:
            A :class:`SlipState`; ``status`` is ``ok``, ``limit_exceeded`` (no equilibrium:
            the demanded force exceeds what friction can give) or ``not_converged``.
        """
        names = self._unknowns(feedforward)
        fixed = self.default_controls()
        if steering_angle is not None:
            fixed['steer'] = float(steering_angle)
        if track_speed_ratio is not None:
            fixed['track'] = float(track_speed_ratio)
        call = _Call(fixed)
        vec = np.array([load.force[0] + bias[0], load.force[1] + bias[1],
                        load.moment_about_c + bias[2]])
        demand = math.hypot(load.force[0], load.force[1])
        if demand > self.friction_capacity + self.rolling_total:
            return _failed('limit_exceeded', f'hitch force {demand:.0f} N exceeds the friction '
                           f'capacity {self.friction_capacity:.0f} N', self.side_loads,
                           unknowns=names)
        if self.contact.kernel_data is not None:
            return self._solve_compiled(names, fixed, call, vec, guess, feedforward, tol,
                                        max_iter)
        lo = np.array([_BOUNDS[n][0] for n in names])
        hi = np.array([_BOUNDS[n][1] for n in names])
        use_fd = 'diff' in names        # the open differential's equation: FD Jacobian
        jac = None
        stale = False
        record = guess.solver if guess is not None else None
        if guess is not None and guess.success and record is not None \
                and record.unknowns == names and record.x is not None:
            x = record.x.copy()
            if record.jacobian is not None and record.load_vector is not None:
                # first-order predictor along the load change, then chord steps with the
                # previous Jacobian until they stop converging fast
                jac, stale = record.jacobian, True
                dload = np.zeros(len(names))
                dload[:3] = (vec - record.load_vector) / np.array(
                    [self.weight, self.weight, self.weight * self.length_scale])
                try:
                    x = x - _solve_linear(jac, dload)
                except np.linalg.LinAlgError:
                    x = record.x.copy()
        else:
            x = self._cold_start(names, vec, feedforward, call)
        x = np.minimum(np.maximum(x, lo), hi)
        # the stored Jacobian served the predictor; with an analytic one at hand the first
        # evaluation refreshes it (Newton converges quadratically; chord steps only linearly)
        refresh = not use_fd
        r, jac_new, fr = self._residual(names, x, vec, refresh, call)
        if refresh:
            jac, stale = jac_new, False
        norm = math.sqrt(float(np.dot(r, r)))
        damping = 0.0
        it = 0
        while not norm <= tol and it < max_iter:     # a NaN residual never converges
            it += 1
            if jac is None:
                if use_fd:
                    jac = self._jacobian_fd(names, x, vec, r, call)
                else:
                    r, jac, fr = self._residual(names, x, vec, True, call)
                stale = False
            step = self._step(jac, r, damping)
            t = 1.0
            accepted = False
            for _ in range(1 if stale else 12):
                # trial points without the Jacobian: it is computed only if another step is due
                x_new = np.minimum(np.maximum(x + t * step, lo), hi)
                r_new, _, fr_new = self._residual(names, x_new, vec, False, call)
                n_new = math.sqrt(float(np.dot(r_new, r_new)))
                if n_new < (1.0 - 1e-4 * t) * norm or n_new <= tol:
                    accepted = True
                    break
                t *= 0.5
            if not accepted:
                if stale:
                    jac, stale = None, False
                    continue
                if damping > 1e6:
                    break
                damping = max(10.0 * damping, 1e-6)
                continue
            damping = damping / 10.0 if damping > 1e-9 else 0.0
            fast = n_new < 0.05 * norm
            x, r, fr, norm = x_new, r_new, fr_new, n_new
            if not (stale and fast):
                jac, stale = (jac, True) if fast else (None, False)
        nfev = call.evaluations
        values = self._values(names, x, fixed)
        at_bound = (x[0] <= lo[0] + 1e-9) or (x[0] >= hi[0] - 1e-9) or bool(
            np.any((np.abs(x[1:]) >= np.abs(hi[1:]) - 1e-9)))
        if not norm <= max(tol, 1e-8):
            if at_bound or self.beyond_limit(vec, fixed['steer']):
                return _failed('limit_exceeded', 'no equilibrium: the slip runs to its bound '
                               f'({", ".join(names)} = {np.round(x, 4).tolist()})',
                               self.side_loads, nfev, it, norm, names)
            return _failed('not_converged', f'residual {norm:.2e} after {it} iterations',
                           self.side_loads, nfev, it, norm, names)
        steer, track, diff = self._controls(values)
        util = fr.dissipation / fr.dissipation_limit if fr.dissipation_limit > 0 else 0.0
        return SlipState(status='ok', message='converged', longitudinal_slip=values['delta'],
                         lateral_slip=values['nu'], yaw_rate_per_speed=values['k'],
                         steering_angle=steer, track_speed_ratio=track, differential_ratio=diff,
                         side_loads=self.side_loads, friction_utilisation=float(min(util, 1.0)),
                         solver=SolverRecord(unknowns=names, nfev=nfev, iterations=it,
                                             residual_norm=norm, x=x, jacobian=jac,
                                             load_vector=vec))

    def _solve_compiled(self, names: tuple[str, ...], fixed: dict[str, float], call: _Call,
                        vec: np.ndarray, guess: SlipState | None, feedforward: bool,
                        tol: float, max_iter: int) -> SlipState:
        """:meth:`solve` from its start point on by :func:`~plow_slip_ros.model.compiled.newton`.

        The same iteration as the reference loop (predictor, chord steps, line search,
        Levenberg-Marquardt fallback) in one compiled call; the cold start stays in Python.
        """
        import plow_slip_ros.model.compiled as compiled
        lo, hi, codes = self._limits(names)
        record = guess.solver if guess is not None else None
        predict = False
        n = len(names)
        prev_jac, prev_load = np.zeros((n, n)), np.zeros(3)
        if guess is not None and guess.success and record is not None \
                and record.unknowns == names and record.x is not None:
            x0 = np.ascontiguousarray(record.x, dtype=float)
            if record.jacobian is not None and record.load_vector is not None:
                predict = True
                prev_jac = np.ascontiguousarray(record.jacobian, dtype=float)
                prev_load = np.ascontiguousarray(record.load_vector, dtype=float)
        else:
            x0 = np.ascontiguousarray(self._cold_start(names, vec, feedforward, call),
                                      dtype=float)
        data, rule_l, rule_w, line, elastic, rolling = self.contact.kernel_data
        x, _, norm, it, nfev, has_jac, jac, diss, limit = compiled.newton(
            codes, x0, prev_jac, prev_load, predict, vec, lo, hi, float(tol), int(max_iter),
            float(fixed['steer']), float(fixed['track']), self.weight, self.length_scale,
            data, rule_l, rule_w, line, elastic, rolling)
        self.evaluations += nfev
        call.evaluations += nfev
        nfev = call.evaluations
        if not norm <= max(tol, 1e-8):
            at_bound = (x[0] <= lo[0] + 1e-9) or (x[0] >= hi[0] - 1e-9) or bool(
                np.any((np.abs(x[1:]) >= np.abs(hi[1:]) - 1e-9)))
            if at_bound or self.beyond_limit(vec, fixed['steer']):
                return _failed('limit_exceeded', 'no equilibrium: the slip runs to its bound '
                               f'({", ".join(names)} = {np.round(x, 4).tolist()})',
                               self.side_loads, nfev, it, norm, names)
            return _failed('not_converged', f'residual {norm:.2e} after {it} iterations',
                           self.side_loads, nfev, it, norm, names)
        values = self._values(names, x, fixed)
        steer, track, diff = self._controls(values)
        util = diss / limit if limit > 0 else 0.0
        return SlipState(status='ok', message='converged', longitudinal_slip=values['delta'],
                         lateral_slip=values['nu'], yaw_rate_per_speed=values['k'],
                         steering_angle=steer, track_speed_ratio=track, differential_ratio=diff,
                         side_loads=self.side_loads, friction_utilisation=float(min(util, 1.0)),
                         solver=SolverRecord(unknowns=names, nfev=nfev, iterations=it,
                                             residual_norm=norm, x=x,
                                             jacobian=jac if has_jac else None,
                                             load_vector=vec))

    def beyond_limit(self, load: np.ndarray, steering_angle: float = 0.0) -> bool:
        """True when the load (F_x, F_y, M_C) lies outside what friction can resist at all.

        The rigid-plastic reactions R(n) of mechanisms n sampled over the sphere (docs/model.md §6)
        span the limit surface; the equilibrium needs friction = -(load + rolling resistance),
        which is tested against their convex hull. Used only after Newton failed, to tell a
        load beyond the limit from a numerical failure.

        Args:
            load: (F_x, F_y, M_C) on the tractor [N, N, N m].
            steering_angle: delta_s [rad] that turns the steered patches' rolling resistance.
        """
        if self._hull is None:
            from scipy.spatial import Delaunay
            a = np.linspace(-math.pi, math.pi, 49)[:-1]
            b = np.linspace(-math.pi / 2, math.pi / 2, 27)
            pts = []
            for bi in b:
                for ai in (a if abs(abs(bi) - math.pi / 2) > 1e-9 else a[:1]):
                    n = (math.cos(bi) * math.cos(ai), math.cos(bi) * math.sin(ai), math.sin(bi))
                    fr = self.contact.evaluate(n[0], n[1], n[2] / self.length_scale,
                                               coulomb=True)
                    pts.append((fr.force_x, fr.force_y, fr.moment))
            self._hull = Delaunay(np.array(pts) / self._scale)
        rx, ry, rm = self.contact.rolling_resistance(steering_angle)
        need = -(np.asarray(load[:3], dtype=float) + np.array([rx, ry, rm])) / self._scale
        return bool(self._hull.find_simplex(need) < 0)

    # -- sensitivities --------------------------------------------------------------------
    def bias_sensitivity(self, state: SlipState, *, refresh: bool = False) -> np.ndarray | None:
        """Sensitivity H = d(kappa, psi)/d(F_b, M_b) of a state to the bias (docs/model.md §10).

        The bias (0, F_b, M_b) is the extra load of :meth:`solve` (F_b [N] lateral at C, M_b
        [N m] about C). By the implicit function theorem on the scaled residual r(x, theta) = 0
        (x = (delta, nu, k l)[, eps_d], l = :attr:`length_scale`)::

            dx/dtheta = -J^{-1} dr/dtheta,   dr/dF_b = (0, 1/G, 0[, 0]),
                                             dr/dM_b = (0, 0, 1/(G l)[, 0])

        and the observables kappa = k / s, psi = atan2(nu, 1 - delta), s^2 = (1 - delta)^2 + nu^2
        have the derivative in (delta, nu, k l)::

            dkappa = (k (1 - delta) / s^3, -k nu / s^3, 1 / (l s)),
            dpsi   = (nu / s^2, (1 - delta) / s^2, 0)

        so H = d(kappa, psi)/dx[:3] @ dx/dtheta[:3] (rows kappa [1/m], psi [rad]; columns per
        N and per N m).

        By default J is the Jacobian the solver kept with the state (no evaluation): the one it
        last computed, which after chord steps belongs to an earlier Newton iterate, so H is
        then accurate to about 1 % of its largest entry. ``refresh`` evaluates J at the
        solution instead (one evaluation with the analytic Jacobian; forward differences
        for an open differential), giving the derivative of the solution itself.

        Args:
            state: an equilibrium solved for (delta, nu, k) (not the feed-forward inversion).
            refresh: evaluate the Jacobian at the solution rather than use the stored one.

        Returns:
            The 2 x 2 array H, or None when ``state`` carries no equilibrium Jacobian (not a
            success, or not made by the solver).

        Raises:
            numpy.linalg.LinAlgError: the equilibrium Jacobian is singular.
        """
        record = state.solver
        if not state.success or record is None or (record.jacobian is None and not refresh) \
                or record.x is None or record.unknowns[:3] != ('delta', 'nu', 'k'):
            return None
        jacobian = record.jacobian
        if refresh:
            call = _Call({'steer': state.steering_angle, 'track': state.track_speed_ratio})
            vec = record.load_vector if record.load_vector is not None else np.zeros(3)
            r, jacobian, _ = self._residual(record.unknowns, record.x, vec, True, call)
            if jacobian is None:     # the open differential's equation: no analytic column
                jacobian = self._jacobian_fd(record.unknowns, record.x, vec, r, call)
        d, nu, k = state.longitudinal_slip, state.lateral_slip, state.yaw_rate_per_speed
        one = 1.0 - d
        s2 = one * one + nu * nu
        s = math.sqrt(s2)
        dz_dx = np.array([[k * one / (s2 * s), -k * nu / (s2 * s), 1.0 / (self.length_scale * s)],
                          [nu / s2, one / s2, 0.0]])
        dr = np.zeros((len(record.x), 2))
        dr[1, 0] = 1.0 / self.weight
        dr[2, 1] = 1.0 / (self.weight * self.length_scale)
        dx = -_solve_linear(jacobian, dr)[:3]
        return dz_dx @ dx

    @staticmethod
    def _step(jac: np.ndarray, r: np.ndarray, damping: float) -> np.ndarray:
        """Newton step, or a Levenberg-Marquardt step with ``damping`` > 0."""
        if damping == 0.0:
            try:
                step = _solve_linear(jac, -r)
                if np.all(np.isfinite(step)):
                    return step
            except np.linalg.LinAlgError:
                pass
            damping = 1e-6
        jtj = jac.T @ jac
        diag = np.diag(np.diag(jtj)) + 1e-12 * np.eye(len(r))
        return np.linalg.solve(jtj + damping * diag, -jac.T @ r)

    def _cold_start(self, names: tuple[str, ...], load: np.ndarray,
                    feedforward: bool, call: _Call) -> np.ndarray:
        """Initial unknowns: straight-line slip plus a secant estimate of nu and k."""
        p = self.patches
        g = self.weight
        mu = float(np.sum(p.mu_x * p.normal_load)) / g
        lam = float(np.sum(p.lambda_x * p.normal_load)) / g
        f = self.rolling_total / g
        ratio = min(max((-load[0] / g + f) / mu, -0.95), 0.95)
        delta0 = lam * math.atanh(ratio) if lam > 0 else 0.05 * math.copysign(1.0, ratio)
        x = np.zeros(len(names))
        x[0] = delta0
        if feedforward:
            # the uncontrolled equilibrium, then the control corrected to first order
            fixed = call.fixed
            base = self.solve(HitchLoad((load[0], load[1]), (0.0, 0.0), load[2]),
                              steering_angle=fixed['steer'], track_speed_ratio=fixed['track'])
            call.evaluations += base.solver.nfev
            if base.success:
                x[0], x[1] = base.longitudinal_slip, base.lateral_slip
                x[2] = fixed[self.gear.unknown] + self.gear.first_order(base.curvature)
            return x
        # secant probe of the stiffnesses (the tangent ones vanish at zero slip: mu ~ |sigma|)
        probe = 0.02
        r0 = self._residual(names, x, load, False, call)[0]
        jac = np.eye(len(names))
        for i in range(min(3, len(names))):
            xp = x.copy()
            xp[i] += probe
            rp = self._residual(names, xp, load, False, call)[0]
            xm = x.copy()
            xm[i] -= probe
            rm = self._residual(names, xm, load, False, call)[0]
            jac[:, i] = (rp - rm) / (2 * probe)
        step = np.linalg.lstsq(jac[:3, :3], -r0[:3], rcond=1e-12)[0]
        if np.all(np.isfinite(step)):
            x[1:3] = np.clip(step[1:3], -1.0, 1.0)
            if abs(x[0]) < 1e-6:
                x[0] = float(np.clip(step[0], -0.5, 0.5))
        return x


def model_for(params: Params, quadrature: Quadrature = Quadrature(),
              kernels: str | None = None) -> SlipModel:
    """A cached :class:`SlipModel` (parameters are immutable, so they key the cache).

    ``kernels`` as for :class:`SlipModel` (None: ``PLOW_SLIP_KERNELS``); it keys the cache too.
    """
    return _cached_model(params, quadrature, selected_kernels(kernels))


@lru_cache(maxsize=32)
def _cached_model(params: Params, quadrature: Quadrature, kernels: str) -> SlipModel:
    return SlipModel(params, quadrature, kernels)


def solve(params: Params, load: HitchLoad, guess: SlipState | None = None, *,
          feedforward: bool = False, quadrature: Quadrature = Quadrature(),
          tol: float = 1e-9, max_iter: int = 60) -> SlipState:
    """Solve the quasi-static slip model for ``load`` (the convenience form of SlipModel)."""
    return model_for(params, quadrature).solve(load, guess, feedforward=feedforward, tol=tol,
                                               max_iter=max_iter)
