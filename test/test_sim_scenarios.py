"""The scenario table, event positions, fault windows and the simulator's layout (issue 19, 21).

The light name table is pinned against the full scenario table; the new field scenarios are
checked to be what their descriptions say by comparing them with the scenarios they vary.
"""
import ast
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from plow_slip_ros import sim
from plow_slip_ros.sim import FaultWindow, SimParameterError, get_scenario, run, simulate
from plow_slip_ros.sim.scenario_table import (
    DESCRIPTIONS, FIELD_SCENARIO_NAMES, SCENARIO_NAMES, SCENARIO_TABLE)
from plow_slip_ros.sim.scenarios import FIELD_SCENARIOS, SCENARIOS

ROOT = Path(__file__).resolve().parents[1]
SIM_DIR = ROOT / 'plow_slip_ros' / 'sim'


# ------------------------------------------------------------------------- the name table
def test_the_light_table_is_the_scenario_table() -> None:
    assert SCENARIO_NAMES == tuple(SCENARIOS)
    assert FIELD_SCENARIO_NAMES == FIELD_SCENARIOS
    for entry in SCENARIO_TABLE:
        sc = SCENARIOS[entry.name]
        assert entry.kind == sc.kind and entry.field == sc.realism, entry.name
        assert entry.description == sc.description == DESCRIPTIONS[entry.name]
    assert {'field_wheeled_rigid_plow', 'field_wheeled_wet_patch',
            'field_wheeled_fault'} <= set(FIELD_SCENARIO_NAMES)


def test_the_light_table_imports_no_numpy_scipy_or_rosbags() -> None:
    code = ('import sys; import plow_slip_ros.sim.scenario_table as s; '
            'assert s.SCENARIO_NAMES; '
            "print(sorted(m for m in ('numpy', 'scipy', 'rosbags') if m in sys.modules))")
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         check=True, cwd=ROOT)
    assert out.stdout.strip() == '[]'


def test_the_package_names_load_lazily_and_all_resolve() -> None:
    import importlib
    for name in sim.__all__:
        home = importlib.import_module(f'plow_slip_ros.sim.{sim.HOMES[name]}')
        assert getattr(sim, name) is getattr(home, name), name
    # no submodule shadows a package name (a submodule import sets the package attribute)
    assert not set(sim.__all__) & {p.stem for p in SIM_DIR.glob('*.py')}
    assert callable(sim.scenario_names) and sim.scenario_names() == SCENARIO_NAMES
    assert set(sim.__all__) <= set(dir(sim))
    with pytest.raises(AttributeError, match='no attribute'):
        getattr(sim, 'no_such_name')


def test_no_sim_module_over_700_lines_nor_function_over_150() -> None:
    for path in SIM_DIR.glob('*.py'):
        text = path.read_text(encoding='utf-8')
        assert len(text.splitlines()) <= 700, path.name
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                assert node.end_lineno - node.lineno < 150, f'{path.name}:{node.name}'


# ----------------------------------------------------------------------- the new scenarios
def test_rigid_plow_is_the_draft_step_with_the_stabilisers_locked() -> None:
    rigid = get_scenario('field_wheeled_rigid_plow')
    step = get_scenario('field_wheeled_draft_step')
    assert rigid.linkage is None and step.linkage is not None
    assert replace(rigid, name=step.name, description=step.description,
                   linkage=step.linkage) == step
    assert rigid.event_x == 150.0


def test_fault_scenario_is_the_furrow_pass_with_faults_inside_the_pass() -> None:
    fault = get_scenario('field_wheeled_fault')
    furrow = get_scenario('field_wheeled_furrow')
    assert replace(fault, name=furrow.name, description=furrow.description,
                   faults=()) == furrow
    (dropout,) = fault.fault_windows('wrench_dropout')
    (solver,) = fault.fault_windows('solver_failure')
    assert dropout.duration == 2.0 and solver.duration == pytest.approx(20 / 50.0)
    # inside the demo's 150 m pass (about 75 s at 2 m/s) after the plow-in has settled
    assert 20.0 < dropout.start < dropout.end < solver.start < solver.end < 70.0
    assert fault.event_x is None


def test_wet_patch_lies_inside_the_pass_under_both_sides() -> None:
    sc = get_scenario('field_wheeled_wet_patch')
    assert sc.event_x == 150.0
    for strip in (sc.soils.left, sc.soils.right):
        into, out = strip.changes
        assert into.x_start == 150.0 and out.x_start == 270.0 and out.soil == strip.base
        assert into.soil.cohesion < strip.base.cohesion
        assert into.soil.friction_angle < strip.base.friction_angle


def test_events_move_along_the_field() -> None:
    step = get_scenario('field_wheeled_draft_step')
    moved = step.with_event_at(75.0)
    assert moved.event_x == 75.0 and moved.plow.depth_changes[0].x_start == 75.0
    assert moved.plow.depth_changes[0].factor == 1.4
    assert replace(moved, plow=step.plow) == step          # nothing else changed
    assert step.plow.depth_changes[0].x_start == 150.0     # the default stays
    wet = get_scenario('field_wheeled_wet_patch').with_event_at(60.0)
    assert [c.x_start for c in wet.soils.right.changes] == [60.0, 180.0]
    soil = get_scenario('field_wheeled_soil_change').with_event_at(40.0)
    assert soil.soils.right.changes[0].x_start == 40.0 and not soil.soils.left.changes
    with pytest.raises(SimParameterError, match='no event'):
        get_scenario('field_wheeled_furrow').with_event_at(10.0)
    with pytest.raises(SimParameterError, match='finite'):
        step.with_event_at(float('nan'))


def test_fault_windows_are_checked() -> None:
    with pytest.raises(SimParameterError, match='kind'):
        FaultWindow('brownout', 1.0, 1.0)  # type: ignore[arg-type]
    for start, duration in ((-1.0, 1.0), (1.0, 0.0), (float('nan'), 1.0)):
        with pytest.raises(SimParameterError, match='window'):
            FaultWindow('wrench_dropout', start, duration)
    with pytest.raises(SimParameterError, match='FaultWindow'):
        replace(get_scenario('symmetric_control'), faults=((1.0, 2.0),))


# ------------------------------------------------------------------------ wrench dropout
DROPOUT = FaultWindow('wrench_dropout', 1.0, 0.5)


@pytest.fixture(scope='module')
def dropout_runs():
    """symmetric_control for 2 s with and without a 0.5 s wrench dropout from t = 1 s."""
    sc = get_scenario('symmetric_control')
    faulty = replace(sc, faults=(DROPOUT,))
    plain, silent = [], []
    return (run(sc, 2.0, 4, on_sample=plain.append), plain,
            run(faulty, 2.0, 4, on_sample=silent.append), silent, faulty)


def test_a_dropout_silences_the_wrench_and_nothing_else(dropout_runs) -> None:
    base, plain, faulty, silent, _ = dropout_runs
    present = faulty.sensors.wrench_present
    t = np.arange(present.size) / 100.0
    assert np.array_equal(~present, (t >= 1.0) & (t < 1.5)) and (~present).sum() == 50
    assert np.all(base.sensors.wrench_present)
    assert np.array_equal(base.truth, faulty.truth)         # the plant is the same
    assert np.array_equal(base.sensors.wrench, faulty.sensors.wrench)
    for a, b in zip(plain, silent):
        ma, mb = a.measurement, b.measurement
        if DROPOUT.covers(a.t):
            last = max(i for i in range(present.size) if present[i] and t[i] <= a.t)
            assert mb.force_x == faulty.sensors.wrench[last, 0]
            assert mb.draft_pin_x == faulty.sensors.draft_pin[last]
            assert mb.wrench_age == pytest.approx(a.t - t[last]) and mb.wrench_age > 0.0
        else:
            assert mb == ma and mb.wrench_age == 0.0
    ages = [s.measurement.wrench_age for s in silent if DROPOUT.covers(s.t)]
    assert ages == sorted(ages) and ages[-1] == pytest.approx(0.5, abs=0.011)


def test_a_dropout_leaves_a_gap_in_the_bag(dropout_runs, tmp_path: Path) -> None:
    *_, faulty = dropout_runs
    simulate(faulty, 2.0, 4, tmp_path / 'gap')
    with AnyReader([tmp_path / 'gap']) as reader:
        stamps = [s for c, s, _ in reader.messages() if c.topic == '/hitch/wrench']
        imu = [s for c, s, _ in reader.messages() if c.topic == '/imu/data']
    t0 = imu[0]
    gap = [(s - t0) * 1e-9 for s in imu if s not in set(stamps)]
    assert len(stamps) == len(imu) - 50
    assert min(gap) == pytest.approx(1.0) and max(gap) == pytest.approx(1.49)
    assert 'wrench_dropout:1:0.5' in (tmp_path / 'gap' / 'metadata.yaml').read_text()
