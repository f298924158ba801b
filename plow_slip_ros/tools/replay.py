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
"""Offline replay of a field bag through the node's processing, without DDS.

The messages of a rosbag2 MCAP bag (or a bare ``.mcap``) are fed in log-time order to the same
:class:`~plow_slip_ros.pipeline.processor.SlipProcessor` as the node, on a simulated clock (the log
time). The node's two timers are emulated on that clock: the cycle timer at ``cycle.rate``
(the watchdog, or every cycle with ``cycle.source: timer``) and the diagnostics timer at
``diagnostics.period``. Every output goes into a new rosbag2 MCAP folder under the names the
live node publishes (``/plow_slip/...``, ``/diagnostics``; the rows of the tractor's kind,
:func:`~plow_slip_ros.pipeline.outputs.outputs_for`) beside a copy of the bag's
topics (left out with ``outputs_only``), written atomically with compressed chunks
(``compression``: zstd by default, lz4 or none). For a 3D view of the path (in
``frames.odom``) and the markers (in ``frames.base_link``) together, the output also gets
``/tf`` (frames.odom -> frames.base_link of every odometry message that passes the input
check, at its stamp) and ``/tf_static`` (frames.base_link -> frames.hitch, the wrench
sensor's mounting ``wrench_sensor.*``, once, offered transient local as tf2 expects),
:class:`TfRecorder`; a bag that has its own ``/tf`` or ``/tf_static`` keeps it (copied)
and gets none of the replay's on that topic. The outputs are the rows of
:data:`plow_slip_ros.pipeline.outputs.OUTPUTS` encoded by
:class:`~plow_slip_ros.formats.codec.FastCodec`: the very bytes the node publishes,
hand-written CDR equal to the reference codec's
(:class:`~plow_slip_ros.formats.codec.RosbagsCodec`, tested) with zeroed padding, so replaying
twice gives the same bytes. No rclpy or ROS message package is imported.

The parts: :class:`ReplaySource` (the bag's messages, its inputs decoded into samples, its
damage), the :class:`~plow_slip_ros.pipeline.sinks.Driver` (the node's drive protocol),
:class:`BagRecorder` (the output bag and its size guard) and the :class:`ReplayObserver` instances
(the cycle counts, the :class:`Series`, the truth; the batch adds its measurements), all on
one pass over the bag (:func:`replay`).
"""
from __future__ import annotations

import contextlib
import math
import struct
import sys
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from plow_slip_ros.errors import BagError
from plow_slip_ros.formats.bag import COMPRESSIONS, BagReader, BagWriter, DamageLog, RawMessage
from plow_slip_ros.formats import cdr
from plow_slip_ros.formats.codec import FastCodec
from plow_slip_ros.model import Params, RunningGear, running_gear
from plow_slip_ros.pipeline.decoders import SampleDecoder, sample_texts
from plow_slip_ros.pipeline.outputs import (
    DIAGNOSTICS_TOPIC, DIAGNOSTICS_TYPE, NODE_NAMESPACE, OUTPUTS, TF_STATIC_TOPIC, TF_TOPIC,
    TF_TYPE, mounting_transform, odometry_transform)
from plow_slip_ros.pipeline.inputs import OdomSample
from plow_slip_ros.pipeline.ports import BY_BAG_TOPIC, PORTS, InputPort, Sample
from plow_slip_ros.pipeline.processor import SlipProcessor
from plow_slip_ros.pipeline.records import NS, CycleOutput, DiagnosticRecord
from plow_slip_ros.pipeline.scheduler import EmulatedTimers, gap_horizon_ns
from plow_slip_ros.pipeline.settings import Settings
from plow_slip_ros.pipeline.sinks import Driver, encoded

__all__ = ['BagRecorder', 'ReplayObserver', 'ReplaySource', 'ReplaySummary', 'Series',
           'TfRecorder', 'gap_horizon_ns', 'replay', 'MAX_OUTPUT_FACTOR',
           'OUTPUT_ALLOWANCE_BYTES']

TRUTH_TOPIC = '/truth/state'
TRUTH_TYPE = 'std_msgs/msg/Float64MultiArray'


@dataclass
class Series:
    """Time series collected for the report and the summary (plain lists)."""

    t: list[float] = field(default_factory=list)           # [s] since the bag start
    kappa: list[float] = field(default_factory=list)       # predicted curvature [1/m]
    delta: list[float] = field(default_factory=list)
    nu: list[float] = field(default_factory=list)
    margin: list[float] = field(default_factory=list)
    correction: list[float] = field(default_factory=list)  # steering angle or belt ratio
    valid: list[bool] = field(default_factory=list)
    odom_t: list[float] = field(default_factory=list)
    odom_x: list[float] = field(default_factory=list)
    odom_y: list[float] = field(default_factory=list)
    truth_t: list[float] = field(default_factory=list)
    truth_kappa: list[float] = field(default_factory=list)
    paths: list[tuple[float, np.ndarray, np.ndarray]] = field(default_factory=list)
    #: The soil estimate (~/soil_estimate): [s], F_b [N], M_b [N m] and their sd.
    soil_t: list[float] = field(default_factory=list)
    soil_force: list[float] = field(default_factory=list)
    soil_moment: list[float] = field(default_factory=list)
    soil_force_std: list[float] = field(default_factory=list)
    soil_moment_std: list[float] = field(default_factory=list)


@dataclass(frozen=True)
class ReplaySummary:
    """What a replay did (the ``--json`` figures)."""

    bag: str
    output: str
    duration: float             # [s] of bag time
    messages: int
    cycles: int
    valid_cycles: int
    invalid_inputs: dict[str, int]
    curvature_rms_error: float | None     # [1/m] against /truth/state, valid cycles
    truth_curvature_rms: float | None     # [1/m] RMS of the true curvature (for scale)
    curvature_rms_error_1s: float | None  # [1/m] the same on 1 s moving averages of both
    truncated: bool
    truncation_note: str
    wall_time: float            # [s]
    #: Damaged records skipped: ``{'messages': {topic: n}, 'events': n, 'notes': [...]}``
    #: (:class:`~plow_slip_ros.formats.bag.DamageLog`).
    damaged: dict[str, Any] = field(default_factory=dict)
    input_messages: dict[str, int] = field(default_factory=dict)   # topic -> read
    accepted_inputs: dict[str, int] = field(default_factory=dict)  # topic -> accepted
    skipped_timer_ticks: int = 0    # timer ticks left out of silent gaps (EmulatedTimers)
    output_bytes: int = 0           # payload bytes written (the size guard's measure)
    warnings: tuple[str, ...] = ()  # one line each: damage, an input never accepted

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready dict (None for absent figures)."""
        out = {k: getattr(self, k) for k in self.__dataclass_fields__}
        out['warnings'] = list(self.warnings)
        return out


#: Default limit of the output bag: this many times the input's bytes (uncompressed) ...
MAX_OUTPUT_FACTOR = 20.0
#: ... plus this much [bytes].
OUTPUT_ALLOWANCE_BYTES = 10_000_000
#: Bytes counted per message written on top of its payload (MCAP record and index entry).
RECORD_OVERHEAD_BYTES = 64


# -- the source -----------------------------------------------------------------------------
class ReplaySource:
    """The messages of a bag in log-time order; its inputs decoded into samples.

    Damaged records are skipped into :attr:`damage` (with ``strict`` the first raises);
    :attr:`read` counts the decoded messages per input topic.

    Raises:
        BagError: the bag cannot be read, lacks a required input or has one of another type.
    """

    def __init__(self, bag: str | Path, strict: bool = False) -> None:
        """Open ``bag`` and check its input topics against the input table."""
        self.bag = str(bag)
        self.reader = BagReader(bag, strict=strict)
        self.info = self.reader.info
        # channels by topic AND type, schemas checked, the node's own outputs left out
        self.chosen = self.reader.select_channels(
            {p.bag_topic: p.msgtype for p in PORTS},
            output_prefixes=(f'{NODE_NAMESPACE}/',),
            output_topics={DIAGNOSTICS_TOPIC, *(row.topic for row in OUTPUTS.values())})
        #: the bag's own transforms, copied instead of the replay's
        self.has_tf = TF_TOPIC in self.chosen.topics
        self.has_tf_static = TF_STATIC_TOPIC in self.chosen.topics
        self.chosen.require(self.bag, [p.bag_topic for p in PORTS if p.required],
                            'the node needs the hitch wrench and the odometry')
        topics = self.chosen.topics
        # fast CDR; rosbags (naming the bag in its errors) for what the fast readers reject
        self.decode = SampleDecoder(self.reader.deserializer())
        self.damage = DamageLog(self.bag, strict)
        self.read = {p.bag_topic: 0 for p in PORTS if p.bag_topic in topics}
        self._texts: set[tuple[str, ...]] = set()    # frame ids and names found text

    #: Tuples of frame ids and names remembered as text (a bag's few; more clears them).
    TEXTS_KEPT = 256

    def messages(self) -> Iterator[RawMessage]:
        """Every readable message in log-time order."""
        return self.reader.raw_messages(damage=self.damage, channels=self.chosen.channels)

    def sample(self, port: InputPort, msg: RawMessage) -> Sample | None:
        """The sample of an input message, or None for a damaged one (counted)."""
        topic = msg.topic
        try:
            sample = self.decode(port.msgtype, msg.data)
        except (BagError, ValueError, struct.error, IndexError):
            self.damage.add(topic, 1, f'a {topic} message does not decode as {port.msgtype}')
            return None
        texts = sample_texts(sample)
        try:
            known = texts in self._texts
        except TypeError:                   # a text that is not even hashable
            known = False
        if not known:
            if not all(isinstance(x, str) and x.isprintable() for x in texts):
                self.damage.add(topic, 1, f'a {topic} message has a frame id or name that is '
                                          'not text')
                return None
            if len(self._texts) >= self.TEXTS_KEPT:
                self._texts.clear()
            self._texts.add(texts)
        self.read[topic] += 1
        return sample

    def duration_hint(self) -> int:
        """Bag length [ns] from metadata.yaml when there is one (for the progress bar)."""
        meta = self.reader.metadata or {}
        try:
            return int(meta['rosbag2_bagfile_information']['duration']['nanoseconds'])
        except (KeyError, TypeError, ValueError):
            return 60 * NS


# -- the recorder -----------------------------------------------------------------------------
class _NoOutput:
    """Stands in for the output bag when the replay writes none (``out=None``)."""

    def write_raw(self, topic: str, msgtype: str, log_time_ns: int, data: bytes) -> None:
        """Drop the message."""


class BagRecorder:
    """The replay's output sink: every output into the output bag, within its size limit.

    The outputs are the rows of :data:`~plow_slip_ros.pipeline.outputs.OUTPUTS` of the
    tractor ``kind`` encoded by :class:`FastCodec` (the node's bytes) under the node's
    topics, logged at the time of the cycle; ``writer`` is a :class:`BagWriter` (or anything
    with its ``write_raw``).

    Raises:
        BagError: (from :meth:`put`) the payload bytes would exceed ``limit``.
    """

    def __init__(self, writer: Any, settings: Settings, limit: int, path: str,
                 limit_reason: str, kind: str = 'wheeled') -> None:
        """Write into ``writer`` (the bag ``path``) at most ``limit`` bytes.

        ``limit_reason``: the error's text when the limit is reached; ``kind`` the tractor
        kind whose outputs are written.
        """
        self.writer = writer
        self.settings = settings
        self.kind = kind
        self.codec = FastCodec()
        self.limit = limit
        self.path = path
        self.limit_reason = limit_reason
        self.written = 0        # payload bytes, plus RECORD_OVERHEAD_BYTES per message

    def put(self, topic: str, msgtype: str, log_ns: int, data: bytes) -> None:
        """Write one message."""
        self.written += len(data) + RECORD_OVERHEAD_BYTES
        if self.written > self.limit:
            raise BagError(self.path, self.limit_reason)
        self.writer.write_raw(topic, msgtype, log_ns, data)

    def cycle(self, out: CycleOutput, at_ns: int) -> None:
        """Every output of a cycle, logged at ``at_ns``."""
        for row, data in encoded(self.codec, out, self.settings, self.kind):
            self.put(row.topic, row.msgtype, at_ns, data)

    def diagnostics(self, now_ns: int, records: tuple[DiagnosticRecord, ...]) -> None:
        """A /diagnostics message at ``now_ns``."""
        self.put(DIAGNOSTICS_TOPIC, DIAGNOSTICS_TYPE, now_ns,
                 self.codec.diagnostic_array(now_ns, records))


# -- the observers ----------------------------------------------------------------------------
class ReplayObserver:
    """Watches one replay pass (the hooks do nothing unless overridden)."""

    def start(self, t0_ns: int) -> None:
        """The first message's log time."""

    def sample(self, port: InputPort, sample: Sample, log_ns: int) -> None:
        """An input's decoded sample, accepted or not, logged at ``log_ns``."""

    def message(self, msg: RawMessage) -> None:
        """A message of a topic that is not an input."""

    def cycle(self, out: CycleOutput, at_ns: int) -> None:
        """A cycle's output at the clock time ``at_ns``."""


class CycleCounter(ReplayObserver):
    """The cycles and the valid ones; ``on_cycle`` called with every output, in order."""

    def __init__(self, on_cycle: Callable[[CycleOutput], None] | None = None) -> None:
        """Count from zero."""
        self.on_cycle = on_cycle
        self.cycles = 0
        self.valid = 0

    def cycle(self, out: CycleOutput, at_ns: int) -> None:
        """Count ``out``."""
        self.cycles += 1
        self.valid += out.valid
        if self.on_cycle is not None:
            self.on_cycle(out)


class SeriesObserver(ReplayObserver):
    """Fills a :class:`Series`: the valid cycles, the odometry, a path every 5 s."""

    def __init__(self, series: Series, gear: RunningGear) -> None:
        """Append to ``series``; ``gear`` says which control correction to keep."""
        self.series = series
        self.gear = gear
        self.t0 = 0

    def start(self, t0_ns: int) -> None:
        """Times are since ``t0_ns``."""
        self.t0 = t0_ns

    def sample(self, port: InputPort, sample: Sample, log_ns: int) -> None:
        """Keep the odometry's position."""
        if isinstance(sample, OdomSample):
            self.series.odom_t.append((log_ns - self.t0) / NS)
            self.series.odom_x.append(sample.x)
            self.series.odom_y.append(sample.y)

    def cycle(self, out: CycleOutput, at_ns: int) -> None:
        """Keep a valid cycle's slip and correction, and a path every 5 s."""
        series = self.series
        t = (out.stamp_ns - self.t0) / NS
        if out.slip is not None and out.valid:
            series.t.append(t)
            series.kappa.append(out.slip.kappa)
            series.delta.append(out.slip.delta)
            series.nu.append(out.slip.nu)
            series.margin.append(out.slip.traction_margin)
            series.correction.append(out.control_correction(self.gear))
            series.valid.append(True)
        if out.soil is not None:
            series.soil_t.append(t)
            series.soil_force.append(out.soil.lateral_force_bias)
            series.soil_moment.append(out.soil.yaw_moment_bias)
            series.soil_force_std.append(out.soil.lateral_force_std)
            series.soil_moment_std.append(out.soil.yaw_moment_std)
        if out.path is not None and (not series.paths or t - series.paths[-1][0] >= 5.0):
            series.paths.append((t, out.path.x.copy(), out.path.y.copy()))


class TruthObserver(ReplayObserver):
    """The true curvature of ``/truth/state`` (a simulated bag) into a :class:`Series`."""

    def __init__(self, series: Series, source: ReplaySource) -> None:
        """Decode with the source's deserialiser; damage into its log."""
        self.series = series
        self.source = source
        self.msgtype = source.info.topics.get(TRUTH_TOPIC)
        self.decode = source.reader.deserializer() if self.msgtype is not None else None
        self.index: int | None = None
        self.t0 = 0

    def start(self, t0_ns: int) -> None:
        """Times are since ``t0_ns``."""
        self.t0 = t0_ns

    def _read(self, data: bytes) -> tuple[Sequence[str], Sequence[float]]:
        """The dimensions' labels and the data of a truth message.

        A Float64MultiArray is read by the hand-written CDR reader; what it refuses, and any
        other type, by the bag's deserialiser.
        """
        if self.msgtype == TRUTH_TYPE:
            try:
                return cdr.float64_multi_array(data)
            except (cdr.CdrError, UnicodeDecodeError):
                pass
        tm = self.decode(data, self.msgtype)
        return [d.label for d in tm.layout.dim], tm.data

    def message(self, msg: RawMessage) -> None:
        """Keep the curvature of a truth message."""
        if msg.topic != TRUTH_TOPIC or self.decode is None:
            return
        try:
            labels, data = self._read(msg.data)
            if self.index is None:
                labels = labels[0].split(',') if labels else []
                self.index = labels.index('curvature') if 'curvature' in labels else -1
            value = float(data[self.index]) if self.index >= 0 else None
            if value is not None and not math.isfinite(value):
                raise ValueError('a non-finite curvature')
        except (BagError, AttributeError, IndexError, TypeError, ValueError):
            self.source.damage.add(msg.topic, 1, f'a {msg.topic} message does not decode as '
                                                 f'{self.msgtype} with a curvature')
            value = None
        if value is not None:
            self.series.truth_t.append((msg.log_time_ns - self.t0) / NS)
            self.series.truth_kappa.append(value)


class TfRecorder(ReplayObserver):
    """Writes ``/tf`` from the odometry and ``/tf_static`` from the mounting (module docstring).

    ``dynamic`` / ``static``: whether to write each (False where the bag has its own).
    """

    def __init__(self, recorder: BagRecorder, settings: Settings, *, dynamic: bool = True,
                 static: bool = True) -> None:
        """Write through ``recorder`` (its size guard counts these too)."""
        self.recorder = recorder
        self.settings = settings
        self.dynamic = dynamic
        self.static = static
        self.written = 0

    def start(self, t0_ns: int) -> None:
        """/tf_static at the first message's log time."""
        if self.static:
            data = self.recorder.codec.tf_message([mounting_transform(self.settings, t0_ns)])
            self.recorder.put(TF_STATIC_TOPIC, TF_TYPE, t0_ns, data)

    def sample(self, port: InputPort, sample: Sample, log_ns: int) -> None:
        """/tf of an odometry sample that passes the input check, logged at ``log_ns``."""
        if not (self.dynamic and isinstance(sample, OdomSample)):
            return
        transform = odometry_transform(sample, self.settings)
        if transform is not None:
            self.recorder.put(TF_TOPIC, TF_TYPE, log_ns,
                              self.recorder.codec.tf_message([transform]))
            self.written += 1


class _Outputs:
    """The replay's sink: the recorder, then every observer."""

    def __init__(self, recorder: BagRecorder, observers: Sequence[ReplayObserver]) -> None:
        self.recorder = recorder
        self.observers = observers

    def cycle(self, out: CycleOutput, at_ns: int) -> None:
        for ob in self.observers:
            ob.cycle(out, at_ns)
        self.recorder.cycle(out, at_ns)

    def diagnostics(self, now_ns: int, records: tuple[DiagnosticRecord, ...]) -> None:
        self.recorder.diagnostics(now_ns, records)


# -- the pass ---------------------------------------------------------------------------------
def _watching(observers: Sequence[ReplayObserver], hook: str) -> list[ReplayObserver]:
    """The observers whose ``hook`` does something (overrides :class:`ReplayObserver`'s)."""
    base = getattr(ReplayObserver, hook)
    return [ob for ob in observers if getattr(type(ob), hook, base) is not base]


def _drive(source: ReplaySource, driver: Driver, clock: EmulatedTimers, recorder: BagRecorder,
           observers: Sequence[ReplayObserver], copy_inputs: bool,
           progress: bool | None) -> tuple[int, int, int]:
    """The one pass over the bag; returns (messages, first and last log time [ns]).

    Per message: the timer ticks due before it (none while it is earlier than both timers'
    next tick: :meth:`EmulatedTimers.until` would yield nothing, the clock only notes the
    time), its copy into the output, its sample into the driver and the observers that
    watch samples (or, for a topic that is not an input, the observers that watch
    messages).
    """
    count = 0
    t0 = last_t = None
    bar = None
    show = False
    on_sample = _watching(observers, 'sample')
    on_message = _watching(observers, 'message')
    ports = BY_BAG_TOPIC
    decode = source.sample
    feed = driver.sample
    timer = driver.timer
    put = recorder.put
    due = 0         # the earlier of the timers' next ticks
    for msg in source.messages():
        topic, msgtype, t, data = msg
        if t0 is None:
            t0 = t
            clock.start(t)
            for ob in observers:
                ob.start(t)
            bar = _Progress(source.duration_hint(), progress)
            show = bar.enabled
            due = min(clock.next_cycle_ns, clock.next_diagnostics_ns)
        if t < due:
            if t > clock.last_ns:
                clock.last_ns = t
        else:
            for event, tick in clock.until(t):
                timer(event, tick)
            due = min(clock.next_cycle_ns, clock.next_diagnostics_ns)
        last_t = t
        count += 1
        if copy_inputs:
            put(topic, msgtype, t, data)
        port = ports.get(topic)
        if port is None:
            for ob in on_message:
                ob.message(msg)
        else:
            sample = decode(port, msg)
            if sample is not None:
                for ob in on_sample:
                    ob.sample(port, sample, t)
                feed(sample, t)
        if show:
            bar.update(t - t0)
    if t0 is None or last_t is None:
        damage = source.damage
        raise BagError(source.bag, 'the bag holds no messages' + (
            f' that can be read ({damage.total} damaged: {damage.notes[0]})'
            if damage.events else ''))
    if bar is not None:
        bar.close()
    return count, t0, last_t


def replay(bag: str | Path, out: str | Path | None, params: Params, settings: Settings, *,
           progress: bool | None = None, series: Series | None = None, strict: bool = False,
           max_output_factor: float = MAX_OUTPUT_FACTOR,
           output_allowance_bytes: int = OUTPUT_ALLOWANCE_BYTES, compression: str = 'zstd',
           outputs_only: bool = False,
           on_cycle: Callable[[CycleOutput], None] | None = None,
           observers: Sequence[ReplayObserver] = ()) -> ReplaySummary:
    """Replay ``bag`` through the processing layer into the bag folder ``out``.

    Damaged records (:class:`~plow_slip_ros.formats.bag.DamageLog`: chunks failing their CRC,
    unknown records, payloads that do not decode as their topic's type or hold a frame id
    that is not text) are skipped and counted per topic in :attr:`ReplaySummary.damaged`,
    with a warning line per topic; ``strict`` makes any damage, and a truncated file, an
    error. An input topic of which no message was accepted gets a warning as well. The
    output is bounded: silent gaps are not walked tick by tick (:class:`EmulatedTimers`,
    :func:`gap_horizon_ns`), and the payload bytes written may not exceed
    ``max_output_factor`` times the input's (uncompressed) bytes plus
    ``output_allowance_bytes``. ``compression`` is the output's MCAP chunk compression
    (:data:`COMPRESSIONS`); ``outputs_only`` leaves the bag's own topics out of the output.
    ``out=None`` writes no bag (the summary and ``series`` only; its ``output`` is '').
    ``on_cycle`` is called with every cycle's output, in order (e.g. to collect the
    adaptation's estimate or the fault reasons); ``observers`` watch the same pass
    (:class:`ReplayObserver`: the samples, the other messages, the cycles).

    Raises:
        BagError: the bag cannot be read, lacks a required topic or has unexpected types,
            ``out`` exists, the output would exceed its limit, or (``strict``) the bag is
            damaged or truncated. Nothing is left at ``out`` on any failure.
    """
    start_wall = time.perf_counter()
    if not (max_output_factor > 0 and np.isfinite(max_output_factor)):
        raise BagError(str(bag), f'the output limit factor must be > 0, got '
                                 f'{max_output_factor:g}')
    if compression not in COMPRESSIONS:
        raise BagError(str(out), f'unknown compression {compression!r} (one of '
                                 f'{", ".join(COMPRESSIONS)})')
    source = ReplaySource(bag, strict)
    proc = SlipProcessor(params, settings)
    series = series if series is not None else Series()
    counter = CycleCounter(on_cycle)
    watchers = [counter, SeriesObserver(series, running_gear(params)),
                TruthObserver(series, source), *observers]
    data_bytes = source.reader.data_bytes
    limit = int(max_output_factor * data_bytes) + output_allowance_bytes
    limit_reason = f'the output would exceed {limit / 1e6:.1f} MB ' \
        f'({max_output_factor:g} x the input\'s {data_bytes / 1e6:.1f} MB + ' \
        f'{output_allowance_bytes / 1e6:g} MB); nothing written (raise --max-output-factor)'
    clock = EmulatedTimers(proc.cycle_period_ns, proc.diagnostics_period_ns,
                           gap_horizon_ns(settings))
    sink = BagWriter(out, compression=compression, schemas=source.info.schemas,
                     transient_local=(TF_STATIC_TOPIC,)) \
        if out is not None else contextlib.nullcontext(_NoOutput())
    with sink as writer:
        recorder = BagRecorder(writer, settings, limit, str(out), limit_reason,
                               params.tractor.kind)
        copied = not outputs_only
        tf = TfRecorder(recorder, settings, dynamic=not (copied and source.has_tf),
                        static=not (copied and source.has_tf_static)) if out is not None \
            else ReplayObserver()
        messages, t0, last_t = _drive(source, Driver(proc, _Outputs(recorder, watchers)),
                                      clock, recorder, [tf, *watchers], copied, progress)
    accepted = {topic: proc.inputs[BY_BAG_TOPIC[topic].name].accepted for topic in source.read}
    err, truth_rms, err_1s = _curvature_errors(series, settings)
    meta = source.info
    return ReplaySummary(str(bag), '' if out is None else str(out), (last_t - t0) / NS,
                         messages, counter.cycles, counter.valid, proc.discarded_counts(), err,
                         truth_rms, err_1s, meta.truncated, meta.truncation_note,
                         time.perf_counter() - start_wall, source.damage.as_dict(),
                         source.read, accepted, clock.skipped, recorder.written,
                         source.chosen.warnings()
                         + _warnings(source.damage, source.read, accepted))


def _rms(values: np.ndarray) -> float:
    """sqrt(mean(x^2)), scaled by max|x| so that no square overflows (a damaged bag's 1e300)."""
    scale = float(np.max(np.abs(values))) if values.size else 0.0
    if scale == 0.0 or not math.isfinite(scale):
        return scale
    return scale * float(np.sqrt(np.mean(np.square(values / scale))))


def _curvature_errors(series: Series, settings: Settings
                      ) -> tuple[float | None, float | None, float | None]:
    """RMS curvature error against the truth, the truth's RMS, the error of 1 s averages."""
    err = truth_rms = err_1s = None
    if series.truth_t and series.t:
        truth = np.interp(series.t, series.truth_t, series.truth_kappa)
        predicted = np.array(series.kappa)
        err = _rms(predicted - truth)
        truth_rms = _rms(np.asarray(series.truth_kappa, dtype=float))
        # the quasi-static model predicts the steady curvature, not the yaw dynamics of
        # steering moves: compare 1 s moving averages as well
        n = max(1, int(round(1.0 * settings.cycle_rate)))
        if len(predicted) >= n:
            kernel = np.ones(n) / n
            err_1s = _rms(np.convolve(predicted - truth, kernel, mode='valid'))
    return err, truth_rms, err_1s


class _Progress:
    """A one-line progress bar on a terminal; silent otherwise."""

    def __init__(self, total_ns: int, enabled: bool | None = None) -> None:
        self.total = max(total_ns, 1)
        self.enabled = sys.stderr.isatty() if enabled is None else enabled
        self._last = 0.0

    def update(self, done_ns: int, force: bool = False) -> None:
        if not self.enabled:
            return
        now = time.monotonic()
        if not force and now - self._last < 0.2:
            return
        self._last = now
        frac = min(max(done_ns / self.total, 0.0), 1.0)
        bar = '#' * int(frac * 30)
        sys.stderr.write(f'\rreplay [{bar:<30s}] {100 * frac:5.1f} %')
        sys.stderr.flush()

    def close(self) -> None:
        if self.enabled:
            self.update(self.total, force=True)
            sys.stderr.write('\n')


def _warnings(damage: DamageLog, read: dict[str, int],
              accepted: dict[str, int]) -> tuple[str, ...]:
    """One line per topic with damaged records, per input never accepted."""
    lines = [f'{n} damaged {topic} message(s) skipped ({damage.reasons[topic]})'
             for topic, n in sorted(damage.lost.items())]
    if damage.events and not damage.lost:
        lines.append(f'{damage.events} damaged record(s) skipped ({damage.notes[0]})')
    for topic, n in read.items():
        if n and not accepted[topic]:
            lines.append(f'none of the {n} {topic} message(s) was accepted by the input '
                         'checks')
    return tuple(lines)
