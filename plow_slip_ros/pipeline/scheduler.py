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
"""When a cycle runs: the one scheduler of the node, the bag replay and the closed-loop evaluation.

With ``cycle.source: wrench`` a cycle runs after a wrench message when one is due (at most
``cycle.rate``) and, while no wrench comes, on the cycle timer when the watchdog is due (no
cycle for longer than ``timeout.wrench``), so the outputs go to zero on a silent sensor. With
``cycle.source: timer`` every tick of the cycle timer runs a cycle. Diagnostics go out every
``diagnostics.period``. :class:`EmulatedTimers` ticks both timers on a bag's log time.
"""
from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import Iterator

from plow_slip_ros.pipeline.ports import PORTS, WRENCH
from plow_slip_ros.pipeline.records import NS
from plow_slip_ros.pipeline.settings import Settings


class TimerEvent(enum.StrEnum):
    """The node's two timers: the cycle timer and the diagnostics timer."""

    CYCLE = 'cycle'                # cycle.rate: the watchdog, or every cycle (cycle.source timer)
    DIAGNOSTICS = 'diagnostics'    # diagnostics.period: /diagnostics


#: Received time [s] of back-to-back wrench cycles the rate cap lets through after a pause of
#: the node (the queued wrenches of a scheduling delay or a GC pause each get their cycle);
#: over time the cap is one cycle per 0.9 / cycle.rate of received time.
CATCH_UP = 0.25


class CycleScheduler:
    """Decides when cycles run, from the stamps and times of the cycles that ran.

    A wrench-triggered cycle needs both clocks to agree (:meth:`cycle_due`): its stamp
    advanced by 90 % of the period 1 / ``cycle.rate`` since the last cycle's, and the cap on
    the received clock lets it through. That cap is a token bucket (the generic cell rate
    algorithm): each cycle moves the theoretical time ``TAT`` on by ``T = 0.9 / cycle.rate``
    from max(TAT, received); a cycle at ``received`` passes while
    ``received >= TAT - CATCH_UP``. So no pattern of stamps gets more than
    ``1 + CATCH_UP / T`` cycles back to back or more than ``1 / T`` per second of received time
    over time, and wrenches that arrive on time (spacing >= T) always pass.
    """

    def __init__(self, settings: Settings) -> None:
        """Start with no cycle run."""
        self.settings = settings
        self.last_cycle_ns: int | None = None       # clock time of the last cycle
        self.last_cycle_stamp: int | None = None    # wrench stamp used by the last cycle
        self._theoretical_ns: int | None = None     # TAT of the cap on the received clock
        self.capped = 0     # wrench cycles due by their stamps that the received-clock cap refused

    @property
    def min_spacing_ns(self) -> int:
        """T = 0.9 / ``cycle.rate`` [ns]: the least stamp advance between wrench cycles."""
        return int(0.9 * NS / self.settings.cycle_rate)

    def record_cycle(self, now_ns: int, wrench_stamp_ns: int | None) -> None:
        """A cycle ran at ``now_ns`` on the wrench stamped ``wrench_stamp_ns``."""
        tat = self._theoretical_ns
        if tat is None or self._clock_went_back(now_ns):
            tat = now_ns    # first cycle, or the clock went back (sim time restarted)
        self.last_cycle_ns = now_ns
        self.last_cycle_stamp = wrench_stamp_ns
        self._theoretical_ns = max(tat, now_ns) + self.min_spacing_ns

    def _clock_went_back(self, now_ns: int) -> bool:
        return self.last_cycle_ns is not None and now_ns < self.last_cycle_ns

    def cycle_due(self, stamp_ns: int, received_ns: int) -> bool:
        """True when a cycle is due for an ACCEPTED wrench stamped ``stamp_ns`` (wrench mode).

        Ask only after a wrench was accepted (an accepted stamp advanced past every earlier
        one). Due when the stamp advanced by 90 % of the period since the last cycle's (the
        margin absorbs jitter of the sensor's stamps) and the cap on the received clock
        (``received_ns``, see the class) lets it through.
        """
        last = self.last_cycle_stamp
        if last is not None and stamp_ns - last < 0.9 * NS / self.settings.cycle_rate:
            return False
        return self._cap_allows(received_ns)

    def after_rejected_wrench(self, received_ns: int) -> bool:
        """Run a (zero) cycle after a wrench whose content was rejected, at ``received_ns``?

        Its stamp is not to be trusted, so only the received clock decides: due when no
        cycle ran for two periods 2 / ``cycle.rate`` and the cap lets it through. A faulty
        sensor so zeroes the correction within two periods, and bad messages between valid
        ones (which cycle once a period) run no cycle.
        """
        if self.settings.cycle_source != 'wrench':
            return False
        last = self.last_cycle_ns
        if last is not None and not self._clock_went_back(received_ns) and \
                received_ns - last < 2.0 * NS / self.settings.cycle_rate:
            return False
        return self._cap_allows(received_ns)

    def _cap_allows(self, received_ns: int) -> bool:
        tat = self._theoretical_ns
        if tat is None or received_ns >= tat - int(CATCH_UP * NS) or \
                self._clock_went_back(received_ns):
            return True
        self.capped += 1
        return False

    def watchdog_due(self, now_ns: int) -> bool:
        """True when no cycle ran for longer than the wrench time-out."""
        if self.last_cycle_ns is None:
            return True
        return (now_ns - self.last_cycle_ns) / NS > self.settings.timeout_wrench

    def after_wrench(self, stamp_ns: int, received_ns: int) -> bool:
        """Run a cycle after the ACCEPTED wrench stamped ``stamp_ns``, received at ``received_ns``?

        A rejected wrench (``on_wrench`` returned False) never runs a cycle: do not ask.
        """
        return self.settings.cycle_source == 'wrench' and self.cycle_due(stamp_ns, received_ns)

    def on_timer(self, now_ns: int) -> bool:
        """Run a cycle on a tick of the cycle timer at ``now_ns``?"""
        return self.settings.cycle_source == 'timer' or self.watchdog_due(now_ns)

    @property
    def cycle_period_ns(self) -> int:
        """Period of the cycle timer [ns] (1 / ``cycle.rate``)."""
        return int(round(NS / self.settings.cycle_rate))

    @property
    def diagnostics_period_ns(self) -> int:
        """Period of the diagnostics timer [ns]."""
        return int(round(NS * self.settings.diagnostics_period))


def gap_horizon_ns(settings: Settings) -> int:
    """How long the emulated timers tick on in a silent gap [ns] (:class:`EmulatedTimers`).

    The longest input time-out (every input is stale), plus the wrench time-out and one cycle
    period (the watchdog has zeroed the outputs), plus one diagnostics period (a
    diagnostics message says so): ``max(timeouts) + timeout.wrench + 1 / cycle.rate +
    diagnostics.period``, and twice that for margin.
    """
    s = settings
    horizon = max(s.input(port.name).timeout for port in PORTS) \
        + s.input(WRENCH.name).timeout + 1.0 / s.cycle_rate + s.diagnostics_period
    return int(round(2 * horizon * NS))


@dataclass
class EmulatedTimers:
    """The node's two timers on a replayed clock, started at the first message's time.

    :meth:`until` yields the ticks up to the next message in time order (a cycle tick before
    a diagnostics tick at the same time). Silent gaps are not walked tick by tick: with
    ``gap_horizon_ns`` set, the ticks of at most that long after the previous message are
    yielded (long enough for every input to go stale, the watchdog to zero the outputs once
    and a diagnostics message to say so: see
    :func:`gap_horizon_ns`); the rest of the gap brings no new
    information, so both timers jump to their first tick (on their own grid: the phase is
    kept) at or after the next message, and :attr:`skipped` counts the ticks left out. The
    output of a gap is so bounded whatever the log times (a bag whose last message is logged
    a year later). ``gap_horizon_ns`` None walks every tick, as the live node's timers do.
    """

    cycle_period_ns: int
    diagnostics_period_ns: int
    gap_horizon_ns: int | None = None
    next_cycle_ns: int | None = None
    next_diagnostics_ns: int | None = None
    last_ns: int | None = None      # time of the previous message
    skipped: int = 0                # ticks left out of silent gaps

    def start(self, t0_ns: int) -> None:
        """Both timers first fire one period after ``t0_ns``."""
        self.next_cycle_ns = t0_ns + self.cycle_period_ns
        self.next_diagnostics_ns = t0_ns + self.diagnostics_period_ns
        self.last_ns = t0_ns

    def _ticks(self, t_ns: int) -> Iterator[tuple[TimerEvent, int]]:
        """Every tick up to and including ``t_ns`` in time order."""
        while True:
            c, d = self.next_cycle_ns, self.next_diagnostics_ns
            if c is not None and c <= t_ns and (d is None or c <= d):
                self.next_cycle_ns = c + self.cycle_period_ns
                yield TimerEvent.CYCLE, c
            elif d is not None and d <= t_ns:
                self.next_diagnostics_ns = d + self.diagnostics_period_ns
                yield TimerEvent.DIAGNOSTICS, d
            else:
                return

    def _jump(self, next_ns: int | None, period_ns: int, t_ns: int) -> int | None:
        """The first tick at or after ``t_ns`` on the grid of ``next_ns``; count the rest."""
        if next_ns is None or next_ns >= t_ns:
            return next_ns
        n = -(-(t_ns - next_ns) // period_ns)
        self.skipped += n
        return next_ns + n * period_ns

    def until(self, t_ns: int) -> Iterator[tuple[TimerEvent, int]]:
        """The timer events up to and including ``t_ns`` (the next message's time)."""
        if self.gap_horizon_ns is None or self.last_ns is None or \
                t_ns - self.last_ns <= self.gap_horizon_ns:
            yield from self._ticks(t_ns)
        else:
            yield from self._ticks(self.last_ns + self.gap_horizon_ns)
            self.next_cycle_ns = self._jump(self.next_cycle_ns, self.cycle_period_ns, t_ns)
            self.next_diagnostics_ns = self._jump(self.next_diagnostics_ns,
                                                  self.diagnostics_period_ns, t_ns)
            yield from self._ticks(t_ns)
        self.last_ns = t_ns if self.last_ns is None else max(self.last_ns, t_ns)
