"""``plow-slip calibrate``: a simulated season with known side soils, fitted and replayed."""
from __future__ import annotations

import json
from dataclasses import replace

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from cli_in_process import cli
from plow_slip_ros.formats.params_file import preset_path, read_parameter_file
from plow_slip_ros.pipeline.config import load_node_config
from plow_slip_ros.sim import get_scenario, simulate
from plow_slip_ros.sim.scenarios import LOAM_STUBBLE
from plow_slip_ros.sim.soil import FieldSoils
from plow_slip_ros.tools.batch import SEGMENTS_FILE, SUMMARY_FILE, read_table, run_batch
from plow_slip_ros.tools.calibrate import MAX_CHI2_PER_DOF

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


@pytest.fixture(scope='module')
def table(season, tmp_path_factory):
    """The season's batch OUTDIR (the preset, adaptation off)."""
    out = tmp_path_factory.mktemp('preset') / 'preset'
    report = run_batch([season], out, overrides=FIXED, workers=2, write_bags=False,
                       progress=False)
    assert report.errors == 0
    return out


def write_rows(path, rows):
    """Rows as a Parquet table as they are (NaN kept: pyarrow, not the batch's writer)."""
    pq.write_table(pa.Table.from_pylist(rows), path)
    return path


def test_calibration_recovers_the_friction_difference_and_halves_the_error(table, season,
                                                                           tmp_path):
    params_file = tmp_path / 'field_a.yaml'
    # the model explains this season only with f_furrow below 0: d_f ends at its bound
    # (f_right = 0), and the fit is refused unless --force
    rc, stdout, stderr = cli('calibrate', str(table), '-o', str(params_file),
                             '--field', 'field_a', '--json')
    assert rc == 2 and stdout == '' and len(stderr.splitlines()) == 1, stderr
    assert stderr.startswith('plow-slip: error: calibration refused: d_f = -0.0800 is at its '
                             'lower bound -0.0800 (soil.right.rolling_resistance')
    assert stderr.rstrip().endswith('(--force writes it anyway)')
    assert not params_file.exists()
    rc, stdout, stderr = cli('calibrate', str(table), '-o', str(params_file),
                             '--field', 'field_a', '--json', '--force')
    assert rc == 0, stderr
    assert stderr.startswith('plow-slip: warning: d_f = -0.0800 is at its lower bound')
    assert '# WARNING (written with --force): d_f = -0.0800' in params_file.read_text()
    fit = json.loads(stdout)
    assert fit['problems'] and fit['chi2'] / fit['dof'] < MAX_CHI2_PER_DOF
    assert fit['d_f_std'] > 1e-3        # not the 1e-8 of a fit pressed on a wall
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
    before = {r['bag']: r['curvature_rms_error'] for r in read_table(table / SUMMARY_FILE)}
    after = {r['bag']: r['curvature_rms_error'] for r in read_table(
        tmp_path / 'calibrated' / SUMMARY_FILE)}
    assert calibrated.errors == 0 and set(before) == set(after)
    for bag in before:     # the target: the error at least halved
        assert after[bag] <= 0.5 * before[bag], (bag, before[bag], after[bag])


def test_calibrate_bad_input(tmp_path):
    rc, _, stderr = cli('calibrate', str(tmp_path / 'nothing'), '-o', str(tmp_path / 'p.yaml'))
    assert rc == 2 and 'no such file' in stderr
    assert not (tmp_path / 'p.yaml').exists()
    bad = tmp_path / 'bad.mcap'
    bad.write_bytes(b'not a bag' * 20)
    rc, _, stderr = cli('calibrate', str(bad), '-o', str(tmp_path / 'p.yaml'), '--workers', '1')
    assert rc == 2 and len(stderr.splitlines()) == 1, stderr
    assert stderr.startswith(f'plow-slip: error: 1 of 1 bags did not replay (first: {bad}: ')
    assert not (tmp_path / 'p.yaml').exists()


def test_contradictory_tables_are_refused(table, tmp_path):
    rows = read_table(table / SEGMENTS_FILE)
    for r in rows[1::2]:           # every other segment turns the other way
        r['measured_curvature'] = -r['measured_curvature']
        r['measured_drift'] = -r['measured_drift']
    bad = write_rows(tmp_path / 'contradictory.parquet', rows)
    rc, stdout, stderr = cli('calibrate', str(bad), '-o', str(tmp_path / 'p.yaml'))
    assert rc == 2 and len(stderr.splitlines()) == 1, stderr
    assert 'calibration refused: chi2/dof = ' in stderr
    chi2_dof = float(stderr.split('chi2/dof = ')[1].split()[0])
    assert chi2_dof > 5 * MAX_CHI2_PER_DOF
    assert not (tmp_path / 'p.yaml').exists()


def test_nan_in_a_table_is_bad_input_with_its_row(table, tmp_path):
    rows = read_table(table / SEGMENTS_FILE)
    rows[4]['force_y'] = float('nan')
    bad = write_rows(tmp_path / 'nan.parquet', rows)
    rc, _, stderr = cli('calibrate', str(bad), '-o', str(tmp_path / 'p.yaml'))
    assert rc == 2 and len(stderr.splitlines()) == 1, stderr
    assert stderr.startswith('plow-slip: error: bad input: row 4 (bag ')
    assert f"segment {rows[4]['segment']}): force_y = nan" in stderr
    assert 'equilibrium' not in stderr and not (tmp_path / 'p.yaml').exists()


def test_config_takes_only_its_tractor_kind(table, tmp_path):
    rows = read_table(table / SEGMENTS_FILE)
    # the same segments again as a crawler's, turning the other way: taken in, they would
    # wreck the fit
    crawler = [dict(r, bag=r['bag'] + '_crawler', kind='tracked',
                    measured_curvature=-r['measured_curvature']) for r in rows]
    mixed = write_rows(tmp_path / 'mixed.parquet', rows + crawler)
    rc, stdout, stderr = cli('calibrate', str(mixed), '-o', str(tmp_path / 'p.yaml'),
                             '--config', 'wheeled', '--json', '--force')
    assert rc == 0, stderr
    assert f'note: {len(crawler)} segments of other tractor kinds left out (wheeled is ' \
        'wheeled)' in stderr
    fit = json.loads(stdout)
    assert fit['segments'] == 9 and fit['bags'] == 3
    assert fit['chi2'] / fit['dof'] < MAX_CHI2_PER_DOF
    only_wheeled = write_rows(tmp_path / 'wheeled.parquet', rows)
    rc, _, stderr = cli('calibrate', str(only_wheeled), '-o', str(tmp_path / 'q.yaml'),
                        '--config', 'tracked')
    assert rc == 2 and 'no tracked segment: the inputs are wheeled' in stderr
    assert not (tmp_path / 'q.yaml').exists()
