"""Offline replay of a field bag through the node's processing, without DDS.

The messages of a rosbag2 MCAP bag (or a bare ``.mcap``) are fed in log-time order to the same
:class:`~plow_slip_ros.pipeline.processor.SlipProcessor` as the node, on a simulated clock (the log
time). The node's two timers are emulated on that clock: the cycle timer at ``cycle.rate``
(the watchdog, or every cycle with ``cycle.source: timer``) and the diagnostics timer at
``diagnostics.period``. Every output goes into a new rosbag2 MCAP folder under the names the
live node publishes (``/plow_slip/...``, ``/diagnostics``) beside a copy of the bag's
topics (left out with ``outputs_only``), written atomically with compressed chunks
(``compression``: zstd by default, lz4 or none). The outputs are the rows of
:data:`plow_slip_ros.pipeline.outputs.OUTPUTS` encoded by
:class:`~plow_slip_ros.formats.codec.FastCodec`: the very bytes the node publishes,
hand-written CDR equal to the reference codec's
(:class:`~plow_slip_ros.formats.codec.RosbagsCodec`, tested) with zeroed padding, so replaying
twice gives the same bytes. No rclpy or ROS message package is imported.
"""
from __future__ import annotations

import contextlib
import struct
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from plow_slip_ros.formats.bag import COMPRESSIONS, BagReader, BagWriter, DamageLog
from plow_slip_ros.formats.codec import FastCodec, RosbagsCodec
from plow_slip_ros.errors import BagError
from plow_slip_ros.model import Params, running_gear
from plow_slip_ros.pipeline.outputs import (
    DIAGNOSTICS_TOPIC, DIAGNOSTICS_TYPE, INPUT_TOPICS, OUTPUTS, output_names)
from plow_slip_ros.pipeline.processor import SlipProcessor
from plow_slip_ros.pipeline.records import NS, CycleOutput
from plow_slip_ros.pipeline.scheduler import EmulatedTimers
from plow_slip_ros.pipeline.settings import Settings

INPUTS = {f'/{topic}': msgtype for topic, msgtype in INPUT_TOPICS.values()}  # under '/'
REQUIRED = ('/hitch/wrench', '/odom')
TRUTH_TOPIC = '/truth/state'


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


def gap_horizon_ns(settings: Settings) -> int:
    """How long the emulated timers tick on in a silent gap [ns] (:class:`EmulatedTimers`).

    The longest input time-out (every input is stale), plus the wrench time-out and one cycle
    period (the watchdog has zeroed the outputs), plus one diagnostics period (a
    diagnostics message says so): ``max(timeouts) + timeout.wrench + 1 / cycle.rate +
    diagnostics.period``, and twice that for margin.
    """
    s = settings
    horizon = max(s.timeout_wrench, s.timeout_odom, s.timeout_imu, s.timeout_joint_states) \
        + s.timeout_wrench + 1.0 / s.cycle_rate + s.diagnostics_period
    return int(round(2 * horizon * NS))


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


class _NoOutput:
    """Stands in for the output bag when the replay writes none (``out=None``)."""

    def write_raw(self, topic: str, msgtype: str, log_time_ns: int, data: bytes) -> None:
        """Drop the message."""


def replay(bag: str | Path, out: str | Path | None, params: Params, settings: Settings, *,
           progress: bool | None = None, series: Series | None = None, strict: bool = False,
           max_output_factor: float = MAX_OUTPUT_FACTOR,
           output_allowance_bytes: int = OUTPUT_ALLOWANCE_BYTES, compression: str = 'zstd',
           outputs_only: bool = False,
           on_cycle: Callable[[CycleOutput], None] | None = None) -> ReplaySummary:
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
    adaptation's estimate or the fault reasons).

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
    reader = BagReader(bag, strict=strict)
    topics = reader.info.topics
    missing = [t for t in REQUIRED if t not in topics]
    if missing:
        raise BagError(str(bag), f'missing topic(s) {", ".join(missing)} (the node needs the '
                                 'hitch wrench and the odometry)')
    for topic, kind in INPUTS.items():
        if topic in topics and topics[topic] != kind:
            raise BagError(str(bag), f'topic {topic} has type {topics[topic]}, expected {kind}')
    # fast CDR; rosbags (naming the bag in its errors) for what the fast readers reject
    decode = codec = FastCodec(RosbagsCodec(deserialize=reader.deserializer()))
    proc = SlipProcessor(params, settings)
    s = settings
    truth_index = None
    truth_decode = None
    if TRUTH_TOPIC in topics:
        truth_decode = reader.deserializer()
    series = series if series is not None else Series()
    damage = DamageLog(str(bag), strict)
    read = {t: 0 for t in INPUTS if t in topics}
    accepted = dict.fromkeys(read, 0)
    counts = 0
    cycles = 0
    valid = 0
    written = 0
    limit = int(max_output_factor * reader.data_bytes) + output_allowance_bytes
    t0: int | None = None
    last_t = 0
    clock = EmulatedTimers(proc.scheduler.cycle_period_ns, proc.scheduler.diagnostics_period_ns,
                           gap_horizon_ns(settings))
    control_correction = f'{running_gear(params).control_name}_correction'

    copy_inputs = not outputs_only
    sink = BagWriter(out, compression=compression, schemas=reader.info.schemas) \
        if out is not None else contextlib.nullcontext(_NoOutput())
    with sink as writer:
        def put(topic: str, msgtype: str, log_ns: int, data: bytes) -> None:
            nonlocal written
            written += len(data) + RECORD_OVERHEAD_BYTES
            if written > limit:
                raise BagError(str(out), f'the output would exceed {limit / 1e6:.1f} MB '
                                         f'({max_output_factor:g} x the input\'s '
                                         f'{reader.data_bytes / 1e6:.1f} MB + '
                                         f'{output_allowance_bytes / 1e6:g} MB); nothing '
                                         'written (raise --max-output-factor)')
            writer.write_raw(topic, msgtype, log_ns, data)

        def emit(o: CycleOutput, log_ns: int) -> None:
            nonlocal cycles, valid
            cycles += 1
            valid += o.valid
            if on_cycle is not None:
                on_cycle(o)
            for name in output_names(o):
                row = OUTPUTS[name]
                put(row.topic, row.msgtype, log_ns, row.encode(codec, o, s))
            t = (o.stamp_ns - t0) / NS  # type: ignore[operator]
            if o.slip is not None and o.valid:
                series.t.append(t)
                series.kappa.append(o.slip.kappa)
                series.delta.append(o.slip.delta)
                series.nu.append(o.slip.nu)
                series.margin.append(o.slip.traction_margin)
                series.correction.append(getattr(o, control_correction))
                series.valid.append(True)
            if o.soil is not None:
                series.soil_t.append(t)
                series.soil_force.append(o.soil.lateral_force_bias)
                series.soil_moment.append(o.soil.yaw_moment_bias)
                series.soil_force_std.append(o.soil.lateral_force_std)
                series.soil_moment_std.append(o.soil.yaw_moment_std)
            if o.path is not None and (not series.paths or t - series.paths[-1][0] >= 5.0):
                series.paths.append((t, o.path.x.copy(), o.path.y.copy()))

        def timers(until_ns: int) -> None:
            for event, tick in clock.until(until_ns):
                if event == 'cycle':
                    if proc.scheduler.on_timer(tick):
                        emit(proc.cycle(tick), tick)
                else:
                    put(DIAGNOSTICS_TOPIC, DIAGNOSTICS_TYPE, tick,
                        codec.diagnostic_array(tick, proc.diagnostics(tick)))

        def decoded(kind: str, topic: str, data: bytes) -> tuple | None:
            """The decoder's arguments, or None for a damaged record (counted)."""
            try:
                args = getattr(decode, kind)(data)
            except (BagError, ValueError, struct.error, IndexError):
                damage.add(topic, 1, f'a {topic} message does not decode as '
                                     f'{INPUTS[topic]}')
                return None
            if not _texts_ok(kind, args):
                damage.add(topic, 1, f'a {topic} message has a frame id or name that is not '
                                     'text')
                return None
            read[topic] += 1
            return args

        meta = reader.info
        bar = None
        for msg in reader.raw_messages(damage=damage):
            t = msg.log_time_ns
            if t0 is None:
                t0 = t
                clock.start(t)
                bar = _Progress(_duration_hint(reader, t), progress)
            timers(t)
            last_t = t
            counts += 1
            if copy_inputs:
                put(msg.topic, msg.msgtype, t, msg.data)
            topic = msg.topic
            if topic == '/hitch/wrench':
                args = decoded('wrench', topic, msg.data)
                if args is not None:
                    ok = proc.on_wrench(*args, received_ns=t)
                    accepted[topic] += ok
                    if proc.wrench_cycle_due(ok, args[0], t):
                        emit(proc.cycle(t), t)
            elif topic == '/odom':
                args = decoded('odom', topic, msg.data)
                if args is not None:
                    accepted[topic] += proc.on_odom(*args, received_ns=t)
                    series.odom_t.append((t - t0) / NS)
                    series.odom_x.append(args[3])
                    series.odom_y.append(args[4])
            elif topic == '/imu/data':
                args = decoded('imu', topic, msg.data)
                if args is not None:
                    accepted[topic] += proc.on_imu(*args, received_ns=t)
            elif topic == '/joint_states':
                args = decoded('joints', topic, msg.data)
                if args is not None:
                    accepted[topic] += proc.on_joint_state(*args, received_ns=t)
            elif topic == TRUTH_TOPIC and truth_decode is not None:
                try:
                    tm = truth_decode(msg.data, topics[TRUTH_TOPIC])
                    if truth_index is None:
                        labels = tm.layout.dim[0].label.split(',') if tm.layout.dim else []
                        truth_index = labels.index('curvature') if 'curvature' in labels \
                            else -1
                    value = float(tm.data[truth_index]) if truth_index >= 0 else None
                except (BagError, AttributeError, IndexError, TypeError, ValueError):
                    damage.add(topic, 1, f'a {topic} message does not decode as '
                                         f'{topics[TRUTH_TOPIC]} with a curvature')
                    value = None
                if value is not None:
                    series.truth_t.append((t - t0) / NS)
                    series.truth_kappa.append(value)
            if bar is not None:
                bar.update(t - t0)
        if t0 is None:
            raise BagError(str(bag), 'the bag holds no messages' + (
                f' that can be read ({damage.total} damaged: {damage.notes[0]})'
                if damage.events else ''))
        if bar is not None:
            bar.close()
    duration = (last_t - t0) / NS
    err = truth_rms = err_1s = None
    if series.truth_t and series.t:
        truth = np.interp(series.t, series.truth_t, series.truth_kappa)
        predicted = np.array(series.kappa)
        err = float(np.sqrt(np.mean((predicted - truth) ** 2)))
        truth_rms = float(np.sqrt(np.mean(np.square(series.truth_kappa))))
        # the quasi-static model predicts the steady curvature, not the yaw dynamics of
        # steering moves: compare 1 s moving averages as well
        n = max(1, int(round(1.0 * settings.cycle_rate)))
        if len(predicted) >= n:
            kernel = np.ones(n) / n
            err_1s = float(np.sqrt(np.mean((np.convolve(predicted - truth, kernel,
                                                        mode='valid')) ** 2)))
    invalid = proc.discarded_counts()
    return ReplaySummary(str(bag), '' if out is None else str(out), duration, counts, cycles,
                         valid, invalid, err, truth_rms, err_1s, meta.truncated,
                         meta.truncation_note,
                         time.perf_counter() - start_wall, damage.as_dict(), read, accepted,
                         clock.skipped, written, _warnings(damage, read, accepted))


def _texts_ok(kind: str, args: tuple) -> bool:
    """The frame ids (and joint names) of decoded arguments are printable text."""
    if kind == 'odom':
        texts = args[1:3]
    elif kind == 'joints':
        texts = args[1]
    else:
        texts = args[1:2]
    return all(isinstance(x, str) and x.isprintable() for x in texts)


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


def _duration_hint(reader: BagReader, t0: int) -> int:
    """Bag length [ns] from metadata.yaml when there is one (for the progress bar)."""
    meta = reader.metadata or {}
    try:
        return int(meta['rosbag2_bagfile_information']['duration']['nanoseconds'])
    except (KeyError, TypeError, ValueError):
        return 60 * NS
