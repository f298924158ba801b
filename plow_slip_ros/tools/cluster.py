# Copyright 2026 plow_slip_ros maintainers
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.
"""The batch's Dask cluster and its OUTDIR: the start-up of a local cluster, worker deaths, a lock.

- :func:`start_local_cluster`: a local cluster on loopback whose scheduler fails a task at the
  first death of its worker process (``allowed_failures=0``: :func:`worker_died` tells the
  batch, which says so on the bag's row and runs it once more); a worker process that dies
  while the cluster starts fails the start, which is tried :data:`START_TRIES` times before a
  :class:`ClusterError` of one line.
- :func:`outdir_lock`: one batch at a time per OUTDIR, an ``flock`` on ``OUTDIR/batch.lock``.
"""
from __future__ import annotations

import contextlib
import fcntl
import os
from pathlib import Path
from typing import Any, Iterator

from plow_slip_ros.errors import InputError, PlowSlipError

LOCK_FILE = 'batch.lock'
#: Attempts to start a local cluster (a worker process can die while it starts).
START_TRIES = 2


class ClusterError(PlowSlipError):
    """The Dask cluster could not be started or reached."""


@contextlib.contextmanager
def outdir_lock(outdir: Path) -> Iterator[None]:
    """Hold the one batch's exclusive lock on ``outdir`` (``flock`` of ``outdir/batch.lock``).

    The kernel drops the lock when the process ends, however it ends (SIGKILL included), so a
    dead batch leaves no stale lock; the file stays, holding the last holder's pid.

    Raises:
        InputError: Another process holds the lock (its pid is in the message), or the lock
            file cannot be opened or locked.
    """
    path = outdir / LOCK_FILE
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
    except OSError as err:
        raise InputError(f'-o {outdir}: cannot open {LOCK_FILE}: {err.strerror or err}') \
            from err
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 32, 0).decode('ascii', 'replace').strip() or '?'
            raise InputError(f'-o {outdir}: another batch is writing into it (pid {holder}); '
                             'wait for it to end or give another OUTDIR') from None
        except OSError as err:
            raise InputError(f'-o {outdir}: cannot lock {LOCK_FILE}: {err.strerror or err}') \
                from err
        os.ftruncate(fd, 0)
        os.pwrite(fd, f'{os.getpid()}\n'.encode('ascii'), 0)
        yield
    finally:
        os.close(fd)     # releases the lock


def causes(err: BaseException | None) -> str:
    """``err`` and its causes in one line: 'Nanny failed to start. (Nanny failed to ...)'."""
    texts = []
    while err is not None and len(texts) < 3:
        texts.append(' '.join(str(err).split()) or type(err).__name__)
        err = err.__cause__ or err.__context__
    return (texts[0] + ''.join(f' ({t})' for t in texts[1:])) if texts else 'no error'


def start_local_cluster(n_workers: int) -> Any:
    """A local cluster of ``n_workers`` processes, one thread each, on loopback.

    The scheduler allows no task failure (``allowed_failures=0``): a worker process that dies
    on a task fails that task at once with ``KilledWorker``, and
    :func:`plow_slip_ros.tools.batch.run_batch` says so on the bag's row and runs it once
    more. A worker process that dies while the cluster starts (``Nanny failed to start``)
    fails the start: it is tried :data:`START_TRIES` times.

    Raises:
        ClusterError: Every start failed.
    """
    import logging

    from distributed import LocalCluster
    last: Exception | None = None
    for _ in range(START_TRIES):
        try:
            return LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True,
                                host='127.0.0.1', dashboard_address=':0',
                                silence_logs=logging.ERROR,
                                scheduler_kwargs={'allowed_failures': 0})
        except Exception as err:  # noqa: BLE001 - distributed: RuntimeError, OSError, ...
            last = err
    raise ClusterError(f'the local Dask cluster of {n_workers} worker process(es) did not '
                       f'start in {START_TRIES} tries: {causes(last)}; a worker process died '
                       'while it started (out of memory, or killed?): try fewer --workers'
                       ) from last


def worker_died(err: BaseException) -> bool:
    """True when ``err`` (a future's) says its worker process died (``KilledWorker``)."""
    from distributed import KilledWorker
    return isinstance(err, KilledWorker)
