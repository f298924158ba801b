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
"""Faults of time: the clock going back, the ROS clock standing still, the steady clock.

The processor never reads a clock; its caller passes the ROS time of every call and (the live
node only) the steady clock's (``rclpy`` ``ClockType.STEADY_TIME``, which never jumps and never
stops). :class:`ClockWatch` looks at both:

- a jump back: a ROS time more than ``time.jump_back_tolerance`` behind the newest one seen
  (``ros2 bag play --loop --clock``, a simulator reset, ``use_sim_time`` set at run time), or
  :data:`JUMP_CONFIRM` samples in a row of one input stamped that far behind its newest
  accepted stamp. The processor then restarts on the new time base (inputs, filters,
  observer, fail-soft, scheduler) and runs a zero cycle at once;
- a stopped clock: ROS time that has not advanced for ``time.clock_stop_timeout`` on the
  steady clock (a paused or dead ``/clock``): the correction is withdrawn through the
  fail-soft fade, whose hold and fade then also run on the steady clock.

A replay or the closed-loop evaluation gives no steady time: only the jump check applies, on
the log time, so replays stay deterministic.
"""
from __future__ import annotations

from dataclasses import dataclass

from plow_slip_ros.pipeline.records import NS

#: Samples in a row of one input stamped further back than the tolerance that mean its time
#: base jumped (one stray old message is only a stale copy).
JUMP_CONFIRM = 3
#: [s] the diagnostics say 'time jumped back' this long after a jump (on the new time base),
#: and at least two diagnostics periods.
JUMP_WARN_TIME = 5.0


@dataclass(frozen=True)
class TimeJump:
    """A jump of the clock (or of an input's stamps) back."""

    at_ns: int          # the ROS time after the jump
    back: float         # [s] how far back
    cause: str          # 'clock' or the input's name

    def describe(self) -> str:
        """'time jumped back 12.345 s (clock)'."""
        return f'time jumped back {self.back:.3f} s ({self.cause})'


class ClockWatch:
    """The newest ROS time, the steady clock, the last jump back."""

    def __init__(self) -> None:
        """Nothing seen yet."""
        self.newest_ns: int | None = None          # newest ROS time seen
        self.steady_ns: int | None = None          # the steady clock now (None: not known)
        self._advanced_steady_ns: int | None = None  # steady time when ROS time last advanced
        self.jump: TimeJump | None = None          # the last jump back

    def set_steady(self, steady_ns: int) -> None:
        """The steady clock reads ``steady_ns`` now."""
        self.steady_ns = int(steady_ns)
        if self._advanced_steady_ns is None:
            self._advanced_steady_ns = self.steady_ns

    def observe(self, ros_ns: int, tolerance: float) -> float | None:
        """ROS time ``ros_ns`` seen: how far it went back [s] beyond ``tolerance``, else None."""
        newest = self.newest_ns
        if newest is None or ros_ns > newest:
            self.newest_ns = ros_ns
            self._advanced_steady_ns = self.steady_ns
            return None
        if newest - ros_ns > tolerance * NS:
            self.newest_ns = ros_ns
            self._advanced_steady_ns = self.steady_ns
            return (newest - ros_ns) / NS
        return None

    def jumped(self, ros_ns: int, back: float, cause: str) -> TimeJump:
        """Record a jump back to ``ros_ns`` of ``back`` seconds."""
        self.newest_ns = ros_ns
        self._advanced_steady_ns = self.steady_ns
        self.jump = TimeJump(ros_ns, back, cause)
        return self.jump

    def standing(self) -> float:
        """How long ROS time has stood still on the steady clock [s] (0 without it)."""
        if self.steady_ns is None or self._advanced_steady_ns is None:
            return 0.0
        return max(self.steady_ns - self._advanced_steady_ns, 0) / NS

    def stopped(self, timeout: float) -> bool:
        """ROS time stood still for longer than ``timeout`` [s] on the steady clock."""
        return self.standing() > timeout

    def recent_jump(self, now_ns: int, window: float) -> TimeJump | None:
        """The last jump back if it was at most ``window`` [s] before ``now_ns``."""
        j = self.jump
        if j is None or now_ns < j.at_ns or (now_ns - j.at_ns) / NS > window:
            return None
        return j


def steady_expiry(steady_ns: int | None, timeout: float) -> int | None:
    """When an input received at steady ``steady_ns`` goes stale on the steady clock [ns]."""
    return None if steady_ns is None else steady_ns + round(timeout * NS)
