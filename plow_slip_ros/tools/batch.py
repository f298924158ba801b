"""Batch replay of many bags on a Dask distributed cluster, one summary table for a season.

Each bag is one task: :func:`run_job` replays it through the node's processing
(:func:`plow_slip_ros.tools.replay.replay`) and measures, as observers on the same pass (one
read per bag), what a season's calibration needs (:mod:`plow_slip_ros.tools.calibrate`). The
client (:func:`run_batch`) writes each bag's result as it arrives, atomically, into
``OUTDIR/results/<id>.parquet`` (one summary row) and ``OUTDIR/results/<id>.segments.parquet``
(one row per segment); the ``id`` hashes the bag's absolute path, the size and modification
time of its files, the parameter file's content and the overrides, so a rerun skips every bag
whose result is there and the tables ``OUTDIR/summary.parquet`` and ``OUTDIR/segments.parquet``
are rebuilt from the per-bag results. Ctrl-C (KeyboardInterrupt) cancels the tasks and leaves
no partial file: only complete per-bag results stay (that makes the batch resumable).

A bag that did not give a result never stops the others; its row says why, with one of two
statuses:

- ``'error'``: the bag or the parameters (a damaged bag, a bad ``--set``): a rerun would give
  the same, so the row is kept as the bag's result.
- ``'failed'``: the machine, not the bag: an OS error (a full disk, a permission, a vanished
  file), a worker process that died on the bag twice (a death is retried once at once,
  :data:`WORKER_RETRIES`, and counted in ``worker_deaths``), or an unexpected exception. The
  row is in this run's summary but is not kept: the next run tries the bag again.

One batch at a time writes into an OUTDIR: :func:`run_batch` holds an exclusive lock on
``OUTDIR/batch.lock`` (:func:`~plow_slip_ros.tools.cluster.outdir_lock`) and a second batch on
it refuses at once. A local cluster whose worker process dies while it starts is started once
more, then the batch ends with one line (:mod:`plow_slip_ros.tools.cluster`).

Per segment (every :data:`SEGMENT_SECONDS` of bag time) the task keeps the replay's means
(slip, predicted curvature, curvature error against ``/truth/state``, the adaptation's estimate
at the segment's end) and the means of the raw measurements while moving (speed above
``adaptation.min_speed``): the hitch wrench in base_link at the sensor point, the steering
angle, the odometry's curvature omega / V and drift angle atan2(v, u), with their standard
deviations and sample counts.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

import numpy as np

from plow_slip_ros.errors import InputError, PlowSlipError
from plow_slip_ros.formats.bag import BAG_FILE_SUFFIXES
from plow_slip_ros.formats.files import atomic_path
from plow_slip_ros.pipeline.inputs import (
    ImuSample, JointStateSample, OdomSample, WrenchSample, joint_control)
from plow_slip_ros.pipeline.ports import PORTS
from plow_slip_ros.pipeline.records import FaultReason
from plow_slip_ros.tools.cluster import (
    ClusterError, causes, outdir_lock, start_local_cluster, worker_died)
from plow_slip_ros.tools.replay import ReplayObserver

#: Length of one segment of a bag [s of bag time].
SEGMENT_SECONDS = 10.0
RESULTS = 'results'
BAGS = 'bags'
SUMMARY_FILE = 'summary.parquet'
SEGMENTS_FILE = 'segments.parquet'
#: Status of a row that is not kept (see the module doc): the next run tries the bag again.
FAILED = 'failed'
#: Times a bag is submitted again at once after its worker process died on it.
WORKER_RETRIES = 1
#: The fault columns' names: the :class:`FaultReason` members, lower case.
FAULT_NAMES = tuple(reason.name.lower() for reason in FaultReason)
INPUT_NAMES = tuple(port.name for port in PORTS)

#: Columns of the summary table: name -> type ('str', 'float', 'int', 'bool').
SUMMARY_COLUMNS: dict[str, str] = {
    'bag': 'str', 'id': 'str', 'status': 'str', 'error': 'str', 'kind': 'str',
    'config': 'str', 'output': 'str',
    'duration': 'float',              # [s] of bag time
    'distance': 'float',              # [m] along the odometry
    'messages': 'int', 'cycles': 'int', 'valid_cycles': 'int', 'invalid_cycles': 'int',
    **{f'discarded_{n}': 'int' for n in INPUT_NAMES},
    **{f'faults_{n}': 'int' for n in FAULT_NAMES},
    'curvature_rms_error': 'float',   # [1/m] against /truth/state (null without truth)
    'curvature_rms_error_1s': 'float',
    'truth_curvature_rms': 'float',
    'mean_delta': 'float', 'mean_nu': 'float', 'mean_kappa': 'float',   # [1], [1], [1/m]
    'force_bias': 'float', 'moment_bias': 'float',                      # F_b [N], M_b [N m]
    'force_bias_std': 'float', 'moment_bias_std': 'float',
    'force_moment_covariance': 'float',                                 # [N^2 m]
    'estimate_updates': 'int',
    'truncated': 'bool', 'wall_time': 'float',
    'worker_deaths': 'int',           # worker processes that died on this bag (run_batch)
}
#: Columns of the segment table.
SEGMENT_COLUMNS: dict[str, str] = {
    'bag': 'str', 'id': 'str', 'kind': 'str', 'segment': 'int',
    't_start': 'float', 't_end': 'float',            # [s] since the bag start
    'x_start': 'float', 'x_end': 'float',            # [m] odometry x at its ends
    'distance': 'float', 'valid_cycles': 'int',
    'mean_delta': 'float', 'mean_nu': 'float', 'mean_kappa': 'float',
    'curvature_rms_error': 'float',
    'force_bias': 'float', 'moment_bias': 'float', 'force_bias_std': 'float',
    'moment_bias_std': 'float', 'force_moment_covariance': 'float',
    # the measurements while moving (calibration)
    'samples': 'int',                                # odometry samples above min_speed
    'speed': 'float',                                # [m/s]
    'measured_curvature': 'float', 'measured_curvature_std': 'float',   # omega / V [1/m]
    'measured_drift': 'float', 'measured_drift_std': 'float',           # atan2(v, u) [rad]
    'wrench_samples': 'int',
    'force_x': 'float', 'force_y': 'float', 'torque_z': 'float',        # base_link [N, N m]
    'force_x_std': 'float', 'force_y_std': 'float', 'torque_z_std': 'float',
    'steering_angle': 'float', 'steering_angle_std': 'float',           # [rad], null if none
    'roll': 'float',                                                    # [rad] IMU, or null
    'sensor_x': 'float', 'sensor_y': 'float',                           # [m] load point
}


@dataclass(frozen=True)
class BatchJob:
    """One bag of a batch: what the worker needs (plain values, picklable)."""

    bag: str                      # absolute path of the bag folder or .mcap
    id: str                       # result key (see :func:`job_id`)
    config: str | None            # parameter file; None: by the bag's tractor kind
    overrides: tuple[tuple[str, Any], ...] = ()
    output: str | None = None     # output bag folder; None: no output bag


@dataclass(frozen=True)
class BagResult:
    """What a task returns: the summary row and the segment rows."""

    row: dict[str, Any]
    segments: tuple[dict[str, Any], ...] = ()


@dataclass(frozen=True)
class BatchReport:
    """What :func:`run_batch` did."""

    outdir: Path
    bags: int
    ran: int                       # tasks run now
    skipped: int                   # complete results found
    errors: int                    # rows whose status is not 'ok' ('error' or 'failed')
    wall_time: float               # [s]
    rows: tuple[dict[str, Any], ...] = field(default=(), repr=False)
    failed: int = 0                # of the errors, rows with status 'failed' (not kept)


# -- finding the bags and keying them ---------------------------------------------------------
def find_bags(paths: Iterable[str | os.PathLike[str]]) -> list[Path]:
    """The bags of ``paths``, each an absolute path.

    Bag folders and ``.mcap`` / ROS 1 ``.bag`` files as given; a folder that is not a bag
    expands to the rosbag2 folders (with ``metadata.yaml``) and bare bag files below it. Sorted
    within each argument, duplicates removed.

    Raises:
        InputError: A path does not exist, is neither a bag nor a folder, or a folder holds no
            bag.
    """
    out: list[Path] = []
    for arg in paths:
        p = Path(arg)
        if not p.exists():
            raise InputError(f'{p}: no such file or folder')
        if p.is_file():
            if p.suffix not in BAG_FILE_SUFFIXES:
                raise InputError(f'{p}: not a bag (expected a rosbag2 folder, a .mcap or a '
                                 'ROS 1 .bag file)')
            found = [p]
        elif (p / 'metadata.yaml').is_file():
            found = [p]
        else:
            found = []
            for root, dirs, files in os.walk(p):
                dirs.sort()
                here = Path(root)
                if 'metadata.yaml' in files:
                    found.append(here)
                    dirs[:] = []      # a bag's own .mcap files belong to it
                    continue
                dirs[:] = [d for d in dirs if not d.startswith('.')]
                found.extend(here / f for f in sorted(files) if f.endswith(BAG_FILE_SUFFIXES))
            if not found:
                raise InputError(f'{p}: no rosbag2 folder or .mcap file below it')
        out.extend(found)
    unique: dict[Path, None] = {}
    for p in out:
        unique.setdefault(p.resolve(), None)
    return list(unique)


def _file_stamp(path: Path) -> list[Any]:
    files = sorted(f for f in path.iterdir() if f.is_file()) if path.is_dir() else [path]
    out: list[Any] = []
    for f in files:
        st = f.stat()
        out.append([f.name, st.st_size, st.st_mtime_ns])
    return out


def job_id(bag: Path, config_text: str | None, overrides: Sequence[tuple[str, Any]]) -> str:
    """The result key of a bag: its name and a hash.

    The hash covers its absolute path, its files' sizes and mtimes, the parameter file's
    text (None: the preset by kind) and the overrides.

    Raises:
        InputError: The bag's files cannot be listed.
    """
    try:
        stamp = _file_stamp(bag)
    except OSError as err:
        raise InputError(f'{bag}: {err.strerror or err}') from err
    text = json.dumps([str(bag.resolve()), stamp, config_text, list(overrides)],
                      sort_keys=True, default=str)
    name = bag.stem if bag.name.endswith(BAG_FILE_SUFFIXES) else bag.name
    safe = ''.join(c if c.isalnum() or c in '-_' else '_' for c in name)[:40]
    return f'{safe}-{hashlib.sha256(text.encode()).hexdigest()[:16]}'


# -- one task ---------------------------------------------------------------------------------
def _mean(values: Sequence[float]) -> float | None:
    return float(np.mean(values)) if len(values) else None


def _std(values: Sequence[float]) -> float | None:
    return float(np.std(values)) if len(values) > 1 else (0.0 if len(values) else None)


class _Collector(ReplayObserver):
    """Per-cycle values of a replay: the faults, the adaptation's estimates."""

    def __init__(self) -> None:
        self.faults = dict.fromkeys(FAULT_NAMES, 0)
        self.soil: list[tuple[float, Any]] = []    # (stamp ns, SoilRecord)
        self.stamps: list[int] = []
        self.last_soil = None

    def cycle(self, out: Any, at_ns: int) -> None:
        if not out.valid and out.fault_reason is not None:
            self.faults[out.fault_reason.name.lower()] += 1
        if out.soil is not None:
            self.last_soil = out.soil
            self.stamps.append(out.stamp_ns)
            self.soil.append((out.stamp_ns, out.soil))


class _Measurements(ReplayObserver):
    """The raw measurements of a bag (log time [ns] first), accepted or not."""

    def __init__(self, settings: Any, params: Any) -> None:
        self.settings = settings
        self.control = joint_control(
            params.tractor.kind, settings.steering_joint, settings.control_joints_right,
            settings.control_joints_left, params.wheels.wheelbase, params.tractor.gauge)
        self.t0 = 0
        self.odom: list[tuple] = []      # t, x, y, vx, vy, wz
        self.wrench: list[tuple] = []    # t, F_x, F_y, T_z in base_link
        self.steer: list[tuple] = []     # t, the joints' control (steering or belt ratio)
        self.roll: list[tuple] = []      # t, IMU roll

    def start(self, t0_ns: int) -> None:
        self.t0 = t0_ns

    def sample(self, port: Any, sample: Any, log_ns: int) -> None:
        t = log_ns
        if isinstance(sample, OdomSample):
            self.odom.append((t, sample.x, sample.y, sample.vx, sample.vy, sample.wz))
        elif isinstance(sample, WrenchSample):
            self.wrench.append((t, *sample.planar_in_base_link(
                self.settings.wrench_sensor_yaw)))
        elif isinstance(sample, JointStateSample):
            c = self.control
            if c.kind == 'joint':       # the raw position, accepted or not
                value = sample.position(c.joints[0])
            else:                       # two joints: their control where it is defined
                value = c.value(sample) if c.carried_by(sample) and c.check(sample) is None \
                    else None
            if value is not None:
                self.steer.append((t, float(value)))
        elif isinstance(sample, ImuSample):
            self.roll.append((t, sample.roll))

    def arrays(self) -> dict[str, np.ndarray]:
        arr = {k: np.array(v, dtype=float).reshape(-1, w) for k, v, w in (
            ('odom', self.odom, 6), ('wrench', self.wrench, 4), ('steer', self.steer, 2),
            ('roll', self.roll, 2))}
        arr['t0'] = np.array([self.t0], dtype=float)
        return arr


def _segments(job: BatchJob, kind: str, series: Any, coll: Any,
              meas: dict[str, np.ndarray], settings: Any) -> list[dict[str, Any]]:
    t0 = meas['t0'][0]
    odom, wrench, steer, roll = meas['odom'], meas['wrench'], meas['steer'], meas['roll']
    ot = (odom[:, 0] - t0) / 1e9
    end = max([ot[-1] if len(ot) else 0.0] + list(series.t[-1:]))
    n_seg = max(1, int(math.ceil(end / SEGMENT_SECONDS - 1e-9)))
    t = np.asarray(series.t)
    truth = np.interp(t, series.truth_t, series.truth_kappa) if series.truth_t and len(t) \
        else None
    soil_t = (np.asarray(coll.stamps, dtype=float) - t0) / 1e9
    speed = np.hypot(odom[:, 3], odom[:, 4]) if len(odom) else np.zeros(0)
    moving = speed > settings.adaptation_min_speed
    rows = []
    for i in range(n_seg):
        a, b = i * SEGMENT_SECONDS, (i + 1) * SEGMENT_SECONDS
        last = i == n_seg - 1
        sel = (t >= a) & ((t < b) | last)
        osel = (ot >= a) & ((ot < b) | last)
        om = osel & moving
        xy = odom[osel, 1:3]
        dist = float(np.sum(np.hypot(*np.diff(xy, axis=0).T))) if len(xy) > 1 else 0.0
        row: dict[str, Any] = {
            'bag': job.bag, 'id': job.id, 'kind': kind, 'segment': i, 't_start': a,
            't_end': min(b, end) if last else b,
            'x_start': float(xy[0, 0]) if len(xy) else None,
            'x_end': float(xy[-1, 0]) if len(xy) else None, 'distance': dist,
            'valid_cycles': int(np.sum(sel)),
            'mean_delta': _mean(np.asarray(series.delta)[sel]),
            'mean_nu': _mean(np.asarray(series.nu)[sel]),
            'mean_kappa': _mean(np.asarray(series.kappa)[sel]),
            'curvature_rms_error': float(np.sqrt(np.mean((np.asarray(series.kappa)[sel]
                                                          - truth[sel]) ** 2)))
            if truth is not None and np.any(sel) else None,
            'sensor_x': settings.wrench_sensor_x, 'sensor_y': settings.wrench_sensor_y,
        }
        k = np.searchsorted(soil_t, b if not last else np.inf, side='left') - 1
        rec = coll.soil[k][1] if len(coll.soil) and k >= 0 else None
        for col, attr in (('force_bias', 'lateral_force_bias'),
                          ('moment_bias', 'yaw_moment_bias'),
                          ('force_bias_std', 'lateral_force_std'),
                          ('moment_bias_std', 'yaw_moment_std'),
                          ('force_moment_covariance', 'covariance_force_moment')):
            row[col] = float(getattr(rec, attr)) if rec is not None else None
        u, v, w = odom[om, 3], odom[om, 4], odom[om, 5]
        vv = np.hypot(u, v)
        row.update(samples=int(np.sum(om)), speed=_mean(vv),
                   measured_curvature=_mean(w / vv) if len(vv) else None,
                   measured_curvature_std=_std(w / vv) if len(vv) else None,
                   measured_drift=_mean(np.arctan2(v, u)),
                   measured_drift_std=_std(np.arctan2(v, u)))
        # the measurements while moving: the times of the moving odometry samples
        if np.any(om):
            lo, hi = odom[om, 0].min(), odom[om, 0].max()
        else:
            lo, hi = math.inf, -math.inf
        ws = wrench[(wrench[:, 0] >= lo) & (wrench[:, 0] <= hi)]
        row['wrench_samples'] = len(ws)
        for j, col in enumerate(('force_x', 'force_y', 'torque_z'), start=1):
            row[col] = _mean(ws[:, j])
            row[col + '_std'] = _std(ws[:, j])
        ss = steer[(steer[:, 0] >= lo) & (steer[:, 0] <= hi)]
        row['steering_angle'] = _mean(ss[:, 1])
        row['steering_angle_std'] = _std(ss[:, 1])
        rs = roll[(roll[:, 0] >= lo) & (roll[:, 0] <= hi)]
        row['roll'] = _mean(rs[:, 1])
        rows.append(row)
    return rows


def transient(err: BaseException) -> bool:
    """True for an error of the machine rather than of the bag: an OS error (ENOSPC, EIO...).

    ``err`` itself or one of its causes (a :class:`~plow_slip_ros.errors.BagError` raised
    from the OSError of reading the bag) is an :class:`OSError`. Such a bag's row has status
    'failed' and is not kept; the next run tries it again.
    """
    seen = 0
    cause: BaseException | None = err
    while cause is not None and seen < 8:
        if isinstance(cause, OSError):
            return True
        cause, seen = cause.__cause__, seen + 1
    return False


def _error_row(job: BatchJob, err: BaseException, wall: float) -> dict[str, Any]:
    row = dict.fromkeys(SUMMARY_COLUMNS)
    text = ' '.join(str(err).split()) or type(err).__name__
    if not isinstance(err, PlowSlipError):
        text = f'{type(err).__name__}: {text}'
    row.update(bag=job.bag, id=job.id, status=FAILED if transient(err) else 'error',
               error=text, wall_time=wall)
    return row


def run_job(job: BatchJob) -> BagResult:
    """Replay one bag and measure it (the task of a batch; runs on a worker).

    Never raises for a bad bag or bad parameters: the row then has ``status = 'error'`` and
    the error's text. KeyboardInterrupt passes (nothing is left: the replay writes its
    output atomically).
    """
    from plow_slip_ros.formats.params_file import preset_path
    from plow_slip_ros.pipeline.config import load_node_config, preset_for_bag
    from plow_slip_ros.tools.replay import Series, replay
    start = time.perf_counter()
    try:
        config = job.config or preset_for_bag(job.bag)
        path = preset_path(config)
        params, settings = load_node_config(path, dict(job.overrides))
        if job.output is not None and os.path.exists(job.output):
            shutil.rmtree(job.output)   # left by an interrupted run: its result is absent
        series = Series()
        coll, measured = _Collector(), _Measurements(settings, params)
        summary = replay(job.bag, job.output, params, settings, progress=False, series=series,
                         observers=(coll, measured))
        meas = measured.arrays()
        kind = params.tractor.kind
        segments = _segments(job, kind, series, coll, meas, settings)
    except (PlowSlipError, ValueError, OSError) as err:
        return BagResult(_error_row(job, err, time.perf_counter() - start))
    ox, oy = np.asarray(series.odom_x), np.asarray(series.odom_y)
    soil = coll.last_soil
    row: dict[str, Any] = {
        'bag': job.bag, 'id': job.id, 'status': 'ok', 'error': '', 'kind': kind,
        'config': str(path), 'output': summary.output,
        'duration': summary.duration,
        'distance': float(np.sum(np.hypot(np.diff(ox), np.diff(oy)))) if len(ox) > 1 else 0.0,
        'messages': summary.messages, 'cycles': summary.cycles,
        'valid_cycles': summary.valid_cycles,
        'invalid_cycles': summary.cycles - summary.valid_cycles,
        **{f'discarded_{n}': int(summary.invalid_inputs.get(n, 0)) for n in INPUT_NAMES},
        **{f'faults_{n}': coll.faults[n] for n in FAULT_NAMES},
        'curvature_rms_error': summary.curvature_rms_error,
        'curvature_rms_error_1s': summary.curvature_rms_error_1s,
        'truth_curvature_rms': summary.truth_curvature_rms,
        'mean_delta': _mean(series.delta), 'mean_nu': _mean(series.nu),
        'mean_kappa': _mean(series.kappa),
        'force_bias': soil.lateral_force_bias if soil else None,
        'moment_bias': soil.yaw_moment_bias if soil else None,
        'force_bias_std': soil.lateral_force_std if soil else None,
        'moment_bias_std': soil.yaw_moment_std if soil else None,
        'force_moment_covariance': soil.covariance_force_moment if soil else None,
        'estimate_updates': int(soil.updates) if soil else None,
        'truncated': summary.truncated, 'wall_time': time.perf_counter() - start,
    }
    return BagResult(row, tuple(segments))


# -- tables -----------------------------------------------------------------------------------
def _schema(columns: dict[str, str]):
    import pyarrow as pa
    types = {'str': pa.string(), 'float': pa.float64(), 'int': pa.int64(), 'bool': pa.bool_()}
    return pa.schema([(n, types[t]) for n, t in columns.items()])


def _clean(value: Any, kind: str) -> Any:
    if value is None:
        return None
    if kind == 'float':
        value = float(value)
        return value if math.isfinite(value) else None
    if kind == 'int':
        return int(value)
    if kind == 'bool':
        return bool(value)
    return str(value)


def write_table(path: Path, rows: Sequence[dict[str, Any]], columns: dict[str, str]) -> None:
    """Write ``rows`` as a Parquet file atomically (NaN and inf stored as null)."""
    import pyarrow as pa
    import pyarrow.parquet as pq
    data = {n: [_clean(r.get(n), k) for r in rows] for n, k in columns.items()}
    table = pa.table(data, schema=_schema(columns))
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp)


def read_table(path: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """The rows of a Parquet table as dicts."""
    import pyarrow.parquet as pq
    return pq.read_table(path).to_pylist()


def result_paths(outdir: Path, job_id_: str) -> tuple[Path, Path]:
    """The summary-row and segments files of one bag's result."""
    base = outdir / RESULTS
    return base / f'{job_id_}.parquet', base / f'{job_id_}.segments.parquet'


def _complete(outdir: Path, job: BatchJob) -> bool:
    row_path, seg_path = result_paths(outdir, job.id)
    return row_path.is_file() and seg_path.is_file()


def _save(outdir: Path, result: BagResult) -> None:
    row_path, seg_path = result_paths(outdir, result.row['id'])
    write_table(seg_path, result.segments, SEGMENT_COLUMNS)   # the row last: it completes
    write_table(row_path, [result.row], SUMMARY_COLUMNS)


# -- progress ---------------------------------------------------------------------------------
class _Bar:
    """A one-line progress bar on a terminal's stderr; silent otherwise."""

    def __init__(self, total: int, enabled: bool | None) -> None:
        self.total = max(total, 1)
        self.enabled = sys.stderr.isatty() if enabled is None else enabled
        self.done = 0
        self.errors = 0

    def step(self, error: bool) -> None:
        self.done += 1
        self.errors += error
        if self.enabled:
            frac = self.done / self.total
            sys.stderr.write(f'\rbatch [{"#" * int(frac * 30):<30s}] {self.done}/{self.total}'
                             f' bags, {self.errors} errors')
            sys.stderr.flush()

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write('\n')
            sys.stderr.flush()


# -- the batch --------------------------------------------------------------------------------
def make_jobs(bags: Sequence[Path], outdir: Path, *, config: str | None = None,
              overrides: dict[str, Any] | None = None, write_bags: bool = True
              ) -> list[BatchJob]:
    """One :class:`BatchJob` per bag (ids from :func:`job_id`).

    Raises:
        ConfigFileError: ``config`` cannot be read.
    """
    from plow_slip_ros.errors import ConfigFileError
    from plow_slip_ros.formats.params_file import preset_path
    text = None
    cfg = None
    if config is not None:
        cfg = str(preset_path(config).resolve())
        try:
            text = Path(cfg).read_text(encoding='utf-8')
        except (OSError, UnicodeDecodeError) as err:
            raise ConfigFileError(cfg, getattr(err, 'strerror', None) or str(err)) from err
    items = tuple(sorted((overrides or {}).items()))
    jobs = []
    for bag in bags:
        jid = job_id(bag, text, items)
        out = str((outdir / BAGS / jid).resolve()) if write_bags else None
        jobs.append(BatchJob(str(bag), jid, cfg, items, out))
    return jobs


def _cleanup(outdir: Path) -> None:
    """Remove the temporaries an interrupted run left (atomic writes' hidden siblings)."""
    for sub in (outdir / RESULTS, outdir / BAGS, outdir):
        if sub.is_dir():
            for p in sub.iterdir():
                if p.name.startswith('.') and p.is_dir():
                    shutil.rmtree(p, ignore_errors=True)


def run_batch(paths: Sequence[str | os.PathLike[str]], outdir: str | os.PathLike[str], *,
              config: str | None = None, overrides: dict[str, Any] | None = None,
              workers: int | None = None, scheduler: str | None = None,
              write_bags: bool = True, progress: bool | None = None,
              on_result: Callable[[BagResult], None] | None = None) -> BatchReport:
    """Replay the bags of ``paths`` on a Dask cluster into ``outdir`` (see the module doc).

    Args:
        paths: Bags and folders holding bags (:func:`find_bags`).
        outdir: The output folder (created).
        config: Parameter file or preset for every bag; None: by each bag's tractor kind.
        overrides: ``--set`` values for every bag.
        workers: Worker processes of the local cluster (default: the CPU count).
        scheduler: Address of an existing Dask scheduler instead of a local cluster (the
            workers must see the bags and ``outdir`` under the same paths).
        write_bags: Write each replay's output bag into ``outdir/bags/<id>``.
        progress: Progress bar on stderr (None: on a terminal only).
        on_result: Called with each result as it is saved (tests, benchmarks).

    Raises:
        InputError: No bag found, bad arguments, another batch holds ``outdir``
            (:func:`~plow_slip_ros.tools.cluster.outdir_lock`), or ``outdir`` cannot be
            written.
        ClusterError: The local cluster did not start, or the scheduler cannot be reached.
        KeyboardInterrupt: Interrupted; the tasks are cancelled and no partial file is left.
    """
    start = time.perf_counter()
    out = Path(outdir)
    bags = find_bags(paths)
    if workers is not None and workers < 1:
        raise InputError(f'--workers must be >= 1, got {workers}')
    if workers is not None and scheduler is not None:
        raise InputError('give either --workers or --scheduler, not both')
    jobs = make_jobs(bags, out, config=config, overrides=overrides, write_bags=write_bags)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise InputError(f'-o {out}: {err.strerror or err}') from err
    with outdir_lock(out):
        try:
            (out / RESULTS).mkdir(exist_ok=True)
            if write_bags:
                (out / BAGS).mkdir(exist_ok=True)
        except OSError as err:
            raise InputError(f'-o {out}: {err.strerror or err}') from err
        todo = [j for j in jobs if not _complete(out, j)]
        try:
            failed = _run_on_cluster(todo, out, workers, scheduler, progress, on_result) \
                if todo else {}
            rows, segments = [], []
            for job in jobs:
                if job.id in failed:
                    rows.append(failed[job.id])
                    continue
                row_path, seg_path = result_paths(out, job.id)
                rows.extend(read_table(row_path))
                segments.extend(read_table(seg_path))
            try:
                write_table(out / SEGMENTS_FILE, segments, SEGMENT_COLUMNS)
                write_table(out / SUMMARY_FILE, rows, SUMMARY_COLUMNS)
            except OSError as err:
                raise InputError(f'-o {out}: cannot write the tables: {err.strerror or err}') \
                    from err
        finally:
            _cleanup(out)
    return BatchReport(out, len(jobs), len(todo), len(jobs) - len(todo),
                       sum(r['status'] != 'ok' for r in rows), time.perf_counter() - start,
                       tuple(rows), sum(r['status'] == FAILED for r in rows))


def _run_on_cluster(todo: Sequence[BatchJob], out: Path, workers: int | None,
                    scheduler: str | None, progress: bool | None,
                    on_result: Callable[[BagResult], None] | None) -> dict[str, dict]:
    """Run ``todo`` and save each result that is not 'failed'.

    A task whose worker process died (``KilledWorker``) is submitted once more
    (:data:`WORKER_RETRIES`); ``worker_deaths`` counts the deaths on the row. Returns the
    rows with status 'failed' (not saved: a rerun tries those bags again).
    """
    from distributed import Client, as_completed
    cluster = None
    if scheduler is None:
        cluster = start_local_cluster(min(workers or os.cpu_count() or 1, len(todo)))
        address: Any = cluster
    else:
        address = scheduler
    try:
        try:
            client = Client(address, timeout='20s')
        except (OSError, TimeoutError) as err:
            where = f'--scheduler {scheduler}' if scheduler else 'the local Dask cluster'
            raise ClusterError(f'{where}: cannot connect ({causes(err)})') from err
        bar = _Bar(len(todo), progress)
        failed: dict[str, dict] = {}
        by_key: dict[str, tuple[Any, BatchJob, int]] = {}

        def submit(job: BatchJob, attempt: int) -> Any:
            key = f'plow-slip-{job.id}' + (f'-retry{attempt}' if attempt else '')
            fut = client.submit(run_job, job, key=key, pure=False)
            by_key[fut.key] = (fut, job, attempt)
            return fut

        try:
            pending = as_completed([submit(job, 0) for job in todo])
            for fut in pending:
                _, job, attempt = by_key[fut.key]
                deaths = attempt
                try:
                    result = fut.result()
                except Exception as err:  # noqa: BLE001 - a worker died on this bag, a bug
                    if worker_died(err):
                        deaths += 1
                        if attempt < WORKER_RETRIES:
                            pending.add(submit(job, attempt + 1))
                            continue
                    row = _error_row(job, err, 0.0)
                    row['status'] = FAILED
                    if worker_died(err):
                        row['error'] = (f'a worker process died on this bag {deaths} times '
                                        f'({causes(err)})')
                    result = BagResult(row)
                result = BagResult({**result.row, 'worker_deaths': deaths}, result.segments)
                if result.row['status'] != FAILED:
                    try:
                        _save(out, result)
                    except OSError as err:
                        row = _error_row(job, err, result.row.get('wall_time') or 0.0)
                        row['error'] = f'cannot save its result: {row["error"]}'
                        result = BagResult({**row, 'worker_deaths': deaths})
                if result.row['status'] == FAILED:
                    failed[job.id] = result.row
                bar.step(result.row['status'] != 'ok')
                if on_result is not None:
                    on_result(result)
        except BaseException:
            client.cancel([f for f, _, _ in by_key.values()], force=True)
            raise
        finally:
            bar.close()
            client.close()
    finally:
        if cluster is not None:
            cluster.close()
    return failed
