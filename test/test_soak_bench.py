"""bench/soak.py's own logic: the missed-cycle windows and the busy-core burner's end.

Known answers for :func:`missed_windows` (a cycle on another wrench of the window counts, an
empty window is one miss), and the burner of ``--busy-core`` gone after the run, after a
KeyboardInterrupt (SIGINT, SIGTERM) and after a SIGKILL of the bench itself.
"""
import os
import signal
import subprocess
import sys
import time

from bench_modules import BENCH, bench_module

sys.path.insert(0, str(BENCH))     # soak imports node_latency's helpers
soak = bench_module('soak')
MS = 1_000_000


def test_missed_windows_known_answer():
    sent = [k * 10 * MS for k in range(20)]                  # 100 Hz wrenches, 0..190 ms
    due, missed = soak.missed_windows(sent, {0, 60 * MS, 150 * MS}, 20.0)
    assert due == [0, 50 * MS, 100 * MS, 150 * MS]           # 0.9 / 20 Hz = 45 ms apart
    assert missed == [100 * MS]        # 60 ms lies in [50, 100): re-phased, not missed
    assert soak.missed_windows(sent, set(sent), 100.0)[1] == []
    assert len(soak.missed_windows(sent, set(), 100.0)[1]) == 20


def gone(pid):
    try:
        return open(f'/proc/{pid}/stat').read().split()[2] == 'Z'
    except OSError:
        return True


def wait_gone(pid, deadline=60.0):
    end = time.monotonic() + deadline
    while not gone(pid):
        assert time.monotonic() < end, f'{pid} still runs'
        time.sleep(0.05)


def test_the_burner_ends_with_the_block_and_on_an_interrupt():
    with soak.BusyCore(True) as busy:
        pid = busy.proc.pid
        assert busy.proc.poll() is None
    assert busy.proc.returncode is not None and gone(pid)
    try:
        with soak.BusyCore(True) as busy:
            pid = busy.proc.pid
            raise KeyboardInterrupt
    except KeyboardInterrupt:
        pass
    assert gone(pid)
    with soak.BusyCore(False) as idle:
        assert idle.proc is None


def test_the_burner_dies_with_a_killed_bench(tmp_path):
    script = (f'import sys, time; sys.path.insert(0, {str(BENCH)!r}); import soak\n'
              'with soak.BusyCore(True) as b:\n'
              '    print(b.proc.pid, flush=True)\n'
              '    time.sleep(600)\n')
    bench = subprocess.Popen([sys.executable, '-c', script], stdout=subprocess.PIPE, text=True,
                             env={**os.environ, 'PYTHONPATH': os.pathsep.join(sys.path)})
    try:
        pid = int(bench.stdout.readline())
        assert not gone(pid)
        bench.send_signal(signal.SIGKILL)
        bench.wait(timeout=60)
        wait_gone(pid)                     # PR_SET_PDEATHSIG: the kernel killed it
    finally:
        if bench.poll() is None:
            bench.kill()
            bench.wait()
