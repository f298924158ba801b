"""The fast solver against an independent oracle: dblquad + scipy root (slow; ``-m slow``).

The reference (bench/reference.py, shared with bench/solve.py) integrates each patch with
scipy's adaptive dblquad and solves with MINPACK: no Gauss-Legendre rule, no split at the pole,
no analytic Jacobian. Both must find the same equilibrium.
"""
import math

import numpy as np
import pytest

from bench_modules import bench_module
from plow_slip_ros.model import HitchLoad, SlipModel

reference = bench_module('reference')

CASES = [('wheeled', 6000.0), ('wheeled', 12000.0), ('wheeled', 18000.0),
         ('tracked', 8000.0), ('tracked', 15000.0), ('tracked', 22000.0)]   # [N] plow force P


@pytest.mark.slow
@pytest.mark.parametrize('kind, plow_force', CASES)
def test_fast_solver_agrees_with_the_dblquad_oracle(request, kind, plow_force):
    params = request.getfixturevalue(kind)
    model = SlipModel(params)
    load = HitchLoad.plow(params, plow_force)
    state = model.solve(load)
    assert state.success, state.message
    # the oracle starts a few per cent off the fast solution and finds its own zero
    sol = reference.reference_solve(model, load, state.solver.x * np.array([1.05, 0.9, 1.1]))
    assert sol.success and np.linalg.norm(sol.fun) < 1e-10, sol.message
    delta, nu, k = sol.x[0], sol.x[1], sol.x[2] / model.length_scale
    kappa = k / math.hypot(1.0 - delta, nu)
    assert state.curvature == pytest.approx(kappa, rel=1e-6)
    assert state.longitudinal_slip == pytest.approx(delta, rel=1e-6)
    assert state.lateral_slip == pytest.approx(nu, rel=1e-5)
