"""The benchmark scripts of ``bench/`` as modules, for the tests (``bench/`` is no package)."""
from __future__ import annotations

import importlib.util
from pathlib import Path
from types import ModuleType

BENCH = Path(__file__).resolve().parent.parent / 'bench'


def bench_module(name: str) -> ModuleType:
    """``bench/<name>.py`` loaded as the module ``bench_<name>``."""
    spec = importlib.util.spec_from_file_location(f'bench_{name}', BENCH / f'{name}.py')
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
