"""``plow-slip batch`` under faults, on real local Dask clusters: OS errors, dying workers, a lock.

The faults are real: a worker's file-size limit (RLIMIT_FSIZE, EFBIG on the output bag), a
worker process SIGKILLed when a task starts executing on it, a worker process that exits while
the cluster starts; each is brought in by a Dask worker preload script the test writes.
"""
from __future__ import annotations

import os
from pathlib import Path

import dask
import distributed  # noqa: F401 - its config defaults loaded before any dask.config.set
import pytest

from cli_in_process import cli
from plow_slip_ros.tools.batch import FAILED, RESULTS, SUMMARY_FILE, read_table
from plow_slip_ros.tools.cluster import START_TRIES, outdir_lock

ROOT = Path(__file__).resolve().parent.parent
BAG = ROOT / 'bags' / 'symmetric_control'


def preload(tmp_path: Path, name: str, text: str) -> dict:
    """A Dask config that runs ``text`` as a worker preload script."""
    script = tmp_path / f'{name}.py'
    script.write_text(text, encoding='utf-8')
    return {'distributed.worker.preload': [str(script)]}


def results(out: Path) -> list[Path]:
    return sorted((out / RESULTS).glob('*.parquet'))


FILE_SIZE_LIMIT = '''
import resource, signal
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)    # a write past the limit fails with EFBIG
resource.setrlimit(resource.RLIMIT_FSIZE, (100_000, 100_000))
'''


def test_an_os_error_is_not_cached_and_the_rerun_replays_the_bag(tmp_path):
    out = tmp_path / 'season'
    with dask.config.set(preload(tmp_path, 'fsize', FILE_SIZE_LIMIT)):
        rc, stdout, stderr = cli('batch', str(BAG), '-o', str(out), '--workers', '1')
    assert rc == 2, stderr
    assert stderr.strip() == 'plow-slip: error: 1 of 1 bags failed, 1 to retry on the next run'
    assert '1 bags (1 replayed, 0 already done, 1 errors)' in stdout
    assert 'File too large' in stdout
    (row,) = read_table(out / SUMMARY_FILE)
    assert row['status'] == FAILED and 'Errno 27' in row['error']
    assert results(out) == []                       # not kept as the bag's result
    rc, stdout, stderr = cli('batch', str(BAG), '-o', str(out), '--workers', '1')
    assert rc == 0, stderr
    assert '1 bags (1 replayed, 0 already done, 0 errors)' in stdout
    (row,) = read_table(out / SUMMARY_FILE)
    assert row['status'] == 'ok' and row['worker_deaths'] == 0
    assert len(results(out)) == 2


def test_every_bag_failed_exits_2(tmp_path):
    bad = tmp_path / 'bad.mcap'
    bad.write_bytes(b'not a bag at all' * 10)
    rc, stdout, stderr = cli('batch', str(bad), '-o', str(tmp_path / 'o'), '--workers', '1')
    assert rc == 2
    assert stderr.strip() == 'plow-slip: error: 1 of 1 bags failed'
    assert stdout.count('\n') == 2 and 'error: ' in stdout.splitlines()[1]
    (row,) = read_table(tmp_path / 'o' / SUMMARY_FILE)
    assert row['status'] == 'error'                 # the bag's own fault: kept
    assert len(results(tmp_path / 'o')) == 2


def killer(marker: Path, deaths: int) -> str:
    """A preload: the worker process kills itself (SIGKILL) as a batch task starts executing,
    ``deaths`` times over the cluster's life (counted in ``marker``)."""
    return f'''
import os, signal
from pathlib import Path
from distributed import WorkerPlugin
MARKER = Path({str(marker)!r})


class Die(WorkerPlugin):
    def transition(self, key, start, finish, **kwargs):
        if finish == 'executing' and str(key).startswith('plow-slip-'):
            n = int(MARKER.read_text()) if MARKER.exists() else 0
            if n < {deaths}:
                MARKER.write_text(str(n + 1))
                os.kill(os.getpid(), signal.SIGKILL)


async def dask_setup(worker):
    await worker.plugin_add(Die(), name='die')
'''


def test_a_worker_death_is_reported_and_retried_once(tmp_path):
    marker = tmp_path / 'deaths'
    out = tmp_path / 'once'
    with dask.config.set(preload(tmp_path, 'die1', killer(marker, 1))):
        rc, stdout, stderr = cli('batch', str(BAG), '-o', str(out), '--workers', '1',
                                 '--no-bags')
    assert rc == 0, stderr
    assert marker.read_text() == '1'
    assert f'note: {BAG}: a worker process died on it; it ran again' in stdout
    (row,) = read_table(out / SUMMARY_FILE)
    assert row['status'] == 'ok' and row['worker_deaths'] == 1 and row['cycles'] > 1000
    assert len(results(out)) == 2
    # dies on the retry too: 'failed', not kept, exit 2
    marker.unlink()
    out = tmp_path / 'twice'
    with dask.config.set(preload(tmp_path, 'die2', killer(marker, 2))):
        rc, stdout, stderr = cli('batch', str(BAG), '-o', str(out), '--workers', '1',
                                 '--no-bags')
    assert rc == 2
    assert marker.read_text() == '2'
    assert stderr.strip() == 'plow-slip: error: 1 of 1 bags failed, 1 to retry on the next run'
    (row,) = read_table(out / SUMMARY_FILE)
    assert row['status'] == FAILED and row['worker_deaths'] == 2
    assert row['error'].startswith('a worker process died on this bag 2 times (')
    assert results(out) == []


def test_a_worker_dying_at_start_up_is_retried_then_one_line(tmp_path):
    marker = tmp_path / 'started'
    once = f'''
import os
from pathlib import Path
MARKER = Path({str(marker)!r})
if not MARKER.exists():
    MARKER.write_text('1')
    os._exit(3)
'''
    with dask.config.set(preload(tmp_path, 'once', once)):
        rc, stdout, stderr = cli('batch', str(BAG), '-o', str(tmp_path / 'a'), '--workers',
                                 '1', '--no-bags')
    assert rc == 0, stderr
    assert marker.is_file() and '0 errors' in stdout
    with dask.config.set(preload(tmp_path, 'always', 'import os\nos._exit(3)\n')):
        rc, stdout, stderr = cli('batch', str(BAG), '-o', str(tmp_path / 'b'), '--workers',
                                 '1', '--no-bags')
    assert rc == 2 and stdout == ''
    assert len(stderr.splitlines()) == 1 and 'internal error' not in stderr
    assert stderr.startswith('plow-slip: error: the local Dask cluster of 1 worker process(es)'
                             f' did not start in {START_TRIES} tries: Nanny failed to start')
    assert 'a worker process died while it started' in stderr
    assert not (tmp_path / 'b' / SUMMARY_FILE).exists()


def test_a_second_batch_on_the_same_outdir_refuses(tmp_path):
    out = tmp_path / 'locked'
    out.mkdir()
    with outdir_lock(out):
        rc, stdout, stderr = cli('batch', str(BAG), '-o', str(out), '--workers', '1')
    assert rc == 2 and stdout == ''
    assert stderr.strip() == (f'plow-slip: error: -o {out}: another batch is writing into it '
                              f'(pid {os.getpid()}); wait for it to end or give another OUTDIR')
    assert not (out / RESULTS).exists()
    with outdir_lock(out):      # released: no stale lock
        pass
    with pytest.raises(Exception, match='another batch'):
        with outdir_lock(out):
            with outdir_lock(out):
                pass
