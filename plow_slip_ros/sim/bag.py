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
"""Write simulated runs as rosbag2 bags (MCAP storage, ROS 2 Jazzy message types).

A bag is a folder with ``metadata.yaml`` and ``<name>.mcap``. It is written into a temporary
sibling folder and renamed at the end, so a failure never leaves a partial bag, and an
existing path is never overwritten. Stamps are the simulated time from :data:`EPOCH_NS`; the
log time of every message equals its stamp (integer nanoseconds), so the same seed gives the
same bytes.

Topics (see :data:`TOPICS`):

======================  ===============================  ======  ==============
topic                   type                             rate    frame
======================  ===============================  ======  ==============
``/hitch/wrench``       geometry_msgs/msg/WrenchStamped  100 Hz  ``hitch``
``/imu/data``           sensor_msgs/msg/Imu              100 Hz  ``imu_link``
``/odom``               nav_msgs/msg/Odometry            50 Hz   ``odom`` → ``base_link``
``/joint_states``       sensor_msgs/msg/JointState       50 Hz   (none)
``/truth/state``        std_msgs/msg/Float64MultiArray   50 Hz   (no header)
``/truth/odom``         nav_msgs/msg/Odometry            50 Hz   ``odom`` → ``base_link``
======================  ===============================  ======  ==============

``/joint_states`` has ``name = ['front_steering_joint']`` and the front wheel angle [rad, +
left] on a wheeled tractor, ``name = ['track_speed_ratio']`` and ε on a crawler.
``/truth/state`` carries the fields of :class:`~plow_slip_ros.sim.sensors.TruthState`; its
``layout.dim[0].label`` is their comma-separated names. During a wrench dropout
(:class:`~plow_slip_ros.sim.sensors.FaultWindow`) ``/hitch/wrench`` has no message; a bag of a
scenario with faults names them in the custom data ``plow_slip_ros.sim.faults``
(``kind:start:duration`` [s], ``;``-separated).
"""
from __future__ import annotations

import os
import shutil
import tempfile
import time as wallclock
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType

import numpy as np
from rosbags.interfaces import (
    Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime)
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
from rosbags.rosbag2.errors import WriterError
from rosbags.typesys import Stores, get_typestore

from plow_slip_ros.sim.driver import Driver
from plow_slip_ros.sim.engine import DT_NS, SLOW_EVERY, SimResult, run
from plow_slip_ros.sim.errors import BagExistsError, SimError
from plow_slip_ros.sim.scenarios import Scenario
from plow_slip_ros.sim.sensors import TRUTH_LABELS

#: Stamp of t = 0 [ns since the Unix epoch] (fixed, so that bags are reproducible).
EPOCH_NS = 1_700_000_000 * 1_000_000_000
#: Joint names of ``/joint_states`` by tractor kind.
JOINT_NAMES = {'wheeled': 'front_steering_joint', 'tracked': 'track_speed_ratio'}


@dataclass(frozen=True)
class TopicSpec:
    """One topic of a simulated bag.

    Attributes:
        name: Topic name.
        msgtype: ROS 2 message type.
        rate: Publishing rate [Hz].
        frame_id: ``header.frame_id`` ('' when the type has no header or none is set).
    """

    name: str
    msgtype: str
    rate: float
    frame_id: str


#: The topics of every simulated bag, in the order their connections are added.
TOPICS = (
    TopicSpec('/hitch/wrench', 'geometry_msgs/msg/WrenchStamped', 100.0, 'hitch'),
    TopicSpec('/imu/data', 'sensor_msgs/msg/Imu', 100.0, 'imu_link'),
    TopicSpec('/odom', 'nav_msgs/msg/Odometry', 50.0, 'odom'),
    TopicSpec('/joint_states', 'sensor_msgs/msg/JointState', 50.0, ''),
    TopicSpec('/truth/state', 'std_msgs/msg/Float64MultiArray', 50.0, ''),
    TopicSpec('/truth/odom', 'nav_msgs/msg/Odometry', 50.0, 'odom'),
)

_INFINITE = QosTime(9223372036, 854775807)
#: Offered QoS of every connection: reliable, volatile, keep last 10 (rclpy's default).
OFFERED_QOS = (Qos(QosHistory.KEEP_LAST, 10, QosReliability.RELIABLE, QosDurability.VOLATILE,
                   _INFINITE, _INFINITE, QosLiveliness.AUTOMATIC, _INFINITE, False),)


class BagWriteError(SimError):
    """Writing the bag failed (the message names the path and the cause)."""


@dataclass(frozen=True)
class SimSummary:
    """What :func:`simulate` wrote.

    Attributes:
        path: The bag folder.
        scenario: Scenario name.
        kind: ``'tracked'`` or ``'wheeled'``.
        duration: Simulated time [s].
        seed: The seed.
        message_counts: Messages per topic.
        bag_bytes: Total size of the bag folder [bytes].
        wall_time: Wall-clock time of simulation plus writing [s].
        final_pose: True (x [m], y [m], θ [rad]) of C at the end.
        mean_curvature: Mean true path curvature [1/m].
        mean_longitudinal_slip: Mean true δ [-].
    """

    path: Path
    scenario: str
    kind: str
    duration: float
    seed: int
    message_counts: Mapping[str, int]
    bag_bytes: int
    wall_time: float
    final_pose: tuple[float, float, float]
    mean_curvature: float
    mean_longitudinal_slip: float


def simulate(scenario: str | Scenario, duration: float, seed: int, out: Path | str, *,
             driver: Driver | None = None, compress: bool = True) -> SimSummary:
    """Simulate a scenario and write it as a rosbag2 MCAP bag folder ``out``.

    Args:
        scenario: Scenario name or :class:`~plow_slip_ros.sim.scenarios.Scenario`.
        duration: Simulated time [s].
        seed: Seed of every random process.
        out: Bag folder to create (must not exist; its parent is created).
        driver: Steers the tractor; default: the scenario's driver.
        compress: zstd-compress the MCAP chunks (readable by rosbags, mcap and
            ``ros2 bag``; ``metadata.yaml`` then says no compression, as rosbag2 does).

    Returns:
        A summary of the bag.

    Raises:
        UnknownScenarioError: Unknown scenario name (a ``ValueError``).
        SimParameterError: Duration or seed out of range (a ``ValueError``).
        BagExistsError: ``out`` exists already.
        BagWriteError: The bag could not be written.
    """
    start = wallclock.perf_counter()
    out = Path(out)
    if out.exists():
        raise BagExistsError(out)
    result = run(scenario, duration, seed, driver)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f'.{out.name}.', suffix='.tmp', dir=out.parent))
    except OSError as err:
        raise BagWriteError(f'cannot create a temporary folder next to {out}: {err}') from err
    try:
        counts = write_bag(result, tmp / out.name, compress=compress)
        if out.exists():
            raise BagExistsError(out)
        os.rename(tmp / out.name, out)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    size = sum(p.stat().st_size for p in out.iterdir() if p.is_file())
    return SimSummary(
        path=out, scenario=result.scenario.name, kind=result.scenario.kind,
        duration=result.duration, seed=result.seed, message_counts=MappingProxyType(counts),
        bag_bytes=size, wall_time=wallclock.perf_counter() - start,
        final_pose=tuple(float(a) for a in result.pose[-1]),  # type: ignore[arg-type]
        mean_curvature=float(np.mean(result.column('curvature'))),
        mean_longitudinal_slip=float(np.mean(result.column('longitudinal_slip'))))


def write_bag(result: SimResult, path: Path | str, *, compress: bool = True) -> dict[str, int]:
    """Write the sensor samples of a run as a rosbag2 MCAP bag folder ``path``.

    Args:
        result: A run from :func:`~plow_slip_ros.sim.engine.run`.
        path: Bag folder to create (must not exist). Prefer :func:`simulate`, which writes
            atomically.
        compress: zstd-compress the MCAP chunks.

    Returns:
        Messages written per topic.

    Raises:
        BagExistsError: ``path`` exists already.
        BagWriteError: rosbags refused or failed to write.
    """
    path = Path(path)
    if path.exists():
        raise BagExistsError(path)
    try:
        return _write(result, path, compress)
    except WriterError as err:
        raise BagWriteError(f'cannot write bag {path}: {err}') from err


def _write(result: SimResult, path: Path, compress: bool) -> dict[str, int]:
    ts = get_typestore(Stores.ROS2_JAZZY)
    T = ts.types
    Time, Header = T['builtin_interfaces/msg/Time'], T['std_msgs/msg/Header']
    Vector3, Point = T['geometry_msgs/msg/Vector3'], T['geometry_msgs/msg/Point']
    Quaternion, Pose = T['geometry_msgs/msg/Quaternion'], T['geometry_msgs/msg/Pose']
    Twist, Wrench = T['geometry_msgs/msg/Twist'], T['geometry_msgs/msg/Wrench']
    PoseCov = T['geometry_msgs/msg/PoseWithCovariance']
    TwistCov = T['geometry_msgs/msg/TwistWithCovariance']
    WrenchStamped, Imu = T['geometry_msgs/msg/WrenchStamped'], T['sensor_msgs/msg/Imu']
    Odometry, JointState = T['nav_msgs/msg/Odometry'], T['sensor_msgs/msg/JointState']
    MultiArray = T['std_msgs/msg/Float64MultiArray']
    Layout, Dim = T['std_msgs/msg/MultiArrayLayout'], T['std_msgs/msg/MultiArrayDimension']

    sc, log = result.scenario, result.sensors
    spec = sc.sensors
    pose_cov, twist_cov = spec.odom_pose_covariance(), spec.odom_twist_covariance()
    ori_cov, gyro_cov, acc_cov = spec.imu_covariances()
    zero36 = np.zeros(36)
    layout = Layout(dim=[Dim(label=','.join(TRUTH_LABELS), size=len(TRUTH_LABELS),
                             stride=len(TRUTH_LABELS))], data_offset=0)
    joint_name = [JOINT_NAMES[sc.kind]]
    empty = np.zeros(0)
    fields = {t.name: t for t in TOPICS}
    counts = {t.name: 0 for t in TOPICS}

    def header(stamp_ns: int, frame: str) -> object:
        return Header(stamp=Time(sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000),
                      frame_id=frame)

    def odometry(stamp_ns: int, row: np.ndarray, pcov: np.ndarray, tcov: np.ndarray) -> object:
        return Odometry(
            header=header(stamp_ns, 'odom'), child_frame_id='base_link',
            pose=PoseCov(pose=Pose(position=Point(x=float(row[0]), y=float(row[1]), z=0.0),
                                   orientation=Quaternion(x=float(row[2]), y=float(row[3]),
                                                          z=float(row[4]), w=float(row[5]))),
                         covariance=pcov),
            twist=TwistCov(twist=Twist(linear=Vector3(x=float(row[6]), y=float(row[7]), z=0.0),
                                       angular=Vector3(x=0.0, y=0.0, z=float(row[8]))),
                           covariance=tcov))

    writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    if compress:
        writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    writer.set_custom_data('plow_slip_ros.sim.scenario', sc.name)
    writer.set_custom_data('plow_slip_ros.sim.kind', sc.kind)
    writer.set_custom_data('plow_slip_ros.sim.seed', str(result.seed))
    writer.set_custom_data('plow_slip_ros.sim.duration', repr(result.duration))
    writer.set_custom_data('plow_slip_ros.sim.truth_labels', ','.join(TRUTH_LABELS))
    if sc.faults:     # e.g. 'wrench_dropout:40:2;solver_failure:60:0.4' (times in s)
        writer.set_custom_data('plow_slip_ros.sim.faults', ';'.join(
            f'{f.kind}:{f.start:g}:{f.duration:g}' for f in sc.faults))
    with writer:
        conns = {t.name: writer.add_connection(t.name, t.msgtype, typestore=ts,
                                               offered_qos_profiles=list(OFFERED_QOS))
                 for t in TOPICS}

        def put(topic: str, stamp_ns: int, msg: object) -> None:
            writer.write(conns[topic], stamp_ns, ts.serialize_cdr(msg, fields[topic].msgtype))
            counts[topic] += 1

        present = log.wrench_present
        for i, step in enumerate(log.fast_steps.tolist()):
            stamp = EPOCH_NS + step * DT_NS
            if present is None or present[i]:       # nothing during a wrench dropout
                w = log.wrench[i].tolist()
                put('/hitch/wrench', stamp, WrenchStamped(
                    header=header(stamp, 'hitch'),
                    wrench=Wrench(force=Vector3(x=w[0], y=w[1], z=w[2]),
                                  torque=Vector3(x=w[3], y=w[4], z=w[5]))))
            m = log.imu[i].tolist()
            put('/imu/data', stamp, Imu(
                header=header(stamp, 'imu_link'),
                orientation=Quaternion(x=m[0], y=m[1], z=m[2], w=m[3]),
                orientation_covariance=ori_cov,
                angular_velocity=Vector3(x=m[4], y=m[5], z=m[6]),
                angular_velocity_covariance=gyro_cov,
                linear_acceleration=Vector3(x=m[7], y=m[8], z=m[9]),
                linear_acceleration_covariance=acc_cov))
            if step % SLOW_EVERY:
                continue
            j = step // SLOW_EVERY
            put('/odom', stamp, odometry(stamp, log.odom[j], pose_cov, twist_cov))
            put('/joint_states', stamp, JointState(
                header=header(stamp, ''), name=joint_name,
                position=np.array([log.joint[j]]), velocity=empty, effort=empty))
            put('/truth/state', stamp, MultiArray(layout=layout, data=log.truth[j].copy()))
            put('/truth/odom', stamp, odometry(stamp, log.truth_odom[j], zero36, zero36))
    return counts
