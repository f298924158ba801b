"""The compiled kernels (model/compiled.py) against the numpy reference, and their cache.

``PLOW_SLIP_KERNELS=compiled`` (the default, what every other test runs) and ``reference`` (the
numpy code of model/contact.py and model/equilibrium.py) must give the same numbers:

* the contact resultants, Jacobians and dissipation of every slip field the property tests
  draw (tracked and wheeled, Coulomb and elastic soils, poles inside the patches, steering,
  side speed offsets, line contact): 1e-12 relative to the largest entry of their group (the
  sums run in another order: about 1e-15 is measured);
* the solves of the docs/model.md §11 oracle cases, plain and feed-forward, and of the
  property tests' loads from a cold start: both solved (then with the same evaluation count
  and the unknowns to 1e-12 relative, of the value or of 1 for a value below 1) or both
  failed (see :func:`assert_states_agree`);
* a warm-started chain of solves as a cycle makes them (each state the next guess);
* the replays of the five shipped bags: every float of every output message to
  :data:`REPLAY_BOUND` relative (see there why it is not 1e-12).

The cache: a kernel compiled from a copy of the package whose own folder cannot be written
lands under ``$XDG_CACHE_HOME/plow_slip_ros/numba``, and a second process loads it from there.
"""
from __future__ import annotations

import json
import math
import os
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import Phase, given, settings
from hypothesis import strategies as st

from bench_modules import bench_module
from cli_in_process import cli
from plow_slip_ros.errors import InputError
from plow_slip_ros.model import HitchLoad, Params, SlipModel
from plow_slip_ros.model import warm_up
from plow_slip_ros.model.backend import KERNELS_VARIABLE, selected_kernels
from plow_slip_ros.model.contact import ContactModel, Quadrature, build_patches
from test_properties import SETTINGS, kind, params_from, soil

ROOT = Path(__file__).resolve().parent.parent
REL = 1e-12
#: Relative deviation allowed between the two replays of a shipped bag. A cycle's solve is
#: warm-started from the previous one's state, so round-off differences (1e-16 per sum) may
#: decide a convergence test differently (a chord step accepted or not, one iteration more):
#: both answers then satisfy |r| <= 1e-9, and they differ by up to the solver's tolerance
#: times the condition of the equilibrium, about 1e-9 relative. Measured on the shipped bags:
#: see the README's Performance section; since the presets stopped low-passing the measured
#: steering (every cycle's raw steering: the warm start lies further off), the largest is
#: 3.1e-8 (symmetric_control's predicted path, 4.5e-9 m), so the bound is 5e-8.
REPLAY_BOUND = 5e-8
BAGS = ('crawler_offset_plow', 'symmetric_control', 'wheeled_draft_step', 'wheeled_furrow',
        'wheeled_soil_change')
#: The oracle cases of test_solver_oracle.py: (preset, plow force P [N]).
CASES = [('wheeled', 6000.0), ('wheeled', 12000.0), ('wheeled', 18000.0),
         ('tracked', 8000.0), ('tracked', 15000.0), ('tracked', 22000.0)]


def rel_dev(a, b, floor: float = 0.0) -> float:
    """max |a - b| / max(max |a|, floor) over arrays or scalars."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    scale = max(float(np.max(np.abs(a))) if a.size else 0.0, floor)
    return float(np.max(np.abs(a - b))) / scale if scale > 0 else float(np.max(np.abs(a - b)))


def both(params: Params, quadrature: Quadrature = Quadrature()):
    """A reference and a compiled model of ``params``."""
    return (SlipModel(params, quadrature, kernels='reference'),
            SlipModel(params, quadrature, kernels='compiled'))


def assert_states_agree(a, b) -> None:
    """Both solved or both failed; solved: the same evaluations, the unknowns to :data:`REL`.

    :data:`REL` is of max(|value|, 1). A failed solve (no equilibrium, or none found in 60
    iterations) wanders until it stops, and round-off decides where: its evaluation count and
    its kind of failure (``limit_exceeded`` or ``not_converged``) may differ, as measured on
    the property tests' loads with Coulomb soils under no load.
    """
    assert a.success == b.success, (a.message, b.message)
    if not a.success:
        return
    assert a.solver.nfev == b.solver.nfev and a.solver.iterations == b.solver.iterations
    for name in ('longitudinal_slip', 'lateral_slip', 'yaw_rate_per_speed', 'steering_angle',
                 'track_speed_ratio', 'differential_ratio', 'friction_utilisation'):
        u, v = getattr(a, name), getattr(b, name)
        assert abs(u - v) <= REL * max(abs(u), 1.0), (name, u, v)
    assert rel_dev(a.solver.x, b.solver.x, 1.0) <= REL
    # the kept Jacobian is the last one computed, at an earlier iterate after chord steps; a
    # long path (16 iterations on a Coulomb soil) meets it at iterates that differ by more
    # than the answers do (1e-5 measured), so only its presence is compared
    assert (a.solver.jacobian is None) == (b.solver.jacobian is None)


# -- selection -------------------------------------------------------------------------------
def test_the_environment_selects_the_kernels(monkeypatch, wheeled):
    monkeypatch.delenv(KERNELS_VARIABLE, raising=False)
    assert selected_kernels() == 'compiled'
    assert SlipModel(wheeled).kernels == 'compiled'
    monkeypatch.setenv(KERNELS_VARIABLE, 'reference')
    assert SlipModel(wheeled).kernels == 'reference'
    assert warm_up() == 0.0
    assert SlipModel(wheeled, kernels='compiled').kernels == 'compiled'
    monkeypatch.setenv(KERNELS_VARIABLE, 'fast')
    with pytest.raises(InputError, match='PLOW_SLIP_KERNELS=.fast.: expected one of'):
        SlipModel(wheeled)
    with pytest.raises(InputError, match='kernels=.numba.'):
        SlipModel(wheeled, kernels='numba')


def test_a_bad_kernel_choice_is_one_line_exit_2_and_no_output(monkeypatch, tmp_path):
    monkeypatch.setenv(KERNELS_VARIABLE, 'fast')
    out = tmp_path / 'out'
    rc, _, err = cli('replay', str(ROOT / 'bags' / 'symmetric_control'), '-o', str(out))
    assert rc == 2
    assert len(err.strip().splitlines()) == 1 and 'PLOW_SLIP_KERNELS' in err
    assert 'Traceback' not in err and not out.exists()


def test_warm_up_readies_every_kernel():
    """In a fresh process (other tests here call the kernels with other argument types):
    after warm_up() each kernel has one signature, and a replay's cycles compile nothing."""
    code = (
        'import plow_slip_ros.model.compiled as c\n'
        'from plow_slip_ros.model import warm_up\n'
        'assert warm_up() >= 0.0\n'
        'ks = (c.contact_eval, c.residual, c.newton, c.arc_path)\n'
        'before = [len(k.signatures) for k in ks]\n'
        'from plow_slip_ros.pipeline.config import load_node_config\n'
        'from plow_slip_ros.tools.replay import replay\n'
        f'params, settings = load_node_config({str(ROOT / "config" / "wheeled.yaml")!r})\n'
        f'replay({str(ROOT / "bags" / "wheeled_furrow")!r}, None, params, settings)\n'
        'print(before, [len(k.signatures) for k in ks])\n')
    env = {k: v for k, v in os.environ.items() if k != KERNELS_VARIABLE}
    p = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                       timeout=600, env=env, cwd=ROOT)
    assert p.returncode == 0, p.stderr
    assert p.stdout.split('\n')[-2] == '[1, 1, 1, 1] [1, 1, 1, 1]', p.stdout


# -- the contact quadrature ------------------------------------------------------------------
@SETTINGS
@given(kind=kind, left=soil, right=soil, roll=st.floats(-0.12, 0.12),
       delta=st.floats(-1.0, 1.0), nu=st.floats(-2.0, 2.0), k=st.floats(-5.0, 5.0),
       steer=st.one_of(st.just(0.0), st.floats(-0.6, 0.6)),
       eps=st.tuples(st.floats(-0.3, 0.3), st.floats(-0.3, 0.3)), coulomb=st.booleans(),
       line=st.booleans())
def test_contact_resultants_agree(kind, left, right, roll, delta, nu, k, steer, eps, coulomb,
                                  line):
    patches = build_patches(params_from(kind, left, right, roll))
    quad = Quadrature(line_contact=line)
    args = (delta, nu, k, steer, *eps)
    flags = {'coulomb': coulomb, 'jacobian': True, 'steer_derivative': True}
    a = ContactModel(patches, quad, 'reference').evaluate(*args, **flags)
    b = ContactModel(patches, quad, 'compiled').evaluate(*args, **flags)
    force = np.array([a.force_x, a.force_y, a.moment])
    assert rel_dev(force, [b.force_x, b.force_y, b.moment]) <= REL
    patch = np.stack([a.patch_fx, a.patch_fy, a.patch_moment, a.patch_f_long])
    assert rel_dev(patch, np.stack([b.patch_fx, b.patch_fy, b.patch_moment,
                                    b.patch_f_long])) <= REL
    assert rel_dev([a.dissipation, a.dissipation_limit],
                   [b.dissipation, b.dissipation_limit]) <= REL
    assert rel_dev(a.jacobian, b.jacobian) <= REL
    assert rel_dev(a.steer_jacobian, b.steer_jacobian, float(np.max(np.abs(a.jacobian)))) <= REL
    # without the Jacobian the compiled path returns none, as the reference
    plain = ContactModel(patches, quad, 'compiled').evaluate(*args, coulomb=coulomb)
    assert plain.jacobian is None and plain.steer_jacobian is None
    assert (plain.force_x, plain.force_y, plain.moment) == (b.force_x, b.force_y, b.moment)


# -- solves ----------------------------------------------------------------------------------
@pytest.mark.parametrize('kind_, plow_force', CASES)
def test_oracle_cases_agree(request, kind_, plow_force):
    params = request.getfixturevalue(kind_)
    ref, com = both(params)
    load = HitchLoad.plow(params, plow_force)
    for feedforward in (False, True):
        a = ref.solve(load, feedforward=feedforward)
        b = com.solve(load, feedforward=feedforward)
        assert a.success
        assert_states_agree(a, b)
        # and the bias sensitivity from the stored and a refreshed Jacobian
        if not feedforward:
            for refresh in (False, True):
                assert rel_dev(ref.bias_sensitivity(a, refresh=refresh),
                               com.bias_sensitivity(b, refresh=refresh)) <= 1e-10


@settings(SETTINGS, phases=[Phase.explicit, Phase.generate])   # no shrinking: minutes
@given(kind=kind, left=soil, right=soil, roll=st.floats(-0.1, 0.1),
       draft=st.floats(0.0, 0.5), lateral=st.floats(-0.1, 0.1),
       point=st.tuples(st.floats(-3.0, 0.5), st.floats(-0.6, 0.6)),
       torque=st.floats(-0.1, 0.1), feedforward=st.booleans(),
       drive=st.sampled_from(['locked', 'locked', 'open_differential']))
def test_property_loads_solve_alike(kind, left, right, roll, draft, lateral, point, torque,
                                    feedforward, drive):
    params = params_from(kind, left, right, roll, **{'tractor.drive': drive})
    g = params.tractor.weight
    load = HitchLoad((-draft * g, lateral * g), point, torque * g)
    ref, com = both(params)
    assert_states_agree(ref.solve(load, feedforward=feedforward),
                        com.solve(load, feedforward=feedforward))


@pytest.mark.parametrize('kind_', ['wheeled', 'tracked'])
def test_a_warm_started_chain_agrees(request, kind_):
    params = request.getfixturevalue(kind_)
    ref, com = both(params)
    rng = np.random.default_rng(7)
    ga = gb = None
    for i in range(300):
        load = HitchLoad.plow(params, 12000.0 * (1 + 0.1 * math.sin(i / 20))
                              + 300.0 * rng.standard_normal())
        ga, gb = ref.solve(load, ga), com.solve(load, gb)
        assert_states_agree(ga, gb)


# -- the shipped bags ------------------------------------------------------------------------
@pytest.mark.parametrize('bag', BAGS)
def test_shipped_bag_replays_agree(monkeypatch, tmp_path, bag):
    compare = bench_module('compare_replay').compare
    outs = {}
    for kernels in ('reference', 'compiled'):
        monkeypatch.setenv(KERNELS_VARIABLE, kernels)
        outs[kernels] = tmp_path / kernels
        rc, _, err = cli('replay', str(ROOT / 'bags' / bag), '-o', str(outs[kernels]))
        assert rc == 0, err
    report = compare(outs['reference'], outs['compiled'], floor=1e-9)
    assert report
    for topic, row in report.items():
        assert row['messages'][0] == row['messages'][1], topic
        assert row['text_mismatches'] == 0 and row['nan_mismatches'] == 0, (topic, row)
        assert row['max_rel'] <= REPLAY_BOUND, (topic, row)


# -- the on-disk cache -----------------------------------------------------------------------
_PROBE = '''
import json, numpy as np
import plow_slip_ros.model.compiled as compiled
compiled.rolling_resistance(0.1, np.arange(5.0))
stats = compiled.rolling_resistance.stats
print(json.dumps({"hits": sum(stats.cache_hits.values()),
                  "misses": sum(stats.cache_misses.values()), "file": compiled.__file__}))
'''


def _probe(copy: Path, cache: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if not k.startswith('NUMBA_')}
    env.update(PYTHONPATH=str(copy), XDG_CACHE_HOME=str(cache), PYTHONDONTWRITEBYTECODE='1')
    proc = subprocess.run([sys.executable, '-c', _PROBE], env=env, capture_output=True,
                          cwd=cache.parent, text=True, timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_a_read_only_install_caches_under_the_user_cache_home(tmp_path):
    copy = tmp_path / 'site'
    shutil.copytree(ROOT / 'plow_slip_ros', copy / 'plow_slip_ros',
                    ignore=shutil.ignore_patterns('__pycache__', '*.nbi', '*.nbc'))
    model_dir = copy / 'plow_slip_ros' / 'model'
    # root ignores permissions: a file where numba's in-tree cache folder would go makes the
    # folder impossible for anyone; the read-only modes make it so for everyone else too
    (model_dir / '__pycache__').write_text('not a folder\n', encoding='utf-8')
    for path in [copy, *copy.rglob('*')]:
        mode = path.stat().st_mode
        path.chmod(mode & ~(stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH))
    cache = tmp_path / 'cache'
    try:
        first = _probe(copy, cache)
        assert first['file'].startswith(str(copy))
        assert first['misses'] >= 1 and first['hits'] == 0
        written = list((cache / 'plow_slip_ros' / 'numba').rglob('*.nbi'))
        assert written, 'no index file under the user cache home'
        assert not list(copy.rglob('*.nbi')) and not list(copy.rglob('*.nbc'))
        second = _probe(copy, cache)
        assert second['hits'] >= 1 and second['misses'] == 0
    finally:
        for path in [copy, *copy.rglob('*')]:
            path.chmod(path.stat().st_mode | stat.S_IWUSR)
