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
"""A one-line progress bar for the long steps of ``plow-slip`` (the demo, the evaluation).

On a terminal (stderr is a TTY) it redraws one line: ``label [#####     ] 12/48 runs, 35 s``;
elsewhere (a pipe, a log file, CI) it prints one plain line when the step ends:
``label: 48 runs in 35 s``. It is a callable ``bar(done, total)``, the
:data:`~plow_slip_ros.tools.evaluate.Progress` of the evaluation and the tuning.
"""
from __future__ import annotations

import sys
import time
from typing import IO

WIDTH = 30          # characters of the bar
REDRAW = 0.2        # [s] between two redraws at most


class Bar:
    """One step's progress: ``bar(done, total)`` while it runs, :meth:`close` at its end.

    Args:
        label: What the step does, e.g. ``evaluation``.
        unit: What is counted, e.g. ``runs``.
        stream: Where to write (default: stderr).
        tty: Draw the bar (True) or only the final line (False); None: stream.isatty().
    """

    def __init__(self, label: str, unit: str = 'runs', stream: IO[str] | None = None,
                 tty: bool | None = None) -> None:
        """Start the clock of the step."""
        self.label, self.unit = label, unit
        self.stream = stream or sys.stderr
        self.tty = bool(self.stream.isatty()) if tty is None else tty
        self.start = time.monotonic()
        self.done = self.total = 0
        self._drawn = 0.0

    def __call__(self, done: int, total: int) -> None:
        """``done`` of ``total`` finished; redraw on a terminal."""
        self.done, self.total = done, total
        now = time.monotonic()
        if self.tty and (done >= total or now - self._drawn >= REDRAW):
            self._drawn = now
            frac = done / total if total else 1.0
            self.stream.write(f'\r{self.label} [{"#" * int(frac * WIDTH):<{WIDTH}}] '
                              f'{done}/{total} {self.unit}, {now - self.start:.0f} s')
            self.stream.flush()

    def elapsed(self) -> float:
        """Seconds since the step started."""
        return time.monotonic() - self.start

    def close(self) -> None:
        """End the bar's line (terminal) or print the plain line (elsewhere)."""
        if self.tty:
            if self.total:
                self.stream.write('\n')
        elif self.total:
            self.stream.write(f'{self.label}: {self.done} {self.unit} in '
                              f'{self.elapsed():.0f} s\n')
        self.stream.flush()

    def __enter__(self) -> Bar:
        """The bar itself."""
        return self

    def __exit__(self, *exc: object) -> None:
        """:meth:`close` (also after an error: the line is ended)."""
        self.close()


class Bars:
    """Several steps (one :class:`Bar` each), e.g. the stages of a tuning.

    ``bars(step)`` closes the previous step's bar and returns a new one labelled
    ``prefix step``; :meth:`close` closes the last.
    """

    def __init__(self, prefix: str = '', stream: IO[str] | None = None,
                 tty: bool | None = None) -> None:
        """No step yet."""
        self.prefix, self.stream, self.tty = prefix, stream, tty
        self.current: Bar | None = None

    def __call__(self, step: str) -> Bar:
        """The bar of the next step."""
        self.close()
        self.current = Bar(f'{self.prefix}{step}', stream=self.stream, tty=self.tty)
        return self.current

    def close(self) -> None:
        """Close the current step's bar."""
        if self.current is not None:
            self.current.close()
            self.current = None
