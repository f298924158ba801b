"""An independent reference solver of the same equations (docs/model.md §5): dblquad + root.

A straightforward implementation, written without the fast solver's devices (no Gauss-Legendre
rule, no split at the pole, no analytic Jacobian): each patch integral of the friction law
(paper eqs. 3-5, 7) is done by ``scipy.integrate.dblquad``, the three equilibrium equations are
solved by ``scipy.optimize.root``. Only the patch geometry (:attr:`SlipModel.patches`), the
rolling resistance and the scaling of the unknowns x = (delta, nu, k l) come from the model.
Covers a locked drive with the controls at zero (straight running gear, every belt at V_t).

Used by ``bench/solve.py`` (time and agreement) and ``test/test_solver_oracle.py`` (slow test).
"""
from __future__ import annotations

import math

import numpy as np
from scipy.integrate import dblquad
from scipy.optimize import root

from plow_slip_ros.model import HitchLoad, SlipModel


def reference_residual(x: np.ndarray, model: SlipModel, load: HitchLoad) -> np.ndarray:
    """docs/model.md §5 residual with each patch integral done by scipy's adaptive dblquad.

    Slip ratio at the body point (gamma, eta): s = (-delta - k eta, nu + k gamma); the force
    per area -q (mu_x th(|s_x|/lambda_x) s_x, mu_y th(|s_y|/lambda_y) s_y) / |s|. The residual
    is (sum F_x / G, sum F_y / G, sum M_C / (G l)) with the hitch load and rolling resistance.
    """
    delta, nu, k = x[0], x[1], x[2] / model.length_scale
    p = model.patches
    fx = fy = m = 0.0
    for i in range(p.count):
        q, mux, muy = p.pressure[i], p.mu_x[i], p.mu_y[i]
        lx, ly = p.lambda_x[i], p.lambda_y[i]
        cx, cy = p.center_x[i], p.center_y[i]

        def dfs(eta, gamma):
            sx = -delta - k * eta
            sy = nu + k * gamma
            n = math.hypot(sx, sy) + 1e-300
            ux = mux * (math.tanh(abs(sx) / lx) if lx > 0 else 1.0)
            uy = muy * (math.tanh(abs(sy) / ly) if ly > 0 else 1.0)
            return -q * ux * sx / n, -q * uy * sy / n

        g0, g1 = cx - p.half_length[i], cx + p.half_length[i]
        e0, e1 = cy - p.half_width[i], cy + p.half_width[i]
        fxi = dblquad(lambda e, g: dfs(e, g)[0], g0, g1, e0, e1)[0]
        fyi = dblquad(lambda e, g: dfs(e, g)[1], g0, g1, e0, e1)[0]
        mi = dblquad(lambda e, g: g * dfs(e, g)[1] - e * dfs(e, g)[0], g0, g1, e0, e1)[0]
        fx, fy, m = fx + fxi, fy + fyi, m + mi
    rx, ry, rm = model.contact.rolling_resistance(0.0)
    g = model.weight
    return np.array([(fx + rx + load.force[0]) / g, (fy + ry + load.force[1]) / g,
                     (m + rm + load.moment_about_c) / (g * model.length_scale)])


def reference_solve(model: SlipModel, load: HitchLoad, x0: np.ndarray):
    """Solve :func:`reference_residual` = 0 from ``x0`` = (delta, nu, k l) with MINPACK hybrd.

    Returns:
        scipy's ``OptimizeResult``: ``x`` the unknowns, ``fun`` the residual, ``success``.
    """
    return root(reference_residual, np.asarray(x0, dtype=float), args=(model, load),
                method='hybr')
