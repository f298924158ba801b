"""``plow-slip calibrate``: a simulated season with known side soils, fitted and replayed."""
from __future__ import annotations

import json
from dataclasses import replace

import pytest

from cli_in_process import cli
from plow_slip_ros.formats.params_file import preset_path, read_parameter_file
from plow_slip_ros.pipeline.config import load_node_config
from plow_slip_ros.sim import get_scenario, simulate
from plow_slip_ros.sim.scenarios import LOAM_STUBBLE
from plow_slip_ros.sim.soil import FieldSoils
from plow_slip_ros.tools.batch import SUMMARY_FILE, read_table, run_batch

#: The simulated furrow side: the land side's loam with this much more rolling resistance,
#: the same cohesion and friction angle (so the friction difference is 0).
SIM_DF = 0.02
DEPTHS = (0.14, 0.20, 0.26)      # [m] plow depth of the three bags: three drafts
FIXED = {'adaptation.enabled': False}


@pytest.fixture(scope='module')
def season(tmp_path_factory):
    """Three 30 s bags of the wheeled tractor on one field (right side in the furrow)."""
    root = tmp_path_factory.mktemp('season') / 'field_a'
    base = get_scenario('wheeled_furrow')
    furrow = replace(LOAM_STUBBLE, rolling_resistance=LOAM_STUBBLE.rolling_resistance + SIM_DF)
    for i, depth in enumerate(DEPTHS):
        sc = replace(base, name=f'field_a_{i}', soils=FieldSoils.uniform(LOAM_STUBBLE, furrow),
                     plow=replace(base.plow, depth=depth, landside_fraction=1.0), roll=0.105)
        simulate(sc, 30.0, 20 + i, root / f'bag{i}')
    return root


def test_calibration_recovers_the_friction_difference_and_halves_the_error(season, tmp_path):
    preset = run_batch([season], tmp_path / 'preset', overrides=FIXED, workers=2,
                       write_bags=False, progress=False)
    assert preset.errors == 0
    params_file = tmp_path / 'field_a.yaml'
    rc, stdout, stderr = cli('calibrate', str(tmp_path / 'preset'), '-o', str(params_file),
                             '--field', 'field_a', '--json')
    assert rc == 0, stderr
    fit = json.loads(stdout)
    assert fit['bags'] == 3 and fit['segments'] == 9 and fit['furrow_side'] == 'right'
    # the simulator's friction is Mohr-Coulomb: equal c and phi on both sides -> d_mu = 0;
    # the preset assumes -0.15
    assert abs(fit['d_mu']) < 0.05 and fit['d_mu_std'] > 0.0
    # the file: the preset's content with the furrow side's soil replaced
    old = read_parameter_file(preset_path('wheeled'))
    new = read_parameter_file(params_file)
    assert set(new) == set(old)
    changed = {k for k in old if old[k] != new[k]}
    assert changed <= {'soil.right.mu_x', 'soil.right.mu_y', 'soil.right.rolling_resistance'}
    assert new['soil.right.mu_x'] == pytest.approx(new['soil.left.mu_x'] + fit['d_mu'],
                                                   abs=1e-4)
    load_node_config(params_file)   # the node and the CLI load it
    calibrated = run_batch([season], tmp_path / 'calibrated', config=str(params_file),
                           overrides=FIXED, workers=2, write_bags=False, progress=False)
    before = {r['bag']: r['curvature_rms_error'] for r in read_table(
        tmp_path / 'preset' / SUMMARY_FILE)}
    after = {r['bag']: r['curvature_rms_error'] for r in read_table(
        tmp_path / 'calibrated' / SUMMARY_FILE)}
    assert calibrated.errors == 0 and set(before) == set(after)
    for bag in before:     # the target: the error at least halved
        assert after[bag] <= 0.5 * before[bag], (bag, before[bag], after[bag])


def test_calibrate_bad_input(tmp_path):
    rc, _, stderr = cli('calibrate', str(tmp_path / 'nothing'), '-o', str(tmp_path / 'p.yaml'))
    assert rc == 2 and 'no such file' in stderr
    assert not (tmp_path / 'p.yaml').exists()
