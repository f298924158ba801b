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
"""SIGTERM and SIGHUP end a long command like Ctrl-C: the same clean-up, no output left.

Python turns SIGINT into :class:`KeyboardInterrupt`, so every ``with``/``finally`` (the
temporary folder of an atomic write above all) runs; SIGTERM (``kill``, a service manager)
and SIGHUP (the terminal closed) would kill the process where it stands and leave the
temporary behind. Inside :func:`terminate_as_interrupt` they raise :class:`Terminated`, a
:class:`KeyboardInterrupt`, instead. The exit code is the shell's convention, 128 + the
signal number: 130 for SIGINT, 143 for SIGTERM, 129 for SIGHUP (:func:`exit_code`);
``plow-slip play`` exits 0 on any of them (stopping a player is its normal end).
"""
from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
from typing import Iterator

#: The signals :func:`terminate_as_interrupt` turns into :class:`Terminated`.
SIGNALS = tuple(getattr(signal, name) for name in ('SIGTERM', 'SIGHUP')
                if hasattr(signal, name))


class Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP arrived: unwind like Ctrl-C."""

    def __init__(self, signum: int) -> None:
        """Keep the signal number."""
        self.signum = signum
        super().__init__(f'{signal.Signals(signum).name} received')


def exit_code(interrupt: KeyboardInterrupt) -> int:
    """128 + the signal number: 130 for Ctrl-C, 143 for SIGTERM, 129 for SIGHUP."""
    return 128 + getattr(interrupt, 'signum', signal.SIGINT)


@contextlib.contextmanager
def terminate_as_interrupt(*, stop_children: bool = True) -> Iterator[None]:
    """Inside the block SIGTERM and SIGHUP raise :class:`Terminated`; the old handlers after.

    The first such signal raises; later ones are ignored while the stack unwinds (the
    clean-up is not cut short). ``stop_children`` also terminates the worker processes this
    process started with :mod:`multiprocessing` (a process pool would otherwise finish its
    queue before the block can exit); a forked worker that inherited the handler dies of
    the signal as by default. Outside the main thread (where handlers cannot be set) the
    block runs unchanged.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    owner = os.getpid()
    fired = False

    def handler(signum: int, frame: object) -> None:
        nonlocal fired
        if os.getpid() != owner:            # a forked child: die as by default
            signal.signal(signum, signal.SIG_DFL)
            os.kill(os.getpid(), signum)
            return
        if fired:
            return
        fired = True
        if stop_children:
            # multiprocessing is not imported at start-up (25 ms); no children without it
            multiprocessing = sys.modules.get('multiprocessing')
            for child in multiprocessing.active_children() if multiprocessing else ():
                child.terminate()
        raise Terminated(signum)

    old = {s: signal.signal(s, handler) for s in SIGNALS}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)
