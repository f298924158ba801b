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
"""Where a cycle's outputs go, and the few lines that drive the pipeline into one.

An :class:`OutputSink` receives every cycle output and every diagnostics tick: the node's
publisher map (:mod:`plow_slip_ros.ros.node`), the replay's bag recorder
(:mod:`plow_slip_ros.tools.replay`) and the in-memory :class:`MemorySink` of the closed loop
(:mod:`plow_slip_ros.tools.controllers`). :class:`Driver` is the one drive protocol: a sample
or a timer tick goes to the :class:`~plow_slip_ros.pipeline.processor.SlipProcessor`, and the
output of the cycle it ran (if any) to the sink. :func:`encoded` gives the CDR bytes of one
output, the rows of :data:`~plow_slip_ros.pipeline.outputs.OUTPUTS` that cycle publishes.
"""
from __future__ import annotations

from collections.abc import Iterator
from typing import Any, Protocol

from plow_slip_ros.formats.codec import Codec
from plow_slip_ros.pipeline.outputs import Output, published
from plow_slip_ros.pipeline.ports import Sample
from plow_slip_ros.pipeline.processor import SlipProcessor
from plow_slip_ros.pipeline.records import CycleOutput, DiagnosticRecord
from plow_slip_ros.pipeline.scheduler import TimerEvent


class OutputSink(Protocol):
    """Receives what the pipeline produces."""

    def cycle(self, out: CycleOutput, at_ns: int) -> None:
        """One cycle's output, produced at the clock time ``at_ns``."""

    def diagnostics(self, now_ns: int, records: tuple[DiagnosticRecord, ...]) -> None:
        """The statuses of a diagnostics tick at ``now_ns``."""


def encoded(codec: Codec, out: CycleOutput, settings: Any,
            kind: str) -> Iterator[tuple[Output, bytes]]:
    """(row, CDR bytes) of every output this cycle of a ``kind`` tractor publishes, in order."""
    for row in published(out, kind):
        yield row, row.encode(codec, out, settings, kind)


class MemorySink:
    """Keeps the outputs in memory: the last one, and every one if ``keep``."""

    def __init__(self, keep: bool = False) -> None:
        """Start empty; ``keep``: keep every output in :attr:`outputs`."""
        self.keep = keep
        self.last: CycleOutput | None = None
        self.cycles = 0
        self.outputs: list[CycleOutput] = []
        self.last_diagnostics: tuple[DiagnosticRecord, ...] = ()

    def cycle(self, out: CycleOutput, at_ns: int) -> None:
        """Keep ``out``."""
        self.last = out
        self.cycles += 1
        if self.keep:
            self.outputs.append(out)

    def diagnostics(self, now_ns: int, records: tuple[DiagnosticRecord, ...]) -> None:
        """Keep the latest statuses."""
        self.last_diagnostics = records


class Driver:
    """The one drive protocol: samples and timer ticks in, cycle outputs to the sink."""

    def __init__(self, processor: SlipProcessor, sink: OutputSink) -> None:
        """Drive ``processor`` into ``sink``."""
        self.processor = processor
        self.sink = sink

    def sample(self, sample: Sample, received_ns: int) -> CycleOutput | None:
        """Feed ``sample`` received at ``received_ns``; the cycle's output if one ran."""
        out = self.processor.feed(sample, received_ns)
        if out is not None:
            self.sink.cycle(out, received_ns)
        return out

    def timer(self, event: TimerEvent, now_ns: int) -> CycleOutput | None:
        """A tick of the cycle or the diagnostics timer; the cycle's output if one ran."""
        if event is TimerEvent.DIAGNOSTICS:
            self.sink.diagnostics(now_ns, self.processor.diagnostics(now_ns))
            return None
        out = self.processor.tick(now_ns)
        if out is not None:
            self.sink.cycle(out, now_ns)
        return out
