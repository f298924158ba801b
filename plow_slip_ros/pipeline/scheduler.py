"""When a cycle runs: the one scheduler of the node, the bag replay and the closed-loop evaluation.

With ``cycle.source: wrench`` a cycle runs after a wrench message when one is due (at most
``cycle.rate``) and, while no wrench comes, on the cycle timer when the watchdog is due (no
cycle for longer than ``timeout.wrench``), so the outputs go to zero on a silent sensor. With
``cycle.source: timer`` every tick of the cycle timer runs a cycle. Diagnostics go out every
``diagnostics.period``. :class:`EmulatedTimers` ticks both timers on a bag's log time.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Iterator, Literal

from plow_slip_ros.pipeline.records import NS
from plow_slip_ros.pipeline.settings import Settings

TimerEvent = Literal['cycle', 'diagnostics']


class CycleScheduler:
    """Decides when cycles run, from the stamps and times of the cycles that ran."""

    def __init__(self, settings: Settings) -> None:
        """Start with no cycle run."""
        self.settings = settings
        self.last_cycle_ns: int | None = None       # clock time of the last cycle
        self.last_cycle_stamp: int | None = None    # wrench stamp used by the last cycle

    def record_cycle(self, now_ns: int, wrench_stamp_ns: int | None) -> None:
        """A cycle ran at ``now_ns`` on the wrench stamped ``wrench_stamp_ns``."""
        self.last_cycle_ns = now_ns
        self.last_cycle_stamp = wrench_stamp_ns

    def cycle_due(self, stamp_ns: int) -> bool:
        """True when a cycle is due for a wrench stamped ``stamp_ns`` (wrench mode).

        Cycles run at most at ``cycle.rate``: one is due when the stamp advanced by 90 % of
        the period since the last cycle's (the margin absorbs jitter of the sensor's stamps).
        """
        last = self.last_cycle_stamp
        return last is None or stamp_ns < last or \
            (stamp_ns - last) >= 0.9 * NS / self.settings.cycle_rate

    def watchdog_due(self, now_ns: int) -> bool:
        """True when no cycle ran for longer than the wrench time-out."""
        if self.last_cycle_ns is None:
            return True
        return (now_ns - self.last_cycle_ns) / NS > self.settings.timeout_wrench

    def after_wrench(self, stamp_ns: int) -> bool:
        """Run a cycle after the wrench stamped ``stamp_ns`` was handed in?"""
        return self.settings.cycle_source == 'wrench' and self.cycle_due(stamp_ns)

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


@dataclass
class EmulatedTimers:
    """The node's two timers on a replayed clock, started at the first message's time."""

    cycle_period_ns: int
    diagnostics_period_ns: int
    next_cycle_ns: int | None = None
    next_diagnostics_ns: int | None = None

    def start(self, t0_ns: int) -> None:
        """Both timers first fire one period after ``t0_ns``."""
        self.next_cycle_ns = t0_ns + self.cycle_period_ns
        self.next_diagnostics_ns = t0_ns + self.diagnostics_period_ns

    def until(self, t_ns: int) -> Iterator[tuple[TimerEvent, int]]:
        """The timer events up to and including ``t_ns``: cycle ticks first, then diagnostics."""
        while self.next_cycle_ns is not None and self.next_cycle_ns <= t_ns:
            tick = self.next_cycle_ns
            self.next_cycle_ns += self.cycle_period_ns
            yield 'cycle', tick
        while self.next_diagnostics_ns is not None and self.next_diagnostics_ns <= t_ns:
            tick = self.next_diagnostics_ns
            self.next_diagnostics_ns += self.diagnostics_period_ns
            yield 'diagnostics', tick
