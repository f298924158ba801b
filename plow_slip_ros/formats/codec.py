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
"""One codec interface for every message the node publishes, two implementations.

A :class:`Codec` encodes each message the node publishes from plain values into CDR bytes
(with the 4-byte encapsulation header, as bags and rclpy's ``serialize_message`` carry).
Encoders are named after the message they write. The inputs are decoded into the pipeline's
samples by :mod:`plow_slip_ros.pipeline.decoders`, whose reference is
:meth:`RosbagsCodec.deserialize`.

- :class:`FastCodec`: the hand-written little-endian CDR of :mod:`plow_slip_ros.formats.cdr`
  (the replay and the node).
- :class:`RosbagsCodec`: the reference, rosbags' typestore (ROS 2 Jazzy) messages through
  ``serialize_cdr`` / ``deserialize_cdr``.

Both give the same bytes (tested): zero padding, and the end of a cycle output padded to
4 bytes (what the hand encoder has always written), the diagnostics not (rosbags' output).
"""
from __future__ import annotations

import abc
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from plow_slip_ros.formats import cdr

Vector = Sequence[float]


@dataclass(frozen=True)
class MarkerSpec:
    """One marker: what differs from a default visualization_msgs/Marker.

    ``type`` and ``action`` are the Marker constants; ``position`` [m] and ``points`` [m] are
    in the marker array's frame; ``color`` is (r, g, b, a) in 0-1.
    """

    id: int
    type: int
    action: int = 0
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    scale: tuple[float, float, float] = (0.0, 0.0, 0.0)
    color: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)
    points: tuple[tuple[float, float, float], ...] = ()


@dataclass(frozen=True)
class TransformSpec:
    """One geometry_msgs/TransformStamped: ``child`` in ``parent`` at ``stamp_ns``.

    ``translation`` [m] (x, y, z) and ``rotation`` the quaternion (x, y, z, w) of the
    child frame's pose in the parent frame.
    """

    stamp_ns: int
    parent: str
    child: str
    translation: tuple[float, float, float]
    rotation: tuple[float, float, float, float]


class DiagnosticStatusLike(Protocol):
    """The fields of a diagnostic_msgs/DiagnosticStatus (e.g. a ``DiagnosticRecord``)."""

    name: str
    level: int
    message: str
    hardware_id: str
    values: Sequence[tuple[str, str]]


class Codec(abc.ABC):
    """Plain values <-> CDR bytes of the project's messages (see the module docstring)."""

    # -- encoders -----------------------------------------------------------------------
    @abc.abstractmethod
    def twist_stamped(self, stamp_ns: int, frame_id: str, linear: Vector,
                      angular: Vector) -> bytes:
        """geometry_msgs/TwistStamped: linear (x, y, z) [m/s], angular (x, y, z) [rad/s]."""

    @abc.abstractmethod
    def float64(self, value: float) -> bytes:
        """std_msgs/Float64."""

    @abc.abstractmethod
    def labelled_array(self, labels: Sequence[str], values: Sequence[float]) -> bytes:
        """std_msgs/Float64MultiArray of N labelled values: one dimension of size N.

        ``layout.dim == [MultiArrayDimension(label=','.join(labels), size=N, stride=N)]``,
        ``data_offset = 0``: a generic reader reshapes ``data`` by the layout into N values,
        ``dim[0].label.split(',')`` names them in order (no label may hold a comma).
        """

    @abc.abstractmethod
    def joint_state(self, stamp_ns: int, frame_id: str, names: Sequence[str],
                    values: Sequence[float]) -> bytes:
        """sensor_msgs/JointState of named values: ``position[i]`` is ``names[i]``'s value.

        ``velocity`` and ``effort`` are empty (allowed by the message's definition).
        """

    @abc.abstractmethod
    def tf_message(self, transforms: Sequence[TransformSpec]) -> bytes:
        """tf2_msgs/TFMessage of the transforms, each with its own stamp."""

    @abc.abstractmethod
    def path(self, stamp_ns: int, frame_id: str, xs: Sequence[float], ys: Sequence[float],
             thetas: Sequence[float]) -> bytes:
        """nav_msgs/Path of planar poses: (x, y, 0) [m], yaw theta [rad], the path's header."""

    @abc.abstractmethod
    def marker_array(self, stamp_ns: int, frame_id: str, ns: str,
                     markers: Sequence[MarkerSpec], lifetime_ns: int = 0) -> bytes:
        """visualization_msgs/MarkerArray: every marker with this header, namespace, lifetime.

        ``lifetime_ns``: how long a viewer keeps each marker after its stamp (0: until it
        is deleted or replaced).
        """

    @abc.abstractmethod
    def diagnostic_array(self, stamp_ns: int,
                         statuses: Sequence[DiagnosticStatusLike]) -> bytes:
        """diagnostic_msgs/DiagnosticArray (empty frame_id)."""


def planar_quaternions(thetas: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """(z, w) of the quaternions of yaw angles theta [rad]: z = sin(theta/2), w = cos(theta/2).

    Both codecs take the quaternions from here, so they agree to the bit.
    """
    half = np.asarray(thetas, dtype=float) / 2
    return np.sin(half), np.cos(half)


class FastCodec(Codec):
    """The hand-written CDR of :mod:`plow_slip_ros.formats.cdr`."""

    def twist_stamped(self, stamp_ns, frame_id, linear, angular) -> bytes:
        """See :meth:`Codec.twist_stamped`."""
        return cdr.encode_twist_stamped(stamp_ns, frame_id, linear, angular)

    def float64(self, value) -> bytes:
        """See :meth:`Codec.float64`."""
        return cdr.encode_float64(value)

    def labelled_array(self, labels, values) -> bytes:
        """See :meth:`Codec.labelled_array`."""
        return cdr.encode_labelled_array(labels, values)

    def joint_state(self, stamp_ns, frame_id, names, values) -> bytes:
        """See :meth:`Codec.joint_state`."""
        return cdr.encode_joint_state(stamp_ns, frame_id, names, values)

    def tf_message(self, transforms) -> bytes:
        """See :meth:`Codec.tf_message`."""
        return cdr.encode_tf_message(transforms)

    def path(self, stamp_ns, frame_id, xs, ys, thetas) -> bytes:
        """See :meth:`Codec.path`."""
        qz, qw = planar_quaternions(thetas)
        return cdr.encode_path(stamp_ns, frame_id, xs, ys, qz, qw)

    def marker_array(self, stamp_ns, frame_id, ns, markers, lifetime_ns=0) -> bytes:
        """See :meth:`Codec.marker_array`."""
        return cdr.encode_marker_array(stamp_ns, frame_id, ns, markers, lifetime_ns)

    def diagnostic_array(self, stamp_ns, statuses) -> bytes:
        """See :meth:`Codec.diagnostic_array`."""
        return cdr.encode_diagnostic_array(stamp_ns, statuses)


def pad4(data: bytes) -> bytes:
    """``data`` with zeros appended up to a multiple of 4 bytes after the 4-byte header."""
    return data + b'\x00' * (-(len(data) - 4) % 4)


class RosbagsCodec(Codec):
    """The reference: rosbags messages and rosbags' CDR serialiser (ROS 2 Jazzy typestore).

    The encoders build the typestore's message classes field by field; the cycle outputs get
    the 4-byte end padding of the hand encoder (:func:`pad4`), the diagnostics are rosbags'
    bytes unchanged. :meth:`deserialize` is the reference of the input decoders
    (:mod:`plow_slip_ros.pipeline.decoders`): ``deserialize`` (``(data, msgtype) -> message``,
    e.g. :meth:`plow_slip_ros.formats.bag.BagReader.deserializer`, which names the bag in its
    errors; the typestore's ``deserialize_cdr`` by default).
    """

    def __init__(self, store: Any = None,
                 deserialize: Callable[[bytes, str], Any] | None = None) -> None:
        """Use the typestore ``store`` (ROS 2 Jazzy by default) and ``deserialize``."""
        if store is None:
            from rosbags.typesys import Stores, get_typestore
            store = get_typestore(Stores.ROS2_JAZZY)
        self.store = store
        self._deserialize = deserialize if deserialize is not None else store.deserialize_cdr

    def _msg(self, msgtype: str, **fields: Any) -> Any:
        return self.store.types[msgtype](**fields)

    def _serialize(self, msg: Any, pad: bool = True) -> bytes:
        data = bytes(self.store.serialize_cdr(msg, msg.__msgtype__))
        return pad4(data) if pad else data

    def _header(self, stamp_ns: int, frame_id: str) -> Any:
        sec, nanosec = divmod(int(stamp_ns), cdr.NS)
        return self._msg('std_msgs/msg/Header', frame_id=frame_id, stamp=self._msg(
            'builtin_interfaces/msg/Time', sec=sec, nanosec=nanosec))

    def _vector3(self, v: Vector) -> Any:
        return self._msg('geometry_msgs/msg/Vector3', x=float(v[0]), y=float(v[1]),
                         z=float(v[2]))

    def _point(self, p: Vector) -> Any:
        return self._msg('geometry_msgs/msg/Point', x=float(p[0]), y=float(p[1]),
                         z=float(p[2]))

    def _pose(self, position: Vector, qz: float, qw: float) -> Any:
        return self._msg('geometry_msgs/msg/Pose', position=self._point(position),
                         orientation=self._msg('geometry_msgs/msg/Quaternion', x=0.0, y=0.0,
                                               z=float(qz), w=float(qw)))

    def twist_stamped(self, stamp_ns, frame_id, linear, angular) -> bytes:
        """See :meth:`Codec.twist_stamped`."""
        twist = self._msg('geometry_msgs/msg/Twist', linear=self._vector3(linear),
                          angular=self._vector3(angular))
        return self._serialize(self._msg('geometry_msgs/msg/TwistStamped',
                                         header=self._header(stamp_ns, frame_id), twist=twist))

    def float64(self, value) -> bytes:
        """See :meth:`Codec.float64`."""
        return self._serialize(self._msg('std_msgs/msg/Float64', data=float(value)))

    def labelled_array(self, labels, values) -> bytes:
        """See :meth:`Codec.labelled_array`."""
        if len(labels) != len(values):
            raise ValueError(f'{len(labels)} labels for {len(values)} values')
        cdr.check_labels(labels)
        n = len(labels)
        dims = [self._msg('std_msgs/msg/MultiArrayDimension', label=','.join(labels), size=n,
                          stride=n)]
        layout = self._msg('std_msgs/msg/MultiArrayLayout', dim=dims, data_offset=0)
        return self._serialize(self._msg('std_msgs/msg/Float64MultiArray', layout=layout,
                                         data=np.asarray(values, dtype=np.float64)))

    def joint_state(self, stamp_ns, frame_id, names, values) -> bytes:
        """See :meth:`Codec.joint_state`."""
        if len(names) != len(values):
            raise ValueError(f'{len(names)} names for {len(values)} values')
        empty = np.zeros(0, dtype=np.float64)
        return self._serialize(self._msg(
            'sensor_msgs/msg/JointState', header=self._header(stamp_ns, frame_id),
            name=list(names), position=np.asarray(values, dtype=np.float64), velocity=empty,
            effort=empty))

    def tf_message(self, transforms) -> bytes:
        """See :meth:`Codec.tf_message`."""
        items = [self._msg(
            'geometry_msgs/msg/TransformStamped', header=self._header(t.stamp_ns, t.parent),
            child_frame_id=t.child, transform=self._msg(
                'geometry_msgs/msg/Transform', translation=self._vector3(t.translation),
                rotation=self._msg('geometry_msgs/msg/Quaternion', x=float(t.rotation[0]),
                                   y=float(t.rotation[1]), z=float(t.rotation[2]),
                                   w=float(t.rotation[3])))) for t in transforms]
        return self._serialize(self._msg('tf2_msgs/msg/TFMessage', transforms=items))

    def path(self, stamp_ns, frame_id, xs, ys, thetas) -> bytes:
        """See :meth:`Codec.path`."""
        header = self._header(stamp_ns, frame_id)
        qz, qw = planar_quaternions(thetas)
        poses = [self._msg('geometry_msgs/msg/PoseStamped', header=header,
                           pose=self._pose((x, y, 0.0), z, w))
                 for x, y, z, w in zip(xs, ys, qz, qw)]
        return self._serialize(self._msg('nav_msgs/msg/Path', header=header, poses=poses))

    def marker_array(self, stamp_ns, frame_id, ns, markers, lifetime_ns=0) -> bytes:
        """See :meth:`Codec.marker_array`."""
        life_sec, life_ns = divmod(int(lifetime_ns), cdr.NS)
        empty = np.zeros(0, dtype=np.uint8)
        items = [self._msg(
            'visualization_msgs/msg/Marker', header=self._header(stamp_ns, frame_id), ns=ns,
            id=m.id, type=m.type, action=m.action, pose=self._pose(m.position, 0.0, 1.0),
            scale=self._vector3(m.scale),
            color=self._msg('std_msgs/msg/ColorRGBA', r=m.color[0], g=m.color[1],
                            b=m.color[2], a=m.color[3]),
            lifetime=self._msg('builtin_interfaces/msg/Duration', sec=life_sec,
                               nanosec=life_ns),
            frame_locked=False, points=[self._point(p) for p in m.points], colors=[],
            texture_resource='',
            texture=self._msg('sensor_msgs/msg/CompressedImage', header=self._header(0, ''),
                              format='', data=empty),
            uv_coordinates=[], text='', mesh_resource='',
            mesh_file=self._msg('visualization_msgs/msg/MeshFile', filename='', data=empty),
            mesh_use_embedded_materials=False) for m in markers]
        return self._serialize(self._msg('visualization_msgs/msg/MarkerArray', markers=items))

    def diagnostic_array(self, stamp_ns, statuses) -> bytes:
        """See :meth:`Codec.diagnostic_array`."""
        status = [self._msg(
            'diagnostic_msgs/msg/DiagnosticStatus', level=int(s.level), name=s.name,
            message=s.message, hardware_id=s.hardware_id,
            values=[self._msg('diagnostic_msgs/msg/KeyValue', key=k, value=v)
                    for k, v in s.values]) for s in statuses]
        return self._serialize(self._msg('diagnostic_msgs/msg/DiagnosticArray',
                                         header=self._header(stamp_ns, ''), status=status),
                               pad=False)

    def deserialize(self, data: bytes, msgtype: str) -> Any:
        """The message of CDR ``data`` of type ``msgtype`` (the decoders' reference)."""
        return self._deserialize(data, msgtype)
