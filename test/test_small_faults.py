"""Small faults of issue 23: a full stdout, duplicated joint names, absurd steering, stamps."""
from __future__ import annotations

import argparse
import errno
import math
import subprocess
from pathlib import Path

import pytest

from install_space import executable
from plow_slip_ros.pipeline.config import load_params
from plow_slip_ros.pipeline.inputs import (
    MAX_STEERING, InputStatus, JointStateSample, RejectReason, check_time_fields)
from plow_slip_ros.pipeline.processor import SlipProcessor
from plow_slip_ros.pipeline.records import NS
from plow_slip_ros.pipeline.settings import Settings

ROOT = Path(__file__).resolve().parent.parent
PLOW_SLIP = executable('plow-slip')
JOINT = 'front_steering_joint'
T0 = 100 * NS


@pytest.mark.parametrize('args', [['solve', '--plow-force', '20000', '--json'],
                                  ['solve', '--plow-force', '20000']])
def test_a_full_stdout_is_one_line_exit_2(args):
    with open('/dev/full', 'w') as full:
        proc = subprocess.run([str(PLOW_SLIP), *args], stdout=full, stderr=subprocess.PIPE,
                              text=True, cwd=ROOT, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.splitlines() == [
        'plow-slip: error: cannot write the output: No space left on device']


def test_an_other_os_error_is_still_an_internal_error(capsys):
    """Only the errors of a refused write are exit 2; another OSError is a bug (exit 1)."""
    from plow_slip_ros.cli.main import run

    def broken(args):
        raise ConnectionResetError(104, 'Connection reset by peer')
    assert run(argparse.Namespace(func=broken, debug=False)) == 1
    assert 'internal error: ConnectionResetError' in capsys.readouterr().err

    def full(args):
        raise OSError(errno.ENOSPC, 'No space left on device')
    assert run(argparse.Namespace(func=full, debug=False)) == 2
    assert capsys.readouterr().err == \
        'plow-slip: error: cannot write the output: No space left on device\n'


def sample(names, positions, stamp=T0):
    return JointStateSample(stamp, tuple(names), tuple(positions))


def test_duplicated_joint_names_are_rejected():
    for names in ([JOINT, JOINT], ['other', JOINT, 'other']):
        r = sample(names, [0.1] * len(names)).check_steering(JOINT)
        assert r is not None and r.reason is RejectReason.DUPLICATED_NAME
        assert str(r) == f'joint name {names[-1]!r} given twice'
    assert sample(['other', JOINT], [0.3, 0.1]).check_steering(JOINT) is None


def test_steering_beyond_pi_over_2_is_rejected():
    for value in (3.0, -3.0, MAX_STEERING + 1e-9):
        r = sample([JOINT], [value]).check_steering(JOINT)
        assert r is not None and r.reason is RejectReason.STEERING_RANGE
    assert str(sample([JOINT], [3.0]).check_steering(JOINT)) == \
        'steering angle 3.00 rad beyond pi/2'
    for value in (0.0, 0.7, -MAX_STEERING):
        assert sample([JOINT], [value]).check_steering(JOINT) is None


def test_the_processor_marks_the_stream_rejected():
    proc = SlipProcessor(load_params(ROOT / 'config' / 'wheeled.yaml'),
                         Settings(adaptation_enabled=False))
    stream = proc.inputs['joint_states']
    assert proc.on_joint_state(T0, [JOINT], [0.05], received_ns=T0)
    assert not proc.on_joint_state(T0 + NS // 50, [JOINT, JOINT], [0.05, 0.3],
                                   received_ns=T0 + NS // 50)
    assert stream.status(T0 + NS // 50, 1.0) is InputStatus.REJECTED
    assert stream.rejection.reason is RejectReason.DUPLICATED_NAME
    assert not proc.on_joint_state(T0 + NS // 25, [JOINT], [3.0], received_ns=T0 + NS // 25)
    assert stream.rejection.reason is RejectReason.STEERING_RANGE
    assert stream.discarded == 2 and stream.accepted == 1


def test_non_normalised_time_fields_are_rejected():
    assert check_time_fields(12, 999_999_999) is None
    assert check_time_fields(0, 0) is None
    for nanosec in (1_000_000_000, 4_000_000_000, -1):
        r = check_time_fields(8, nanosec)
        assert r is not None and r.reason is RejectReason.STAMP_NOT_NORMALISED
    assert str(check_time_fields(8, 4_000_000_000)) == \
        'stamp nanosec 4000000000 is not in [0, 1e9)'
    assert math.isclose(MAX_STEERING, math.pi / 2)
