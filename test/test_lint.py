"""Linters run as tests (ros2/examples): flake8 (setup.cfg) and pydocstyle, Google convention.

Uses ament_flake8 / ament_pep257 when they are importable, else the plain tools.
"""
import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
FLAKE8_PATHS = [p for p in ('plow_slip_ros', 'test', 'bench') if (ROOT / p).exists()]


def _run(args):
    return subprocess.run([sys.executable, '-m', *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=120)


def test_flake8():
    if importlib.util.find_spec('ament_flake8') is not None:
        from ament_flake8.main import main_with_errors
        rc, errors = main_with_errors(argv=[str(ROOT / p) for p in FLAKE8_PATHS])
        assert rc == 0, f'{len(errors)} flake8 errors:\n' + '\n'.join(errors)
        return
    if importlib.util.find_spec('flake8') is None:
        pytest.skip('flake8 is not installed')
    # setup.cfg [flake8]: max-line-length = 99, extend-ignore = W503
    result = _run(['flake8', '--max-line-length=99', *FLAKE8_PATHS])
    assert result.returncode == 0, f'flake8:\n{result.stdout}{result.stderr}'


def test_pydocstyle_google():
    if importlib.util.find_spec('ament_pep257') is not None:
        from ament_pep257.main import main
        rc = main(argv=['--convention', 'google', str(ROOT / 'plow_slip_ros')])
        assert rc == 0, 'ament_pep257 found errors'
        return
    if importlib.util.find_spec('pydocstyle') is None:
        pytest.skip('pydocstyle is not installed')
    result = _run(['pydocstyle', '--convention=google', 'plow_slip_ros'])
    assert result.returncode == 0, f'pydocstyle:\n{result.stdout}{result.stderr}'
