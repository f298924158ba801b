"""The plant's true steady need and draft slope (plow_slip_ros.sim.steady), issue 21.

The oracle's answer is checked against the plant itself: holding the steady need makes the
simulated tractor go straight; the slope is the difference of two full solves; mirror
symmetry gives a need and a slope of zero.
"""
import math
from dataclasses import replace

import numpy as np
import pytest

from plow_slip_ros.sim import (
    FixedSteering, PlantObserver, PlantView, SteadyStateError, get_scenario, run)


def quiet(name: str):
    """The scenario without its random disturbances (draft, depth, beta, roll, soil field)."""
    sc = get_scenario(name)
    if sc.name == 'field_wheeled_wet_patch':
        sc = sc.with_event_at(-60.0)          # the whole short run inside the wet patch
    plow = replace(sc.plow, draft_noise=0.0, draft_noise_fast=0.0, depth_noise=0.0,
                   beta_noise=0.0)
    return replace(sc, plow=plow, roll_noise=0.0, soil_variation=None)


def held(sc, command: float, duration: float):
    """A run holding ``command`` from the start (actuator there too) and its last view."""
    samples = []
    result = run(replace(sc, command=command), duration, 1, FixedSteering(command),
                 on_sample=samples.append)
    return result, samples[-1].plant


@pytest.mark.parametrize('name', ['wheeled_furrow', 'crawler_offset_plow',
                                  'field_wheeled_furrow', 'field_wheeled_rigid_plow',
                                  'field_wheeled_wet_patch'])
def test_holding_the_steady_need_goes_straight(name: str) -> None:
    """Fixed steering at the need: yaw rate and curvature about 0 (uncorrected: far from 0).

    The need is taken at the draft of the held run (the draft follows the speed, the
    speed the steering: two passes of the fixed point). A plow on a three-point hitch
    settles its yaw in some 10 s, hence the 15 s run.
    """
    sc = quiet(name)
    free, view = held(sc, 0.0, 5.0)
    need = view.steady_need()
    _, view = held(sc, need, 5.0)
    need = view.steady_need()
    result, view = held(sc, need, 15.0)
    w_free = abs(float(np.mean(free.column('yaw_rate')[-100:])))
    w = float(np.mean(result.column('yaw_rate')[-100:]))
    kappa = float(np.mean(result.column('curvature')[-100:]))
    assert w_free > 3e-3
    # near the traction limit the need moves with the heading the plow-in left (0.08 rad:
    # the slope's pull turns with it), so two passes of the fixed point leave 1 % there
    ratio = 2e-2 if name == 'field_wheeled_wet_patch' else 2e-3
    assert abs(w) < ratio * w_free and abs(w) < 15 * ratio * 1e-3
    assert abs(kappa) < 0.7 * abs(w) + 1e-7
    state = view.steady()
    assert state.need == pytest.approx(need, abs=2e-4)          # steady indeed
    assert state.plow_yaw == pytest.approx(result.column('plow_yaw')[-1], abs=1e-3)
    assert state.u == pytest.approx(result.column('speed')[-1], rel=2e-3)
    if sc.linkage is None:
        assert state.plow_yaw == 0.0
    if name == 'field_wheeled_wet_patch':
        assert 0.2 < 1.0 - state.u / sc.track_speed < 0.4        # near the traction limit


@pytest.fixture(scope='module')
def rigid_view() -> PlantView:
    """The settled quiet rigid-plow tractor at its own need (4 s)."""
    sc = quiet('field_wheeled_rigid_plow')
    _, view = held(sc, 0.09, 4.0)
    return view


def test_draft_slope_is_the_difference_of_full_solves(rigid_view: PlantView) -> None:
    v = rigid_view
    d = v.draft
    assert 8e3 < d < 16e3
    up, down = v.steady_at(1.02 * d), v.steady_at(0.98 * d)
    difference = (up.need - down.need) / (0.04 * d)
    assert v.draft_slope() == pytest.approx(difference, rel=0.01)
    assert abs(difference) > 1e-6                     # a rigid offset plow: a real slope
    # more draft, more need: the linear prediction holds over a 10 % draft step to 20 %
    # (the need curves up: 14 % more than linear here)
    step = v.steady_at(1.1 * d)
    assert step.need == pytest.approx(v.steady_need() + v.draft_slope() * 0.1 * d,
                                      abs=0.2 * abs(v.draft_slope() * 0.1 * d))
    assert v.steady_at(d).need == pytest.approx(v.steady_need(), abs=1e-7)


def test_bad_draft_is_refused(rigid_view: PlantView) -> None:
    for bad in (-1.0, math.nan, math.inf):
        with pytest.raises(SteadyStateError, match='draft'):
            rigid_view.steady_at(bad)
    with pytest.raises(SteadyStateError, match='traction limit|no steady'):
        rigid_view.steady_at(80e3)                     # far beyond what the tyres can pull


def test_symmetric_unit_needs_nothing_at_any_draft() -> None:
    """Mirror symmetry: the need and its draft slope are zero."""
    samples = []
    run('symmetric_control', 3.0, 2, on_sample=samples.append)
    view = samples[-1].plant
    assert abs(view.steady_need()) < 1e-9
    assert abs(view.draft_slope()) < 1e-12
    assert abs(view.steady().v) < 1e-9 and view.steady().plow_yaw == 0.0
    assert 0.05 < 1.0 - view.steady().u / 2.2 < 0.1


class Oracle:
    """Pure pursuit plus nothing; records what the plant view says before every command."""

    def __init__(self, sc) -> None:
        self.tracker = sc.default_driver()
        self.view: PlantView | None = None
        self.seen: list[tuple[float, float, float]] = []

    def observe_plant(self, view: PlantView) -> None:
        self.view = view

    def command(self, t, m) -> float:
        assert self.view is not None and self.view.t == t
        self.seen.append((t, self.view.steady_need(), self.view.draft))
        return self.tracker.command(t, m)


def test_an_observer_driver_sees_the_true_plant_before_each_command() -> None:
    sc = get_scenario('field_wheeled_rigid_plow')
    oracle = Oracle(sc)
    assert isinstance(oracle, PlantObserver)
    assert not isinstance(FixedSteering(0.0), PlantObserver)
    samples = []
    result = run(sc, 4.0, 5, oracle, on_sample=samples.append)
    assert len(oracle.seen) == len(result.time)
    draft = result.column('draft')
    # the view's pull is the plow's own draft (rigid plow: = -F_x)
    assert np.allclose([s[2] for s in oracle.seen], draft, rtol=1e-12)
    assert all(s.plant is not None for s in samples)
    needs = np.array([s[1] for s in oracle.seen[100:]])     # after the plow-in
    assert np.all(np.isfinite(needs)) and 0.05 < float(np.mean(needs)) < 0.15
