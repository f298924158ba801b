"""Offline replay of a field bag through the node's processing, without DDS.

The messages of a rosbag2 MCAP bag (or a bare ``.mcap``) are fed in log-time order to the same
:class:`~plow_slip_ros.pipeline.processor.SlipProcessor` as the node, on a simulated clock (the log
time). The node's two timers are emulated on that clock: the cycle timer at ``cycle.rate``
(the watchdog, or every cycle with ``cycle.source: timer``) and the diagnostics timer at
``diagnostics.period``. Every output goes into a new rosbag2 MCAP folder under the names the
live node publishes (``/plow_slip/...``, ``/diagnostics``) beside a copy of the input
topics, written atomically. The outputs are the rows of
:data:`plow_slip_ros.pipeline.outputs.OUTPUTS` encoded by
:class:`~plow_slip_ros.formats.codec.FastCodec`: the very bytes the node publishes,
hand-written CDR equal to the reference codec's
(:class:`~plow_slip_ros.formats.codec.RosbagsCodec`, tested) with zeroed padding, so replaying
twice gives the same bytes. No rclpy or ROS message package is imported.
"""
from __future__ import annotations

import contextlib
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from plow_slip_ros.formats.bag import BagReader, BagWriter
from plow_slip_ros.formats.codec import FastCodec, RosbagsCodec
from plow_slip_ros.errors import BagError
from plow_slip_ros.model import Params, running_gear
from plow_slip_ros.pipeline.outputs import (
    DIAGNOSTICS_TOPIC, DIAGNOSTICS_TYPE, OUTPUTS, output_names)
from plow_slip_ros.pipeline.processor import SlipProcessor
from plow_slip_ros.pipeline.records import NS, CycleOutput
from plow_slip_ros.pipeline.scheduler import EmulatedTimers
from plow_slip_ros.pipeline.settings import Settings

INPUTS = {  # topic the node subscribes to (root namespace) -> type
    '/hitch/wrench': 'geometry_msgs/msg/WrenchStamped',
    '/odom': 'nav_msgs/msg/Odometry',
    '/imu/data': 'sensor_msgs/msg/Imu',
    '/joint_states': 'sensor_msgs/msg/JointState',
}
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

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready dict (None for absent figures)."""
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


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
           progress: bool | None = None, series: Series | None = None,
           on_cycle: Callable[[CycleOutput], None] | None = None) -> ReplaySummary:
    """Replay ``bag`` through the processing layer into the bag folder ``out``.

    ``out=None`` writes no bag (the summary and ``series`` only; its ``output`` is '').
    ``on_cycle`` is called with every cycle's output, in order (e.g. to collect the
    adaptation's estimate or the fault reasons).

    Raises:
        BagError: the bag cannot be read, lacks a required topic or has unexpected types,
            or ``out`` exists. Nothing is left at ``out`` on any failure.
    """
    start_wall = time.perf_counter()
    reader = BagReader(bag)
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
    counts = 0
    cycles = 0
    valid = 0
    t0: int | None = None
    last_t = 0
    clock = EmulatedTimers(proc.scheduler.cycle_period_ns, proc.scheduler.diagnostics_period_ns)
    control_correction = f'{running_gear(params).control_name}_correction'

    sink = BagWriter(out) if out is not None else contextlib.nullcontext(_NoOutput())
    with sink as writer:
        def emit(o: CycleOutput, log_ns: int) -> None:
            nonlocal cycles, valid
            cycles += 1
            valid += o.valid
            if on_cycle is not None:
                on_cycle(o)
            for name in output_names(o):
                row = OUTPUTS[name]
                writer.write_raw(row.topic, row.msgtype, log_ns, row.encode(codec, o, s))
            t = (o.stamp_ns - t0) / NS  # type: ignore[operator]
            if o.slip is not None and o.valid:
                series.t.append(t)
                series.kappa.append(o.slip.kappa)
                series.delta.append(o.slip.delta)
                series.nu.append(o.slip.nu)
                series.margin.append(o.slip.traction_margin)
                series.correction.append(getattr(o, control_correction))
                series.valid.append(True)
            if o.path is not None and (not series.paths or t - series.paths[-1][0] >= 5.0):
                series.paths.append((t, o.path.x.copy(), o.path.y.copy()))

        def timers(until_ns: int) -> None:
            for event, tick in clock.until(until_ns):
                if event == 'cycle':
                    if proc.scheduler.on_timer(tick):
                        emit(proc.cycle(tick), tick)
                else:
                    writer.write_raw(DIAGNOSTICS_TOPIC, DIAGNOSTICS_TYPE, tick,
                                     codec.diagnostic_array(tick, proc.diagnostics(tick)))

        meta = reader.info
        bar = None
        for msg in reader.raw_messages():
            t = msg.log_time_ns
            if t0 is None:
                t0 = t
                clock.start(t)
                bar = _Progress(_duration_hint(reader, t), progress)
            timers(t)
            last_t = t
            counts += 1
            writer.write_raw(msg.topic, msg.msgtype, t, msg.data)
            topic = msg.topic
            if topic == '/hitch/wrench':
                args = decode.wrench(msg.data)
                proc.on_wrench(*args, received_ns=t)
                if proc.scheduler.after_wrench(args[0]):
                    emit(proc.cycle(t), t)
            elif topic == '/odom':
                args = decode.odom(msg.data)
                proc.on_odom(*args, received_ns=t)
                series.odom_t.append((t - t0) / NS)
                series.odom_x.append(args[3])
                series.odom_y.append(args[4])
            elif topic == '/imu/data':
                proc.on_imu(*decode.imu(msg.data), received_ns=t)
            elif topic == '/joint_states':
                proc.on_joint_state(*decode.joints(msg.data), received_ns=t)
            elif topic == TRUTH_TOPIC and truth_decode is not None:
                tm = truth_decode(msg.data, topics[TRUTH_TOPIC])
                if truth_index is None:
                    labels = tm.layout.dim[0].label.split(',') if tm.layout.dim else []
                    truth_index = labels.index('curvature') if 'curvature' in labels else -1
                if truth_index >= 0:
                    series.truth_t.append((t - t0) / NS)
                    series.truth_kappa.append(float(tm.data[truth_index]))
            if bar is not None:
                bar.update(t - t0)
        if t0 is None:
            raise BagError(str(bag), 'the bag holds no messages')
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
                         meta.truncation_note, time.perf_counter() - start_wall)


def _duration_hint(reader: BagReader, t0: int) -> int:
    """Bag length [ns] from metadata.yaml when there is one (for the progress bar)."""
    meta = reader.metadata or {}
    try:
        return int(meta['rosbag2_bagfile_information']['duration']['nanoseconds'])
    except (KeyError, TypeError, ValueError):
        return 60 * NS
