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
"""First-order low-pass filtering of the input streams (wrench, roll, steering angle)."""
from __future__ import annotations

import math

from plow_slip_ros.pipeline.records import NS


def lowpass(old: tuple[float, ...] | None, new: tuple[float, ...], old_ns: int | None,
            new_ns: int, tau: float, reset_after: float) -> tuple[float, ...]:
    """First-order low-pass y += (1 - exp(-dt/tau)) (x - y); restarts at x after a gap.

    Args:
        old: the filter's output so far, None before the first sample.
        new: the new sample x.
        old_ns: stamp of ``old`` [ns], None before the first sample.
        new_ns: stamp of ``new`` [ns].
        tau: time constant [s]; ``tau <= 0`` passes x through.
        reset_after: a gap longer than this [s] (a stale input) restarts the filter at x.

    Returns:
        The filtered value y at ``new_ns``.
    """
    a = None if old is None else _gain(old_ns, new_ns, tau, reset_after)
    if a is None:
        return tuple(new)
    return tuple([o + a * (n - o) for o, n in zip(old, new)])  # type: ignore[arg-type]


def lowpass_scalar(old: float | None, new: float, old_ns: int | None, new_ns: int, tau: float,
                   reset_after: float) -> float:
    """:func:`lowpass` of one value (the same steps, without the tuples)."""
    a = None if old is None else _gain(old_ns, new_ns, tau, reset_after)
    if a is None:
        return new
    return old + a * (new - old)  # type: ignore[operator]


def _gain(old_ns: int | None, new_ns: int, tau: float, reset_after: float) -> float | None:
    """The filter's 1 - exp(-dt/tau) from ``old_ns`` to ``new_ns``; None: restart at x.

    None before the first sample (``old_ns`` None), with ``tau <= 0`` (no filtering) and
    after a gap longer than ``reset_after`` [s].
    """
    if old_ns is None or tau <= 0.0 or (new_ns - old_ns) / NS > reset_after:
        return None
    return 1.0 - math.exp(-(new_ns - old_ns) / NS / tau)
