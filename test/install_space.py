"""Where the tests find the package's console scripts: a colcon install or the venv.

``make test`` installs the package editable into ``.venv`` (scripts in ``.venv/bin``);
``colcon build`` puts them in ``<prefix>/lib/plow_slip_ros`` (setup.cfg), where ``ros2 run``
looks, and the prefix is on ``AMENT_PREFIX_PATH``. The install space wins when the package is
on the ament index, so ``colcon test`` never runs a stale script of another tree.
"""
import os
import shutil
import sys
from pathlib import Path

PACKAGE = 'plow_slip_ros'


def candidates(name: str) -> list[Path]:
    """Places of the console script ``name``, most specific first."""
    found = []
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if prefix and (Path(prefix) / 'share' / 'ament_index' / 'resource_index' / 'packages'
                       / PACKAGE).is_file():
            found.append(Path(prefix) / 'lib' / PACKAGE / name)
    found.append(Path(sys.executable).parent / name)
    on_path = shutil.which(name)
    if on_path:
        found.append(Path(on_path))
    return found


def executable(name: str) -> Path:
    """The console script ``name`` (``plow-slip``, ``slip_node``) of the installed package.

    The first candidate that exists; when none does (the package is not installed), the one
    next to the interpreter, so that a test using it fails on the missing file.
    """
    for path in candidates(name):
        if path.is_file() and os.access(path, os.X_OK):
            return path
    return Path(sys.executable).parent / name
