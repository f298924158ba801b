"""The simulator's compiled plant step (sim/compiled.py) against the numpy reference.

``PLOW_SLIP_SIM_KERNELS=compiled`` (the default) and ``reference`` (the numpy code of
sim/plant.py and sim/dynamics.py) must give the same numbers:

* the contact frame's loads, lateral map, rolling resultant and truth (μ, f, K_x per side) on
  random poses, rolls, drafts and controls over the soil changes and strength fields of the
  field scenarios: 1e-12 relative (the same arithmetic per element, the sums in another order);
* the contact resultants at random body velocities and lagged slips: within 1e-12 of
  Σ τ_max·dA·max(1, c_y) + Σ f·dN, the largest force the elements can carry (F_y and M_z are
  small differences of large element forces, so relative to themselves round-off of the sum
  order, 1e-16 of each term, can be far above 1e-12);
* Heun's steps between two refreshes (:meth:`CompiledBody.advance`): the state to 1e-12 of its
  scale (velocities to that of V_t);
* whole runs, closed loop with pure pursuit, and a closed-loop pass of the evaluation: the
  round-off above feeds back through the driver, so the bound is :data:`RUN_BOUND` of each
  column's largest value (about 1e-13 measured).

Ending a run early (``stop``) keeps every sample the whole run has up to there.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from plow_slip_ros.sim import get_scenario, run
from plow_slip_ros.sim.backend import selected_kernels
from plow_slip_ros.sim.compiled import CompiledBody
from plow_slip_ros.sim.dynamics import Body, RigidBody
from plow_slip_ros.sim.engine import DT
from plow_slip_ros.sim.errors import SimParameterError
from plow_slip_ros.sim.noise import streams
from plow_slip_ros.sim.plant import Plant
from plow_slip_ros.sim.sensors import EXTRA_TRUTH_LABELS

#: Relative to each column's largest value, for whole closed-loop runs (see the module).
RUN_BOUND = 1e-9
SCENARIOS = ('wheeled_furrow', 'crawler_offset_plow', 'field_wheeled_soil_change',
             'field_crawler_offset_plow', 'field_wheeled_draft_step')


def _plant(name: str) -> Plant:
    sc = get_scenario(name)
    strength = None
    if sc.soil_variation is not None:
        strength = sc.soil_variation.field(streams(7)['soil'], -60.0, 400.0)
    return Plant(sc.vehicle, sc.soils, sc.plow, strength)


def _random_frames(name: str, count: int, seed: int):
    """(frame args, reference frame, compiled frame) at random poses along the field."""
    rng = np.random.default_rng(seed)
    plant = _plant(name)
    fast = CompiledBody(plant, DT)
    tracked = plant.vehicle.kind == 'tracked'
    for _ in range(count):
        control = rng.uniform(-0.3, 0.3)
        args = (rng.uniform(-5.0, 300.0), rng.uniform(-2.0, 2.0), rng.uniform(-0.4, 0.4),
                rng.uniform(-0.15, 0.15), rng.uniform(0.0, 30e3),
                0.0 if tracked else control, rng.uniform(1.0, 3.0),
                control if tracked else 0.0)
        yield args, plant, fast, plant.frame(*args), fast.frame(*args)


def _close(a, b, rel: float = 1e-12) -> None:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    scale = max(float(np.max(np.abs(a))), 1e-300)
    np.testing.assert_allclose(b, a, rtol=0.0, atol=rel * scale)


@pytest.mark.parametrize('name', SCENARIOS)
def test_frame_agrees_with_the_reference(name):
    for _, _, _, ref, fast in _random_frames(name, 60, 1):
        np.testing.assert_allclose(fast.patch_loads, ref.patch_loads, rtol=1e-12)
        np.testing.assert_allclose(fast.patch_lateral, ref.patch_lateral, rtol=1e-12,
                                   atol=1e-15)
        _close(ref.rolling, fast.rolling)
        for side in ('mu_side', 'f_side', 'k_side'):
            np.testing.assert_allclose(getattr(fast, side), getattr(ref, side), rtol=1e-12)


@pytest.mark.parametrize('name', SCENARIOS)
def test_contact_agrees_with_the_reference(name):
    rng = np.random.default_rng(2)
    for _, plant, fast, ref, packed in _random_frames(name, 30, 3):
        bound = (ref.strength_area.sum() * max(1.0, ref.lateral) + ref.rolling_load.sum())
        for _ in range(20):
            u, v, w = rng.uniform(0.0, 3.0), rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5)
            lag = rng.uniform(-0.3, 0.3, ref.patch_lateral.shape[0])
            for lagged in (None, lag):
                a = plant.contact(ref, u, v, w, lagged)
                b = fast.forces(packed, u, v, w, lagged)
                assert np.max(np.abs(np.subtract(a, b))) <= 1e-12 * bound, (a, b)


@pytest.mark.parametrize('name', SCENARIOS)
@pytest.mark.parametrize('move', [True, False])
def test_heun_steps_agree_with_the_reference(name, move):
    rng = np.random.default_rng(4)
    for args, plant, fast, ref, packed in _random_frames(name, 10, 5):
        slow = RigidBody(plant, DT)
        body = Body(args[0], rng.uniform(-1.0, 1.0), args[1], rng.uniform(1.0, 3.0),
                    rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3))
        lag = slow.initial_lag(ref, body.u, body.v, body.w)
        if lag is not None:
            lag = lag + rng.uniform(-0.1, 0.1, lag.shape)
        ext = (-rng.uniform(5e3, 30e3), rng.uniform(-5e3, 5e3), rng.uniform(-1e4, 1e4))
        rates = slow.rates(ref, body, ext, lag)
        rates_fast = fast.rates(packed, body, ext, lag)
        _close([rates.du, rates.dv, rates.dw], [rates_fast.du, rates_fast.dv, rates_fast.dw],
               1e-11)
        a, lag_a = slow.advance(ref, body, rates, ext, lag, 5, move)
        b, lag_b = fast.advance(packed, body, rates, ext, lag, 5, move)
        for field, scale in (('x', 300.0), ('y', 1.0), ('heading', 1.0), ('u', 3.0),
                             ('v', 3.0), ('w', 3.0)):
            assert abs(getattr(a, field) - getattr(b, field)) <= 1e-12 * scale, field
        if lag is None:
            assert lag_a is None and lag_b is None
        else:
            np.testing.assert_allclose(lag_b, lag_a, rtol=0.0, atol=1e-12 * 3.0)


def _run_columns(result) -> dict[str, np.ndarray]:
    out = {'truth': result.truth, 'pose': result.pose, 'odom': result.sensors.odom,
           'wrench': result.sensors.wrench, 'imu': result.sensors.imu,
           'commands': result.commands}
    if result.extra is not None:
        out['extra'] = result.extra
    return out


@pytest.mark.parametrize('name', SCENARIOS)
def test_a_whole_run_agrees_with_the_reference(name):
    a = _run_columns(run(name, 12.0, 3, kernels='reference'))
    b = _run_columns(run(name, 12.0, 3, kernels='compiled'))
    for key, ref in a.items():
        scale = np.maximum(np.max(np.abs(ref), axis=0), 1e-9)
        assert np.all(np.abs(b[key] - ref) <= RUN_BOUND * scale), key


def test_a_closed_loop_pass_of_the_evaluation_agrees(monkeypatch):
    from plow_slip_ros.tools.evaluate import run_controller
    out = {}
    for kernels in ('reference', 'compiled'):
        monkeypatch.setenv('PLOW_SLIP_SIM_KERNELS', kernels)
        out[kernels] = run_controller('field_wheeled_furrow', 'feedforward', 101, length=30.0)
    for side in ('c', 'plow'):
        for metric, ref in out['reference'][side].items():
            value = out['compiled'][side][metric]
            assert value == pytest.approx(ref, rel=RUN_BOUND), (side, metric)
    assert out['compiled']['activity_per_100m'] == pytest.approx(
        out['reference']['activity_per_100m'], rel=RUN_BOUND)


@pytest.mark.parametrize('kernels', ['reference', 'compiled'])
def test_a_stopped_run_is_the_prefix_of_the_whole_run(kernels):
    whole = run('field_wheeled_draft_step', 6.0, 2, kernels=kernels)
    stopped = run('field_wheeled_draft_step', 6.0, 2, kernels=kernels,
                  stop=lambda t, x, y, heading: t >= 3.0)
    n = stopped.time.size
    assert n == int(round(3.0 / (10 * DT))) + 1 and stopped.duration == pytest.approx(3.0)
    full = _run_columns(whole)
    for key, value in _run_columns(stopped).items():
        rows = 2 * n - 1 if key in ('wrench', 'imu') else n      # 100 Hz and 50 Hz
        assert value.shape[0] == rows, key
        assert np.array_equal(value, full[key][:rows]), key
    assert stopped.column(EXTRA_TRUTH_LABELS[0]).size == n
    never = run('field_wheeled_draft_step', 2.0, 2, kernels=kernels,
                stop=lambda t, x, y, heading: False)
    assert never.time.size == run('field_wheeled_draft_step', 2.0, 2, kernels=kernels).time.size


def test_the_switch(monkeypatch):
    monkeypatch.delenv('PLOW_SLIP_SIM_KERNELS', raising=False)
    monkeypatch.delenv('PLOW_SLIP_KERNELS', raising=False)
    assert selected_kernels() == 'compiled'
    monkeypatch.setenv('PLOW_SLIP_KERNELS', 'reference')
    assert selected_kernels() == 'reference'            # the model's switch serves both
    monkeypatch.setenv('PLOW_SLIP_SIM_KERNELS', 'compiled')
    assert selected_kernels() == 'compiled'             # the simulator's own wins
    assert selected_kernels('reference') == 'reference'
    monkeypatch.setenv('PLOW_SLIP_SIM_KERNELS', 'fast')
    with pytest.raises(SimParameterError, match='PLOW_SLIP_SIM_KERNELS'):
        selected_kernels()
    with pytest.raises(SimParameterError, match='kernels'):
        run('wheeled_furrow', 0.1, 0, kernels='numba')
    assert math.isfinite(run('wheeled_furrow', 0.1, 0, kernels='reference').pose[-1, 0])
