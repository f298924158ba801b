"""``plow-slip batch``: the shipped bags and a corrupt one on real Dask clusters."""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import time
from pathlib import Path

import pytest

from install_space import executable
from cli_in_process import cli
from plow_slip_ros.pipeline.config import preset_for_bag
from plow_slip_ros.tools.batch import (
    RESULTS, SEGMENT_SECONDS, SEGMENTS_FILE, SUMMARY_FILE, read_table, run_batch)

ROOT = Path(__file__).resolve().parent.parent
BAGS = ROOT / 'bags'
SHIPPED = sorted(p for p in BAGS.iterdir() if (p / 'metadata.yaml').is_file())
PLOW_SLIP = executable('plow-slip')


@pytest.fixture(scope='module')
def cluster():
    """A real two-process Dask cluster on loopback."""
    from distributed import LocalCluster
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host='127.0.0.1',
                      dashboard_address=':0') as c:
        yield c


@pytest.fixture(scope='module')
def corrupt(tmp_path_factory):
    """A copy of a shipped bag whose .mcap is its first 3 kB followed by random bytes."""
    bag = tmp_path_factory.mktemp('bad') / 'corrupt_bag'
    shutil.copytree(BAGS / 'wheeled_furrow', bag)
    mcap = bag / 'wheeled_furrow.mcap'
    head = mcap.read_bytes()[:3000]
    mcap.write_bytes(head + os.urandom(20000))
    return bag


def leftovers(root: Path) -> list[Path]:
    """Hidden temporaries below ``root`` (atomic writes' siblings)."""
    return [p for p in root.rglob('.*')]


def test_batch_on_a_cluster_and_rerun(cluster, corrupt, tmp_path):
    out = tmp_path / 'season'
    rc, stdout, stderr = cli('batch', str(BAGS), str(corrupt), '-o', str(out), '--scheduler',
                             cluster.scheduler_address, '--no-bags')
    assert rc == 2, stderr              # a bag failed: said on stdout and in one line
    assert stderr.strip() == 'plow-slip: error: 1 of 6 bags failed'
    assert '6 bags (6 replayed, 0 already done, 1 errors)' in stdout
    rows = {Path(r['bag']).name: r for r in read_table(out / SUMMARY_FILE)}
    assert set(rows) == {p.name for p in SHIPPED} | {'corrupt_bag'}
    bad = rows.pop('corrupt_bag')
    assert bad['status'] == 'error' and 'corrupt' in bad['error'] and bad['duration'] is None
    for name, r in rows.items():
        assert r['status'] == 'ok' and r['error'] == '', r
        assert r['kind'] == preset_for_bag(BAGS / name)
        assert abs(r['duration'] - 60.0) < 0.5
        assert 100.0 < r['distance'] < 140.0     # about 2 m/s for 60 s
        assert r['valid_cycles'] + r['invalid_cycles'] == r['cycles'] > 1000
        assert sum(r[f'faults_{n}'] for n in ('input_missing', 'input_stale',
                                              'input_rejected', 'solver_failed')) \
            == r['invalid_cycles']
        assert 0.0 < r['mean_delta'] < 0.2 and r['force_bias_std'] > 0.0
        assert r['curvature_rms_error'] is not None and r['estimate_updates'] > 0
        assert r['output'] == '' and r['worker_deaths'] == 0
    assert not (out / 'bags').exists()
    # the figure the replay itself reports
    rc, stdout, stderr = cli('replay', str(BAGS / 'crawler_offset_plow'), '-o',
                             str(tmp_path / 'r'), '--json')
    assert rc == 0, stderr
    assert rows['crawler_offset_plow']['curvature_rms_error'] == \
        json.loads(stdout)['curvature_rms_error']
    segments = read_table(out / SEGMENTS_FILE)
    assert len(segments) == 5 * round(60.0 / SEGMENT_SECONDS)
    assert all(s['samples'] > 400 and s['force_x'] < 0.0 for s in segments)
    assert not leftovers(out)
    # a rerun: every result is complete, no task runs, the result files stay as they are
    stamps = {p: p.stat().st_mtime_ns for p in (out / RESULTS).iterdir()}
    assert len(stamps) == 12
    ran = []
    report = run_batch([BAGS, corrupt], out, scheduler=cluster.scheduler_address,
                       write_bags=False, on_result=ran.append)
    assert (report.ran, report.skipped, report.errors, ran) == (0, 6, 1, [])
    assert {p: p.stat().st_mtime_ns for p in (out / RESULTS).iterdir()} == stamps
    assert len(read_table(out / SUMMARY_FILE)) == 6
    # a changed bag (its mtime) is replayed again, the others not
    os.utime(corrupt / 'metadata.yaml')
    report = run_batch([BAGS, corrupt], out, scheduler=cluster.scheduler_address,
                       write_bags=False, on_result=ran.append)
    assert (report.ran, report.skipped, len(ran)) == (1, 5, 1)
    assert len(read_table(out / SUMMARY_FILE)) == 6


def test_local_cluster_with_output_bags(tmp_path):
    out = tmp_path / 'one'
    rc, stdout, stderr = cli('batch', str(BAGS / 'symmetric_control'), '-o', str(out),
                             '--workers', '1', '--set', 'adaptation.enabled=false')
    assert rc == 0, stderr
    (row,) = read_table(out / SUMMARY_FILE)
    assert row['status'] == 'ok' and row['force_bias'] is None   # adaptation off
    assert Path(row['output']).parent == out / 'bags'
    assert (Path(row['output']) / 'metadata.yaml').is_file()
    assert not leftovers(out)


def test_bad_arguments(tmp_path):
    rc, _, stderr = cli('batch', str(tmp_path / 'missing'), '-o', str(tmp_path / 'o'))
    assert rc == 2 and 'no such file' in stderr
    (tmp_path / 'empty').mkdir()
    rc, _, stderr = cli('batch', str(tmp_path / 'empty'), '-o', str(tmp_path / 'o'))
    assert rc == 2 and 'no rosbag2 folder' in stderr
    assert not (tmp_path / 'o').exists()


def test_ctrl_c_leaves_no_partial_result(tmp_path):
    out = tmp_path / 'interrupted'
    proc = subprocess.Popen([str(PLOW_SLIP), 'batch', str(BAGS), '-o', str(out), '--workers',
                             '2'], stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=ROOT,
                            start_new_session=True)
    deadline = time.monotonic() + 120.0
    while time.monotonic() < deadline and proc.poll() is None and \
            not list((out / 'bags').glob('.*')):     # a replay is writing its bag
        time.sleep(0.05)
    assert proc.poll() is None, proc.communicate()
    os.killpg(proc.pid, signal.SIGINT)               # Ctrl-C on a terminal: the whole group
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    assert not leftovers(out)
    assert not (out / SUMMARY_FILE).exists() and not (out / SEGMENTS_FILE).exists()
    done = sorted((out / RESULTS).glob('*.parquet'))
    for p in done:                                   # completed results are whole
        read_table(p)
    assert len(done) % 2 == 0 and len(done) < 10
