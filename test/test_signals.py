"""SIGTERM and SIGHUP end a long command like Ctrl-C: exit 128 + signal, nothing left behind.

Each command runs as its own process (``plow-slip ...``); the signal goes once it has
started writing (its temporary folder exists) or, for the evaluation, once its worker
processes run. Expected: exit 143 (SIGTERM) / 129 (SIGHUP) / 130 (SIGINT), no traceback on
stderr, no output and no temporary left, no worker process left; ``play`` exits 0.
"""
from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

from install_space import executable
from ros_domain import allocate
from plow_slip_ros.cli.signals import Terminated, exit_code, terminate_as_interrupt

ROOT = Path(__file__).resolve().parent.parent
PLOW_SLIP = executable('plow-slip')
BAG = ROOT / 'bags' / 'wheeled_furrow'
CODES = {signal.SIGTERM: 143, signal.SIGHUP: 129, signal.SIGINT: 130}


def start(*argv: str, env: dict | None = None) -> subprocess.Popen:
    return subprocess.Popen([str(PLOW_SLIP), *argv], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=ROOT,
                            env={**os.environ, **(env or {})})


def wait_for(condition, proc: subprocess.Popen, timeout: float = 120.0) -> None:
    """Poll ``condition()`` until true; fail if the process ended first."""
    end = time.monotonic() + timeout
    while not condition():
        assert proc.poll() is None, f'ended before the signal: {proc.communicate()}'
        assert time.monotonic() < end, 'the command never started writing'
        time.sleep(0.01)


def temporaries(folder: Path, name: str) -> list[Path]:
    return [p for p in folder.iterdir() if p.name.startswith(f'.{name}.')]


def finish(proc: subprocess.Popen, signum: int) -> tuple[int, str, str]:
    proc.send_signal(signum)
    stdout, stderr = proc.communicate(timeout=120)
    return proc.returncode, stdout, stderr


def children(pid: int) -> list[int]:
    """Child process ids of ``pid`` (Linux /proc)."""
    out = []
    for task in Path(f'/proc/{pid}/task').iterdir():
        text = (task / 'children').read_text().split()
        out += [int(c) for c in text]
    return out


@pytest.mark.parametrize('signum', (signal.SIGTERM, signal.SIGHUP, signal.SIGINT),
                         ids=lambda s: signal.Signals(s).name)
def test_replay_cleans_up(tmp_path, signum):
    out = tmp_path / 'out'
    proc = start('replay', str(BAG), '-o', str(out))
    wait_for(lambda: any(p.rglob('*.mcap') for p in temporaries(tmp_path, 'out')), proc)
    rc, stdout, stderr = finish(proc, signum)
    left = list(tmp_path.iterdir())
    assert 'Traceback' not in stderr, stderr
    if left == [out] and (out / 'metadata.yaml').is_file():
        # the signal in the last instant, after the commit (a loaded host may hold this test
        # back until then): the complete output bag; the clean-up block may be over, so the
        # default disposition (-signum), the command's own end (0) or the code are all right
        assert rc in (CODES[signum], 0, -signum), (rc, stderr)
    else:
        assert left == [], left          # interrupted: nothing left behind
        assert rc == CODES[signum] and stderr.strip() == '', (rc, stderr)


def test_simulate_cleans_up(tmp_path):
    out = tmp_path / 'sim'
    proc = start('simulate', '--scenario', 'wheeled_furrow', '--duration', '60', '-o',
                 str(out))
    wait_for(lambda: temporaries(tmp_path, 'sim'), proc)
    rc, _, stderr = finish(proc, signal.SIGTERM)
    assert rc == 143 and 'Traceback' not in stderr, stderr
    assert list(tmp_path.iterdir()) == []


def test_evaluate_stops_its_workers(tmp_path):
    plot = tmp_path / 'e.png'
    proc = start('evaluate', '--quick', '--retune', '--out', str(tmp_path / 'ev'), '--plot',
                 str(plot))
    wait_for(lambda: len(children(proc.pid)) >= 2, proc)
    workers = children(proc.pid)
    time.sleep(0.5)
    rc, _, stderr = finish(proc, signal.SIGHUP)
    assert rc == 129 and 'Traceback' not in stderr, stderr
    assert [p for p in tmp_path.rglob('*') if p.is_file()] == []   # no plot, no half cache

    def gone(pid):
        try:
            return Path(f'/proc/{pid}/stat').read_text().split()[2] == 'Z'
        except OSError:
            return True

    # the workers (and multiprocessing's resource tracker) end with the command; allow them a
    # bounded moment to be reaped (polled, not a timing assertion)
    deadline = time.monotonic() + 120.0    # generous: a loaded host reaps slowly
    while not all(gone(pid) for pid in workers) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert all(gone(pid) for pid in workers), [p for p in workers if not gone(p)]


def test_play_ends_with_0(tmp_path):
    env = {'ROS_DOMAIN_ID': str(allocate('test_signals')),
           'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
    for signum in (signal.SIGTERM, signal.SIGHUP):
        proc = start('play', str(BAG), env=env)
        line = proc.stdout.readline()
        assert line.startswith('playing '), (line, proc.stderr.read() if proc.poll() else '')
        time.sleep(0.3)
        rc, _, stderr = finish(proc, signum)
        assert rc == 0 and 'Traceback' not in stderr, (signum, stderr)


def test_the_helper_restores_the_handlers():
    before = {s: signal.getsignal(s) for s in (signal.SIGTERM, signal.SIGHUP)}
    with pytest.raises(Terminated) as err:
        with terminate_as_interrupt():
            assert signal.getsignal(signal.SIGTERM) is not before[signal.SIGTERM]
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5)
    assert isinstance(err.value, KeyboardInterrupt) and exit_code(err.value) == 143
    assert {s: signal.getsignal(s) for s in before} == before
    assert exit_code(KeyboardInterrupt()) == 130
