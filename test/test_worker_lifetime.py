"""Worker processes die with their parent, SIGKILL included: ``evaluate`` and ``batch``."""
from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

from multiprocessing import get_context

import pytest

from install_space import executable
from plow_slip_ros.tools.lifetime import ORPHAN_EXIT, die_with_parent, process_pool

ROOT = Path(__file__).resolve().parent.parent
PLOW_SLIP = executable('plow-slip')
GONE_WITHIN = 5.0      # [s]


def stat(pid: int) -> tuple[str, int, float] | None:
    """(state, parent pid, user CPU [s]) of a process from /proc; None when it is gone."""
    try:
        text = Path(f'/proc/{pid}/stat').read_text()
    except OSError:
        return None
    fields = text[text.rindex(')') + 2:].split()
    return fields[0], int(fields[1]), int(fields[11]) / os.sysconf('SC_CLK_TCK')


def workers_of(pid: int) -> list[int]:
    """The multiprocessing 'spawn' workers below ``pid`` (not its resource tracker)."""
    parents = {}
    for entry in Path('/proc').iterdir():
        if entry.name.isdigit() and (st := stat(int(entry.name))) is not None:
            parents[int(entry.name)] = st[1]
    below = {pid}
    changed = True
    while changed:
        more = {c for c, p in parents.items() if p in below} - below
        below |= more
        changed = bool(more)
    out = []
    for child in sorted(below - {pid}):
        try:
            cmdline = Path(f'/proc/{child}/cmdline').read_bytes()
        except OSError:
            continue
        if b'spawn_main' in cmdline:
            out.append(child)
    return out


def busy_workers(proc: subprocess.Popen, n: int, cpu: float, timeout: float = 180.0):
    """Wait until ``n`` workers of ``proc`` have used ``cpu`` s of CPU each (inside tasks)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.poll() is None:
        ws = workers_of(proc.pid)
        stats = [stat(w) for w in ws]
        if len(ws) >= n and all(st is not None and st[2] >= cpu for st in stats):
            return ws
        time.sleep(0.2)
    proc.kill()
    pytest.fail(f'no {n} busy workers: {proc.communicate()}')


def gone(workers: list[int], timeout: float) -> list[int]:
    """The workers still running (not dead, not zombies) after ``timeout`` [s]."""
    deadline = time.monotonic() + timeout
    alive = workers
    while alive and time.monotonic() < deadline:
        time.sleep(0.1)
        alive = [w for w in workers if (st := stat(w)) is not None and st[0] != 'Z']
    for w in alive:     # do not leave them to the next test
        os.kill(w, signal.SIGKILL)
    return alive


def sigkill_parent(args: list[str], n: int, cpu: float) -> list[int]:
    proc = subprocess.Popen([str(PLOW_SLIP), *args], cwd=ROOT, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    workers = busy_workers(proc, n, cpu)
    os.kill(proc.pid, signal.SIGKILL)           # the parent only, not its group
    proc.wait(timeout=30)
    return gone(workers, GONE_WITHIN)


def test_evaluate_workers_die_with_a_sigkilled_parent(tmp_path):
    alive = sigkill_parent(['evaluate', '--quick', '--jobs', '2', '--out', str(tmp_path)],
                           2, 2.0)
    assert alive == []


def test_batch_workers_die_with_a_sigkilled_parent(tmp_path):
    # all five shipped bags: one alone may be replayed before its worker has used the CPU
    alive = sigkill_parent(['batch', str(ROOT / 'bags'), '-o', str(tmp_path / 'o'),
                            '--workers', '1', '--no-bags'], 1, 1.5)
    assert alive == []


def test_a_worker_whose_parent_is_gone_ends_at_once():
    """The initializer in a process whose parent pid is not the one given: exit ORPHAN_EXIT."""
    p = get_context('spawn').Process(target=die_with_parent,
                                     args=(os.getpid() + 10 ** 6, False, 0.05))
    p.start()
    p.join(timeout=60)
    assert p.exitcode == ORPHAN_EXIT


def test_the_pool_runs_tasks():
    with process_pool(2) as pool:
        assert {pool.submit(os.getppid).result(timeout=60) for _ in range(4)} == {os.getpid()}
