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
"""Small output helpers: atomic file writes, JSON without NaN."""
from __future__ import annotations

import json
import math
import os
import shutil
import signal
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator


def finite_or_none(value: float | None) -> float | None:
    """A float for JSON: None for NaN/inf/None."""
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def dumps(obj: Any) -> str:
    """JSON text; refuses NaN (callers map them to null first)."""
    return json.dumps(obj, allow_nan=False, indent=2)


@contextmanager
def atomic_path(target: str | os.PathLike[str], *, directory: bool = False) -> Iterator[Path]:
    """Yield a temporary sibling path; rename it to ``target`` only when the block succeeds.

    A failure removes the temporary, so no partial output is ever left at ``target``.
    """
    target = Path(target)
    parent = target.parent if str(target.parent) else Path('.')
    parent.mkdir(parents=True, exist_ok=True)
    tmp: Path | None = None
    try:
        tmp = Path(tempfile.mkdtemp(prefix=f'.{target.name}.', dir=parent))
        out = tmp / target.name
        yield out
        if directory:
            if target.exists():
                shutil.rmtree(target)
        os.replace(out, target)
    finally:
        if tmp is not None:
            _remove(tmp)


def _remove(tmp: Path) -> None:
    """Remove the temporary; SIGINT/SIGTERM/SIGHUP wait until it is gone (then act)."""
    signals = {signal.SIGINT, signal.SIGTERM, signal.SIGHUP}
    try:
        old = signal.pthread_sigmask(signal.SIG_BLOCK, signals)
    except (AttributeError, ValueError, OSError):   # no signal masks here: remove as is
        shutil.rmtree(tmp, ignore_errors=True)
        return
    try:
        shutil.rmtree(tmp, ignore_errors=True)
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)
