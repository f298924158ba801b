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
"""Soil calibration from a season: the furrow side's soil difference that explains the motion.

Input: the segment table of a batch (:mod:`plow_slip_ros.tools.batch`): per segment of a bag
(10 s) the means while moving of the hitch wrench in base_link (F_x, F_y, T_z at the sensor
point), of the steering angle and of the odometry's curvature kappa_m = omega / V and drift
angle psi_m = atan2(v, u), with their standard deviations s and sample counts n.

Unknowns: theta = (d_mu, d_f), the furrow side's friction and rolling-resistance difference
from the land side (docs/model.md §3-4, side ``field.furrow_side``)::

    mu_x,furrow = mu_x,land + d_mu      mu_y,furrow = mu_y,land + d_mu
    f_furrow    = f_land + d_f

everything else (the land side, lambda, the patch lengthening, the tractor) stays the preset's:
yaw rate and drift only see the difference of the sides, not their level.

Fit (weighted least squares, ``scipy.optimize.least_squares``)::

    r_i(theta) = [(kappa(theta; L_i, c_i) - kappa_m,i) / sigma_kappa,i,
                  (psi(theta; L_i, c_i)   - psi_m,i)   / sigma_psi,i]
    sigma_i^2 = s_i^2 / n_eff,i + floor^2,    n_eff,i = n_i / CORRELATION_SAMPLES
    r_prior   = (d_mu - d_mu,preset) / PRIOR_MU_STD
    min_theta  sum_i |r_i|^2 + r_prior^2

where kappa, psi = atan2(nu, 1 - delta) come from the equilibrium
(:meth:`plow_slip_ros.model.SlipModel.solve`, no bias) at the segment's mean load L_i and
control c_i. The floor (:data:`CURVATURE_FLOOR`, :data:`DRIFT_FLOOR`) is the model's error on
a 10 s mean: without it a few long segments would claim a precision the quasi-static model
does not have. The weak prior on d_mu keeps the fit defined on a season with one operating
point (there yaw rate and drift hardly tell d_mu from d_f, docs/model.md §10); with varied drafts
the data dominate. Covariance: C = (J^T J)^{-1} max(1, chi^2 / dof) at the optimum.

The fit is bounded by the parameters' ranges (:func:`theta_bounds`: the furrow side's mu_x, mu_y
and f = the land side's + theta stay within :data:`~plow_slip_ros.model.params.PARAMETER_SPECS`)
and refused (:class:`CalibrationRefused`, unless ``force``) when it does not explain the data:

- chi^2 / dof > :data:`MAX_CHI2_PER_DOF` (the tables contradict each other or the preset), or
- a parameter ends at its bound (within :data:`BOUND_TOLERANCE`): the model explains the data
  only beyond the parameter's physical range, and its +- (from the Jacobian at the bound)
  means nothing.

The input rows are checked first: a NaN or infinite value in a used column is bad input,
named by its row (:func:`segments_from_rows`); only the segments of the preset's tractor kind
are used (:func:`rows_of_kind`).

Soil change along the field: with d_mu held, d_f is fitted per segment (d_f,i +- sigma_i,
located by the segment's odometry x); the best single step in x (weighted means before and
after) is reported when it lowers chi^2 by more than :data:`CHANGE_CHI2` and the step exceeds
three standard errors. The parameter file holds one soil per side: it gets the whole-season
fit, and the step is reported beside it.

The simulator (:mod:`plow_slip_ros.sim`) defines the same rolling resistance f (a force
-f N along each patch's heading), so d_f compares directly with f_right - f_left of its
soils; its friction is Mohr-Coulomb, tau_max = c + p tan(phi): equal c and phi on both sides
mean d_mu = 0.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from plow_slip_ros.errors import InputError
from plow_slip_ros.model.params import PARAMETER_SPECS

#: Model error floors on a segment's mean: curvature [1/m] and drift angle [rad].
CURVATURE_FLOOR = 5e-4
DRIFT_FLOOR = 2e-3
#: Odometry samples per independent sample (50 Hz odometry, ~0.2 s correlation).
CORRELATION_SAMPLES = 10.0
#: Prior std of d_mu about the preset's difference [1].
PRIOR_MU_STD = 0.1
#: Least odometry samples of a segment to be used.
MIN_SAMPLES = 50
#: chi^2 reduction that reports a soil change along the field.
CHANGE_CHI2 = 25.0
#: Largest chi^2 / dof of an accepted fit (a consistent season: about 1 to 4).
MAX_CHI2_PER_DOF = 10.0
#: A fitted difference this close to its bound is at the bound [1].
BOUND_TOLERANCE = 1e-4
#: Columns of a segment row the fit uses, each finite when given.
NUMERIC_COLUMNS = ('samples', 'force_x', 'force_y', 'torque_z', 'measured_curvature',
                   'measured_drift', 'measured_curvature_std', 'measured_drift_std',
                   'steering_angle', 'sensor_x', 'sensor_y', 'x_start', 'x_end')


class CalibrationRefused(InputError):
    """The fit does not explain the data (chi^2 / dof, a parameter at its bound)."""


@dataclass(frozen=True)
class SegmentData:
    """One segment's measurements (the columns of the batch's segment table)."""

    bag: str
    x: float                        # [m] odometry x at the segment's middle
    load: tuple[float, float, float]   # F_x, F_y [N], T_z [N m] in base_link
    point: tuple[float, float]      # [m] the load point (wrench sensor)
    control: float | None           # steering angle [rad] (None: the preset's control)
    curvature: float                # measured omega / V [1/m]
    drift: float                    # measured atan2(v, u) [rad]
    sigma: tuple[float, float]      # [1/m], [rad]


@dataclass(frozen=True)
class SoilChangeFit:
    """A step of d_f along the field."""

    x: float                        # [m] odometry x of the step
    before: float
    after: float
    before_std: float
    after_std: float
    chi2_drop: float


@dataclass(frozen=True)
class Calibration:
    """The fitted side difference and its uncertainty."""

    furrow_side: str
    land_side: str
    d_mu: float
    d_f: float
    d_mu_std: float
    d_f_std: float
    correlation: float
    preset_d_mu: float
    preset_d_f: float
    chi2: float
    dof: int
    segments: int
    bags: int
    change: SoilChangeFit | None
    params: Any                       # the fitted Params
    problems: tuple[str, ...] = ()    # why it would be refused (kept with force=True)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready values."""
        out = {k: getattr(self, k) for k in self.__dataclass_fields__
               if k not in ('params', 'change')}
        out['problems'] = list(self.problems)
        out['change'] = None if self.change is None else dict(vars(self.change))
        return out


def _finite_row(i: int, r: Mapping[str, Any]) -> None:
    for k in NUMERIC_COLUMNS:
        v = r.get(k)
        if v is not None and not (isinstance(v, (int, float)) and math.isfinite(v)):
            raise InputError(f'bad input: row {i} (bag {r.get("bag")}, segment '
                             f'{r.get("segment")}): {k} = {v!r} (must be a finite number)')


def rows_of_kind(rows: Sequence[Mapping[str, Any]], kind: str) -> list[Mapping[str, Any]]:
    """The rows of tractor kind ``kind`` ('wheeled', 'tracked'), the others left out.

    Raises:
        InputError: No row is of that kind.
    """
    kept = [r for r in rows if r.get('kind') == kind]
    if rows and not kept:
        found = sorted({str(r.get('kind')) for r in rows})
        raise InputError(f'no {kind} segment: the inputs are {", ".join(found)} (a preset of '
                         'their kind is needed: --config)')
    return kept


def segments_from_rows(rows: Sequence[Mapping[str, Any]], field: str | None = None
                       ) -> list[SegmentData]:
    """The usable segments of batch segment rows (``field``: a substring of the bag path).

    A segment is usable with its measurements while moving (no null in them) and
    :data:`MIN_SAMPLES` odometry samples.

    Raises:
        InputError: A value of :data:`NUMERIC_COLUMNS` is NaN, infinite or not a number
            ('bad input: row N', counted from 0 in the rows given).
    """
    out = []
    for i, r in enumerate(rows):
        if field is not None and field not in str(r['bag']):
            continue
        _finite_row(i, r)
        need = ('samples', 'force_x', 'force_y', 'torque_z', 'measured_curvature',
                'measured_drift', 'measured_curvature_std', 'measured_drift_std')
        if any(r.get(k) is None for k in need) or r['samples'] < MIN_SAMPLES:
            continue
        n_eff = max(r['samples'] / CORRELATION_SAMPLES, 1.0)
        sk = math.sqrt(r['measured_curvature_std'] ** 2 / n_eff + CURVATURE_FLOOR ** 2)
        sp = math.sqrt(r['measured_drift_std'] ** 2 / n_eff + DRIFT_FLOOR ** 2)
        x = 0.5 * ((r.get('x_start') or 0.0) + (r.get('x_end') or 0.0))
        out.append(SegmentData(str(r['bag']), x, (r['force_x'], r['force_y'], r['torque_z']),
                               (r['sensor_x'], r['sensor_y']), r.get('steering_angle'),
                               r['measured_curvature'], r['measured_drift'], (sk, sp)))
    return out


def sides(params: Any) -> tuple[str, str]:
    """(furrow side, land side) of ``params``."""
    furrow = params.field.furrow_side
    return furrow, 'left' if furrow == 'right' else 'right'


def with_difference(params: Any, d_mu: float, d_f: float) -> Any:
    """``params`` with the furrow side = land side + (d_mu, d_f) (see the module doc)."""
    furrow, land = sides(params)
    ls = params.soil(land)
    return params.replace(**{f'soil.{furrow}.mu_x': ls.mu_x + d_mu,
                             f'soil.{furrow}.mu_y': ls.mu_y + d_mu,
                             f'soil.{furrow}.rolling_resistance': ls.rolling_resistance + d_f})


def preset_difference(params: Any) -> tuple[float, float]:
    """The preset's (d_mu, d_f) (mu_x difference)."""
    furrow, land = sides(params)
    a, b = params.soil(furrow), params.soil(land)
    return a.mu_x - b.mu_x, a.rolling_resistance - b.rolling_resistance


def predict(params: Any, segs: Sequence[SegmentData]) -> np.ndarray:
    """Predicted (kappa, psi) per segment, shape (n, 2); NaN where no equilibrium."""
    from plow_slip_ros.model import HitchLoad, SlipModel
    model = SlipModel(params)
    gear = model.gear
    out = np.full((len(segs), 2), np.nan)
    guess = None
    for i, s in enumerate(segs):
        control = gear.control_of(params) if s.control is None else s.control
        load = HitchLoad((s.load[0], s.load[1]), s.point, s.load[2])
        state = model.solve(load, guess=guess, **gear.solve_kwargs(control))
        if not state.success and guess is not None:
            state = model.solve(load, **gear.solve_kwargs(control))
        if state.success:
            out[i] = (state.curvature, state.drift_angle)
            guess = state
    return out


def _residuals(params: Any, segs: Sequence[SegmentData], theta: np.ndarray) -> np.ndarray:
    from plow_slip_ros.errors import ParameterError
    try:
        p = with_difference(params, float(theta[0]), float(theta[1]))
    except ParameterError:
        return np.full(2 * len(segs), 1e3)
    pred = predict(p, segs)
    meas = np.array([(s.curvature, s.drift) for s in segs])
    sig = np.array([s.sigma for s in segs])
    r = (pred - meas) / sig
    return np.where(np.isfinite(r), r, 1e3).ravel()


def theta_bounds(params: Any) -> tuple[np.ndarray, np.ndarray]:
    """Bounds of (d_mu, d_f): the furrow side's soil = the land side's + theta in range.

    mu_x, mu_y (both + d_mu) and the rolling resistance (+ d_f) within their
    :data:`~plow_slip_ros.model.params.PARAMETER_SPECS` ranges, as (lower, upper).
    """
    furrow, land = sides(params)
    ls = params.soil(land)
    lo, hi = [], []
    for names, base in ((('mu_x', 'mu_y'), (ls.mu_x, ls.mu_y)),
                        (('rolling_resistance',), (ls.rolling_resistance,))):
        specs = [PARAMETER_SPECS[f'soil.{furrow}.{n}'] for n in names]
        # 1e-9 inside: land + (low - land) may round below low
        lo.append(max(sp.low - b for sp, b in zip(specs, base)) + 1e-9)
        hi.append(min(sp.high - b for sp, b in zip(specs, base)) - 1e-9)
    return np.array(lo), np.array(hi)


_THETA_NAMES = ('d_mu', 'd_f')


def _problems(params: Any, theta: np.ndarray, lower: np.ndarray, upper: np.ndarray,
              chi2: float, dof: int) -> tuple[str, ...]:
    furrow, land = sides(params)
    what = (f'soil.{furrow}.mu_x/mu_y', f'soil.{furrow}.rolling_resistance')
    out = []
    if chi2 / dof > MAX_CHI2_PER_DOF:
        out.append(f'chi2/dof = {chi2 / dof:.1f} exceeds {MAX_CHI2_PER_DOF:g} (the data '
                   'contradict each other or the preset: check --field and --config)')
    for i, name in enumerate(_THETA_NAMES):
        for bound, side in ((lower[i], 'lower'), (upper[i], 'upper')):
            if abs(theta[i] - bound) <= BOUND_TOLERANCE:
                out.append(f'{name} = {theta[i]:+.4f} is at its {side} bound {bound:+.4f} '
                           f'({what[i]} at the end of its range): the model explains the data '
                           'only beyond it')
    return tuple(out)


def fit(params: Any, segs: Sequence[SegmentData], *, force: bool = False) -> Calibration:
    """Fit (d_mu, d_f) to the segments (module doc); the uncertainty from the Jacobian.

    Args:
        params: The preset to start from.
        segs: The segments (:func:`segments_from_rows`).
        force: Return a fit that would be refused, its problems in ``problems``.

    Raises:
        InputError: Fewer than two usable segments, or no equilibrium for the data.
        CalibrationRefused: chi^2 / dof beyond :data:`MAX_CHI2_PER_DOF` or a parameter at
            its bound (the message says which), unless ``force``.
    """
    from scipy.optimize import least_squares
    if len(segs) < 2:
        raise InputError(f'{len(segs)} usable segment(s): the calibration needs at least 2 '
                         f'(segments of {MIN_SAMPLES}+ odometry samples while moving)')
    mu0, f0 = preset_difference(params)
    lower, upper = theta_bounds(params)

    def fun(theta: np.ndarray) -> np.ndarray:
        return np.append(_residuals(params, segs, theta), (theta[0] - mu0) / PRIOR_MU_STD)

    inner = 0.01 * (upper - lower)
    x0 = np.clip(np.array([mu0, f0]), lower + inner, upper - inner)
    res = least_squares(fun, x0=x0, bounds=(lower, upper), diff_step=1e-3,
                        x_scale=[0.05, 0.01], xtol=1e-6, ftol=1e-8)
    r = res.fun
    if np.any(np.abs(r[:-1]) >= 1e3 - 1e-9):
        raise InputError('the model finds no equilibrium for some segments at the fitted '
                         'soils: check the preset (--config) and the bags')
    chi2 = float(r @ r)
    dof = max(len(r) - 2, 1)
    problems = _problems(params, res.x, lower, upper, chi2, dof)
    if problems and not force:
        raise CalibrationRefused('calibration refused: ' + '; '.join(problems)
                                 + ' (--force writes it anyway)')
    jac = res.jac
    cov = np.linalg.pinv(jac.T @ jac) * max(1.0, chi2 / dof)
    d_mu, d_f = (float(v) for v in res.x)
    sd = np.sqrt(np.maximum(np.diag(cov), 0.0))
    corr = float(cov[0, 1] / (sd[0] * sd[1])) if sd[0] > 0 and sd[1] > 0 else 0.0
    fitted = with_difference(params, d_mu, d_f)
    change = _change(params, segs, d_mu, d_f)
    furrow, land = sides(params)
    return Calibration(furrow, land, d_mu, d_f, float(sd[0]), float(sd[1]), corr, mu0, f0,
                       chi2, dof, len(segs), len({s.bag for s in segs}), change, fitted,
                       problems)


def _change(params: Any, segs: Sequence[SegmentData], d_mu: float,
            d_f: float) -> SoilChangeFit | None:
    """The best single step of d_f along x (per-segment d_f, Gauss-Newton from the fit)."""
    h = 1e-3
    base = _residuals(params, segs, np.array([d_mu, d_f])).reshape(-1, 2)
    step = _residuals(params, segs, np.array([d_mu, d_f + h])).reshape(-1, 2)
    jac = (step - base) / h                       # d r_i / d d_f, per segment
    jj = np.sum(jac * jac, axis=1)
    ok = jj > 0
    if np.sum(ok) < 4:
        return None
    df_i = d_f - np.sum(jac * base, axis=1)[ok] / jj[ok]
    w = jj[ok]
    xs = np.array([s.x for s in segs])[ok]
    order = np.argsort(xs)
    xs, df_i, w = xs[order], df_i[order], w[order]

    def chi2(values: np.ndarray, weights: np.ndarray) -> tuple[float, float]:
        mean = float(np.sum(weights * values) / np.sum(weights))
        return float(np.sum(weights * (values - mean) ** 2)), mean

    total, _ = chi2(df_i, w)
    best = None
    for k in range(2, len(xs) - 1):
        if xs[k] - xs[k - 1] <= 1e-6:
            continue
        c1, m1 = chi2(df_i[:k], w[:k])
        c2, m2 = chi2(df_i[k:], w[k:])
        drop = total - c1 - c2
        if best is None or drop > best.chi2_drop:
            best = SoilChangeFit(float(0.5 * (xs[k - 1] + xs[k])), m1, m2,
                                 float(1 / math.sqrt(np.sum(w[:k]))),
                                 float(1 / math.sqrt(np.sum(w[k:]))), float(drop))
    if best is None or best.chi2_drop < CHANGE_CHI2 or \
            abs(best.after - best.before) < 3.0 * math.hypot(best.before_std, best.after_std):
        return None
    return best


# -- the parameter file --------------------------------------------------------------------
def write_params_file(preset: str | os.PathLike[str], cal: Calibration,
                      out: str | os.PathLike[str], note: str = '') -> None:
    """The preset's full content with the fitted furrow-side soil, written atomically.

    Raises:
        ConfigFileError: The preset cannot be read.
    """
    import yaml

    from plow_slip_ros.errors import ConfigFileError
    from plow_slip_ros.formats.files import atomic_path
    from plow_slip_ros.formats.params_file import NODE_NAME
    path = Path(preset)
    try:
        doc = yaml.safe_load(path.read_text(encoding='utf-8'))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as err:
        raise ConfigFileError(str(path), f'cannot read it ({type(err).__name__})') from err
    if isinstance(doc, dict) and NODE_NAME in doc and 'ros__parameters' in doc[NODE_NAME]:
        section = doc[NODE_NAME]['ros__parameters']
    else:
        section = None
        for value in (doc or {}).values():
            if isinstance(value, dict) and 'ros__parameters' in value:
                section = value['ros__parameters']
        if section is None:
            doc = {NODE_NAME: {'ros__parameters': doc}}
            section = doc[NODE_NAME]['ros__parameters']
    soil = section.setdefault('soil', {}).setdefault(cal.furrow_side, {})
    fs = cal.params.soil(cal.furrow_side)
    soil['mu_x'] = round(float(fs.mu_x), 5)
    soil['mu_y'] = round(float(fs.mu_y), 5)
    soil['rolling_resistance'] = round(float(fs.rolling_resistance), 5)
    head = [f'# Calibrated by plow-slip calibrate from {cal.bags} bag(s), {cal.segments} '
            f'segments; preset {path}.',
            f'# soil.{cal.furrow_side} = soil.{cal.land_side} + difference (mu_x, mu_y: '
            f'd_mu; rolling_resistance: d_f):',
            f'#   d_mu = {cal.d_mu:+.4f} +- {cal.d_mu_std:.4f} (preset {cal.preset_d_mu:+.4f})',
            f'#   d_f  = {cal.d_f:+.4f} +- {cal.d_f_std:.4f} (preset {cal.preset_d_f:+.4f}), '
            f'correlation {cal.correlation:+.2f}, chi2 {cal.chi2:.1f} / {cal.dof} dof']
    if cal.change is not None:
        c = cal.change
        head.append(f'#   soil change along the field at odometry x = {c.x:.1f} m: d_f '
                    f'{c.before:+.4f} +- {c.before_std:.4f} before, {c.after:+.4f} +- '
                    f'{c.after_std:.4f} after (this file: the whole-season fit)')
    for problem in cal.problems:
        head.append(f'# WARNING (written with --force): {problem}')
    if note:
        head.append(f'# {note}')
    text = '\n'.join(head) + '\n' + yaml.safe_dump(doc, sort_keys=False)
    with atomic_path(out) as tmp:
        tmp.write_text(text, encoding='utf-8')
