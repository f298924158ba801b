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
    """The node's two timers on a replayed clock, started at the first message's time.

    :meth:`until` yields the ticks up to the next message in time order (a cycle tick before
    a diagnostics tick at the same time). Silent gaps are not walked tick by tick: with
    ``gap_horizon_ns`` set, the ticks of at most that long after the previous message are
    yielded (long enough for every input to go stale, the watchdog to zero the outputs once
    and a diagnostics message to say so: see
    :func:`plow_slip_ros.tools.replay.gap_horizon_ns`); the rest of the gap brings no new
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
                yield 'cycle', c
            elif d is not None and d <= t_ns:
                self.next_diagnostics_ns = d + self.diagnostics_period_ns
                yield 'diagnostics', d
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
