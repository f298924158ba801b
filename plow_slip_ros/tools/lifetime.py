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
"""Worker processes that die with their parent, SIGKILL included.

A process pool's workers (:class:`concurrent.futures.ProcessPoolExecutor`) outlive a parent
that is killed by SIGKILL (no handler runs, nothing closes the pool): they go on with the
task in hand, then wait on their queue, reparented to init. :func:`die_with_parent` is the
pool's initializer (:func:`process_pool` makes such a pool); in each worker it

- asks the kernel (Linux ``prctl(PR_SET_PDEATHSIG, SIGKILL)`` through ctypes) to SIGKILL the
  worker when the thread that started it ends, when that thread is the parent's main thread
  (it lives as long as the parent process; the death signal of a worker started from
  another thread would fire when that thread ends);
- runs a daemon thread that compares ``os.getppid()`` with the parent's pid every
  :data:`WATCH_PERIOD` and ends the worker (``os._exit``) once it differs (the parent died and
  the worker was reparented): on every POSIX system, whatever thread started it;
- ends at once when the parent is already gone when the initializer runs.

Dask's worker processes (``plow-slip batch``) need none of this: their nanny's process keeps a
pipe to each worker, whose reader ends the worker when the pipe closes.
"""
from __future__ import annotations

import ctypes
import os
import signal
import sys
import threading
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context

#: Period of the parent watch [s].
WATCH_PERIOD = 0.5
#: prctl option: the signal the calling process gets when its parent thread dies.
PR_SET_PDEATHSIG = 1
#: Exit status of a worker ended by the parent watch.
ORPHAN_EXIT = 70


def _watch(parent_pid: int, period: float) -> None:
    while True:
        if os.getppid() != parent_pid:
            os._exit(ORPHAN_EXIT)
        time.sleep(period)


def death_signal() -> bool:
    """Set SIGKILL as this process's parent-death signal (Linux); False where unavailable."""
    if not sys.platform.startswith('linux'):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def die_with_parent(parent_pid: int, pdeathsig: bool = True,
                    period: float = WATCH_PERIOD) -> None:
    """Initializer of a worker process: end it when the process ``parent_pid`` dies.

    Args:
        parent_pid: The pid of the process that made the pool.
        pdeathsig: Also ask for SIGKILL on the death of the starting thread (set it only
            when the pool is made on the parent's main thread; see the module doc).
        period: Period of the parent watch [s].
    """
    if pdeathsig:
        death_signal()
    if os.getppid() != parent_pid:      # the parent died before the watch began
        os._exit(ORPHAN_EXIT)
    threading.Thread(target=_watch, args=(parent_pid, period), daemon=True,
                     name='plow-slip-parent-watch').start()


def process_pool(max_workers: int) -> ProcessPoolExecutor:
    """A 'spawn' process pool whose workers die with this process (:func:`die_with_parent`)."""
    main = threading.current_thread() is threading.main_thread()
    return ProcessPoolExecutor(max_workers=max_workers, mp_context=get_context('spawn'),
                               initializer=die_with_parent, initargs=(os.getpid(), main))
